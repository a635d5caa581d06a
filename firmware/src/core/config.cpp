// Device configuration defaults, validation and unit conversions.
#include "config.h"

namespace jamrig {
namespace core {

proto::DeviceConfig default_config() {
  proto::DeviceConfig c;
  c.steps_per_mm = 400;
  c.max_speed_um_s = 20000;
  c.accel_um_s2 = 100000;
  c.travel_um = 100000;
  c.home_speed_um_s = 5000;
  c.max_vacuum_pa = 90000;
  c.pressure_tolerance_pa = 1000;
  c.pressure_timeout_ms = 10000;
  c.heartbeat_timeout_ms = 2000;
  c.sample_rate_hz = 100;
  c.load_counts_per_n = 20000;
  c.load_rated_n = 50;
  c.hx711_rate_hz = 80;
  return c;
}

bool config_valid(const proto::DeviceConfig& c) {
  if (!proto::in_range(c)) return false;
  if (c.hx711_rate_hz != 10 && c.hx711_rate_hz != 80) return false;
  return c.sample_rate_hz <= kMaxSampleRateHz;
}

bool cycle_valid(const proto::CycleParams& p, const proto::DeviceConfig& c) {
  if (!proto::in_range(p)) return false;
  if (p.target_vacuum_pa > kInfoMaxVacuumPa || p.conditioning_pa > kInfoMaxVacuumPa) return false;
  return p.contact_depth_um <= c.travel_um;
}

int32_t um_to_steps(int32_t um, uint16_t steps_per_mm) {
  bool neg = um < 0;
  uint32_t u = neg ? uint32_t(-(um + 1)) + 1u : uint32_t(um);
  uint32_t whole = (u / 1000u) * steps_per_mm;
  uint32_t part = ((u % 1000u) * steps_per_mm + 500u) / 1000u;  // rounded, half up
  int32_t s = int32_t(whole + part);
  return neg ? -s : s;
}

}  // namespace core
}  // namespace jamrig
