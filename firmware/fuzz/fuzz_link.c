/* fuzz/fuzz_link.c: libFuzzer target: frame parser, commands, validator. */
/*
 * Input: a flags byte, then (flags & 2) a power-cut byte, then the byte
 * stream sent to the board. The board powers on with a blank EEPROM
 * (flags & 1) or with the built-in table saved in slot 0, takes the
 * stream (losing power after 4 x the cut byte EEPROM writes if flags &
 * 2), powers on again and must boot a valid table. The whole input also
 * goes to the table validator. Built with clang
 * -fsanitize=fuzzer,address,undefined from the firmware's own sources
 * (make -C firmware fuzz).
 */
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "../active.h"
#include "../store.h"
#include "../default_table.h"
#include "../link_proto.h"
#include "../table.h"

int hl_power_on(void);
void hl_feed(const uint8_t *p, unsigned n);
void hl_tick(unsigned n);
unsigned hl_take_tx(uint8_t *p, unsigned max);
unsigned hl_active(uint8_t *p, unsigned max, int *src);
int hl_validate(const uint8_t *p, unsigned n, int strict);
uint8_t *hl_eeprom(void);
void hl_fail_after(long n, unsigned long seed);

static uint8_t saved[4096];

static void prepare(void)
{
    static int ready;
    uint16_t len = HBT_DEFAULT_TABLE_LEN;

    if (ready)
        return;
    ready = 1;
    memset(hl_eeprom(), 0xFF, 4096);
    hl_power_on();
    store_save_start(0, hb_table, len, 1);
    store_save_step();
    if (store_save_left() || store_save_failed()
        || hl_power_on() != TABLE_OK || active.src != LINK_SRC_SLOT0)
        abort();
    memcpy(saved, hl_eeprom(), 4096);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    static uint8_t out[65536];
    static uint8_t table[HBT_CAPACITY];
    uint8_t flags = size ? data[0] : 0;
    size_t skip = 1;
    int src;

    prepare();
    hl_validate(data, (unsigned)size, 0);
    hl_validate(data, (unsigned)size, 1);
    if (flags & 1)
        memset(hl_eeprom(), 0xFF, 4096);
    else
        memcpy(hl_eeprom(), saved, 4096);
    if (hl_power_on() != TABLE_OK)
        abort();                /* the flash table is valid: cannot be */
    if ((flags & 2) && size > 1) {
        hl_fail_after(4L * data[1], size);
        skip = 2;
    }
    if (size > skip) {
        /* In two parts with a silence between: the gap timer runs too. */
        size_t half = (size - skip) / 2;
        hl_feed(data + skip, (unsigned)half);
        hl_tick(flags >> 4);
        hl_feed(data + skip + half, (unsigned)(size - skip - half));
    }
    hl_take_tx(out, sizeof out);
    /* After any stream and any power cut: a complete valid table. */
    if (hl_power_on() != TABLE_OK)
        abort();
    unsigned n = hl_active(table, sizeof table, &src);
    if (hl_validate(table, n, 0) != TABLE_OK)
        abort();
    return 0;
}
