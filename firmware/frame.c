/* frame.c: link framing: byte-wise receive parser and frame transmitter. */
#include "frame.h"

#include "counter.h"
#include "port.h"

enum { S_HUNT, S_LEN, S_SEQ, S_CMD, S_DATA, S_CRC_LO, S_CRC_HI };

void frame_init(struct frame_rx *r)
{
    r->state = S_HUNT;
}

uint8_t frame_feed(struct frame_rx *r, struct frame_stats *st, uint8_t b)
{
    switch (r->state) {
    case S_HUNT:
        if (b == LINK_SOF)
            r->state = S_LEN;
        else
            st->skipped = counter_inc(st->skipped);
        return FRAME_NONE;
    case S_LEN:
        if (b > LINK_MAX_PAYLOAD) {
            /* Not a frame start after all: hunt again from here. */
            st->len_errors = counter_inc(st->len_errors);
            r->state = b == LINK_SOF ? S_LEN : S_HUNT;
            return FRAME_BAD_LENGTH;
        }
        r->len = b;
        /* The CRC covers SOF too: a run of zero bytes after a stray SOF
         * would otherwise be a valid empty frame (CRC of zeros is 0). */
        r->crc = _crc_xmodem_update(_crc_xmodem_update(0, LINK_SOF), b);
        r->state = S_SEQ;
        return FRAME_NONE;
    case S_SEQ:
        r->seq = b;
        r->crc = _crc_xmodem_update(r->crc, b);
        r->state = S_CMD;
        return FRAME_NONE;
    case S_CMD:
        r->cmd = b;
        r->crc = _crc_xmodem_update(r->crc, b);
        r->pos = 0;
        r->state = r->len ? S_DATA : S_CRC_LO;
        return FRAME_NONE;
    case S_DATA:
        r->buf[r->pos++] = b;
        r->crc = _crc_xmodem_update(r->crc, b);
        if (r->pos == r->len)
            r->state = S_CRC_LO;
        return FRAME_NONE;
    case S_CRC_LO:
        r->crc_lo = b;
        r->state = S_CRC_HI;
        return FRAME_NONE;
    default:
        r->state = S_HUNT;
        if ((uint16_t)(b << 8 | r->crc_lo) != r->crc) {
            st->crc_errors = counter_inc(st->crc_errors);
            return FRAME_BAD_CRC;
        }
        st->frames = counter_inc(st->frames);
        return FRAME_OK;
    }
}

static uint16_t tx_crc;

static void put(uint8_t b)
{
    tx_crc = _crc_xmodem_update(tx_crc, b);
    port_tx(b);
}

void frame_tx_begin(uint8_t len, uint8_t seq, uint8_t cmd)
{
    tx_crc = 0;
    put(LINK_SOF);
    put(len);
    put(seq);
    put(cmd);
}

void frame_tx_byte(uint8_t b)
{
    put(b);
}

void frame_tx_end(void)
{
    uint16_t c = tx_crc;

    port_tx((uint8_t)c);
    port_tx((uint8_t)(c >> 8));
}
