/* port.h: target services for the portable link, store and table code. */
#ifndef HB_PORT_H
#define HB_PORT_H

#include <stdint.h>

/* The same link, store, active-table and validator sources build for the
 * AVR and (with HB_HOST) for the host tests and the fuzzer: the target
 * supplies flash reads, the CRC of avr-libc, EEPROM and the UART. */
#ifdef __AVR__
#include <avr/eeprom.h>
#include <avr/pgmspace.h>
#include <util/crc16.h>
#include "uart.h"

static inline uint8_t port_flash_u8(const uint8_t *p)
{
    return pgm_read_byte(p);
}

static inline uint8_t port_ee_read(uint16_t a)
{
    return eeprom_read_byte((const uint8_t *)a);
}

static inline void port_ee_read_block(uint8_t *dst, uint16_t a, uint16_t n)
{
    eeprom_read_block(dst, (const void *)a, n);
}

/* Nonzero when no EEPROM write is in progress (EEWE clear). */
static inline uint8_t port_ee_ready(void)
{
    return eeprom_is_ready();
}

/* Starts writing one byte (the EEPROM must be ready) and returns at once:
 * the write itself takes about 8.5 ms on silicon. */
static inline void port_ee_write_start(uint16_t a, uint8_t v)
{
    eeprom_write_byte((uint8_t *)a, v);
}

static inline uint8_t port_rx(uint8_t *b)
{
    return uart_rx(b);
}

static inline void port_tx(uint8_t b)
{
    uart_tx(b);
}
#else
#include "host/host_port.h"
#endif

/* What the main loop does between long jobs: feed the watchdog when a
 * frame ran, stage the next phase (main.c; a no-op on the host). */
void port_service(void);

#endif
