// Test support: a fake board (stepper, vacuum plant, HX711, switch, UART) and a rig that drives the core.
#pragma once
#include <stdint.h>

#include <gtest/gtest.h>

#include <cmath>
#include <deque>
#include <functional>
#include <vector>

#include "../src/core/config.h"
#include "../src/core/device.h"
#include "../src/core/hal.h"
#include "../src/protocol/frame.h"

namespace jamrig {
namespace test {

// The fake board with a small plant: the bag's vacuum, a load cell pulled while lifting, a top
// switch at physical position 0, and a UART draining at a fixed byte rate.
class FakeHal : public core::Hal {
 public:
  // --- plant state and knobs (tests read and set these directly) ---
  uint64_t now_ns = 0;
  bool pump = false, valve = false, vent = true, motor = false, hx_fast = false;
  bool busy = false, down = false;
  uint32_t remaining = 0, interval_ns = 0;
  uint64_t next_step_ns = 0;
  int32_t position = 0;        // the step counter the core sees
  int32_t phys = 12000;        // true position in steps below the switch
  int32_t switch_at = 0;       // switch closed while phys <= switch_at
  int force_limit = -1;        // -1 follow the plant, 0 open, 1 closed
  int limit_closes_after = -1;  // >= 0: the switch reads closed from this many reads on (as if it closed then)
  bool record_steps = false;
  std::vector<uint64_t> step_times_ns;
  double vac_pa = 0;
  double pump_max_pa = 95000, pump_tau_s = 0.3, vent_tau_s = 0.1;
  int forced_mv = -1;          // >= 0 overrides the sensor output
  int32_t hx_base = 80000;     // dead load in raw counts
  bool hx_silent = false;
  uint64_t hx_next_us = 0;
  std::function<int32_t(const FakeHal&)> pull;  // extra raw counts from the plant
  int32_t contact_phys = -1;   // where the bag touches the cube (set by the tests)
  int32_t force_load = 0;      // extra raw counts (overload injection)
  bool estop_on = false;
  std::deque<uint8_t> rx;
  std::deque<uint8_t> tx_queue;
  std::vector<uint8_t> tx_sent;
  uint16_t tx_cap = 160;
  double tx_bytes_per_s = 11520;  // 115200 baud, 8N1
  double tx_credit = 0;
  bool tx_blocked = false;
  int pump_starts = 0;

  void sampling_pause(bool) override {}  // the tests run the sampling "interrupt" between passes

  // Moves the plant to time t (us): steps, vacuum, UART drain.
  void advance(uint64_t t_us) {
    uint64_t t_ns = t_us * 1000;
    while (busy && next_step_ns <= t_ns) {
      position += down ? 1 : -1;
      phys += down ? 1 : -1;
      if (record_steps) step_times_ns.push_back(next_step_ns);
      if (--remaining == 0) busy = false;
      next_step_ns += interval_ns;
    }
    double dt = double(t_ns - now_ns) * 1e-9;
    if (pump && valve) vac_pa += (pump_max_pa - vac_pa) * (1 - std::exp(-dt / pump_tau_s));
    if (vent) vac_pa -= vac_pa * (1 - std::exp(-dt / vent_tau_s));
    if (!tx_blocked) {
      tx_credit += dt * tx_bytes_per_s;
      while (tx_credit >= 1 && !tx_queue.empty()) {
        tx_sent.push_back(tx_queue.front());
        tx_queue.pop_front();
        tx_credit -= 1;
      }
      if (tx_queue.empty()) tx_credit = 0;
    }
    now_ns = t_ns;
  }

  void set_pump(bool on) override {
    if (on && !pump) ++pump_starts;
    pump = on;
  }
  void set_valve(bool open) override { valve = open; }
  void set_vent(bool open) override { vent = open; }
  void set_motor_enable(bool on) override { motor = on; }
  void set_hx711_fast(bool fast) override { hx_fast = fast; }
  void step_start(bool d, uint32_t steps, uint32_t interval) override {
    down = d;
    remaining = steps;
    interval_ns = interval;
    busy = steps > 0;
    next_step_ns = now_ns + interval;
  }
  void step_set_interval(uint32_t interval) override { interval_ns = interval; }
  void step_stop() override {
    busy = false;
    remaining = 0;
  }
  bool step_busy() override { return busy; }
  uint32_t step_remaining() override { return remaining; }
  int32_t step_position() override { return position; }
  void step_set_position(int32_t p) override { position = p; }
  uint16_t vacuum_mv() override {
    if (forced_mv >= 0) return uint16_t(forced_mv);
    double mv = 4600.0 - vac_pa * 4400.0 / 115000.0;
    return uint16_t(mv < 0 ? 0 : mv);
  }
  bool hx711_ready() override { return !hx_silent && now_ns / 1000 >= hx_next_us; }
  int32_t hx711_read() override {
    uint64_t period = hx_fast ? 12500 : 100000;
    hx_next_us = now_ns / 1000 + period;
    int32_t v = hx_base + force_load;
    if (pull) v += pull(*this);
    return v;
  }
  bool limit_top() override {
    if (limit_closes_after == 0) force_limit = 1;
    if (limit_closes_after >= 0) --limit_closes_after;
    return force_limit >= 0 ? force_limit == 1 : phys <= switch_at;
  }
  bool estop() override { return estop_on; }
  int16_t rx_byte() override {
    if (rx.empty()) return -1;
    uint8_t b = rx.front();
    rx.pop_front();
    return b;
  }
  uint16_t tx_free() override { return uint16_t(tx_cap - tx_queue.size()); }
  void tx_write(const uint8_t* d, uint16_t n) override {
    for (uint16_t i = 0; i < n; ++i) tx_queue.push_back(d[i]);
  }
};

// A frame the device sent, decoded to id, seq and payload bytes.
struct Frame {
  uint8_t id;
  uint8_t seq;
  std::vector<uint8_t> payload;
  uint64_t t_us;  // rig time at which the frame left the UART
  template <class M>
  M as() const {
    M m{};
    EXPECT_TRUE(proto::unpack_payload(payload.data(), payload.size(), m)) << "frame id " << int(id);
    return m;
  }
};

// The core on the fake board, polled every `poll_us` of simulated time.
class Rig {
 public:
  FakeHal hal;
  core::Device dev{};  // value-initialised: every member zero until begin()
  uint64_t t_us = 0;
  uint32_t poll_us = 1000;
  std::vector<Frame> frames;
  uint8_t next_seq = 1;
  uint32_t heartbeat_every_ms = 0;  // > 0: send HEARTBEAT this often while running
  uint64_t last_hb_us = 0;

  // A host that has said HELLO (with this schema's hash) and keeps the link alive with a
  // HEARTBEAT every 100 ms, as jamrig's host does; `linked = false`: a device nobody said HELLO to.
  explicit Rig(uint8_t reset_flags = core::reset_cause::power_on, bool linked = true) {
    dev.begin(hal, 0, reset_flags);
    if (!linked) return;
    cmd(hello());
    heartbeat_every_ms = 100;
    base_executed = dev.commands_executed();
  }
  // A HELLO carrying this schema's hash (the one the device accepts).
  static proto::Hello hello() {
    proto::Hello h{};
    h.schema_hash = proto::kSchemaHash;
    return h;
  }
  uint32_t base_executed = 0;  // the HELLO the constructor sent
  uint32_t executed() const { return dev.commands_executed() - base_executed; }

  // The sampling interrupt: every sample falling due before the pass at until_us, each at its own
  // time (one due at the pass's own instant comes just after it).
  void sample_until(uint64_t until_us) {
    for (int guard = 0; guard < 100000; ++guard) {
      uint32_t at = dev.next_sample_us();
      if (int32_t(uint32_t(until_us) - at) <= 0) return;
      if (at > hal.now_ns / 1000) hal.advance(at);
      dev.sample_tick(at, hal.position, hal.busy);
      if (dev.next_sample_us() == at) return;  // sampling is off
    }
  }
  void poll_once() {
    t_us += poll_us;
    sample_until(t_us);
    hal.advance(t_us);
    dev.poll(uint32_t(t_us));
    collect();
    if (heartbeat_every_ms && t_us - last_hb_us >= uint64_t(heartbeat_every_ms) * 1000) {
      last_hb_us = t_us;
      send(proto::Heartbeat{});
    }
  }
  void run_ms(uint32_t ms) {
    uint64_t end = t_us + uint64_t(ms) * 1000;
    while (t_us < end) poll_once();
  }
  // Runs until pred() or the time limit; true when pred() became true.
  bool run_until(const std::function<bool()>& pred, uint32_t max_ms) {
    uint64_t end = t_us + uint64_t(max_ms) * 1000;
    while (t_us < end) {
      poll_once();
      if (pred()) return true;
    }
    return false;
  }

  void send_raw(const uint8_t* p, size_t n) {
    for (size_t i = 0; i < n; ++i) hal.rx.push_back(p[i]);
  }
  template <class M>
  uint8_t send(const M& m, int seq = -1) {
    uint8_t s = seq >= 0 ? uint8_t(seq) : next_seq++;
    uint8_t wire[proto::kMaxWire];
    size_t n = proto::encode_message(m, s, wire);
    send_raw(wire, n);
    return s;
  }
  // Sends a command and runs until its reply (a frame below 0x90 with its seq) arrives.
  template <class M>
  Frame cmd(const M& m, int seq = -1) {
    size_t from = frames.size();
    uint8_t s = send(m, seq);
    Frame out{0, 0, {}, 0};
    bool got = run_until(
        [&] {
          for (size_t i = from; i < frames.size(); ++i)
            if (frames[i].id < proto::msg_id::SAMPLES && frames[i].seq == s) {
              out = frames[i];
              return true;
            }
          return false;
        },
        200);
    EXPECT_TRUE(got) << "no reply to command " << int(M::kId);
    return out;
  }

  std::vector<Frame> of(uint8_t id, size_t from = 0) const {
    std::vector<Frame> out;
    for (size_t i = from; i < frames.size(); ++i)
      if (frames[i].id == id) out.push_back(frames[i]);
    return out;
  }

  proto::Status status() { return cmd(proto::GetStatus{}).as<proto::Status>(); }

  // Replies (ACK, NAK and data replies) received since frame index `from`.
  std::vector<Frame> replies(size_t from = 0) const {
    std::vector<Frame> out;
    for (size_t i = from; i < frames.size(); ++i)
      if (frames[i].id < proto::msg_id::SAMPLES) out.push_back(frames[i]);
    return out;
  }

  // The FAULT events received so far (after letting the transmit queue drain).
  std::vector<proto::Fault> faults() {
    run_ms(10);
    std::vector<proto::Fault> out;
    for (const Frame& f : of(proto::msg_id::FAULT)) out.push_back(f.as<proto::Fault>());
    return out;
  }

  bool safe() const { return !hal.pump && !hal.valve && hal.vent && !hal.busy; }

 private:
  void collect() {
    while (read_ < hal.tx_sent.size()) {
      proto::FrameReceiver::Result r = rx_.push(hal.tx_sent[read_++]);
      if (r == proto::FrameReceiver::Result::frame) {
        const proto::FrameView& f = rx_.frame();
        frames.push_back(Frame{f.msg_id, f.seq, std::vector<uint8_t>(f.payload, f.payload + f.payload_len), t_us});
      } else if (r == proto::FrameReceiver::Result::error) {
        ADD_FAILURE() << "device sent a bad frame: " << proto::decode_error_name(rx_.error());
      }
    }
  }
  proto::FrameReceiver rx_;
  size_t read_ = 0;
};

// Default cycle parameters for the tests (short waits).
inline proto::CycleParams test_cycle(uint16_t id = 7) {
  proto::CycleParams p{};
  p.target_vacuum_pa = 40000;
  p.down_speed_um_s = 10000;
  p.lift_speed_um_s = 4000;
  p.approach_travel_um = 20000;
  p.lift_travel_um = 10000;
  p.settle_ms = 200;
  p.conditioning_pa = 40000;
  p.conditioning_pulses = 2;
  p.reapply_count = 2;
  p.cycle_id = id;
  return p;
}

inline proto::RunCycle run_cycle(const proto::CycleParams& p) {
  proto::RunCycle m;
  m.params = p;
  return m;
}

}  // namespace test
}  // namespace jamrig
