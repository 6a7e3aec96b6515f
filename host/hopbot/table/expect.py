"""Bit-exact model of the firmware: each servo pin's pulse width in every PWM frame.

This is the specification of shared/trajectory_format/README.md ("Firmware
behaviour") written as Python, independent of the C code in firmware/. It
works in CPU cycles from the start of PWM frame 0 (Timer1 start): frame k
spans [k F, (k + 1) F) with F = frame_ticks * prescaler. A pulse is the time
the OC1A/B/C pin stays high from the frame start, in ticks.

The contact timeline (foot switch edges) is a text file:

    # comment
    initial closed          # optional, default closed (standing robot)
    0.8125 open             # time in s from the start of frame 0, new state
    1.1342 closed

Times are converted to cycles as floor(t * 16e6 + 0.5) (the harness does
the same in C with the same double arithmetic).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hopbot.table import layout as L
from hopbot.table.codec import Phase, Table

NEVER = 1 << 62
INT32 = 1 << 32


class TimelineError(ValueError):
    """A contact timeline file that cannot be read."""


@dataclass(frozen=True)
class Timeline:
    """Foot switch: state before the first edge, then (cycle, closed) edges."""

    initial_closed: bool
    edges: tuple[tuple[int, bool], ...]


def to_cycles(seconds: float) -> int:
    return math.floor(seconds * L.CPU_HZ + 0.5)


def parse_timeline(text: str, where: str = "timeline") -> Timeline:
    initial: bool | None = None
    edges: list[tuple[int, bool]] = []
    states = {"closed": True, "open": False}
    for no, raw in enumerate(text.splitlines(), 1):
        line = raw.split("#", 1)[0].split()
        if not line:
            continue
        if len(line) != 2 or line[1] not in states:
            raise TimelineError(f"{where} line {no}: expected 'TIME open|closed' or "
                                f"'initial open|closed', got {raw.strip()!r}")
        state = states[line[1]]
        if line[0] == "initial":
            if initial is not None or edges:
                raise TimelineError(f"{where} line {no}: 'initial' must come first, once")
            initial = state
            continue
        try:
            t = float(line[0])
        except ValueError:
            raise TimelineError(f"{where} line {no}: {line[0]!r} is not a time in s") from None
        if not math.isfinite(t) or t < 0:
            raise TimelineError(f"{where} line {no}: time {line[0]} must be >= 0 s")
        cycle = to_cycles(t)
        prev_state = edges[-1][1] if edges else (True if initial is None else initial)
        if edges and cycle <= edges[-1][0]:
            raise TimelineError(f"{where} line {no}: time {line[0]} s is not after the "
                                "previous edge (times must increase)")
        if state == prev_state:
            raise TimelineError(f"{where} line {no}: the switch is already {line[1]}")
        edges.append((cycle, state))
    return Timeline(True if initial is None else initial, tuple(edges))


def read_timeline(path: str | Path) -> Timeline:
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise TimelineError(f"cannot read contact timeline {path}: {exc.strerror}") from exc
    return parse_timeline(text, str(path))


def format_timeline(tl: Timeline) -> str:
    lines = ["# hopbot contact timeline: time (s from PWM frame 0) and switch state",
             f"initial {'closed' if tl.initial_closed else 'open'}"]
    lines += [f"{c / L.CPU_HZ:.10f} {'closed' if s else 'open'}" for c, s in tl.edges]
    return "\n".join(lines) + "\n"


def _wrap32(x: int) -> int:
    return ((x + (1 << 31)) % INT32) - (1 << 31)


def phase_pulses(phase: Phase) -> np.ndarray:
    """Unclamped pulses (frames, joints) of one phase: forward differencing in int32."""
    out = np.zeros((phase.frames, L.JOINTS), dtype=np.int64)
    for j, segs in enumerate(phase.segments):
        n = 0
        for seg in segs:
            d = list(seg.d)
            for i in range(seg.frames):
                out[n, j] = d[0] >> L.FRAC_BITS
                n += 1
                if i + 1 < seg.frames:
                    d[0] = _wrap32(d[0] + (d[1] >> seg.shift))
                    for k in range(1, L.DIFFS - 1):
                        d[k] = _wrap32(d[k] + d[k + 1])
    return out


@dataclass(frozen=True)
class Touchdown:
    """One accepted touchdown: debounced instant and the frame the next phase starts."""

    phase_start_frame: int     # first frame of the touchdown phase instance
    debounced_cycle: int       # when the switch counted as down (>= blank end)
    first_frame: int           # first frame of the following phase (or of done)


@dataclass(frozen=True)
class Run:
    pulses: np.ndarray         # (frames, joints) clamped ticks
    phase: np.ndarray          # (frames,) phase id: kind or STATE_*
    touchdowns: tuple[Touchdown, ...]
    done_frame: int | None     # first frame of the run's end (phase STATE_DONE)


def debounced_intervals(table: Table, tl: Timeline) -> list[tuple[int, int]]:
    """[start, end) cycle intervals in which the switch counts as closed."""
    db = table.debounce_ticks * L.PRESCALER
    out: list[tuple[int, int]] = []
    start = -NEVER if tl.initial_closed else None
    for cycle, closed in tl.edges:
        if closed:
            start = cycle + db
        else:
            if start is not None and cycle > start:
                out.append((start, cycle))
            start = None
    if start is not None:
        out.append((start, NEVER))
    return out


def _touchdown(intervals: list[tuple[int, int]], blank_cycle: int) -> int | None:
    for lo, hi in intervals:
        if hi > blank_cycle:
            return max(lo, blank_cycle)
    return None


# Cycles from the debounce end (closing edge + DB) to the firmware's check
# of the write deadline (TCNT1 < frame_ticks - write_guard_ticks in
# control_touchdown), in simavr, with the core asleep or in the main loop:
#   24  INT4_vect: simavr takes the interrupt 3 cycles after the edge, the
#       vector's jmp (3), the prologue (16) and the PINE test (2) come
#       before TCNT3 is read for OCR3A = TCNT3 + debounce_ticks;
#    6  the Timer3 compare match comes at the first tick after that count
#       (1..8 cycles; Timer3 keeps one phase to the frame grid from
#       pwm_run on, and the measured total puts it at 6);
#   59  TIMER3_COMPA_vect: jmp (3), prologue (35), OCIE3A off, the PINE
#       test and fsw_down (10), the call (4) and control_touchdown's
#       checks of armed and TOV1 (7) before TCNT1 is read.
# The touchdown thus takes effect a frame later when td + G + 89 cycles
# reaches the frame end. Measured by a sweep over the deadline
# (tests/test_firmware.py::test_touchdown_deadline_is_the_models); on
# silicon each interrupt takes 4 (from sleep 8) cycles more to enter.
TOUCHDOWN_LATENCY_CYCLES = 89


def simulate(table: Table, tl: Timeline, frames: int | None = None,
             fault: bool = False) -> Run:
    """Pulses of every frame. Without ``frames``, run until 10 frames after the
    run ended (its last touchdown's phase played to its stop frame), or until 2 s
    after the timeline's last edge if it never does."""
    F = table.frame_cycles
    guard = L.WRITE_GUARD_TICKS * L.PRESCALER + TOUCHDOWN_LATENCY_CYCLES
    hold = [jt.hold_tick for jt in table.joints]
    stand = [jt.stand_tick for jt in table.joints]
    last_edge = tl.edges[-1][0] if tl.edges else 0
    limit = frames if frames is not None else \
        max(last_edge + 2 * L.CPU_HZ, 0) // F + table.idle_frames + 1
    pulses: list[list[int]] = []
    ids: list[int] = []
    touchdowns: list[Touchdown] = []
    cache: dict[int, np.ndarray] = {}
    done: int | None = None

    def emit(row: list[int], pid: int) -> bool:
        pulses.append(row)
        ids.append(pid)
        return len(pulses) < limit

    def finish(pid: int, row: list[int]) -> None:
        stop = frames if frames is not None else min(limit, len(pulses) + 10)
        while len(pulses) < stop:
            emit(row, pid)

    if fault:
        finish(L.STATE_FAULT, hold)
        return _run(table, pulses, ids, touchdowns, None)
    for _ in range(table.idle_frames):
        if not emit(stand, L.STATE_IDLE):
            return _run(table, pulses, ids, touchdowns, None)
    intervals = debounced_intervals(table, tl)
    p, f0, landed = table.start_phase, table.idle_frames, 0
    while len(pulses) < limit:
        ph = table.phases[p]
        if p not in cache:
            cache[p] = phase_pulses(ph)
        values = cache[p]
        if ph.end_rule == L.END_TIME:
            for i in range(ph.frames):
                if not emit(values[i].tolist(), ph.kind):
                    break
            p, f0 = ph.next, f0 + ph.frames
            continue
        td = _touchdown(intervals, (f0 + ph.blank_frames) * F)
        end = NEVER if td is None else (td + guard) // F + 1
        k = f0
        while k < end and len(pulses) < limit:
            i = k - f0
            emit(values[i].tolist() if i < ph.frames else hold,
                 ph.kind if i < ph.frames else L.STATE_HOLD)
            k += 1
        if td is None or len(pulses) >= limit:
            break
        touchdowns.append(Touchdown(f0, td, end))
        landed += 1
        p, f0 = ph.next, end
        if table.hops and landed >= table.hops:
            # The last touchdown's phase plays its first stop_frames frames, no
            # touchdown or time end counted, and the run holds the last of them.
            last = table.phases[p]
            if p not in cache:
                cache[p] = phase_pulses(last)
            done = f0 + last.stop_frames
            if frames is None:
                limit = max(limit, done + 10)
            row = hold
            for i in range(last.stop_frames):
                row = cache[p][i].tolist()
                if not emit(row, last.kind):
                    break
            finish(L.STATE_DONE, row)
            break
    return _run(table, pulses[:limit] if frames is None else pulses, ids, touchdowns, done)


def _run(table: Table, pulses: list[list[int]], ids: list[int],
         touchdowns: list[Touchdown], done: int | None) -> Run:
    arr = np.array(pulses, dtype=np.int64).reshape(-1, L.JOINTS)
    lo = np.array([jt.min_tick for jt in table.joints])
    hi = np.array([jt.max_tick for jt in table.joints])
    return Run(np.clip(arr, lo, hi), np.array(ids[:len(arr)], dtype=np.int64),
               tuple(touchdowns), done)


# Interrupt latencies the model does not follow cycle by cycle (README,
# "Timing tolerance"): an edge waits for the frame computation when it comes
# early in a frame, and a few more microseconds for the interrupt itself.
EARLY_WINDOW_US = 150.0
LATENCY_US = 20.0
MARGIN_US = 30.0


def hazards(table: Table, tl: Timeline) -> list[str]:
    """Edges whose outcome depends on interrupt latency: the model may differ there."""
    F = table.frame_cycles
    us = L.CPU_HZ // 1_000_000
    db = table.debounce_ticks * L.PRESCALER
    guard = L.WRITE_GUARD_TICKS * L.PRESCALER + TOUCHDOWN_LATENCY_CYCLES
    out = []

    def latency(cycle: int) -> int:
        early = cycle % F < EARLY_WINDOW_US * us
        return int((EARLY_WINDOW_US if early else LATENCY_US) * us)

    edges = list(tl.edges)
    for n, (cycle, closed) in enumerate(edges):
        if n and cycle - edges[n - 1][0] < 2 * EARLY_WINDOW_US * us:
            out.append(f"edge at {cycle / L.CPU_HZ:.6f} s follows the previous one by less "
                       f"than {2 * EARLY_WINDOW_US:.0f} us")
        if not closed:
            continue
        lo, hi = cycle + db - MARGIN_US * us, cycle + db + latency(cycle) + MARGIN_US * us
        deadline = (int(lo) + guard) // F * F + F - guard
        if lo <= deadline <= hi:
            out.append(f"closing at {cycle / L.CPU_HZ:.6f} s is debounced within "
                       f"{MARGIN_US:.0f} us of a frame's write deadline")
        if n + 1 < len(edges):
            gap = edges[n + 1][0] - cycle
            if db - 2 * MARGIN_US * us <= gap <= db + latency(cycle) + 2 * MARGIN_US * us:
                out.append(f"opening at {edges[n + 1][0] / L.CPU_HZ:.6f} s comes within "
                           f"the interrupt latency of the debounce time")
    return out


def to_csv(table: Table, run: Run) -> str:
    lines = ["frame,time_s,ankle,knee,hip,phase"]
    F = table.frame_cycles
    for k, (row, pid) in enumerate(zip(run.pulses.tolist(), run.phase.tolist())):
        lines.append(f"{k},{k * F / L.CPU_HZ:.6f},{row[0]},{row[1]},{row[2]},{pid}")
    return "\n".join(lines) + "\n"
