/* store.c: two EEPROM table slots with sequence numbers and CRCs. */
#include "store.h"

#include "port.h"
#include "table.h"

static uint16_t base(uint8_t s)
{
    return s ? STORE_SLOT_SIZE : 0;
}

uint8_t store_read(uint8_t s, uint16_t off)
{
    return port_ee_read(base(s) + STORE_HDR_SIZE + off);
}

static uint8_t rd_slot;

static uint8_t reader(uint16_t off)
{
    return store_read(rd_slot, off);
}

static uint16_t hdr_crc(const uint8_t *h)
{
    uint16_t c = 0;

    for (uint8_t i = 0; i < STORE_HDR_SIZE - 2; i++)
        c = _crc_xmodem_update(c, h[i]);
    return c;
}

static uint8_t header(uint8_t s, struct slot_info *info)
{
    uint8_t h[STORE_HDR_SIZE];

    for (uint8_t i = 0; i < STORE_HDR_SIZE; i++)
        h[i] = port_ee_read(base(s) + i);
    if (hdr_crc(h) != (uint16_t)(h[6] | h[7] << 8))
        return TABLE_BAD_SLOT;
    info->seq = h[0] | (uint16_t)h[1] << 8;
    info->len = h[2] | (uint16_t)h[3] << 8;
    info->crc = h[4] | (uint16_t)h[5] << 8;
    return TABLE_OK;
}

uint8_t store_check(uint8_t s, struct slot_info *info)
{
    if (header(s, info))
        return TABLE_BAD_SLOT;
    rd_slot = s;
    /* The table's own CRC field must be the one the header names. */
    if (info->len < HBT_HEADER_SIZE + HBT_TRAILER_SIZE
        || info->len > STORE_CAPACITY
        || (uint16_t)(reader(info->len - 2) | reader(info->len - 1) << 8)
            != info->crc)
        return TABLE_BAD_SLOT;
    return table_validate(reader, STORE_CAPACITY, TABLE_STRICT);
}

uint8_t store_newest(struct slot_info *info)
{
    struct slot_info a, b;
    uint8_t va = store_check(0, &a) == TABLE_OK;
    uint8_t vb = store_check(1, &b) == TABLE_OK;

    /* Serial-number order: the later of two sequence numbers wins. */
    if (va && (!vb || (int16_t)(a.seq - b.seq) > 0)) {
        *info = a;
        return 0;
    }
    if (vb) {
        *info = b;
        return 1;
    }
    return STORE_NONE;
}

void store_copy(uint8_t s, uint8_t *dst, uint16_t len)
{
    port_ee_read_block(dst, base(s) + STORE_HDR_SIZE, len);
}

/* The running save: write number pos of [header erase (8), table (len),
 * header (8)]; `pending` is the address written last, not yet checked. */
static struct {
    const uint8_t *src;
    uint16_t len, pos, end, at;
    uint8_t slot, pending, failed;
    uint8_t hdr[STORE_HDR_SIZE];
} sv;

void store_init(void)
{
    sv.pos = sv.end = 0;
    sv.pending = 0;
    sv.failed = 0;
}

void store_save_start(uint8_t s, const uint8_t *src, uint16_t len,
                      uint16_t seq)
{
    uint16_t c = src[len - 2] | (uint16_t)src[len - 1] << 8;

    sv.src = src;
    sv.len = len;
    sv.slot = s;
    sv.hdr[0] = (uint8_t)seq;
    sv.hdr[1] = (uint8_t)(seq >> 8);
    sv.hdr[2] = (uint8_t)len;
    sv.hdr[3] = (uint8_t)(len >> 8);
    sv.hdr[4] = (uint8_t)c;
    sv.hdr[5] = (uint8_t)(c >> 8);
    c = hdr_crc(sv.hdr);
    sv.hdr[6] = (uint8_t)c;
    sv.hdr[7] = (uint8_t)(c >> 8);
    sv.pos = 0;
    sv.end = len + 2 * STORE_HDR_SIZE;
    sv.pending = 0;
    sv.failed = 0;
}

/* Address and value of write number i. 0xFF x 6 has header CRC 0x97DF,
 * not 0xFFFF: an erased header is invalid. The header CRC bytes go last:
 * until both are written the slot stays invalid. */
static uint16_t save_addr(uint16_t i, uint8_t *v)
{
    uint16_t b = base(sv.slot);

    if (i < STORE_HDR_SIZE) {
        *v = 0xFF;
        return b + i;
    }
    i -= STORE_HDR_SIZE;
    if (i < sv.len) {
        *v = sv.src[i];
        return b + STORE_HDR_SIZE + i;
    }
    i -= sv.len;
    *v = sv.hdr[i];
    return b + i;
}

void store_save_step(void)
{
    uint8_t v;

    while (store_save_left() && port_ee_ready()) {
        if (sv.pending) {
            /* The previous write has finished: check it. */
            sv.pending = 0;
            save_addr(sv.pos - 1, &v);
            if (port_ee_read(sv.at) != v) {
                sv.failed = 1;
                sv.pos = sv.end;
                return;
            }
            continue;
        }
        sv.at = save_addr(sv.pos++, &v);
        if (port_ee_read(sv.at) != v) {
            port_ee_write_start(sv.at, v);
            sv.pending = 1;
        }
    }
}

uint16_t store_save_left(void)
{
    /* The last write counts until it has been read back. */
    return sv.end - sv.pos + sv.pending;
}

uint8_t store_save_failed(void)
{
    return sv.failed;
}
