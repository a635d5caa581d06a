// Timer1 CTC (mode 4, TOP = OCR1A, clk/8 = 0.5 us ticks): the STEP pulse is the OC1A (PB1/D9)
// compare output, so both its edges come from the timer hardware and wait for no interrupt.
//
// Each step is two compare periods: a low phase ending in "set OC1A on compare" (the rising edge)
// and a high phase ending in "clear OC1A on compare" (the falling edge). The compare interrupt
// after each edge only counts the step (at the rising edge) and loads the length and edge kind of
// the period now running: in CTC mode OCR1A is not buffered, so the new TOP applies to this
// period as long as the counter has not passed it (the interrupt runs a few ticks in, the
// shortest period is 32 ticks). Low phases above 65535 ticks run as 32768-tick chunks with OC1A
// disconnected (the pin then reads PORTB1 = low). Fast PWM mode 14 (TOP = ICR1) would need one
// interrupt per step, but simavr 1.6 applies an ICR1 write only when the mode or clock bits
// change (it restarts the period there), so its step periods could not be checked in the HIL runs.
#include "stepper.h"

#include <avr/interrupt.h>
#include <avr/io.h>

#include "pins.h"

static_assert(JAMRIG_PIN_STEP_BIT == 1 && !JAMRIG_PIN_STEP_ACTIVE_LOW,
              "STEP must be OC1A (PB1, D9, active high): hardware/pins.toml");

namespace {
constexpr uint16_t kMaxHighTicks = 40;  // STEP high 20 us (half the period when shorter; >= 16 us)
constexpr uint8_t kComOff = 0;                               // OC1A disconnected: pin = PORTB1 = low
constexpr uint8_t kComSet = _BV(COM1A1) | _BV(COM1A0);       // set OC1A at the compare: rising edge
constexpr uint8_t kComClear = _BV(COM1A1);                   // clear OC1A at the compare: falling edge
constexpr uint8_t kTccr1bRun = _BV(WGM12) | _BV(CS11);       // CTC on OCR1A, clk/8

volatile bool g_busy = false;
volatile bool g_high = false;  // STEP is high: the running period ends with the falling edge
volatile bool g_last = false;  // the pulse now high is the move's last step
volatile int8_t g_dir = 1;     // +1 down, -1 up
volatile uint32_t g_remaining = 0;
volatile int32_t g_position = 0;
volatile uint32_t g_ticks_left = 0;  // low-phase ticks still to load after the running chunk
// The step interval split into the two phases (main context computes them, the interrupt copies).
volatile uint16_t g_high_top = 19;   // high phase, OCR1A value
volatile uint32_t g_low_ticks = 80;  // low phase, ticks

// An interval (32 us floor: far below the 50 us of the core's fastest rate) split into the phases.
struct Phases {
  uint16_t high_top;
  uint32_t low_ticks;
};

// Computed before interrupts are turned off: the division takes some 40 us, during which a 1 Mbaud UART
// would lose four byte times and the line its streaming headroom.
inline Phases phases_of(uint32_t ns) {
  uint32_t iv = ns / 500UL;
  if (iv < 64UL) iv = 64UL;
  uint16_t high = iv / 2U > kMaxHighTicks ? kMaxHighTicks : uint16_t(iv / 2U);
  return Phases{uint16_t(high - 1U), iv - high};
}

inline void set_phases(const Phases& p) {
  g_high_top = p.high_top;
  g_low_ticks = p.low_ticks;
}

// Sets the running period's TOP (the counter is a few ticks into it: the interrupt runs long
// before the 32-tick shortest period ends), then the action at its end. The order matters in
// simavr 1.6: an OCR1A write reconfigures the timer and can replay the compare (its output action
// and flag) at once; with the old action still selected that replay leaves the pin as it is, and
// the flag is discarded (on the chip no compare can be pending here).
inline void set_period(uint16_t top, uint8_t com) {
  OCR1A = top;
  TIFR1 = _BV(OCF1A);
  TCCR1A = com;
}

// Loads the next low-phase chunk; the last one ends with the rising edge.
inline void load_low() {
  uint32_t left = g_ticks_left;
  uint16_t chunk;
  if (left > 65535UL) {
    chunk = 32768U;  // leaves more than 32767 ticks: the last chunk is never short
    left -= 32768UL;
  } else {
    chunk = uint16_t(left);
    left = 0;
  }
  g_ticks_left = left;
  set_period(uint16_t(chunk - 1U), left == 0 ? kComSet : kComOff);
}

// Stops the timer with the pin low and every emitted rising edge counted.
inline void halt() {
  if (TCCR1B != 0) {
    if (!g_high && (TIFR1 & _BV(OCF1A)) && TCCR1A == kComSet) {
      // A rising edge the interrupt has not counted yet.
      g_position = g_position + g_dir;
      if (g_remaining > 0) g_remaining = g_remaining - 1;
      g_high = true;
    }
    if (g_high) {  // end the pulse with a compare (at most 4 ticks from now)
      TCCR1A = kComClear;
      OCR1A = uint16_t(TCNT1 + 4U);
      TIFR1 = _BV(OCF1A);
      while (!(TIFR1 & _BV(OCF1A))) {
      }
    }
  }
  TCCR1B = 0;
  TCCR1A = 0;
  TIFR1 = _BV(OCF1A);
  g_high = false;
  g_busy = false;
}
}  // namespace

ISR(TIMER1_COMPA_vect) {
  if (g_high) {  // falling edge: the pulse has ended
    g_high = false;
    if (g_last) {
      TCCR1B = 0;
      TCCR1A = 0;
      g_busy = false;
      return;
    }
    uint32_t low = g_low_ticks;
    if (low <= 65535UL) {  // the whole low phase in one period (every rate above 30.5 steps/s)
      set_period(uint16_t(low - 1U), kComSet);
    } else {
      g_ticks_left = low;
      load_low();
    }
  } else if (g_ticks_left != 0) {  // a low chunk without an edge ended
    load_low();
  } else {  // rising edge: one step out
    g_position = g_position + g_dir;
    uint32_t left = g_remaining - 1U;
    g_remaining = left;
    g_last = left == 0;
    g_high = true;
    set_period(g_high_top, kComClear);
  }
}

namespace jamrig {
namespace avr {

void stepper_init() {
  JR_SET(STEP, false);  // PORTB1 low: the pin level whenever OC1A is disconnected
  JR_OUTPUT(STEP);
  JR_OUTPUT(DIR);
  TCCR1B = 0;
  TCCR1A = 0;
  TIMSK1 = _BV(OCIE1A);
}

void stepper_start(bool down, uint32_t steps, uint32_t interval_ns) {
  Phases ph = phases_of(interval_ns);
  uint8_t sreg = SREG;
  cli();
  halt();
  g_remaining = 0;
  if (steps == 0) {
    SREG = sreg;
    return;
  }
  JR_SET(DIR, down);
  g_dir = down ? 1 : -1;
  g_remaining = steps;
  g_last = false;
  set_phases(ph);
  // The first low phase starts now: the first step comes one interval after the start.
  g_high = false;
  g_ticks_left = g_low_ticks + g_high_top + 1U;
  TCNT1 = 0;
  load_low();
  TIFR1 = _BV(OCF1A);
  g_busy = true;
  TCCR1B = kTccr1bRun;
  SREG = sreg;
}

void stepper_set_interval(uint32_t interval_ns) {
  Phases ph = phases_of(interval_ns);
  uint8_t sreg = SREG;
  cli();
  set_phases(ph);
  SREG = sreg;
}

void stepper_stop() {
  uint8_t sreg = SREG;
  cli();
  halt();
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
