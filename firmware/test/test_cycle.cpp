// The six-phase cycle on the fake plant: phase events in order, every abort and fault path to the safe state.
#include <gtest/gtest.h>

#include "fake_rig.h"

using namespace jamrig;
using namespace jamrig::test;
using proto::FaultCode;
using proto::Phase;

namespace {

// The bag grips the cube from contact until it has been lifted 2 mm, then lets go.
void attach_cube(Rig& r, int32_t contact_steps) {
  r.hal.contact_phys = contact_steps;
  r.hal.pull = [](const FakeHal& h) -> int32_t {
    int32_t up = h.contact_phys - h.phys;
    if (h.vac_pa < 20000 || up <= 0 || up > 800) return 0;
    return up * 100;
  };
}

// Index of PHASE_EVENT(phase, entered) among the frames, or -1.
int phase_frame(const Rig& r, Phase ph, bool entered) {
  for (size_t i = 0; i < r.frames.size(); ++i) {
    const Frame& f = r.frames[i];
    if (f.id != proto::msg_id::PHASE_EVENT) continue;
    proto::PhaseEvent e = f.as<proto::PhaseEvent>();
    if (e.phase == uint8_t(ph) && e.entered == (entered ? 1 : 0)) return int(i);
  }
  return -1;
}

// The events (PHASE_EVENT, CYCLE_RESULT, FAULT, LOG) in the order sent.
std::vector<Frame> events(const Rig& r) {
  std::vector<Frame> out;
  for (const Frame& f : r.frames)
    if (f.id >= proto::msg_id::PHASE_EVENT) out.push_back(f);
  return out;
}

}  // namespace

TEST(Cycle, RunsAllSixPhasesInOrderAndReportsThePeak) {
  Rig r;
  attach_cube(r, 8000);  // 20 mm contact depth at 400 steps/mm
  Frame ack = r.cmd(run_cycle(test_cycle(7)));
  ASSERT_EQ(ack.id, proto::msg_id::ACK);
  size_t ack_index = r.frames.size() - 1;
  EXPECT_EQ(r.dev.state(), proto::State::cycle);
  ASSERT_TRUE(r.run_until([&] { return !r.of(proto::msg_id::CYCLE_RESULT).empty(); }, 60000));

  r.run_ms(10);
  std::vector<Frame> ev = events(r);
  ASSERT_EQ(ev.size(), 13u);  // 6 x (entered, left) + CYCLE_RESULT
  uint32_t last_t = 0;
  for (int i = 0; i < 12; ++i) {
    proto::PhaseEvent e = ev[i].as<proto::PhaseEvent>();
    EXPECT_EQ(e.cycle_id, 7);
    EXPECT_EQ(e.phase, uint8_t(1 + i / 2)) << "event " << i;
    EXPECT_EQ(e.entered, i % 2 == 0 ? 1 : 0) << "event " << i;
    EXPECT_GE(e.t_us, last_t);
    last_t = e.t_us;
    EXPECT_EQ(ev[i].seq, uint8_t(i)) << "event sequence numbers run from 0";
  }
  EXPECT_GT(phase_frame(r, Phase::home, true), int(ack_index)) << "ACK comes before the first event";
  proto::CycleResult res = ev[12].as<proto::CycleResult>();
  EXPECT_EQ(res.cycle_id, 7);
  EXPECT_EQ(res.status, uint8_t(proto::CycleStatus::complete));
  EXPECT_EQ(res.fault, uint8_t(FaultCode::none));
  EXPECT_EQ(ev[12].seq, 12);
  // The plant pulls 100 counts per step up to 800 steps above contact (80 Hz conversions,
  // 1600 steps/s lift: a conversion every 20 steps), so the peak is within 20 steps of the top.
  EXPECT_GE(res.peak_counts, 78000);
  EXPECT_LE(res.peak_counts, 80000);
  EXPECT_GE(res.peak_position_steps, 7200);
  EXPECT_LE(res.peak_position_steps, 7225);

  // Phase timing: jam holds settle_ms after the first application and after each re-application.
  auto t_of = [&](Phase ph, bool in) { return r.frames[phase_frame(r, ph, in)].as<proto::PhaseEvent>().t_us; };
  EXPECT_GE(t_of(Phase::jam, false) - t_of(Phase::jam, true), 600000u);
  // Conditioning: two pulses, each held 500 ms.
  EXPECT_GE(t_of(Phase::condition, false) - t_of(Phase::condition, true), 1000000u);
  EXPECT_GE(r.hal.pump_starts, 3);

  // After the cycle: idle, vented, homed and tared, lifted by 10 mm from the contact depth.
  EXPECT_EQ(r.dev.state(), proto::State::idle);
  EXPECT_TRUE(r.hal.vent);
  EXPECT_FALSE(r.hal.pump);
  EXPECT_TRUE(r.dev.homed());
  EXPECT_EQ(r.hal.position, 8000 - 4000);
  proto::Status st = r.status();
  EXPECT_EQ(st.state, uint8_t(proto::State::idle));
  EXPECT_EQ(st.phase, 0);
  EXPECT_TRUE(st.flags & proto::flag::homed);
  EXPECT_TRUE(st.flags & proto::flag::tared);
}

TEST(Homing, WhicheverReadTheSwitchClosesAtHomingFindsItAndNeverFails) {
  // The switch closes at the HOME (at the n-th read of it from then on): whether the pass that takes the
  // HOME read it open or closed, homing goes by that pass's reading (start the move, then find the switch);
  // a second look inside the same pass that saw it closed left no move and no switch: homing_failed.
  for (int n = 0; n < 8; ++n) {
    Rig r;
    r.hal.limit_closes_after = n;
    ASSERT_EQ(r.cmd(proto::Home{}).id, proto::msg_id::ACK) << n;
    ASSERT_TRUE(r.run_until([&] { return r.dev.state() != proto::State::busy; }, 2000)) << n;
    EXPECT_EQ(r.dev.state(), proto::State::idle) << "switch closed at read " << n;
    EXPECT_TRUE(r.dev.homed()) << n;
  }
}

TEST(Cycle, StatusReportsCycleStateAndPhase) {
  Rig r;
  r.cmd(run_cycle(test_cycle()));
  ASSERT_TRUE(r.run_until([&] { return phase_frame(r, Phase::approach, true) >= 0; }, 30000));
  proto::Status st = r.status();
  EXPECT_EQ(st.state, uint8_t(proto::State::cycle));
  EXPECT_EQ(st.phase, uint8_t(Phase::approach));
  EXPECT_TRUE(st.flags & proto::flag::moving);
  EXPECT_TRUE(st.flags & proto::flag::motor_enabled);
}

TEST(Cycle, ZeroPulsesZeroTargetAndNoLiftStillBracketEveryPhase) {
  Rig r;
  proto::CycleParams p = test_cycle(3);
  p.conditioning_pulses = 0;
  p.target_vacuum_pa = 0;
  p.lift_travel_um = 0;
  p.approach_travel_um = 0;
  p.settle_ms = 50;
  r.cmd(run_cycle(p));
  ASSERT_TRUE(r.run_until([&] { return !r.of(proto::msg_id::CYCLE_RESULT).empty(); }, 20000));
  std::vector<Frame> ev = events(r);
  ASSERT_EQ(ev.size(), 13u);
  for (int i = 0; i < 12; ++i) EXPECT_EQ(ev[i].as<proto::PhaseEvent>().phase, uint8_t(1 + i / 2));
  EXPECT_EQ(ev[12].as<proto::CycleResult>().status, uint8_t(proto::CycleStatus::complete));
  EXPECT_EQ(r.hal.pump_starts, 0) << "a zero target vents instead of pumping";
}

TEST(Cycle, RefusesBadParametersAndRunsOnlyWhenIdle) {
  Rig r;
  proto::CycleParams p = test_cycle();
  p.target_vacuum_pa = 86000;  // above the INFO maximum
  EXPECT_EQ(r.cmd(run_cycle(p)).as<proto::Nak>().error, uint8_t(proto::NakCode::bad_value));
  p = test_cycle();
  p.conditioning_pa = 90000;
  EXPECT_EQ(r.cmd(run_cycle(p)).as<proto::Nak>().error, uint8_t(proto::NakCode::bad_value));
  p = test_cycle();
  p.approach_travel_um = 100001;  // beyond the travel
  EXPECT_EQ(r.cmd(run_cycle(p)).as<proto::Nak>().error, uint8_t(proto::NakCode::bad_value));
  p = test_cycle();
  p.down_speed_um_s = 0;  // schema minimum is 1
  EXPECT_EQ(r.cmd(run_cycle(p)).as<proto::Nak>().error, uint8_t(proto::NakCode::bad_value));
  p = test_cycle();
  p.reapply_count = 11;
  EXPECT_EQ(r.cmd(run_cycle(p)).as<proto::Nak>().error, uint8_t(proto::NakCode::bad_value));
  EXPECT_EQ(r.cmd(run_cycle(test_cycle())).id, proto::msg_id::ACK);
  EXPECT_EQ(r.cmd(run_cycle(test_cycle())).as<proto::Nak>().error, uint8_t(proto::NakCode::busy));
}

// ---------------------------------------------------------------------------------------------
// ABORT from every phase.

class AbortInPhase : public ::testing::TestWithParam<int> {};

TEST_P(AbortInPhase, ReachesTheSafeStateInOnePassAndEndsTheCycle) {
  Phase ph = Phase(GetParam());
  Rig r;
  attach_cube(r, 8000);
  r.cmd(run_cycle(test_cycle(9)));
  ASSERT_TRUE(r.run_until([&] { return phase_frame(r, ph, true) >= 0; }, 60000));
  r.run_ms(5);
  ASSERT_EQ(r.dev.phase(), ph);
  size_t from = r.frames.size();
  uint8_t seq = r.send(proto::Abort{});
  r.poll_once();  // the pass that reads the ABORT
  EXPECT_TRUE(r.safe()) << "pump " << r.hal.pump << " valve " << r.hal.valve << " vent " << r.hal.vent
                        << " moving " << r.hal.busy;
  EXPECT_FALSE(r.hal.motor);
  EXPECT_EQ(r.dev.state(), proto::State::idle);
  r.run_ms(20);
  std::vector<Frame> out(r.frames.begin() + long(from), r.frames.end());
  std::vector<Frame> replies_and_events;
  for (const Frame& f : out)
    if (f.id != proto::msg_id::SAMPLES) replies_and_events.push_back(f);
  ASSERT_EQ(replies_and_events.size(), 3u);
  EXPECT_EQ(replies_and_events[0].id, proto::msg_id::ACK);
  EXPECT_EQ(replies_and_events[0].seq, seq);
  proto::PhaseEvent left = replies_and_events[1].as<proto::PhaseEvent>();
  EXPECT_EQ(left.phase, uint8_t(ph));
  EXPECT_EQ(left.entered, 0);
  proto::CycleResult res = replies_and_events[2].as<proto::CycleResult>();
  EXPECT_EQ(res.status, uint8_t(proto::CycleStatus::aborted));
  EXPECT_EQ(res.fault, uint8_t(FaultCode::aborted));
  EXPECT_EQ(res.cycle_id, 9);
  EXPECT_TRUE(r.of(proto::msg_id::FAULT).empty()) << "ABORT latches no fault";
  proto::Status st = r.status();
  EXPECT_EQ(st.state, uint8_t(proto::State::idle));
  EXPECT_EQ(st.fault, uint8_t(FaultCode::none));
  // The device takes the next cycle.
  EXPECT_EQ(r.cmd(run_cycle(test_cycle(10))).id, proto::msg_id::ACK);
}

INSTANTIATE_TEST_SUITE_P(EveryPhase, AbortInPhase, ::testing::Range(1, 7));

TEST(Abort, OutsideACycleStopsMotionAndVacuum) {
  Rig r;
  r.cmd(proto::Home{});
  r.run_ms(100);
  EXPECT_TRUE(r.hal.busy);
  r.send(proto::SetVacuum{});  // target 0 is accepted while busy (only a vent)
  r.send(proto::Abort{});
  r.poll_once();
  EXPECT_TRUE(r.safe());
  EXPECT_EQ(r.dev.state(), proto::State::idle);
  EXPECT_TRUE(r.of(proto::msg_id::CYCLE_RESULT).empty());
}

// ---------------------------------------------------------------------------------------------
// Every fault from every phase where it can happen.

struct FaultCase {
  const char* name;
  FaultCode code;
  Phase phase;
  std::function<void(Rig&)> inject;
  bool same_pass;  // the condition is detected in the first pass after the injection
};

std::ostream& operator<<(std::ostream& os, const FaultCase& c) { return os << c.name; }

std::vector<FaultCase> fault_cases() {
  std::vector<FaultCase> v;
  for (int p = 1; p <= 6; ++p) {
    Phase ph = Phase(p);
    v.push_back({"estop", FaultCode::estop, ph, [](Rig& r) { r.hal.estop_on = true; }, true});
    v.push_back({"over_vacuum", FaultCode::over_vacuum, ph, [](Rig& r) { r.hal.forced_mv = 900; }, true});
    v.push_back({"sensor_high", FaultCode::over_vacuum, ph, [](Rig& r) { r.hal.forced_mv = 4900; }, true});
    v.push_back({"sensor_unplugged", FaultCode::over_vacuum, ph, [](Rig& r) { r.hal.forced_mv = 0; }, true});
    v.push_back({"overload", FaultCode::overload, ph, [](Rig& r) { r.hal.force_load = 2000000; }, false});
    v.push_back({"heartbeat_lost", FaultCode::heartbeat_lost, ph, [](Rig& r) { r.heartbeat_every_ms = 0; }, false});
  }
  v.push_back({"homing_failed", FaultCode::homing_failed, Phase::home,
               [](Rig& r) { r.hal.switch_at = -1000000; }, false});
  v.push_back({"tare_timeout", FaultCode::load_cell_timeout, Phase::tare, [](Rig& r) { r.hal.hx_silent = true; }, false});
  for (Phase ph : {Phase::home, Phase::condition, Phase::approach, Phase::jam, Phase::lift})
    v.push_back({"load_cell_stale", FaultCode::load_cell_timeout, ph, [](Rig& r) { r.hal.hx_silent = true; }, false});
  v.push_back({"condition_pressure", FaultCode::pressure_timeout, Phase::condition,
               [](Rig& r) { r.hal.pump_max_pa = 20000; }, false});
  v.push_back({"jam_pressure", FaultCode::pressure_timeout, Phase::jam, [](Rig& r) { r.hal.pump_max_pa = 20000; }, false});
  v.push_back({"condition_vent", FaultCode::pressure_timeout, Phase::condition,
               [](Rig& r) { r.hal.vent_tau_s = 1e9; }, false});
  for (Phase ph : {Phase::approach, Phase::lift}) {
    v.push_back({"limit_switch", FaultCode::limit_switch, ph, [](Rig& r) { r.hal.force_limit = 1; }, true});
    v.push_back({"limit_in_release_zone", FaultCode::limit_switch, ph,
                 [](Rig& r) {
                   // Closed within 1 mm below home is the switch's release travel, not a hit:
                   // no fault until the carriage is beyond it.
                   r.hal.force_limit = 1;
                   r.hal.position = 300;
                   r.poll_once();
                   EXPECT_NE(r.dev.state(), proto::State::faulted);
                   r.hal.position = 420;
                 },
                 true});
    v.push_back({"travel_limit", FaultCode::travel_limit, ph, [](Rig& r) { r.hal.position += 50000; }, true});
  }
  return v;
}

class FaultInPhase : public ::testing::TestWithParam<FaultCase> {};

TEST_P(FaultInPhase, ReachesTheSafeStateReportsAndLatches) {
  const FaultCase& c = GetParam();
  Rig r;
  attach_cube(r, 8000);
  // 10 Hz conversions make the tare phase last 800 ms; the shortest link timeout (500 ms) is
  // kept alive by the rig's heartbeats in every phase until the heartbeat case stops them.
  proto::SetConfig sc;
  sc.config = proto::default_config();
  sc.config.hx711_rate_hz = 10;
  sc.config.heartbeat_timeout_ms = 500;
  ASSERT_EQ(r.cmd(sc).id, proto::msg_id::ACK);
  r.cmd(run_cycle(test_cycle(5)));
  ASSERT_TRUE(r.run_until([&] { return phase_frame(r, c.phase, true) >= 0; }, 60000));
  if (c.phase == Phase::approach || c.phase == Phase::lift) r.run_ms(200);  // well under way
  ASSERT_EQ(r.dev.phase(), c.phase);
  size_t from = r.frames.size();
  c.inject(r);
  if (c.same_pass) {
    r.poll_once();
    EXPECT_EQ(r.dev.state(), proto::State::faulted);
  } else {
    ASSERT_TRUE(r.run_until([&] { return r.dev.state() == proto::State::faulted; }, 30000));
  }
  EXPECT_TRUE(r.safe()) << "safe in the pass that detected the fault";
  EXPECT_EQ(r.dev.fault(), c.code);
  r.heartbeat_every_ms = 0;
  r.run_ms(30);

  std::vector<Frame> ev;
  for (size_t i = from; i < r.frames.size(); ++i)
    if (r.frames[i].id >= proto::msg_id::PHASE_EVENT) ev.push_back(r.frames[i]);
  ASSERT_EQ(ev.size(), 3u);
  proto::Fault f = ev[0].as<proto::Fault>();
  ASSERT_EQ(ev[0].id, proto::msg_id::FAULT);
  EXPECT_EQ(f.code, uint8_t(c.code));
  EXPECT_EQ(f.phase, uint8_t(c.phase));
  proto::PhaseEvent left = ev[1].as<proto::PhaseEvent>();
  EXPECT_EQ(left.phase, uint8_t(c.phase));
  EXPECT_EQ(left.entered, 0);
  proto::CycleResult res = ev[2].as<proto::CycleResult>();
  EXPECT_EQ(res.status, uint8_t(proto::CycleStatus::faulted));
  EXPECT_EQ(res.fault, uint8_t(c.code));
  EXPECT_EQ(uint8_t(ev[1].seq), uint8_t(ev[0].seq + 1));
  EXPECT_EQ(uint8_t(ev[2].seq), uint8_t(ev[1].seq + 1));

  if (c.code == FaultCode::heartbeat_lost) {
    EXPECT_GE(f.value_a, 501);
    EXPECT_LE(f.value_a, 502);
  }
  if (c.code == FaultCode::over_vacuum) {
    // value_b: the trip level for a high vacuum, the reading in mV for an impossible reading.
    EXPECT_EQ(f.value_b, std::string(c.name) == "sensor_high" ? 4900 : 90000);
  }
  if (c.code == FaultCode::pressure_timeout) {
    EXPECT_EQ(f.value_b, std::string(c.name) == "condition_vent" ? 0 : 40000) << "value_b = target";
  }

  // Latched: motion and cycle commands are refused, reads and CLEAR_FAULT are accepted.
  EXPECT_EQ(r.cmd(proto::Home{}).as<proto::Nak>().error, uint8_t(proto::NakCode::faulted));
  EXPECT_EQ(r.cmd(run_cycle(test_cycle())).as<proto::Nak>().error, uint8_t(proto::NakCode::faulted));
  proto::SetVacuum sv;
  sv.target_pa = 10000;
  EXPECT_EQ(r.cmd(sv).as<proto::Nak>().error, uint8_t(proto::NakCode::faulted));
  proto::Status st = r.status();
  EXPECT_EQ(st.state, uint8_t(proto::State::faulted));
  EXPECT_EQ(st.fault, uint8_t(c.code));
  EXPECT_TRUE(st.flags & proto::flag::vent_open);
  EXPECT_FALSE(st.flags & (proto::flag::pump_on | proto::flag::valve_open | proto::flag::moving));
  r.run_ms(50);
  EXPECT_TRUE(r.safe()) << "stays safe while latched";

  // Remove the cause, clear: idle; homed is forgotten after limit_switch and homing_failed.
  r.hal.estop_on = false;
  r.hal.forced_mv = -1;
  r.hal.force_load = 0;
  r.hal.force_limit = -1;
  r.hal.hx_silent = false;
  r.run_ms(250);  // a fresh HX711 conversion replaces the overloaded one
  EXPECT_EQ(r.cmd(proto::ClearFault{}).id, proto::msg_id::ACK);
  EXPECT_EQ(r.dev.state(), proto::State::idle);
  bool forgets = c.code == FaultCode::limit_switch || c.code == FaultCode::homing_failed;
  EXPECT_EQ(r.dev.homed(), !forgets && c.phase != Phase::home);
}

INSTANTIATE_TEST_SUITE_P(EveryFault, FaultInPhase, ::testing::ValuesIn(fault_cases()),
                         [](const ::testing::TestParamInfo<FaultCase>& i) {
                           return std::string(i.param.name) + "_phase" + std::to_string(int(i.param.phase));
                         });
