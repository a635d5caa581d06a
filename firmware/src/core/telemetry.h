// Telemetry: sample scheduling, a bounded ring of numbered samples, SAMPLES batching and drop counting.
//
// The ring has one producer and one consumer. On the Uno the producer (due(), push()) is the
// sampling interrupt and the consumer (ready(), pop()) is the control loop: each side writes only
// its own slot index and running count, so neither needs to block the other. configure() and
// dropped() touch the producer's state: call them with the sampling interrupt paused.
#pragma once
#include <stdint.h>

#include "../protocol/contract_gen.h"
#include "../protocol/messages_gen.h"
#include "compiler.h"

namespace jamrig {
namespace core {

class Telemetry {
 public:
  static constexpr uint8_t kRing = uint8_t(proto::device::kSampleRing);
  static_assert(kRing < 128, "the running counts compare modulo 256");

  // Restarts the schedule at `rate_hz` (0 stops sampling); the counter keeps running.
  void configure(uint16_t rate_hz, uint32_t now_us);
  // Producer: true once per sample period; the caller then takes a sample and calls push().
  bool due(uint32_t now_us);
  // When the next sample is due (the sampling interrupt's next alarm).
  uint32_t next_us() const { return next_us_; }
  // Producer: the slot for the sample under the next counter value, to be filled in place and
  // then published with commit(); nullptr when the ring is full (the sample is dropped and counted).
  proto::Sample* slot();
  void commit();
  // slot(), a copy of s and commit() in one.
  void push(const proto::Sample& s);
  // Consumer: the size of the batch ready to send (0: none yet): 6 consecutive samples, fewer
  // before a gap, or whatever waits 20 ms after its first sample.
  uint8_t batch(uint32_t now_us) const;
  // Consumer, for a ready batch: its i-th sample (i < batch()), the first one's counter and the
  // drops so far. Call pop(n) once its frame is sent.
  const proto::Sample& sample(uint8_t i) const;
  uint32_t first_counter() const { return numbers_[head_]; }
  uint32_t dropped_so_far() const;
  // All of it as a SAMPLES message: true with msg filled when a batch is ready.
  bool ready(uint32_t now_us, proto::Samples& msg) const;
  void pop(uint8_t n);

  uint32_t dropped() const { return dropped_; }
  uint32_t counter() const { return counter_; }
  uint8_t size() const { return uint8_t(pushed_ - popped_); }

 private:
  proto::Sample ring_[kRing];
  uint32_t numbers_[kRing];
  uint8_t tail_;             // producer: the slot the next sample goes to
  uint8_t head_;             // consumer: the oldest sample's slot
  volatile uint8_t pushed_;  // producer: samples stored so far, modulo 256
  volatile uint8_t popped_;  // consumer: samples sent so far, modulo 256
  uint32_t accepted_;        // consumer: samples sent so far
  uint32_t counter_;
  uint32_t dropped_;
  uint16_t rate_;
  uint32_t period_us_;   // 1e6 / rate_
  uint16_t period_rem_;  // 1e6 % rate_
  uint32_t next_us_;
  uint16_t frac_;
};

}  // namespace core
}  // namespace jamrig
