/* link_proto.h: serial protocol numbers (docs/protocol.md, hopbot.link). */
#ifndef HB_LINK_PROTO_H
#define HB_LINK_PROTO_H

#define LINK_PROTO_VERSION 1
#define LINK_SOF 0x7E
#define LINK_MAX_PAYLOAD 248      /* bytes of payload in one frame */
#define LINK_MAX_CHUNK 240        /* table bytes in one upload chunk */
#define LINK_REPLY 0x80           /* reply cmd = request cmd | LINK_REPLY */

/* Requests */
#define LINK_CMD_IDENTIFY 0x01
#define LINK_CMD_STATUS 0x02
#define LINK_CMD_BEGIN 0x10
#define LINK_CMD_CHUNK 0x11
#define LINK_CMD_COMMIT 0x12
#define LINK_CMD_READ 0x13
#define LINK_CMD_START 0x20
#define LINK_CMD_STOP 0x21
/* Sent by the board for a frame it dropped (bad CRC or length). */
#define LINK_CMD_NAK 0xFF

/* Reply status, first payload byte of every reply */
#define LINK_OK 0
#define LINK_E_LENGTH 1           /* payload size wrong for the command */
#define LINK_E_UNKNOWN 2          /* no such command */
#define LINK_E_TOO_BIG 3          /* table larger than the upload capacity */
#define LINK_E_NO_UPLOAD 4        /* chunk or commit without a begin */
#define LINK_E_OFFSET 5           /* chunk would leave a gap or overrun */
#define LINK_E_INCOMPLETE 6       /* commit before every byte arrived */
#define LINK_E_CRC 7              /* staged bytes do not match the CRC */
#define LINK_E_REFUSED 8          /* table invalid; 2nd byte: table_status */
#define LINK_E_BUSY 9             /* start while the robot moves */
#define LINK_E_RANGE 10           /* read outside the active table */
#define LINK_E_SAVING 11          /* begin while the last upload is saved */

/* Table sources in the status reply */
#define LINK_SRC_FLASH 0
#define LINK_SRC_SLOT0 1
#define LINK_SRC_SLOT1 2

/* ctl_phase_id after a stop command or a table swap (the HBT_STATE_*
 * values of the table format stop at 0x13). */
#define LINK_STATE_STOPPED 0x14

/* start: hops value that means "as the table says" */
#define LINK_HOPS_TABLE 0xFFFF

#endif
