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

static uint16_t hdr_u16(uint8_t s, uint8_t i)
{
    return port_ee_read(base(s) + i) | (uint16_t)port_ee_read(base(s) + i + 1)
        << 8;
}

static uint16_t hdr_crc(const uint8_t *h)
{
    uint16_t c = 0;

    for (uint8_t i = 0; i < STORE_HDR_SIZE - 2; i++)
        c = _crc_xmodem_update(c, h[i]);
    return c;
}

uint8_t store_header(uint8_t s, struct slot_info *info)
{
    uint8_t h[STORE_HDR_SIZE];

    for (uint8_t i = 0; i < STORE_HDR_SIZE; i++)
        h[i] = port_ee_read(base(s) + i);
    if (hdr_crc(h) != (uint16_t)(h[6] | h[7] << 8))
        return TABLE_BAD_SLOT;
    info->seq = hdr_u16(s, 0);
    info->len = hdr_u16(s, 2);
    info->crc = hdr_u16(s, 4);
    return TABLE_OK;
}

uint8_t store_check(uint8_t s, struct slot_info *info)
{
    if (store_header(s, info))
        return TABLE_BAD_SLOT;
    rd_slot = s;
    /* The table's own CRC field must be the one the header names. */
    if (info->len < HBT_HEADER_SIZE + HBT_TRAILER_SIZE
        || info->len > STORE_CAPACITY
        || (uint16_t)(reader(info->len - 2) | reader(info->len - 1) << 8)
            != info->crc)
        return TABLE_BAD_SLOT;
    return table_validate(reader, STORE_CAPACITY, TABLE_STRICT, 0);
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

void store_begin(uint8_t s)
{
    /* 0xFF x 6 has header CRC 0x97DF, not 0xFFFF: erased = invalid. */
    for (uint8_t i = 0; i < STORE_HDR_SIZE; i++)
        port_ee_write(base(s) + i, 0xFF);
}

void store_write(uint8_t s, uint16_t off, const uint8_t *p, uint8_t n)
{
    for (uint8_t i = 0; i < n; i++)
        port_ee_write(base(s) + STORE_HDR_SIZE + off + i, p[i]);
}

uint16_t store_crc_update(uint8_t s, uint16_t off, uint8_t n, uint16_t crc)
{
    for (uint8_t i = 0; i < n; i++)
        crc = _crc_xmodem_update(crc, store_read(s, off + i));
    return crc;
}

void store_copy(uint8_t s, uint8_t *dst, uint16_t len)
{
    port_ee_read_block(dst, base(s) + STORE_HDR_SIZE, len);
}

uint8_t store_commit(uint8_t s, uint16_t len, uint16_t seq, uint8_t known,
                     uint16_t crc)
{
    uint8_t h[STORE_HDR_SIZE];
    uint8_t st;
    uint16_t c;

    rd_slot = s;
    st = table_validate(reader, STORE_CAPACITY,
                        TABLE_STRICT | (known ? TABLE_CRC_DONE : 0), crc);
    if (st != TABLE_OK)
        return st;
    if (reader(HBT_HEADER_LENGTH) != (uint8_t)len
        || reader(HBT_HEADER_LENGTH + 1) != (uint8_t)(len >> 8))
        return TABLE_BAD_LENGTH;
    c = reader(len - 2) | (uint16_t)reader(len - 1) << 8;
    h[0] = (uint8_t)seq;
    h[1] = (uint8_t)(seq >> 8);
    h[2] = (uint8_t)len;
    h[3] = (uint8_t)(len >> 8);
    h[4] = (uint8_t)c;
    h[5] = (uint8_t)(c >> 8);
    c = hdr_crc(h);
    h[6] = (uint8_t)c;
    h[7] = (uint8_t)(c >> 8);
    /* The header CRC bytes go last: until both are written the slot
     * stays invalid (the table under it is already complete). */
    for (uint8_t i = 0; i < STORE_HDR_SIZE; i++)
        port_ee_write(base(s) + i, h[i]);
    return TABLE_OK;
}
