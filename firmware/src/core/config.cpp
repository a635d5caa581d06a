// Device configuration validation and unit conversions.
#include "config.h"

namespace jamrig {
namespace core {

bool config_valid(const proto::DeviceConfig& c) {
  if (!proto::in_range(c)) return false;
  if (c.hx711_rate_hz != 10 && c.hx711_rate_hz != 80) return false;
  return c.sample_rate_hz <= kMaxSampleRateHz;
}

bool cycle_valid(const proto::CycleParams& p, const proto::DeviceConfig& c) {
  if (!proto::in_range(p)) return false;
  if (p.target_vacuum_pa > proto::device::kMaxVacuumPa || p.conditioning_pa > proto::device::kMaxVacuumPa) return false;
  return p.approach_travel_um <= c.travel_um;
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
