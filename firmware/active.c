/* active.c: the table the robot plays: built-in flash table or EEPROM copy. */
#include "active.h"

#include "default_table.h"
#include "link_proto.h"

/* The default table fills the front; the rest stays zero so the harness
 * can write any table up to the capacity. */
const uint8_t hb_table[HBT_CAPACITY] PROGMEM = HBT_DEFAULT_TABLE_BYTES;
uint8_t tbl_ram[STORE_CAPACITY];
uint8_t tbl_in_ram;
struct active_info active;

static uint8_t flash_reader(uint16_t off)
{
    return port_flash_u8(hb_table + off);
}

uint8_t active_u8(uint16_t off)
{
    return tbl_in_ram ? tbl_ram[off] : flash_reader(off);
}

void active_from_slot(uint8_t s, const struct slot_info *info)
{
    tbl_in_ram = 0;
    store_copy(s, tbl_ram, info->len);
    active.len = info->len;
    active.crc = info->crc;
    active.id = info->seq;
    active.src = s ? LINK_SRC_SLOT1 : LINK_SRC_SLOT0;
    tbl_in_ram = 1;
}

uint8_t active_boot(void)
{
    struct slot_info info;
    uint8_t s = store_newest(&info);
    uint8_t st;

    if (s != STORE_NONE) {
        active_from_slot(s, &info);
        return TABLE_OK;
    }
    tbl_in_ram = 0;
    st = table_validate(flash_reader, HBT_CAPACITY, 0, 0);
    if (st == TABLE_OK) {
        active.len = flash_reader(HBT_HEADER_LENGTH)
            | (uint16_t)flash_reader(HBT_HEADER_LENGTH + 1) << 8;
        active.crc = flash_reader(active.len - 2)
            | (uint16_t)flash_reader(active.len - 1) << 8;
        active.id = 0;
        active.src = LINK_SRC_FLASH;
    }
    return st;
}

uint16_t active_frame_ticks(void)
{
    return active_u8(HBT_HEADER_FRAME_TICKS)
        | (uint16_t)active_u8(HBT_HEADER_FRAME_TICKS + 1) << 8;
}
