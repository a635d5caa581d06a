// Step generation from the Timer1 compare interrupt: exact step counts, interval retimed by the core.
#pragma once
#include <stdint.h>

namespace jamrig {
namespace avr {

void stepper_init();
void stepper_start(bool down, uint32_t steps, uint32_t interval_ns);
void stepper_set_interval(uint32_t interval_ns);
void stepper_stop();
bool stepper_busy();
uint32_t stepper_remaining();
int32_t stepper_position();
void stepper_set_position(int32_t p);

}  // namespace avr
}  // namespace jamrig
