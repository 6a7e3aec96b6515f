/* lockstep.c: the firmware in simavr as a shared library, stepped from a host loop. */
/*
 * Used by host/hopbot/sil.py through ctypes to run the firmware ELF in
 * lockstep with a physics model. Only the firmware's external interface is
 * touched: the flash table area (overwritten like harness.c does), the
 * OCR1A/B/C registers (latched at every frame start, modelling the
 * hardware double buffer simavr 1.6 lacks in Timer1 mode 14), TCCR1B (the
 * timer start fixes the frame grid) and the foot switch on PE4/INT4
 * (closed = low). Register addresses as in harness.c.
 *
 *   ls_open(elf, table, len, table_addr)   -> handle or NULL
 *   ls_run_to(h, cycle)                    run until the CPU cycle count
 *   ls_frames(h), ls_latched(h, out3)      frames latched, last latched OCRs
 *   ls_set_watch(h, addr), ls_latched_watch(h)   a data byte read at each latch
 *   ls_set_switch(h, closed)               drive PE4
 *   ls_cycle(h), ls_frame0(h), ls_period(h), ls_peek(h, addr), ls_close(h)
 */
#define _POSIX_C_SOURCE 200809L
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <sim_avr.h>
#include <sim_elf.h>
#include <sim_io.h>
#include <sim_cycle_timers.h>
#include <avr_ioport.h>
#include <avr_extint.h>

#include "simutil.h"

#define PRESCALER 8

struct ls;
struct slot {
    struct ls *h;
    int j;
};

typedef struct ls {
    avr_t *avr;
    struct slot slots[4];
    avr_io_write_t orig_w[4];
    void *orig_p[4];
    uint16_t pending[3];
    uint16_t latched[3];
    int watch;              /* data address recorded at each latch, -1 none */
    uint8_t latched_watch;
    int started;
    int state;
    uint64_t frame0, period, frames;
    avr_irq_t *switch_irq;
} ls_t;

static void sleep_noop(avr_t *avr, avr_cycle_count_t how_long)
{
    (void)avr;
    (void)how_long;
}

static avr_cycle_count_t latch(avr_t *avr, avr_cycle_count_t when, void *p)
{
    ls_t *h = p;
    (void)avr;
    memcpy(h->latched, h->pending, sizeof h->latched);
    /* Read before this frame's computation runs, as harness.c does. */
    h->latched_watch = h->watch >= 0 ? h->avr->data[h->watch] : 0;
    h->frames++;
    return when + h->period;
}

static void w_ocr(struct avr_t *avr, avr_io_addr_t addr, uint8_t v, void *param)
{
    static const avr_io_addr_t high[3] = { A_OCR1AH, A_OCR1BH, A_OCR1CH };
    ls_t *h = ((struct slot *)param)->h;
    int j = ((struct slot *)param)->j;

    h->pending[j] = (uint16_t)(avr->data[high[j]] << 8 | v);
    if (h->orig_w[j])
        h->orig_w[j](avr, addr, v, h->orig_p[j]);
    else
        avr->data[addr] = v;
}

static void w_tccr1b(struct avr_t *avr, avr_io_addr_t addr, uint8_t v, void *param)
{
    ls_t *h = ((struct slot *)param)->h;
    if (h->orig_w[3])
        h->orig_w[3](avr, addr, v, h->orig_p[3]);
    else
        avr->data[addr] = v;
    if ((v & 7) == 0 || h->started)
        return;
    uint32_t top = (uint32_t)(avr->data[A_ICR1H] << 8 | avr->data[A_ICR1L]);
    h->period = (uint64_t)(top + 1) * PRESCALER;
    h->frame0 = avr->cycle + h->period;     /* frame 0 begins at the first wrap */
    h->started = 1;
    avr_cycle_timer_register(avr, h->period, latch, h);
}

static void wrap(ls_t *h, int slot, avr_io_addr_t addr, avr_io_write_t fn)
{
    avr_io_addr_t io = AVR_DATA_TO_IO(addr);
    h->slots[slot].h = h;
    h->slots[slot].j = slot;
    h->orig_w[slot] = h->avr->io[io].w.c;
    h->orig_p[slot] = h->avr->io[io].w.param;
    h->avr->io[io].w.c = fn;
    h->avr->io[io].w.param = &h->slots[slot];
}

void ls_set_switch(ls_t *h, int closed)
{
    avr_ioport_external_t ext = {
        .name = 'E', .mask = 1 << 4, .value = (unsigned)(closed ? 0 : 1 << 4)
    };
    avr_ioctl(h->avr, AVR_IOCTL_IOPORT_SET_EXTERNAL('E'), &ext);
    avr_raise_irq(h->switch_irq, closed ? 0 : 1);
}

ls_t *ls_open(const char *elf, const uint8_t *table, uint32_t len, uint32_t table_addr)
{
    elf_firmware_t fw;
    ls_t *h;

    memset(&fw, 0, sizeof fw);
    if (elf_read_firmware(elf, &fw) || fw.frequency != 16000000 ||
        strcmp(fw.mmcu, "atmega128"))
        return NULL;
    h = calloc(1, sizeof *h);
    if (!h)
        return NULL;
    h->avr = avr_make_mcu_by_name(fw.mmcu);
    if (!h->avr) {
        free(h);
        return NULL;
    }
    avr_init(h->avr);
    h->avr->sleep = sleep_noop;
    avr_load_firmware(h->avr, &fw);
    if (table && len) {
        if (table_addr + len > h->avr->flashend + 1u) {
            avr_terminate(h->avr);
            free(h->avr);
            free(h);
            return NULL;
        }
        memcpy(h->avr->flash + table_addr, table, len);
    }
    for (int n = 0; n < 8; n++)
        avr_extint_set_strict_lvl_trig(h->avr, n, 0);
    h->switch_irq = avr_io_getirq(h->avr, AVR_IOCTL_IOPORT_GETIRQ('E'), 4);
    ls_set_switch(h, 1);
    wrap(h, 0, A_OCR1AL, w_ocr);
    wrap(h, 1, A_OCR1BL, w_ocr);
    wrap(h, 2, A_OCR1CL, w_ocr);
    wrap(h, 3, A_TCCR1B, w_tccr1b);
    h->state = cpu_Running;
    h->watch = -1;
    return h;
}

/* Run until the cycle count reaches `cycle`; returns the simavr state
 * (cpu_Done / cpu_Crashed end the run for good). */
int ls_run_to(ls_t *h, uint64_t cycle)
{
    while (h->avr->cycle < cycle && h->state != cpu_Done && h->state != cpu_Crashed)
        h->state = avr_run(h->avr);
    return h->state;
}

uint64_t ls_frames(ls_t *h) { return h->frames; }
uint64_t ls_cycle(ls_t *h) { return h->avr->cycle; }
uint64_t ls_frame0(ls_t *h) { return h->started ? h->frame0 : 0; }
uint64_t ls_period(ls_t *h) { return h->period; }
int ls_started(ls_t *h) { return h->started; }

void ls_latched(ls_t *h, uint16_t *out)
{
    memcpy(out, h->latched, sizeof h->latched);
}

/* Record the data byte at addr (e.g. ctl_phase_id) at every frame start. */
void ls_set_watch(ls_t *h, int addr)
{
    h->watch = addr >= 0 && addr <= h->avr->ramend ? addr : -1;
}

int ls_latched_watch(ls_t *h) { return h->latched_watch; }

int ls_peek(ls_t *h, uint32_t addr)
{
    return addr <= h->avr->ramend ? h->avr->data[addr] : -1;
}

void ls_close(ls_t *h)
{
    if (!h)
        return;
    avr_terminate(h->avr);
    free(h->avr);
    free(h);
}
