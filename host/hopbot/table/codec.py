"""The binary trajectory table (.hbt): dataclasses, encoder, decoder, validation.

The byte layout comes from ``table_layout`` (generated from
shared/trajectory_format/layout.toml); the rules checked by
:func:`validate` are the ones the firmware checks at boot (firmware/table.c)
and are listed in shared/trajectory_format/README.md.
"""

from __future__ import annotations

import binascii
import struct
from dataclasses import asdict, dataclass
from typing import Any

from hopbot.table import layout as L

_CODES = {"u8": "B", "i8": "b", "u16": "H", "i16": "h", "u32": "I", "i32": "i"}


class TableError(ValueError):
    """Bytes that are not a valid trajectory table, or a table that breaks a rule."""


def _format(record: str) -> struct.Struct:
    return struct.Struct("<" + "".join(f"{count}{_CODES[typ]}"
                                       for _, typ, count, _ in L.RECORDS[record]))


_STRUCTS = {rec: _format(rec) for rec in L.RECORDS}
assert all(_STRUCTS[rec].size == L.SIZES[rec] for rec in L.RECORDS)


def _pack(record: str, values: dict[str, Any]) -> bytes:
    flat: list[int] = []
    for name, _, count, _ in L.RECORDS[record]:
        value = values[name]
        flat.extend(value if count > 1 else [value])
    try:
        return _STRUCTS[record].pack(*flat)
    except struct.error as exc:
        raise TableError(f"{record} value out of range for its field: {values} ({exc})") \
            from exc


def _unpack(record: str, data: bytes, offset: int) -> dict[str, Any]:
    flat = list(_STRUCTS[record].unpack_from(data, offset))
    out: dict[str, Any] = {}
    for name, _, count, _ in L.RECORDS[record]:
        out[name] = tuple(flat[:count]) if count > 1 else flat[0]
        del flat[:count]
    return out


def crc16(data: bytes) -> int:
    """CRC-16/XMODEM (poly 0x1021, init 0, no reflection): avr-libc _crc_xmodem_update."""
    return binascii.crc_hqx(data, 0)


@dataclass(frozen=True)
class Segment:
    """Forward differences of one stretch of a joint's pulse polynomial."""

    frames: int
    shift: int
    d: tuple[int, ...]   # D0 (Q16 + 0x8000), D1..D6 (Q(16 + shift))


@dataclass(frozen=True)
class Phase:
    kind: int
    end_rule: int
    next: int
    frames: int
    blank_frames: int
    # after a run's last touchdown this phase plays frames 0 .. stop_frames - 1
    # and the run ends holding the last of them; 0: the hold posture at once
    stop_frames: int
    segments: tuple[tuple[Segment, ...], ...]   # per joint


@dataclass(frozen=True)
class Joint:
    min_tick: int
    max_tick: int
    stand_tick: int
    hold_tick: int
    neutral_tick: int
    direction: int
    ticks_per_rad_q16: int
    zero_angle_q16: int


@dataclass(frozen=True)
class Table:
    frame_ticks: int
    idle_frames: int
    hops: int
    debounce_ticks: int
    start_phase: int
    joints: tuple[Joint, ...]
    phases: tuple[Phase, ...]
    timer_hz: int = L.TIMER_HZ

    @property
    def frame_cycles(self) -> int:
        return self.frame_ticks * L.PRESCALER


def validate(t: Table) -> None:
    """Raise TableError unless the table obeys every rule the firmware checks."""
    if t.timer_hz != L.TIMER_HZ:
        raise TableError(f"timer_hz {t.timer_hz} is not the firmware's {L.TIMER_HZ}")
    if not L.MIN_FRAME_TICKS <= t.frame_ticks <= 0xFFFF:
        raise TableError(f"frame_ticks {t.frame_ticks} outside {L.MIN_FRAME_TICKS}..65535")
    if not 1 <= t.debounce_ticks <= L.MAX_DEBOUNCE_TICKS:
        raise TableError(f"debounce_ticks {t.debounce_ticks} outside 1..{L.MAX_DEBOUNCE_TICKS}")
    if not 1 <= len(t.phases) <= L.MAX_PHASES:
        raise TableError(f"{len(t.phases)} phases: need 1..{L.MAX_PHASES}")
    if not 0 <= t.start_phase < len(t.phases):
        raise TableError(f"start_phase {t.start_phase} is not a phase index")
    if len(t.joints) != L.JOINTS:
        raise TableError(f"{len(t.joints)} joints: need {L.JOINTS}")
    for j, jt in enumerate(t.joints):
        if not 1 <= jt.min_tick <= jt.max_tick < t.frame_ticks - 1:
            raise TableError(f"joint {j}: clamp {jt.min_tick}..{jt.max_tick} ticks must be "
                             f"ordered, from 1 tick (a pin is high OCR1x + 1 ticks) and "
                             f"below the frame ({t.frame_ticks} ticks) minus 1")
        for name in ("stand_tick", "hold_tick"):
            if not jt.min_tick <= getattr(jt, name) <= jt.max_tick:
                raise TableError(f"joint {j}: {name} {getattr(jt, name)} outside the clamp")
        if jt.direction not in (1, -1):
            raise TableError(f"joint {j}: direction {jt.direction} is not +1 or -1")
    for p, ph in enumerate(t.phases):
        if ph.kind not in (L.KIND_LAUNCH, L.KIND_FLIGHT, L.KIND_STANCE):
            raise TableError(f"phase {p}: unknown kind {ph.kind}")
        if ph.end_rule not in (L.END_TIME, L.END_TOUCHDOWN):
            raise TableError(f"phase {p}: unknown end rule {ph.end_rule}")
        if not 0 <= ph.next < len(t.phases):
            raise TableError(f"phase {p}: next {ph.next} is not a phase index")
        if not 1 <= ph.frames <= 0xFFFF or not 0 <= ph.blank_frames <= ph.frames:
            raise TableError(f"phase {p}: frames {ph.frames} / blank {ph.blank_frames} invalid")
        if not 0 <= ph.stop_frames <= ph.frames:
            raise TableError(f"phase {p}: stop_frames {ph.stop_frames} outside 0..{ph.frames} "
                             "(its frames)")
        if len(ph.segments) != L.JOINTS:
            raise TableError(f"phase {p}: segments for {len(ph.segments)} joints")
        for j, segs in enumerate(ph.segments):
            if not segs:
                raise TableError(f"phase {p} joint {j}: no segments")
            for s in segs:
                if not 1 <= s.frames <= L.MAX_SEGMENT_FRAMES or not 0 <= s.shift <= L.MAX_SHIFT \
                        or len(s.d) != L.DIFFS:
                    raise TableError(f"phase {p} joint {j}: bad segment {s}")
            if sum(s.frames for s in segs) != ph.frames:
                raise TableError(f"phase {p} joint {j}: segments cover "
                                 f"{sum(s.frames for s in segs)} frames, phase has {ph.frames}")


def encode(t: Table) -> bytes:
    """The table's bytes, CRC included. Validates first."""
    validate(t)
    seg_start = L.SIZES["header"] + L.JOINTS * L.SIZES["joint"] + len(t.phases) * L.SIZES["phase"]
    seg_bytes = bytearray()
    phase_bytes = bytearray()
    for ph in t.phases:
        offsets, counts = [], []
        for segs in ph.segments:
            offsets.append(seg_start + len(seg_bytes))
            counts.append(len(segs))
            for s in segs:
                seg_bytes += _pack("segment", {"frames": s.frames, "shift": s.shift, "d": s.d})
        phase_bytes += _pack("phase", {"kind": ph.kind, "end_rule": ph.end_rule,
                                       "next": ph.next, "frames": ph.frames,
                                       "blank_frames": ph.blank_frames,
                                       "stop_frames": ph.stop_frames,
                                       "seg_offset": offsets, "seg_count": counts})
    length = seg_start + len(seg_bytes) + L.SIZES["trailer"]
    if length > L.CAPACITY:
        raise TableError(f"table needs {length} bytes, the firmware holds {L.CAPACITY}: "
                         "pack at a lower frame rate, or plan shorter phases (a "
                         "hop-to-rest plan: a shorter `hopbot plan --rest`)")
    header = _pack("header", {"magic": L.MAGIC, "version": L.VERSION, "length": length,
                              "timer_hz": t.timer_hz, "frame_ticks": t.frame_ticks,
                              "idle_frames": t.idle_frames, "hops": t.hops,
                              "debounce_ticks": t.debounce_ticks,
                              "n_phases": len(t.phases), "start_phase": t.start_phase})
    joints = b"".join(_pack("joint", asdict(jt)) for jt in t.joints)
    body = header + joints + bytes(phase_bytes) + bytes(seg_bytes)
    return body + _pack("trailer", {"crc": crc16(body)})


def decode(data: bytes) -> Table:
    """Parse and validate table bytes (the checks the firmware makes at boot)."""
    if len(data) < L.SIZES["header"] + L.SIZES["trailer"]:
        raise TableError(f"{len(data)} bytes is too short for a table")
    h = _unpack("header", data, 0)
    if h["magic"] != L.MAGIC:
        raise TableError(f"bad magic {h['magic']:#010x} (want {L.MAGIC:#010x}): not a table")
    if h["version"] != L.VERSION:
        raise TableError(f"table format version {h['version']}, this hopbot reads "
                         f"{L.VERSION}: repack it")
    length = h["length"]
    if not L.SIZES["header"] + L.SIZES["trailer"] <= length <= min(len(data), L.CAPACITY):
        raise TableError(f"length field {length} does not fit the {len(data)} bytes given "
                         f"(capacity {L.CAPACITY})")
    crc = _unpack("trailer", data, length - L.SIZES["trailer"])["crc"]
    if crc16(data[:length - L.SIZES["trailer"]]) != crc:
        raise TableError("CRC mismatch: the table is corrupt")
    n = h["n_phases"]
    joint0 = L.SIZES["header"]
    phase0 = joint0 + L.JOINTS * L.SIZES["joint"]
    seg_lo, seg_hi = phase0 + n * L.SIZES["phase"], length - L.SIZES["trailer"]
    if seg_lo > seg_hi or not 1 <= n <= L.MAX_PHASES:
        raise TableError(f"{n} phases do not fit the table")
    joints = tuple(Joint(**_unpack("joint", data, joint0 + j * L.SIZES["joint"]))
                   for j in range(L.JOINTS))
    phases = []
    for p in range(n):
        rec = _unpack("phase", data, phase0 + p * L.SIZES["phase"])
        per_joint = []
        for j in range(L.JOINTS):
            off, count = rec["seg_offset"][j], rec["seg_count"][j]
            if off < seg_lo or off + count * L.SIZES["segment"] > seg_hi:
                raise TableError(f"phase {p} joint {j}: segments outside the table")
            segs = []
            for i in range(count):
                s = _unpack("segment", data, off + i * L.SIZES["segment"])
                segs.append(Segment(s["frames"], s["shift"], tuple(s["d"])))
            per_joint.append(tuple(segs))
        phases.append(Phase(rec["kind"], rec["end_rule"], rec["next"], rec["frames"],
                            rec["blank_frames"], rec["stop_frames"], tuple(per_joint)))
    t = Table(frame_ticks=h["frame_ticks"], idle_frames=h["idle_frames"], hops=h["hops"],
              debounce_ticks=h["debounce_ticks"], start_phase=h["start_phase"],
              joints=joints, phases=tuple(phases), timer_hz=h["timer_hz"])
    validate(t)
    return t
