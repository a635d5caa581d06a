// Homing towards the top limit switch.
#include "homing.h"

namespace jamrig {
namespace core {

void Homing::start(Hal& hal, Motion& motion, bool limit_closed, uint32_t max_steps, uint32_t rate_hps,
                   uint32_t accel_steps_s2) {
  start_pos_ = hal.step_position();
  if (limit_closed) return;  // already at the switch: poll() finishes at once
  motion.start(hal, start_pos_ - int32_t(max_steps), rate_hps, accel_steps_s2);
}

OpResult Homing::poll(Hal& hal, Motion& motion, bool limit_closed, int32_t& steps_moved) {
  if (limit_closed) {
    motion.stop(hal);
    hal.step_set_position(0);
    return OpResult::done;
  }
  if (motion.active(hal)) return OpResult::running;
  steps_moved = start_pos_ - hal.step_position();
  return OpResult::failed;
}

}  // namespace core
}  // namespace jamrig
