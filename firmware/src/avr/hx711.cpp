// HX711 driver: polled DOUT, a bounded burst of 25 clock pulses (SCK high stays far below 60 us).
#include "hx711.h"

#include "pins.h"

namespace jamrig {
namespace avr {

void hx711_init() {
  JR_INPUT(HX711_DOUT, false);
  JR_OUTPUT(HX711_SCK);
  JR_SET(HX711_SCK, false);
  JR_OUTPUT(HX711_RATE);
  JR_SET(HX711_RATE, true);
}

bool hx711_ready() { return JR_READ(HX711_DOUT) ? true : false; }

int32_t hx711_read() {
  uint32_t v = 0;
  for (uint8_t i = 0; i < board::kHx711ReadPulses; ++i) {
    JR_SET(HX711_SCK, true);
    __builtin_avr_delay_cycles(8);  // 0.5 us: DOUT settles within 0.1 us of the rising edge
    bool bit = (JR_PINREG(HX711_DOUT) & JR_MASK(HX711_DOUT)) != 0;
    JR_SET(HX711_SCK, false);
    __builtin_avr_delay_cycles(8);
    if (i < 24) v = (v << 1) | (bit ? 1u : 0u);
  }
  if (v & 0x800000UL) v |= 0xFF000000UL;
  return int32_t(v);
}

void hx711_set_fast(bool fast) { JR_SET(HX711_RATE, fast); }

}  // namespace avr
}  // namespace jamrig
