// USART0 driver: RX complete and data-register-empty interrupts feed two ring buffers.
#include "uart.h"

#include <avr/interrupt.h>
#include <avr/io.h>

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

ISR(USART_UDRE_vect) {
  if (g_tx_count == 0) {
    UCSR0B &= uint8_t(~_BV(UDRIE0));
    return;
  }
  UDR0 = g_tx[g_tx_tail];
  g_tx_tail = uint8_t(g_tx_tail + 1 == jamrig::avr::kTxSize ? 0 : g_tx_tail + 1);
  g_tx_count = uint8_t(g_tx_count - 1);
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

uint16_t uart_tx_free() { return uint16_t(kTxSize - g_tx_count); }

void uart_write(const uint8_t* p, uint16_t n) {
  // Copy first, publish the count once: one short critical section per frame, not per byte.
  uint8_t head = g_tx_head;
  for (uint16_t i = 0; i < n; ++i) {
    g_tx[head] = p[i];
    head = uint8_t(head + 1 == kTxSize ? 0 : head + 1);
  }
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
