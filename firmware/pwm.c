/* pwm.c: Timer1 set-up for three servo pulses and the per-frame interrupt. */
#include "pwm.h"

void pwm_init(uint16_t frame_ticks)
{
    /* The timer drives PB5-PB7 only where DDRB says output; set it before
     * the timer runs and never touch PORTB/DDRB again. */
    DDRB |= _BV(PB5) | _BV(PB6) | _BV(PB7);
    /* Mode 14 with the clock still stopped, non-inverting outputs (high
     * from BOTTOM to the compare match). In this mode OCR1x writes go to
     * the buffer, so the first pulses latch at the first TOP like all
     * later ones. */
    TCCR1A = _BV(COM1A1) | _BV(COM1B1) | _BV(COM1C1) | _BV(WGM11);
    TCCR1B = _BV(WGM13) | _BV(WGM12);
    ICR1 = frame_ticks - 1;
}

void pwm_run(void)
{
    /* Start at BOTTOM: the pins stay low until the first wrap, where the
     * buffers latch, the pins go high and frame 0 begins with its
     * interrupt. (simavr ignores a TCNT1 = TOP preset, so the start
     * cannot be shortened to one tick.) */
    TCNT1 = 0;
    /* TOV1 is the frame interrupt: ICF1 would be equivalent on hardware
     * but simavr 1.6 never raises it in mode 14. */
    TIFR = _BV(TOV1);
    TIMSK |= _BV(TOIE1);
    /* Timer3 (the foot switch debounce, running since footswitch_init)
     * restarts its count next to Timer1's start: its ticks then keep one
     * phase to the frame grid for every table and boot path, and the
     * touchdown deadline is the same cycle in every frame (README of the
     * table format). On silicon both count the one shared prescaler's
     * ticks anyway; simavr times each timer from its own start. */
    TCNT3 = 0;
    TCCR1B = _BV(WGM13) | _BV(WGM12) | _BV(CS11);
}
