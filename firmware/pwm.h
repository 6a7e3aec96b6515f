/* pwm.h: Timer1 fast PWM (mode 14) on OC1A/B/C = ankle, knee, hip. */
#ifndef HB_PWM_H
#define HB_PWM_H

#include <stdint.h>
#include <avr/io.h>

/* Starts Timer1: TOP = ICR1 = frame_ticks - 1, 0.5 us ticks. Frame 0
 * begins one frame period later (at the first wrap) with the given
 * pulses; TIMER1_OVF_vect then runs at the start of every frame. */
void pwm_start(uint16_t frame_ticks, uint16_t ankle, uint16_t knee,
               uint16_t hip);

/* Pulse widths in ticks. In PWM modes OCR1x is double-buffered: the
 * values take effect at the next frame start, never mid-pulse. */
static inline void pwm_write(uint16_t ankle, uint16_t knee, uint16_t hip)
{
    OCR1A = ankle;
    OCR1B = knee;
    OCR1C = hip;
}

#endif
