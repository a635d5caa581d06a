# HIL fragment of the top Makefile: the simavr harness the --backend hil and the conformance suite run
# (the suite also builds firmware and harness on demand, so `make pytest` alone works too).
HIL_SRC := host/jamrig/hil/harness.c
HIL_BIN := $(BUILD)/hil/harness
HIL_CFLAGS := -std=gnu11 -O2 -Wall -Wextra -Werror -I/usr/include/simavr

.PHONY: hil-build hil-test
TEST_TARGETS += hil-build

$(HIL_BIN): $(HIL_SRC) firmware/tools/simavr_idle.h
	@mkdir -p $(@D)
	cc $(HIL_CFLAGS) -o $@ $< -lsimavr

# The Uno image (firmware.mk) and the harness: what the HIL backend loads.
hil-build: setup firmware $(HIL_BIN)

# Only the HIL parts: the conformance suite on every backend and the simavr-specific tests.
hil-test: hil-build
	$(VENV)/bin/pytest -q tests/conformance tests/hil
