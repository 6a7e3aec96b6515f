/* harness.c: runs the firmware in simavr, logs the pulses hardware latches. */
/*
 * usage: harness FIRMWARE.elf --frames N [--table FILE --table-addr HEX]
 *                [--contacts TIMELINE] [--watch HEX] [--out CSV] [--wdrf]
 *                [--expect-halt]
 *
 * simavr 1.6 gets OCR1x updates in Timer1 mode 14 wrong, so the harness
 * models the hardware double buffer itself: it wraps the OCR1xL write
 * handlers, keeps the last value written, and latches it at every frame
 * start: frame k starts at the timer start + (k + 1) * (ICR1 + 1) * 8
 * cycles (frame 0 begins at the first wrap). Timeline times count from
 * the start of frame 0. Per frame it writes
 * the latched OCR1A/B/C, the byte at --watch (the firmware's phase id) and
 * the cycles of the frame computation (PC0 high time) to --out.
 *
 * Exit status 0 only if: the timer ran in mode 14 at clock/8 with all
 * three outputs non-inverting and DDRB5-7 set; every frame after frame 0
 * had exactly one frame computation; each PWM pin rose once per frame at
 * the frame start; no latched OCR reached TOP; the timer never restarted
 * (no watchdog reset); the core never crashed. With --expect-halt, 0 only
 * if the firmware stopped without ever starting the timer.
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


#define CPU_HZ 16000000.0
#define PRESCALER 8
#define BOOT_LIMIT 8000000ULL      /* cycles until the timer must run */
#define EDGE_SLACK 32              /* cycles a PWM rise may trail a frame */
#define MAX_EDGES 4096

struct frame_rec {
    uint16_t ocr[3];
    uint8_t phase;
    int32_t work;       /* cycles of the frame computation, -1 if none */
    uint8_t marks;      /* frame computations that started in the frame */
};

static struct {
    avr_t *avr;
    /* the wrapped OCR1xL write handlers */
    avr_io_write_t orig_w[4];
    void *orig_p[4];
    uint16_t pending[3];
    int started;
    avr_cycle_count_t start, period;
    uint32_t frames_wanted, frames_done, top;
    struct frame_rec *rec;
    int watch;
    /* frame-work marker PC0 and touchdown marker PC1 */
    avr_cycle_count_t mark_rise[2];
    uint64_t td_count, td_max;
    /* PWM pin checks */
    uint32_t rises[3];
    uint32_t late_rises;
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

static avr_cycle_count_t latch(avr_t *avr, avr_cycle_count_t when, void *p)
{
    (void)avr;
    (void)p;
    if (H.frames_done < H.frames_wanted) {
        struct frame_rec *r = &H.rec[H.frames_done];
        for (int j = 0; j < 3; j++) {
            r->ocr[j] = H.pending[j];
            if (H.pending[j] >= H.top)
                fail("latched OCR at or above TOP in frame", H.frames_done);
        }
        r->phase = H.watch >= 0 ? H.avr->data[H.watch] : 0;
        r->work = -1;
        H.frames_done++;
    }
    return when + H.period;
}

static avr_cycle_count_t edge(avr_t *avr, avr_cycle_count_t when, void *p)
{
    (void)avr;
    (void)p;
    drive_switch(H.edge_high[H.next_edge]);
    H.next_edge++;
    if (H.next_edge < H.n_edges)
        return H.start + H.edge_at[H.next_edge] > when ?
            H.start + H.edge_at[H.next_edge] : when + 1;
    return 0;
}

static void w_ocr(struct avr_t *avr, avr_io_addr_t addr, uint8_t v, void *param)
{
    int j = (int)(intptr_t)param;
    static const avr_io_addr_t high[3] = { A_OCR1AH, A_OCR1BH, A_OCR1CH };

    /* The 16-bit write lands here with the low byte; the high byte is
     * already stored. */
    H.pending[j] = (uint16_t)(avr->data[high[j]] << 8 | v);
    if (H.orig_w[j])
        H.orig_w[j](avr, addr, v, H.orig_p[j]);
    else
        avr->data[addr] = v;
}

static void w_tccr1b(struct avr_t *avr, avr_io_addr_t addr, uint8_t v,
                     void *param)
{
    (void)param;
    if (H.orig_w[3])
        H.orig_w[3](avr, addr, v, H.orig_p[3]);
    else
        avr->data[addr] = v;
    if ((v & 7) == 0)
        return;
    if (H.started) {
        fail("Timer1 restarted (watchdog reset?) at cycle", avr->cycle);
        return;
    }
    uint8_t a = avr->data[A_TCCR1A];
    int wgm = ((v >> 3) & 3) << 2 | (a & 3);
    if (wgm != 14)
        fail("Timer1 waveform mode is not 14", (unsigned)wgm);
    if ((v & 7) != 2)
        fail("Timer1 clock select is not clk/8", v & 7u);
    if ((a & 0xFC) != 0xA8)
        fail("OC1A/B/C not all non-inverting PWM, TCCR1A", a);
    if ((avr->data[A_DDRB] & 0xE0) != 0xE0)
        fail("DDRB5-7 not outputs when the timer starts, DDRB",
             avr->data[A_DDRB]);
    H.top = (uint32_t)(avr->data[A_ICR1H] << 8 | avr->data[A_ICR1L]);
    uint32_t tcnt = (uint32_t)(avr->data[A_TCNT1H] << 8 | avr->data[A_TCNT1L]);
    if (tcnt != 0)
        fail("Timer1 not started at BOTTOM, TCNT1", tcnt);
    H.period = (avr_cycle_count_t)(H.top + 1) * PRESCALER;
    /* Frame 0 starts at the first wrap, one period after the start. */
    H.start = avr->cycle + H.period;
    H.started = 1;
    avr_cycle_timer_register(avr, H.period, latch, NULL);
    if (H.n_edges)
        avr_cycle_timer_register(avr, H.period + H.edge_at[0], edge, NULL);
}

static void wrap(int slot, avr_io_addr_t addr, avr_io_write_t fn, void *param)
{
    avr_io_addr_t io = AVR_DATA_TO_IO(addr);

    H.orig_w[slot] = H.avr->io[io].w.c;
    H.orig_p[slot] = H.avr->io[io].w.param;
    H.avr->io[io].w.c = fn;
    H.avr->io[io].w.param = param;
}

static void on_mark(struct avr_irq_t *irq, uint32_t value, void *param)
{
    int m = (int)(intptr_t)param;
    avr_cycle_count_t now = H.avr->cycle;

    (void)irq;
    if (value) {
        H.mark_rise[m] = now;
        return;
    }
    if (!H.started || H.mark_rise[m] == 0)
        return;
    uint64_t d = now - H.mark_rise[m];
    if (m == 1) {
        H.td_count++;
        if (d > H.td_max)
            H.td_max = d;
        return;
    }
    if (H.mark_rise[m] < H.start)
        return;
    uint64_t k = (H.mark_rise[m] - H.start) / H.period;
    if (k < H.frames_done) {
        H.rec[k].marks++;
        H.rec[k].work = (int32_t)d;
    }
}

static void on_pwm(struct avr_irq_t *irq, uint32_t value, void *param)
{
    int j = (int)(intptr_t)param;

    (void)irq;
    if (!value || !H.started || H.frames_done >= H.frames_wanted ||
        H.avr->cycle + EDGE_SLACK < H.start)
        return;
    uint64_t off = (H.avr->cycle - H.start) % H.period;
    H.rises[j]++;
    if (off > EDGE_SLACK && off < H.period - EDGE_SLACK)
        H.late_rises++;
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
    wrap(0, A_OCR1AL, w_ocr, (void *)(intptr_t)0);
    wrap(1, A_OCR1BL, w_ocr, (void *)(intptr_t)1);
    wrap(2, A_OCR1CL, w_ocr, (void *)(intptr_t)2);
    wrap(3, A_TCCR1B, w_tccr1b, NULL);
    for (int m = 0; m < 2; m++)
        avr_irq_register_notify(
            avr_io_getirq(H.avr, AVR_IOCTL_IOPORT_GETIRQ('C'), m), on_mark,
            (void *)(intptr_t)m);
    for (int j = 0; j < 3; j++)
        avr_irq_register_notify(
            avr_io_getirq(H.avr, AVR_IOCTL_IOPORT_GETIRQ('B'), 5 + j), on_pwm,
            (void *)(intptr_t)j);

    int state = cpu_Running;
    for (;;) {
        state = avr_run(H.avr);
        if (state == cpu_Done || state == cpu_Crashed)
            break;
        if (!H.started && H.avr->cycle > BOOT_LIMIT)
            break;
        if (H.started && H.frames_done >= H.frames_wanted &&
            H.avr->cycle >= H.start + H.period * H.frames_wanted)
            break;
    }
    if (expect_halt) {
        int ok = state == cpu_Done && !H.started;
        printf("halted=%d timer_started=%d cycle=%llu\n", state == cpu_Done,
               H.started, (unsigned long long)H.avr->cycle);
        return ok ? 0 : 1;
    }
    if (state == cpu_Crashed)
        fail("core crashed at cycle", H.avr->cycle);
    if (!H.started)
        fail("Timer1 never started; cycles run", H.avr->cycle);
    if (H.frames_done < H.frames_wanted)
        fail("frames latched", H.frames_done);

    uint64_t sum = 0, max = 0, n = 0;
    for (uint32_t k = 0; k < H.frames_done; k++) {
        struct frame_rec *r = &H.rec[k];
        /* TOV1 fires as every frame starts */
        if (r->marks != 1)
            fail("frame computations in frame", k);
        if (r->work >= 0) {
            sum += (uint64_t)r->work;
            n++;
            if ((uint64_t)r->work > max)
                max = (uint64_t)r->work;
        }
    }
    for (int j = 0; j < 3; j++)
        if (H.rises[j] + 2 < H.frames_done || H.rises[j] > H.frames_done + 1)
            fail("PWM rises on OC1 pin vs frames", H.rises[j]);
    if (H.late_rises)
        fail("PWM rises away from a frame start", H.late_rises);
    if (out) {
        FILE *f = fopen(out, "w");
        if (!f) {
            perror(out);
            return 2;
        }
        fprintf(f, "frame,cycle,ankle,knee,hip,phase,work\n");
        for (uint32_t k = 0; k < H.frames_done; k++) {
            struct frame_rec *r = &H.rec[k];
            fprintf(f, "%u,%llu,%u,%u,%u,%u,%d\n", k,
                    (unsigned long long)(H.start + k * H.period), r->ocr[0],
                    r->ocr[1], r->ocr[2], r->phase, r->work);
        }
        fclose(f);
    }
    printf("frames=%u period_cycles=%llu start_cycle=%llu\n", H.frames_done,
           (unsigned long long)H.period, (unsigned long long)H.start);
    printf("work_mean=%.1f work_max=%llu work_frames=%llu\n",
           n ? (double)sum / (double)n : 0.0, (unsigned long long)max,
           (unsigned long long)n);
    printf("touchdown_writes=%llu touchdown_work_max=%llu\n",
           (unsigned long long)H.td_count, (unsigned long long)H.td_max);
    printf("pwm_rises=%u,%u,%u failures=%d\n", H.rises[0], H.rises[1],
           H.rises[2], H.failures);
    return H.failures ? 1 : 0;
}
