// Firmware entry point (bare avr-libc): init, then the non-blocking control loop under the watchdog.
#include <avr/interrupt.h>
#include <avr/sleep.h>
#include <avr/wdt.h>

#include "../core/device.h"
#include "adc.h"
#include "board.h"
#include "clock.h"
#include "stepper.h"
#include "uart.h"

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
  set_sleep_mode(SLEEP_MODE_IDLE);  // timers, UART and ADC keep running
  for (;;) {
    jamrig::avr::adc_poll();
    g_device.poll(jamrig::avr::micros());
    g_hal.set_led(g_device.state() == jamrig::proto::State::faulted);
    wdt_reset();
    // Idle until the next interrupt: the clock's overflow and the sample alarm each come once per
    // 1.024 ms, steps and bytes more often, so polled inputs are seen within a millisecond. A byte
    // that arrived during this pass is handled first (checked with interrupts off: sei delays the
    // next interrupt past sleep). Idle saves power and lets an emulator skip the idle cycles.
    cli();
    if (!jamrig::avr::uart_rx_pending()) {
      sleep_enable();
      sei();
      sleep_cpu();
      sleep_disable();
    }
    sei();
  }
}
