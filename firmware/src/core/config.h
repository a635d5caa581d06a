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
constexpr float kMaxStepRate = 20000.0f;       // steps/s the step interrupt sustains on the Uno
constexpr float kMinStepRate = 0.5f;           // slowest step rate (2 s per step)

// SET_CONFIG rules: schema limits, hx711_rate_hz 10 or 80, sample_rate_hz <= INFO maximum.
bool config_valid(const proto::DeviceConfig& c);

// RUN_CYCLE rules: schema limits, vacuum targets <= INFO maximum, contact depth within travel.
bool cycle_valid(const proto::CycleParams& p, const proto::DeviceConfig& c);

// Micrometres to the nearest whole step (halves away from zero), exact for the schema's ranges
// without 64-bit arithmetic.
int32_t um_to_steps(int32_t um, uint16_t steps_per_mm);

// A rate in um/s (or um/s^2) to steps/s (or steps/s^2).
inline float um_rate_to_steps(uint32_t um_rate, uint16_t steps_per_mm) {
  return float(um_rate) * float(steps_per_mm) * 0.001f;
}

}  // namespace core
}  // namespace jamrig
