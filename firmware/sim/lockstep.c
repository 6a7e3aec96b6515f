/* lockstep.c: the firmware in simavr as a library stepped from a host loop. */
/*
 * Used by host/hopbot/sil.py through ctypes to run the firmware ELF in
 * lockstep with a physics model. Only the firmware's external interface is
 * touched: the flash table area (overwritten like harness.c does), Timer1
 * and its OC1A/B/C pins through timer1_pins.c (the OCR1x double buffer
 * simavr 1.6 lacks in mode 14, the frame grid, the pin edges) and the foot
 * switch on PE4/INT4 (closed = low).
 *
 *   ls_open(elf, table, len, table_addr)   -> handle or NULL
 *   ls_run_to(h, cycle)                    run until the CPU cycle count
 *   ls_frames(h)                           frames latched
 *   ls_latched(h, out3)                    pin high times (ticks) the newest
 *                                          frame's latched values give
 *   ls_pins(h, out3), ls_pins_frame(h)     pin high times (ticks) measured
 *                                          from the edges, newest frame whose
 *                                          three pulses ended (-1: none yet)
 *   ls_pin_mismatches(h)                   frames whose measured high times
 *                                          differ from the latched ones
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
#include "timer1_pins.h"

/* Latched widths of the frames whose pulses may still be on the pins. */
#define RING 4

typedef struct ls {
    avr_t *avr;
    struct t1p pins;
    int watch;              /* data address recorded at each latch, -1 none */
    uint8_t latched_watch;
    int state;
    uint16_t width[RING][T1P_PINS];   /* latched pin widths, ticks */
    uint16_t measured[T1P_PINS];      /* measured, ticks */
    uint8_t seen;                     /* pins measured in frame `measuring` */
    uint64_t measuring;
    int64_t measured_frame;
    uint64_t mismatches;
    avr_irq_t *switch_irq;
} ls_t;

void ls_close(ls_t *h);

static void sleep_noop(avr_t *avr, avr_cycle_count_t how_long)
{
    (void)avr;
    (void)how_long;
}

static void on_frame(struct t1p *t, uint64_t k)
{
    ls_t *h = t->user;

    for (int j = 0; j < T1P_PINS; j++)
        h->width[k % RING][j] = (uint16_t)(t->latched[j] + 1u);
    /* Read before this frame's computation runs, as harness.c does. */
    h->latched_watch = h->watch >= 0 ? h->avr->data[h->watch] : 0;
}

static void on_pulse(struct t1p *t, uint64_t k, int j, uint64_t cycles)
{
    ls_t *h = t->user;
    uint32_t off;
    uint16_t ticks = (uint16_t)t1p_ticks(cycles, &off);

    if (k != h->measuring) {
        h->measuring = k;
        h->seen = 0;
    }
    h->measured[j] = ticks;
    if (ticks != h->width[k % RING][j] || off > 2)
        h->mismatches++;
    if (++h->seen == T1P_PINS)
        h->measured_frame = (int64_t)k;
}

void ls_set_switch(ls_t *h, int closed)
{
    avr_ioport_external_t ext = {
        .name = 'E', .mask = 1 << 4, .value = (unsigned)(closed ? 0 : 1 << 4)
    };
    avr_ioctl(h->avr, AVR_IOCTL_IOPORT_SET_EXTERNAL('E'), &ext);
    avr_raise_irq(h->switch_irq, closed ? 0 : 1);
}

ls_t *ls_open(const char *elf, const uint8_t *table, uint32_t len,
              uint32_t table_addr)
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
    h->pins.on_frame = on_frame;
    h->pins.on_pulse = on_pulse;
    h->pins.user = h;
    if (t1p_attach(&h->pins, h->avr)) {
        ls_close(h);
        return NULL;
    }
    h->state = cpu_Running;
    h->watch = -1;
    h->measuring = UINT64_MAX;
    h->measured_frame = -1;
    return h;
}

static avr_cycle_count_t wake(avr_t *avr, avr_cycle_count_t when, void *p)
{
    (void)avr;
    (void)when;
    (void)p;
    return 0;
}

/* Run until the cycle count reaches `cycle`; returns the simavr state
 * (cpu_Done / cpu_Crashed end the run for good). A sleeping core jumps to
 * the next cycle timer: one at `cycle` stops it there, so an input set
 * next (the foot switch) is not applied up to a frame late. */
int ls_run_to(ls_t *h, uint64_t cycle)
{
    if (h->avr->cycle < cycle)
        avr_cycle_timer_register(h->avr, cycle - h->avr->cycle, wake, h);
    while (h->avr->cycle < cycle && h->state != cpu_Done
           && h->state != cpu_Crashed)
        h->state = avr_run(h->avr);
    avr_cycle_timer_cancel(h->avr, wake, h);
    return h->state;
}

uint64_t ls_frames(ls_t *h) { return h->pins.frames; }
uint64_t ls_cycle(ls_t *h) { return h->avr->cycle; }
uint64_t ls_frame0(ls_t *h) { return h->pins.started ? h->pins.frame0 : 0; }
uint64_t ls_period(ls_t *h) { return h->pins.period; }
int ls_started(ls_t *h) { return h->pins.started; }

/* The newest frame latches at the TOP before it starts: sil.py reads it
 * once the frame has begun, and its pulses end within the frame. */
void ls_latched(ls_t *h, uint16_t *out)
{
    uint64_t k = h->pins.frames ? h->pins.frames - 1 : 0;

    memcpy(out, h->width[k % RING], sizeof h->width[0]);
}

void ls_pins(ls_t *h, uint16_t *out)
{
    memcpy(out, h->measured, sizeof h->measured);
}

int64_t ls_pins_frame(ls_t *h) { return h->measured_frame; }
uint64_t ls_pin_mismatches(ls_t *h) { return h->mismatches; }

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
