/* poly.h: pulse polynomials by forward differencing, no multiply, no divide. */
#ifndef HB_POLY_H
#define HB_POLY_H

#include <stdint.h>
#include "table_layout.h"

/* One joint's evaluator. d[0] is the pulse in Q16 (with the rounding bias
 * folded in by the packer), d[1..6] the higher differences in
 * Q(16 + shift). */
struct poly {
    int32_t d[HBT_DIFFS];
    uint16_t seg;        /* table offset of the current segment */
    uint16_t segs_left;  /* segments after the current one */
    uint8_t left;        /* frames left in this segment, this one incl. */
    uint8_t shift;
};

/* Loads the first segment: the evaluator then holds local frame 0. */
void poly_start(struct poly *e, uint16_t seg_off, uint16_t seg_count);

/* Moves to the next frame (the caller keeps within the phase's frames). */
void poly_next(struct poly *e);

/* The pulse in ticks: the high word of d[0], so rounding costs nothing. */
static inline int16_t poly_pulse(const struct poly *e)
{
    return (int16_t)((uint32_t)e->d[0] >> 16);
}

#endif
