/* store.h: two EEPROM table slots with sequence numbers and CRCs. */
#ifndef HB_STORE_H
#define HB_STORE_H

#include <stdint.h>

/* The 4 KiB EEPROM holds two slots of 2048 bytes: an 8-byte header
 * (seq u16, length u16, table CRC u16, header CRC u16) and the table.
 * A slot counts only if its header CRC is right and the table in it
 * passes every check (CRC and table_validate). A save erases the header
 * first and writes it last, after every table byte was read back, so a
 * reset during a save leaves the other slot the newest valid one. */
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

/* The newest valid slot (STORE_NONE if neither), info filled. */
uint8_t store_newest(struct slot_info *info);

/* The first len table bytes of slot s into dst. */
void store_copy(uint8_t s, uint8_t *dst, uint16_t len);

uint8_t store_read(uint8_t s, uint16_t off);

/* Boot: no save runs (a reset ends any). */
void store_init(void);

/* Saving in the background: an EEPROM byte takes ~8.5 ms on silicon, so
 * the save starts here and store_save_step writes one byte whenever the
 * EEPROM is ready. src (len bytes, a checked table) must stay unchanged
 * until store_save_left() is 0. Bytes the slot already holds are not
 * rewritten. */
void store_save_start(uint8_t s, const uint8_t *src, uint16_t len,
                      uint16_t seq);

/* Main loop, never blocks: checks the byte written last (read back) and
 * starts the next write if the EEPROM is ready. */
void store_save_step(void);

/* Bytes of the running save still to write (0: no save running). */
uint16_t store_save_left(void);

/* 1 if the last save stopped because a byte did not read back: the slot's
 * header CRC is never completed, so the slot stays invalid. */
uint8_t store_save_failed(void);

#endif
