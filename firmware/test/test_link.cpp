// Protocol dispatch: replies, duplicates, malformed frames, NAK precedence, configuration, heartbeat.
#include <gtest/gtest.h>

#include "fake_rig.h"

using namespace jamrig;
using namespace jamrig::test;
using proto::NakCode;

namespace {

proto::Nak nak_of(const Frame& f) {
  EXPECT_EQ(f.id, proto::msg_id::NAK);
  return f.as<proto::Nak>();
}

// Frames every command id with a payload of n zero bytes.
std::vector<uint8_t> raw_frame(uint8_t id, uint8_t seq, size_t n) {
  std::vector<uint8_t> payload(n, 0);
  uint8_t wire[proto::kMaxWire];
  size_t w = proto::encode_frame(id, seq, payload.data(), n, wire);
  return std::vector<uint8_t>(wire, wire + w);
}

}  // namespace

TEST(Link, HelloAnswersInfo) {
  Rig r(core::reset_cause::power_on, false);
  Frame f = r.cmd(Rig::hello(), 42);
  ASSERT_EQ(f.id, proto::msg_id::INFO);
  EXPECT_EQ(f.seq, 42);
  proto::Info i = f.as<proto::Info>();
  EXPECT_EQ(i.protocol_version, proto::kProtocolVersion);
  EXPECT_EQ(i.schema_hash, proto::kSchemaHash);
  EXPECT_EQ(i.device_kind, uint8_t(proto::DeviceKind::firmware));
  EXPECT_EQ(i.max_vacuum_pa, 85000u);
  EXPECT_EQ(i.travel_um, 100000u);
  EXPECT_EQ(i.max_sample_rate_hz, core::kMaxSampleRateHz);
  EXPECT_EQ(core::kMaxSampleRateHz, 520) << "the native build is the 115200-baud one";
  EXPECT_EQ(i.samples_per_frame, 6);
  EXPECT_TRUE(r.of(proto::msg_id::LOG).empty()) << "a power-on reset is not reported";
}

TEST(Link, WatchdogResetIsReportedOnceAfterHello) {
  Rig r(core::reset_cause::watchdog, false);
  r.cmd(Rig::hello());
  r.run_ms(5);
  std::vector<Frame> logs = r.of(proto::msg_id::LOG);
  ASSERT_EQ(logs.size(), 1u);
  proto::Log l = logs[0].as<proto::Log>();
  EXPECT_EQ(std::string(l.text, l.text_len), "reset: watchdog");
  r.cmd(Rig::hello());
  r.run_ms(5);
  EXPECT_EQ(r.of(proto::msg_id::LOG).size(), 1u);
}

TEST(Link, EveryCommandGetsExactlyOneReplyWithItsSeq) {
  Rig r;
  size_t from = r.frames.size();
  EXPECT_EQ(r.cmd(proto::GetConfig{}, 3).id, proto::msg_id::CONFIG);
  EXPECT_EQ(r.cmd(proto::GetStatus{}, 4).id, proto::msg_id::STATUS);
  Frame a = r.cmd(proto::Vent{}, 6);
  EXPECT_EQ(a.id, proto::msg_id::ACK);
  EXPECT_EQ(a.as<proto::Ack>().command_id, proto::msg_id::VENT);
  EXPECT_EQ(r.cmd(proto::ClearFault{}, 7).id, proto::msg_id::ACK);
  EXPECT_EQ(r.cmd(proto::Abort{}, 8).id, proto::msg_id::ACK);
  r.run_ms(20);
  EXPECT_EQ(r.replies(from).size(), 5u);
}

TEST(Link, HeartbeatIsNotAnsweredNorCountedAsAnExecution) {
  Rig r;
  r.heartbeat_every_ms = 0;
  uint32_t before = r.status().commands_executed;
  size_t from = r.frames.size();
  for (int i = 0; i < 5; ++i) r.send(proto::Heartbeat{}, 0);
  r.run_ms(20);
  EXPECT_TRUE(r.replies(from).empty());
  EXPECT_EQ(r.status().commands_executed, before + 1) << "only the GET_STATUS";
}

TEST(Link, AHeartbeatBetweenACommandAndItsRetransmissionDoesNotMakeItRunTwice) {
  Rig r;
  r.cmd(proto::Home{}, 10);
  ASSERT_TRUE(r.run_until([&] { return r.dev.state() == proto::State::idle; }, 20000));
  proto::Move m;
  m.target_um = 10000;
  m.speed_um_s = 10000;
  Frame first = r.cmd(m, 20);
  ASSERT_EQ(first.id, proto::msg_id::ACK);
  ASSERT_TRUE(r.run_until([&] { return r.dev.state() == proto::State::idle; }, 5000));
  r.hal.position = 1234;
  r.send(proto::Heartbeat{}, 0);  // the host's keepalive, sent while the MOVE's reply was lost
  r.run_ms(5);
  Frame again = r.cmd(m, 20);
  EXPECT_EQ(again.payload, first.payload);
  r.run_ms(50);
  EXPECT_EQ(r.hal.position, 1234) << "the retransmitted MOVE was not executed again";
}

TEST(Link, DuplicateIsAnsweredFromTheCacheAndNotExecutedAgain) {
  Rig r;
  r.cmd(proto::Home{}, 10);
  ASSERT_TRUE(r.run_until([&] { return r.dev.state() == proto::State::idle; }, 20000));
  uint32_t before = r.status().commands_executed;  // counts this GET_STATUS too
  proto::Move m;
  m.target_um = 10000;
  m.speed_um_s = 10000;
  Frame first = r.cmd(m, 20);
  ASSERT_EQ(first.id, proto::msg_id::ACK);
  ASSERT_TRUE(r.run_until([&] { return r.dev.state() == proto::State::idle; }, 5000));
  EXPECT_EQ(r.hal.position, 4000);
  // Move away by hand; a retransmitted MOVE must not move back.
  r.hal.position = 1234;
  Frame again = r.cmd(m, 20);
  EXPECT_EQ(again.id, first.id);
  EXPECT_EQ(again.payload, first.payload);
  EXPECT_EQ(again.seq, 20);
  r.run_ms(50);
  EXPECT_EQ(r.hal.position, 1234);
  EXPECT_FALSE(r.hal.busy);
  proto::Status st = r.status();
  EXPECT_EQ(st.commands_executed, before + 2) << "the MOVE once and this GET_STATUS";
}

TEST(Link, ARefusedCommandIsNotCachedAndIsEvaluatedAgain) {
  Rig r;
  proto::Move m;
  m.target_um = 1000;
  m.speed_um_s = 1000;
  EXPECT_EQ(nak_of(r.cmd(m, 60)).error, uint8_t(NakCode::not_homed));
  r.cmd(proto::Home{}, 61);
  ASSERT_TRUE(r.run_until([&] { return r.dev.state() == proto::State::idle; }, 20000));
  Frame again = r.cmd(m, 60);  // the same frame as the refused one
  EXPECT_EQ(again.id, proto::msg_id::ACK);
  EXPECT_EQ(r.dev.state(), proto::State::busy);
  // The HOME's ACK was the cached reply until then; now the MOVE's is.
  Frame dup = r.cmd(m, 60);
  EXPECT_EQ(dup.payload, again.payload);
}

TEST(Link, SameSeqWithADifferentCommandIsNew) {
  Rig r;
  EXPECT_EQ(r.cmd(proto::GetConfig{}, 9).id, proto::msg_id::CONFIG);
  EXPECT_EQ(r.cmd(proto::GetStatus{}, 9).id, proto::msg_id::STATUS);
  proto::SetVacuum a, b;
  a.target_pa = 1000;
  b.target_pa = 2000;
  r.cmd(a, 11);
  r.cmd(b, 11);  // same seq and id, different CRC: new
  EXPECT_EQ(r.dev.vacuum_target(), 2000u);
}

TEST(Link, DuplicateRestartsTheHeartbeatWatchdog) {
  Rig r;
  r.heartbeat_every_ms = 0;
  r.cmd(Rig::hello(), 1);
  for (int i = 0; i < 6; ++i) {
    r.run_ms(1000);
    r.cmd(proto::GetStatus{}, 2);  // the same frame each time: duplicates after the first
  }
  EXPECT_NE(r.dev.state(), proto::State::faulted);
}

TEST(Link, MalformedFramesGetNoReplyAndAreCounted) {
  Rig r;
  size_t from = r.frames.size();
  std::vector<uint8_t> good = raw_frame(proto::msg_id::HEARTBEAT, 1, 0);
  std::vector<uint8_t> bad_crc = good;
  bad_crc[2] ^= 0x01;
  r.send_raw(bad_crc.data(), bad_crc.size());
  const uint8_t junk[] = {0x05, 0x11, 0x00};  // COBS code past the end
  r.send_raw(junk, sizeof junk);
  const uint8_t shortf[] = {0x02, 0x01, 0x00};  // decodes to fewer bytes than header + CRC
  r.send_raw(shortf, sizeof shortf);
  std::vector<uint8_t> version;
  {
    uint8_t raw[5] = {2, proto::msg_id::HEARTBEAT, 3, 0, 0};
    uint16_t crc = proto::crc16_ccitt_false(raw, 3);
    raw[3] = uint8_t(crc);
    raw[4] = uint8_t(crc >> 8);
    uint8_t wire[16];
    size_t n = proto::cobs_encode(raw, 5, wire);
    wire[n++] = 0;
    r.send_raw(wire, n);
  }
  std::vector<uint8_t> unknown = raw_frame(0x55, 4, 0);  // id not in the schema
  r.send_raw(unknown.data(), unknown.size());
  std::vector<uint8_t> oversized(200, 0x41);
  oversized.push_back(0);
  r.send_raw(oversized.data(), oversized.size());
  const uint8_t empty[] = {0x00, 0x00};  // resynchronising delimiters are not bad frames
  r.send_raw(empty, sizeof empty);
  r.run_ms(50);
  EXPECT_TRUE(r.replies(from).empty());
  EXPECT_EQ(r.dev.frames_bad(), 6);
  proto::Status st = r.status();
  EXPECT_EQ(st.frames_bad, 6);
  // The link still works after the garbage.
  EXPECT_EQ(r.cmd(proto::Vent{}).id, proto::msg_id::ACK);
}

TEST(Link, MaximumSampleRateFollowsTheBaudRate) {
  // 93 % of baud / 10 in 123-byte frames of 6 samples, rounded down to 10 Hz.
  EXPECT_EQ(core::kFullFrameWireBytes, 123u);
  EXPECT_EQ(core::max_sample_rate_hz(115200), 520);
  EXPECT_EQ(core::max_sample_rate_hz(1000000), 4530);
  EXPECT_EQ(core::max_sample_rate_hz(9600), 40);
  for (uint32_t baud : {9600u, 57600u, 115200u, 250000u, 500000u, 1000000u}) {
    double line_share = core::max_sample_rate_hz(baud) * 123.0 / 6 / (baud / 10.0);
    EXPECT_LE(line_share, 0.93) << baud;
    EXPECT_GT(line_share, 0.85) << baud;
  }
}

TEST(Link, DeviceMessageIdsAreUnknownCommandsBeforeLengthIsChecked) {
  Rig r;
  for (uint8_t id : {proto::msg_id::ACK, proto::msg_id::STATUS, proto::msg_id::SAMPLES, proto::msg_id::LOG}) {
    std::vector<uint8_t> f = raw_frame(id, 30, 3);  // wrong length for every one of them
    size_t from = r.frames.size();
    r.send_raw(f.data(), f.size());
    r.run_ms(10);  // room for a SAMPLES frame (4.4 ms at 115200) ahead of the NAK
    ASSERT_EQ(r.replies(from).size(), 1u);
    proto::Nak n = nak_of(r.replies(from)[0]);
    EXPECT_EQ(n.command_id, id);
    EXPECT_EQ(n.error, uint8_t(NakCode::unknown_command));
    r.cmd(proto::GetConfig{}, 99);  // a different command so the next one is not a duplicate
  }
}

TEST(Link, WrongPayloadLengthIsBadLength) {
  Rig r;
  const uint8_t ids[] = {proto::msg_id::SET_CONFIG, proto::msg_id::MOVE, proto::msg_id::SET_VACUUM,
                         proto::msg_id::RUN_CYCLE, proto::msg_id::ABORT, proto::msg_id::HEARTBEAT};
  uint8_t seq = 40;
  for (uint8_t id : ids) {
    std::vector<uint8_t> f = raw_frame(id, seq++, 5);
    size_t from = r.frames.size();
    r.send_raw(f.data(), f.size());
    r.run_ms(10);  // room for a SAMPLES frame (4.4 ms at 115200) ahead of the NAK
    ASSERT_EQ(r.replies(from).size(), 1u) << int(id);
    proto::Nak n = nak_of(r.replies(from)[0]);
    EXPECT_EQ(n.command_id, id);
    EXPECT_EQ(n.error, uint8_t(NakCode::bad_length));
  }
}

// ---------------------------------------------------------------------------------------------
// The HELLO gate.

TEST(Hello, MotionVacuumAndConfigurationAreRefusedUntilAHelloWithThisSchemasHash) {
  Rig r(core::reset_cause::power_on, false);
  proto::Move mv;
  mv.target_um = 1000;
  mv.speed_um_s = 1000;
  proto::SetVacuum sv;
  sv.target_pa = 20000;
  proto::SetConfig sc;
  sc.config = proto::default_config();
  proto::RunCycle rc{};
  auto refused = [&](const char* when) {
    EXPECT_EQ(nak_of(r.cmd(proto::Home{})).error, uint8_t(NakCode::no_hello)) << when;
    EXPECT_EQ(nak_of(r.cmd(proto::Tare{})).error, uint8_t(NakCode::no_hello)) << when;
    EXPECT_EQ(nak_of(r.cmd(mv)).error, uint8_t(NakCode::no_hello)) << when;
    EXPECT_EQ(nak_of(r.cmd(sv)).error, uint8_t(NakCode::no_hello)) << when;
    EXPECT_EQ(nak_of(r.cmd(sc)).error, uint8_t(NakCode::no_hello)) << when;
    EXPECT_EQ(nak_of(r.cmd(rc)).error, uint8_t(NakCode::no_hello)) << when;
    r.run_ms(50);
    EXPECT_TRUE(r.safe()) << when;
    EXPECT_EQ(r.dev.state(), proto::State::idle) << when;
  };
  refused("before any HELLO");
  // Reads and the safe-state commands answer.
  EXPECT_EQ(r.cmd(proto::GetStatus{}).id, proto::msg_id::STATUS);
  EXPECT_EQ(r.cmd(proto::Vent{}).id, proto::msg_id::ACK);
  EXPECT_EQ(r.cmd(proto::Abort{}).id, proto::msg_id::ACK);

  proto::Hello other;
  other.schema_hash = proto::kSchemaHash ^ 0x00010000u;
  Frame info = r.cmd(other);
  ASSERT_EQ(info.id, proto::msg_id::INFO) << "a host of another schema still learns this device's hash";
  EXPECT_EQ(info.as<proto::Info>().schema_hash, proto::kSchemaHash);
  refused("after a HELLO with another schema's hash");
  std::vector<uint8_t> empty_hello = raw_frame(proto::msg_id::HELLO, 77, 0);  // an older host's HELLO
  size_t from = r.frames.size();
  r.send_raw(empty_hello.data(), empty_hello.size());
  r.run_ms(10);
  ASSERT_EQ(r.replies(from).size(), 1u);
  EXPECT_EQ(r.replies(from)[0].id, proto::msg_id::INFO);
  refused("after a HELLO without a hash");
  r.run_ms(5000);
  EXPECT_EQ(r.dev.state(), proto::State::idle) << "the watchdog is not armed by a HELLO that did not match";

  ASSERT_EQ(r.cmd(Rig::hello()).id, proto::msg_id::INFO);
  r.heartbeat_every_ms = 100;
  EXPECT_EQ(r.cmd(sc).id, proto::msg_id::ACK);
  EXPECT_EQ(r.cmd(proto::Home{}).id, proto::msg_id::ACK);
  ASSERT_TRUE(r.run_until([&] { return r.dev.state() != proto::State::busy; }, 20000));
  EXPECT_TRUE(r.dev.homed());
  r.cmd(other);  // a HELLO with another hash closes the gate again
  EXPECT_EQ(nak_of(r.cmd(mv)).error, uint8_t(NakCode::no_hello));
}

TEST(Hello, ByeLeavesTheRigSafeDisarmsTheWatchdogAndClosesTheGate) {
  Rig r;
  proto::SetVacuum sv;
  sv.target_pa = 20000;
  ASSERT_EQ(r.cmd(sv).id, proto::msg_id::ACK);
  r.run_ms(50);
  EXPECT_TRUE(r.hal.pump);
  Frame bye = r.cmd(proto::Bye{});
  ASSERT_EQ(bye.id, proto::msg_id::ACK);
  EXPECT_EQ(bye.as<proto::Ack>().command_id, proto::msg_id::BYE);
  r.heartbeat_every_ms = 0;
  r.run_ms(10);
  EXPECT_TRUE(r.safe());
  r.run_ms(10000);
  EXPECT_EQ(r.dev.state(), proto::State::idle) << "no heartbeat_lost after a clean goodbye";
  EXPECT_EQ(nak_of(r.cmd(sv)).error, uint8_t(NakCode::no_hello));
}

TEST(Hello, ByeDuringACycleEndsItAborted) {
  Rig r;
  r.cmd(proto::Home{});
  ASSERT_TRUE(r.run_until([&] { return r.dev.state() == proto::State::idle; }, 20000));
  proto::RunCycle rc = run_cycle(test_cycle(3));
  ASSERT_EQ(r.cmd(rc).id, proto::msg_id::ACK);
  r.run_ms(300);
  ASSERT_EQ(r.dev.state(), proto::State::cycle);
  size_t from = r.frames.size();
  ASSERT_EQ(r.cmd(proto::Bye{}).id, proto::msg_id::ACK);
  r.run_ms(20);
  EXPECT_TRUE(r.safe());
  std::vector<Frame> results = r.of(proto::msg_id::CYCLE_RESULT, from);
  ASSERT_EQ(results.size(), 1u);
  EXPECT_EQ(results[0].as<proto::CycleResult>().status, uint8_t(proto::CycleStatus::aborted));
}

// NAK precedence: unknown_command > bad_length > no_hello > faulted > busy > bad_value > not_homed.
TEST(NakPrecedence, BadLengthBeatsNoHelloAndNoHelloBeatsFaulted) {
  Rig r(core::reset_cause::power_on, false);
  std::vector<uint8_t> f = raw_frame(proto::msg_id::MOVE, 50, 2);
  size_t from = r.frames.size();
  r.send_raw(f.data(), f.size());
  r.run_ms(5);
  ASSERT_EQ(r.replies(from).size(), 1u);
  EXPECT_EQ(nak_of(r.replies(from)[0]).error, uint8_t(NakCode::bad_length));
  r.hal.estop_on = true;
  r.run_ms(2);
  r.hal.estop_on = false;
  ASSERT_EQ(r.dev.state(), proto::State::faulted);
  EXPECT_EQ(nak_of(r.cmd(proto::Home{})).error, uint8_t(NakCode::no_hello));
}

TEST(NakPrecedence, BadLengthBeatsFaulted) {
  Rig r;
  r.hal.estop_on = true;
  r.run_ms(2);
  r.hal.estop_on = false;
  ASSERT_EQ(r.dev.state(), proto::State::faulted);
  std::vector<uint8_t> f = raw_frame(proto::msg_id::MOVE, 50, 2);
  size_t from = r.frames.size();
  r.send_raw(f.data(), f.size());
  r.run_ms(5);
  ASSERT_EQ(r.replies(from).size(), 1u);
  EXPECT_EQ(nak_of(r.replies(from)[0]).error, uint8_t(NakCode::bad_length));
}

TEST(NakPrecedence, FaultedBeatsBusyAndBadValue) {
  Rig r;
  r.cmd(proto::Home{});
  r.run_ms(20);
  r.hal.estop_on = true;
  r.run_ms(2);
  ASSERT_EQ(r.dev.state(), proto::State::faulted);
  proto::Move m;
  m.target_um = -5;  // bad value, and not homed
  m.speed_um_s = 0;
  EXPECT_EQ(nak_of(r.cmd(m)).error, uint8_t(NakCode::faulted));
  proto::SetConfig sc{};
  EXPECT_EQ(nak_of(r.cmd(sc)).error, uint8_t(NakCode::faulted));
  // The commands allowed while faulted still answer.
  EXPECT_EQ(r.cmd(Rig::hello()).id, proto::msg_id::INFO);
  EXPECT_EQ(r.cmd(proto::GetConfig{}).id, proto::msg_id::CONFIG);
  EXPECT_EQ(r.cmd(proto::Vent{}).id, proto::msg_id::ACK);
  EXPECT_EQ(r.cmd(proto::Abort{}).id, proto::msg_id::ACK);
  EXPECT_EQ(r.dev.state(), proto::State::faulted) << "ABORT does not clear a latched fault";
}

TEST(NakPrecedence, BusyBeatsBadValueAndBadValueBeatsNotHomed) {
  Rig r;
  proto::Move m;
  m.target_um = 200000;  // beyond travel
  m.speed_um_s = 1000;
  EXPECT_EQ(nak_of(r.cmd(m)).error, uint8_t(NakCode::bad_value)) << "bad_value before not_homed";
  m.target_um = 1000;
  EXPECT_EQ(nak_of(r.cmd(m)).error, uint8_t(NakCode::not_homed));
  r.cmd(proto::Home{});
  m.target_um = 200000;
  EXPECT_EQ(nak_of(r.cmd(m)).error, uint8_t(NakCode::busy)) << "busy before bad_value";
  EXPECT_EQ(nak_of(r.cmd(proto::Tare{})).error, uint8_t(NakCode::busy));
  EXPECT_EQ(nak_of(r.cmd(proto::Home{})).error, uint8_t(NakCode::busy));
  proto::SetConfig sc;
  sc.config = proto::default_config();
  EXPECT_EQ(nak_of(r.cmd(sc)).error, uint8_t(NakCode::busy));
  proto::SetVacuum sv;
  sv.target_pa = 30000;
  EXPECT_EQ(r.cmd(sv).id, proto::msg_id::ACK) << "SET_VACUUM is accepted while busy";
}

TEST(Move, ChecksRangeAndSpeed) {
  Rig r;
  r.cmd(proto::Home{});
  ASSERT_TRUE(r.run_until([&] { return r.dev.state() == proto::State::idle; }, 20000));
  ASSERT_TRUE(r.dev.homed());
  proto::Move m;
  m.target_um = 100001;
  m.speed_um_s = 1000;
  EXPECT_EQ(nak_of(r.cmd(m)).error, uint8_t(NakCode::bad_value));
  m.target_um = -1;
  EXPECT_EQ(nak_of(r.cmd(m)).error, uint8_t(NakCode::bad_value));
  m.target_um = 1000;
  m.speed_um_s = 0;
  EXPECT_EQ(nak_of(r.cmd(m)).error, uint8_t(NakCode::bad_value));
  m.speed_um_s = 20001;  // above max_speed_um_s
  EXPECT_EQ(nak_of(r.cmd(m)).error, uint8_t(NakCode::bad_value));
  m.target_um = 100000;
  m.speed_um_s = 20000;
  EXPECT_EQ(r.cmd(m).id, proto::msg_id::ACK);
  EXPECT_EQ(r.dev.state(), proto::State::busy);
  ASSERT_TRUE(r.run_until([&] { return r.dev.state() == proto::State::idle; }, 20000));
  EXPECT_EQ(r.hal.position, 40000);
  m.target_um = 0;
  EXPECT_EQ(r.cmd(m).id, proto::msg_id::ACK);
  ASSERT_TRUE(r.run_until([&] { return r.dev.state() == proto::State::idle; }, 20000));
  EXPECT_EQ(r.hal.position, 0);
  EXPECT_NE(r.dev.state(), proto::State::faulted) << "arriving at home closes the switch: expected";
}

TEST(Home, FindsTheSwitchAndZeroes) {
  Rig r;
  r.hal.position = 777;  // whatever the counter said before
  EXPECT_EQ(r.cmd(proto::Home{}).id, proto::msg_id::ACK);
  EXPECT_EQ(r.dev.state(), proto::State::busy);
  ASSERT_TRUE(r.run_until([&] { return r.dev.state() == proto::State::idle; }, 20000));
  EXPECT_LE(r.hal.phys, 0) << "stopped once the switch closed";
  EXPECT_GE(r.hal.phys, -2) << "within a control pass of steps (2000 steps/s, 1 kHz)";
  EXPECT_EQ(r.hal.position, 0);
  EXPECT_TRUE(r.dev.homed());
  // Homing at the switch already: done at once.
  EXPECT_EQ(r.cmd(proto::Home{}).id, proto::msg_id::ACK);
  r.run_ms(2);
  EXPECT_EQ(r.dev.state(), proto::State::idle);
}

TEST(Home, FailsAfterTravelPlusTenMillimetres) {
  Rig r;
  r.hal.switch_at = -1000000;
  r.cmd(proto::Home{});
  ASSERT_TRUE(r.run_until([&] { return r.dev.state() == proto::State::faulted; }, 40000));
  EXPECT_EQ(r.dev.fault(), proto::FaultCode::homing_failed);
  std::vector<proto::Fault> f = r.faults();
  ASSERT_EQ(f.size(), 1u);
  EXPECT_EQ(f[0].value_a, 44000) << "(100 + 10) mm at 400 steps/mm";
  EXPECT_EQ(f[0].phase, 0);
  EXPECT_TRUE(r.safe());
}

TEST(Tare, AveragesEightConversionsOrTimesOut) {
  Rig r;
  r.hal.hx_base = 123456;
  EXPECT_EQ(r.cmd(proto::Tare{}).id, proto::msg_id::ACK);
  ASSERT_TRUE(r.run_until([&] { return r.dev.state() == proto::State::idle; }, 2000));
  EXPECT_EQ(r.dev.load_counts(), 0);
  r.hal.hx_base = 123456 + 500;
  r.run_ms(30);
  EXPECT_EQ(r.dev.load_counts(), 500) << "pull positive with positive counts/N";
  r.hal.hx_silent = true;
  r.cmd(proto::Tare{});
  ASSERT_TRUE(r.run_until([&] { return r.dev.state() == proto::State::faulted; }, 2000));
  EXPECT_EQ(r.dev.fault(), proto::FaultCode::load_cell_timeout);
  ASSERT_EQ(r.faults().size(), 1u);
  EXPECT_GE(r.faults()[0].value_a, 500);
}

TEST(Tare, NegativeCalibrationFlipsTheSign) {
  Rig r;
  proto::SetConfig sc;
  sc.config = proto::default_config();
  sc.config.load_counts_per_n = -20000;
  ASSERT_EQ(r.cmd(sc).id, proto::msg_id::ACK);
  r.cmd(proto::Tare{});
  ASSERT_TRUE(r.run_until([&] { return r.dev.state() == proto::State::idle; }, 2000));
  r.hal.hx_base -= 300;
  r.run_ms(30);
  EXPECT_EQ(r.dev.load_counts(), 300);
}

// ---------------------------------------------------------------------------------------------
// Configuration validation.

TEST(Config, RoundTripsAndAppliesARateChange) {
  Rig r;
  proto::SetConfig sc;
  sc.config = proto::default_config();
  sc.config.travel_um = 50000;
  sc.config.hx711_rate_hz = 10;
  EXPECT_EQ(r.cmd(sc).id, proto::msg_id::ACK);
  proto::Config c = r.cmd(proto::GetConfig{}).as<proto::Config>();
  EXPECT_EQ(c.config.travel_um, 50000u);
  EXPECT_EQ(c.config.hx711_rate_hz, 10);
  EXPECT_FALSE(r.hal.hx_fast);
  EXPECT_EQ(r.cmd(Rig::hello()).as<proto::Info>().travel_um, 50000u);
}

struct BadField {
  const char* name;
  std::function<void(proto::DeviceConfig&)> set;
};

class ConfigRejects : public ::testing::TestWithParam<BadField> {};

TEST_P(ConfigRejects, OutOfRangeFieldIsBadValueAndChangesNothing) {
  Rig r;
  proto::SetConfig sc;
  sc.config = proto::default_config();
  GetParam().set(sc.config);
  EXPECT_EQ(nak_of(r.cmd(sc)).error, uint8_t(NakCode::bad_value));
  proto::Config c = r.cmd(proto::GetConfig{}).as<proto::Config>();
  proto::DeviceConfig d = proto::default_config();
  uint8_t a[proto::DeviceConfig::kSize], b[proto::DeviceConfig::kSize];
  proto::pack(c.config, a);
  proto::pack(d, b);
  EXPECT_EQ(0, memcmp(a, b, sizeof a));
}

INSTANTIATE_TEST_SUITE_P(
    EveryLimit, ConfigRejects,
    ::testing::Values(BadField{"steps_per_mm_0", [](proto::DeviceConfig& c) { c.steps_per_mm = 0; }},
                      BadField{"steps_per_mm_big", [](proto::DeviceConfig& c) { c.steps_per_mm = 10001; }},
                      BadField{"max_speed_0", [](proto::DeviceConfig& c) { c.max_speed_um_s = 0; }},
                      BadField{"accel_big", [](proto::DeviceConfig& c) { c.accel_um_s2 = 2000001; }},
                      BadField{"travel_small", [](proto::DeviceConfig& c) { c.travel_um = 999; }},
                      BadField{"home_speed_0", [](proto::DeviceConfig& c) { c.home_speed_um_s = 0; }},
                      BadField{"max_vacuum_small", [](proto::DeviceConfig& c) { c.max_vacuum_pa = 999; }},
                      BadField{"tolerance_small", [](proto::DeviceConfig& c) { c.pressure_tolerance_pa = 9; }},
                      BadField{"timeout_small", [](proto::DeviceConfig& c) { c.pressure_timeout_ms = 99; }},
                      BadField{"heartbeat_big", [](proto::DeviceConfig& c) { c.heartbeat_timeout_ms = 60001; }},
                      BadField{"rate_above_info", [](proto::DeviceConfig& c) { c.sample_rate_hz = core::kMaxSampleRateHz + 1; }},
                      BadField{"counts_per_n_big", [](proto::DeviceConfig& c) { c.load_counts_per_n = 10000001; }},
                      BadField{"rated_0", [](proto::DeviceConfig& c) { c.load_rated_n = 0; }},
                      BadField{"hx711_50", [](proto::DeviceConfig& c) { c.hx711_rate_hz = 50; }},
                      BadField{"hx711_9", [](proto::DeviceConfig& c) { c.hx711_rate_hz = 9; }}),
    [](const ::testing::TestParamInfo<BadField>& i) { return std::string(i.param.name); });

// ---------------------------------------------------------------------------------------------
// Heartbeat.

TEST(Heartbeat, LossAfterHelloTripsTheFault) {
  Rig r(core::reset_cause::power_on, false);
  uint64_t t0 = r.t_us;  // the next pass reads the HELLO
  r.cmd(Rig::hello());
  ASSERT_TRUE(r.run_until([&] { return r.dev.state() == proto::State::faulted; }, 5000));
  EXPECT_EQ(r.dev.fault(), proto::FaultCode::heartbeat_lost);
  EXPECT_GE(r.t_us - t0, 2002000u) << "more than 2000 ms after the HELLO was read";
  EXPECT_LE(r.t_us - t0, 2003000u) << "within one control pass of the timeout";
  EXPECT_TRUE(r.safe());
  ASSERT_EQ(r.faults().size(), 1u);
  EXPECT_GE(r.faults()[0].value_a, 2000);
}

TEST(Heartbeat, KeptAliveByAnyCommandAndNotArmedWithoutHello) {
  Rig r(core::reset_cause::power_on, false);
  r.run_ms(5000);
  EXPECT_EQ(r.dev.state(), proto::State::idle) << "not armed before HELLO";
  r.cmd(Rig::hello());
  for (int i = 0; i < 10; ++i) {
    r.run_ms(1500);
    if (i % 2) {
      r.send(proto::Heartbeat{}, 0);
      r.poll_once();
    } else {
      r.cmd(proto::GetStatus{});
    }
  }
  EXPECT_EQ(r.dev.state(), proto::State::idle);
}

TEST(Heartbeat, TheWatchdogCannotBeSwitchedOffOrMadeShorterThanHalfASecond) {
  Rig r;
  proto::SetConfig sc;
  sc.config = proto::default_config();
  for (uint16_t ms : {0, 1, 499}) {
    sc.config.heartbeat_timeout_ms = ms;
    EXPECT_EQ(nak_of(r.cmd(sc)).error, uint8_t(NakCode::bad_value)) << ms;
  }
  sc.config.heartbeat_timeout_ms = 500;
  EXPECT_EQ(r.cmd(sc).id, proto::msg_id::ACK);
  r.heartbeat_every_ms = 0;
  ASSERT_TRUE(r.run_until([&] { return r.dev.state() == proto::State::faulted; }, 1000));
  EXPECT_EQ(r.dev.fault(), proto::FaultCode::heartbeat_lost);
}

TEST(Link, KnownIdsMatchTheSchema) {
  for (int id = 0; id < 256; ++id)
    EXPECT_EQ(core::Link::known_id(uint8_t(id)), proto::message_name(uint8_t(id)) != nullptr) << id;
}

TEST(Link, EveryHostToDeviceIdOfTheSchemaIsACommand) {
  // Host-to-device ids are those below 0x80 with a name; none may be answered unknown_command.
  Rig r;
  for (int id = 0; id < 0x80; ++id) {
    if (proto::message_name(uint8_t(id)) == nullptr) continue;
    std::vector<uint8_t> f = raw_frame(uint8_t(id), uint8_t(id), 36);  // no command has 36 bytes
    ASSERT_LE(f.size(), proto::kMaxCommandWire);
    size_t from = r.frames.size();
    r.send_raw(f.data(), f.size());
    r.run_ms(20);
    ASSERT_EQ(r.replies(from).size(), 1u) << id;
    if (id == proto::msg_id::HELLO) {
      EXPECT_EQ(r.replies(from)[0].id, proto::msg_id::INFO) << "HELLO is answered whatever its length";
      continue;
    }
    EXPECT_EQ(nak_of(r.replies(from)[0]).error, uint8_t(NakCode::bad_length)) << id;
  }
}

TEST(Link, AFrameLongerThanAnyCommandIsDroppedAsOversized) {
  // The device's receiver holds the longest command (kMaxCommandWire): a longer frame, well formed or not,
  // gets no reply and counts in frames_bad; the receiver takes the next command as usual.
  Rig r;
  std::vector<uint8_t> f = raw_frame(proto::msg_id::HOME, 7, 38);
  ASSERT_EQ(f.size(), proto::kMaxCommandWire + 1);
  auto bad = r.dev.frames_bad();
  size_t from = r.frames.size();
  r.send_raw(f.data(), f.size());
  r.run_ms(20);
  EXPECT_TRUE(r.replies(from).empty());
  EXPECT_EQ(r.dev.frames_bad(), bad + 1);
  std::vector<uint8_t> ok = raw_frame(proto::msg_id::GET_CONFIG, 8, 0);
  from = r.frames.size();
  r.send_raw(ok.data(), ok.size());
  r.run_ms(20);
  ASSERT_EQ(r.replies(from).size(), 1u);
  EXPECT_EQ(r.replies(from)[0].id, proto::msg_id::CONFIG);
}

TEST(Link, EncodeMatchesTheCodecsFrames) {
  proto::Samples s{};
  s.first_counter = 77;
  s.dropped_total = 3;
  s.samples_count = 6;
  for (int i = 0; i < 6; ++i) {
    s.samples[i].t_us = uint32_t(i * 2000);
    s.samples[i].vacuum_pa = 40000 + i;
    s.samples[i].flags = uint8_t(i);
  }
  uint8_t a[proto::kMaxWire], b[proto::kMaxWire];
  size_t na = proto::encode_message(s, 9, a);
  size_t nb = core::Link::encode<proto::Samples, 116>(s, 9, b);
  ASSERT_EQ(na, nb);
  EXPECT_EQ(0, memcmp(a, b, na));
  proto::Status st{};
  st.vacuum_pa = -5;
  st.frames_bad = 0x0100;
  na = proto::encode_message(st, 0, a);
  nb = core::Link::encode(st, 0, b);
  ASSERT_EQ(na, nb);
  EXPECT_EQ(0, memcmp(a, b, na));
}
