"""The highest obstacle the firmware carries the robot over in the loop (issue 13's
design table, `hopbot limits --loop N`).

The NLP's limit (`hopbot limits`, the height objective) is where a plan stops
keeping its margins; the loop's is lower wherever the plan's motion, though
within its margins, is not what the robot in MuJoCo does when the firmware
plays it (a landing that sways past the rest window, a second hop from a
settled posture that is not the planned one). So the loop's limit is climbed
for: a ladder of obstacle heights, each rung planned for the least drive
(warm-started from the rung below: neighbouring problems solve in minutes where
a cold start takes tens), packed and played by the firmware in simavr for N
hops (sim/sil.py, judged by sim/judge.py). The climb stops at the first rung
whose plan breaks a margin or whose loop does not make the N hops in a row;
the rung below it is the highest obstacle that passes, to the ladder's step.
A rung that fails does not prove that every higher one fails (the optimizer's
plan at 22 mm may land better than at 20 mm), so the answer is the highest
obstacle of an unbroken climb, which is what a builder can rely on.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

from hopbot.model import Robot
from hopbot.planfile import PlanFile, plan_file
from hopbot.planner import hoprest as hr
from hopbot.planner.hoprest_plan import Cycle, CycleOptions, plan_cycle
from hopbot.sim import sil

# The ladder by default (m): first, rise, top; from the paper's 10 mm in 5 mm steps
# to 4 x the paper.
LADDER = (0.01, 0.005, 0.04)


@dataclass(frozen=True)
class Rung:
    """One obstacle height of the ladder: its plan and what the loop made of it."""

    height: float               # m
    drive: float                # the plan's least peak drive, share of the DC line
    binding: str                # what keeps the plan from its margins; '' when nothing
    hops: int | None            # hops that count in a row in the loop; None: not played
    why: str                    # the first hop that does not count: why ('' when all do)
    seconds: float              # the optimizer's time for this rung's plan

    def passed(self, of: int) -> bool:
        return not self.binding and self.hops == of


@dataclass(frozen=True)
class Ladder:
    """The rungs climbed, lowest first; the climb stopped at the first that failed."""

    rungs: tuple[Rung, ...]
    hops: int                   # the loop's hops per rung
    plan: PlanFile | None       # the highest passing rung's plan (None: none passes)
    reached_top: bool           # every rung of the ladder passed: the limit is higher
    interrupted: bool = False   # Ctrl-C stopped the climb; the rungs finished are kept

    @property
    def highest(self) -> Rung | None:
        """The highest rung of the unbroken climb from the first (None: the first fails)."""
        best = None
        for rung in self.rungs:
            if not rung.passed(self.hops):
                break
            best = rung
        return best


def heights(first: float, rise: float, top: float) -> tuple[float, ...]:
    """The ladder's heights (m): ``first``, then every ``rise`` up to ``top``."""
    if first <= 0 or rise <= 0 or top < first:
        raise ValueError(f"a ladder needs first > 0, rise > 0 and top >= first "
                         f"(got {first:g}, {rise:g}, {top:g} m)")
    n = int((top - first) / rise + 1e-9)
    return tuple(round(first + i * rise, 9) for i in range(n + 1))


def play(cycle: Cycle, fw: sil.FirmwareFiles, hops: int) -> tuple[int, str, PlanFile]:
    """The cycle's plan played by the firmware in the loop, nominal robot: the hops
    that count in a row, why the first that does not fails, and the plan file."""
    data = plan_file(cycle.plan)
    res = sil.run_sil(data, fw, sil.SilOptions(hops=hops, servo=data.robot.servo))
    good = res.consecutive_ok()
    judged = res.judged or ()
    why = judged[good].why if good < len(judged) else ("" if good == hops else "the robot fell")
    return good, why, data


def climb(robot: Robot, options: CycleOptions, fw: sil.FirmwareFiles,
          ladder: Sequence[float], hops: int = 5, length: float = 0.01,
          pulse_step_us: float | None = None,
          on_rung: Callable[[Rung], None] | None = None) -> Ladder:
    """Climb ``ladder`` (obstacle heights, m, rising) with ``options``' cycle: each
    rung planned from the solution of the rung below (the first from
    ``options``' start), played for ``hops`` in the loop when its plan keeps
    every margin; stops at the first rung that fails. ``on_rung`` sees each
    rung as it is done."""
    if list(ladder) != sorted(ladder) or not ladder:
        raise ValueError("the ladder's heights must rise")
    options = replace(options, objective="use")
    rungs: list[Rung] = []
    start: tuple[hr.Solution, str] | None = None
    best: PlanFile | None = None
    try:
        for h in ladder:
            cycle = plan_cycle(robot, hr.Obstacle(height=h, length=length), options,
                               pulse_step_us=pulse_step_us, start=start)
            seconds = sum(s.solve_time for s in cycle.stages)
            good, why, data = (None, "", None) if cycle.binding else play(cycle, fw, hops)
            rung = Rung(height=h, drive=cycle.solution.peak_use, binding=cycle.binding,
                        hops=good, why=why, seconds=seconds)
            rungs.append(rung)
            if on_rung is not None:
                on_rung(rung)
            if not rung.passed(hops):
                break
            best = data
            start = (cycle.solution, f"the {h * 1e3:g} mm rung's solution")
    except KeyboardInterrupt:
        return Ladder(tuple(rungs), hops, best, False, interrupted=True)
    top = len(rungs) == len(ladder) and rungs[-1].passed(hops)
    return Ladder(tuple(rungs), hops, best, top)


def ladder_table(ladder: Ladder) -> str:
    """The rungs as a markdown table."""
    rows = ["| obstacle (mm) | least peak drive | plan | hops that count in the loop |",
            "| --- | --- | --- | --- |"]
    for r in ladder.rungs:
        loop = ("not played" if r.hops is None
                else f"{r.hops} of {ladder.hops}" + (f" ({r.why})" if r.why else ""))
        rows.append(f"| {r.height * 1e3:g} | {r.drive:.3f} | "
                    f"{r.binding or 'keeps every margin'} | {loop} |")
    return "\n".join(rows)
