/* table.c: validation of a trajectory table (CRC and rules), any store. */
#include "table.h"

#include "port.h"

uint8_t table_error;

/* The table being checked, read through the caller's reader (flash,
 * EEPROM slot or the fuzzer's buffer). */
static table_reader rd;

static uint8_t chk_u8(uint16_t off)
{
    return rd(off);
}

static uint16_t chk_u16(uint16_t off)
{
    return rd(off) | (uint16_t)rd(off + 1) << 8;
}

static uint32_t chk_u32(uint16_t off)
{
    return chk_u16(off) | (uint32_t)chk_u16(off + 2) << 16;
}

static uint8_t check_header(uint16_t len)
{
    uint16_t frame = chk_u16(HBT_HEADER_FRAME_TICKS);
    uint16_t db = chk_u16(HBT_HEADER_DEBOUNCE_TICKS);
    uint8_t n = chk_u8(HBT_HEADER_N_PHASES);

    if (chk_u32(HBT_HEADER_TIMER_HZ) != F_CPU / HBT_PRESCALER)
        return TABLE_BAD_TIMER;
    if (frame < HBT_MIN_FRAME_TICKS || db == 0 || db > HBT_MAX_DEBOUNCE_TICKS)
        return TABLE_BAD_HEADER;
    if (n == 0 || n > HBT_MAX_PHASES || chk_u8(HBT_HEADER_START_PHASE) >= n)
        return TABLE_BAD_HEADER;
    if (tbl_phase(n) > len - HBT_TRAILER_SIZE)
        return TABLE_BAD_LENGTH;
    return TABLE_OK;
}

static uint8_t check_joints(uint8_t strict)
{
    uint16_t frame = chk_u16(HBT_HEADER_FRAME_TICKS);

    for (uint8_t j = 0; j < HBT_JOINTS; j++) {
        uint16_t o = tbl_joint(j);
        uint16_t lo = chk_u16(o + HBT_JOINT_MIN_TICK);
        uint16_t hi = chk_u16(o + HBT_JOINT_MAX_TICK);
        uint16_t stand = chk_u16(o + HBT_JOINT_STAND_TICK);
        uint16_t hold = chk_u16(o + HBT_JOINT_HOLD_TICK);
        int8_t dir = (int8_t)chk_u8(o + HBT_JOINT_DIRECTION);

        /* The pin is high OCR1x + 1 ticks, so no pulse is shorter than
         * one tick; one as long as the frame would keep the pin high for
         * ever on hardware (and low in simavr): keep low time. */
        if (lo == 0 || lo > hi || hi >= frame - 1)
            return TABLE_BAD_JOINT;
        if (stand < lo || stand > hi || hold < lo || hold > hi)
            return TABLE_BAD_JOINT;
        if (dir != 1 && dir != -1)
            return TABLE_BAD_JOINT;
        /* Uploaded tables must keep the servos in their hardware range. */
        if (strict && (lo < HBT_SERVO_MIN_TICK || hi > HBT_SERVO_MAX_TICK))
            return TABLE_BAD_PULSE;
    }
    return TABLE_OK;
}

/* Every joint's segments must lie inside the table and cover exactly the
 * phase's frames, so the control loop never runs off a segment list. */
static uint8_t check_segments(uint16_t o, uint16_t frames, uint16_t len)
{
    uint16_t first = tbl_phase(chk_u8(HBT_HEADER_N_PHASES));
    uint16_t end = len - HBT_TRAILER_SIZE;

    for (uint8_t j = 0; j < HBT_JOINTS; j++) {
        uint16_t s = chk_u16(o + HBT_PHASE_SEG_OFFSET + 2 * j);
        uint16_t count = chk_u16(o + HBT_PHASE_SEG_COUNT + 2 * j);
        uint16_t covered = 0;

        if (count == 0 || s < first || s > end)
            return TABLE_BAD_SEGMENT;
        if (count > (end - s) / HBT_SEGMENT_SIZE)
            return TABLE_BAD_SEGMENT;
        for (uint16_t i = 0; i < count; i++, s += HBT_SEGMENT_SIZE) {
            uint8_t n = chk_u8(s + HBT_SEGMENT_FRAMES);

            if (n == 0 || chk_u8(s + HBT_SEGMENT_SHIFT) > HBT_MAX_SHIFT)
                return TABLE_BAD_SEGMENT;
            if ((uint16_t)(covered + n) < covered)
                return TABLE_BAD_SEGMENT;
            covered += n;
        }
        if (covered != frames)
            return TABLE_BAD_SEGMENT;
    }
    return TABLE_OK;
}

static uint8_t check_phases(uint16_t len)
{
    uint8_t n = chk_u8(HBT_HEADER_N_PHASES);

    for (uint8_t p = 0; p < n; p++) {
        uint16_t o = tbl_phase(p);
        uint8_t kind = chk_u8(o + HBT_PHASE_KIND);
        uint8_t rule = chk_u8(o + HBT_PHASE_END_RULE);
        uint16_t frames = chk_u16(o + HBT_PHASE_FRAMES);
        uint8_t st;

        if (kind < HBT_KIND_LAUNCH || kind > HBT_KIND_STANCE)
            return TABLE_BAD_PHASE;
        if (rule != HBT_END_TIME && rule != HBT_END_TOUCHDOWN)
            return TABLE_BAD_PHASE;
        if (chk_u8(o + HBT_PHASE_NEXT) >= n || frames == 0)
            return TABLE_BAD_PHASE;
        if (chk_u16(o + HBT_PHASE_BLANK_FRAMES) > frames)
            return TABLE_BAD_PHASE;
        /* The end of a run plays at most the phase's own frames. */
        if (chk_u16(o + HBT_PHASE_STOP_FRAMES) > frames)
            return TABLE_BAD_PHASE;
        st = check_segments(o, frames, len);
        if (st != TABLE_OK)
            return st;
    }
    return TABLE_OK;
}

uint8_t table_validate(table_reader reader, uint16_t capacity,
                       uint8_t flags)
{
    uint16_t len;
    uint16_t crc = 0;
    uint8_t st;

    rd = reader;
    len = chk_u16(HBT_HEADER_LENGTH);

    if (chk_u32(HBT_HEADER_MAGIC) != HBT_MAGIC)
        return table_error = TABLE_BAD_MAGIC;
    if (chk_u16(HBT_HEADER_VERSION) != HBT_VERSION)
        return table_error = TABLE_BAD_VERSION;
    if (len < HBT_HEADER_SIZE + HBT_TRAILER_SIZE || len > capacity)
        return table_error = TABLE_BAD_LENGTH;
    for (uint16_t i = 0; i < len - HBT_TRAILER_SIZE; i++) {
        crc = _crc_xmodem_update(crc, chk_u8(i));
        if ((i & 63) == 63)
            port_service();
    }
    if (crc != chk_u16(len - HBT_TRAILER_SIZE + HBT_TRAILER_CRC))
        return table_error = TABLE_BAD_CRC;
    st = check_header(len);
    if (st == TABLE_OK)
        st = check_joints(flags & TABLE_STRICT);
    if (st == TABLE_OK)
        st = check_phases(len);
    return table_error = st;
}
