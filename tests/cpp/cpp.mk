# Native C++ tests of the protocol codec (GoogleTest) and its fuzzers (libFuzzer).
# build/cpp: g++ -Werror, the suite as the firmware compiles the codec (C++11).
# build/cpp-san: clang++ with AddressSanitizer + UndefinedBehaviorSanitizer, plus the libFuzzer target.
.PHONY: cpp-build cpp-test fuzz fuzz-cpp fuzz-python
TEST_TARGETS += cpp-test

CPP_SRC := tests/cpp
CPP_BUILD := $(BUILD)/cpp
CPP_SAN := $(BUILD)/cpp-san
VECTORS := protocol/vectors
CPP_JOBS ?= 2

cpp-build: setup
	@cmake -S $(CPP_SRC) -B $(CPP_BUILD) -DCMAKE_CXX_COMPILER=g++ >/dev/null
	@cmake --build $(CPP_BUILD) -j$(CPP_JOBS) -- --no-print-directory
	@cmake -S $(CPP_SRC) -B $(CPP_SAN) -DCMAKE_CXX_COMPILER=clang++ -DJAMRIG_SANITIZE=ON -DJAMRIG_FUZZ=ON >/dev/null
	@cmake --build $(CPP_SAN) -j$(CPP_JOBS) -- --no-print-directory
	@$(PY) $(CPP_SRC)/seed_corpus.py $(VECTORS) $(CPP_SAN)/seeds

# The suite in both builds, the corruption check, then a short sanitized fuzz pass (~10 s).
cpp-test: cpp-build
	@echo "== C++ suite (g++, C++11 codec)"
	@$(CPP_BUILD)/proto_test --vectors=$(VECTORS) --gtest_brief=1
	@echo "== C++ suite (clang++, ASan + UBSan)"
	@$(CPP_SAN)/proto_test --vectors=$(VECTORS) --gtest_brief=1
	@echo "== corrupted frames vs the CRC bound"
	@$(CPP_BUILD)/corrupt_check $(VECTORS) 1000000
	@echo "== libFuzzer, short pass"
	@rm -rf $(CPP_SAN)/corpus && mkdir -p $(CPP_SAN)/corpus
	@$(CPP_SAN)/fuzz_decode -runs=500000 -max_total_time=15 -max_len=512 -seed=1 -print_final_stats=1 \
	  $(CPP_SAN)/corpus $(CPP_SAN)/seeds 2>&1 | grep -E '^(fuzz_decode:|Done|stat::number_of_executed_units|==)'

# >= 1e6 frames through each decoder, with counts.
fuzz: fuzz-cpp fuzz-python

fuzz-cpp: cpp-build
	@mkdir -p $(CPP_SAN)/corpus
	@$(CPP_SAN)/fuzz_decode -runs=3000000 -max_total_time=240 -max_len=512 -print_final_stats=1 \
	  $(CPP_SAN)/corpus $(CPP_SAN)/seeds 2>&1 | grep -E '^(fuzz_decode:|Done|stat::number_of_executed_units|==)'
	@$(CPP_BUILD)/corrupt_check $(VECTORS) 50000000

fuzz-python: setup
	@$(PY) tests/protocol/fuzz_python.py --frames 1200000
