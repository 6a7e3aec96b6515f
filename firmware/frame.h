/* frame.h: link framing: byte-wise receive parser and frame transmitter. */
#ifndef HB_FRAME_H
#define HB_FRAME_H

#include <stdint.h>
#include "link_proto.h"

/* Receive state. A frame is SOF LEN SEQ CMD PAYLOAD[LEN] CRC16 (little
 * endian, CRC-16/XMODEM over SOF..PAYLOAD); see docs/protocol.md. */
struct frame_rx {
    uint8_t state;
    uint8_t len, seq, cmd, pos;
    uint16_t crc;
    uint8_t crc_lo;
    uint8_t buf[LINK_MAX_PAYLOAD];
};

/* Link statistics, reported by the status command. */
struct frame_stats {
    uint16_t frames;        /* frames with a good CRC */
    uint16_t crc_errors;
    uint16_t len_errors;    /* LEN above LINK_MAX_PAYLOAD */
    uint16_t skipped;       /* bytes outside any frame (garbage, resync) */
    uint16_t gaps;          /* frames abandoned after a silence mid-frame */
};

enum { FRAME_NONE, FRAME_OK, FRAME_BAD_CRC, FRAME_BAD_LENGTH };

void frame_init(struct frame_rx *r);

/* Feeds one byte. Returns FRAME_OK when a whole frame with a good CRC has
 * arrived (fields in r), FRAME_BAD_CRC when one was dropped for its CRC
 * (r->seq is its SEQ as received), FRAME_BAD_LENGTH when a LEN above
 * LINK_MAX_PAYLOAD dropped it before its SEQ came, FRAME_NONE otherwise.
 * Counters saturate at 65535. Any byte stream is accepted: after a bad
 * frame the parser hunts for the next SOF. */
uint8_t frame_feed(struct frame_rx *r, struct frame_stats *st, uint8_t b);

/* Nonzero while a frame is partly received. */
static inline uint8_t frame_partial(const struct frame_rx *r)
{
    return r->state != 0;
}

/* Sends a frame piecewise: begin, len payload bytes, end. */
void frame_tx_begin(uint8_t len, uint8_t seq, uint8_t cmd);
void frame_tx_byte(uint8_t b);
void frame_tx_end(void);

#endif
