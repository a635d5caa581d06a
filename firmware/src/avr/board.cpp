// UnoHal: maps the core's logical I/O onto the generated pin map and the AVR drivers.
#include "board.h"

#include <avr/io.h>
#include <avr/wdt.h>

#include "adc.h"
#include "clock.h"
#include "hx711.h"
#include "pins.h"
#include "stepper.h"
#include "uart.h"

namespace {
uint8_t g_mcusr __attribute__((section(".noinit")));
}

// Runs before main(): keep the reset cause and stop a watchdog that survived the reset.
extern "C" void jamrig_save_reset_cause() __attribute__((naked, used, section(".init3")));
extern "C" void jamrig_save_reset_cause() {
  g_mcusr = MCUSR;
  MCUSR = 0;
  wdt_disable();
}

namespace jamrig {
namespace avr {

uint8_t reset_flags() {
  uint8_t f = 0;
  if (g_mcusr & _BV(PORF)) f |= core::reset_cause::power_on;
  if (g_mcusr & _BV(EXTRF)) f |= core::reset_cause::external;
  if (g_mcusr & _BV(BORF)) f |= core::reset_cause::brown_out;
  if (g_mcusr & _BV(WDRF)) f |= core::reset_cause::watchdog;
  return f;
}

void UnoHal::init() {
  // Safe levels before the pins become outputs: pump off, valve closed, vent open, driver off.
  set_pump(false);
  set_valve(false);
  set_vent(true);
  set_motor_enable(false);
  set_led(false);
  JR_OUTPUT(PUMP);
  JR_OUTPUT(VALVE);
  JR_OUTPUT(VENT);
  JR_OUTPUT(MOTOR_ENABLE);
  JR_OUTPUT(LED);
  JR_INPUT(LIMIT_TOP, true);
  JR_INPUT(ESTOP, true);
  clock_init();
  stepper_init();
  uart_init();
  adc_init();
  hx711_init();
}

void UnoHal::set_pump(bool on) { JR_SET(PUMP, on); }
void UnoHal::set_valve(bool open) { JR_SET(VALVE, open); }
void UnoHal::set_vent(bool open) { JR_SET(VENT, open); }
void UnoHal::set_motor_enable(bool on) { JR_SET(MOTOR_ENABLE, on); }
void UnoHal::set_hx711_fast(bool fast) { hx711_set_fast(fast); }
void UnoHal::set_led(bool on) { JR_SET(LED, on); }

void UnoHal::step_start(bool down, uint32_t steps, uint32_t interval_ns) {
  stepper_start(down, steps, interval_ns);
}
void UnoHal::step_set_interval(uint32_t interval_ns) { stepper_set_interval(interval_ns); }
void UnoHal::step_stop() { stepper_stop(); }
bool UnoHal::step_busy() { return stepper_busy(); }
uint32_t UnoHal::step_remaining() { return stepper_remaining(); }
int32_t UnoHal::step_position() { return stepper_position(); }
void UnoHal::step_set_position(int32_t position) { stepper_set_position(position); }

uint16_t UnoHal::vacuum_mv() { return adc_mv(); }
bool UnoHal::hx711_ready() { return avr::hx711_ready(); }
int32_t UnoHal::hx711_read() { return avr::hx711_read(); }
bool UnoHal::limit_top() { return JR_READ(LIMIT_TOP); }

bool UnoHal::estop() {
#ifdef JAMRIG_ESTOP
  return JR_READ(ESTOP);
#else
  return false;
#endif
}

int16_t UnoHal::rx_byte() { return uart_read(); }
uint16_t UnoHal::tx_free() { return uart_tx_free(); }
void UnoHal::sampling_pause(bool pause) { clock_alarm_enable(!pause); }
void UnoHal::tx_write(const uint8_t* data, uint16_t n) { uart_write(data, n); }

}  // namespace avr
}  // namespace jamrig
