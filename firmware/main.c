/* main.c: boot (table check, peripherals) and the sleeping main loop. */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/sleep.h>

#include <avr_mcu_section.h>

#include "control.h"
#include "footswitch.h"
#include "table.h"
#include "watchdog.h"

/* Tells simavr the part and clock; lives outside flash (see Makefile). */
AVR_MCU(F_CPU, "atmega128");

int main(void)
{
    if (table_check() != TABLE_OK) {
        /* No valid table: leave every servo output off (pins low, servos
         * limp) rather than drive postures we cannot trust. */
        cli();
        set_sleep_mode(SLEEP_MODE_PWR_DOWN);
        sleep_enable();
        for (;;)
            sleep_cpu();
    }
    footswitch_init(tbl_u16(HBT_HEADER_DEBOUNCE_TICKS));
    control_init(watchdog_caused_reset());
    watchdog_start();
    set_sleep_mode(SLEEP_MODE_IDLE);
    sleep_enable();
    sei();
    for (;;) {
        /* Feed only when a frame ran since the last feed: a stalled timer
         * or interrupt then ends in a watchdog reset and the fault hold. */
        if (ctl_frame_seen) {
            ctl_frame_seen = 0;
            watchdog_feed();
        }
        control_stage();
        sleep_cpu();
    }
}
