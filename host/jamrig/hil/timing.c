// Cycle-exact firmware timing in simavr: ISR durations, step edges, loop passes, command latency and the UART stream.
//
// Usage: timing FIRMWARE.elf SECONDS SCRIPT TX_OUT EVENTS_OUT [quiet]
//
// SCRIPT: lines "CYCLE HEXFRAME": each frame is queued for the UART at that emulated cycle and its
// bytes arrive one per byte time (10 bits per byte at the firmware's UBRR0, as on the chip).
// The AVR runs one instruction per avr_run(), so every figure is in exact emulated cycles (16 MHz):
//   EVENTS_OUT lines  "D cycle"          last byte (0x00) of a host frame finished arriving
//                     "S cycle"          STEP (PB1 = OC1A) rising edge
//                     "I vec entry dur"  an interrupt: vector taken at `entry`, `dur` cycles to its reti
//                                        (nested ones included in the outer one's `dur`)
//                     "W cycle"          a control-loop pass (the main loop's one `wdr`)
//                     "P pin level cyc"  pump (B2) / vent (B4, low = open) pin changes
//                     "T cycle"          a 0x00 byte (frame end) left the UART
// With "quiet" only the T lines are written (long telemetry runs; stdout still gives the pass count
// and the longest pass, pass_max_cycles). TX_OUT gets every UART byte.
// The plant is the one of firmware/tools/simavr_probe.c: top switch closed at position <= 0 (the
// carriage starts 2000 steps below), an HX711 answering 80000 counts at 80 Hz, 4600 mV (0 Pa).
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "avr_adc.h"
#include "avr_ioport.h"
#include "avr_uart.h"
#include "sim_avr.h"
#include "sim_elf.h"
#include "../../../firmware/tools/simavr_idle.h"
#include "../../../firmware/tools/simavr_input.h"

DEFINE_FIFO(uint16_t, uart_fifo);

#define F_CPU 16000000u
#define BAUD_BITS 10u
#define N_VECTORS 26u
#define OP_WDR 0x95A8u
#define OP_RETI 0x9518u
#define MAX_FRAMES 100000u
#define RXQ 65536u

typedef struct {
  uint64_t cycle;
  uint8_t *bytes;
  size_t n;
} frame_t;

static avr_t *g;
static avr_uart_t *g_uart;
static FILE *g_tx, *g_ev;
static int g_quiet;
static long g_pos = 2000;
static int g_down;
static int g_hx_bit;
static const uint32_t kHxValue = 80000;
static avr_cycle_count_t g_byte_cycles = 1600;
static uint8_t g_rxq[RXQ];
static uint32_t g_rxq_head, g_rxq_len;
static frame_t g_frames[MAX_FRAMES];
static size_t g_n_frames, g_next_frame;
static uint64_t g_tx_bytes;

static void set_input(char port, int bit, int level) { simavr_set_input(g, port, bit, level); }

static void on_tx(struct avr_irq_t *irq, uint32_t v, void *p) {
  (void)irq;
  (void)p;
  fputc((int)(v & 0xFF), g_tx);
  ++g_tx_bytes;
  if ((v & 0xFF) == 0) fprintf(g_ev, "T %llu\n", (unsigned long long)g->cycle);
}

static void on_dir(struct avr_irq_t *irq, uint32_t v, void *p) {
  (void)irq;
  (void)p;
  g_down = v ? 1 : 0;
}

static void on_step(struct avr_irq_t *irq, uint32_t v, void *p) {
  (void)irq;
  (void)p;
  if (!v) return;
  if (!g_quiet) fprintf(g_ev, "S %llu\n", (unsigned long long)g->cycle);
  g_pos += g_down ? 1 : -1;
  set_input('B', 0, g_pos <= 0 ? 0 : 1);  // top switch: closed (low) at or above home
}

static void on_portb(struct avr_irq_t *irq, uint32_t v, void *p) {
  (void)p;
  if (!g_quiet) fprintf(g_ev, "P %u %u %llu\n", irq->irq, v & 1u, (unsigned long long)g->cycle);
}

static avr_cycle_count_t hx_ready(avr_t *a, avr_cycle_count_t when, void *p) {
  (void)a;
  (void)when;
  (void)p;
  set_input('D', 5, 0);  // DOUT low: a conversion waits
  g_hx_bit = 0;
  return 0;
}

static void on_sck(struct avr_irq_t *irq, uint32_t v, void *p) {
  (void)irq;
  (void)p;
  if (!v) return;
  int bit = g_hx_bit++;
  set_input('D', 5, bit < 24 ? (int)((kHxValue >> (23 - bit)) & 1u) : 1);
  if (g_hx_bit == 25) avr_cycle_timer_register_usec(g, 12500, hx_ready, NULL);
}

// The host's bytes arrive one per byte time; a 0x00 has finished arriving one byte time after it
// entered the UART's receiver (simavr raises RXC cycles_per_byte later).
static avr_cycle_count_t feed_rx(struct avr_t *avr, avr_cycle_count_t when, void *param) {
  (void)param;
  while (g_next_frame < g_n_frames && g_frames[g_next_frame].cycle <= when) {
    frame_t *f = &g_frames[g_next_frame++];
    for (size_t i = 0; i < f->n && g_rxq_len < RXQ; ++i) g_rxq[(g_rxq_head + g_rxq_len++) % RXQ] = f->bytes[i];
  }
  if (g_rxq_len > 0 && !uart_fifo_isfull(&g_uart->input)) {
    uint8_t b = g_rxq[g_rxq_head];
    g_rxq_head = (g_rxq_head + 1) % RXQ;
    --g_rxq_len;
    avr_raise_irq(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT), b);
    if (b == 0 && !g_quiet) fprintf(g_ev, "D %llu\n", (unsigned long long)(when + g_byte_cycles));
  }
  return when + g_byte_cycles;
}

// As harness.c: simavr counts 11 bits per byte; the chip sends 10 (8N1).
static void fix_baud(void) {
  uint32_t ubrr = g->data[0xC4] | ((uint32_t)g->data[0xC5] << 8);
  int u2x = (g->data[0xC0] >> 1) & 1;
  avr_cycle_count_t byte = (avr_cycle_count_t)(ubrr + 1u) * (u2x ? 8u : 16u) * BAUD_BITS;
  g_uart->cycles_per_byte = byte;
  g_byte_cycles = byte;
}

static int hexval(int c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

static void load_script(const char *path) {
  FILE *f = fopen(path, "r");
  if (!f) {
    perror(path);
    exit(2);
  }
  static char line[4096];
  while (fgets(line, sizeof line, f) && g_n_frames < MAX_FRAMES) {
    unsigned long long cyc;
    char hex[4000];
    if (sscanf(line, "%llu %3999s", &cyc, hex) != 2) continue;
    size_t n = strlen(hex) / 2;
    uint8_t *b = (uint8_t *)malloc(n ? n : 1);
    if (!b) exit(2);
    for (size_t i = 0; i < n; ++i) b[i] = (uint8_t)(hexval(hex[2 * i]) * 16 + hexval(hex[2 * i + 1]));
    g_frames[g_n_frames].cycle = cyc;
    g_frames[g_n_frames].bytes = b;
    g_frames[g_n_frames].n = n;
    ++g_n_frames;
  }
  fclose(f);
}

static uint16_t opcode_at(avr_flashaddr_t pc) { return (uint16_t)(g->flash[pc] | (g->flash[pc + 1] << 8)); }


int main(int argc, char **argv) {
  if (argc < 6) {
    fprintf(stderr, "usage: %s firmware.elf seconds script tx.bin events.txt [quiet]\n", argv[0]);
    return 2;
  }
  g_quiet = argc > 6 && strcmp(argv[6], "quiet") == 0;
  elf_firmware_t fw;
  memset(&fw, 0, sizeof fw);
  if (elf_read_firmware(argv[1], &fw)) return 2;
  double seconds = atof(argv[2]);
  load_script(argv[3]);
  g_tx = fopen(argv[4], "wb");
  g_ev = fopen(argv[5], "w");
  if (!g_tx || !g_ev) {
    perror("output");
    return 2;
  }
  g = avr_make_mcu_by_name("atmega328p");
  if (!g) return 2;
  avr_init(g);
  simavr_idle_setup(g);  // emulated cycles only: idle cycles pass at once
  g->frequency = F_CPU;
  g->vcc = g->avcc = g->aref = 5000;
  avr_load_firmware(g, &fw);
  for (avr_io_t *io = g->io_port; io; io = io->next)
    if (strcmp(io->kind, "uart") == 0 && ((avr_uart_t *)io)->name == '0') g_uart = (avr_uart_t *)io;
  if (!g_uart) return 2;
  uint32_t flags = 0;
  avr_ioctl(g, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
  avr_irq_register_notify(avr_io_getirq(g, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT), on_tx, NULL);
  avr_irq_register_notify(avr_io_getirq(g, AVR_IOCTL_IOPORT_GETIRQ('B'), 1), on_step, NULL);  // STEP = OC1A
  avr_irq_register_notify(avr_io_getirq(g, AVR_IOCTL_IOPORT_GETIRQ('D'), 3), on_dir, NULL);
  avr_irq_register_notify(avr_io_getirq(g, AVR_IOCTL_IOPORT_GETIRQ('D'), 6), on_sck, NULL);
  avr_irq_register_notify(avr_io_getirq(g, AVR_IOCTL_IOPORT_GETIRQ('B'), 2), on_portb, NULL);
  avr_irq_register_notify(avr_io_getirq(g, AVR_IOCTL_IOPORT_GETIRQ('B'), 4), on_portb, NULL);
  avr_raise_irq(avr_io_getirq(g, AVR_IOCTL_ADC_GETIRQ, ADC_IRQ_ADC0), (4600u * 1024u + 511u) / 1023u);
  set_input('B', 0, 1);  // switch open
  set_input('D', 2, 0);  // e-stop not pressed (D2)
  set_input('D', 5, 0);  // HX711 ready
  avr_cycle_timer_register(g, g_byte_cycles, feed_rx, NULL);

  struct timespec t0, t1;
  clock_gettime(CLOCK_MONOTONIC, &t0);
  uint64_t end = (uint64_t)(seconds * F_CPU), next_baud = 16000;
  // Interrupts in progress, innermost last (the sampling interrupt re-enables interrupts, so the
  // step and UART interrupts may nest in it; an outer duration includes what nested in it).
  unsigned vec[8];
  uint64_t isr_entry[8];
  int depth = 0;
  uint64_t passes = 0, isrs = 0, last_pass = 0, pass_max = 0;
  while (g->cycle < end) {
    avr_flashaddr_t pc = g->pc;
    uint16_t op = opcode_at(pc);
    int st = avr_run(g);
    if (st == cpu_Done || st == cpu_Crashed) {
      fprintf(stderr, "timing: AVR stopped (state %d) at cycle %llu\n", st, (unsigned long long)g->cycle);
      return 3;
    }
    if (depth > 0 && op == OP_RETI) {
      --depth;
      ++isrs;
      if (!g_quiet)
        fprintf(g_ev, "I %u %llu %llu\n", vec[depth], (unsigned long long)isr_entry[depth],
                (unsigned long long)(g->cycle - isr_entry[depth]));
    }
    if (g->pc > 0 && g->pc < N_VECTORS * 4u && (g->pc & 3u) == 0 && (pc >= N_VECTORS * 4u || op == OP_RETI) &&
        depth < 8) {
      // The interrupt was taken after the instruction at pc: its return address sits on the stack.
      vec[depth] = (unsigned)(g->pc / 4u);
      isr_entry[depth] = g->cycle;
      ++depth;
    } else if (op == OP_WDR) {
      if (passes > 0 && g->cycle - last_pass > pass_max) pass_max = g->cycle - last_pass;
      last_pass = g->cycle;
      ++passes;
      if (!g_quiet) fprintf(g_ev, "W %llu\n", (unsigned long long)g->cycle);
    }
    if (g->cycle >= next_baud) {
      next_baud += 16000;
      if (g->data[0xC1] & 0x18) fix_baud();
    }
  }
  clock_gettime(CLOCK_MONOTONIC, &t1);
  double wall = (double)(t1.tv_sec - t0.tv_sec) + (double)(t1.tv_nsec - t0.tv_nsec) * 1e-9;
  fclose(g_tx);
  fclose(g_ev);
  printf("cycles %llu\nwall_s %.3f\nspeed %.3f\npasses %llu\npass_max_cycles %llu\ninterrupts %llu\n"
         "tx_bytes %llu\nbyte_cycles %llu\nposition %ld\n",
         (unsigned long long)g->cycle, wall, seconds / wall, (unsigned long long)passes,
         (unsigned long long)pass_max, (unsigned long long)isrs, (unsigned long long)g_tx_bytes,
         (unsigned long long)g_byte_cycles, g_pos);
  return 0;
}
