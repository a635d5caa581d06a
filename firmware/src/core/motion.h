// Trapezoidal motion: the planned profile (pure arithmetic) and the controller that retimes the step generator.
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
  float peak_rate;  // steps/s reached (v_max, or lower for a triangle)
};

// Plans a move from rest to rest with rate limit v_max (steps/s) and acceleration a (steps/s^2).
Trapezoid plan_trapezoid(uint32_t steps, float v_max, float accel);

// Rate (steps/s) for the next step after `done` of `steps`: min(v_max, accelerating, decelerating).
float profile_rate(uint32_t done, uint32_t steps, float v_max, float accel);

// Drives one move through the HAL's step generator; update() retimes it from the steps left.
class Motion {
 public:
  // Starts a move to `target` steps. Clamps v_max to the step generator's range.
  void start(Hal& hal, int32_t target, float v_max, float accel);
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
  float v_max_;
  float accel_;
  uint32_t ramp_steps_;     // steps to reach v_max from rest: v_max^2 / 2a
  uint32_t interval_ns_;    // the interval last given to the step generator
};

// Step interval in nanoseconds for a rate in steps/s.
uint32_t rate_to_interval_ns(float rate);

}  // namespace core
}  // namespace jamrig
