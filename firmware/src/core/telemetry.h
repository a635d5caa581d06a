// Telemetry: sample scheduling, a bounded ring of numbered samples, SAMPLES batching and drop counting.
#pragma once
#include <stdint.h>

#include "../protocol/messages_gen.h"

namespace jamrig {
namespace core {

#ifndef JAMRIG_SAMPLE_RING
#define JAMRIG_SAMPLE_RING 12
#endif

class Telemetry {
 public:
  static constexpr uint8_t kRing = JAMRIG_SAMPLE_RING;

  // Restarts the schedule at `rate_hz` (0 stops sampling); the counter keeps running.
  void configure(uint16_t rate_hz, uint32_t now_us);
  // True once per sample period; the caller then takes a sample and calls push().
  bool due(uint32_t now_us);
  // Stores a sample under the next counter value, or drops (and counts) it when the ring is full.
  void push(const proto::Sample& s);
  // Fills a SAMPLES message when a batch is ready: 6 consecutive samples, a gap after the batch,
  // or 20 ms since its first sample. Call pop(msg.samples_count) once the frame is sent.
  bool ready(uint32_t now_us, proto::Samples& msg) const;
  void pop(uint8_t n);

  uint32_t dropped() const { return dropped_; }
  uint32_t counter() const { return counter_; }
  uint8_t size() const { return count_; }

 private:
  proto::Sample ring_[kRing];
  uint32_t numbers_[kRing];
  uint8_t head_;
  uint8_t count_;
  uint32_t counter_;
  uint32_t dropped_;
  uint16_t rate_;
  uint32_t next_us_;
  uint32_t frac_;
};

}  // namespace core
}  // namespace jamrig
