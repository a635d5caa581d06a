// Fault detection for one control pass.
#include "faults.h"

#include "config.h"

namespace jamrig {
namespace core {

static bool set(FaultInfo& out, proto::FaultCode code, int32_t a, int32_t b) {
  out.code = code;
  out.value_a = a;
  out.value_b = b;
  return true;
}

bool check_faults(const FaultInputs& in, const proto::DeviceConfig& cfg, FaultInfo& out) {
  if (in.estop) return set(out, proto::FaultCode::estop, 0, 0);
  if (in.sensor_out_of_range || in.vacuum_pa > int32_t(cfg.max_vacuum_pa))
    return set(out, proto::FaultCode::over_vacuum, in.vacuum_pa, in.vacuum_mv);
  if (in.moving && in.limit_top && !in.homing) {
    // Near home the switch is expected to be closed (its release zone); elsewhere it is a hit.
    bool near_home = in.position <= in.limit_zone && in.position >= -in.limit_zone;
    if (!near_home) return set(out, proto::FaultCode::limit_switch, in.position, 0);
  }
  if (in.moving && !in.homing &&
      (in.position > in.travel_steps || in.position < -in.limit_zone))
    return set(out, proto::FaultCode::travel_limit, in.position, in.travel_steps);
  if (in.overloaded) return set(out, proto::FaultCode::overload, in.load_counts, 0);
  if (in.load_watched && in.ms_since_conversion >= kTareTimeoutMs)
    return set(out, proto::FaultCode::load_cell_timeout, int32_t(in.ms_since_conversion), 0);
  if (in.heartbeat_armed && cfg.heartbeat_timeout_ms > 0 &&
      in.ms_since_command >= cfg.heartbeat_timeout_ms)
    return set(out, proto::FaultCode::heartbeat_lost, int32_t(in.ms_since_command), 0);
  return false;
}

}  // namespace core
}  // namespace jamrig
