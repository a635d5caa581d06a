// USART0 with interrupt-driven receive and transmit ring buffers; baud from JAMRIG_BAUD (default 115200).
#pragma once
#include <stdint.h>

#ifndef JAMRIG_BAUD
#define JAMRIG_BAUD 115200UL
#endif

namespace jamrig {
namespace avr {

// Receive: the host waits for each reply, so one command frame (proto::kMaxCommandWire) and some
// slack. Transmit: 256 bytes indexed by a byte that wraps by itself (the interrupt then needs no
// bound check), of which 255 hold data (the count is a byte too): the largest frame
// (proto::kMaxWire) fits while as many bytes again are still going out. uart.cpp checks both.
constexpr uint8_t kRxSize = 64;
constexpr uint16_t kTxSize = 256;
constexpr uint8_t kTxUsable = uint8_t(kTxSize - 1);

void uart_init();
int16_t uart_read();  // -1 when empty
bool uart_rx_pending();  // a received byte waits (call with interrupts off to sleep on it)
uint16_t uart_tx_free();
void uart_write(const uint8_t* p, uint16_t n);  // n <= uart_tx_free()
uint16_t uart_rx_overflows();

}  // namespace avr
}  // namespace jamrig
