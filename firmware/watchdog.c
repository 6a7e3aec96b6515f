/* watchdog.c: early watchdog clear in .init3 and the running watchdog. */
#include "watchdog.h"

#include <avr/io.h>
#include <avr/wdt.h>

/* Not cleared by the C start-up: .init3 fills it before .bss is zeroed. */
static uint8_t reset_cause __attribute__((section(".noinit")));

void watchdog_boot(void) __attribute__((naked, used, section(".init3")));

/* The watchdog stays enabled across its own reset: turn it off before
 * the C start-up, which on a large table could outlast the timeout. */
void watchdog_boot(void)
{
    reset_cause = MCUCSR;
    MCUCSR = 0;
    wdt_disable();
}

uint8_t watchdog_caused_reset(void)
{
    return reset_cause & _BV(WDRF);
}

void watchdog_start(void)
{
    /* 0.11 s: several frames even at the slowest 30.5 Hz frame rate. */
    wdt_enable(WDTO_120MS);
}

void watchdog_feed(void)
{
    wdt_reset();
}
