# jamrig: `make demo` and `make test` install what they need, then run. See README.md.
SHELL := /bin/bash
VENV := .venv
PY := $(VENV)/bin/python
BUILD := build
export PYTHONDONTWRITEBYTECODE := 1

.PHONY: setup demo test lint generate check-generated pytest fuzz bench soak clean

setup:
	@.ci/setup

generate: setup
	$(PY) protocol/generate.py
	$(PY) protocol/make_vectors.py

check-generated: setup
	@$(PY) protocol/generate.py --check
	@$(PY) protocol/make_vectors.py --check

lint: setup
	@$(VENV)/bin/ruff check host analysis tests protocol examples
	@echo "ruff: clean"

# Each component adds its native build and test targets in its own fragment.
TEST_TARGETS :=
include tests/cpp/cpp.mk
include firmware/firmware.mk
include tests/hil/hil.mk

pytest: setup
	$(VENV)/bin/pytest -q

test: setup check-generated lint $(TEST_TARGETS) pytest

demo: setup
	$(VENV)/bin/jamrig demo --out $(BUILD)/demo

bench: setup
	$(VENV)/bin/jamrig bench --out $(BUILD)

# Whole smoke campaigns through a man in the middle that corrupts, drops and duplicates bytes (tests/robustness).
soak: setup
	$(PY) tests/robustness/probe.py --runs 20 --jobs 2 --out $(BUILD)/soak.json

clean:
	rm -rf $(BUILD) firmware/build
