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

#endif
