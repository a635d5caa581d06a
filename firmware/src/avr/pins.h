// AVR pin access from the generated pin map: port/ddr/pin registers and logical set/read by name.
#pragma once
#include <avr/io.h>

#include "../board/board_gen.h"

#define JR_CAT(a, b) a##b
#define JR_XCAT(a, b) JR_CAT(a, b)
#define JR_PORT(name) JR_XCAT(PORT, JAMRIG_PIN_##name##_PORT)
#define JR_DDR(name) JR_XCAT(DDR, JAMRIG_PIN_##name##_PORT)
#define JR_PINREG(name) JR_XCAT(PIN, JAMRIG_PIN_##name##_PORT)
#define JR_MASK(name) uint8_t(1u << JAMRIG_PIN_##name##_BIT)

// Drives an output to its logical state (true = on / open / enabled), honouring the polarity.
#define JR_SET(name, on)                                           \
  do {                                                             \
    if (bool(on) != bool(JAMRIG_PIN_##name##_ACTIVE_LOW))          \
      JR_PORT(name) |= JR_MASK(name);                              \
    else                                                           \
      JR_PORT(name) &= uint8_t(~JR_MASK(name));                    \
  } while (0)

// Reads an input's logical state (true = closed / active / ready).
#define JR_READ(name) \
  (((JR_PINREG(name) & JR_MASK(name)) != 0) != bool(JAMRIG_PIN_##name##_ACTIVE_LOW))

#define JR_OUTPUT(name) (JR_DDR(name) |= JR_MASK(name))
#define JR_INPUT(name, pullup)                    \
  do {                                            \
    JR_DDR(name) &= uint8_t(~JR_MASK(name));      \
    if (pullup)                                   \
      JR_PORT(name) |= JR_MASK(name);             \
    else                                          \
      JR_PORT(name) &= uint8_t(~JR_MASK(name));   \
  } while (0)
