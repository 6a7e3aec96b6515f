/* control.c: phase state machine run by the Timer1 frame interrupt. */
#include "control.h"

#include <avr/interrupt.h>
#include <avr/io.h>

#include "footswitch.h"
#include "poly.h"
#include "pwm.h"
#include "active.h"
#include "link_proto.h"
#include "port.h"

/* Spare pins that frame the work for a scope or the simavr harness:
 * PC0 high while a frame is computed, PC1 while a touchdown is applied. */
#define MARK_DDR DDRC
#define MARK_PORT PORTC
#define MARK_FRAME PC0
#define MARK_TOUCHDOWN PC1

/* Q_LAST: the phase after a run's last touchdown, played up to its stop
 * frame; Q_DONE: the run is over. */
enum { Q_IDLE, Q_PHASE, Q_HOLD, Q_LAST, Q_DONE, Q_FAULT, Q_STOP };

volatile uint8_t ctl_frame_seen;
uint8_t ctl_phase_id;

/* A phase as the frame interrupt runs it: its fields copied from flash
 * and one evaluator per joint. Two banks: while one runs, the main loop
 * stages the phase that follows into the other, so a phase starts by
 * switching banks instead of reading ~100 bytes of flash in the frame. */
struct bank {
    struct poly ev[HBT_JOINTS];
    uint16_t frames, blank;
    uint8_t kind, rule, next;
};

#define NO_PHASE 0xFF

static struct bank banks[2];
static struct bank *cur = &banks[0];
static uint8_t staged = NO_PHASE;        /* phase ready in the other bank */
/* Phase the main loop should stage next (NO_PHASE: nothing to do). */
static volatile uint8_t stage_request = NO_PHASE;

/* Everything below is touched by interrupts only (and by the main loop
 * with interrupts off), which do not nest on the AVR: no volatile. */
static uint16_t lo[HBT_JOINTS], hi[HBT_JOINTS];
static uint16_t stand[HBT_JOINTS], hold[HBT_JOINTS];
static uint16_t idle_frames, hops, landed, write_deadline;
/* Q_LAST ends when the queued frame reaches this local frame. */
static uint16_t stop_frame;
static uint8_t start_phase, booted_fault;

/* The queued frame: the one whose pulses are in the OCR1x buffers. */
static uint8_t q_state, q_phase, q_eligible;
static uint16_t q_k;

/* The running frame accepts a touchdown applied at once. */
static uint8_t armed;

static uint16_t clamp(uint8_t j, int16_t v)
{
    if (v < (int16_t)lo[j])
        return lo[j];
    if (v > (int16_t)hi[j])
        return hi[j];
    return (uint16_t)v;
}

static void write_eval(void)
{
    pwm_write(clamp(0, poly_pulse(&cur->ev[0])),
              clamp(1, poly_pulse(&cur->ev[1])),
              clamp(2, poly_pulse(&cur->ev[2])));
}

static void write_hold(void)
{
    pwm_write(hold[0], hold[1], hold[2]);
}

static void write_stand(void)
{
    pwm_write(stand[0], stand[1], stand[2]);
}

static struct bank *other_bank(void)
{
    return cur == &banks[0] ? &banks[1] : &banks[0];
}

static void fill_bank(struct bank *b, uint8_t p)
{
    uint16_t o = tbl_phase(p);

    b->kind = tbl_u8(o + HBT_PHASE_KIND);
    b->rule = tbl_u8(o + HBT_PHASE_END_RULE);
    b->next = tbl_u8(o + HBT_PHASE_NEXT);
    b->frames = tbl_u16(o + HBT_PHASE_FRAMES);
    b->blank = tbl_u16(o + HBT_PHASE_BLANK_FRAMES);
    for (uint8_t j = 0; j < HBT_JOINTS; j++)
        poly_start(&b->ev[j], tbl_u16(o + HBT_PHASE_SEG_OFFSET + 2 * j),
                   tbl_u16(o + HBT_PHASE_SEG_COUNT + 2 * j));
}

static void queue_phase(uint8_t p)
{
    struct bank *b = other_bank();

    /* Not staged only if the main loop had no chance since the last
     * phase start; the frame then pays for the flash reads itself. */
    if (staged != p)
        fill_bank(b, p);
    cur = b;
    staged = NO_PHASE;
    stage_request = b->next;
    q_state = Q_PHASE;
    q_phase = p;
    q_k = 0;
    q_eligible = b->rule == HBT_END_TOUCHDOWN && b->blank == 0;
    ctl_phase_id = b->kind;
    write_eval();
}

void control_stage(void)
{
    uint8_t p = stage_request;

    if (p == NO_PHASE)
        return;
    /* Interrupts off while the idle bank is filled (~35 us): a phase
     * switch in between would make it the running bank half-written. */
    cli();
    if (stage_request == p) {
        fill_bank(other_bank(), p);
        staged = p;
        stage_request = NO_PHASE;
    }
    sei();
}

static void touchdown(void)
{
    uint8_t p = cur->next;

    if (hops == 0 || ++landed < hops) {
        queue_phase(p);
        return;
    }
    /* The run's last touchdown. Its phase still plays up to its stop
     * frame (a hop-to-rest stance: the landing and settling), so the robot
     * ends at rest instead of being handed the hold posture mid-impact. */
    stop_frame = tbl_u16(tbl_phase(p) + HBT_PHASE_STOP_FRAMES);
    if (stop_frame == 0) {
        q_state = Q_DONE;
        ctl_phase_id = HBT_STATE_DONE;
        write_hold();
    } else {
        queue_phase(p);
        q_state = Q_LAST;
    }
    /* No touchdown counts any more, and no phase follows. */
    q_eligible = 0;
    stage_request = NO_PHASE;
}

/* Limits, postures and timing of the active table into RAM. */
static void load_table(void)
{
    for (uint8_t j = 0; j < HBT_JOINTS; j++) {
        uint16_t o = tbl_joint(j);

        lo[j] = tbl_u16(o + HBT_JOINT_MIN_TICK);
        hi[j] = tbl_u16(o + HBT_JOINT_MAX_TICK);
        stand[j] = tbl_u16(o + HBT_JOINT_STAND_TICK);
        hold[j] = tbl_u16(o + HBT_JOINT_HOLD_TICK);
    }
    idle_frames = tbl_u16(HBT_HEADER_IDLE_FRAMES);
    hops = tbl_u16(HBT_HEADER_HOPS);
    start_phase = tbl_u8(HBT_HEADER_START_PHASE);
    write_deadline = tbl_u16(HBT_HEADER_FRAME_TICKS) - HBT_WRITE_GUARD_TICKS;
}

/* Idle posture, then the start phase (interrupts off or not started). */
static void begin_run(void)
{
    landed = 0;
    if (idle_frames == 0) {
        queue_phase(start_phase);
    } else {
        q_state = Q_IDLE;
        q_k = 0;
        ctl_phase_id = HBT_STATE_IDLE;
        stage_request = start_phase;
        write_stand();
    }
}

void control_init(uint8_t fault)
{
    load_table();
    booted_fault = fault;
    MARK_DDR |= _BV(MARK_FRAME) | _BV(MARK_TOUCHDOWN);
    pwm_init(tbl_u16(HBT_HEADER_FRAME_TICKS));
    if (fault) {
        q_state = Q_FAULT;
        ctl_phase_id = HBT_STATE_FAULT;
        write_hold();
    } else {
        begin_run();
    }
    /* The pulses just queued are frame 0's. */
    pwm_run();
}

/* A new frame has just latched the queued pulses: it becomes the running
 * frame, and the pulses of the frame after it are computed and written
 * so the timer latches them at the next frame start. */
static void frame(void)
{
    uint8_t run_eligible = q_eligible;

    armed = 0;
    switch (q_state) {
    case Q_IDLE:
        if (++q_k >= idle_frames)
            queue_phase(start_phase);
        return;
    case Q_PHASE:
    case Q_HOLD:
        if (run_eligible && fsw_down) {
            touchdown();
            return;
        }
        if (q_k != UINT16_MAX)
            q_k++;
        if (q_k < cur->frames) {
            for (uint8_t j = 0; j < HBT_JOINTS; j++)
                poly_next(&cur->ev[j]);
            write_eval();
        } else if (cur->rule == HBT_END_TIME) {
            queue_phase(cur->next);
            return;
        } else if (q_state != Q_HOLD) {
            /* Touchdown overdue: the flight polynomial would extrapolate,
             * so hold the landing posture until the foot is down. */
            q_state = Q_HOLD;
            ctl_phase_id = HBT_STATE_HOLD;
            write_hold();
        }
        q_eligible = cur->rule == HBT_END_TOUCHDOWN && q_k >= cur->blank;
        armed = run_eligible;
        return;
    case Q_LAST:
        /* From the stop frame on nothing is written: OCR1x keep the last
         * played frame's pulses, which latch at every frame start. */
        if (++q_k < stop_frame) {
            for (uint8_t j = 0; j < HBT_JOINTS; j++)
                poly_next(&cur->ev[j]);
            write_eval();
        } else {
            q_state = Q_DONE;
            ctl_phase_id = HBT_STATE_DONE;
        }
        return;
    default:
        return;
    }
}

ISR(TIMER1_OVF_vect)
{
    MARK_PORT |= _BV(MARK_FRAME);
    frame();
    ctl_frame_seen = 1;
    MARK_PORT &= ~_BV(MARK_FRAME);
}

void control_touchdown(void)
{
    /* Too late in the frame (or the frame interrupt is already pending):
     * the next frame interrupt sees fsw_down and starts the phase one
     * frame later, so a pulse is never changed while it is latched. */
    if (!armed || (TIFR & _BV(TOV1)) || TCNT1 >= write_deadline)
        return;
    MARK_PORT |= _BV(MARK_TOUCHDOWN);
    armed = 0;
    touchdown();
    MARK_PORT &= ~_BV(MARK_TOUCHDOWN);
}

uint8_t control_state(void)
{
    return ctl_phase_id;
}

uint16_t control_hops_landed(void)
{
    return landed;
}

uint8_t control_fault(void)
{
    return booted_fault;
}

void control_stop(void)
{
    /* From here on the frame interrupt writes nothing and reads no table
     * bytes; the hold pulses latch at the next frame start. */
    cli();
    q_state = Q_STOP;
    q_eligible = 0;
    armed = 0;
    stage_request = NO_PHASE;
    staged = NO_PHASE;
    ctl_phase_id = LINK_STATE_STOPPED;
    write_hold();
    sei();
}

uint8_t control_start(uint16_t n)
{
    uint8_t ok = 0;

    cli();
    if (q_state == Q_STOP || q_state == Q_DONE || q_state == Q_FAULT) {
        hops = n == LINK_HOPS_TABLE ? tbl_u16(HBT_HEADER_HOPS) : n;
        staged = NO_PHASE;
        begin_run();
        ok = 1;
    }
    sei();
    return ok;
}

void control_reload(void)
{
    uint16_t top = tbl_u16(HBT_HEADER_FRAME_TICKS) - 1;

    /* ICR1 is not double-buffered in mode 14: change it early in a frame
     * (TCNT1 well below any TOP) so the counter never runs past it. The
     * same frame period needs no wait. */
    for (;;) {
        cli();
        if (ICR1 == top || (TCNT1 < 1000 && !(TIFR & _BV(TOV1))))
            break;
        sei();
        /* Not cli() right after sei(): a pending frame interrupt needs
         * the instruction slot in between to run. */
        port_service();
    }
    ICR1 = top;
    load_table();
    footswitch_set_debounce(tbl_u16(HBT_HEADER_DEBOUNCE_TICKS));
    write_hold();
    sei();
}
