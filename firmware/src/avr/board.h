// The Uno board behind the core's Hal: pins, step interrupt, ADC, HX711, UART, reset cause.
#pragma once
#include <stdint.h>

#include "../core/hal.h"

namespace jamrig {
namespace avr {

class UnoHal final : public core::Hal {
 public:
  void init();  // every pin in its safe level first, then the peripherals
  void set_pump(bool on) override;
  void set_valve(bool open) override;
  void set_vent(bool open) override;
  void set_motor_enable(bool on) override;
  void set_hx711_fast(bool fast) override;
  void step_start(bool down, uint32_t steps, uint32_t interval_ns) override;
  void step_set_interval(uint32_t interval_ns) override;
  void step_stop() override;
  bool step_busy() override;
  uint32_t step_remaining() override;
  int32_t step_position() override;
  void step_set_position(int32_t position) override;
  uint16_t vacuum_mv() override;
  bool hx711_ready() override;
  int32_t hx711_read() override;
  bool limit_top() override;
  bool estop() override;
  void sampling_pause(bool pause) override;
  int16_t rx_byte() override;
  uint16_t tx_free() override;
  void tx_write(const uint8_t* data, uint16_t n) override;
  void set_led(bool on);
};

// The reset cause saved from MCUSR before main() (core::reset_cause bits).
uint8_t reset_flags();

}  // namespace avr
}  // namespace jamrig
