/* active.c: the table the robot plays (flash, EEPROM, upload) and its save. */
#include "active.h"

#include "default_table.h"
#include "link_proto.h"

/* The default table fills the front; the rest stays zero so the harness
 * can write any table up to the capacity. */
const uint8_t hb_table[HBT_CAPACITY] PROGMEM = HBT_DEFAULT_TABLE_BYTES;
uint8_t tbl_ram[STORE_CAPACITY];
uint8_t tbl_in_ram;
struct active_info active;

/* The slot a reset boots (STORE_NONE: the flash table), the upload being
 * received into tbl_ram, and the slot of the save in progress. */
static uint8_t boot_slot = STORE_NONE;
static uint8_t staging;
static uint8_t saving = STORE_NONE;

static uint8_t flash_reader(uint16_t off)
{
    return port_flash_u8(hb_table + off);
}

static uint8_t slot_of(uint8_t src)
{
    return src == LINK_SRC_SLOT1 ? 1 : src == LINK_SRC_SLOT0 ? 0 : STORE_NONE;
}

uint8_t active_u8(uint16_t off)
{
    uint8_t s = slot_of(active.src);

    if (staging)
        return s == STORE_NONE ? flash_reader(off) : store_read(s, off);
    return tbl_in_ram ? tbl_ram[off] : flash_reader(off);
}

uint8_t active_boot(void)
{
    struct slot_info info;
    uint8_t s = store_newest(&info);
    uint8_t st;

    /* Only called with no save running (at boot, or for an abandoned
     * upload, which cannot overlap a save). */
    store_init();
    saving = STORE_NONE;
    staging = 0;
    boot_slot = s;
    if (s != STORE_NONE) {
        tbl_in_ram = 0;
        store_copy(s, tbl_ram, info.len);
        active.len = info.len;
        active.crc = info.crc;
        active.id = info.seq;
        active.src = s ? LINK_SRC_SLOT1 : LINK_SRC_SLOT0;
        tbl_in_ram = 1;
        return TABLE_OK;
    }
    tbl_in_ram = 0;
    st = table_validate(flash_reader, HBT_CAPACITY, 0);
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

uint8_t *active_stage(void)
{
    /* A table whose save failed lives in RAM only: go back to the one a
     * reset boots before its RAM copy is overwritten. */
    if (!staging && slot_of(active.src) != boot_slot)
        active_boot();
    staging = 1;
    return tbl_ram;
}

void active_from_stage(uint16_t len, uint16_t crc)
{
    /* Never the slot a reset boots: it keeps the previous table until the
     * new slot's header is written. */
    uint8_t s = boot_slot == 0 ? 1 : 0;

    active.len = len;
    active.crc = crc;
    active.id = (uint16_t)(active.id + 1);
    active.src = s ? LINK_SRC_SLOT1 : LINK_SRC_SLOT0;
    tbl_in_ram = 1;
    staging = 0;
    saving = s;
    store_save_start(s, tbl_ram, len, active.id);
}

void active_save_step(void)
{
    if (saving == STORE_NONE)
        return;
    store_save_step();
    if (store_save_left())
        return;
    /* Only a complete, read-back save makes its slot the one to boot. */
    if (!store_save_failed())
        boot_slot = saving;
    saving = STORE_NONE;
}

uint16_t active_frame_ticks(void)
{
    return active_u8(HBT_HEADER_FRAME_TICKS)
        | (uint16_t)active_u8(HBT_HEADER_FRAME_TICKS + 1) << 8;
}
