/* footswitch.h: debounced foot switch on INT4 (PE4), closed = foot down. */
#ifndef HB_FOOTSWITCH_H
#define HB_FOOTSWITCH_H

#include <stdint.h>

/* 1 once the switch has stayed closed for the debounce time, 0 from the
 * moment it opens. Written and read by interrupts only. */
extern uint8_t fsw_down;

/* Pull-up on PE4 (switch to ground), INT4 on any change, Timer3 free
 * running at 0.5 us as the debounce clock. */
void footswitch_init(uint16_t debounce_ticks);

/* A new table's debounce time (interrupts off). */
void footswitch_set_debounce(uint16_t debounce_ticks);

#endif
