/* counter.h: 16-bit event counters that saturate instead of wrapping. */
#ifndef HB_COUNTER_H
#define HB_COUNTER_H

#include <stdint.h>

/* A counter that wrapped would report 3 errors after 65539: stop at
 * 65535, which reads as "at least". */
static inline uint16_t counter_inc(uint16_t c)
{
    return c == UINT16_MAX ? c : (uint16_t)(c + 1);
}

#endif
