/* active.h: the table the robot plays (flash, EEPROM, upload) and its save. */
#ifndef HB_ACTIVE_H
#define HB_ACTIVE_H

#include <stdint.h>
#include "port.h"
#include "store.h"
#include "table.h"

/* The built-in table lives in the low 64 KiB of flash so 16-bit LPM
 * reads reach it; the harness overwrites it there to run other tables. */
extern const uint8_t hb_table[HBT_CAPACITY] PROGMEM;

/* A table from an EEPROM slot or an upload is played from here
 * (tbl_in_ram = 1); the flash table is played in place (tbl_in_ram = 0). */
extern uint8_t tbl_ram[STORE_CAPACITY];
extern uint8_t tbl_in_ram;

/* What the status command reports about the active table. */
struct active_info {
    uint16_t len, crc;
    uint16_t id;          /* slot sequence number, 0 for the flash table */
    uint8_t src;          /* LINK_SRC_*: where it is (being) saved */
};
extern struct active_info active;

/* Boot: the newest valid EEPROM slot, else the flash table if it passes
 * table_validate. Returns TABLE_OK or the flash table's error. Also the
 * way back to the table a reset would boot (the control loop stopped, no
 * save running). */
uint8_t active_boot(void);

/* Upload staging (the control loop stopped: it reads no table bytes):
 * the RAM copy becomes the buffer the upload is received into, and the
 * active table is read from its slot or flash meanwhile (active_u8).
 * Returns the buffer (STORE_CAPACITY bytes). */
uint8_t *active_stage(void);

/* The staged (checked) table becomes the active one, played from RAM at
 * once, and its save starts in the background with sequence number
 * active.id + 1, into the slot a reset does not boot. */
void active_from_stage(uint16_t len, uint16_t crc);

/* Main loop: advances the background save (never blocks). */
void active_save_step(void);

/* Byte off of the active table (link read-back, any context). */
uint8_t active_u8(uint16_t off);

/* frame_ticks of the active table. */
uint16_t active_frame_ticks(void);

#ifdef __AVR__
static inline uint8_t tbl_u8(uint16_t off)
{
    return tbl_in_ram ? tbl_ram[off] : pgm_read_byte(hb_table + off);
}

static inline uint16_t tbl_u16(uint16_t off)
{
    return tbl_in_ram ? *(const uint16_t *)(tbl_ram + off)
        : pgm_read_word(hb_table + off);
}

static inline uint32_t tbl_u32(uint16_t off)
{
    return tbl_in_ram ? *(const uint32_t *)(tbl_ram + off)
        : pgm_read_dword(hb_table + off);
}
#endif

#endif
