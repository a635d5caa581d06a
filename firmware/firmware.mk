# Firmware fragment of the top Makefile: the Uno image built offline with Debian's gcc-avr (same
# source list and flags as platformio.ini), its size check, and the core's native GoogleTest suite.
FW_DIR := firmware
FW_BUILD := $(FW_DIR)/build/uno
FW_NATIVE := $(BUILD)/firmware-native
FW_SOURCES := $(shell grep -vE '^\s*(\#|$$)' $(FW_DIR)/sources.txt)
FW_BAUD ?= 115200
# Flags platformio.ini's [env:uno] build_flags must list too (tools/check_sources.py compares).
FW_PROJECT_FLAGS := -DJAMRIG_BAUD=$(FW_BAUD)UL -std=gnu++11 -fno-exceptions -fno-rtti \
  -fno-threadsafe-statics -mcall-prologues -finline-limit=3 -mrelax -Wall -Wextra
# What PlatformIO's atmelavr builder adds itself for board = uno.
FW_TOOL_FLAGS := -mmcu=atmega328p -DF_CPU=16000000L -Os -flto -ffunction-sections -fdata-sections
FW_CXXFLAGS := $(FW_TOOL_FLAGS) $(FW_PROJECT_FLAGS)
FW_LDFLAGS := -mmcu=atmega328p -Os -flto -mcall-prologues -finline-limit=3 -mrelax -Wl,--gc-sections
FW_OBJS := $(patsubst %.cpp,$(FW_BUILD)/obj/%.o,$(FW_SOURCES))
FW_STAMP := $(FW_BUILD)/flags.stamp

.PHONY: firmware firmware-test fw-flags-check fw-cxxflags
TEST_TARGETS += firmware-test firmware

# Rebuilds every object when the flags change (e.g. make firmware FW_BAUD=1000000).
fw-flags-check:
	@mkdir -p $(FW_BUILD)
	@echo '$(FW_CXXFLAGS)' | cmp -s - $(FW_STAMP) || echo '$(FW_CXXFLAGS)' > $(FW_STAMP)

$(FW_STAMP): fw-flags-check

# The compile flags, for tools that build firmware sources themselves (tests/hil/test_frame_avr.py).
fw-cxxflags:
	@echo '$(FW_CXXFLAGS)'

$(FW_BUILD)/obj/%.o: $(FW_DIR)/%.cpp $(FW_STAMP)
	@mkdir -p $(@D)
	avr-g++ $(FW_CXXFLAGS) -MMD -MP -c $< -o $@

-include $(FW_OBJS:.o=.d)

$(FW_BUILD)/firmware.elf: $(FW_OBJS)
	avr-g++ $(FW_LDFLAGS) $(FW_OBJS) -o $@ -lm

$(FW_BUILD)/firmware.hex: $(FW_BUILD)/firmware.elf
	avr-objcopy -O ihex -R .eeprom $< $@

firmware: setup $(FW_BUILD)/firmware.hex
	@avr-size -C --mcu=atmega328p $(FW_BUILD)/firmware.elf
	@$(PY) $(FW_DIR)/tools/check_size.py $(FW_BUILD)/firmware.elf

firmware-test: setup
	@$(PY) hardware/gen_pins.py --check
	@$(PY) $(FW_DIR)/tools/check_sources.py --flags "$(subst -DJAMRIG_BAUD=$(FW_BAUD)UL,-DJAMRIG_BAUD=115200UL,$(FW_PROJECT_FLAGS))"
	@cmake -S $(FW_DIR)/test -B $(FW_NATIVE) -DCMAKE_BUILD_TYPE=Release > /dev/null
	@cmake --build $(FW_NATIVE) -j2 -- --no-print-directory
	@$(FW_NATIVE)/firmware_tests --gtest_brief=1
	@$(PY) -m pytest -q -p no:cacheprovider $(FW_DIR)/tools/test_tools.py

# Runs the image in simavr (needs Debian's simavr and libsimavr-dev; the HIL suite in tests/hil is
# the full test): boot, replies, homing, exact step counts, 500 Hz telemetry, stack and pass time.
.PHONY: firmware-probe
firmware-probe: firmware
	@$(PY) $(FW_DIR)/tools/probe.py $(FW_BUILD)/firmware.elf
