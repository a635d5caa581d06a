// Microsecond clock from Timer0 overflows (4 us resolution, wraps every 71.6 min like the protocol's t_us),
// and the sampling alarm on the same timer's compare unit A.
#pragma once
#include <stdint.h>

namespace jamrig {
namespace avr {

void clock_init();
uint32_t micros();

// The sampling alarm: Timer0's compare-match A interrupt (ISR in main.cpp) at the next time whose
// 4 us count matches `at_us` (within 1024 us; an alarm further out fires early and finds nothing
// due). clock_alarm_enable() masks or unmasks it; a match while masked is kept pending.
void clock_alarm_at(uint32_t at_us);
void clock_alarm_enable(bool on);

}  // namespace avr
}  // namespace jamrig
