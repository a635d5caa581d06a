// Non-blocking ADC of the vacuum sensor: one conversion started per poll, four averaged, result in mV.
#pragma once
#include <stdint.h>

namespace jamrig {
namespace avr {

void adc_init();
void adc_poll();       // collects a finished conversion and starts the next one
uint16_t adc_mv();     // latest average in millivolts (AVcc reference)

}  // namespace avr
}  // namespace jamrig
