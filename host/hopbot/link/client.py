"""The serial link to the board: framing, the client, and a pyserial transport.

docs/protocol.md is the specification; the numbers and reply layouts come
from protocol.py, generated like firmware/link_proto.h from
shared/link_protocol/protocol.toml (hopbot.link.protogen). A frame is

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

from hopbot.link import protocol as P
from hopbot.table import layout as L

DEFAULT_BAUD = 250_000
# Largest table the board takes over the link: an EEPROM slot (2048 bytes)
# minus its header (firmware/store.h STORE_CAPACITY; identify reports it).
UPLOAD_CAPACITY = 2040
# Sent before every retransmission: enough non-SOF bytes to complete any
# partial frame the board may be stuck in (a truncated frame would otherwise
# swallow the retransmission), after which its parser hunts for SOF again.
# 0xFF: after a stray SOF it is an impossible LEN, so filler never frames.
FILLER = b"\xff" * (P.MAX_PAYLOAD + 6)
# After a NAK, how long to still wait for the reply (the NAK may have been
# for stray bytes before the request) before retransmitting.
NAK_GRACE_S = 0.03
# One EEPROM byte write takes ~8.5 ms on the ATmega128 (datasheet 2467,
# "EEPROM Programming Time": 8448 cycles of the 1 MHz calibrated oscillator),
# a margin added: the board saves an upload in the background at that rate.
EEPROM_WRITE_S = 0.0095
# How often to ask whether a background save has ended.
SAVE_POLL_S = 0.05

STATE_TEXT = {
    L.KIND_LAUNCH: "launch", L.KIND_FLIGHT: "flight", L.KIND_STANCE: "stance",
    L.STATE_IDLE: "idle", L.STATE_HOLD: "hold (touchdown overdue)",
    L.STATE_DONE: "done (the run is over: holding its end posture)",
    L.STATE_FAULT: "fault hold (watchdog reset)",
    P.STATE_STOPPED: "stopped (holding)",
}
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
                         f"{P.REFUSAL_TEXT.get(reason, f'reason {reason}')} (code {reason}); "
                         "the previous table stays active")


class DeviceError(LinkError):
    """The board answered with an error status."""

    def __init__(self, cmd: int, status: int):
        self.status = status
        super().__init__(f"board error on command {cmd:#04x}: "
                         f"{P.ERROR_TEXT.get(status, f'status {status}')}")


def crc16(data: bytes) -> int:
    return binascii.crc_hqx(data, 0)


def encode_frame(seq: int, cmd: int, payload: bytes = b"") -> bytes:
    if len(payload) > P.MAX_PAYLOAD:
        raise ValueError(f"payload of {len(payload)} bytes exceeds {P.MAX_PAYLOAD}")
    head = bytes([P.SOF, len(payload), seq & 0xFF, cmd & 0xFF]) + payload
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
            start = self.buf.find(P.SOF)
            if start < 0:
                self.buf.clear()
                return out
            del self.buf[:start]
            if len(self.buf) < 2:
                return out
            n = self.buf[1]
            if n > P.MAX_PAYLOAD:
                del self.buf[:1]
                out.append(None)
                continue
            if len(self.buf) < n + 6:
                return out
            body = bytes(self.buf[1:n + 4])
            crc = self.buf[n + 4] | self.buf[n + 5] << 8
            if crc16(bytes([P.SOF]) + body) != crc:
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


Identity = P.IdentifyFields


class Status(P.StatusFields):
    """The status reply, fields as in shared/link_protocol/protocol.toml."""

    def describe(self) -> str:
        if self.save_left:
            saved = (f"saving to EEPROM: {self.save_left} bytes to go (~"
                     f"{self.save_left * EEPROM_WRITE_S:.1f} s); a reset before the end boots the "
                     "previous table")
        else:
            saved = "save to EEPROM failed: a reset boots the previous table" \
                if self.save_failed else "saved in EEPROM"
        return "\n".join([
            f"state: {STATE_TEXT.get(self.state, hex(self.state))}",
            f"table: {P.SOURCE_TEXT.get(self.source, self.source)}, id {self.table_id}, "
            f"{self.table_len} bytes, CRC {self.table_crc:#06x}"
            + (f"; {saved}" if self.source != P.SRC_FLASH else ""),
            f"hops landed: {self.hops_landed}",
            f"last fault: {'watchdog reset at boot' if self.fault else 'none'}; last refused "
            f"table: {P.REFUSAL_TEXT.get(self.last_refusal, self.last_refusal)}",
            f"link: {self.frames} frames, {self.crc_errors} CRC errors, {self.len_errors} "
            f"length errors, {self.skipped} stray bytes, {self.rx_errors} UART errors, "
            f"{self.duplicates} retransmissions answered from cache, {self.gaps} partial "
            "frames dropped after a silence (counters stop at 65535)",
        ])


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
                    if f.cmd == P.CMD_NAK:
                        self.naks += 1
                        deadline = min(deadline, self.clock() + NAK_GRACE_S)
                    elif f.seq == self.seq and f.cmd == cmd | P.REPLY and f.payload:
                        return f.payload
        raise NoAnswer(f"no answer from the board to command {cmd:#04x} after "
                       f"{self.retries + 1} tries (is it powered, on this port, at this "
                       "baud rate?)")

    def _ok(self, cmd: int, payload: bytes = b"", extra_timeout: float = 0.0) -> bytes:
        r = self.request(cmd, payload, extra_timeout)
        if r[0] == P.E_REFUSED and len(r) > 1:
            raise Refused(r[1])
        if r[0] != P.OK:
            raise DeviceError(cmd, r[0])
        return r

    def identify(self) -> Identity:
        r = self._ok(P.CMD_IDENTIFY)
        if len(r) >= 2 and r[1] != P.VERSION:
            raise VersionMismatch(f"board speaks serial protocol {r[1]}, this hopbot speaks "
                                  f"{P.VERSION}: {REFLASH_HINT}")
        if len(r) < P.IDENTIFY_SIZE:
            raise LinkError(f"short identify reply ({len(r)} bytes)")
        return Identity.unpack(r)

    def handshake(self) -> Identity:
        ident = self.identify()
        if ident.proto_hash != P.PROTO_HASH:
            raise VersionMismatch(
                f"board firmware speaks protocol {ident.proto_version} with hash "
                f"{ident.proto_hash:#010x}, this hopbot's is {P.PROTO_HASH:#010x}: "
                f"{REFLASH_HINT}")
        if ident.format_version != L.VERSION or ident.format_hash != L.FORMAT_HASH:
            raise VersionMismatch(
                f"board firmware was built for table format {ident.format_version} "
                f"(hash {ident.format_hash:#010x}), this hopbot packs format {L.VERSION} "
                f"(hash {L.FORMAT_HASH:#010x}): {REFLASH_HINT}")
        return ident

    def status(self) -> Status:
        r = self._ok(P.CMD_STATUS)
        if len(r) < P.STATUS_SIZE:
            raise LinkError(f"short status reply ({len(r)} bytes)")
        return Status.unpack(r)

    def wait_saved(self, sleep: Callable[[float], None] = time.sleep) -> Status:
        """Wait until the board has saved its last upload to EEPROM (each byte takes
        ~8.5 ms on silicon); raises LinkError if the save failed."""
        st = self.status()
        deadline = self.clock() + st.save_left * EEPROM_WRITE_S + 1.0
        while st.save_left:
            if self.clock() > deadline:
                raise LinkError(f"the board is still saving ({st.save_left} bytes to go)")
            sleep(SAVE_POLL_S)
            st = self.status()
        if st.save_failed:
            raise LinkError("the board could not save the table to EEPROM (a byte did not "
                            "read back): it plays it until a reset, then the previous one")
        return st

    def upload(self, data: bytes, capacity: int | None = None, chunk: int = P.MAX_CHUNK,
               progress: Callable[[int, int], None] | None = None) -> None:
        """Stage, commit and activate a table; raises Refused with the board's reason.

        The table plays as soon as this returns; the board saves it to EEPROM in
        the background (:meth:`wait_saved`). An upload while the previous one is
        still being saved waits for that save first."""
        if capacity is not None and len(data) > capacity:
            raise LinkError(f"table of {len(data)} bytes exceeds the board's upload "
                            f"capacity of {capacity} bytes: use a lower --frame-rate or "
                            "shorter phases")
        if len(data) < L.SIZES["header"] + L.SIZES["trailer"]:
            raise LinkError(f"{len(data)} bytes is too short for a table")
        crc = crc16(data[:-2])
        begin = struct.pack("<HH", len(data), crc)
        try:
            self._ok(P.CMD_BEGIN, begin)
        except DeviceError as exc:
            if exc.status != P.E_SAVING:
                raise
            self.wait_saved()
            self._ok(P.CMD_BEGIN, begin)
        for off in range(0, len(data), chunk):
            part = data[off:off + chunk]
            self._ok(P.CMD_CHUNK, struct.pack("<H", off) + part)
            if progress:
                progress(off + len(part), len(data))
        # Validation in RAM; a refusal reloads the previous table from EEPROM.
        self._ok(P.CMD_COMMIT, struct.pack("<H", crc), 0.1)

    def read_table(self, length: int, chunk: int = P.MAX_CHUNK) -> bytes:
        out = bytearray()
        while len(out) < length:
            n = min(chunk, length - len(out))
            r = self._ok(P.CMD_READ, struct.pack("<HB", len(out), n))
            if len(r) != n + 1:
                raise LinkError(f"read reply of {len(r) - 1} bytes, asked for {n}")
            out += r[1:]
        return bytes(out)

    def start(self, hops: int | None = None) -> None:
        payload = b"" if hops is None else struct.pack("<H", hops)
        self._ok(P.CMD_START, payload)

    def stop(self) -> None:
        self._ok(P.CMD_STOP)
