/* store.h: two EEPROM table slots with sequence numbers and CRCs. */
#ifndef HB_STORE_H
#define HB_STORE_H

#include <stdint.h>

/* The 4 KiB EEPROM holds two slots of 2048 bytes: an 8-byte header
 * (seq u16, length u16, table CRC u16, header CRC u16) and the table.
 * A slot counts only if its header CRC is right and the table in it
 * passes every check (CRC and table_validate). The header is written
 * last, after the table was read back and checked, so a reset during a
 * save leaves the old slot the newest valid one. */
#define STORE_SLOT_SIZE 2048
#define STORE_HDR_SIZE 8
#define STORE_CAPACITY (STORE_SLOT_SIZE - STORE_HDR_SIZE)
#define STORE_SLOTS 2
#define STORE_NONE 0xFF

struct slot_info {
    uint16_t seq, len, crc;
};

/* 0 and the header if slot s holds a complete valid table, else a
 * nonzero enum table_status (or TABLE_BAD_SLOT for the header). */
uint8_t store_check(uint8_t s, struct slot_info *info);

/* Reads and checks slot s's header only (0 if its CRC is right). */
uint8_t store_header(uint8_t s, struct slot_info *info);

/* The newest valid slot (STORE_NONE if neither), info filled. */
uint8_t store_newest(struct slot_info *info);

/* Staging into slot s: erase its header first, so that the half-written
 * table can never be booted. */
void store_begin(uint8_t s);
void store_write(uint8_t s, uint16_t off, const uint8_t *p, uint8_t n);

/* crc (CRC-16/XMODEM) updated with n staged bytes at off, read back from
 * the EEPROM: the CRC of what it holds, not of what was sent. */
uint16_t store_crc_update(uint8_t s, uint16_t off, uint8_t n, uint16_t crc);

/* The first len table bytes of slot s into dst. */
void store_copy(uint8_t s, uint8_t *dst, uint16_t len);

/* Checks the staged table (enum table_status) and, if valid, writes the
 * header with sequence seq: from then on the slot is the newest. known:
 * crc is the CRC of the staged bytes [0, len - 2) as read back while
 * they were written (else it is recomputed from EEPROM). */
uint8_t store_commit(uint8_t s, uint16_t len, uint16_t seq, uint8_t known,
                     uint16_t crc);

uint8_t store_read(uint8_t s, uint16_t off);

#endif
