# Native C++ tests of the protocol codec (GoogleTest) and its fuzzers (libFuzzer).
.PHONY: cpp-test
TEST_TARGETS += cpp-test
cpp-test: setup
	@echo "cpp-test: not built yet"
