// Trapezoidal motion: planned step counts, executed step counts, speed and acceleration limits.
#include <gtest/gtest.h>

#include <cmath>

#include "../src/core/config.h"
#include "../src/core/motion.h"
#include "fake_rig.h"

using namespace jamrig;
using namespace jamrig::core;
using namespace jamrig::test;

TEST(Trapezoid, LongMoveHasAccelCruiseDecel) {
  Trapezoid t = plan_trapezoid(10000, 16000, 40000);  // 8000 steps/s
  EXPECT_EQ(t.accel_steps, 800u);                      // v^2 / 2a
  EXPECT_EQ(t.decel_steps, 800u);
  EXPECT_EQ(t.cruise_steps, 8400u);
  EXPECT_EQ(t.peak_rate_hps, 16000u);
}

TEST(Trapezoid, ShortMoveIsATriangle) {
  Trapezoid t = plan_trapezoid(1001, 16000, 40000);
  EXPECT_EQ(t.cruise_steps, 0u);
  EXPECT_EQ(t.accel_steps, 500u);
  EXPECT_EQ(t.decel_steps, 501u);
  EXPECT_NEAR(t.peak_rate_hps / 2.0, std::sqrt(2.0 * 40000 * 500), 1.0);
  EXPECT_LT(t.peak_rate_hps, 16000u);
}

TEST(Trapezoid, PhasesAlwaysSumToTheMove) {
  for (uint32_t steps : {1u, 2u, 3u, 17u, 799u, 800u, 1600u, 1601u, 123457u})
    for (uint32_t v : {1u, 20u, 1600u, 16000u, kMaxStepRateHps})
      for (uint32_t a : {1u, 100u, 40000u, 800000u, 20000000u}) {
        Trapezoid t = plan_trapezoid(steps, v, a);
        EXPECT_EQ(t.accel_steps + t.cruise_steps + t.decel_steps, steps) << steps << " " << v << " " << a;
        EXPECT_LE(t.peak_rate_hps, v);
      }
}

TEST(Trapezoid, ProfileRateFollowsTheParabolasToTheHalfStep) {
  const uint32_t n = 5000;
  for (uint32_t d = 0; d < n; d += 37) {
    uint32_t v = profile_rate_hps(d, n, 16000, 40000);
    EXPECT_LE(v, 16000u);
    EXPECT_GE(v, kMinStepRateHps);
    EXPECT_EQ(v, profile_rate_hps(n - 1 - d, n, 16000, 40000)) << d;  // symmetric
    // the rate at the middle of the step on v = sqrt(2 a x), in steps/s, within the half-step resolution
    double up = std::sqrt(2.0 * 40000 * (d + 0.5)), down = std::sqrt(2.0 * 40000 * (n - d - 0.5));
    EXPECT_NEAR(v / 2.0, std::min({8000.0, up, down}), 0.5) << d;
  }
  EXPECT_EQ(profile_rate_hps(2500, n, 16000, 40000), 16000u);
  // the extremes of the schema: 100 mm/s at 10000 steps/mm (clamped to the generator) and 2 m/s^2
  uint32_t a = um_accel_to_steps(2000000, 10000);
  EXPECT_EQ(a, 20000000u);
  for (uint32_t d : {0u, 1u, 9u, 10u, 11u, 500u})
    EXPECT_NEAR(profile_rate_hps(d, 1000, kMaxStepRateHps, a) / 2.0,
                std::min({20000.0, std::sqrt(2.0 * a * (d + 0.5)), std::sqrt(2.0 * a * (1000 - d - 0.5))}), 0.5)
        << d;
}

TEST(Trapezoid, IntegerSquareRootIsTheFloor) {
  for (uint32_t x : {0u, 1u, 2u, 3u, 4u, 15u, 16u, 17u, 99999u, 1600000000u, 4294967295u}) {
    uint32_t r = isqrt32(x);
    EXPECT_LE(uint64_t(r) * r, x) << x;
    EXPECT_GT((uint64_t(r) + 1) * (uint64_t(r) + 1), uint64_t(x)) << x;
  }
}

TEST(Units, RatesInMicrometresBecomeStepsWithoutOverflow) {
  EXPECT_EQ(um_speed_to_hps(5000, 400), 4000u);         // 5 mm/s at 400 steps/mm: 2000 steps/s
  EXPECT_EQ(um_accel_to_steps(100000, 400), 40000u);    // 100 mm/s^2
  EXPECT_EQ(um_speed_to_hps(1, 400), 0u);               // 0.4 steps/s rounds down (the move clamps it up)
  EXPECT_EQ(um_speed_to_hps(3, 400), 2u);               // 1.2 steps/s: 2.4 half-steps
  EXPECT_EQ(um_accel_to_steps(2000000, 10000), 20000000u);
  EXPECT_EQ(um_speed_to_hps(4294967295u, 10000), 4294967295u);  // saturates
  EXPECT_EQ(rate_to_interval_ns(kMaxStepRateHps), 50000u);
  EXPECT_EQ(rate_to_interval_ns(0), 2000000000u);  // below the slowest: 2 s per step
}

namespace {

// Homes, then records the steps of one MOVE.
struct MoveRun {
  Rig r;
  std::vector<uint64_t> t;
  void home() {
    r.cmd(proto::Home{});
    ASSERT_TRUE(r.run_until([&] { return r.dev.state() == proto::State::idle; }, 30000));
  }
  int32_t phys_before = 0;
  void move(int32_t um, uint32_t speed) {
    phys_before = r.hal.phys;
    r.hal.step_times_ns.clear();
    r.hal.record_steps = true;
    proto::Move m;
    m.target_um = um;
    m.speed_um_s = speed;
    ASSERT_EQ(r.cmd(m).id, proto::msg_id::ACK);
    ASSERT_TRUE(r.run_until([&] { return r.dev.state() == proto::State::idle; }, 60000));
    t = r.hal.step_times_ns;
  }
  // Step rate in steps/s over windows of w ns.
  std::vector<double> rates(uint64_t w) const {
    std::vector<double> out;
    size_t i = 0;
    for (uint64_t start = t.front(); start + w <= t.back(); start += w) {
      size_t n = 0;
      while (i < t.size() && t[i] < start + w) {
        ++i;
        ++n;
      }
      out.push_back(double(n) * 1e9 / double(w));
    }
    return out;
  }
};

}  // namespace

TEST(MoveExecution, ExactStepsWithinSpeedAndAccelerationLimits) {
  MoveRun m;
  m.home();
  m.move(40000, 20000);  // 16000 steps at 8000 steps/s, 40000 steps/s^2
  ASSERT_EQ(m.t.size(), 16000u);
  EXPECT_EQ(m.r.hal.position, 16000);
  EXPECT_EQ(m.r.hal.phys - m.phys_before, 16000);
  double duration = double(m.t.back() - m.t.front()) * 1e-9;
  double ideal = 16000.0 / 8000.0 + 8000.0 / 40000.0;  // d/v + v/a
  EXPECT_NEAR(duration, ideal, 0.03 * ideal);
  std::vector<double> r = m.rates(20000000);  // 20 ms windows: 50 steps/s resolution
  double peak = 0, worst_accel = 0;
  for (size_t i = 0; i < r.size(); ++i) {
    peak = std::max(peak, r[i]);
    if (i > 0) worst_accel = std::max(worst_accel, std::fabs(r[i] - r[i - 1]) / 0.02);
  }
  EXPECT_LE(peak, 8000 * 1.02);
  EXPECT_GE(peak, 8000 * 0.97);
  EXPECT_LE(worst_accel, 40000 * 1.25);
  // The first and last steps are slow (under 500 steps/s): no jump to or from full speed.
  EXPECT_GT(m.t[1] - m.t[0], 2000000u);
  EXPECT_GT(m.t.back() - m.t[m.t.size() - 2], 2000000u);
}

TEST(MoveExecution, TriangleMoveAndTheWayBack) {
  MoveRun m;
  m.home();
  m.move(1000, 20000);  // 400 steps: never reaches full speed
  ASSERT_EQ(m.t.size(), 400u);
  double duration = double(m.t.back() - m.t.front()) * 1e-9;
  EXPECT_NEAR(duration, 2.0 * std::sqrt(400.0 / 40000.0), 0.02);  // two halves of sqrt(2 (d/2) / a)
  m.move(0, 20000);
  EXPECT_EQ(m.t.size(), 400u);
  EXPECT_EQ(m.r.hal.position, 0);
}

TEST(MoveExecution, StepRateIsClampedToTheGenerator) {
  MoveRun m;
  proto::SetConfig sc;
  sc.config = proto::default_config();
  sc.config.steps_per_mm = 2000;  // 20 mm/s would be 40000 steps/s
  sc.config.accel_um_s2 = 2000000;
  ASSERT_EQ(m.r.cmd(sc).id, proto::msg_id::ACK);
  m.home();
  m.move(20000, 20000);
  ASSERT_EQ(m.t.size(), 40000u);
  uint64_t shortest = UINT64_MAX;
  for (size_t i = 1; i < m.t.size(); ++i) shortest = std::min(shortest, m.t[i] - m.t[i - 1]);
  EXPECT_GE(shortest, uint64_t(2e9 / kMaxStepRateHps));
}

TEST(Units, MicrometresToStepsRoundsToTheNearestStep) {
  EXPECT_EQ(um_to_steps(20000, 400), 8000);
  EXPECT_EQ(um_to_steps(1, 400), 0);   // 0.4
  EXPECT_EQ(um_to_steps(2, 400), 1);   // 0.8
  EXPECT_EQ(um_to_steps(5, 100), 1);   // 0.5: half up
  EXPECT_EQ(um_to_steps(500000, 10000), 5000000);
  EXPECT_EQ(um_to_steps(499999, 10000), 4999990);
  EXPECT_EQ(um_to_steps(-2500, 400), -1000);
  EXPECT_EQ(um_to_steps(-2, 400), -1);
}
