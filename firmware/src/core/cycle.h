// The six-phase cycle (home, tare, condition, approach, jam, lift) as a non-blocking state machine.
#pragma once
#include <stdint.h>

#include "../protocol/messages_gen.h"
#include "compiler.h"
#include "faults.h"
#include "loadcell.h"
#include "vacuum.h"

namespace jamrig {
namespace core {

class Device;

class Cycle {
 public:
  void start(Device& d, const proto::CycleParams& p, uint32_t now_us);
  // One pass. failed: `fault` says why (the device then ends the cycle as faulted).
  JAMRIG_NOINLINE OpResult poll(Device& d, uint32_t now_us, FaultInfo& fault);
  proto::Phase phase() const { return phase_; }
  uint16_t id() const { return p_.cycle_id; }
  int32_t peak_counts() const { return peak_counts_; }
  int32_t peak_position() const { return peak_pos_; }

 private:
  enum class Step : uint8_t { run, pump, hold, vent, settle };
  void enter(Device& d, proto::Phase ph, uint32_t now_us);
  bool wait_pressure(Device& d, uint32_t now_us, bool vent, FaultInfo& fault, bool& failed);

  proto::CycleParams p_;  // set by start()
  proto::Phase phase_;
  Step step_;
  uint8_t left_;
  Deadline wait_;
  uint32_t step_start_us_;
  int32_t peak_counts_;
  int32_t peak_pos_;
};

}  // namespace core
}  // namespace jamrig
