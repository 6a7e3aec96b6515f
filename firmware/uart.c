/* uart.c: USART0 (PE0 RXD, PE1 TXD), 8N1, interrupt-driven receive ring. */
#include "uart.h"

#include <avr/interrupt.h>
#include <avr/io.h>

#include "counter.h"

#define UBRR_VALUE (F_CPU / (8UL * HB_BAUD) - 1)
/* Only baud rates the 16 MHz clock divides exactly (0 % error). */
typedef char baud_is_exact[
    F_CPU % (8UL * HB_BAUD) == 0 && UBRR_VALUE < 4096 ? 1 : -1];

/* 256: a whole frame (<= 254 bytes) fits while the main loop stores
 * the previous chunk; uint8_t indices wrap by themselves. */
#define RING 256
static uint8_t ring[RING];
static volatile uint8_t head, tail;
static volatile uint16_t errors;

void uart_init(void)
{
    /* U2X before the rate: simavr (and the datasheet's order) read the
     * rate when UBRR0L is written. */
    UCSR0A = _BV(U2X0);
    UBRR0H = (uint8_t)(UBRR_VALUE >> 8);
    UBRR0L = (uint8_t)UBRR_VALUE;
    UCSR0C = _BV(UCSZ01) | _BV(UCSZ00);
    UCSR0B = _BV(RXEN0) | _BV(TXEN0) | _BV(RXCIE0);
}

ISR(USART0_RX_vect)
{
    uint8_t st = UCSR0A;
    uint8_t b = UDR0;
    uint8_t h = head;
    uint8_t next = (uint8_t)(h + 1);

    if (st & (_BV(FE0) | _BV(DOR0)))
        errors = counter_inc(errors);
    if (next == tail) {
        errors = counter_inc(errors);
        return;
    }
    ring[h] = b;
    head = next;
}

uint8_t uart_rx(uint8_t *b)
{
    uint8_t t = tail;

    if (t == head)
        return 0;
    *b = ring[t];
    tail = (uint8_t)(t + 1);
    return 1;
}

uint8_t uart_pending(void)
{
    return head != tail;
}

void uart_tx(uint8_t b)
{
    while (!(UCSR0A & _BV(UDRE0)))
        ;
    UDR0 = b;
}

uint16_t uart_errors(void)
{
    uint16_t e;

    cli();
    e = errors;
    sei();
    return e;
}
