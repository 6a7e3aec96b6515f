/* pwm.h: Timer1 fast PWM (mode 14) on OC1A/B/C = ankle, knee, hip. */
#ifndef HB_PWM_H
#define HB_PWM_H

#include <stdint.h>
#include <avr/io.h>

/* Sets Timer1 up, clock stopped: TOP = ICR1 = frame_ticks - 1, 0.5 us
 * ticks, the pins as outputs. Frame 0's pulses are written next. */
void pwm_init(uint16_t frame_ticks);

/* Starts the clock. Frame 0 begins one frame period later (at the first
 * wrap) with the pulses written since pwm_init; TIMER1_OVF_vect then runs
 * at the start of every frame. */
void pwm_run(void);

/* Pulse widths in ticks (>= 1). In fast PWM the pin is set at BOTTOM
 * and cleared by the compare match at TCNT1 == OCR1x, so it stays high
 * OCR1x + 1 ticks: write one less than the width. OCR1x is
 * double-buffered in PWM modes: the values take effect at the next frame
 * start, never mid-pulse. */
static inline void pwm_write(uint16_t ankle, uint16_t knee, uint16_t hip)
{
    OCR1A = ankle - 1;
    OCR1B = knee - 1;
    OCR1C = hip - 1;
}

#endif
