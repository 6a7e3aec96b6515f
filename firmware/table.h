/* table.h: trajectory table validation (CRC and rules) and record offsets. */
#ifndef HB_TABLE_H
#define HB_TABLE_H

#include <stdint.h>
#include "table_layout.h"

/* Why a table was rejected (0 = valid); the last result stays in
 * table_error for a debugger or the harness, and a refused upload
 * reports it over the link (docs/protocol.md). */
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
    TABLE_BAD_SEGMENT,
    TABLE_BAD_PULSE,      /* a clamp outside the servo hardware range */
    TABLE_BAD_SLOT        /* EEPROM slot header missing or inconsistent */
};

/* Servo pulse range of the hardware (500..2500 us), enforced on uploads:
 * docs/hardware.md. */
#define HB_PULSE_MIN_TICKS 1000
#define HB_PULSE_MAX_TICKS 5000

extern uint8_t table_error;

/* Byte off of the table being checked. */
typedef uint8_t (*table_reader)(uint16_t off);

#define TABLE_STRICT 1        /* also the servo range (uploads) */

/* Checks magic, version, length (<= capacity), CRC and every structural
 * rule of shared/trajectory_format/README.md. Returns enum table_status. */
uint8_t table_validate(table_reader reader, uint16_t capacity,
                       uint8_t flags);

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
