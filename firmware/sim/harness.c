/* harness.c: runs the firmware in simavr, measures the servo pulse pins. */
/*
 * usage: harness FIRMWARE.elf --frames N [--table FILE --table-addr HEX]
 *                [--contacts TIMELINE] [--watch HEX] [--out CSV] [--wdrf]
 *                [--expect-halt]
 *
 * Timer1's double buffer and pins come from timer1_pins.c (simavr 1.6
 * lacks the buffer in mode 14): frame k starts at the timer start +
 * (k + 1) * (ICR1 + 1) * 8 cycles (frame 0 begins at the first wrap), and
 * timeline times count from the start of frame 0. Per frame it writes to
 * --out the high time of the OC1A/B/C pins (PB5-7) measured from their
 * edges, in ticks (nearest) and cycles, the byte at --watch (the
 * firmware's phase id) read as the frame's values latch, and the cycles
 * of the frame computation (PC0 high time).
 *
 * Exit status 0 only if: the timer ran in mode 14 at clock/8 with all
 * three outputs non-inverting and DDRB5-7 set; every frame after frame 0
 * had exactly one frame computation; each pin rose once in every frame,
 * at its start, and fell within it, its high time within 2 cycles of
 * whole ticks; no OCR1x write came between a latch and its frame start;
 * no latched OCR reached TOP; the timer never restarted (no watchdog
 * reset); the core never crashed. With --expect-halt, 0 only if the
 * firmware stopped without ever starting the timer.
 */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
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

#define CPU_HZ 16000000.0
#define BOOT_LIMIT 8000000ULL      /* cycles until the timer must run */
#define MAX_EDGES 4096
#define EDGE_TOLERANCE 2           /* cycles a pin edge may be off a tick */

struct frame_rec {
    uint64_t high[3];   /* cycles each pin was high, 0 if no pulse */
    uint8_t pulses[3];  /* pulses that started in the frame */
    uint8_t phase;
    int32_t work;       /* cycles of the frame computation, -1 if none */
    uint8_t marks;      /* frame computations that started in the frame */
};

static struct {
    avr_t *avr;
    struct t1p pins;
    uint32_t frames_wanted, frames_done;
    struct frame_rec *rec;
    int watch;
    /* frame-work marker PC0 and touchdown marker PC1 */
    avr_cycle_count_t mark_rise[2];
    uint64_t td_count, td_max;
    /* foot switch timeline */
    int initial_high;
    uint32_t n_edges, next_edge;
    avr_cycle_count_t edge_at[MAX_EDGES];
    int edge_high[MAX_EDGES];
    avr_irq_t *switch_irq;
    int failures;
} H;

static void fail(const char *msg, unsigned long long a)
{
    fprintf(stderr, "harness: FAIL: %s (%llu)\n", msg, a);
    H.failures++;
}

static void sleep_noop(avr_t *avr, avr_cycle_count_t how_long)
{
    /* The default sleep throttles to wall-clock time; the cycle count
     * still jumps ahead to the next timer event. */
    (void)avr;
    (void)how_long;
}

static void drive_switch(int high)
{
    avr_ioport_external_t ext = {
        .name = 'E', .mask = 1 << 4, .value = (unsigned)(high ? 1 << 4 : 0)
    };
    avr_ioctl(H.avr, AVR_IOCTL_IOPORT_SET_EXTERNAL('E'), &ext);
    avr_raise_irq(H.switch_irq, high ? 1 : 0);
}

static void on_frame(struct t1p *t, uint64_t k)
{
    (void)t;
    if (k >= H.frames_wanted)
        return;
    H.rec[k].phase = H.watch >= 0 ? H.avr->data[H.watch] : 0;
    H.rec[k].work = -1;
    H.frames_done = (uint32_t)k + 1;
}

static void on_pulse(struct t1p *t, uint64_t k, int j, uint64_t cycles)
{
    (void)t;
    if (k >= H.frames_wanted)
        return;
    H.rec[k].high[j] = cycles;
    H.rec[k].pulses[j]++;
}

static avr_cycle_count_t edge(avr_t *avr, avr_cycle_count_t when, void *p)
{
    avr_cycle_count_t next;

    (void)avr;
    (void)p;
    drive_switch(H.edge_high[H.next_edge]);
    H.next_edge++;
    if (H.next_edge >= H.n_edges)
        return 0;
    next = H.pins.frame0 + H.edge_at[H.next_edge];
    return next > when ? next : when + 1;
}

static void on_start(struct t1p *t)
{
    avr_t *avr = t->avr;
    uint8_t a = avr->data[A_TCCR1A], b = avr->data[A_TCCR1B];
    int wgm = ((b >> 3) & 3) << 2 | (a & 3);
    uint32_t tcnt = (uint32_t)(avr->data[A_TCNT1H] << 8 | avr->data[A_TCNT1L]);

    if (wgm != 14)
        fail("Timer1 waveform mode is not 14", (unsigned)wgm);
    if ((b & 7) != 2)
        fail("Timer1 clock select is not clk/8", b & 7u);
    if ((a & 0xFC) != 0xA8)
        fail("OC1A/B/C not all non-inverting PWM, TCCR1A", a);
    if ((avr->data[A_DDRB] & 0xE0) != 0xE0)
        fail("DDRB5-7 not outputs when the timer starts, DDRB",
             avr->data[A_DDRB]);
    if (tcnt != 0)
        fail("Timer1 not started at BOTTOM, TCNT1", tcnt);
    if (H.n_edges)
        avr_cycle_timer_register(avr, t->period + H.edge_at[0], edge, NULL);
}

static void on_mark(struct avr_irq_t *irq, uint32_t value, void *param)
{
    int m = (int)(intptr_t)param;
    avr_cycle_count_t now = H.avr->cycle;
    struct t1p *t = &H.pins;

    (void)irq;
    if (value) {
        H.mark_rise[m] = now;
        return;
    }
    if (!t->started || H.mark_rise[m] == 0)
        return;
    uint64_t d = now - H.mark_rise[m];
    if (m == 1) {
        H.td_count++;
        if (d > H.td_max)
            H.td_max = d;
        return;
    }
    if (H.mark_rise[m] < t->frame0)
        return;
    uint64_t k = (H.mark_rise[m] - t->frame0) / t->period;
    if (k < H.frames_done) {
        H.rec[k].marks++;
        H.rec[k].work = (int32_t)d;
    }
}

static int read_timeline(const char *path)
{
    FILE *f = fopen(path, "r");
    char line[256];
    int high = 0, seen_edge = 0;

    if (!f) {
        perror(path);
        return -1;
    }
    H.initial_high = 0;      /* default: closed = pin low */
    while (fgets(line, sizeof line, f)) {
        char *hash = strchr(line, '#');
        char a[64], b[64];
        if (hash)
            *hash = 0;
        int n = sscanf(line, "%63s %63s", a, b);
        if (n <= 0)
            continue;
        if (n != 2 || (strcmp(b, "open") && strcmp(b, "closed"))) {
            fprintf(stderr, "harness: bad timeline line: %s\n", line);
            fclose(f);
            return -1;
        }
        high = strcmp(b, "open") == 0;
        if (strcmp(a, "initial") == 0) {
            if (seen_edge) {
                fprintf(stderr, "harness: 'initial' after edges\n");
                fclose(f);
                return -1;
            }
            H.initial_high = high;
            continue;
        }
        if (H.n_edges >= MAX_EDGES) {
            fprintf(stderr, "harness: more than %d edges\n", MAX_EDGES);
            fclose(f);
            return -1;
        }
        /* Same conversion as hopbot.firmware_model.to_cycles. */
        double t = strtod(a, NULL);
        H.edge_at[H.n_edges] = (avr_cycle_count_t)floor(t * CPU_HZ + 0.5);
        H.edge_high[H.n_edges] = high;
        H.n_edges++;
        seen_edge = 1;
    }
    fclose(f);
    return 0;
}

static long load_table(const char *path, uint32_t addr)
{
    uint8_t *buf;
    size_t n;

    if (sim_load_file(path, &buf, &n))
        return -1;
    if (n == 0 || addr + n > (size_t)H.avr->flashend + 1) {
        fprintf(stderr, "harness: cannot place %s at %#x\n", path, addr);
        free(buf);
        return -1;
    }
    memcpy(H.avr->flash + addr, buf, n);
    free(buf);
    return (long)n;
}

int main(int argc, char **argv)
{
    const char *elf = NULL, *table = NULL, *contacts = NULL, *out = NULL;
    uint32_t table_addr = 0;
    int wdrf = 0, expect_halt = 0;
    elf_firmware_t fw;

    memset(&H, 0, sizeof H);
    memset(&fw, 0, sizeof fw);
    H.watch = -1;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        const char *v = i + 1 < argc ? argv[i + 1] : NULL;
        if (!strcmp(a, "--frames") && v)
            H.frames_wanted = (uint32_t)strtoul(argv[++i], NULL, 0);
        else if (!strcmp(a, "--table") && v)
            table = argv[++i];
        else if (!strcmp(a, "--table-addr") && v)
            table_addr = (uint32_t)strtoul(argv[++i], NULL, 0);
        else if (!strcmp(a, "--contacts") && v)
            contacts = argv[++i];
        else if (!strcmp(a, "--watch") && v)
            H.watch = (int)strtol(argv[++i], NULL, 0);
        else if (!strcmp(a, "--out") && v)
            out = argv[++i];
        else if (!strcmp(a, "--wdrf"))
            wdrf = 1;
        else if (!strcmp(a, "--expect-halt"))
            expect_halt = 1;
        else if (a[0] != '-' && !elf)
            elf = a;
        else {
            fprintf(stderr, "harness: bad argument %s (see the source)\n", a);
            return 2;
        }
    }
    if (!elf || (!H.frames_wanted && !expect_halt) || (table && !table_addr)) {
        fprintf(stderr, "usage: harness FIRMWARE.elf --frames N [--table FILE "
                "--table-addr HEX] [--contacts FILE] [--watch HEX] "
                "[--out CSV] [--wdrf] [--expect-halt]\n");
        return 2;
    }
    if (contacts && read_timeline(contacts))
        return 2;
    if (elf_read_firmware(elf, &fw)) {
        fprintf(stderr, "harness: cannot read %s\n", elf);
        return 2;
    }
    if (fw.frequency != 16000000 || strcmp(fw.mmcu, "atmega128")) {
        fprintf(stderr, "harness: %s lacks the AVR_MCU(16 MHz, atmega128) "
                "tag\n", elf);
        return 2;
    }
    H.avr = avr_make_mcu_by_name(fw.mmcu);
    if (!H.avr) {
        fprintf(stderr, "harness: simavr has no %s\n", fw.mmcu);
        return 2;
    }
    avr_init(H.avr);
    H.avr->sleep = sleep_noop;
    avr_load_firmware(H.avr, &fw);
    H.rec = calloc(H.frames_wanted + 1, sizeof *H.rec);
    if (!H.rec)
        return 2;
    if (table && load_table(table, table_addr) < 0)
        return 2;
    if (wdrf)
        H.avr->data[A_MCUCSR] |= 0x08;
    /* Level-mode INT4-7 would re-check the pin every cycle. */
    for (int n = 0; n < 8; n++)
        avr_extint_set_strict_lvl_trig(H.avr, n, 0);
    H.switch_irq = avr_io_getirq(H.avr, AVR_IOCTL_IOPORT_GETIRQ('E'), 4);
    drive_switch(contacts ? H.initial_high : 0);
    H.pins.on_start = on_start;
    H.pins.on_frame = on_frame;
    H.pins.on_pulse = on_pulse;
    if (t1p_attach(&H.pins, H.avr)) {
        fprintf(stderr, "harness: simavr's %s has no Timer1\n", fw.mmcu);
        return 2;
    }
    for (int m = 0; m < 2; m++)
        avr_irq_register_notify(
            avr_io_getirq(H.avr, AVR_IOCTL_IOPORT_GETIRQ('C'), m), on_mark,
            (void *)(intptr_t)m);

    struct t1p *t = &H.pins;
    int state = cpu_Running;
    for (;;) {
        state = avr_run(H.avr);
        if (state == cpu_Done || state == cpu_Crashed)
            break;
        if (!t->started && H.avr->cycle > BOOT_LIMIT)
            break;
        /* Past the end of the last frame: its pulses have all ended. */
        if (t->started && H.frames_done >= H.frames_wanted &&
            H.avr->cycle >= t->frame0 + t->period * H.frames_wanted)
            break;
    }
    if (expect_halt) {
        int ok = state == cpu_Done && !t->started;
        printf("halted=%d timer_started=%d cycle=%llu\n", state == cpu_Done,
               t->started, (unsigned long long)H.avr->cycle);
        return ok ? 0 : 1;
    }
    if (state == cpu_Crashed)
        fail("core crashed at cycle", H.avr->cycle);
    if (!t->started)
        fail("Timer1 never started; cycles run", H.avr->cycle);
    if (t->restarts)
        fail("Timer1 restarted (watchdog reset?), times", t->restarts);
    if (H.frames_done < H.frames_wanted)
        fail("frames latched", H.frames_done);
    if (t->at_top)
        fail("latched OCR1x values at or above TOP", t->at_top);
    if (t->late_writes)
        fail("OCR1x writes between a latch and its frame start",
             t->late_writes);
    if (t->stray_rises)
        fail("PWM rises away from a frame start", t->stray_rises);

    uint64_t sum = 0, max = 0, n = 0;
    uint32_t worst_off = 0;
    for (uint32_t k = 0; k < H.frames_done; k++) {
        struct frame_rec *r = &H.rec[k];
        /* TOV1 fires as every frame starts */
        if (r->marks != 1)
            fail("frame computations in frame", k);
        for (int j = 0; j < 3; j++) {
            uint32_t off;

            if (r->pulses[j] != 1) {
                fail("pulses on an OC1 pin in frame", k);
                continue;
            }
            t1p_ticks(r->high[j], &off);
            if (off > worst_off)
                worst_off = off;
        }
        if (r->work >= 0) {
            sum += (uint64_t)r->work;
            n++;
            if ((uint64_t)r->work > max)
                max = (uint64_t)r->work;
        }
    }
    if (worst_off > EDGE_TOLERANCE)
        fail("pin high time off whole ticks by cycles", worst_off);
    if (out) {
        FILE *f = fopen(out, "w");
        if (!f) {
            perror(out);
            return 2;
        }
        fprintf(f, "frame,cycle,ankle,knee,hip,ankle_cycles,knee_cycles,"
                "hip_cycles,phase,work\n");
        for (uint32_t k = 0; k < H.frames_done; k++) {
            struct frame_rec *r = &H.rec[k];
            uint32_t off, tk[3];

            for (int j = 0; j < 3; j++)
                tk[j] = t1p_ticks(r->high[j], &off);
            fprintf(f, "%u,%llu,%u,%u,%u,%llu,%llu,%llu,%u,%d\n", k,
                    (unsigned long long)(t->frame0 + k * t->period), tk[0],
                    tk[1], tk[2], (unsigned long long)r->high[0],
                    (unsigned long long)r->high[1],
                    (unsigned long long)r->high[2], r->phase, r->work);
        }
        fclose(f);
    }
    printf("frames=%u period_cycles=%llu start_cycle=%llu\n", H.frames_done,
           (unsigned long long)t->period, (unsigned long long)t->frame0);
    printf("work_mean=%.1f work_max=%llu work_frames=%llu\n",
           n ? (double)sum / (double)n : 0.0, (unsigned long long)max,
           (unsigned long long)n);
    printf("touchdown_writes=%llu touchdown_work_max=%llu\n",
           (unsigned long long)H.td_count, (unsigned long long)H.td_max);
    printf("pin_edge_off_max=%u failures=%d\n", worst_off, H.failures);
    return H.failures ? 1 : 0;
}
