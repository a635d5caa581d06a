// Homing: move up at the homing speed until the top switch closes, then zero the position.
#pragma once
#include <stdint.h>

#include "hal.h"
#include "loadcell.h"
#include "motion.h"

namespace jamrig {
namespace core {

class Homing {
 public:
  // Starts homing with up to `max_steps` of travel up. limit_closed: the switch as this pass read it, the
  // reading poll() is given (a raw read here could see it close after that reading, so that no move starts
  // and the same pass's poll() finds neither the switch nor a move).
  void start(Hal& hal, Motion& motion, bool limit_closed, uint32_t max_steps, uint32_t rate_hps,
             uint32_t accel_steps_s2);
  // done: switch found, position zeroed. failed: no switch within max_steps (steps_moved says).
  OpResult poll(Hal& hal, Motion& motion, bool limit_closed, int32_t& steps_moved);

 private:
  int32_t start_pos_;
};

}  // namespace core
}  // namespace jamrig
