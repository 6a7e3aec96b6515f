/* link_sim.c: runs the firmware in simavr with USART0 bridged to a pty. */
/*
 * usage: link_sim FIRMWARE.elf [--pty] [--script FILE] [--no-pace]
 *                 [--later FILE --later-at CYCLE] [--reset-at CYCLE]
 *                 [--after-reset FILE] [--cycles N] [--tx-out FILE]
 *                 [--eeprom-in FILE] [--eeprom-out FILE] [--log FILE]
 *                 [--ee-write-cycles N]
 *
 * --pty: opens a pseudo-terminal, prints "pty=/dev/pts/N" on stdout and
 *   bridges it to USART0 until killed; simulated time is held to wall
 *   time, so a host program (hopbot upload --port ...) sees a board.
 * --script: bytes injected into USART0 once the firmware runs, paused
 *   while the firmware transmits (a host that waits for each reply: the
 *   board's 256-byte ring would overflow if requests kept coming while it
 *   sends long replies). --no-pace: never paused (overflow tests).
 *   --later FILE --later-at CYCLE: more bytes queued at that cycle.
 * --reset-at: avr_reset() at that cycle (a power cut: RAM and registers
 *   reset, EEPROM kept); --after-reset bytes are injected once the
 *   firmware has booted again. --tx-out gets the bytes the firmware sent
 *   after the (last) reset, or all of them without --reset-at.
 * --eeprom-in/--eeprom-out: 4096-byte EEPROM image before / after.
 * --log FILE: one line per UART byte, "cycle rx|tx hex" (rx: the cycle
 *   the byte entered simavr's UART queue), and "cycle ee ADDR" for each
 *   EEPROM byte write.
 * --ee-write-cycles N: an EEPROM byte write keeps EEWE set for N cycles
 *   (simavr finishes it at once; the ATmega128 takes 8.5 ms = 136000
 *   cycles), and the EEPROM ready interrupt (EERIE) comes when it ends,
 *   or at once when EERIE is set with no write running (the hardware's
 *   is level-triggered). A write started while one is in progress is
 *   counted (ee_early=).
 *
 * Injected bytes are paced by simavr's UART XOFF and by our own count of
 * its input queue (63 bytes; one byte per 704 cycles: the pacing assumes
 * the firmware's default 250 kbaud). The foot switch (PE4) is held closed.
 * A watchdog reset (it clears simavr's cycle timers) re-arms the input
 * pump. On exit it prints the EEPROM write count, the cycles of the first
 * and last EEPROM write, the final cycle and the frame computation time
 * (PC0 high, max and mean). Exit 1 if the core crashed.
 */
#define _DEFAULT_SOURCE
#define _XOPEN_SOURCE 700
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include <sim_avr.h>
#include <sim_elf.h>
#include <sim_io.h>
#include <sim_cycle_timers.h>
#include <avr_eeprom.h>
#include <avr_extint.h>
#include <avr_ioport.h>
#include <avr_uart.h>

#include "simutil.h"

#define EE_SIZE 4096
#define PUMP_CYCLES 1600           /* 100 us between input polls */
#define BOOT_WAIT 1000000ULL       /* cycles from a reset to the script */
#define QUEUE (1 << 20)

static struct {
    avr_t *avr;
    avr_irq_t *uart_in;
    int xoff;
    avr_cycle_count_t xoff_at;
    /* Own count of the bytes in simavr's UART queue. */
    unsigned queued;
    avr_cycle_count_t drain_at;
    uint8_t *in;                   /* bytes waiting for the UART */
    size_t in_len, in_pos;
    const char *after_reset, *later;
    avr_cycle_count_t later_at;
    avr_cycle_count_t reset_at, inject_at;
    int reset_done, no_pace;
    int pty;                       /* master fd, -1 without --pty */
    FILE *tx_out, *log;
    uint64_t ee_writes;
    avr_cycle_count_t ee_first, ee_last;
    avr_io_write_t eecr_w;
    void *eecr_p;
    avr_io_read_t eecr_r;
    void *eecr_rp;
    avr_cycle_count_t ee_cycles, ee_busy_until;
    uint64_t ee_early;
    avr_eeprom_t *ee;
    struct timespec t0;
    avr_cycle_count_t mark_rise, last_tx, last_pump;
    uint64_t work_max, work_sum, work_n;
} S;

static volatile sig_atomic_t stop_flag;

static void on_signal(int sig)
{
    (void)sig;
    stop_flag = 1;
}

static void sleep_noop(avr_t *avr, avr_cycle_count_t how_long)
{
    (void)avr;
    (void)how_long;
}

static void queue_bytes(const uint8_t *p, size_t n)
{
    if (S.in_pos == S.in_len)
        S.in_pos = S.in_len = 0;
    if (S.in_len + n > QUEUE)
        n = QUEUE - S.in_len;
    memcpy(S.in + S.in_len, p, n);
    S.in_len += n;
}

static void on_tx(struct avr_irq_t *irq, uint32_t value, void *param)
{
    uint8_t b = (uint8_t)value;

    (void)irq;
    (void)param;
    S.last_tx = S.avr->cycle;
    if (S.pty >= 0) {
        /* The slave side is kept open, so this only fails if the host is
         * not reading for ~4 KiB: a lost byte, as on a real line. */
        if (write(S.pty, &b, 1) != 1)
            fprintf(stderr, "link_sim: pty write failed\n");
    }
    if (S.tx_out && (!S.reset_at || S.reset_done))
        fputc(b, S.tx_out);
    if (S.log)
        fprintf(S.log, "%llu tx %02x\n",
                (unsigned long long)S.avr->cycle, b);
}

static void on_xon(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq;
    (void)value;
    (void)param;
    S.xoff = 0;
}

static void on_xoff(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq;
    (void)value;
    (void)param;
    S.xoff = 1;
    S.xoff_at = S.avr->cycle;
}

#define EEWE 0x02
#define EEMWE 0x04
#define EERIE 0x08

static avr_cycle_count_t ee_done(avr_t *avr, avr_cycle_count_t when, void *p)
{
    (void)when;
    (void)p;
    if (avr->data[A_EECR] & EERIE)
        avr_raise_interrupt(avr, &S.ee->ready);
    return 0;
}

static void w_eecr(struct avr_t *avr, avr_io_addr_t addr, uint8_t v, void *p)
{
    (void)p;
    if (S.ee_cycles && (v & EERIE) && avr->cycle >= S.ee_busy_until)
        avr_cycle_timer_register(avr, 1, ee_done, NULL);
    /* A write starts only with EEMWE set just before (as in simavr); an
     * EECR read-modify-write may carry the EEWE this model reads back. */
    if ((v & EEWE) && (avr->data[addr] & EEMWE)) {
        if (avr->cycle < S.ee_busy_until)
            S.ee_early++;
        S.ee_busy_until = avr->cycle + S.ee_cycles;
        if (S.ee_cycles)
            avr_cycle_timer_register(avr, S.ee_cycles, ee_done, NULL);
        if (S.log)
            fprintf(S.log, "%llu ee %u\n", (unsigned long long)avr->cycle,
                    avr->data[A_EEARL] | (avr->data[A_EEARH] & 0x0F) << 8);
        if (!S.ee_writes)
            S.ee_first = avr->cycle;
        S.ee_last = avr->cycle;
        S.ee_writes++;
    }
    if (S.eecr_w)
        S.eecr_w(avr, addr, v, S.eecr_p);
    else
        avr->data[addr] = v;
}

/* EEWE reads as set until the modelled write time has passed. simavr
 * stores what this returns in EECR, so it is cleared again after (its own
 * write ended long before). */
static uint8_t r_eecr(struct avr_t *avr, avr_io_addr_t addr, void *p)
{
    uint8_t v = S.eecr_r ? S.eecr_r(avr, addr, S.eecr_rp) : avr->data[addr];

    (void)p;
    if (!S.ee_cycles)
        return v;
    return avr->cycle < S.ee_busy_until ? (uint8_t)(v | EEWE)
        : (uint8_t)(v & ~EEWE);
}

static void on_mark(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq;
    (void)param;
    if (value) {
        S.mark_rise = S.avr->cycle;
    } else if (S.mark_rise) {
        uint64_t d = S.avr->cycle - S.mark_rise;
        if (d > S.work_max)
            S.work_max = d;
        S.work_sum += d;
        S.work_n++;
    }
}

static double wall_s(void)
{
    struct timespec t;

    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)(t.tv_sec - S.t0.tv_sec) + 1e-9 * (double)(t.tv_nsec
                                                               - S.t0.tv_nsec);
}

static avr_cycle_count_t pump(avr_t *avr, avr_cycle_count_t when, void *p)
{
    (void)p;
    S.last_pump = avr->cycle;
    if (S.pty >= 0) {
        uint8_t buf[512];
        double ahead = (double)avr->cycle / 16e6 - wall_s();
        struct pollfd pfd = { .fd = S.pty, .events = POLLIN };
        int ms = ahead > 0.001 ? (int)(ahead * 1000) : 0;

        /* Hold simulated time to wall time, waking early for input. */
        if (poll(&pfd, 1, ms) > 0 && (pfd.revents & POLLIN)) {
            ssize_t n = read(S.pty, buf, sizeof buf);
            if (n > 0)
                queue_bytes(buf, (size_t)n);
        }
    }
    /* XON comes only with the firmware's UART reads: once a full queue
     * (63 bytes, 704 cycles each at 250 kbaud) must have drained, go on. */
    if (S.xoff && avr->cycle > S.xoff_at + 50000)
        S.xoff = 0;
    if (S.later && avr->cycle >= S.later_at) {
        uint8_t *b;
        size_t n;
        if (sim_load_file(S.later, &b, &n) == 0) {
            queue_bytes(b, n);
            free(b);
        }
        S.later = NULL;
    }
    /* Scripted input waits while the firmware talks (two byte times). */
    if (S.pty < 0 && !S.no_pace && S.last_tx
        && avr->cycle < S.last_tx + 1500)
        return when + PUMP_CYCLES;
    /* Besides XOFF, never more than 56 bytes in simavr's queue by our own
     * count (it delivers one byte per 11 bit times, 704 cycles at 250
     * kbaud, and holds 63; a flood past it stops its cycle timers). */
    while (S.queued && avr->cycle >= S.drain_at + 704) {
        S.queued--;
        S.drain_at += 704;
    }
    if (avr->cycle >= S.inject_at)
        while (!S.xoff && S.in_pos < S.in_len && S.queued < 56) {
            if (!S.queued)
                S.drain_at = avr->cycle;
            S.queued++;
            if (S.log)
                fprintf(S.log, "%llu rx %02x\n",
                        (unsigned long long)avr->cycle, S.in[S.in_pos]);
            avr_raise_irq(S.uart_in, S.in[S.in_pos++]);
        }
    return when + PUMP_CYCLES;
}

static volatile int reset_pending;

/* A cycle timer only flags the reset: avr_reset() clears the cycle timers
 * and must not run inside their dispatch (the core then crashes). */
static avr_cycle_count_t want_reset(avr_t *avr, avr_cycle_count_t when,
                                    void *p)
{
    (void)avr;
    (void)when;
    (void)p;
    reset_pending = 1;
    return 0;
}

static void arm(void)
{
    avr_cycle_timer_register(S.avr, PUMP_CYCLES, pump, NULL);
    if (S.reset_at && !S.reset_done)
        avr_cycle_timer_register(S.avr, S.reset_at - S.avr->cycle,
                                 want_reset, NULL);
}

static void do_reset(avr_t *avr)
{
    avr_reset(avr);
    S.reset_done = 1;
    S.ee_busy_until = 0;           /* the cut ends a write in progress */
    S.xoff = 0;
    /* Bytes still queued belonged to the session the cut ended. */
    S.in_pos = S.in_len = 0;
    if (S.after_reset) {
        uint8_t *b;
        size_t n;
        if (sim_load_file(S.after_reset, &b, &n) == 0) {
            queue_bytes(b, n);
            free(b);
        }
    }
    S.inject_at = avr->cycle + BOOT_WAIT;
    arm();
}

static int open_pty(void)
{
    int m = posix_openpt(O_RDWR | O_NOCTTY);
    struct termios t;
    int s;

    if (m < 0 || grantpt(m) || unlockpt(m))
        return -1;
    /* Keep a slave fd open ourselves: the master then never reads EIO
     * while the host has the port closed. Raw 8-bit, no echo. */
    s = open(ptsname(m), O_RDWR | O_NOCTTY);
    if (s < 0 || tcgetattr(s, &t))
        return -1;
    cfmakeraw(&t);
    tcsetattr(s, TCSANOW, &t);
    fcntl(m, F_SETFL, fcntl(m, F_GETFL) | O_NONBLOCK);
    printf("pty=%s\n", ptsname(m));
    fflush(stdout);
    return m;
}

int main(int argc, char **argv)
{
    const char *elf = NULL, *script = NULL, *tx_out = NULL;
    const char *ee_in = NULL, *ee_out = NULL;
    unsigned long long cycles = 0;
    int use_pty = 0;
    elf_firmware_t fw;
    uint8_t ee[EE_SIZE];

    memset(&S, 0, sizeof S);
    memset(&fw, 0, sizeof fw);
    S.pty = -1;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        int more = i + 1 < argc;
        if (!strcmp(a, "--pty"))
            use_pty = 1;
        else if (!strcmp(a, "--later") && more)
            S.later = argv[++i];
        else if (!strcmp(a, "--later-at") && more)
            S.later_at = strtoull(argv[++i], NULL, 0);
        else if (!strcmp(a, "--no-pace"))
            S.no_pace = 1;
        else if (!strcmp(a, "--script") && more)
            script = argv[++i];
        else if (!strcmp(a, "--reset-at") && more)
            S.reset_at = strtoull(argv[++i], NULL, 0);
        else if (!strcmp(a, "--after-reset") && more)
            S.after_reset = argv[++i];
        else if (!strcmp(a, "--cycles") && more)
            cycles = strtoull(argv[++i], NULL, 0);
        else if (!strcmp(a, "--tx-out") && more)
            tx_out = argv[++i];
        else if (!strcmp(a, "--eeprom-in") && more)
            ee_in = argv[++i];
        else if (!strcmp(a, "--eeprom-out") && more)
            ee_out = argv[++i];
        else if (!strcmp(a, "--ee-write-cycles") && more)
            S.ee_cycles = strtoull(argv[++i], NULL, 0);
        else if (!strcmp(a, "--log") && more) {
            if (!(S.log = fopen(argv[++i], "w"))) {
                perror(argv[i]);
                return 2;
            }
            /* Readable while the bridge runs. */
            setvbuf(S.log, NULL, _IOLBF, 0);
        }
        else if (a[0] != '-' && !elf)
            elf = a;
        else {
            fprintf(stderr, "link_sim: bad argument %s (see the source)\n", a);
            return 2;
        }
    }
    if (!elf || (!use_pty && !cycles)) {
        fprintf(stderr, "usage: link_sim FIRMWARE.elf [--pty] [--script F] "
                "[--no-pace] [--later F --later-at C] "
                "[--reset-at C] [--after-reset F] [--cycles N] [--tx-out F] "
                "[--eeprom-in F] [--eeprom-out F]\n");
        return 2;
    }
    if (elf_read_firmware(elf, &fw) || strcmp(fw.mmcu, "atmega128")) {
        fprintf(stderr, "link_sim: cannot read an atmega128 ELF %s\n", elf);
        return 2;
    }
    S.avr = avr_make_mcu_by_name(fw.mmcu);
    if (!S.avr)
        return 2;
    avr_init(S.avr);
    S.avr->frequency = 16000000;
    S.avr->sleep = sleep_noop;
    avr_load_firmware(S.avr, &fw);
    S.in = malloc(QUEUE);
    if (!S.in)
        return 2;
    if (ee_in) {
        FILE *f = fopen(ee_in, "rb");
        avr_eeprom_desc_t d = { .ee = ee, .offset = 0, .size = EE_SIZE };
        if (!f || fread(ee, 1, EE_SIZE, f) != EE_SIZE) {
            fprintf(stderr, "link_sim: %s is not a 4096-byte image\n", ee_in);
            return 2;
        }
        fclose(f);
        avr_ioctl(S.avr, AVR_IOCTL_EEPROM_SET, &d);
    }
    if (tx_out && !(S.tx_out = fopen(tx_out, "wb"))) {
        perror(tx_out);
        return 2;
    }
    for (int n = 0; n < 8; n++)
        avr_extint_set_strict_lvl_trig(S.avr, n, 0);
    {
        /* Foot switch closed (PE4 low): the robot stands. */
        avr_ioport_external_t ext = { .name = 'E', .mask = 1 << 4,
                                      .value = 0 };
        avr_ioctl(S.avr, AVR_IOCTL_IOPORT_SET_EXTERNAL('E'), &ext);
        avr_raise_irq(avr_io_getirq(S.avr, AVR_IOCTL_IOPORT_GETIRQ('E'), 4),
                      0);
    }
    {
        uint32_t flags = 0;
        avr_ioctl(S.avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
    }
    S.uart_in = avr_io_getirq(S.avr, AVR_IOCTL_UART_GETIRQ('0'),
                              UART_IRQ_INPUT);
    avr_irq_register_notify(avr_io_getirq(S.avr, AVR_IOCTL_UART_GETIRQ('0'),
                                          UART_IRQ_OUTPUT), on_tx, NULL);
    avr_irq_register_notify(avr_io_getirq(S.avr, AVR_IOCTL_UART_GETIRQ('0'),
                                          UART_IRQ_OUT_XON), on_xon, NULL);
    avr_irq_register_notify(avr_io_getirq(S.avr, AVR_IOCTL_UART_GETIRQ('0'),
                                          UART_IRQ_OUT_XOFF), on_xoff, NULL);
    avr_irq_register_notify(avr_io_getirq(S.avr, AVR_IOCTL_IOPORT_GETIRQ('C'),
                                          0), on_mark, NULL);
    S.eecr_w = S.avr->io[AVR_DATA_TO_IO(A_EECR)].w.c;
    S.eecr_p = S.avr->io[AVR_DATA_TO_IO(A_EECR)].w.param;
    S.avr->io[AVR_DATA_TO_IO(A_EECR)].w.c = w_eecr;
    S.avr->io[AVR_DATA_TO_IO(A_EECR)].w.param = NULL;
    for (avr_io_t *io = S.avr->io_port; io; io = io->next)
        if (!strcmp(io->kind, "eeprom"))
            S.ee = (avr_eeprom_t *)io;
    if (!S.ee)
        return 2;
    S.eecr_r = S.avr->io[AVR_DATA_TO_IO(A_EECR)].r.c;
    S.eecr_rp = S.avr->io[AVR_DATA_TO_IO(A_EECR)].r.param;
    S.avr->io[AVR_DATA_TO_IO(A_EECR)].r.c = r_eecr;
    S.avr->io[AVR_DATA_TO_IO(A_EECR)].r.param = NULL;
    if (script) {
        uint8_t *b;
        size_t n;
        if (sim_load_file(script, &b, &n))
            return 2;
        queue_bytes(b, n);
        free(b);
    }
    S.inject_at = BOOT_WAIT;
    if (use_pty) {
        S.pty = open_pty();
        if (S.pty < 0) {
            perror("link_sim: pty");
            return 2;
        }
        signal(SIGTERM, on_signal);
        signal(SIGINT, on_signal);
    }
    clock_gettime(CLOCK_MONOTONIC, &S.t0);
    arm();

    int state = cpu_Running;
    while (!stop_flag) {
        state = avr_run(S.avr);
        if (reset_pending) {
            reset_pending = 0;
            do_reset(S.avr);
            state = cpu_Running;
            continue;
        }
        if (state == cpu_Done || state == cpu_Crashed)
            break;
        /* A watchdog reset inside simavr clears the cycle timers too. */
        if (S.avr->cycle > S.last_pump + 16 * PUMP_CYCLES) {
            S.last_pump = S.avr->cycle;
            avr_cycle_timer_register(S.avr, PUMP_CYCLES, pump, NULL);
        }
        if (cycles && S.avr->cycle >= cycles)
            break;
    }
    if (ee_out) {
        avr_eeprom_desc_t d = { .ee = ee, .offset = 0, .size = EE_SIZE };
        FILE *f = fopen(ee_out, "wb");
        /* Returns -1 even when it fills the buffer (simavr 1.6). */
        avr_ioctl(S.avr, AVR_IOCTL_EEPROM_GET, &d);
        if (d.ee != ee)
            memcpy(ee, d.ee, EE_SIZE);
        if (!f || fwrite(ee, 1, EE_SIZE, f) != EE_SIZE) {
            perror(ee_out);
            return 2;
        }
        fclose(f);
    }
    if (S.tx_out)
        fclose(S.tx_out);
    if (S.log)
        fclose(S.log);
    printf("ee_writes=%llu ee_first=%llu ee_last=%llu ee_early=%llu "
           "cycle=%llu state=%d\n",
           (unsigned long long)S.ee_writes, (unsigned long long)S.ee_first,
           (unsigned long long)S.ee_last, (unsigned long long)S.ee_early,
           (unsigned long long)S.avr->cycle, state);
    printf("work_max=%llu work_mean=%.1f work_frames=%llu\n",
           (unsigned long long)S.work_max,
           S.work_n ? (double)S.work_sum / (double)S.work_n : 0.0,
           (unsigned long long)S.work_n);
    return state == cpu_Crashed ? 1 : 0;
}
