// simavr harness: the Uno firmware on an emulated ATmega328P, UART0 on a pty, pins and sensors lock-stepped with the Python plant.
//
// Usage: harness FIRMWARE.elf PTY_MASTER_FD CHANNEL_FD
//
// Every tick (1 ms = 16000 AVR cycles) the harness reads one Sensors record from the channel (the
// plant's vacuum sensor voltage, switch, e-stop and a finished HX711 conversion), runs the AVR for
// the tick and writes one Report record (the step pulses counted into position and the actuator pin
// levels). The plant (jamrig.sim.plant, in the Python bridge) steps once per record, so the
// emulated firmware and the simulated rig share one clock. The AVR does not run until the host
// has opened the pty (pyserial's open flushes input), and it stalls while the host does not read.
#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "avr_adc.h"
#include "avr_ioport.h"
#include "avr_uart.h"
#include "sim_avr.h"
#include "sim_elf.h"
#include "../../../firmware/tools/simavr_idle.h"

DEFINE_FIFO(uint16_t, uart_fifo);

#define F_CPU 16000000u
#define TICK_CYCLES (F_CPU / 1000u)
#define BAUD_BITS 10u          // 8N1: start + 8 data + stop (simavr assumes 11 bits per byte)
#define TX_STALL_BYTES 65536u  // device output waiting for the host before the emulation pauses
#define RX_BUF 4096u

// Pin map (hardware/pins.toml, firmware/src/board/board_gen.h).
#define PD_ESTOP 2   // high = active
#define PD_DIR 3
#define PD_ENABLE 4  // active low
#define PD_DOUT 5    // HX711 DOUT: low = conversion ready
#define PD_SCK 6
#define PD_RATE 7    // high = 80 Hz
#define PB_LIMIT 0   // low = closed
#define PB_STEP 1    // OC1A: Timer1 drives it
#define PB_PUMP 2
#define PB_VALVE 3
#define PB_VENT 4    // active low: low = vent open
#define PB_LED 5
#define ADC_VACUUM 0

enum {
  OUT_PUMP = 1 << 0,
  OUT_VALVE = 1 << 1,
  OUT_VENT_OPEN = 1 << 2,
  OUT_MOTOR_ENABLED = 1 << 3,
  OUT_HX711_FAST = 1 << 4,
  OUT_LED = 1 << 5,
  OUT_DIR_DOWN = 1 << 6,
};
enum { IN_LIMIT_CLOSED = 1 << 0, IN_ESTOP = 1 << 1, IN_CONVERSION = 1 << 2, IN_QUIT = 1 << 7 };
enum { EV_VENT_OPENED = 1 << 0, EV_HX711_READ = 1 << 1, EV_SAFE = 1 << 2 };

// Bridge -> harness, once per tick, before the tick runs.
typedef struct __attribute__((packed)) {
  uint16_t vacuum_mv;
  uint8_t inputs;
  uint8_t pad;
  int32_t conversion;  // raw HX711 counts (24-bit two's complement in an i32) when IN_CONVERSION
} sensors_t;

// Harness -> bridge, once per tick, after the tick ran.
typedef struct __attribute__((packed)) {
  uint32_t tick;
  int32_t steps;  // net step pulses this tick, + = down, counted only while the driver is enabled
  uint8_t outputs;
  uint8_t events;
  uint16_t rx_bytes;
  uint16_t tx_bytes;
  uint16_t pad;
  uint64_t vent_cycle;   // cycle of the last vent-open edge (EV_VENT_OPENED)
  uint64_t safe_cycle;   // cycle at which pump off + valve closed + vent open was last entered (EV_SAFE)
  uint64_t delim_cycle;  // cycle at which the last 0x00 byte from the host finished arriving
} report_t;

static avr_t *g_avr;
static int g_pty = -1, g_chan = -1;
static avr_uart_t *g_uart;
static avr_cycle_count_t g_byte_cycles = 1600;  // until the firmware sets the baud rate

static int32_t g_steps;
static uint8_t g_outputs;  // logical actuator states
static uint8_t g_events;
static uint64_t g_vent_cycle, g_safe_cycle, g_delim_cycle;

static uint8_t g_rx[RX_BUF];
static uint32_t g_rx_head, g_rx_len;
static uint16_t g_rx_count, g_tx_count;
static uint8_t *g_tx;
static size_t g_tx_len, g_tx_cap;

// HX711 state: the latched conversion is shifted out MSB first on SCK rising edges.
static uint32_t g_hx_data;
static int g_hx_ready;       // DOUT low
static int g_hx_pulses;      // SCK pulses of the read in progress
static int g_hx_have_pending;
static uint32_t g_hx_pending;

static avr_irq_t *g_dout_irq, *g_limit_irq, *g_estop_irq, *g_adc_irq;
static uint8_t g_portb_ext, g_portd_ext;

static void die(const char *what) {
  fprintf(stderr, "harness: %s: %s\n", what, strerror(errno));
  exit(2);
}

static void write_all(int fd, const void *p, size_t n) {
  const uint8_t *b = (const uint8_t *)p;
  while (n > 0) {
    ssize_t w = write(fd, b, n);
    if (w < 0) {
      if (errno == EINTR) continue;
      die("channel write");
    }
    b += w;
    n -= (size_t)w;
  }
}

static int read_all(int fd, void *p, size_t n) {
  uint8_t *b = (uint8_t *)p;
  while (n > 0) {
    ssize_t r = read(fd, b, n);
    if (r == 0) return 0;
    if (r < 0) {
      if (errno == EINTR) continue;
      die("channel read");
    }
    b += r;
    n -= (size_t)r;
  }
  return 1;
}

// An input pin held at a level by the rig: the ioport's "external" value keeps it there when the
// firmware writes PORTx (simavr would otherwise apply the internal pull-up to the PIN bit).
static void drive_input(char port, uint8_t *ext, avr_irq_t *irq, int bit, int level) {
  uint8_t mask = (uint8_t)(1u << bit);
  uint8_t v = level ? (uint8_t)(*ext | mask) : (uint8_t)(*ext & ~mask);
  *ext = v;
  avr_ioport_external_t e;
  e.name = (unsigned long)port;
  e.mask = port == 'B' ? (1u << PB_LIMIT) : (1u << PD_DOUT) | (1u << PD_ESTOP);
  e.value = v;
  avr_ioctl(g_avr, AVR_IOCTL_IOPORT_SET_EXTERNAL(port), &e);
  avr_raise_irq(irq, level ? 1 : 0);
}

static void set_dout(int ready_low) { drive_input('D', &g_portd_ext, g_dout_irq, PD_DOUT, ready_low ? 0 : 1); }

static void note_safe(void) {
  const uint8_t safe = OUT_VENT_OPEN;
  const uint8_t mask = OUT_PUMP | OUT_VALVE | OUT_VENT_OPEN;
  if ((g_outputs & mask) == safe) {
    g_events |= EV_SAFE;
    g_safe_cycle = g_avr->cycle;
  }
}

static void set_output(uint8_t bit, int on) {
  uint8_t before = g_outputs;
  g_outputs = on ? (uint8_t)(g_outputs | bit) : (uint8_t)(g_outputs & ~bit);
  if (before == g_outputs) return;
  if (bit == OUT_VENT_OPEN && on) {
    g_events |= EV_VENT_OPENED;
    g_vent_cycle = g_avr->cycle;
  }
  if (bit == OUT_PUMP || bit == OUT_VALVE || bit == OUT_VENT_OPEN) note_safe();
}

static void on_portd(struct avr_irq_t *irq, uint32_t value, void *param) {
  (void)param;
  int v = value & 1;
  switch (irq->irq) {
    case PD_DIR: set_output(OUT_DIR_DOWN, v); break;
    case PD_ENABLE: set_output(OUT_MOTOR_ENABLED, !v); break;
    case PD_RATE: set_output(OUT_HX711_FAST, v); break;
    case PD_SCK:
      if (!v) break;
      if (!g_hx_ready && g_hx_pulses == 0) break;  // clocked while not ready: no read in progress
      ++g_hx_pulses;
      if (g_hx_pulses <= 24) {
        set_dout(!((g_hx_data >> (24 - g_hx_pulses)) & 1u));
        g_hx_ready = 0;
      } else {
        // The 25th pulse ends the read (channel A, gain 128): DOUT high until the next conversion.
        set_dout(0);
        g_hx_pulses = 0;
        g_events |= EV_HX711_READ;
        if (g_hx_have_pending) {
          g_hx_data = g_hx_pending;
          g_hx_have_pending = 0;
          g_hx_ready = 1;
          set_dout(1);
        }
      }
      break;
    default: break;
  }
}

static void on_portb(struct avr_irq_t *irq, uint32_t value, void *param) {
  (void)param;
  int v = value & 1;
  switch (irq->irq) {
    case PB_STEP:
      if (v && (g_outputs & OUT_MOTOR_ENABLED)) {
        g_steps += (g_outputs & OUT_DIR_DOWN) ? 1 : -1;
      }
      break;
    case PB_PUMP: set_output(OUT_PUMP, v); break;
    case PB_VALVE: set_output(OUT_VALVE, v); break;
    case PB_VENT: set_output(OUT_VENT_OPEN, !v); break;
    case PB_LED: set_output(OUT_LED, v); break;
    default: break;
  }
}

static void on_uart_out(struct avr_irq_t *irq, uint32_t value, void *param) {
  (void)irq;
  (void)param;
  if (g_tx_len == g_tx_cap) {
    g_tx_cap = g_tx_cap ? g_tx_cap * 2 : 8192;
    g_tx = (uint8_t *)realloc(g_tx, g_tx_cap);
    if (!g_tx) die("tx buffer");
  }
  g_tx[g_tx_len++] = (uint8_t)value;
  ++g_tx_count;
}

// The host's bytes arrive one per byte time, as on the serial line.
static avr_cycle_count_t feed_rx(struct avr_t *avr, avr_cycle_count_t when, void *param) {
  (void)param;
  avr_cycle_count_t period = g_byte_cycles;
  if (g_rx_len > 0 && !uart_fifo_isfull(&g_uart->input)) {
    uint8_t b = g_rx[g_rx_head];
    g_rx_head = (g_rx_head + 1) % RX_BUF;
    --g_rx_len;
    avr_raise_irq(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT), b);
    ++g_rx_count;
    if (b == 0) g_delim_cycle = when + period;
  }
  return when + period;
}

static avr_uart_t *find_uart(void) {
  for (avr_io_t *io = g_avr->io_port; io; io = io->next) {
    if (strcmp(io->kind, "uart") == 0 && ((avr_uart_t *)io)->name == '0') return (avr_uart_t *)io;
  }
  return NULL;
}

// simavr counts 11 bits per byte (a parity bit that 8N1 does not have): 10 bit times per byte,
// each (UBRR0 + 1) * 8 cycles with U2X0, * 16 without, as on the chip.
static void fix_baud(void) {
  uint32_t ubrr = g_avr->data[0xC4] | ((uint32_t)g_avr->data[0xC5] << 8);
  int u2x = (g_avr->data[0xC0] >> 1) & 1;
  avr_cycle_count_t bit = (avr_cycle_count_t)(ubrr + 1u) * (u2x ? 8u : 16u);
  avr_cycle_count_t byte = bit * BAUD_BITS;
  if (g_uart->cycles_per_byte != byte) g_uart->cycles_per_byte = byte;
  g_byte_cycles = byte;
}

static void pty_io(void) {
  // Host -> device.
  if (g_rx_len < RX_BUF) {
    uint8_t tmp[RX_BUF];
    ssize_t n = read(g_pty, tmp, RX_BUF - g_rx_len);
    for (ssize_t i = 0; i < n; ++i) g_rx[(g_rx_head + g_rx_len + (uint32_t)i) % RX_BUF] = tmp[i];
    if (n > 0) g_rx_len += (uint32_t)n;
  }
  // Device -> host; while too much waits, the emulation (and so the device's clock) pauses.
  for (;;) {
    if (g_tx_len > 0) {
      ssize_t w = write(g_pty, g_tx, g_tx_len);
      if (w > 0) {
        memmove(g_tx, g_tx + w, g_tx_len - (size_t)w);
        g_tx_len -= (size_t)w;
      } else if (w < 0 && errno == EIO) {
        g_tx_len = 0;  // the host closed the port: the bytes fall off the line
      }
    }
    if (g_tx_len < TX_STALL_BYTES) return;
    struct pollfd p = {g_pty, POLLOUT, 0};
    poll(&p, 1, 10);
  }
}

static void wait_for_host(void) {
  for (;;) {
    struct pollfd p = {g_pty, POLLIN, 0};
    if (poll(&p, 1, 0) < 0 && errno != EINTR) die("poll pty");
    if (!(p.revents & POLLHUP)) return;
    struct timespec ts = {0, 2000000};
    nanosleep(&ts, NULL);
  }
}

int main(int argc, char **argv) {
  if (argc != 4) {
    fprintf(stderr, "usage: %s FIRMWARE.elf PTY_MASTER_FD CHANNEL_FD\n", argv[0]);
    return 2;
  }
  signal(SIGPIPE, SIG_IGN);
  g_pty = atoi(argv[2]);
  g_chan = atoi(argv[3]);
  fcntl(g_pty, F_SETFL, fcntl(g_pty, F_GETFL) | O_NONBLOCK);

  elf_firmware_t fw;
  memset(&fw, 0, sizeof fw);
  if (elf_read_firmware(argv[1], &fw) != 0) {
    fprintf(stderr, "harness: cannot read %s\n", argv[1]);
    return 2;
  }
  g_avr = avr_make_mcu_by_name("atmega328p");
  if (!g_avr) {
    fprintf(stderr, "harness: simavr has no atmega328p\n");
    return 2;
  }
  avr_init(g_avr);
  avr_load_firmware(g_avr, &fw);
  g_avr->frequency = F_CPU;
  g_avr->vcc = g_avr->avcc = g_avr->aref = 5000;
  g_avr->log = 1;
  simavr_idle_setup(g_avr);  // before any pin is driven low; the plant's ticks keep the clock

  g_uart = find_uart();
  if (!g_uart) {
    fprintf(stderr, "harness: no UART0\n");
    return 2;
  }
  uint32_t flags = 0;  // no console echo, no polling sleeps
  avr_ioctl(g_avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
  avr_irq_register_notify(avr_io_getirq(g_avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT), on_uart_out, NULL);

  const int pd_pins[] = {PD_DIR, PD_ENABLE, PD_SCK, PD_RATE};
  for (size_t i = 0; i < sizeof pd_pins / sizeof pd_pins[0]; ++i)
    avr_irq_register_notify(avr_io_getirq(g_avr, AVR_IOCTL_IOPORT_GETIRQ('D'), pd_pins[i]), on_portd, NULL);
  const int pb_pins[] = {PB_STEP, PB_PUMP, PB_VALVE, PB_VENT, PB_LED};
  for (size_t i = 0; i < sizeof pb_pins / sizeof pb_pins[0]; ++i)
    avr_irq_register_notify(avr_io_getirq(g_avr, AVR_IOCTL_IOPORT_GETIRQ('B'), pb_pins[i]), on_portb, NULL);
  g_dout_irq = avr_io_getirq(g_avr, AVR_IOCTL_IOPORT_GETIRQ('D'), PD_DOUT);
  g_limit_irq = avr_io_getirq(g_avr, AVR_IOCTL_IOPORT_GETIRQ('B'), PB_LIMIT);
  g_estop_irq = avr_io_getirq(g_avr, AVR_IOCTL_IOPORT_GETIRQ('D'), PD_ESTOP);
  g_adc_irq = avr_io_getirq(g_avr, AVR_IOCTL_ADC_GETIRQ, ADC_VACUUM);
  // Power-up levels of the board: vent open (valve de-energised), driver disabled by its pull-up.
  g_outputs = OUT_VENT_OPEN;
  set_dout(0);

  avr_cycle_timer_register(g_avr, g_byte_cycles, feed_rx, NULL);

  wait_for_host();  // held in reset until pyserial has opened (and flushed) the port

  uint32_t tick = 0;
  for (;;) {
    sensors_t s;
    if (!read_all(g_chan, &s, sizeof s) || (s.inputs & IN_QUIT)) break;
    // simavr scales by 1023 / Vref; the real ADC by 1024 / Vref: pre-scale so the codes match.
    avr_raise_irq(g_adc_irq, (uint32_t)((s.vacuum_mv * 1024u + 511u) / 1023u));
    drive_input('B', &g_portb_ext, g_limit_irq, PB_LIMIT, (s.inputs & IN_LIMIT_CLOSED) ? 0 : 1);
    drive_input('D', &g_portd_ext, g_estop_irq, PD_ESTOP, (s.inputs & IN_ESTOP) ? 1 : 0);
    if (s.inputs & IN_CONVERSION) {
      uint32_t v = (uint32_t)s.conversion & 0xFFFFFFu;
      if (g_hx_pulses > 0) {
        g_hx_pending = v;
        g_hx_have_pending = 1;
      } else {
        g_hx_data = v;
        g_hx_ready = 1;
        set_dout(1);
      }
    }

    simavr_idle_setup(g_avr);  // again: simavr's reset (a watchdog one) turns the level polling back on
    g_steps = 0;
    g_events = 0;
    g_rx_count = g_tx_count = 0;
    avr_cycle_count_t end = (avr_cycle_count_t)(tick + 1u) * TICK_CYCLES;
    while (g_avr->cycle < end) {
      int st = avr_run(g_avr);
      if (st == cpu_Done || st == cpu_Crashed) {
        fprintf(stderr, "harness: AVR stopped (state %d) at cycle %llu\n", st, (unsigned long long)g_avr->cycle);
        return 3;
      }
    }
    if (g_avr->data[0xC1] & 0x18) fix_baud();  // UCSR0B: RXEN0 | TXEN0, set by uart_init()
    pty_io();

    report_t r;
    memset(&r, 0, sizeof r);
    r.tick = tick;
    r.steps = g_steps;
    r.outputs = g_outputs;
    r.events = g_events;
    r.rx_bytes = g_rx_count;
    r.tx_bytes = g_tx_count;
    r.vent_cycle = g_vent_cycle;
    r.safe_cycle = g_safe_cycle;
    r.delim_cycle = g_delim_cycle;
    write_all(g_chan, &r, sizeof r);
    ++tick;
  }
  return 0;
}
