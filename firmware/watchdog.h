/* watchdog.h: watchdog off at boot, on while running, fed by the main loop. */
#ifndef HB_WATCHDOG_H
#define HB_WATCHDOG_H

#include <stdint.h>

/* Nonzero when the last reset came from the watchdog. */
uint8_t watchdog_caused_reset(void);

void watchdog_start(void);
void watchdog_feed(void);

#endif
