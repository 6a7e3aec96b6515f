/* poly.c: segment loading and the forward-difference step of a joint. */
#include "poly.h"

#include "active.h"

/* Flash reads with LPM post-increment: one pass over a segment record
 * instead of recomputing an address for every field. */
static inline uint8_t lpm_u8_inc(const uint8_t **p)
{
    uint8_t v;

    __asm__ __volatile__("lpm %0, Z+" : "=r"(v), "+z"(*p));
    return v;
}

static inline uint32_t lpm_u32_inc(const uint8_t **p)
{
    uint32_t v;

    __asm__ __volatile__("lpm %A0, Z+\n\t"
                         "lpm %B0, Z+\n\t"
                         "lpm %C0, Z+\n\t"
                         "lpm %D0, Z+"
                         : "=r"(v), "+z"(*p));
    return v;
}

/* The record is read in layout order; these fail to compile if
 * layout.toml ever reorders it. */
typedef char seg_frames_first[HBT_SEGMENT_FRAMES == 0 ? 1 : -1];
typedef char seg_shift_second[HBT_SEGMENT_SHIFT == 1 ? 1 : -1];
typedef char seg_d_third[HBT_SEGMENT_D == 2 ? 1 : -1];
typedef char seven_diffs[HBT_DIFFS == 7 ? 1 : -1];

static __attribute__((noinline)) void load_ram(struct poly *e)
{
    const uint8_t *p = tbl_ram + e->seg;
    const uint32_t *s = (const uint32_t *)(p + HBT_SEGMENT_D);
    uint32_t *d = (uint32_t *)e->d;

    e->left = p[HBT_SEGMENT_FRAMES];
    e->shift = p[HBT_SEGMENT_SHIFT];
    for (uint8_t i = 0; i < HBT_DIFFS; i++)
        d[i] = s[i];
}

static void load(struct poly *e)
{
    const uint8_t *p = hb_table + e->seg;
    uint32_t *d = (uint32_t *)e->d;

    if (tbl_in_ram) {
        load_ram(e);
        return;
    }

    e->left = lpm_u8_inc(&p);
    e->shift = lpm_u8_inc(&p);
    d[0] = lpm_u32_inc(&p);
    d[1] = lpm_u32_inc(&p);
    d[2] = lpm_u32_inc(&p);
    d[3] = lpm_u32_inc(&p);
    d[4] = lpm_u32_inc(&p);
    d[5] = lpm_u32_inc(&p);
    d[6] = lpm_u32_inc(&p);
}

void poly_start(struct poly *e, uint16_t seg_off, uint16_t seg_count)
{
    e->seg = seg_off;
    e->segs_left = seg_count - 1;
    load(e);
}

/* D1 scaled down to D0's Q16. Splitting the shift by bits lets the
 * compiler use byte moves and short fixed shifts instead of a loop of up
 * to 15 single-bit shifts of a 32-bit value. */
static int32_t scaled(int32_t v, uint8_t s)
{
    if (s & 8)
        v >>= 8;
    if (s & 4)
        v >>= 4;
    if (s & 2)
        v >>= 2;
    if (s & 1)
        v >>= 1;
    return v;
}

void poly_next(struct poly *e)
{
    uint32_t *d = (uint32_t *)e->d;

    if (--e->left == 0) {
        /* A new segment restarts from exact differences; running past the
         * last one only happens if the caller ignores the phase length. */
        if (e->segs_left == 0) {
            e->left = 1;
            return;
        }
        e->segs_left--;
        e->seg += HBT_SEGMENT_SIZE;
        load(e);
        return;
    }
    /* Unsigned adds: wrap-around is defined, and the packer proves no
     * value leaves int32 within a phase. Each D[k] gains the old D[k+1];
     * carrying that old value in registers reads every word once. */
    uint32_t lower = d[1], upper;

    d[0] += (uint32_t)scaled((int32_t)lower, e->shift);
    upper = d[2];
    d[1] = lower + upper;
    lower = d[3];
    d[2] = upper + lower;
    upper = d[4];
    d[3] = lower + upper;
    lower = d[5];
    d[4] = upper + lower;
    d[5] = lower + d[6];
}
