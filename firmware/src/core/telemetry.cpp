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
  if (rate_ == 0) return false;
  if (int32_t(now_us - next_us_) < 0) return false;
  next_us_ += period_us_;
  frac_ = uint16_t(frac_ + period_rem_);
  if (frac_ >= rate_) {
    frac_ = uint16_t(frac_ - rate_);
    ++next_us_;
  }
  // More than a period behind (a stalled pass): resynchronise instead of bursting.
  if (int32_t(now_us - next_us_) >= int32_t(period_us_)) next_us_ = now_us + period_us_;
  return true;
}

proto::Sample* Telemetry::slot() {
  uint32_t number = counter_++;
  if (uint8_t(pushed_ - popped_) >= kRing) {
    ++dropped_;
    return nullptr;
  }
  numbers_[tail_] = number;
  return &ring_[tail_];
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
  // Decided on the counters alone (cheap, every pass); fill() copies the samples.
  uint32_t first = numbers_[head_];
  uint8_t n = 1;
  uint8_t at = head_;
  bool gap = false;
  while (n < count && n < kSamplesPerFrame) {
    at = uint8_t(at + 1 == kRing ? 0 : at + 1);
    if (numbers_[at] != first + n) {
      gap = true;
      break;
    }
    ++n;
  }
  // Signed: a sample the interrupt took after this pass read the clock is newer than now_us.
  bool old = int32_t(now_us - ring_[head_].t_us) >= int32_t(kSampleFlushUs);
  if (n < kSamplesPerFrame && !gap && !old) return 0;
  return n;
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
