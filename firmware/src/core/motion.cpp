// Trapezoidal profile planning and the step-generator retiming controller.
#include "motion.h"

#include <math.h>

#include "config.h"

namespace jamrig {
namespace core {

Trapezoid plan_trapezoid(uint32_t steps, float v_max, float accel) {
  Trapezoid t;
  t.steps = steps;
  // Steps needed to reach v_max from rest: v^2 / (2a).
  float ramp = v_max * v_max / (2.0f * accel);
  uint32_t ramp_steps = ramp >= float(steps) ? steps : uint32_t(ramp);
  if (2u * ramp_steps >= steps) {
    t.accel_steps = steps / 2u;
    t.decel_steps = steps - t.accel_steps;
    t.cruise_steps = 0;
    float peak = sqrtf(2.0f * accel * float(t.accel_steps));
    t.peak_rate = peak < v_max ? peak : v_max;
  } else {
    t.accel_steps = ramp_steps;
    t.decel_steps = ramp_steps;
    t.cruise_steps = steps - 2u * ramp_steps;
    t.peak_rate = v_max;
  }
  return t;
}

float profile_rate(uint32_t done, uint32_t steps, float v_max, float accel) {
  uint32_t left = steps > done ? steps - done : 0u;
  // Rate at the middle of the next step on the accelerating and decelerating parabolas.
  float up = sqrtf(2.0f * accel * (float(done) + 0.5f));
  float down = sqrtf(2.0f * accel * (float(left) - 0.5f > 0.5f ? float(left) - 0.5f : 0.5f));
  float v = v_max;
  if (up < v) v = up;
  if (down < v) v = down;
  if (v < kMinStepRate) v = kMinStepRate;
  return v;
}

uint32_t rate_to_interval_ns(float rate) {
  if (rate < kMinStepRate) rate = kMinStepRate;
  return uint32_t(1.0e9f / rate);
}

void Motion::start(Hal& hal, int32_t target, float v_max, float accel) {
  int32_t pos = hal.step_position();
  target_ = target;
  down_ = target > pos;
  steps_ = uint32_t(down_ ? target - pos : pos - target);
  v_max_ = v_max > kMaxStepRate ? kMaxStepRate : (v_max < kMinStepRate ? kMinStepRate : v_max);
  accel_ = accel < 1.0f ? 1.0f : accel;
  active_ = steps_ > 0;
  if (!active_) return;
  float ramp = v_max_ * v_max_ / (2.0f * accel_);
  ramp_steps_ = ramp > 4.0e9f ? 0xFFFFFFFFu : uint32_t(ramp);
  interval_ns_ = rate_to_interval_ns(profile_rate(0, steps_, v_max_, accel_));
  hal.step_start(down_, steps_, interval_ns_);
}

void Motion::update(Hal& hal) {
  if (!active_) return;
  if (!hal.step_busy()) {
    active_ = false;
    return;
  }
  uint32_t left = hal.step_remaining();
  uint32_t done = steps_ - left;
  // Cruising (both parabolas above v_max): the interval stands, no square roots this pass.
  if (done > ramp_steps_ && left > ramp_steps_ + 1u) {
    uint32_t cruise = rate_to_interval_ns(v_max_);
    if (cruise == interval_ns_) return;
    interval_ns_ = cruise;
  } else {
    interval_ns_ = rate_to_interval_ns(profile_rate(done, steps_, v_max_, accel_));
  }
  hal.step_set_interval(interval_ns_);
}

void Motion::stop(Hal& hal) {
  hal.step_stop();
  active_ = false;
}

}  // namespace core
}  // namespace jamrig
