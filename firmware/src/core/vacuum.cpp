// Vacuum sensor conversion and the hysteresis regulator.
#include "vacuum.h"

#include "../board/board_gen.h"

namespace jamrig {
namespace core {

int32_t vacuum_pa_from_mv(uint16_t mv) {
  const int32_t span = int32_t(board::kVacuumMvAtZero) - int32_t(board::kVacuumMvAtFull);
  return (int32_t(board::kVacuumMvAtZero) - int32_t(mv)) * int32_t(board::kVacuumFullScalePa) / span;
}

bool vacuum_sensor_out_of_range(uint16_t mv) {
  return mv < board::kVacuumMvValidMin || mv > board::kVacuumMvValidMax;
}

ValveOutputs VacuumRegulator::update(int32_t vacuum_pa, uint16_t tolerance_pa) {
  if (target_ == 0) {
    pumping_ = false;
    return ValveOutputs{false, false, true};
  }
  int32_t half = tolerance_pa / 2;
  int32_t t = int32_t(target_);
  if (vacuum_pa < t - half) pumping_ = true;
  else if (vacuum_pa > t + half) pumping_ = false;
  return ValveOutputs{pumping_, pumping_, false};
}

bool VacuumRegulator::within(int32_t vacuum_pa, uint16_t tolerance_pa) const {
  int32_t d = vacuum_pa - int32_t(target_);
  if (d < 0) d = -d;
  return d <= int32_t(tolerance_pa);
}

}  // namespace core
}  // namespace jamrig
