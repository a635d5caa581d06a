// USART0 with interrupt-driven receive and transmit ring buffers; baud from JAMRIG_BAUD (default 115200).
#pragma once
#include <stdint.h>

#ifndef JAMRIG_BAUD
#define JAMRIG_BAUD 115200UL
#endif

namespace jamrig {
namespace avr {

constexpr uint8_t kRxSize = 128;
constexpr uint8_t kTxSize = 144;

void uart_init();
int16_t uart_read();  // -1 when empty
uint16_t uart_tx_free();
void uart_write(const uint8_t* p, uint16_t n);  // n <= uart_tx_free()
uint16_t uart_rx_overflows();

}  // namespace avr
}  // namespace jamrig
