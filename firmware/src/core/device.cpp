// The device: command dispatch with NAK precedence, the control pass, faults, safe state, telemetry.
#include "device.h"

#include "../protocol/frame.h"
#include "config.h"

namespace jamrig {
namespace core {

namespace {

}  // namespace

void Device::begin(Hal& hal, uint32_t now_us, uint8_t reset_flags) {
  hal_ = &hal;
  now_us_ = now_us;
  last_poll_us_ = now_us;
  last_cmd_us_ = now_us;
  reset_flags_ = reset_flags;
  cfg_ = proto::default_config();
  load_.begin(now_us);
  apply_config();
  enter_safe();
  state_ = proto::State::idle;
  publish_inputs();
}

void Device::apply_config() {
  travel_steps_ = um_to_steps(int32_t(cfg_.travel_um), cfg_.steps_per_mm);
  accel_steps_s2_ = um_accel_to_steps(cfg_.accel_um_s2, cfg_.steps_per_mm);
  load_.configure(cfg_.load_counts_per_n, cfg_.load_rated_n);
  hal_->set_hx711_fast(cfg_.hx711_rate_hz == 80);
  hal_->sampling_pause(true);
  telemetry_.configure(cfg_.sample_rate_hz, now_us_);
  hal_->sampling_pause(false);
}

uint32_t Device::samples_dropped() const {
  hal_->sampling_pause(true);
  uint32_t n = telemetry_.dropped();
  hal_->sampling_pause(false);
  return n;
}

void Device::enter_safe() {
  motion_.stop(*hal_);
  hal_->set_pump(false);
  hal_->set_valve(false);
  hal_->set_vent(true);
  hal_->set_motor_enable(false);
  motor_on_ = false;
  out_ = ValveOutputs{false, false, true};
  regulator_.set_target(0);
  vacuum_waiting_ = false;
  op_ = Op::none;
}

void Device::phase_event(proto::Phase ph, bool entered) {
  proto::PhaseEvent e;
  e.cycle_id = cycle_.id();
  e.phase = uint8_t(ph);
  e.entered = entered ? 1 : 0;
  e.t_us = now_us_;
  link_.event(e);
}

void Device::end_cycle(proto::CycleStatus status, proto::FaultCode code) {
  phase_event(cycle_.phase(), false);
  proto::CycleResult r;
  r.cycle_id = cycle_.id();
  r.status = uint8_t(status);
  r.fault = uint8_t(code);
  r.peak_counts = cycle_.peak_counts();
  r.peak_position_steps = cycle_.peak_position();
  r.t_us = now_us_;
  link_.event(r);
  state_ = proto::State::idle;
  publish_inputs();  // samples after the CYCLE_RESULT are idle ones, not the cycle's last phase
}

void Device::raise_fault(const FaultInfo& f) {
  bool in_cycle = state_ == proto::State::cycle;
  proto::Phase ph = phase();
  enter_safe();
  fault_ = f.code;
  proto::Fault e;
  e.code = uint8_t(f.code);
  e.phase = uint8_t(ph);
  e.value_a = f.value_a;
  e.value_b = f.value_b;
  e.t_us = now_us_;
  link_.event(e);
  if (in_cycle) end_cycle(proto::CycleStatus::faulted, f.code);
  state_ = proto::State::faulted;
}

uint8_t Device::flags() const {
  uint8_t f = 0;
  if (limit_) f |= proto::flag::limit_top;
  if (out_.pump) f |= proto::flag::pump_on;
  if (out_.valve) f |= proto::flag::valve_open;
  if (out_.vent) f |= proto::flag::vent_open;
  if (motor_on_) f |= proto::flag::motor_enabled;
  if (hal_->step_busy()) f |= proto::flag::moving;
  if (homed_) f |= proto::flag::homed;
  if (load_.tared()) f |= proto::flag::tared;
  return f;
}

void Device::set_vacuum_target(uint32_t pa) {
  regulator_.set_target(pa);
}

void Device::start_home() {
  if (!limit_) homed_ = false;  // the position is unknown until the switch closes
  hal_->set_motor_enable(true);
  motor_on_ = true;
  uint32_t max_steps = uint32_t(um_to_steps(int32_t(cfg_.travel_um + proto::device::kHomingExtraUm), cfg_.steps_per_mm));
  homing_.start(*hal_, motion_, limit_, max_steps, um_speed_to_hps(cfg_.home_speed_um_s, cfg_.steps_per_mm),
                accel_steps_s2_);
}

void Device::start_tare() {
  load_.tare_start(now_us_);
}

void Device::start_move(int32_t target_steps, uint32_t speed_um_s) {
  hal_->set_motor_enable(true);
  motor_on_ = true;
  motion_.start(*hal_, target_steps, um_speed_to_hps(speed_um_s, cfg_.steps_per_mm),
                accel_steps_s2_);
}

OpResult Device::poll_op(Op op, FaultInfo& f) {
  switch (op) {
    case Op::home: {
      int32_t moved = 0;
      OpResult r = homing_.poll(*hal_, motion_, limit_, moved);
      if (r == OpResult::done) homed_ = true;
      if (r == OpResult::failed) {
        f.code = proto::FaultCode::homing_failed;
        f.value_a = moved;
        f.value_b = 0;
      }
      return r;
    }
    case Op::tare: {
      uint32_t waited = 0;
      OpResult r = load_.tare_poll(now_us_, fresh_load_, waited);
      if (r == OpResult::failed) {
        f.code = proto::FaultCode::load_cell_timeout;
        f.value_a = int32_t(waited);
        f.value_b = 0;
      }
      return r;
    }
    case Op::move:
      return motion_.active(*hal_) ? OpResult::running : OpResult::done;
    case Op::none:
      break;
  }
  return OpResult::done;
}

// ---------------------------------------------------------------------------------------------
// Commands

void Device::ack() {
  ++executed_;
  proto::Ack a;
  a.command_id = cmd_id_;
  link_.reply(*hal_, a);
}

void Device::nak(proto::NakCode e) {
  proto::Nak n;
  n.command_id = cmd_id_;
  n.error = uint8_t(e);
  link_.refuse(*hal_, n);
}

// Unpacks one command (bad_length when the payload does not fit), gates it, runs its handler.
template <class M>
void Device::run(const proto::FrameView& f) {
  M m;
  if (!proto::unpack_payload(f.payload, f.payload_len, m)) return nak(proto::NakCode::bad_length);
  if (gate(M::kId)) handle(m);
}

// Only the command ids are decoded here (not visit_payload, whose device-to-host unpackers
// would cost the Uno flash for messages the device never receives); test_link.cpp checks
// that every host-to-device id of the schema gets an answer other than unknown_command.
void Device::dispatch(const Command& c) {
  const proto::FrameView& f = c.frame;
  cmd_id_ = f.msg_id;
  switch (f.msg_id) {
    case proto::Hello::kId: return hello(f);
    case proto::GetConfig::kId: return run<proto::GetConfig>(f);
    case proto::SetConfig::kId: return run<proto::SetConfig>(f);
    case proto::Home::kId: return run<proto::Home>(f);
    case proto::Tare::kId: return run<proto::Tare>(f);
    case proto::Move::kId: return run<proto::Move>(f);
    case proto::SetVacuum::kId: return run<proto::SetVacuum>(f);
    case proto::Vent::kId: return run<proto::Vent>(f);
    case proto::RunCycle::kId: return run<proto::RunCycle>(f);
    case proto::Abort::kId: return run<proto::Abort>(f);
    case proto::Heartbeat::kId: return run<proto::Heartbeat>(f);
    case proto::GetStatus::kId: return run<proto::GetStatus>(f);
    case proto::ClearFault::kId: return run<proto::ClearFault>(f);
    case proto::Bye::kId: return run<proto::Bye>(f);
    default: return nak(proto::NakCode::unknown_command);  // a device-to-host id
  }
}

// HELLO is answered whatever its length (a host of another schema learns this device's hash from
// INFO); only a 4-byte payload equal to this schema's hash opens the gate and arms the watchdog.
void Device::hello(const proto::FrameView& f) {
  proto::Hello m;
  linked_ = proto::unpack_payload(f.payload, f.payload_len, m) && m.schema_hash == proto::kSchemaHash;
  handle(m);
}

bool Device::gate(uint8_t id) {
  if (!linked_ && proto::needs_hello(id)) {
    nak(proto::NakCode::no_hello);
    return false;
  }
  if (state_ == proto::State::faulted && !proto::allowed_when_faulted(id)) {
    nak(proto::NakCode::faulted);
    return false;
  }
  if (proto::needs_idle(id) && state_ != proto::State::idle) {
    nak(proto::NakCode::busy);
    return false;
  }
  return true;
}

void Device::handle(const proto::Hello&) {
  ++executed_;
  proto::Info i;
  i.protocol_version = proto::kProtocolVersion;
  i.schema_hash = proto::kSchemaHash;
  i.fw_major = kFwMajor;
  i.fw_minor = kFwMinor;
  i.fw_patch = kFwPatch;
  i.device_kind = uint8_t(proto::DeviceKind::firmware);
  i.build_flags = kBuildFlags;
  i.max_vacuum_pa = proto::device::kMaxVacuumPa;
  i.travel_um = cfg_.travel_um;
  i.max_sample_rate_hz = kMaxSampleRateHz;
  i.samples_per_frame = proto::device::kSamplesPerFrame;
  link_.reply(*hal_, i);
  // The reset cause, once, when the last reset was not a plain power-on or reset button.
  if (!reset_reported_ && (reset_flags_ & (reset_cause::watchdog | reset_cause::brown_out))) {
    reset_reported_ = true;
    proto::Log l;
    l.level = 2;
    const char* text = (reset_flags_ & reset_cause::watchdog) ? "reset: watchdog" : "reset: brown-out";
    uint8_t n = 0;
    while (text[n] != 0) {
      l.text[n] = text[n];
      ++n;
    }
    l.text_len = n;
    link_.event<proto::Log, 1 + 16>(l);  // the longest text above has 16 characters
  }
}

void Device::handle(const proto::GetConfig&) {
  ++executed_;
  proto::Config c;
  c.config = cfg_;
  link_.reply(*hal_, c);
}

void Device::handle(const proto::SetConfig& m) {
  if (!config_valid(m.config)) return nak(proto::NakCode::bad_value);
  cfg_ = m.config;
  apply_config();
  ack();
}

void Device::handle(const proto::Home&) {
  ack();
  state_ = proto::State::busy;
  op_ = Op::home;
  start_home();
}

void Device::handle(const proto::Tare&) {
  ack();
  state_ = proto::State::busy;
  op_ = Op::tare;
  start_tare();
}

void Device::handle(const proto::Move& m) {
  if (m.target_um < 0 || uint32_t(m.target_um) > cfg_.travel_um || m.speed_um_s == 0 ||
      m.speed_um_s > cfg_.max_speed_um_s)
    return nak(proto::NakCode::bad_value);
  if (!homed_) return nak(proto::NakCode::not_homed);
  ack();
  start_move(um_to_steps(m.target_um, cfg_.steps_per_mm), m.speed_um_s);
  if (motion_.active(*hal_)) {
    state_ = proto::State::busy;
    op_ = Op::move;
  }
}

void Device::handle(const proto::SetVacuum& m) {
  if (m.target_pa > proto::device::kMaxVacuumPa) return nak(proto::NakCode::bad_value);
  ack();
  set_vacuum_target(m.target_pa);
  vacuum_waiting_ = m.target_pa > 0 && state_ != proto::State::cycle;
  if (vacuum_waiting_) vacuum_wait_.start(now_us_, cfg_.pressure_timeout_ms);
}

void Device::handle(const proto::Vent&) {
  ack();
  set_vacuum_target(0);
  vacuum_waiting_ = false;
  out_ = ValveOutputs{false, false, true};
  hal_->set_pump(false);
  hal_->set_valve(false);
  hal_->set_vent(true);
}

void Device::handle(const proto::RunCycle& m) {
  if (!cycle_valid(m.params, cfg_)) return nak(proto::NakCode::bad_value);
  ack();
  vacuum_waiting_ = false;
  state_ = proto::State::cycle;
  cycle_.start(*this, m.params, now_us_);
  publish_inputs();  // samples from the cycle's first PHASE_EVENT on carry its phase
}

void Device::handle(const proto::Abort&) {
  bool in_cycle = state_ == proto::State::cycle;
  enter_safe();
  ack();
  if (in_cycle) end_cycle(proto::CycleStatus::aborted, proto::FaultCode::aborted);
  if (state_ != proto::State::faulted) state_ = proto::State::idle;
}

void Device::handle(const proto::GetStatus&) {
  ++executed_;
  proto::Status s;
  s.state = uint8_t(state_);
  s.phase = uint8_t(phase());
  s.fault = uint8_t(fault_);
  s.flags = flags();
  s.position_steps = hal_->step_position();
  s.vacuum_pa = vacuum_pa_;
  s.load_counts = load_.counts();
  s.uptime_ms = uptime_ms_;
  s.commands_executed = executed_;
  s.samples_dropped = samples_dropped();
  s.frames_bad = link_.frames_bad();
  link_.reply(*hal_, s);
}

void Device::handle(const proto::ClearFault&) {
  if (state_ == proto::State::faulted) {
    if (fault_ == proto::FaultCode::limit_switch || fault_ == proto::FaultCode::homing_failed)
      homed_ = false;
    fault_ = proto::FaultCode::none;
    state_ = proto::State::idle;
  }
  ack();
}

void Device::handle(const proto::Bye&) {
  handle(proto::Abort{});  // the safe state; a running cycle ends aborted
  linked_ = false;
}

// ---------------------------------------------------------------------------------------------
// The control pass

void Device::sample_tick(uint32_t now_us, int32_t position_steps, bool moving) {
  if (!telemetry_.due(now_us)) return;
  proto::Sample* s = telemetry_.slot();  // written in place: no copy in the interrupt
  if (s == nullptr) return;
  SampleInputs in = inputs_[inputs_at_];  // read once, before the stores (which may alias it)
  s->t_us = now_us;
  s->position_steps = position_steps;
  s->vacuum_pa = in.vacuum_pa;
  s->load_counts = in.load_counts;
  s->phase = in.phase;
  s->flags = uint8_t(in.flags | (moving ? proto::flag::moving : 0));
  telemetry_.commit();
}

void Device::publish_inputs() {
  uint8_t next = uint8_t(inputs_at_ ^ 1u);
  SampleInputs& in = inputs_[next];
  in.vacuum_pa = vacuum_pa_;
  in.load_counts = load_.counts();
  in.phase = uint8_t(phase());
  in.flags = uint8_t(flags() & ~proto::flag::moving);
  JAMRIG_BARRIER();  // the copy is complete before the interrupt may read it
  inputs_at_ = next;
}

void Device::send_samples() {
  // The ready batches the transmit queue has room for, at most two a call (a slow pass leaves
  // more than one; without a bound a line kept full would hold the pass here for good). A pass
  // calls it before each command it takes and after its outputs.
  for (uint8_t k = 0; k < 2; ++k) {
    uint8_t n = telemetry_.batch(now_us_);
    if (n == 0) return;
    // Header + counters + samples + CRC, plus COBS overhead and the delimiter.
    uint16_t wire = uint16_t(proto::kHeaderBytes + proto::Samples::kFixedSize + proto::Sample::kSize * n +
                             proto::kCrcBytes + 2);
    if (!link_.stream_room(*hal_, wire)) return;
    const proto::Sample* samples[proto::device::kSamplesPerFrame];
    for (uint8_t i = 0; i < n; ++i) samples[i] = &telemetry_.sample(i);
    link_.stream(*hal_, telemetry_.first_counter(), telemetry_.dropped_so_far(), samples, n);
    telemetry_.pop(n);
  }
}

void Device::poll(uint32_t now_us) {
  uint32_t dt = now_us - last_poll_us_;
  last_poll_us_ = now_us;
  now_us_ = now_us;
  uptime_rem_us_ += dt;
  while (uptime_rem_us_ >= 1000u) {  // usually 0 or 1 rounds: cheaper than a division
    uptime_rem_us_ -= 1000u;
    ++uptime_ms_;
  }

  // Inputs. The switch is read before the step generator's state (see faults.cpp).
  uint16_t mv = hal_->vacuum_mv();
  if (mv != vacuum_mv_ || !vacuum_valid_) {  // the ADC average changes far less often than passes
    vacuum_mv_ = mv;
    vacuum_pa_ = vacuum_pa_from_mv(mv);
    vacuum_valid_ = true;
  }
  fresh_load_ = load_.poll(*hal_, now_us);
  limit_ = hal_->limit_top();

  // Faults first: a fault reaches the safe state in this pass, before anything else runs.
  FaultInfo f{proto::FaultCode::none, 0, 0};
  if (state_ != proto::State::faulted) {
    bool homing = (state_ == proto::State::busy && op_ == Op::home) ||
                  (state_ == proto::State::cycle && cycle_.phase() == proto::Phase::home);
    FaultInputs in;
    in.vacuum_pa = vacuum_pa_;
    in.vacuum_mv = vacuum_mv_;
    in.sensor_out_of_range = vacuum_sensor_out_of_range(vacuum_mv_);
    in.limit_top = limit_;
    in.estop = hal_->estop();
    in.moving = hal_->step_busy();
    in.homing = homing;
    in.position = hal_->step_position();
    static_assert(proto::device::kLimitAllowanceUm % 1000u == 0, "the allowance is whole millimetres");
    in.limit_zone = int32_t(cfg_.steps_per_mm) * int32_t(proto::device::kLimitAllowanceUm / 1000u);
    in.travel_steps = travel_steps_;
    in.heartbeat_armed = linked_;
    in.us_since_command = uint32_t(now_us - last_cmd_us_);
    in.overloaded = fresh_load_ && load_.overloaded();  // judged on each new conversion
    in.load_counts = load_.counts();
    in.us_since_conversion = load_.us_since_conversion(now_us);
    if (check_faults(in, cfg_, f)) raise_fault(f);
  }

  // Commands (a bounded number of frames per pass), each after a ready SAMPLES batch: a command
  // that plans a move takes some 10,000 cycles and its reply goes out first, so the sample ring
  // should be as empty as it can be before each one.
  for (uint8_t i = 0; i < 4; ++i) {
    send_samples();
    Command c;
    Link::Rx r = link_.poll(*hal_, c);
    if (r == Link::Rx::none) break;
    last_cmd_us_ = now_us;
    if (r == Link::Rx::command) dispatch(c);
  }

  // Operations.
  if (state_ == proto::State::busy) {
    OpResult r = poll_op(op_, f);
    if (r == OpResult::done) {
      state_ = proto::State::idle;
      op_ = Op::none;
    } else if (r == OpResult::failed) {
      raise_fault(f);
    }
  } else if (state_ == proto::State::cycle) {
    OpResult r = cycle_.poll(*this, now_us, f);
    if (r == OpResult::done) end_cycle(proto::CycleStatus::complete, proto::FaultCode::none);
    else if (r == OpResult::failed) raise_fault(f);
  }
  if (vacuum_waiting_) {
    if (regulator_.within(vacuum_pa_, cfg_.pressure_tolerance_pa)) {
      vacuum_waiting_ = false;
    } else if (vacuum_wait_.expired(now_us)) {
      FaultInfo t{proto::FaultCode::pressure_timeout, vacuum_pa_, int32_t(regulator_.target())};
      raise_fault(t);
    }
  }

  // Outputs.
  if (state_ != proto::State::faulted) out_ = regulator_.update(vacuum_pa_, cfg_.pressure_tolerance_pa);
  hal_->set_pump(out_.pump);
  hal_->set_valve(out_.valve);
  hal_->set_vent(out_.vent);
  motion_.update(*hal_);

  // Transmit (replies, events, then a ready SAMPLES batch); publish what the samples report.
  link_.flush(*hal_);
  send_samples();
  publish_inputs();
}

}  // namespace core
}  // namespace jamrig
