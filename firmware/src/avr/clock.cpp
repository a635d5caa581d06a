// Timer0 microsecond clock: prescaler 64 at 16 MHz, an overflow every 1024 us.
#include "clock.h"

#include <avr/interrupt.h>
#include <avr/io.h>

namespace {
volatile uint32_t g_overflows = 0;
}

ISR(TIMER0_OVF_vect) { g_overflows = g_overflows + 1; }

namespace jamrig {
namespace avr {

void clock_init() {
  TCCR0A = 0;
  TCCR0B = _BV(CS01) | _BV(CS00);  // clk/64: 4 us per count
  TIMSK0 = _BV(TOIE0);
}

uint32_t micros() {
  uint8_t sreg = SREG;
  cli();
  uint32_t ovf = g_overflows;
  uint8_t t = TCNT0;
  if ((TIFR0 & _BV(TOV0)) && t < 255) ++ovf;  // an overflow is pending but not yet counted
  SREG = sreg;
  return ((ovf << 8) | t) * 4u;
}

void clock_alarm_at(uint32_t at_us) { OCR0A = uint8_t(at_us >> 2); }

void clock_alarm_enable(bool on) {
  if (on) TIMSK0 |= _BV(OCIE0A);
  else TIMSK0 &= uint8_t(~_BV(OCIE0A));
}

}  // namespace avr
}  // namespace jamrig
