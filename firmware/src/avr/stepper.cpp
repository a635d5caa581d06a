// Timer1 (CTC, clk/8 = 0.5 us ticks) step interrupt: one STEP pulse per interval, long intervals in chunks.
#include "stepper.h"

#include <avr/interrupt.h>
#include <avr/io.h>

#include "pins.h"

namespace {
volatile bool g_busy = false;
volatile bool g_down = false;
volatile uint32_t g_remaining = 0;
volatile int32_t g_position = 0;
volatile uint32_t g_interval_ticks = 100;
volatile uint32_t g_ticks_left = 0;  // ticks still to wait after the current compare period

// Loads the next compare period: chunks of 32768 ticks while more than 65535 remain, so the
// last period is never shorter than the ISR needs to reprogram OCR1A.
inline void load_period(uint32_t ticks) {
  uint16_t chunk;
  if (ticks > 65535UL) {
    chunk = 32768U;
    g_ticks_left = ticks - 32768UL;
  } else {
    chunk = uint16_t(ticks);
    g_ticks_left = 0;
  }
  OCR1A = uint16_t(chunk - 1U);
}

inline uint32_t ns_to_ticks(uint32_t ns) {
  uint32_t t = ns / 500UL;
  return t < 64UL ? 64UL : t;  // 32 us floor: far below the 50 us of the core's fastest rate
}
}  // namespace

ISR(TIMER1_COMPA_vect) {
  if (g_ticks_left > 0) {
    load_period(g_ticks_left);
    return;
  }
  JR_SET(STEP, true);
  g_position = g_position + (g_down ? 1 : -1);
  uint32_t left = g_remaining - 1;
  g_remaining = left;
  if (left == 0) {
    TCCR1B = 0;
    g_busy = false;
  } else {
    load_period(g_interval_ticks);
  }
  __builtin_avr_delay_cycles(24);  // STEP high >= 2 us in all (DRV8825 needs 1.9 us)
  JR_SET(STEP, false);
}

namespace jamrig {
namespace avr {

void stepper_init() {
  JR_OUTPUT(STEP);
  JR_OUTPUT(DIR);
  JR_SET(STEP, false);
  TCCR1A = 0;
  TCCR1B = 0;
  TIMSK1 = _BV(OCIE1A);
}

void stepper_start(bool down, uint32_t steps, uint32_t interval_ns) {
  uint8_t sreg = SREG;
  cli();
  TCCR1B = 0;
  if (steps == 0) {
    g_busy = false;
    g_remaining = 0;
    SREG = sreg;
    return;
  }
  JR_SET(DIR, down);
  g_down = down;
  g_remaining = steps;
  g_interval_ticks = ns_to_ticks(interval_ns);
  TCNT1 = 0;
  load_period(g_interval_ticks);
  TIFR1 = _BV(OCF1A);
  g_busy = true;
  TCCR1B = _BV(WGM12) | _BV(CS11);  // CTC on OCR1A, clk/8
  SREG = sreg;
}

void stepper_set_interval(uint32_t interval_ns) {
  uint32_t t = ns_to_ticks(interval_ns);
  uint8_t sreg = SREG;
  cli();
  g_interval_ticks = t;
  SREG = sreg;
}

void stepper_stop() {
  uint8_t sreg = SREG;
  cli();
  TCCR1B = 0;
  g_busy = false;
  g_remaining = 0;
  g_ticks_left = 0;
  SREG = sreg;
}

bool stepper_busy() { return g_busy; }

uint32_t stepper_remaining() {
  uint8_t sreg = SREG;
  cli();
  uint32_t r = g_remaining;
  SREG = sreg;
  return r;
}

int32_t stepper_position() {
  uint8_t sreg = SREG;
  cli();
  int32_t p = g_position;
  SREG = sreg;
  return p;
}

void stepper_set_position(int32_t p) {
  uint8_t sreg = SREG;
  cli();
  g_position = p;
  SREG = sreg;
}

}  // namespace avr
}  // namespace jamrig
