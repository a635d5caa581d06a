// Vacuum: sensor conversion (mV to Pa), the pump/valve/vent regulator with hysteresis, and bounded waits.
#pragma once
#include <stdint.h>

namespace jamrig {
namespace core {

// Vacuum below ambient in Pa from the sensor's output in mV (board_gen.h's transfer function).
int32_t vacuum_pa_from_mv(uint16_t mv);
// True when the sensor output lies outside the range a working sensor can produce.
bool vacuum_sensor_out_of_range(uint16_t mv);

struct ValveOutputs {
  bool pump;
  bool valve;
  bool vent;
};

// Bang-bang regulator with a hysteresis band of +-tolerance/2 around the target.
// Target 0 vents: pump off, valve closed, vent open.
class VacuumRegulator {
 public:
  void set_target(uint32_t target_pa) { target_ = target_pa; }
  uint32_t target() const { return target_; }
  // Computes the outputs for this pass from the measured vacuum.
  ValveOutputs update(int32_t vacuum_pa, uint16_t tolerance_pa);
  // True when the target is reached: |vacuum - target| <= tolerance (the regulator's hysteresis
  // band of +-tolerance/2 lies inside it, so a pass of overshoot still counts as reached).
  bool within(int32_t vacuum_pa, uint16_t tolerance_pa) const;

 private:
  uint32_t target_;
  bool pumping_;
};

// A wait bounded by a timeout: started at `start_us`, it times out after `limit_ms`.
class Deadline {
 public:
  void start(uint32_t now_us, uint32_t limit_ms) {
    start_us_ = now_us;
    limit_us_ = limit_ms * 1000u;
  }
  bool expired(uint32_t now_us) const { return uint32_t(now_us - start_us_) >= limit_us_; }
  uint32_t elapsed_ms(uint32_t now_us) const { return uint32_t(now_us - start_us_) / 1000u; }

 private:
  uint32_t start_us_;
  uint32_t limit_us_;
};

}  // namespace core
}  // namespace jamrig
