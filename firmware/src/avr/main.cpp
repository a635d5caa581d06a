// Firmware entry point (bare avr-libc): init, then the non-blocking control loop under the watchdog.
#include <avr/interrupt.h>
#include <avr/wdt.h>

#include "../core/device.h"
#include "adc.h"
#include "board.h"
#include "clock.h"
#include "stepper.h"

namespace {
jamrig::avr::UnoHal g_hal;
jamrig::core::Device g_device;  // zero-initialised (.bss); begin() sets it up
}  // namespace

// A call through an unset virtual slot cannot happen; should it, let the watchdog reset the board.
extern "C" void __cxa_pure_virtual() {
  cli();
  wdt_enable(WDTO_15MS);
  for (;;) {
  }
}

// The sampling interrupt: a sample when one is due, then the alarm for the next. Interrupts are
// enabled inside it (ISR_NOBLOCK) so the step compare and the UART are not held up by a sample.
ISR(TIMER0_COMPA_vect, ISR_NOBLOCK) {
  g_device.sample_tick(jamrig::avr::micros(), jamrig::avr::stepper_position(), jamrig::avr::stepper_busy());
  jamrig::avr::clock_alarm_at(g_device.next_sample_us());
}

int main() {
  g_hal.init();
  sei();
  g_device.begin(g_hal, jamrig::avr::micros(), jamrig::avr::reset_flags());
  jamrig::avr::clock_alarm_at(g_device.next_sample_us());
  jamrig::avr::clock_alarm_enable(true);
  wdt_enable(WDTO_120MS);
  for (;;) {
    jamrig::avr::adc_poll();
    g_device.poll(jamrig::avr::micros());
    g_hal.set_led(g_device.state() == jamrig::proto::State::faulted);
    wdt_reset();
  }
}
