// Load cell: HX711 conversions, tare (average of 8), calibration sign and overload threshold.
#pragma once
#include <stdint.h>

#include "hal.h"

namespace jamrig {
namespace core {

enum class OpResult : uint8_t { running, done, failed };

class LoadCell {
 public:
  void begin(uint32_t now_us) { last_conv_us_ = now_us; }
  // Takes a conversion when the HX711 has one; true when a new one arrived this pass.
  bool poll(Hal& hal, uint32_t now_us);
  // Calibration: the sign that makes a pull positive and the overload threshold in counts.
  void configure(int32_t counts_per_n, uint16_t rated_n);

  int32_t raw() const { return raw_; }
  int32_t counts() const { return sign_ * (raw_ - offset_); }  // minus tare, pull positive
  bool overloaded() const;
  bool tared() const { return tared_; }
  void clear_tare() { tared_ = false; offset_ = 0; }
  uint32_t us_since_conversion(uint32_t now_us) const { return uint32_t(now_us - last_conv_us_); }

  // Tare: averages the next 8 conversions. failed = a gap of more than 500 ms (waited_ms says).
  void tare_start(uint32_t now_us);
  OpResult tare_poll(uint32_t now_us, bool fresh, uint32_t& waited_ms);

 private:
  int32_t raw_;
  int32_t offset_;
  int32_t sign_;
  uint32_t limit_;
  uint32_t last_conv_us_;
  bool have_;
  bool tared_;
  uint8_t tare_n_;
  int32_t tare_sum_;
  uint32_t tare_wait_us_;
};

}  // namespace core
}  // namespace jamrig
