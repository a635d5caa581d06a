// Microsecond clock from Timer0 overflows (4 us resolution, wraps every 71.6 min like the protocol's t_us).
#pragma once
#include <stdint.h>

namespace jamrig {
namespace avr {

void clock_init();
uint32_t micros();

}  // namespace avr
}  // namespace jamrig
