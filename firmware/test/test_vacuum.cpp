// Vacuum: sensor conversion, regulator hysteresis, holding a target, timeouts, VENT.
#include <gtest/gtest.h>

#include "../src/core/vacuum.h"
#include "fake_rig.h"

using namespace jamrig;
using namespace jamrig::core;
using namespace jamrig::test;

TEST(VacuumSensor, MpxTransferFunction) {
  EXPECT_EQ(vacuum_pa_from_mv(4600), 0);
  EXPECT_EQ(vacuum_pa_from_mv(200), 115000);
  EXPECT_EQ(vacuum_pa_from_mv(2400), 57500);
  EXPECT_FALSE(vacuum_sensor_out_of_range(4600));
  EXPECT_FALSE(vacuum_sensor_out_of_range(200));
  EXPECT_TRUE(vacuum_sensor_out_of_range(4801));
  EXPECT_TRUE(vacuum_sensor_out_of_range(99));
}

TEST(Regulator, HysteresisBandAroundTheTarget) {
  VacuumRegulator reg{};
  reg.set_target(40000);
  const uint16_t tol = 1000;
  ValveOutputs o = reg.update(39000, tol);
  EXPECT_TRUE(o.pump);
  EXPECT_TRUE(o.valve);
  EXPECT_FALSE(o.vent);
  EXPECT_TRUE(reg.update(39600, tol).pump) << "inside the band: keeps pumping";
  EXPECT_TRUE(reg.update(40500, tol).pump) << "the upper edge itself is inside";
  o = reg.update(40501, tol);
  EXPECT_FALSE(o.pump);
  EXPECT_FALSE(o.valve);
  EXPECT_FALSE(o.vent) << "holding: valve and vent closed";
  EXPECT_FALSE(reg.update(39600, tol).pump) << "inside the band: stays off";
  EXPECT_FALSE(reg.update(39500, tol).pump);
  EXPECT_TRUE(reg.update(39499, tol).pump);
  EXPECT_TRUE(reg.within(41000, tol));
  EXPECT_TRUE(reg.within(39000, tol));
  EXPECT_FALSE(reg.within(41001, tol));
  EXPECT_FALSE(reg.within(38999, tol));
  reg.set_target(0);
  o = reg.update(30000, tol);
  EXPECT_FALSE(o.pump);
  EXPECT_FALSE(o.valve);
  EXPECT_TRUE(o.vent);
}

TEST(SetVacuum, HoldsTheTargetWithinTheBand) {
  Rig r;
  proto::SetVacuum sv;
  sv.target_pa = 50000;
  EXPECT_EQ(r.cmd(sv).id, proto::msg_id::ACK);
  EXPECT_EQ(r.dev.state(), proto::State::idle) << "SET_VACUUM does not make the device busy";
  r.run_ms(2000);
  double lo = 1e9, hi = 0;
  for (int i = 0; i < 3000; ++i) {
    r.poll_once();
    lo = std::min(lo, r.hal.vac_pa);
    hi = std::max(hi, r.hal.vac_pa);
    EXPECT_FALSE(r.hal.vent);
  }
  EXPECT_GE(lo, 50000 - 500 - 300);  // band plus one pass of pumping
  EXPECT_LE(hi, 50000 + 500 + 300);
  EXPECT_GE(r.hal.pump_starts, 1);
  EXPECT_NE(r.dev.state(), proto::State::faulted);
  sv.target_pa = 85001;
  EXPECT_EQ(r.cmd(sv).as<proto::Nak>().error, uint8_t(proto::NakCode::bad_value));
  EXPECT_EQ(r.cmd(proto::Vent{}).id, proto::msg_id::ACK);
  EXPECT_TRUE(r.hal.vent);
  EXPECT_FALSE(r.hal.pump);
  EXPECT_EQ(r.dev.vacuum_target(), 0u);
  r.run_ms(1000);
  EXPECT_LT(r.hal.vac_pa, 1000);
}

TEST(SetVacuum, TargetNotReachedInTimeIsPressureTimeout) {
  Rig r;
  r.hal.pump_max_pa = 30000;
  proto::SetVacuum sv;
  sv.target_pa = 60000;
  r.cmd(sv);
  uint64_t t0 = r.t_us;
  ASSERT_TRUE(r.run_until([&] { return r.dev.state() == proto::State::faulted; }, 20000));
  EXPECT_NEAR(double(r.t_us - t0), 10e6, 3000);
  EXPECT_EQ(r.dev.fault(), proto::FaultCode::pressure_timeout);
  ASSERT_EQ(r.faults().size(), 1u);
  proto::Fault f = r.faults()[0];
  EXPECT_EQ(f.value_b, 60000);
  EXPECT_NEAR(f.value_a, 30000, 1000);
  EXPECT_TRUE(r.safe());
}

TEST(SetVacuum, OverVacuumTripsFromIdle) {
  Rig r;
  proto::SetConfig sc;
  sc.config = proto::default_config();
  sc.config.max_vacuum_pa = 45000;
  r.cmd(sc);
  proto::SetVacuum sv;
  sv.target_pa = 60000;
  r.cmd(sv);
  ASSERT_TRUE(r.run_until([&] { return r.dev.state() == proto::State::faulted; }, 5000));
  EXPECT_EQ(r.dev.fault(), proto::FaultCode::over_vacuum);
  ASSERT_EQ(r.faults().size(), 1u);
  proto::Fault f = r.faults()[0];
  EXPECT_GT(f.value_a, 45000);
  EXPECT_LT(f.value_a, 45500);
  EXPECT_TRUE(r.safe());
}
