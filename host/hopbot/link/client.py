"""The serial link to the board: framing, the client, and a pyserial transport.

docs/protocol.md is the specification; the numbers below mirror
firmware/link_proto.h (tests/test_link_host.py compiles that header and
compares). A frame is

    SOF(0x7E) LEN SEQ CMD PAYLOAD[LEN] CRC16

with CRC-16/XMODEM (``binascii.crc_hqx``) over SOF..PAYLOAD, little-endian.
Every request gets a reply with the same SEQ and ``CMD | 0x80`` whose first
payload byte is a status; a frame the board drops (bad CRC or length) draws a
NAK. The client retransmits a request (same SEQ) after a timeout or a NAK;
the board answers a retransmitted command with side effects from its reply
cache instead of running it twice.
"""

from __future__ import annotations

import binascii
import random
import struct
import time
from dataclasses import dataclass
from typing import Callable, Protocol

from hopbot.table import layout as L

PROTO_VERSION = 1
SOF = 0x7E
MAX_PAYLOAD = 248
MAX_CHUNK = 240
REPLY = 0x80

CMD_IDENTIFY = 0x01
CMD_STATUS = 0x02
CMD_BEGIN = 0x10
CMD_CHUNK = 0x11
CMD_COMMIT = 0x12
CMD_READ = 0x13
CMD_START = 0x20
CMD_STOP = 0x21
CMD_NAK = 0xFF

OK = 0
E_LENGTH = 1
E_UNKNOWN = 2
E_TOO_BIG = 3
E_NO_UPLOAD = 4
E_OFFSET = 5
E_INCOMPLETE = 6
E_CRC = 7
E_REFUSED = 8
E_BUSY = 9
E_RANGE = 10

SRC_FLASH = 0
SRC_SLOT0 = 1
SRC_SLOT1 = 2
STATE_STOPPED = 0x14
HOPS_TABLE = 0xFFFF

DEFAULT_BAUD = 250_000
# Largest table the board takes over the link: an EEPROM slot (2048 bytes)
# minus its header (firmware/store.h STORE_CAPACITY; identify reports it).
UPLOAD_CAPACITY = 2040
# Sent before every retransmission: enough non-SOF bytes to complete any
# partial frame the board may be stuck in (a truncated frame would otherwise
# swallow the retransmission), after which its parser hunts for SOF again.
# 0xFF: after a stray SOF it is an impossible LEN, so filler never frames.
FILLER = b"\xff" * (MAX_PAYLOAD + 6)
# After a NAK, how long to still wait for the reply (the NAK may have been
# for stray bytes before the request) before retransmitting.
NAK_GRACE_S = 0.03
# One EEPROM byte write takes up to ~8.5 ms on the ATmega128: the board
# answers an upload chunk only once its bytes are stored.
EEPROM_WRITE_S = 0.0095

STATUS_TEXT = {
    OK: "ok", E_LENGTH: "bad payload length", E_UNKNOWN: "unknown command",
    E_TOO_BIG: "table larger than the upload capacity",
    E_NO_UPLOAD: "no upload in progress", E_OFFSET: "chunk offset out of order",
    E_INCOMPLETE: "upload incomplete", E_CRC: "staged bytes do not match the CRC",
    E_REFUSED: "table refused", E_BUSY: "robot is moving (stop it first)",
    E_RANGE: "read outside the active table",
}
# firmware/table.h enum table_status
REFUSAL_TEXT = {
    1: "bad magic", 2: "bad format version", 3: "bad length", 4: "bad CRC",
    5: "timer_hz is not 2 MHz", 6: "bad header (frame, debounce, phases)",
    7: "bad joint limits or postures", 8: "bad phase", 9: "bad segments",
    10: "a joint clamp outside the servo range 500..2500 us",
    11: "EEPROM slot did not read back valid",
}
STATE_TEXT = {
    L.KIND_LAUNCH: "launch", L.KIND_FLIGHT: "flight", L.KIND_STANCE: "stance",
    L.STATE_IDLE: "idle", L.STATE_HOLD: "hold (touchdown overdue)",
    L.STATE_DONE: "done (holding)", L.STATE_FAULT: "fault hold (watchdog reset)",
    STATE_STOPPED: "stopped (holding)",
}
SOURCE_TEXT = {SRC_FLASH: "built-in flash table", SRC_SLOT0: "EEPROM slot 0",
               SRC_SLOT1: "EEPROM slot 1"}
REFLASH_HINT = ("reflash the board with this hopbot's firmware: "
                "make -C firmware flash PROGRAMMER=avrisp2 PORT=usb "
                "(docs/hardware.md)")


class LinkError(Exception):
    """Any failure talking to the board."""


class PortError(LinkError):
    """The serial port does not exist or cannot be opened."""


class NoAnswer(LinkError):
    """No valid reply after every retransmission."""


class VersionMismatch(LinkError):
    """The board speaks another protocol version or table format."""


class Refused(LinkError):
    """The board refused the uploaded table (reason: table_status code)."""

    def __init__(self, reason: int):
        self.reason = reason
        super().__init__(f"table refused by the board: "
                         f"{REFUSAL_TEXT.get(reason, f'reason {reason}')} (code {reason}); "
                         "the previous table stays active")


class DeviceError(LinkError):
    """The board answered with an error status."""

    def __init__(self, cmd: int, status: int):
        self.status = status
        super().__init__(f"board error on command {cmd:#04x}: "
                         f"{STATUS_TEXT.get(status, f'status {status}')}")


def crc16(data: bytes) -> int:
    return binascii.crc_hqx(data, 0)


def encode_frame(seq: int, cmd: int, payload: bytes = b"") -> bytes:
    if len(payload) > MAX_PAYLOAD:
        raise ValueError(f"payload of {len(payload)} bytes exceeds {MAX_PAYLOAD}")
    head = bytes([SOF, len(payload), seq & 0xFF, cmd & 0xFF]) + payload
    return head + struct.pack("<H", crc16(head))


@dataclass(frozen=True)
class Frame:
    seq: int
    cmd: int
    payload: bytes


class FrameParser:
    """Incremental parser: hunt for SOF, take LEN (a LEN above the maximum
    restarts the hunt), check the CRC; after a bad CRC the search resumes at
    the byte after that SOF. Bad frames are reported as ``None`` entries."""

    def __init__(self) -> None:
        self.buf = bytearray()

    def feed(self, data: bytes) -> list[Frame | None]:
        self.buf += data
        out: list[Frame | None] = []
        while True:
            start = self.buf.find(SOF)
            if start < 0:
                self.buf.clear()
                return out
            del self.buf[:start]
            if len(self.buf) < 2:
                return out
            n = self.buf[1]
            if n > MAX_PAYLOAD:
                del self.buf[:1]
                out.append(None)
                continue
            if len(self.buf) < n + 6:
                return out
            body = bytes(self.buf[1:n + 4])
            crc = self.buf[n + 4] | self.buf[n + 5] << 8
            if crc16(bytes([SOF]) + body) != crc:
                # Unlike the board, the host can afford to rescan: a frame
                # may start inside the bytes this false start took.
                del self.buf[:1]
                out.append(None)
                continue
            del self.buf[:n + 6]
            out.append(Frame(body[1], body[2], body[3:]))


class Transport(Protocol):
    def write(self, data: bytes) -> None: ...

    def read_some(self, timeout: float) -> bytes: ...


class SerialTransport:
    """pyserial port: 8N1, no flow control."""

    def __init__(self, port: str, baud: int = DEFAULT_BAUD):
        import serial  # pyserial

        try:
            self.ser = serial.serial_for_url(port, baudrate=baud, timeout=0.05,
                                             write_timeout=2.0)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise PortError(f"cannot open serial port {port}: {exc}") from exc
        self.ser.reset_input_buffer()

    def write(self, data: bytes) -> None:
        self.ser.write(data)

    def read_some(self, timeout: float) -> bytes:
        # Changing pyserial's timeout reconfigures the port (tcsetattr):
        # only do it when the wait is much shorter than the current one.
        want = min(max(timeout, 0.0), 0.05)
        if want < self.ser.timeout * 0.5 or want > self.ser.timeout:
            self.ser.timeout = want
        first = self.ser.read(1)
        if not first:
            return b""
        return first + self.ser.read(self.ser.in_waiting)

    def close(self) -> None:
        self.ser.close()


@dataclass(frozen=True)
class Identity:
    proto_version: int
    format_version: int
    format_hash: int
    capacity: int
    max_chunk: int


@dataclass(frozen=True)
class Status:
    state: int
    source: int
    table_id: int
    table_len: int
    table_crc: int
    hops_landed: int
    fault: int
    last_refusal: int
    frames: int
    crc_errors: int
    len_errors: int
    skipped: int
    rx_errors: int
    duplicates: int
    uploading: int
    gaps: int

    def describe(self) -> str:
        return "\n".join([
            f"state: {STATE_TEXT.get(self.state, hex(self.state))}",
            f"table: {SOURCE_TEXT.get(self.source, self.source)}, id {self.table_id}, "
            f"{self.table_len} bytes, CRC {self.table_crc:#06x}",
            f"hops landed: {self.hops_landed}",
            f"last fault: {'watchdog reset at boot' if self.fault else 'none'}; last refused "
            f"table: {REFUSAL_TEXT.get(self.last_refusal, 'none') if self.last_refusal else 'none'}",
            f"link: {self.frames} frames, {self.crc_errors} CRC errors, {self.len_errors} "
            f"length errors, {self.skipped} stray bytes, {self.rx_errors} UART errors, "
            f"{self.duplicates} retransmissions answered from cache, {self.gaps} partial "
            "frames dropped after a silence",
        ])


_STATUS = struct.Struct("<BBBHHHHBBHHHHHHBH")
_IDENT = struct.Struct("<BBHIHBB")


class Client:
    """Requests with retransmission over any :class:`Transport`."""

    def __init__(self, transport: Transport, timeout: float = 0.25, retries: int = 10,
                 seq: int | None = None, clock: Callable[[], float] = time.monotonic):
        self.t = transport
        self.clock = clock
        self.timeout = timeout
        self.retries = retries
        self.seq = random.randrange(256) if seq is None else seq & 0xFF
        self.parser = FrameParser()
        self.retransmissions = 0
        self.naks = 0

    def request(self, cmd: int, payload: bytes = b"", extra_timeout: float = 0.0) -> bytes:
        """Send one request and return the reply payload (status byte first)."""
        self.seq = (self.seq + 1) & 0xFF
        frame = encode_frame(self.seq, cmd, payload)
        for attempt in range(self.retries + 1):
            if attempt:
                self.retransmissions += 1
            if attempt:
                self.parser = FrameParser()     # drop stale partial replies
            self.t.write(FILLER + frame if attempt else frame)
            deadline = self.clock() + self.timeout + extra_timeout
            while True:
                left = deadline - self.clock()
                if left <= 0:
                    break
                for f in self.parser.feed(self.t.read_some(left)):
                    if f is None:
                        continue
                    if f.cmd == CMD_NAK:
                        self.naks += 1
                        deadline = min(deadline, self.clock() + NAK_GRACE_S)
                    elif f.seq == self.seq and f.cmd == cmd | REPLY and f.payload:
                        return f.payload
        raise NoAnswer(f"no answer from the board to command {cmd:#04x} after "
                       f"{self.retries + 1} tries (is it powered, on this port, at this "
                       "baud rate?)")

    def _ok(self, cmd: int, payload: bytes = b"", extra_timeout: float = 0.0) -> bytes:
        r = self.request(cmd, payload, extra_timeout)
        if r[0] == E_REFUSED and len(r) > 1:
            raise Refused(r[1])
        if r[0] != OK:
            raise DeviceError(cmd, r[0])
        return r

    def identify(self) -> Identity:
        r = self._ok(CMD_IDENTIFY)
        if len(r) < _IDENT.size:
            raise LinkError(f"short identify reply ({len(r)} bytes)")
        v = _IDENT.unpack_from(r)
        return Identity(*v[1:6])

    def handshake(self) -> Identity:
        ident = self.identify()
        if ident.proto_version != PROTO_VERSION:
            raise VersionMismatch(f"board speaks serial protocol {ident.proto_version}, this "
                                  f"hopbot speaks {PROTO_VERSION}: {REFLASH_HINT}")
        if ident.format_version != L.VERSION or ident.format_hash != L.FORMAT_HASH:
            raise VersionMismatch(
                f"board firmware was built for table format {ident.format_version} "
                f"(hash {ident.format_hash:#010x}), this hopbot packs format {L.VERSION} "
                f"(hash {L.FORMAT_HASH:#010x}): {REFLASH_HINT}")
        return ident

    def status(self) -> Status:
        r = self._ok(CMD_STATUS)
        if len(r) < _STATUS.size:
            raise LinkError(f"short status reply ({len(r)} bytes)")
        return Status(*_STATUS.unpack_from(r)[1:])

    def upload(self, data: bytes, capacity: int | None = None, chunk: int = MAX_CHUNK,
               progress: Callable[[int, int], None] | None = None) -> None:
        """Stage, commit and activate a table; raises Refused with the board's reason."""
        if capacity is not None and len(data) > capacity:
            raise LinkError(f"table of {len(data)} bytes exceeds the board's upload "
                            f"capacity of {capacity} bytes: use a lower --frame-rate or "
                            "shorter phases")
        if len(data) < L.SIZES["header"] + L.SIZES["trailer"]:
            raise LinkError(f"{len(data)} bytes is too short for a table")
        crc = crc16(data[:-2])
        self._ok(CMD_BEGIN, struct.pack("<HH", len(data), crc), 8 * EEPROM_WRITE_S)
        for off in range(0, len(data), chunk):
            part = data[off:off + chunk]
            self._ok(CMD_CHUNK, struct.pack("<H", off) + part, len(part) * EEPROM_WRITE_S)
            if progress:
                progress(off + len(part), len(data))
        self._ok(CMD_COMMIT, struct.pack("<H", crc), 0.5)

    def read_table(self, length: int, chunk: int = MAX_CHUNK) -> bytes:
        out = bytearray()
        while len(out) < length:
            n = min(chunk, length - len(out))
            r = self._ok(CMD_READ, struct.pack("<HB", len(out), n))
            if len(r) != n + 1:
                raise LinkError(f"read reply of {len(r) - 1} bytes, asked for {n}")
            out += r[1:]
        return bytes(out)

    def start(self, hops: int | None = None) -> None:
        payload = b"" if hops is None else struct.pack("<H", hops)
        self._ok(CMD_START, payload)

    def stop(self) -> None:
        self._ok(CMD_STOP)
