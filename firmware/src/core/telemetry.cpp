// Telemetry sample ring, schedule and batching.
#include "telemetry.h"

#include "config.h"

namespace jamrig {
namespace core {

void Telemetry::configure(uint16_t rate_hz, uint32_t now_us) {
  rate_ = rate_hz;
  // The period as whole microseconds plus a remainder in 1/rate units, divided once here rather
  // than in every sampling interrupt (a 32-bit division is some 600 AVR cycles).
  period_us_ = rate_hz ? 1000000u / rate_hz : 0;
  period_rem_ = rate_hz ? uint16_t(1000000u % rate_hz) : 0;
  next_us_ = now_us;
  frac_ = 0;
}

bool Telemetry::due(uint32_t now_us) {
  // Locals, stored once: this runs in the sampling interrupt, and every member store through
  // `this` would make the compiler reload the others.
  uint16_t rate = rate_;
  if (rate == 0) return false;
  uint32_t next = next_us_;
  if (int32_t(now_us - next) < 0) return false;
  uint32_t period = period_us_;
  next += period;
  uint16_t frac = uint16_t(frac_ + period_rem_);
  if (frac >= rate) {
    frac = uint16_t(frac - rate);
    ++next;
  }
  // More than a period behind (a stalled pass): resynchronise instead of bursting.
  if (int32_t(now_us - next) >= int32_t(period)) next = now_us + period;
  next_us_ = next;
  frac_ = frac;
  return true;
}

proto::Sample* Telemetry::slot() {
  uint32_t number = counter_;
  counter_ = number + 1;
  if (uint8_t(pushed_ - popped_) >= kRing) {
    ++dropped_;
    return nullptr;
  }
  uint8_t at = tail_;
  numbers_[at] = number;
  return &ring_[at];
}

void Telemetry::commit() {
  tail_ = uint8_t(tail_ + 1 == kRing ? 0 : tail_ + 1);
  JAMRIG_BARRIER();  // the slot is written before the consumer can see it
  pushed_ = uint8_t(pushed_ + 1);
}

void Telemetry::push(const proto::Sample& s) {
  proto::Sample* at = slot();
  if (at == nullptr) return;
  *at = s;
  commit();
}

uint8_t Telemetry::batch(uint32_t now_us) const {
  uint8_t count = uint8_t(pushed_ - popped_);
  if (count == 0) return 0;
  JAMRIG_BARRIER();  // the slots are read after the count that published them
  // Decided on the counters alone (cheap, every pass); the frame is built from the slots.
  uint32_t first = numbers_[head_];
  uint8_t n = count < proto::device::kSamplesPerFrame ? count : proto::device::kSamplesPerFrame;
  uint8_t last = uint8_t(head_ + n - 1);
  if (last >= kRing) last = uint8_t(last - kRing);
  bool gap = numbers_[last] - first != uint32_t(n - 1);  // numbers only grow: equal span, no gap
  if (gap) {  // rare (after drops): the batch ends before the first gap
    uint8_t at = head_;
    n = 1;
    for (;;) {
      at = uint8_t(at + 1 == kRing ? 0 : at + 1);
      if (numbers_[at] != first + n) break;
      ++n;
    }
    return n;
  }
  if (n == proto::device::kSamplesPerFrame) return n;
  // Signed: a sample the interrupt took after this pass read the clock is newer than now_us.
  bool old = int32_t(now_us - ring_[head_].t_us) >= int32_t(proto::device::kSampleFlushMs * 1000u);
  return old ? n : 0;
}

const proto::Sample& Telemetry::sample(uint8_t i) const {
  uint8_t at = uint8_t(head_ + i);
  return ring_[at >= kRing ? at - kRing : at];
}

uint32_t Telemetry::dropped_so_far() const {
  // As the consumer can tell them without touching the producer's counter: the newest stored
  // sample's number minus the samples stored before it.
  uint8_t count = uint8_t(pushed_ - popped_);
  JAMRIG_BARRIER();
  if (count == 0) return 0;
  uint8_t newest = uint8_t(head_ + count - 1);
  if (newest >= kRing) newest = uint8_t(newest - kRing);
  return numbers_[newest] - (accepted_ + count - 1);
}

bool Telemetry::ready(uint32_t now_us, proto::Samples& msg) const {
  uint8_t n = batch(now_us);
  if (n == 0) return false;
  for (uint8_t i = 0; i < n; ++i) msg.samples[i] = sample(i);
  msg.first_counter = first_counter();
  msg.dropped_total = dropped_so_far();
  msg.samples_count = n;
  return true;
}

void Telemetry::pop(uint8_t n) {
  uint8_t count = uint8_t(pushed_ - popped_);
  if (n > count) n = count;
  head_ = uint8_t(head_ + n);
  if (head_ >= kRing) head_ = uint8_t(head_ - kRing);
  accepted_ += n;
  JAMRIG_BARRIER();  // the slots are read before the producer may reuse them
  popped_ = uint8_t(popped_ + n);
}

}  // namespace core
}  // namespace jamrig
