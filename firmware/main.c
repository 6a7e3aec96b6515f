/* main.c: boot (table choice, peripherals) and the sleeping main loop. */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/sleep.h>

#include <avr_mcu_section.h>

#include "active.h"
#include "control.h"
#include "footswitch.h"
#include "link.h"
#include "port.h"
#include "store.h"
#include "uart.h"
#include "watchdog.h"

/* Tells simavr the part and clock; lives outside flash (see Makefile). */
AVR_MCU(F_CPU, "atmega128");

static uint8_t running;

void port_service(void)
{
    if (!running)
        return;
    /* Feed only when a frame ran since the last feed: a stalled timer
     * or interrupt then ends in a watchdog reset and the fault hold. */
    if (ctl_frame_seen) {
        ctl_frame_seen = 0;
        watchdog_feed();
        link_tick();
    }
    control_stage();
}

/* Only wakes the main loop: the EEPROM finished a write of the background
 * save. Level-triggered while EEWE is clear, so it turns itself off. */
ISR(EE_READY_vect)
{
    EECR &= ~_BV(EERIE);
}

uint16_t link_rx_errors(void)
{
    return uart_errors();
}

int main(void)
{
    /* The newest valid EEPROM slot, else the built-in flash table. */
    if (active_boot() != TABLE_OK) {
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
    link_init();
    uart_init();
    watchdog_start();
    running = 1;
    set_sleep_mode(SLEEP_MODE_IDLE);
    sleep_enable();
    sei();
    for (;;) {
        port_service();
        link_poll();
        /* Sleep only if no byte arrived meanwhile: the receive interrupt
         * wakes the core, but one that came after the poll would wait.
         * While a table is saved, the EEPROM has a write in progress here
         * (link_poll starts one whenever it is ready): its ready
         * interrupt wakes the core for the next. */
        cli();
        if (!uart_pending()) {
            if (store_save_left())
                EECR |= _BV(EERIE);
            sei();              /* the next instruction runs before any */
            sleep_cpu();        /* interrupt: no wake-up is lost */
        }
        sei();
    }
}
