// Device configuration: validation of SET_CONFIG / RUN_CYCLE, unit conversions (defaults, gates and
// limits are the schema's: protocol/contract_gen.h).
#pragma once
#include <stdint.h>

#include "../protocol/contract_gen.h"
#include "../protocol/messages_gen.h"

namespace jamrig {
namespace core {

constexpr uint8_t kFwMajor = 0;
constexpr uint8_t kFwMinor = 1;
constexpr uint8_t kFwPatch = 0;

// The serial line's baud rate (a build parameter: make firmware FW_BAUD=1000000).
#ifndef JAMRIG_BAUD
#define JAMRIG_BAUD 115200UL
#endif
// Telemetry may fill proto::device::kTelemetryLineSharePct of the line (baud / 10 bytes per second);
// the rest stays free for replies and events, which go first.
constexpr uint32_t kFullFrameWireBytes =  // a full SAMPLES frame: header, counters, CRC, COBS, 0x00
    proto::kHeaderBytes + proto::Samples::kFixedSize + proto::device::kSamplesPerFrame * proto::Sample::kSize +
    proto::kCrcBytes + 2;
// INFO max_sample_rate_hz: that share in full frames, rounded down to 10 Hz (520 Hz at 115200
// baud, 4530 Hz at 1,000,000).
constexpr uint16_t max_sample_rate_hz(uint32_t baud) {
  return uint16_t(baud / 10u * proto::device::kTelemetryLineSharePct * proto::device::kSamplesPerFrame /
                  (100u * kFullFrameWireBytes) / 10u * 10u);
}
constexpr uint16_t kMaxSampleRateHz = max_sample_rate_hz(JAMRIG_BAUD);
#ifdef JAMRIG_ESTOP
constexpr uint16_t kBuildFlags = 1u << 1;  // INFO.build_flags bit 1: e-stop input fitted
#else
constexpr uint16_t kBuildFlags = 0;
#endif
constexpr uint32_t kMaxStepRateHps = 40000u;   // 20000 steps/s, what the step interrupt sustains on the Uno
constexpr uint32_t kMinStepRateHps = 1u;       // 0.5 steps/s, the slowest step rate (2 s per step)

// SET_CONFIG rules: schema limits, hx711_rate_hz 10 or 80, sample_rate_hz <= INFO maximum.
bool config_valid(const proto::DeviceConfig& c);

// RUN_CYCLE rules: schema limits, vacuum targets <= INFO maximum, contact depth within travel.
bool cycle_valid(const proto::CycleParams& p, const proto::DeviceConfig& c);

// Micrometres to the nearest whole step (halves away from zero), exact for the schema's ranges
// without 64-bit arithmetic.
int32_t um_to_steps(int32_t um, uint16_t steps_per_mm);

// um_rate * steps_per_mm * scale / 1000, rounded down: a rate in um/s (or um/s^2) in steps (scale 1) or
// half-steps (scale 2), in 32 bits for any u32 rate and u16 steps_per_mm, saturating.
inline uint32_t um_rate_scaled(uint32_t um_rate, uint16_t steps_per_mm, uint32_t scale) {
  uint32_t whole = um_rate / 1000u, part = um_rate % 1000u;
  uint32_t spm = uint32_t(steps_per_mm) * scale;
  if (whole != 0u && whole > 0xFFFFFFFFu / spm) return 0xFFFFFFFFu;
  uint32_t hi = whole * spm, lo = part * spm / 1000u;  // part * spm < 1000 * 65535 * scale
  return hi > 0xFFFFFFFFu - lo ? 0xFFFFFFFFu : hi + lo;
}

// A speed in um/s to half-steps/s (motion.h), and an acceleration in um/s^2 to steps/s^2.
inline uint32_t um_speed_to_hps(uint32_t um_s, uint16_t steps_per_mm) {
  return um_rate_scaled(um_s, steps_per_mm, 2u);
}
inline uint32_t um_accel_to_steps(uint32_t um_s2, uint16_t steps_per_mm) {
  return um_rate_scaled(um_s2, steps_per_mm, 1u);
}

}  // namespace core
}  // namespace jamrig
