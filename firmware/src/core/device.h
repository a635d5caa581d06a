// The device: owns every core component, dispatches commands and runs one control pass per poll().
#pragma once
#include <stdint.h>

#include "../protocol/messages_gen.h"
#include "compiler.h"
#include "cycle.h"
#include "faults.h"
#include "hal.h"
#include "homing.h"
#include "link.h"
#include "loadcell.h"
#include "motion.h"
#include "telemetry.h"
#include "vacuum.h"

namespace jamrig {
namespace core {

// Every member starts at zero: give a Device static storage (the firmware's global, in .bss) or
// value-initialise it (`Device d{};`), then call begin(). No constructor stores the zeros, which
// saves the Uno some 750 bytes of flash.
class Device {
 public:
  // Power-up: the safe state, default configuration; reset_flags are reset_cause bits.
  void begin(Hal& hal, uint32_t now_us, uint8_t reset_flags);
  // One control pass: inputs, commands, operations, faults, outputs, telemetry, transmit.
  void poll(uint32_t now_us);
  // Sampling, called by the sampling interrupt (on the Uno, Timer0's compare match) with the step
  // generator's position and state at that instant: takes a sample when one is due, with the
  // inputs the last control pass published.
  JAMRIG_NOINLINE void sample_tick(uint32_t now_us, int32_t position_steps, bool moving);
  // When sample_tick() should run next.
  uint32_t next_sample_us() const { return telemetry_.next_us(); }

  proto::State state() const { return state_; }
  proto::FaultCode fault() const { return fault_; }
  proto::Phase phase() const { return state_ == proto::State::cycle ? cycle_.phase() : proto::Phase::idle; }
  uint8_t flags() const;
  const proto::DeviceConfig& config() const { return cfg_; }
  uint32_t commands_executed() const { return executed_; }
  uint16_t frames_bad() const { return link_.frames_bad(); }
  uint32_t samples_dropped() const;
  int32_t vacuum_pa() const { return vacuum_pa_; }
  int32_t load_counts() const { return load_.counts(); }
  bool homed() const { return homed_; }
  uint32_t vacuum_target() const { return regulator_.target(); }

  // Command handlers (called by the dispatcher with the decoded message).
  JAMRIG_NOINLINE void handle(const proto::Hello& m);
  JAMRIG_NOINLINE void handle(const proto::GetConfig& m);
  JAMRIG_NOINLINE void handle(const proto::SetConfig& m);
  JAMRIG_NOINLINE void handle(const proto::Home& m);
  JAMRIG_NOINLINE void handle(const proto::Tare& m);
  JAMRIG_NOINLINE void handle(const proto::Move& m);
  JAMRIG_NOINLINE void handle(const proto::SetVacuum& m);
  JAMRIG_NOINLINE void handle(const proto::Vent& m);
  JAMRIG_NOINLINE void handle(const proto::RunCycle& m);
  JAMRIG_NOINLINE void handle(const proto::Abort& m);
  JAMRIG_NOINLINE void handle(const proto::GetStatus& m);
  JAMRIG_NOINLINE void handle(const proto::ClearFault& m);
  JAMRIG_NOINLINE void handle(const proto::Bye& m);
  template <class M>
  void handle(const M&) {}  // HEARTBEAT: the pass that read it restarted the watchdog; nothing else
  // NAK precedence after bad_length: no_hello, faulted, then busy; false when the command was refused.
  bool gate(uint8_t id);  // device-to-host messages never reach here (NAKed before decoding)

 private:
  friend class Cycle;
  enum class Op : uint8_t { none, home, tare, move };

  JAMRIG_NOINLINE void dispatch(const Command& c);
  void hello(const proto::FrameView& f);
  template <class M>
  void run(const proto::FrameView& f);
  JAMRIG_NOINLINE void ack();
  JAMRIG_NOINLINE void nak(proto::NakCode e);
  void enter_safe();
  JAMRIG_NOINLINE void raise_fault(const FaultInfo& f);
  JAMRIG_NOINLINE void end_cycle(proto::CycleStatus status, proto::FaultCode code);
  JAMRIG_NOINLINE void phase_event(proto::Phase ph, bool entered);
  void apply_config();
  void start_home();
  void start_tare();
  void start_move(int32_t target_steps, uint32_t speed_um_s);
  OpResult poll_op(Op op, FaultInfo& f);
  void set_vacuum_target(uint32_t pa);
  void publish_inputs();
  JAMRIG_NOINLINE void send_samples();

  Hal* hal_;
  Link link_;
  Telemetry telemetry_;
  // What the sampling interrupt reads: two copies, the control pass writes the one not in use
  // and then flips `inputs_at_` (one byte, atomic), so a sample never sees half an update.
  struct SampleInputs {
    int32_t vacuum_pa;
    int32_t load_counts;
    uint8_t phase;
    uint8_t flags;  // without `moving`, which the interrupt reads from the step generator
  };
  SampleInputs inputs_[2];
  volatile uint8_t inputs_at_;
  Motion motion_;
  Homing homing_;
  LoadCell load_;
  VacuumRegulator regulator_;
  Deadline vacuum_wait_;
  Cycle cycle_;
  proto::DeviceConfig cfg_;  // set by begin()
  proto::State state_;
  proto::FaultCode fault_;
  Op op_;
  uint8_t cmd_id_;
  uint8_t reset_flags_;
  bool reset_reported_;
  bool homed_;
  bool motor_on_;
  bool linked_;  // a HELLO with this schema's hash and no BYE since: commands open, watchdog armed
  bool vacuum_waiting_;
  bool fresh_load_;
  bool limit_;
  uint16_t vacuum_mv_;
  int32_t vacuum_pa_;
  bool vacuum_valid_;
  int32_t travel_steps_;
  uint32_t accel_steps_s2_;  // cfg_.accel_um_s2 in steps/s^2 (three divisions a move fewer)
  ValveOutputs out_;
  uint32_t now_us_;
  uint32_t last_cmd_us_;
  uint32_t uptime_ms_;
  uint32_t uptime_rem_us_;
  uint32_t last_poll_us_;
  uint32_t executed_;
};

}  // namespace core
}  // namespace jamrig
