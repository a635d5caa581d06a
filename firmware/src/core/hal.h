// Hardware interface of the portable core: every pin, sensor, step generator and serial queue it uses.
#pragma once
#include <stdint.h>

namespace jamrig {
namespace core {

// Reset causes the board reports at start-up (bits, portable copies of the AVR's MCUSR flags).
namespace reset_cause {
constexpr uint8_t power_on = 1u << 0;
constexpr uint8_t external = 1u << 1;
constexpr uint8_t brown_out = 1u << 2;
constexpr uint8_t watchdog = 1u << 3;
}  // namespace reset_cause

// The board behind the core. Every call returns at once (no blocking waits).
class Hal {
 public:
  // Outputs, in logical terms (the board maps them to pin levels and polarities).
  virtual void set_pump(bool on) = 0;
  virtual void set_valve(bool open) = 0;
  virtual void set_vent(bool open) = 0;
  virtual void set_motor_enable(bool on) = 0;
  virtual void set_hx711_fast(bool fast) = 0;  // HX711 RATE pin: true 80 Hz, false 10 Hz

  // Step generator (a timer interrupt on the AVR). It makes exactly `steps` steps in direction
  // `down` (position += 1 per step down, -= 1 per step up), one every `interval_ns`, then stops.
  virtual void step_start(bool down, uint32_t steps, uint32_t interval_ns) = 0;
  virtual void step_set_interval(uint32_t interval_ns) = 0;  // applies from the next step
  virtual void step_stop() = 0;                               // halts at once
  virtual bool step_busy() = 0;
  virtual uint32_t step_remaining() = 0;
  virtual int32_t step_position() = 0;
  virtual void step_set_position(int32_t position) = 0;

  // Sensors.
  virtual uint16_t vacuum_mv() = 0;  // vacuum sensor output in millivolts
  virtual bool hx711_ready() = 0;    // DOUT low: a conversion waits
  virtual int32_t hx711_read() = 0;  // clocks it out (25 pulses: channel A, gain 128), sign-extended
  virtual bool limit_top() = 0;      // true while the top switch is closed
  virtual bool estop() = 0;          // true while the emergency stop is active

  // Holds back (true) or lets run (false) the sampling interrupt that calls Device::sample_tick();
  // a sample falling due meanwhile is taken when it runs again. No-op where nothing interrupts.
  virtual void sampling_pause(bool pause) = 0;

  // Serial byte queues.
  virtual int16_t rx_byte() = 0;     // next received byte, or -1
  virtual uint16_t tx_free() = 0;    // room in the transmit queue
  virtual void tx_write(const uint8_t* data, uint16_t n) = 0;  // n <= tx_free()

 protected:
  ~Hal() = default;
};

}  // namespace core
}  // namespace jamrig
