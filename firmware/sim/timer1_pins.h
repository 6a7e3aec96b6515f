/* timer1_pins.h: Timer1's OCR1x double buffer and OC1A/B/C pins in simavr. */
#ifndef TIMER1_PINS_H
#define TIMER1_PINS_H

/*
 * simavr 1.6 runs Timer1 mode 14 as a phase-correct kind and ignores OCR1x
 * writes once the timer runs. This model gives the pins the hardware's
 * behaviour back: the OCR1x writes go to a buffer, the buffer latches at
 * TOP (one tick before each frame start; AVR datasheets give TOP or BOTTOM
 * for fast PWM by part and revision, and any OCR1x write in that tick is
 * counted as late), and the latched values become simavr's compare times,
 * so its own compare match clears each pin. The
 * pin is set at BOTTOM and cleared at the match TCNT1 == OCR1x, so it is
 * high OCR1x + 1 ticks (ATmega128 datasheet, fast PWM mode). Each pin's
 * high time is then measured from its edges (IOPORT IRQs), in cycles.
 *
 * Used by harness.c (the proofs) and lockstep.c (hopbot sil).
 */
#include <stdint.h>

#include <sim_avr.h>
#include <sim_io.h>
#include <avr_timer.h>

#define T1P_PRESCALER 8
#define T1P_PINS 3
/* A rise this close to a frame start belongs to it; simavr puts pin
 * edges 0-2 cycles from the ideal. */
#define T1P_EDGE_SLACK 32

struct t1p;

/* What a wrapped register's write handler gets as its param. */
struct t1p_slot {
    struct t1p *t;
    int w;
};

/* The timer was started (TCCR1B got a clock); called once. */
typedef void (*t1p_start_fn)(struct t1p *t);
/* The buffers latched for frame k (at the TOP before it): the firmware
 * has not yet started frame k's work. */
typedef void (*t1p_frame_fn)(struct t1p *t, uint64_t k);
/* Pin j fell: it was high `cycles` cycles from the start of frame k. */
typedef void (*t1p_pulse_fn)(struct t1p *t, uint64_t k, int j,
                             uint64_t cycles);

struct t1p {
    avr_t *avr;
    avr_timer_t *timer;
    struct t1p_slot slot[4];       /* OCR1AL, OCR1BL, OCR1CL, TCCR1B */
    avr_io_write_t orig_w[4];
    void *orig_p[4];
    uint16_t buffer[T1P_PINS];     /* OCR1A/B/C as last written */
    uint16_t latched[T1P_PINS];    /* compare values of the current frame */
    int started;
    uint32_t restarts;             /* timer starts after the first */
    uint64_t start, frame0, period;
    uint32_t top;
    uint64_t frames;               /* frames latched so far */
    uint64_t rise[T1P_PINS];       /* cycle of the pin's rise, 0: low */
    uint64_t rise_frame[T1P_PINS];
    uint32_t stray_rises;          /* rises away from a frame start */
    uint32_t late_writes;          /* OCR1x writes between TOP and BOTTOM */
    uint32_t at_top;               /* latched values >= TOP */
    t1p_start_fn on_start;
    t1p_frame_fn on_frame;
    t1p_pulse_fn on_pulse;
    void *user;
};

/* Hooks t into avr (after avr_init, before the firmware runs); the
 * callbacks and user may be set before or after. 0, or -1 if the part
 * has no Timer1. */
int t1p_attach(struct t1p *t, avr_t *avr);

/* Cycles to ticks: the nearest tick, and how far the cycles were off it
 * (simavr's edges come 0-2 cycles from the ideal). */
static inline uint32_t t1p_ticks(uint64_t cycles, uint32_t *off)
{
    uint64_t ticks = (cycles + T1P_PRESCALER / 2) / T1P_PRESCALER;
    uint64_t ideal = ticks * T1P_PRESCALER;

    *off = (uint32_t)(cycles > ideal ? cycles - ideal : ideal - cycles);
    return (uint32_t)ticks;
}

#endif
