/* table.h: trajectory table validation (CRC and rules) and record offsets. */
#ifndef HB_TABLE_H
#define HB_TABLE_H

#include <stdint.h>
#include "link_proto.h"
#include "table_layout.h"

/* Why a table was rejected: enum table_status of the link protocol
 * (0 = valid). The last result stays in table_error for a debugger or the
 * harness, and a refused upload reports it over the link. */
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
