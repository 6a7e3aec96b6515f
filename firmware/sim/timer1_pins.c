/* timer1_pins.c: Timer1's OCR1x double buffer and OC1A/B/C pins in simavr. */
#include "timer1_pins.h"

#include <string.h>

#include <sim_cycle_timers.h>
#include <avr_ioport.h>

#include "simutil.h"

enum { W_OCR1A, W_OCR1B, W_OCR1C, W_TCCR1B };

static const avr_io_addr_t ocr_low[T1P_PINS] = {
    A_OCR1AL, A_OCR1BL, A_OCR1CL
};
static const avr_io_addr_t ocr_high[T1P_PINS] = {
    A_OCR1AH, A_OCR1BH, A_OCR1CH
};

static void pass(struct t1p *t, int w, avr_t *avr, avr_io_addr_t addr,
                 uint8_t v)
{
    if (t->orig_w[w])
        t->orig_w[w](avr, addr, v, t->orig_p[w]);
    else
        avr->data[addr] = v;
}

static avr_cycle_count_t latch(avr_t *avr, avr_cycle_count_t when, void *p)
{
    struct t1p *t = p;

    (void)avr;
    for (int j = 0; j < T1P_PINS; j++) {
        t->latched[j] = t->buffer[j];
        /* simavr reads these at the next overflow (BOTTOM): the pin goes
         * high there and its compare timer fires OCR1x + 1 ticks later. */
        if (t->latched[j] < t->top) {
            t->timer->comp[j].comp_cycles =
                (uint64_t)T1P_PRESCALER * (t->latched[j] + 1u);
        } else {
            t->at_top++;
        }
    }
    if (t->on_frame)
        t->on_frame(t, t->frames);
    t->frames++;
    return when + t->period;
}

static void w_ocr(avr_t *avr, avr_io_addr_t addr, uint8_t v, void *param)
{
    struct t1p_slot *s = param;
    struct t1p *t = s->t;

    /* A 16-bit write lands here with the low byte, the high byte (through
     * TEMP) already stored. */
    t->buffer[s->w] = (uint16_t)(avr->data[ocr_high[s->w]] << 8 | v);
    if (t->started && avr->cycle + T1P_PRESCALER >= t->frame0
        && (avr->cycle + T1P_PRESCALER - t->frame0) % t->period
            < T1P_PRESCALER)
        t->late_writes++;       /* after this frame's latch: which frame? */
    pass(t, s->w, avr, addr, v);
}

static void w_tccr1b(avr_t *avr, avr_io_addr_t addr, uint8_t v, void *param)
{
    struct t1p *t = ((struct t1p_slot *)param)->t;

    pass(t, W_TCCR1B, avr, addr, v);
    if ((v & 7) == 0)
        return;
    if (t->started) {
        t->restarts++;
        return;
    }
    t->top = (uint32_t)(avr->data[A_ICR1H] << 8 | avr->data[A_ICR1L]);
    t->period = (uint64_t)(t->top + 1) * T1P_PRESCALER;
    t->start = avr->cycle;
    /* Frame 0 starts at the first wrap, one period after the start. */
    t->frame0 = avr->cycle + t->period;
    t->started = 1;
    if (t->on_start)
        t->on_start(t);
    avr_cycle_timer_register(avr, t->period - T1P_PRESCALER, latch, t);
}

static void on_pin(struct avr_irq_t *irq, uint32_t value, void *param)
{
    struct t1p_slot *s = param;
    struct t1p *t = s->t;
    int j = s->w;
    uint64_t now = t->avr->cycle;

    (void)irq;
    /* simavr also raises the pins at the timer start (hardware keeps
     * them low until the first wrap): nothing before frame 0 counts. */
    if (!t->started || now + T1P_EDGE_SLACK < t->frame0)
        return;
    if (value) {
        uint64_t off = (now - t->frame0 + T1P_EDGE_SLACK) % t->period;

        if (off > 2 * T1P_EDGE_SLACK) {
            t->stray_rises++;
            t->rise[j] = 0;
            return;
        }
        t->rise[j] = now;
        t->rise_frame[j] = (now - t->frame0 + T1P_EDGE_SLACK) / t->period;
        return;
    }
    if (!t->rise[j])
        return;
    if (t->on_pulse)
        t->on_pulse(t, t->rise_frame[j], j, now - t->rise[j]);
    t->rise[j] = 0;
}

static void wrap(struct t1p *t, int w, avr_io_addr_t addr, avr_io_write_t fn)
{
    avr_io_addr_t io = AVR_DATA_TO_IO(addr);
    struct t1p_slot *s = &t->slot[w];

    s->t = t;
    s->w = w;
    t->orig_w[w] = t->avr->io[io].w.c;
    t->orig_p[w] = t->avr->io[io].w.param;
    t->avr->io[io].w.c = fn;
    t->avr->io[io].w.param = s;
}

int t1p_attach(struct t1p *t, avr_t *avr)
{
    avr_io_t *io;

    t->avr = avr;
    t->timer = NULL;
    for (io = avr->io_port; io; io = io->next)
        if (!strcmp(io->kind, "timer") && ((avr_timer_t *)io)->name == '1')
            t->timer = (avr_timer_t *)io;
    if (!t->timer)
        return -1;
    for (int j = 0; j < T1P_PINS; j++)
        wrap(t, j, ocr_low[j], w_ocr);
    wrap(t, W_TCCR1B, A_TCCR1B, w_tccr1b);
    for (int j = 0; j < T1P_PINS; j++)
        avr_irq_register_notify(
            avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('B'), 5 + j), on_pin,
            &t->slot[j]);
    return 0;
}
