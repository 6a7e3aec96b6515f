/* footswitch.c: foot switch edges on INT4, debounce by a Timer3 one-shot. */
#include "footswitch.h"

#include <avr/interrupt.h>
#include <avr/io.h>

#include "control.h"

#define FSW_CLOSED() (!(PINE & _BV(PE4)))

uint8_t fsw_down;
static uint16_t debounce;

void footswitch_init(uint16_t debounce_ticks)
{
    debounce = debounce_ticks;
    DDRE &= ~_BV(PE4);
    PORTE |= _BV(PE4);
    TCCR3A = 0;
    TCCR3B = _BV(CS31);
    /* A switch already closed at boot counts as down: the robot stands. */
    __asm__ __volatile__("nop\n\tnop");   /* let the pull-up settle */
    fsw_down = FSW_CLOSED();
    /* INT7:4 support "any change" (INT3:0 on the ATmega128 do not). */
    EICRB = (EICRB & ~(_BV(ISC41) | _BV(ISC40))) | _BV(ISC40);
    EIFR = _BV(INTF4);
    EIMSK |= _BV(INT4);
}

void footswitch_set_debounce(uint16_t debounce_ticks)
{
    debounce = debounce_ticks;
}

ISR(INT4_vect)
{
    if (FSW_CLOSED()) {
        /* (Re)start the debounce: every bounce pushes the instant out. */
        OCR3A = TCNT3 + debounce;
        ETIFR = _BV(OCF3A);
        ETIMSK |= _BV(OCIE3A);
    } else {
        ETIMSK &= ~_BV(OCIE3A);
        fsw_down = 0;
    }
}

ISR(TIMER3_COMPA_vect)
{
    ETIMSK &= ~_BV(OCIE3A);
    if (FSW_CLOSED()) {
        fsw_down = 1;
        control_touchdown();
    }
}
