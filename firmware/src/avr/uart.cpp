// USART0 driver: RX complete and data-register-empty interrupts feed two ring buffers.
#include "uart.h"

#include <avr/interrupt.h>
#include <avr/io.h>
#include <string.h>

#include "../protocol/messages_gen.h"

namespace {
uint8_t g_rx[jamrig::avr::kRxSize];
uint8_t g_tx[jamrig::avr::kTxSize];
volatile uint8_t g_rx_head = 0, g_rx_tail = 0, g_rx_count = 0;
volatile uint8_t g_tx_head = 0, g_tx_tail = 0, g_tx_count = 0;
volatile uint16_t g_rx_overflows = 0;
}  // namespace

ISR(USART_RX_vect) {
  uint8_t b = UDR0;
  if (g_rx_count >= jamrig::avr::kRxSize) {
    g_rx_overflows = uint16_t(g_rx_overflows + 1);
    return;
  }
  g_rx[g_rx_head] = b;
  g_rx_head = uint8_t(g_rx_head + 1 == jamrig::avr::kRxSize ? 0 : g_rx_head + 1);
  g_rx_count = uint8_t(g_rx_count + 1);
}

// Data register empty: the next queued byte to UDR0, or the interrupt off when none waits. At
// 1 Mbaud this runs 100,000 times a second, so it is written out by hand: 40 cycles from the
// vector to reti (the compiler's version takes 64: it saves r0, r1 and reloads the volatile tail
// three times). The byte-wide tail wraps at 256 by itself; the new tail is the pointer's low
// byte less the buffer's, so no register beyond Z is needed for it.
static_assert(jamrig::avr::kTxSize == 256, "the interrupt's tail wraps as a byte");
static_assert(jamrig::avr::kRxSize >= jamrig::proto::kMaxCommandWire, "a whole command fits the receive ring");
static_assert(jamrig::avr::kTxUsable >= 2 * jamrig::proto::kMaxWire, "a frame queues behind one going out");
ISR(USART_UDRE_vect, ISR_NAKED) {
  __asm__ __volatile__(
      "push r24\n\t"
      "in r24, __SREG__\n\t"
      "push r24\n\t"
      "push r30\n\t"
      "push r31\n\t"
      "lds r24, %[count]\n\t"
      "subi r24, 1\n\t"
      "brcs 2f\n\t"
      "sts %[count], r24\n\t"
      "lds r30, %[tail]\n\t"
      "ldi r31, 0\n\t"
      "subi r30, lo8(-(%[buf]))\n\t"
      "sbci r31, hi8(-(%[buf]))\n\t"
      "ld r24, Z+\n\t"
      "sts %[udr], r24\n\t"
      "subi r30, lo8(%[buf])\n\t"
      "sts %[tail], r30\n\t"
      "1: pop r31\n\t"
      "pop r30\n\t"
      "pop r24\n\t"
      "out __SREG__, r24\n\t"
      "pop r24\n\t"
      "reti\n\t"
      "2: lds r24, %[ucsrb]\n\t"
      "andi r24, %[keep]\n\t"
      "sts %[ucsrb], r24\n\t"
      "rjmp 1b\n\t" ::[count] "i"(&g_tx_count),
      [tail] "i"(&g_tx_tail), [buf] "i"(g_tx), [udr] "n"(_SFR_MEM_ADDR(UDR0)),
      [ucsrb] "n"(_SFR_MEM_ADDR(UCSR0B)), [keep] "n"(uint8_t(~_BV(UDRIE0))));
}

namespace jamrig {
namespace avr {

void uart_init() {
  // Double speed: UBRR = F_CPU / (8 baud) - 1, rounded (115200: 16, 2.1 %; 1000000: 1, exact).
  const uint16_t ubrr = uint16_t((F_CPU / 4UL / JAMRIG_BAUD - 1UL) / 2UL);
  UCSR0A = _BV(U2X0);
  UBRR0H = uint8_t(ubrr >> 8);
  UBRR0L = uint8_t(ubrr);
  UCSR0C = _BV(UCSZ01) | _BV(UCSZ00);  // 8N1
  UCSR0B = _BV(RXEN0) | _BV(TXEN0) | _BV(RXCIE0);
}

int16_t uart_read() {
  if (g_rx_count == 0) return -1;
  uint8_t b = g_rx[g_rx_tail];
  g_rx_tail = uint8_t(g_rx_tail + 1 == kRxSize ? 0 : g_rx_tail + 1);
  uint8_t sreg = SREG;
  cli();
  g_rx_count = uint8_t(g_rx_count - 1);
  SREG = sreg;
  return b;
}

bool uart_rx_pending() { return g_rx_count != 0; }

uint16_t uart_tx_free() { return uint16_t(kTxUsable - g_tx_count); }

void uart_write(const uint8_t* p, uint16_t n) {
  // Copy first, publish the count once: one short critical section per frame, not per byte.
  uint8_t head = g_tx_head;
  uint16_t first = uint16_t(kTxSize - head);  // room before the end of the ring
  if (n < first) first = n;
  memcpy(g_tx + head, p, first);
  memcpy(g_tx, p + first, n - first);
  head = uint8_t(head + n);
  uint8_t sreg = SREG;
  cli();
  g_tx_head = head;
  g_tx_count = uint8_t(g_tx_count + n);
  SREG = sreg;
  UCSR0B |= _BV(UDRIE0);
}

uint16_t uart_rx_overflows() { return g_rx_overflows; }

}  // namespace avr
}  // namespace jamrig
