/* link.h: serial protocol commands: identify, upload, read, status, run. */
#ifndef HB_LINK_H
#define HB_LINK_H

#include <stdint.h>
#include "frame.h"

extern struct frame_stats link_stats;

void link_init(void);

/* Main loop: parses every received byte, answers complete frames and
 * advances the background save. An upload begin stops the robot and
 * receives into RAM; a commit checks the table there, makes it active
 * and starts saving it to the inactive EEPROM slot (docs/protocol.md). */
void link_poll(void);

/* Once per frame period (main loop): a frame left incomplete for about
 * 25 ms is abandoned, so a truncated frame cannot swallow the host's
 * retransmission. */
void link_tick(void);

/* Receive errors counted by the UART (overrun, framing, ring full). */
uint16_t link_rx_errors(void);

#endif
