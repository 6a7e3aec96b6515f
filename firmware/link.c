/* link.c: serial protocol commands: identify, upload, read, status, run. */
#include "link.h"

#include "active.h"
#include "control.h"
#include "counter.h"
#include "port.h"
#include "store.h"
#include "table.h"

struct frame_stats link_stats;
static struct frame_rx rx;

/* The upload in progress: its RAM buffer (NULL: none), announced length
 * and CRC, bytes so far. */
static uint8_t *up_buf;
static uint16_t up_len, up_crc, up_have;
static uint8_t last_refusal;     /* table_status of the last refused commit */

/* Duplicate suppression: a request with the sequence number, command and
 * frame CRC of the previous one is a retransmission (its reply was lost);
 * commands with side effects then get the same reply again instead of
 * running twice. */
#define CACHE_MAX 8
static uint8_t last_seq, last_cmd, have_last;
static uint16_t last_crc;
static uint8_t cache[CACHE_MAX], cache_len;
static uint16_t dups;

/* Silence, in frame periods, after which a partial frame is dropped. */
static uint8_t gap_ticks, idle_ticks;

void link_init(void)
{
    frame_init(&rx);
    up_buf = 0;
    have_last = 0;
    last_refusal = 0;
    dups = 0;
    link_stats.frames = link_stats.crc_errors = 0;
    link_stats.len_errors = link_stats.skipped = 0;
    link_stats.gaps = 0;
    /* 25 ms (50000 ticks) rounded up, plus one for the phase of the
     * first tick: run once at boot, not in the control path. */
    gap_ticks = (uint8_t)(50000UL / active_frame_ticks() + 2);
    idle_ticks = 0;
}

void link_tick(void)
{
    if (frame_partial(&rx) && ++idle_ticks >= gap_ticks) {
        frame_init(&rx);
        link_stats.gaps = counter_inc(link_stats.gaps);
        idle_ticks = 0;
    }
}

static uint16_t get16(const uint8_t *p)
{
    return p[0] | (uint16_t)p[1] << 8;
}

static void reply(const uint8_t *p, uint8_t n)
{
    frame_tx_begin(n, rx.seq, rx.cmd | LINK_REPLY);
    for (uint8_t i = 0; i < n; i++)
        frame_tx_byte(p[i]);
    frame_tx_end();
}

/* Replies of commands with side effects are short and cached. */
static void reply_cached(const uint8_t *p, uint8_t n)
{
    for (uint8_t i = 0; i < n && i < CACHE_MAX; i++)
        cache[i] = p[i];
    cache_len = n < CACHE_MAX ? n : CACHE_MAX;
    reply(cache, cache_len);
}

static void reply_status(uint8_t st)
{
    reply_cached(&st, 1);
}

static void put16(uint8_t *p, uint16_t v)
{
    p[0] = (uint8_t)v;
    p[1] = (uint8_t)(v >> 8);
}

static void put32(uint8_t *p, uint32_t v)
{
    put16(p, (uint16_t)v);
    put16(p + 2, (uint16_t)(v >> 16));
}

static void cmd_identify(void)
{
    uint8_t r[LINK_IDENTIFY_SIZE];

    r[0] = LINK_OK;
    r[LINK_IDENTIFY_PROTO_VERSION] = LINK_VERSION;
    put16(r + LINK_IDENTIFY_FORMAT_VERSION, HBT_VERSION);
    put32(r + LINK_IDENTIFY_FORMAT_HASH, HBT_FORMAT_HASH);
    put16(r + LINK_IDENTIFY_CAPACITY, STORE_CAPACITY);
    r[LINK_IDENTIFY_MAX_CHUNK] = LINK_MAX_CHUNK;
    put32(r + LINK_IDENTIFY_PROTO_HASH, LINK_PROTO_HASH);
    reply(r, sizeof r);
}

static void cmd_status(void)
{
    uint8_t r[LINK_STATUS_SIZE];

    r[0] = LINK_OK;
    r[LINK_STATUS_STATE] = control_state();
    r[LINK_STATUS_SOURCE] = active.src;
    put16(r + LINK_STATUS_TABLE_ID, active.id);
    put16(r + LINK_STATUS_TABLE_LEN, active.len);
    put16(r + LINK_STATUS_TABLE_CRC, active.crc);
    put16(r + LINK_STATUS_HOPS_LANDED, control_hops_landed());
    r[LINK_STATUS_FAULT] = control_fault();
    r[LINK_STATUS_LAST_REFUSAL] = last_refusal;
    put16(r + LINK_STATUS_FRAMES, link_stats.frames);
    put16(r + LINK_STATUS_CRC_ERRORS, link_stats.crc_errors);
    put16(r + LINK_STATUS_LEN_ERRORS, link_stats.len_errors);
    put16(r + LINK_STATUS_SKIPPED, link_stats.skipped);
    put16(r + LINK_STATUS_RX_ERRORS, link_rx_errors());
    put16(r + LINK_STATUS_DUPLICATES, dups);
    r[LINK_STATUS_UPLOADING] = up_buf ? 1 : 0;
    put16(r + LINK_STATUS_GAPS, link_stats.gaps);
    put16(r + LINK_STATUS_SAVE_LEFT, store_save_left());
    r[LINK_STATUS_SAVE_FAILED] = store_save_failed();
    reply(r, sizeof r);
}

static void cmd_begin(void)
{
    uint16_t len = get16(rx.buf);

    if (rx.len != 4) {
        reply_status(LINK_E_LENGTH);
        return;
    }
    if (len > STORE_CAPACITY || len < HBT_HEADER_SIZE + HBT_TRAILER_SIZE) {
        reply_status(LINK_E_TOO_BIG);
        return;
    }
    /* The save of the previous upload still reads the RAM copy. */
    if (store_save_left()) {
        reply_status(LINK_E_SAVING);
        return;
    }
    /* Safe point: stopped, the control loop reads no table bytes, so the
     * RAM copy can take the upload; the active table stays intact in its
     * slot (or flash) and is read from there meanwhile. */
    control_stop();
    up_buf = active_stage();
    up_len = len;
    up_crc = get16(rx.buf + 2);
    up_have = 0;
    reply_status(LINK_OK);
}

static void cmd_chunk(void)
{
    uint8_t r[3];
    uint16_t off = get16(rx.buf);
    uint8_t n = (uint8_t)(rx.len - 2);

    if (rx.len < 2 || n > LINK_MAX_CHUNK) {
        reply_status(LINK_E_LENGTH);
        return;
    }
    if (!up_buf) {
        reply_status(LINK_E_NO_UPLOAD);
        return;
    }
    if (off > up_have || n > up_len || off > up_len - n) {
        reply_status(LINK_E_OFFSET);
        return;
    }
    for (uint8_t i = 0; i < n; i++)
        up_buf[off + i] = rx.buf[2 + i];
    if (off + n > up_have)
        up_have = off + n;
    r[0] = LINK_OK;
    put16(r + 1, up_have);
    reply_cached(r, sizeof r);
}

static uint8_t up_reader(uint16_t off)
{
    return up_buf[off];
}

/* An upload that will not be committed: the table a reset boots (the one
 * that was active) is played again. */
static void abandon(void)
{
    up_buf = 0;
    active_boot();
    control_reload();
}

static void cmd_commit(void)
{
    uint8_t r[2];
    uint8_t st;

    if (rx.len != 2) {
        reply_status(LINK_E_LENGTH);
        return;
    }
    if (!up_buf) {
        reply_status(LINK_E_NO_UPLOAD);
        return;
    }
    if (up_have != up_len) {
        reply_status(LINK_E_INCOMPLETE);
        return;
    }
    /* The CRC the host announced, the one it commits and the table's own
     * CRC field must agree; table_validate then recomputes the CRC over
     * the received bytes. */
    if (get16(rx.buf) != up_crc || get16(up_buf + up_len - 2) != up_crc) {
        abandon();
        reply_status(LINK_E_CRC);
        return;
    }
    st = table_validate(up_reader, STORE_CAPACITY, TABLE_STRICT);
    if (st == TABLE_OK && get16(up_buf + HBT_HEADER_LENGTH) != up_len)
        st = TABLE_BAD_LENGTH;
    if (st != TABLE_OK) {
        abandon();
        last_refusal = st;
        r[0] = LINK_E_REFUSED;
        r[1] = st;
        reply_cached(r, 2);
        return;
    }
    /* Playable now, persisted in the background (active_save_step); the
     * robot holds the new table's hold posture until start. */
    up_buf = 0;
    active_from_stage(up_len, up_crc);
    control_reload();
    gap_ticks = (uint8_t)(50000UL / active_frame_ticks() + 2);
    reply_status(LINK_OK);
}

static void cmd_read(void)
{
    uint16_t off = get16(rx.buf);
    uint8_t n = rx.buf[2];

    if (rx.len != 3 || n > LINK_MAX_PAYLOAD - 1) {
        reply_status(LINK_E_LENGTH);
        return;
    }
    if (off > active.len || n > active.len - off) {
        reply_status(LINK_E_RANGE);
        return;
    }
    frame_tx_begin(n + 1, rx.seq, rx.cmd | LINK_REPLY);
    frame_tx_byte(LINK_OK);
    for (uint8_t i = 0; i < n; i++)
        frame_tx_byte(active_u8(off + i));
    frame_tx_end();
}

static void cmd_start(void)
{
    uint16_t hops = LINK_HOPS_TABLE;

    if (rx.len == 2)
        hops = get16(rx.buf);
    else if (rx.len != 0) {
        reply_status(LINK_E_LENGTH);
        return;
    }
    if (up_buf)
        abandon();
    reply_status(control_start(hops) ? LINK_OK : LINK_E_BUSY);
}

static void handle(void)
{
    uint8_t idem = rx.cmd == LINK_CMD_IDENTIFY || rx.cmd == LINK_CMD_STATUS
        || rx.cmd == LINK_CMD_READ;

    if (!idem && have_last && rx.seq == last_seq && rx.cmd == last_cmd
        && rx.crc == last_crc) {
        dups = counter_inc(dups);
        reply(cache, cache_len);
        return;
    }
    last_seq = rx.seq;
    last_cmd = rx.cmd;
    last_crc = rx.crc;
    have_last = 1;
    switch (rx.cmd) {
    case LINK_CMD_IDENTIFY:
        cmd_identify();
        break;
    case LINK_CMD_STATUS:
        cmd_status();
        break;
    case LINK_CMD_BEGIN:
        cmd_begin();
        break;
    case LINK_CMD_CHUNK:
        cmd_chunk();
        break;
    case LINK_CMD_COMMIT:
        cmd_commit();
        break;
    case LINK_CMD_READ:
        cmd_read();
        break;
    case LINK_CMD_START:
        cmd_start();
        break;
    case LINK_CMD_STOP:
        control_stop();
        reply_status(LINK_OK);
        break;
    default:
        reply_status(LINK_E_UNKNOWN);
        break;
    }
}

void link_poll(void)
{
    uint8_t b;

    while (port_rx(&b)) {
        uint8_t r;

        idle_ticks = 0;
        r = frame_feed(&rx, &link_stats, b);

        if (r == FRAME_OK) {
            handle();
        } else if (r != FRAME_NONE) {
            /* Tell the host at once instead of letting it time out: the
             * dropped frame's SEQ, or none (0) if it never came. */
            uint8_t crc = r == FRAME_BAD_CRC;

            frame_tx_begin(1, crc ? rx.seq : 0, LINK_CMD_NAK);
            frame_tx_byte(crc ? LINK_NAK_CRC : LINK_NAK_LENGTH);
            frame_tx_end();
        }
        /* Requests (or garbage) may keep coming for longer than the
         * watchdog waits: feed it and stage phases between frames. */
        if (r != FRAME_NONE)
            port_service();
    }
    active_save_step();
}
