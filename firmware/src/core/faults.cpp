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
  if (in.vacuum_pa > int32_t(cfg.max_vacuum_pa))
    return set(out, proto::FaultCode::over_vacuum, in.vacuum_pa, int32_t(cfg.max_vacuum_pa));
  // A reading no working sensor produces (value_b = the reading in mV, not a trip level).
  if (in.sensor_out_of_range) return set(out, proto::FaultCode::over_vacuum, in.vacuum_pa, in.vacuum_mv);
  // The switch closed during a move beyond its own release travel below home: a hit.
  if (in.moving && in.limit_top && !in.homing && in.position > in.limit_zone)
    return set(out, proto::FaultCode::limit_switch, in.position, 0);
  // The step counter outside the travel during a move (a bug or a lost count): stop.
  if (in.moving && !in.homing && (in.position > in.travel_steps || in.position < -in.limit_zone))
    return set(out, proto::FaultCode::travel_limit, in.position, in.travel_steps);
  if (in.overloaded) return set(out, proto::FaultCode::overload, in.load_counts, 0);
  // Times compare in microseconds (a division per pass would cost the Uno 40 us each).
  if (in.us_since_conversion >= (proto::device::kConversionTimeoutMs + 1u) * 1000u)
    return set(out, proto::FaultCode::load_cell_timeout, int32_t(in.us_since_conversion / 1000u), 0);
  if (in.heartbeat_armed &&
      in.us_since_command >= (uint32_t(cfg.heartbeat_timeout_ms) + 1u) * 1000u)
    return set(out, proto::FaultCode::heartbeat_lost, int32_t(in.us_since_command / 1000u), 0);
  return false;
}

}  // namespace core
}  // namespace jamrig
