/* control.h: the per-frame phase logic (idle, phases, hold) and touchdown. */
#ifndef HB_CONTROL_H
#define HB_CONTROL_H

#include <stdint.h>

/* Set by every frame interrupt; the main loop feeds the watchdog only
 * when the control loop is alive. */
extern volatile uint8_t ctl_frame_seen;

/* Phase id (kind or HBT_STATE_*) of the frame whose pulses wait in OCR1x:
 * telemetry for a debugger and the simulation harness. */
extern uint8_t ctl_phase_id;

/* Reads limits and postures from the (checked) table and starts the PWM
 * with the idle posture, or the hold posture when fault is set. */
void control_init(uint8_t fault);

/* Main loop, interrupts enabled: prepares the phase that follows the
 * running one, so that starting it costs the frame interrupt little. */
void control_stage(void);

/* Called by the foot switch once a closure is debounced (interrupt
 * context): starts the next phase at the very next frame if there is time
 * to write the pulses before it. */
void control_touchdown(void);

/* Link commands (main loop). control_state is ctl_phase_id. */
uint8_t control_state(void);
uint16_t control_hops_landed(void);     /* touchdowns since the start */
uint8_t control_fault(void);            /* 1: booted after a watchdog reset */

/* Hold posture in every state; the table is no longer read. */
void control_stop(void);

/* From stop, done or fault: idle posture, then a run of n touchdowns
 * (0 = never stop, LINK_HOPS_TABLE = the table's hops) that ends as the
 * table's stop_frames say: for a hop-to-rest table, the n-th landing
 * played through and its rest posture held. 0 if the robot moves. */
uint8_t control_start(uint16_t n);

/* After a table swap while stopped: limits, postures, frame period and
 * debounce of the new table; holds its hold posture. */
void control_reload(void);

#endif
