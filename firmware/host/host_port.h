/* host/host_port.h: host stand-ins for AVR services (tests, fuzzer). */
#ifndef HB_HOST_PORT_H
#define HB_HOST_PORT_H

#include <stdint.h>

#define PROGMEM

/* avr-libc's _crc_xmodem_update is AVR assembly; the host build uses the
 * C equivalent avr-libc documents beside it (util/crc16.h). A test checks
 * it against binascii.crc_hqx and the AVR build's results. */
uint16_t _crc_xmodem_update(uint16_t crc, uint8_t data);

static inline uint8_t port_flash_u8(const uint8_t *p)
{
    return *p;
}

uint8_t port_ee_read(uint16_t a);
void port_ee_read_block(uint8_t *dst, uint16_t a, uint16_t n);
uint8_t port_ee_ready(void);
void port_ee_write_start(uint16_t a, uint8_t v);
uint8_t port_rx(uint8_t *b);
void port_tx(uint8_t b);

#endif
