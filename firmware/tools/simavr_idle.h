// simavr settings for firmware that sleeps between interrupts, shared by simavr_probe.c and host/jamrig/hil/
// (harness.c, timing.c): idle cycles pass at once, and no per-cycle polling of idle-low external-interrupt pins.
// - simavr's default sleep callback paces a sleeping AVR to the wall clock (usleep); these programs keep their own
//   clock (the plant's ticks, or emulated cycles only).
// - simavr 1.6 polls a low "level-triggered" INT0/INT1 pin every cycle from the moment it goes low until it goes
//   high, enabled or not; on the Uno INT0 is the e-stop and INT1 the DIR output, both idle low, and the firmware
//   enables no external interrupt. The polling cost more than the firmware itself. simavr's reset (a watchdog one
//   included) turns it back on: call simavr_idle_setup() after avr_init() and again after a reset may have happened.
#pragma once
#include <simavr/avr_extint.h>
#include <simavr/sim_avr.h>

static void simavr_skip_sleep(struct avr_t *avr, avr_cycle_count_t how_long) {
  (void)avr;
  (void)how_long;
}

static inline void simavr_idle_setup(avr_t *avr) {
  avr->sleep = simavr_skip_sleep;
  avr_extint_set_strict_lvl_trig(avr, 0, 0);
  avr_extint_set_strict_lvl_trig(avr, 1, 0);
}
