// Drives an AVR input pin in simavr, shared by simavr_probe.c and host/jamrig/hil/timing.c.
// Pins with the pull-up on need IOPORT_SET_EXTERNAL as well as the irq: with the irq alone, the
// firmware's next PORT write restores the pulled-up level and the input change is lost.
#pragma once
#include <string.h>

#include <simavr/avr_ioport.h>
#include <simavr/sim_avr.h>

static inline void simavr_set_input(avr_t *avr, char port, int bit, int level) {
  avr_ioport_external_t e;
  memset(&e, 0, sizeof e);
  e.name = port;
  e.mask = 1u << bit;
  e.value = level ? (1u << bit) : 0;
  avr_ioctl(avr, AVR_IOCTL_IOPORT_SET_EXTERNAL(port), &e);
  avr_raise_irq(avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ(port), bit), level);
}
