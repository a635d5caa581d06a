// Load cell conversion bookkeeping, tare averaging and overload detection.
#include "loadcell.h"

#include "config.h"

namespace jamrig {
namespace core {

bool LoadCell::poll(Hal& hal, uint32_t now_us) {
  if (!hal.hx711_ready()) return false;
  raw_ = hal.hx711_read();
  last_conv_us_ = now_us;
  have_ = true;
  return true;
}

void LoadCell::configure(int32_t counts_per_n, uint16_t rated_n) {
  sign_ = counts_per_n < 0 ? -1 : 1;
  uint32_t cpn = counts_per_n < 0 ? uint32_t(-(counts_per_n + 1)) + 1u : uint32_t(counts_per_n);
  // 0 counts/N: any load is beyond the rating (as |counts| / 0 > rated).
  if (cpn != 0 && cpn > 0x7FFFFFFFu / rated_n) limit_ = 0x7FFFFFFFu;
  else limit_ = cpn * rated_n;
}

bool LoadCell::overloaded() const {
  if (!have_) return false;
  int32_t d = raw_ - offset_;
  uint32_t mag = d < 0 ? uint32_t(-(d + 1)) + 1u : uint32_t(d);
  return mag > limit_;
}

void LoadCell::tare_start(uint32_t now_us) {
  tare_n_ = 0;
  tare_sum_ = 0;
  tare_wait_us_ = now_us;
}

OpResult LoadCell::tare_poll(uint32_t now_us, bool fresh, uint32_t& waited_ms) {
  if (fresh) {
    tare_sum_ += raw_;
    tare_wait_us_ = now_us;
    if (++tare_n_ >= proto::device::kTareConversions) {
      // The mean rounded to the nearest count (halves up): floor((sum + 4) / 8).
      static_assert(proto::device::kTareConversions == 8, "the shift below divides by 8");
      offset_ = (tare_sum_ + 4) >> 3;
      tared_ = true;
      return OpResult::done;
    }
    return OpResult::running;
  }
  waited_ms = uint32_t(now_us - tare_wait_us_) / 1000u;
  return waited_ms > proto::device::kConversionTimeoutMs ? OpResult::failed : OpResult::running;
}

}  // namespace core
}  // namespace jamrig
