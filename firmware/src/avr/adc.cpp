// ADC driver: AVcc reference, clk/128 (125 kHz, 104 us per conversion), polled, 4-sample average. The
// conversion-complete interrupt has an empty vector: it only wakes the control loop from its idle sleep, so a
// reading is taken as soon as it is ready (the over-vacuum trip waits for no timer).
#include "adc.h"

#include <avr/interrupt.h>
#include <avr/io.h>

#include "pins.h"

namespace {
uint16_t g_sum = 0;
uint8_t g_n = 0;
uint16_t g_mv = jamrig::board::kVacuumMvAtZero;
}  // namespace

EMPTY_INTERRUPT(ADC_vect);

namespace jamrig {
namespace avr {

void adc_init() {
  ADMUX = _BV(REFS0) | (JAMRIG_PIN_VACUUM_SENSOR_ADC & 0x0F);
  DIDR0 = uint8_t(1u << JAMRIG_PIN_VACUUM_SENSOR_ADC);
  ADCSRA = _BV(ADEN) | _BV(ADIE) | _BV(ADPS2) | _BV(ADPS1) | _BV(ADPS0) | _BV(ADSC);
}

void adc_poll() {
  if (ADCSRA & _BV(ADSC)) return;  // still converting
  g_sum = uint16_t(g_sum + ADC);
  if (++g_n == 4) {
    // mV = counts * Vref / 2^bits, averaged over 4 (4 * 1023 * 5000 fits in 32 bits).
    g_mv = uint16_t((uint32_t(g_sum) * board::kAdcRefMv) >> (board::kAdcBits + 2));
    g_sum = 0;
    g_n = 0;
  }
  ADCSRA |= _BV(ADSC);
}

uint16_t adc_mv() { return g_mv; }

}  // namespace avr
}  // namespace jamrig
