/* table.h: the trajectory table in flash, its boot check and field reads. */
#ifndef HB_TABLE_H
#define HB_TABLE_H

#include <stdint.h>
#include <avr/pgmspace.h>
#include "table_layout.h"

/* Why the table was rejected (0 = valid); kept in table_error for a
 * debugger or the harness. */
enum table_status {
    TABLE_OK = 0,
    TABLE_BAD_MAGIC,
    TABLE_BAD_VERSION,
    TABLE_BAD_LENGTH,
    TABLE_BAD_CRC,
    TABLE_BAD_TIMER,
    TABLE_BAD_HEADER,
    TABLE_BAD_JOINT,
    TABLE_BAD_PHASE,
    TABLE_BAD_SEGMENT
};

/* The table lives in the low 64 KiB of flash so 16-bit LPM reads reach
 * it; the harness overwrites it there to run other tables. */
extern const uint8_t hb_table[HBT_CAPACITY] PROGMEM;
extern uint8_t table_error;

/* Checks magic, version, length, CRC and every structural rule of
 * shared/trajectory_format/README.md; returns enum table_status. */
uint8_t table_check(void);

static inline uint8_t tbl_u8(uint16_t off)
{
    return pgm_read_byte(hb_table + off);
}

static inline uint16_t tbl_u16(uint16_t off)
{
    return pgm_read_word(hb_table + off);
}

static inline uint32_t tbl_u32(uint16_t off)
{
    return pgm_read_dword(hb_table + off);
}

static inline uint16_t tbl_joint(uint8_t j)
{
    return HBT_HEADER_SIZE + (uint16_t)j * HBT_JOINT_SIZE;
}

static inline uint16_t tbl_phase(uint8_t p)
{
    return HBT_HEADER_SIZE + HBT_JOINTS * HBT_JOINT_SIZE
        + (uint16_t)p * HBT_PHASE_SIZE;
}

#endif
