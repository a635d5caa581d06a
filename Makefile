# jamrig: `make demo` and `make test` install what they need, then run. See README.md.
SHELL := /bin/bash
VENV := .venv
PY := $(VENV)/bin/python
BUILD := build
export PYTHONDONTWRITEBYTECODE := 1

.PHONY: setup demo test lint generate check-generated pytest fuzz bench soak dem-loop docs clean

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

# Test files on PYTEST_WORKERS processes (pytest-xdist, one file per worker so module fixtures run once); many
# tests wait on emulated or simulated devices rather than compute, so more workers than cores pay. Files are
# handed out in the order tests/conftest.py gives: the three long DEM files first, then largest first. The 30
# slowest tests are listed at the end. The test that keeps every core busy on purpose (HIL timing under load)
# runs alone afterwards: beside the others it would starve their wall-clock timeouts too. One BLAS thread per
# process: the workers already fill the cores, and OpenBLAS threads spinning beside them only cost CPU.
PYTEST_WORKERS ?= 4
UNDER_LOAD = tests/hil/test_under_load.py
ONE_BLAS_THREAD = OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
pytest: setup
	$(ONE_BLAS_THREAD) $(VENV)/bin/pytest -q -n $(PYTEST_WORKERS) --dist loadfile --no-loadscope-reorder \
		--durations=30 --ignore=$(UNDER_LOAD) tests
	$(ONE_BLAS_THREAD) $(VENV)/bin/pytest -q $(UNDER_LOAD)

test: setup check-generated lint $(TEST_TARGETS) pytest

demo: setup
	$(VENV)/bin/jamrig demo --out $(BUILD)/demo

bench: setup
	$(VENV)/bin/jamrig bench --out $(BUILD)

# The DEM loop for every effect the DEM deck can apply: a "recording" made by the DEM with the effect concealed,
# reconciled against the plain DEM, then resimulated with the named effect inside (ci scale, five insertion seeds:
# fewer leave the ci bed's seed scatter too wide to see the effects; a few minutes per DEM campaign).
DEM_LOOP := $(BUILD)/dem-loop
DEM_LOOP_SEEDS := 5
DEM_LOOP_EFFECTS := jamming_threshold:threshold_kpa=50 pressure_offset:offset_kpa=15 pressure_leak:leak_rate_per_s=40 \
  membrane_stretch:onset_kpa=10,loss_at_top=0.6 seal_suction:sealed_area_mm2=200 packing_history \
  frame_compliance:frame_stiffness_n_per_mm=10
dem-loop: setup
	@mkdir -p $(DEM_LOOP)
	@test -f $(DEM_LOOP)/plain.h5 || $(VENV)/bin/jamrig dem examples/dem-loop.toml --out $(DEM_LOOP)/plain.h5 \
	  --seeds $(DEM_LOOP_SEEDS) --quiet
	@for e in $(DEM_LOOP_EFFECTS); do n=$${e%%:*}; rm -rf $(DEM_LOOP)/$$n; mkdir -p $(DEM_LOOP)/$$n; \
	  echo "dem-loop: $$e"; \
	  $(VENV)/bin/jamrig dem examples/dem-loop.toml --out $(DEM_LOOP)/$$n/real.h5 --seeds $(DEM_LOOP_SEEDS) \
	    --effect $$e --quiet && \
	  { $(VENV)/bin/jamrig reconcile --sim $(DEM_LOOP)/plain.h5 --real $(DEM_LOOP)/$$n/real.h5 \
	    --out $(DEM_LOOP)/$$n/reconcile --resimulate 2>&1 | grep -v "^dem: "; } | tee $(DEM_LOOP)/$$n/report.txt; \
	  done; echo "dem-loop: reports in $(DEM_LOOP)/*/report.txt and $(DEM_LOOP)/*/reconcile/resimulate.json"

# Whole smoke campaigns through a man in the middle that corrupts, drops and duplicates bytes (tests/robustness).
soak: setup
	$(PY) tests/robustness/probe.py --runs 20 --jobs 2 --out $(BUILD)/soak.json

# The API reference of what scripts use (pdoc), into build/docs/index.html.
DOC_MODULES := jamrig.campaign.session jamrig.campaign.runner jamrig.campaign.config jamrig.campaign.plan \
  jamrig.campaign.duration jamrig.rigs.base jamrig.rigs.protocol jamrig.rigs.replay jamrig.backends jamrig.boards \
  jamrig.device jamrig.samples jamrig.recording.reader jamrig.recording.writer jamrig.recording.model \
  jamrig.protocol.contract jamrig.protocol.messages jamrig_analysis.io jamrig_analysis.peaks \
  jamrig_analysis.stats jamrig_analysis.quality jamrig_analysis.summary jamrig_analysis.figures \
  jamrig_analysis.reconcile
docs: setup
	@$(VENV)/bin/pdoc -o $(BUILD)/docs $(DOC_MODULES) 2> >(grep -v "Suppressed execution" >&2)
	@echo "docs: $(BUILD)/docs/index.html"

clean:
	rm -rf $(BUILD) firmware/build
