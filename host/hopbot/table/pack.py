"""Plan -> trajectory table: fold the servo calibration in, quantize, verify.

Each phase/joint pulse polynomial (in timer ticks, local time) is cut into
segments. A segment stores the forward differences of the polynomial at its
first frame: D0 in Q16 (plus 0x8000 so the firmware rounds by taking the high
word), D1..D6 in Q(16 + shift) with a per-segment shift. The packer runs the
firmware's exact integer recurrence and makes each segment as long as it can
while the integer pulse stays within 0.5 tick (+ 2^-16 for ties) of the exact
polynomial at every frame and the Q16 value within 1/64 tick of it; if no
segment of even one frame can, it raises PackError naming phase, joint and
frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction
from typing import Any

from hopbot.model.robot import JOINTS
from hopbot.planfile import PlanFile
from hopbot.table import layout as L
from hopbot.table.codec import Joint, Phase, Segment, Table, encode

KINDS = {"launch": L.KIND_LAUNCH, "flight": L.KIND_FLIGHT, "stance": L.KIND_STANCE}
ENDS = {"time": L.END_TIME, "touchdown": L.END_TOUCHDOWN}
TICKS_PER_US = Fraction(L.TIMER_HZ, 1_000_000)
TOL = Fraction(1, 2) + Fraction(1, 1 << L.FRAC_BITS)
VALUE_TOL = Fraction(1, 64)  # ticks the Q16 accumulator may drift from the exact pulse
BIAS = 1 << (L.FRAC_BITS - 1)
INT32_MAX = (1 << 31) - 1
INT32_MIN = -(1 << 31)
SEARCH_FRAMES = 128          # longest segment the packer tries


class PackError(ValueError):
    """A plan that cannot be packed: the message names phase, joint and frame."""


@dataclass(frozen=True)
class PackOptions:
    frame_rate: float | None = None  # Hz; None: the robot's servo frame_rate
    idle: float = 1.0               # s of stand posture before the launch
    hops: int = 5                   # touchdowns in a run (0 = never stop)
    debounce: float = 0.002         # s the switch must stay closed
    blank: float = 0.5              # fraction of the planned flight that ignores the switch


@dataclass(frozen=True)
class PackReport:
    frame_ticks: int
    frame_rate: float
    segments: int
    table_bytes: int
    worst_value_error: float        # ticks: |Q16 accumulator - exact pulse|
    worst_pulse_error: float        # ticks: |integer pulse - exact pulse| (<= 0.5)
    worst_at: str
    clamped_frames: tuple[int, ...]  # per joint: frames whose exact pulse is outside the clamp
    end_of_run: str                 # how a run of the table's hops ends

    def describe(self) -> str:
        us = 1e6 / L.TIMER_HZ
        clamp = ", ".join(f"{n} {c}" for n, c in zip(JOINTS, self.clamped_frames))
        return (f"frame {self.frame_ticks} ticks ({self.frame_rate:.2f} Hz), "
                f"{self.segments} segments, {self.table_bytes} bytes\n"
                f"worst fixed-point error {self.worst_value_error:.6f} ticks "
                f"({self.worst_value_error * us:.6f} us) at {self.worst_at}; worst pulse "
                f"rounding {self.worst_pulse_error:.6f} ticks "
                f"({self.worst_pulse_error * us:.6f} us)\n"
                f"frames clamped to the servo limits: {clamp}\n"
                f"{self.end_of_run}")


def _pulse_poly(cal: Any, angle: list[float]) -> list[Fraction]:
    """Angle polynomial (rad) -> pulse polynomial (ticks), exactly."""
    scale = TICKS_PER_US * int(cal.direction) * Fraction(cal.us_per_rad)
    out = [scale * Fraction(a) for a in angle]
    out[0] += TICKS_PER_US * Fraction(cal.neutral_us) - scale * Fraction(cal.zero_angle)
    return out


def _pulse(cal: Any, angle: float) -> Fraction:
    return _pulse_poly(cal, [angle])[0]


def _round(x: Fraction) -> int:
    return math.floor(x + Fraction(1, 2))


def _differences(values: list[Fraction]) -> list[Fraction]:
    """D0..D6 from seven consecutive values."""
    out, row = [], list(values)
    for _ in range(L.DIFFS):
        out.append(row[0])
        row = [b - a for a, b in zip(row, row[1:])]
    return out


def _run(d: list[int], shift: int, lo: list[int], hi: list[int], vlo: list[int],
         vhi: list[int]) -> int:
    """Frames (from 0) for which the firmware recurrence meets the bounds."""
    d = list(d)
    for n in range(len(lo)):
        if not all(INT32_MIN <= v <= INT32_MAX for v in d):
            return n
        out = d[0] >> L.FRAC_BITS
        if not (lo[n] <= out <= hi[n] and vlo[n] <= d[0] <= vhi[n]):
            return n
        d[0] += d[1] >> shift
        for k in range(1, L.DIFFS - 1):
            d[k] += d[k + 1]
    return len(lo)


Piece = tuple[Fraction, list[Fraction]]   # start time in the phase, pulse polynomial


def _piece_at(pieces: list[Piece], t: Fraction) -> int:
    i = 0
    while i + 1 < len(pieces) and pieces[i + 1][0] <= t:
        i += 1
    return i


def _segments(pieces: list[Piece], frames: int, T: Fraction, where: str,
              ) -> tuple[list[Segment], float, float, int, list[int]]:
    """Segments for one phase/joint, worst value error, worst pulse error, worst frame,
    and the pulse the firmware computes in every frame (before its clamp).

    A phase may be piecewise (the planner's segmented stance): a segment
    never crosses into the next piece, whose polynomial has its own local
    time, because forward differences follow one polynomial only.
    """
    def value(i: int, n: int) -> Fraction:
        t0, poly = pieces[i]
        x = n * T - t0
        return sum((c * x ** e for e, c in enumerate(poly)), Fraction(0))

    owner = [_piece_at(pieces, n * T) for n in range(frames)]
    p = [value(owner[n], n) for n in range(frames)]
    lo = [math.ceil(v - TOL) for v in p]
    hi = [math.floor(v + TOL) for v in p]
    vlo = [math.ceil((v - VALUE_TOL) * (1 << L.FRAC_BITS)) + BIAS for v in p]
    vhi = [math.floor((v + VALUE_TOL) * (1 << L.FRAC_BITS)) + BIAS for v in p]
    segs: list[Segment] = []
    n0 = 0
    while n0 < frames:
        piece_end = n0
        while piece_end < frames and owner[piece_end] == owner[n0]:
            piece_end += 1
        diffs = _differences([value(owner[n0], n) for n in range(n0, n0 + L.DIFFS)])
        span = min(SEARCH_FRAMES, L.MAX_SEGMENT_FRAMES, piece_end - n0)
        best: tuple[int, int, list[int]] | None = None
        for shift in range(L.MAX_SHIFT, -1, -1):
            scale = 1 << (L.FRAC_BITS + shift)
            d = [_round(diffs[0] * (1 << L.FRAC_BITS)) + (1 << (L.FRAC_BITS - 1))]
            d += [_round(x * scale) for x in diffs[1:]]
            window = slice(n0, n0 + span)
            length = _run(d, shift, lo[window], hi[window], vlo[window], vhi[window])
            if best is None or length > best[0]:
                best = (length, shift, d)
            if length == span:
                break
        assert best is not None
        length, shift, d = best
        if length == 0:
            raise PackError(_why(where, n0, T, p[n0], diffs))
        segs.append(Segment(length, shift, tuple(d)))
        n0 += length
    # Worst errors, from the firmware arithmetic itself.
    worst_v, worst_p, worst_n, n = 0.0, 0.0, 0, 0
    outputs = []
    for seg in segs:
        d = list(seg.d)
        for _ in range(seg.frames):
            value = Fraction(d[0] - (1 << (L.FRAC_BITS - 1)), 1 << L.FRAC_BITS)
            outputs.append(d[0] >> L.FRAC_BITS)
            ev = float(abs(value - p[n]))
            ep = float(abs(outputs[-1] - p[n]))
            if ev > worst_v:
                worst_v, worst_n = ev, n
            worst_p = max(worst_p, ep)
            d[0] += d[1] >> seg.shift
            for k in range(1, L.DIFFS - 1):
                d[k] += d[k + 1]
            n += 1
    return segs, worst_v, worst_p, worst_n, outputs


def _why(where: str, n: int, T: Fraction, value: Fraction, diffs: list[Fraction]) -> str:
    at = f"{where}, frame {n} (t = {float(n * T):.4f} s)"
    if not -32768 <= value < 32767:
        return (f"{at}: the pulse polynomial gives {float(value):.1f} ticks, outside the "
                "table's -32768..32767: the plan's angle or calibration is far out of range")
    big = [j for j, x in enumerate(diffs[1:], 1) if abs(x) * (1 << L.FRAC_BITS) > INT32_MAX]
    if big:
        j = big[0]
        return (f"{at}: forward difference {j} is {float(diffs[j]):.1f} ticks per frame^{j}, "
                "beyond the int32 Q16 range (32768): the polynomial changes too fast "
                "for this frame rate")
    return f"{at}: no fixed-point segment meets 0.5 tick"


def _rest_stop(pulses: list[tuple[int, ...]], stand: tuple[int, ...]) -> int:
    """``stop_frames`` of a hop-to-rest stance from the pulses the firmware sends in
    each of its frames (clamped): one past the first frame of its rest, the longest
    run of frames at the stand posture's pulses (the earliest of equal runs); 0 if
    no frame is at the stand.

    The stance is the landing, the rest (the stand held) and the next push-off; the
    landing brings the targets to the rest's (the optimizer's "rest target"
    constraint), so the run of stand frames starts within the landing and lasts to
    the push-off. A run that ends there plays the landing and holds the stand, the
    rest posture, with the very pulses the rest frames would have sent.
    """
    best, length, start = 0, 0, None
    for n, row in enumerate([*pulses, None]):
        if row == stand:
            start = n if start is None else start
        elif start is not None:
            if n - start > length:
                best, length = start, n - start
            start = None
    return best + 1 if length else 0


def frame_ticks_for(rate: float) -> int:
    if not math.isfinite(rate) or rate <= 0:
        raise PackError(f"--frame-rate must be a positive number of Hz, got {rate}")
    ticks = round(L.TIMER_HZ / rate)
    if not L.MIN_FRAME_TICKS <= ticks <= 0xFFFF:
        raise PackError(f"--frame-rate {rate:g} Hz gives {ticks} ticks per frame; the "
                        f"timer allows {L.TIMER_HZ / 0xFFFF:.1f}.."
                        f"{L.TIMER_HZ / L.MIN_FRAME_TICKS:.0f} Hz")
    return ticks


def pack_plan(plan: PlanFile, options: PackOptions = PackOptions(),
              ) -> tuple[Table, PackReport]:
    """The table for a plan and its quantization report."""
    robot = plan.robot
    cals = robot.servo.calibration
    rate = robot.servo.frame_rate if options.frame_rate is None else options.frame_rate
    frame_ticks = frame_ticks_for(rate)
    if plan.method == "hoprest" and frame_ticks != frame_ticks_for(robot.servo.frame_rate):
        # its phases are one target per planned frame, and the motion it
        # predicts holds each for that frame: another frame plays another motion
        raise PackError(f"the plan was planned at {robot.servo.frame_rate:g} Hz frames; its "
                        f"targets are per-frame setpoints and cannot be packed at {rate:g} "
                        f"Hz: drop --frame-rate, or replan with hopbot plan --frame-rate "
                        f"{rate:g}")
    T = Fraction(frame_ticks, L.TIMER_HZ)
    joints = []
    for name, cal in zip(JOINTS, cals):
        lo = math.ceil(TICKS_PER_US * Fraction(cal.min_us))
        hi = math.floor(TICKS_PER_US * Fraction(cal.max_us))
        # The board refuses an upload whose clamp leaves the servo range.
        for key, ticks, ok in (("min_us", lo, lo >= L.SERVO_MIN_TICK),
                               ("max_us", hi, hi <= L.SERVO_MAX_TICK)):
            if not ok:
                raise PackError(
                    f"calibration.{name}.{key} = {getattr(cal, key)} ({ticks} ticks) is "
                    f"outside the servo range {float(L.SERVO_MIN_TICK / TICKS_PER_US):g}.."
                    f"{float(L.SERVO_MAX_TICK / TICKS_PER_US):g} us the board accepts")
        if hi >= frame_ticks - 1:
            raise PackError(f"calibration.{name}.max_us = {cal.max_us} needs {hi} ticks, the "
                            f"{frame_ticks}-tick frame at {rate:g} Hz is too "
                            "short: lower --frame-rate")

        def clamp(x: Fraction, lo: int = lo, hi: int = hi) -> int:
            return min(max(_round(x), lo), hi)
        joints.append((cal, lo, hi, clamp))
    stand, hold = plan.stand, plan.hold
    table_joints = tuple(
        Joint(min_tick=lo, max_tick=hi, stand_tick=clamp(_pulse(cal, stand[j])),
              hold_tick=clamp(_pulse(cal, hold[j])),
              neutral_tick=_round(TICKS_PER_US * Fraction(cal.neutral_us)),
              direction=int(cal.direction),
              ticks_per_rad_q16=_round(TICKS_PER_US * Fraction(cal.us_per_rad) * 65536),
              zero_angle_q16=_round(Fraction(cal.zero_angle) * 65536))
        for j, (cal, lo, hi, clamp) in enumerate(joints))
    if len(plan.phases) > L.MAX_PHASES:
        raise PackError(f"plan has {len(plan.phases)} phases, a table holds {L.MAX_PHASES}")
    n = len(plan.phases)
    loop_to = 1 if plan.phases[0].name == "launch" and n > 1 else 0
    phases, worst_v, worst_p, worst_at, nseg = [], 0.0, 0.0, "-", 0
    clamped = [0] * len(JOINTS)
    for i, phase in enumerate(plan.phases):
        name, ends = phase.name, phase.ends_on
        plan_pieces = [(float(d), c.tolist())
                       for d, c in zip(phase.servo.durations, phase.servo.coeffs)]
        duration = sum(d for d, _ in plan_pieces)
        frames = max(1, math.ceil(duration / float(T) - 1e-6))
        if frames > 0xFFFF:
            raise PackError(f"phase {i} ({name}) lasts {frames} frames, a table holds 65535")
        starts = [Fraction(0)]
        for d, _ in plan_pieces[:-1]:
            starts.append(starts[-1] + Fraction(d))
        per_joint, sent = [], []
        for j, (cal, lo, hi, _) in enumerate(joints):
            where = f"phase {i} ({name}), joint {JOINTS[j]}"
            pieces = [(t0, _pulse_poly(cal, rows[j])) for t0, (_, rows)
                      in zip(starts, plan_pieces)]
            segs, ev, ep, at, outputs = _segments(pieces, frames, T, where)
            sent.append([min(max(v, lo), hi) for v in outputs])
            for k in range(frames):
                t0, poly = pieces[_piece_at(pieces, k * T)]
                v = sum((c * (k * T - t0) ** e for e, c in enumerate(poly)), Fraction(0))
                clamped[j] += not lo <= v <= hi
            if ev > worst_v:
                worst_v, worst_at = ev, f"{where}, frame {at}"
            worst_p = max(worst_p, ep)
            nseg += len(segs)
            per_joint.append(tuple(segs))
        blank = math.floor(options.blank * frames) if ends == "touchdown" else 0
        # A run ends in a hop-to-rest stance at its rest; a steady cycle's stance is
        # the next push-off already, so its run ends at the touchdown (0).
        stop = _rest_stop(list(zip(*sent)), tuple(jt.stand_tick for jt in table_joints)) \
            if plan.method == "hoprest" and name == "stance" else 0
        phases.append(Phase(kind=KINDS[name], end_rule=ENDS[ends],
                            next=i + 1 if i + 1 < n else loop_to, frames=frames,
                            blank_frames=blank, stop_frames=stop,
                            segments=tuple(per_joint)))
    if not 0 <= options.hops <= 0xFFFF:
        raise PackError(f"--hops must be 0..65535, got {options.hops}")
    idle = round(options.idle / float(T))
    if not 0 <= idle <= 0xFFFF:
        raise PackError(f"--idle {options.idle} s is {idle} frames: allowed 0..65535")
    debounce = round(options.debounce * L.TIMER_HZ)
    if not 1 <= debounce <= L.MAX_DEBOUNCE_TICKS:
        raise PackError(f"--debounce {options.debounce} s is {debounce} ticks: allowed "
                        f"1..{L.MAX_DEBOUNCE_TICKS}")
    if not 0 <= options.blank <= 1:
        raise PackError(f"--blank must be a fraction 0..1, got {options.blank}")
    table = Table(frame_ticks=frame_ticks, idle_frames=idle, hops=options.hops,
                  debounce_ticks=debounce, start_phase=0, joints=table_joints,
                  phases=tuple(phases))
    data = encode(table)
    return table, PackReport(frame_ticks, L.TIMER_HZ / frame_ticks, nseg, len(data),
                             worst_v, worst_p, worst_at, tuple(clamped),
                             end_of_run(table, [p.name for p in plan.phases]))


def end_of_run(table: Table, names: list[str]) -> str:
    """One line: where a run of ``table.hops`` touchdowns ends (README, "Firmware
    behaviour"), with the plan's phase ``names``."""
    if table.hops == 0:
        return "end of a run: none (hops 0: hops on until stopped)"
    T = table.frame_ticks / L.TIMER_HZ
    after = sorted({ph.next for ph in table.phases if ph.end_rule == L.END_TOUCHDOWN})
    ends = []
    for p in after:
        n = table.phases[p].stop_frames
        ends.append(f"the {names[p]} after touchdown {table.hops} plays {n} frames "
                    f"({n * T:.3f} s) and holds the last" if n else
                    f"the hold posture from touchdown {table.hops} on (stop_frames 0)")
    return "end of a run: " + "; ".join(ends)


def c_header(data: bytes, source: str, report: PackReport) -> str:
    """A C header holding the table bytes as HBT_DEFAULT_TABLE_BYTES."""
    lines = ["/* Default trajectory table (generated by hopbot pack: do not edit).",
             f" * Source: {source}"]
    lines += [f" * {line}" for line in report.describe().splitlines()]
    lines += [" */", "#ifndef HBT_DEFAULT_TABLE_H", "#define HBT_DEFAULT_TABLE_H", "",
              f"#define HBT_DEFAULT_TABLE_LEN {len(data)}", "#define HBT_DEFAULT_TABLE_BYTES \\"]
    body = [", ".join(f"0x{b:02x}" for b in data[i:i + 12]) for i in range(0, len(data), 12)]
    lines += ["    { \\"] + [f"    {row}{',' if k + 1 < len(body) else ''} \\"
                             for k, row in enumerate(body)] + ["    }", "", "#endif", ""]
    return "\n".join(lines)
