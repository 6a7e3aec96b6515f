/* uart.h: USART0 (PE0 RXD, PE1 TXD), 8N1, interrupt-driven receive ring. */
#ifndef HB_UART_H
#define HB_UART_H

#include <stdint.h>

/* Line rate; U2X at 16 MHz makes 250000, 500000 and 1000000 exact
 * (make -C firmware BAUD=...). */
#ifndef HB_BAUD
#define HB_BAUD 250000UL
#endif

void uart_init(void);

/* 1 and the oldest received byte, or 0 if none is waiting. */
uint8_t uart_rx(uint8_t *b);

/* Waits for room in the transmit register and sends b. */
void uart_tx(uint8_t b);

/* Nonzero while received bytes wait in the ring. */
uint8_t uart_pending(void);

/* Bytes lost to receive overrun, framing errors or a full ring. */
uint16_t uart_errors(void);

#endif
