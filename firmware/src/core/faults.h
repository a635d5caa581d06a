// Fault detection: the checks DEVICE.md runs on every control pass, in a fixed order.
#pragma once
#include <stdint.h>

#include "../protocol/messages_gen.h"

namespace jamrig {
namespace core {

struct FaultInfo {
  proto::FaultCode code;
  int32_t value_a;
  int32_t value_b;
};

// What the checks look at in one pass.
struct FaultInputs {
  int32_t vacuum_pa;
  uint16_t vacuum_mv;
  bool sensor_out_of_range;
  bool limit_top;
  bool estop;
  bool moving;           // step generator running
  bool homing;           // homing may close the switch
  int32_t position;      // steps
  int32_t limit_zone;    // steps below home where the closed switch is expected (kLimitAllowanceUm)
  int32_t travel_steps;
  bool heartbeat_armed;
  uint32_t us_since_command;
  bool overloaded;
  int32_t load_counts;
  uint32_t us_since_conversion;
};

// Finds the first fault in this pass; false when there is none.
bool check_faults(const FaultInputs& in, const proto::DeviceConfig& cfg, FaultInfo& out);

}  // namespace core
}  // namespace jamrig
