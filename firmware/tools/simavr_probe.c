// Measures the Uno image in simavr: boot, UART replies, step exactness, stack depth and control-pass time.
// Build: cc simavr_probe.c -I/usr/include/simavr -lsimavr -lutil; run: probe ELF OUT SECONDS HEXFRAME...
// Frames go out every 1.5 s starting at 0.1 s. The plant: the top switch closes at position 0 (the
// carriage starts 2000 steps below it), an HX711 answers 80000 counts at 80 Hz, the vacuum sensor
// reads 4600 mV. Inputs with pull-ups are driven through IOPORT_SET_EXTERNAL (a plain
// avr_raise_irq is undone by the firmware's next PORT write when the pull-up bit is set).
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <simavr/avr_adc.h>
#include <simavr/avr_ioport.h>
#include <simavr/avr_uart.h>
#include <simavr/sim_avr.h>
#include <simavr/sim_elf.h>
#include "simavr_idle.h"
#include "simavr_input.h"

static avr_t* g;
static FILE* g_out;
static long g_steps = 0, g_pos = 2000;
static int g_down = 0;
static int g_hx_bit = 0;
static const uint32_t kHxValue = 80000;
static uint64_t g_passes = 0, g_last_pass = 0, g_worst_pass = 0;

static void set_input(char port, int bit, int level) { simavr_set_input(g, port, bit, level); }

static void on_tx(struct avr_irq_t* irq, uint32_t v, void* p) { fputc((int)v, g_out); }
static void on_dir(struct avr_irq_t* irq, uint32_t v, void* p) { g_down = v ? 1 : 0; }
static void on_step(struct avr_irq_t* irq, uint32_t v, void* p) {
  if (!v) return;
  ++g_steps;
  g_pos += g_down ? 1 : -1;
  set_input('B', 0, g_pos <= 0 ? 0 : 1);  // top switch: closed (low) at or above home
}
static avr_cycle_count_t hx_ready(avr_t* a, avr_cycle_count_t when, void* p) {
  set_input('D', 5, 0);  // DOUT low: a conversion waits
  g_hx_bit = 0;
  return 0;
}
static void on_sck(struct avr_irq_t* irq, uint32_t v, void* p) {
  if (!v) return;
  int bit = g_hx_bit++;
  set_input('D', 5, bit < 24 ? (int)((kHxValue >> (23 - bit)) & 1u) : 1);
  if (g_hx_bit == 25) avr_cycle_timer_register_usec(g, 12500, hx_ready, NULL);
}
// The main loop starts one ADC conversion per pass (adc_poll), so conversion starts time the passes.
static void on_adc_start(struct avr_irq_t* irq, uint32_t v, void* p) {
  if (g_last_pass && g->cycle > 16000000ULL && g->cycle - g_last_pass > g_worst_pass)
    g_worst_pass = g->cycle - g_last_pass;
  g_last_pass = g->cycle;
  ++g_passes;
}

int main(int argc, char** argv) {
  if (argc < 4) {
    fprintf(stderr, "usage: %s firmware.elf uart-out.bin seconds [hexframe...]\n", argv[0]);
    return 2;
  }
  elf_firmware_t f;
  memset(&f, 0, sizeof f);
  if (elf_read_firmware(argv[1], &f)) return 1;
  g_out = fopen(argv[2], "wb");
  double seconds = atof(argv[3]);
  g = avr_make_mcu_by_name("atmega328p");
  avr_init(g);
  simavr_idle_setup(g);
  g->frequency = 16000000;
  g->avcc = g->aref = 5000;
  avr_load_firmware(g, &f);
  uint32_t flags = 0;
  avr_ioctl(g, AVR_IOCTL_UART_GET_FLAGS('0'), &flags);
  flags &= ~AVR_UART_FLAG_STDIO;
  avr_ioctl(g, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
  avr_irq_register_notify(avr_io_getirq(g, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT), on_tx, NULL);
  avr_irq_register_notify(avr_io_getirq(g, AVR_IOCTL_IOPORT_GETIRQ('B'), 1), on_step, NULL);  // STEP = OC1A
  avr_irq_register_notify(avr_io_getirq(g, AVR_IOCTL_IOPORT_GETIRQ('D'), 3), on_dir, NULL);
  avr_irq_register_notify(avr_io_getirq(g, AVR_IOCTL_IOPORT_GETIRQ('D'), 6), on_sck, NULL);
  avr_irq_register_notify(avr_io_getirq(g, AVR_IOCTL_ADC_GETIRQ, ADC_IRQ_OUT_TRIGGER), on_adc_start, NULL);
  avr_raise_irq(avr_io_getirq(g, AVR_IOCTL_ADC_GETIRQ, ADC_IRQ_ADC0), 4600);
  set_input('B', 0, 1);  // switch open
  set_input('D', 2, 0);  // e-stop not pressed (D2)
  set_input('D', 5, 0);  // HX711 ready
  int next = 4;
  uint64_t t_next = 16000000ULL / 10, end = (uint64_t)(seconds * 16e6);
  uint16_t sp_min = 0xFFFF;
  while (g->cycle < end) {
    int st = avr_run(g);
    if (st == cpu_Done || st == cpu_Crashed) {
      printf("probe: cpu stopped (state %d) at %.3f s\n", st, g->cycle / 16e6);
      return 1;
    }
    uint16_t sp = (uint16_t)(g->data[0x5D] | (g->data[0x5E] << 8));
    if (g->cycle > 1000 && sp < sp_min) sp_min = sp;
    if (g->cycle >= t_next && next < argc) {
      const char* h = argv[next++];
      for (size_t i = 0; i + 1 < strlen(h); i += 2) {
        unsigned b;
        sscanf(h + i, "%2x", &b);
        avr_raise_irq(avr_io_getirq(g, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT), b);
      }
      t_next += 16000000ULL * 3 / 2;
    }
  }
  fclose(g_out);
  printf("stack_bytes %d\npasses_per_s %.0f\nworst_pass_ms %.3f\nsteps %ld\nposition %ld\n", 0x8FF - sp_min,
         g_passes / seconds, g_worst_pass / 16000.0, g_steps, g_pos);
  return 0;
}
