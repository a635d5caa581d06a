// Trapezoidal profile planning and the step-generator retiming controller, in integers.
#include "motion.h"

#include "compiler.h"
#include "config.h"

namespace jamrig {
namespace core {

JAMRIG_NOINLINE uint32_t isqrt32(uint32_t x) {
  // the result has 16 bits: set them from the top while the square stays within x (a 16 x 16 multiply a bit,
  // the AVR's hardware MUL; about 600 cycles against 1100 for the shift-and-subtract form)
  uint16_t r = 0;
  for (uint16_t bit = 0x8000u; bit != 0; bit >>= 1) {
    uint16_t t = uint16_t(r | bit);
    if (uint32_t(t) * t <= x) r = t;
  }
  return r;
}

namespace {

// Half-steps k from rest beyond which the parabola v = sqrt(2 a (k / 2)) (in half-steps/s sqrt(4 a k)) is above
// v_max: v_max_hps^2 / 4a (v_max_hps <= 40000, so the square fits); half of it is the ramp's steps, v^2 / 2a.
uint32_t cap_half_steps(uint32_t v_max_hps, uint32_t accel) { return v_max_hps * v_max_hps / (4u * accel); }

// Rate on that parabola k half-steps from rest, capped at v_max_hps; below the cap 4 a k <= v_max_hps^2 fits
// 32 bits.
JAMRIG_NOINLINE uint32_t parabola_hps(uint32_t k, uint32_t cap_k, uint32_t v_max_hps, uint32_t accel) {
  if (k > cap_k) return v_max_hps;
  uint32_t v = isqrt32(4u * accel * k);
  return v < v_max_hps ? v : v_max_hps;
}

// The rate of the step after `done` of `steps`: the nearer end of the move decides (the parabolas from both ends
// share the acceleration, and the square root is monotone), at the middle of the step: done + 0.5 steps from
// the start, left - 0.5 from the end (at least 0.5).
uint32_t rate_at_hps(uint32_t done, uint32_t steps, uint32_t cap_k, uint32_t v_max_hps, uint32_t accel) {
  uint32_t left = steps > done ? steps - done : 0u;
  uint32_t k_up = 2u * done + 1u, k_down = left > 1u ? 2u * left - 1u : 1u;
  uint32_t v = parabola_hps(k_up < k_down ? k_up : k_down, cap_k, v_max_hps, accel);
  return v < kMinStepRateHps ? kMinStepRateHps : v;
}

}  // namespace

Trapezoid plan_trapezoid(uint32_t steps, uint32_t v_max_hps, uint32_t accel_steps_s2) {
  Trapezoid t;
  t.steps = steps;
  uint32_t cap_k = cap_half_steps(v_max_hps, accel_steps_s2);
  uint32_t ramp = cap_k / 2u;
  if (ramp > steps) ramp = steps;
  if (2u * ramp >= steps) {
    t.accel_steps = steps / 2u;
    t.decel_steps = steps - t.accel_steps;
    t.cruise_steps = 0;
    t.peak_rate_hps = parabola_hps(2u * t.accel_steps, cap_k, v_max_hps, accel_steps_s2);
  } else {
    t.accel_steps = ramp;
    t.decel_steps = ramp;
    t.cruise_steps = steps - 2u * ramp;
    t.peak_rate_hps = v_max_hps;
  }
  return t;
}

uint32_t profile_rate_hps(uint32_t done, uint32_t steps, uint32_t v_max_hps, uint32_t accel_steps_s2) {
  return rate_at_hps(done, steps, cap_half_steps(v_max_hps, accel_steps_s2), v_max_hps, accel_steps_s2);
}

uint32_t rate_to_interval_ns(uint32_t rate_hps) {
  if (rate_hps < kMinStepRateHps) rate_hps = kMinStepRateHps;
  return 2000000000u / rate_hps;
}

void Motion::start(Hal& hal, int32_t target, uint32_t v_max_hps, uint32_t accel_steps_s2) {
  int32_t pos = hal.step_position();
  target_ = target;
  down_ = target > pos;
  steps_ = uint32_t(down_ ? target - pos : pos - target);
  v_max_hps_ = v_max_hps > kMaxStepRateHps ? kMaxStepRateHps
                                           : (v_max_hps < kMinStepRateHps ? kMinStepRateHps : v_max_hps);
  accel_ = accel_steps_s2 < 1u ? 1u : accel_steps_s2;
  active_ = steps_ > 0;
  if (!active_) return;
  cap_k_ = cap_half_steps(v_max_hps_, accel_);
  ramp_steps_ = cap_k_ / 2u;
  interval_ns_ = rate_to_interval_ns(rate_at_hps(0, steps_, cap_k_, v_max_hps_, accel_));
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
    uint32_t cruise = rate_to_interval_ns(v_max_hps_);
    if (cruise == interval_ns_) return;
    interval_ns_ = cruise;
  } else {
    interval_ns_ = rate_to_interval_ns(rate_at_hps(done, steps_, cap_k_, v_max_hps_, accel_));
  }
  hal.step_set_interval(interval_ns_);
}

void Motion::stop(Hal& hal) {
  hal.step_stop();
  active_ = false;
}

}  // namespace core
}  // namespace jamrig
