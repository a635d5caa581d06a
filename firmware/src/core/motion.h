// Trapezoidal motion: the planned profile (pure integer arithmetic) and the controller that retimes the step
// generator. Rates are in half-steps per second (`_hps`, 0.5 steps/s resolution: the step interval 2e9 / rate ns
// is exact to the nanosecond's rounding), accelerations in steps/s^2; no floating point, so the AVR image
// carries no float library.
#pragma once
#include <stdint.h>

#include "hal.h"

namespace jamrig {
namespace core {

// The trapezoid of one move of `steps` steps; accel + cruise + decel == steps exactly.
struct Trapezoid {
  uint32_t steps;
  uint32_t accel_steps;
  uint32_t cruise_steps;
  uint32_t decel_steps;
  uint32_t peak_rate_hps;  // rate reached (v_max, or lower for a triangle)
};

// floor(sqrt(x)).
uint32_t isqrt32(uint32_t x);

// Plans a move from rest to rest with rate limit v_max_hps and acceleration accel (steps/s^2, at least 1);
// v_max_hps within [kMinStepRateHps, kMaxStepRateHps].
Trapezoid plan_trapezoid(uint32_t steps, uint32_t v_max_hps, uint32_t accel_steps_s2);

// Rate for the next step after `done` of `steps`: min(v_max, accelerating, decelerating), each parabola taken at
// the middle of the step, never below kMinStepRateHps.
uint32_t profile_rate_hps(uint32_t done, uint32_t steps, uint32_t v_max_hps, uint32_t accel_steps_s2);

// Drives one move through the HAL's step generator; update() retimes it from the steps left.
class Motion {
 public:
  // Starts a move to `target` steps. Clamps v_max to the step generator's range, accel to at least 1.
  void start(Hal& hal, int32_t target, uint32_t v_max_hps, uint32_t accel_steps_s2);
  void update(Hal& hal);  // once per control pass
  void stop(Hal& hal);    // immediate halt, no ramp
  bool active(Hal& hal) const { return active_ && hal.step_busy(); }
  bool moving_down() const { return down_; }
  int32_t target() const { return target_; }

 private:
  bool active_;
  bool down_;
  int32_t target_;
  uint32_t steps_;
  uint32_t v_max_hps_;
  uint32_t accel_;
  uint32_t cap_k_;          // half-steps from rest to v_max: v_max_hps^2 / 4a
  uint32_t ramp_steps_;     // steps to reach v_max from rest: v_max^2 / 2a
  uint32_t interval_ns_;    // the interval last given to the step generator
};

// Step interval in nanoseconds for a rate in half-steps/s (kMinStepRateHps at least).
uint32_t rate_to_interval_ns(uint32_t rate_hps);

}  // namespace core
}  // namespace jamrig
