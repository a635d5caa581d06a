// Telemetry sample ring, schedule and batching.
#include "telemetry.h"

#include "config.h"

namespace jamrig {
namespace core {

void Telemetry::configure(uint16_t rate_hz, uint32_t now_us) {
  rate_ = rate_hz;
  next_us_ = now_us;
  frac_ = 0;
}

bool Telemetry::due(uint32_t now_us) {
  if (rate_ == 0) return false;
  if (int32_t(now_us - next_us_) < 0) return false;
  uint32_t period = 1000000u / rate_;
  next_us_ += period;
  frac_ += 1000000u % rate_;
  if (frac_ >= rate_) {
    frac_ -= rate_;
    ++next_us_;
  }
  // More than a period behind (a stalled pass): resynchronise instead of bursting.
  if (int32_t(now_us - next_us_) >= int32_t(period)) next_us_ = now_us + period;
  return true;
}

void Telemetry::push(const proto::Sample& s) {
  uint32_t number = counter_++;
  if (count_ >= kRing) {
    ++dropped_;
    return;
  }
  uint8_t at = uint8_t(head_ + count_);
  if (at >= kRing) at = uint8_t(at - kRing);
  ring_[at] = s;
  numbers_[at] = number;
  ++count_;
}

bool Telemetry::ready(uint32_t now_us, proto::Samples& msg) const {
  if (count_ == 0) return false;
  // Decide on the counters alone (cheap, every pass); copy the samples only for a ready batch.
  uint32_t first = numbers_[head_];
  uint8_t n = 1;
  uint8_t at = head_;
  bool gap = false;
  while (n < count_ && n < kSamplesPerFrame) {
    at = uint8_t(at + 1 == kRing ? 0 : at + 1);
    if (numbers_[at] != first + n) {
      gap = true;
      break;
    }
    ++n;
  }
  bool old = uint32_t(now_us - ring_[head_].t_us) >= kSampleFlushUs;
  if (n < kSamplesPerFrame && !gap && !old) return false;
  at = head_;
  for (uint8_t i = 0; i < n; ++i) {
    msg.samples[i] = ring_[at];
    at = uint8_t(at + 1 == kRing ? 0 : at + 1);
  }
  msg.first_counter = first;
  msg.dropped_total = dropped_;
  msg.samples_count = n;
  return true;
}

void Telemetry::pop(uint8_t n) {
  if (n > count_) n = count_;
  head_ = uint8_t(head_ + n);
  if (head_ >= kRing) head_ = uint8_t(head_ - kRing);
  count_ = uint8_t(count_ - n);
}

}  // namespace core
}  // namespace jamrig
