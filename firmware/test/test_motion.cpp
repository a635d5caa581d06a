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
  Trapezoid t = plan_trapezoid(10000, 8000, 40000);
  EXPECT_EQ(t.accel_steps, 800u);  // v^2 / 2a
  EXPECT_EQ(t.decel_steps, 800u);
  EXPECT_EQ(t.cruise_steps, 8400u);
  EXPECT_FLOAT_EQ(t.peak_rate, 8000);
}

TEST(Trapezoid, ShortMoveIsATriangle) {
  Trapezoid t = plan_trapezoid(1001, 8000, 40000);
  EXPECT_EQ(t.cruise_steps, 0u);
  EXPECT_EQ(t.accel_steps, 500u);
  EXPECT_EQ(t.decel_steps, 501u);
  EXPECT_NEAR(t.peak_rate, std::sqrt(2.0 * 40000 * 500), 1.0);
  EXPECT_LT(t.peak_rate, 8000);
}

TEST(Trapezoid, PhasesAlwaysSumToTheMove) {
  for (uint32_t steps : {1u, 2u, 3u, 17u, 799u, 800u, 1600u, 1601u, 123457u})
    for (float v : {10.0f, 800.0f, 8000.0f, 20000.0f})
      for (float a : {100.0f, 40000.0f, 800000.0f}) {
        Trapezoid t = plan_trapezoid(steps, v, a);
        EXPECT_EQ(t.accel_steps + t.cruise_steps + t.decel_steps, steps) << steps << " " << v << " " << a;
        EXPECT_LE(t.peak_rate, v * 1.0001f);
      }
}

TEST(Trapezoid, ProfileRateIsSymmetricAndBounded) {
  const uint32_t n = 5000;
  for (uint32_t d = 0; d < n; d += 37) {
    float v = profile_rate(d, n, 8000, 40000);
    EXPECT_LE(v, 8000.0f);
    EXPECT_GE(v, kMinStepRate);
    EXPECT_NEAR(v, profile_rate(n - 1 - d, n, 8000, 40000), 1.0f) << d;
  }
  EXPECT_FLOAT_EQ(profile_rate(2500, n, 8000, 40000), 8000.0f);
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
  EXPECT_GE(shortest, uint64_t(1e9 / kMaxStepRate));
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
