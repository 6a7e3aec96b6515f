"""The servo study of the hop-to-rest cycle: a servo case (scale, frame rate,
gain) and its frame layout, and the least peak drive per case
(docs/hop-to-rest.md's table, `make docs-hoprest`)."""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

from ..model import Robot
from ..model.servo import Servo
from .hoprest import LAYOUT_RATE, Layout, Margins, Obstacle
from .hoprest_model import peak_of
from .hoprest_stages import solve_staged


@dataclass(frozen=True)
class Case:
    """One servo configuration of the study."""

    label: str
    frame_rate: float | None = None   # Hz (None: the servo's)
    scale: float = 1.0                # stall torque, no-load speed and gain together
    kp: float | None = None           # position gain, N m/rad (None: the servo's)


STUDY = (Case("S777, 50 Hz (as specified)"),
         Case("S777 servo gain 20 N m/rad, 50 Hz", kp=20.0),
         Case("S777, 100 Hz frames", frame_rate=100.0),
         Case("S777 line, digital 330 Hz", frame_rate=330.0),
         Case("1.3 x S777, 50 Hz", scale=1.3),
         Case("2 x S777, 50 Hz", scale=2.0),
         Case("2 x S777, digital 330 Hz", frame_rate=330.0, scale=2.0))


def case_servo(case: Case, base: Servo) -> tuple[Servo, Layout]:
    """The servo and the frame layout (same phase durations) of a study case."""
    rate = base.frame_rate if case.frame_rate is None else case.frame_rate
    sv = replace(base, frame_rate=rate,
                 stall_torque=base.stall_torque * case.scale,
                 no_load_speed=base.no_load_speed * case.scale,
                 kp=(base.kp if case.kp is None else case.kp) * case.scale,
                 derivative_gain=base.derivative_gain * case.scale)
    n = rate / LAYOUT_RATE
    lay = Layout()
    sub = max(1, round(lay.sub_stance / n))
    return sv, Layout(n_push=round(lay.n_push * n), n_flight=round(lay.n_flight * n),
                      n_land=round(lay.n_land * n), sub_stance=sub,
                      # at least three clearance checks a frame: the sweep margin
                      # between checks grows with their spacing (docs/hop-to-rest.md)
                      sub_flight=max(3, round(lay.sub_flight / n)))


def study_rows(robot: Robot, cases=STUDY, obstacle: Obstacle = Obstacle(),
               margins: Margins = Margins()) -> list[dict]:
    """Least peak servo drive of the hop-to-rest cycle for each case."""
    rows = []
    for case in cases:
        sv, lay = case_servo(case, Servo.of(robot))
        stages = solve_staged(robot, obstacle, sv, margins, lay)
        sol = stages[-1]
        peak = peak_of(robot, sv, sol) if sol.ok else None
        rows.append({"case": case.label, "ok": sol.ok, "stages": len(stages),
                     "status": sol.status,
                     "use": sol.peak_use, "phase_use": sol.values.get("phase_use"),
                     "peak": peak, "hop": sol.values.get("hop"),
                     "seconds": sum(s.solve_time for s in stages),
                     "meets_margin": bool(sol.ok and sol.peak_use <= margins.use)})
    return rows


STUDY_BEGIN = "<!-- hop-to-rest study: written by `make docs-hoprest`, do not edit -->"
STUDY_END = "<!-- end of study -->"


def study_markdown(rows: list[dict], margins: Margins = Margins()) -> str:
    """The study as a markdown table (what `make docs-hoprest` writes)."""
    lines = [STUDY_BEGIN, "",
             f"Obstacle 10 x 10 mm, margins: drive <= {margins.use}, CoP {margins.cop * 1e3:g} mm "
             f"inside the sole, friction <= {margins.friction} mu, N >= "
             f"{margins.normal:.0%} of the weight, clearance {margins.clearance * 1e3:g} mm.",
             "",
             "| servos | least peak drive | push-off / flight / landing | where it peaks | "
             f"meets {margins.use} | IPOPT |",
             "| --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        if r["ok"]:
            pu = " / ".join(f"{u:.2f}" for u in r["phase_use"])
            pk = r["peak"]
            where = f"{pk.joint}, {pk.phase}, t = {pk.time:.2f} s"
            lines.append(f"| {r['case']} | {r['use']:.2f} | {pu} | {where} | "
                         f"{'yes' if r['meets_margin'] else 'no'} | {r['seconds']:.0f} s |")
        else:
            lines.append(f"| {r['case']} | no solution (stage {r['stages']}: {r['status']}) "
                         f"| | | no | {r['seconds']:.0f} s |")
    lines += ["", STUDY_END]
    return "\n".join(lines)


def write_study(path: str, robot: Robot) -> None:
    """Replace the study block of ``path`` by a fresh run of the study."""
    text = Path(path).read_text()
    if STUDY_BEGIN not in text or STUDY_END not in text:
        raise ValueError(f"{path} has no study block ({STUDY_BEGIN!r} ... {STUDY_END!r})")
    head, rest = text.split(STUDY_BEGIN, 1)
    tail = rest.split(STUDY_END, 1)[1]
    Path(path).write_text(head + study_markdown(study_rows(robot)) + tail)
