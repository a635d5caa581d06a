// Bit-banged HX711: ready when DOUT is low, then 25 SCK pulses (channel A, gain 128), about 60 us.
#pragma once
#include <stdint.h>

namespace jamrig {
namespace avr {

void hx711_init();
bool hx711_ready();
int32_t hx711_read();  // sign-extended 24-bit conversion
void hx711_set_fast(bool fast);

}  // namespace avr
}  // namespace jamrig
