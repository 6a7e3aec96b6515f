"""The numbers of the docs that the code computes, written into them by a command.

README.md and docs/{reproduction,closed-loop,benchmarks,hop-to-rest}.md keep
their prose by hand; every number in them that hopbot computes sits between
markers and is rewritten from the code:

    <!--v:NAME-->4.98<!--/v-->                          one value in a sentence
    <!-- generated: NAME -->                           a block (a table)
    ...
    <!-- end: NAME -->

Two tiers, by cost. The cheap values (seconds: the default hop-to-rest plan
from its stored seed, the paper-mode plan, the paper's own scenario,
manipulability, the packed table) are written by ``make docs`` (``python -m
hopbot.docsgen --write``) and checked by ``make test``
(tests/test_docs_current.py). The slow ones (MuJoCo replays and closed-loop
runs, minutes) are written by ``make docs-all`` (``--slow``) and checked by
the test-all suite. Timings are not generated: they carry their machine and
date (docs/benchmarks.md). Numbers of the retired SLSQP planner stay in the
docs as measured at its last commit, cbf5db0, and say so.
"""

from __future__ import annotations

import re
import sys
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hopbot.codegen import generator_main
from hopbot.model.robot import Robot

if TYPE_CHECKING:
    from hopbot.planfile import PlanFile
    from hopbot.planner.checks import Check
    from hopbot.planner.flight import Flight
    from hopbot.planner.hoprest_plan import Cycle
    from hopbot.planner.plan import Plan
    from hopbot.planner.stance import Stance
    from hopbot.sim.robustness import Robustness

DOCS = ("README.md", "docs/reproduction.md", "docs/closed-loop.md", "docs/benchmarks.md",
        "docs/hop-to-rest.md")
CHEAP_COMMAND = "make docs"
SLOW_COMMAND = "make docs-all"

_INLINE = re.compile(r"<!--v:([\w.-]+)-->(.*?)<!--/v-->", re.S)
_BLOCK = re.compile(r"(<!-- generated: ([\w.-]+) -->\n)(.*?)(<!-- end: \2 -->)", re.S)

# The paper's own numbers (Xu, Lü and Ling), quoted, not computed.
PAPER = {"takeoff": "1.01, 1.74, 1.57", "touchdown": "1.35, 2.15, 1.40", "jump": "not given",
         "im": "0.9", "peak": "1.01", "rise": "0.014", "flight": "not given",
         "stance": "not given", "grf": "17.8", "momentum": "0.012",
         "torque": "knee ~4", "speed": "not given", "line": "not given",
         "correction": "not given", "clearance": "clears with the correction",
         "failed": "none reported"}


class DocsError(ValueError):
    """A doc's marker that no generator writes, or one left unclosed."""


@dataclass(frozen=True)
class Plans:
    """The plans the cheap numbers come from (planned once: tests pass their fixtures)."""

    cycle: Cycle             # the default: the hop-to-rest cycle (hoprest_plan.plan_cycle)
    paper: Plan              # --method paper (eq 13 take-off)
    scenario: Plan           # the paper's take-off and touchdown through the paper method


# --- formatting ------------------------------------------------------------------

def _f(x: float, digits: int = 3) -> str:
    return f"{x:.{digits}f}"


def _triple(v: Iterable[float], digits: int = 3) -> str:
    return ", ".join(_f(float(x), digits) for x in v)


def _row(name: str, *cells: str) -> str:
    return "| " + " | ".join((name,) + cells) + " |"


def _footer(command: str) -> str:
    flag = {SLOW_COMMAND: " --slow"}.get(command, "")
    return (f"_Written by `{command}` (`python -m hopbot.docsgen --write{flag}`) from the "
            "code; do not edit by hand._\n")


# --- what a plan says -------------------------------------------------------------

def _phases(plan: Plan) -> tuple[tuple[str, Stance | Flight], ...]:
    return (("launch", plan.launch), ("flight", plan.flight), ("stance", plan.stance))


def _peaks(plan: Plan, series: str) -> list[tuple[float, str]]:
    """Per joint, the largest |value| of a phase series over the cycle and its phase."""
    return [max((float(np.abs(getattr(ph, series)[:, j]).max()), name)
                for name, ph in _phases(plan)) for j in range(3)]


def peak_torques(plan: Plan) -> list[tuple[float, str]]:
    """Per joint, the largest |torque| over the cycle and the phase it is in (N m)."""
    return _peaks(plan, "torque")


def peak_speeds(plan: Plan) -> list[tuple[float, str]]:
    """Per joint, the largest |servo speed| over the cycle and its phase (rad/s)."""
    return _peaks(plan, "servo_dot")


def line_use(plan: Plan) -> dict[str, np.ndarray]:
    """Per phase, each servo's peak use of its DC torque-speed line (checks.motor_line_use)."""
    from hopbot.planner.checks import motor_line_use

    return {name: motor_line_use(plan.robot, ph.servo_dot, ph.torque)
            for name, ph in _phases(plan)}


def matching_peak(plan: Plan) -> tuple[float, float, float]:
    """Fig 7 of a plan: theta1 of the inertia-matching peak, its A_IM (N), the jumping
    angle (rad) it is swept at (the take-off posture's).

    Fig 7's grid puts the peak within half a step (2.7 mrad); the peak is
    refined between the grid's neighbours so that three decimals are true.
    """
    from scipy.optimize import minimize_scalar

    from hopbot.planfile import plan_file
    from hopbot.planner.posture import sweep
    from hopbot.report import inertia_matching_curve

    curve = inertia_matching_curve(plan_file(plan), plan.robot)
    step = float(curve.theta1[1] - curve.theta1[0])
    theta3 = np.array([curve.theta3])

    def minus(theta1: float) -> float:
        a = sweep(plan.robot, curve.jumping_angle, np.array([theta1]), theta3,
                  plan.takeoff.interpretation)[1]
        return -float(np.nan_to_num(a[0, 0], nan=0.0))

    best = minimize_scalar(minus, bounds=(curve.peak_theta1 - step, curve.peak_theta1 + step),
                           method="bounded", options={"xatol": 1e-6})
    return float(best.x), -float(best.fun), curve.jumping_angle


def rise(plan: Plan) -> float:
    """The COG apex above its take-off height (the paper's hop height), m."""
    fl = plan.flight
    return float(fl.cog[:, 1].max() - fl.cog[0, 1])


def worst_clearance(plan: Plan) -> Check:
    return min((c for c in plan.checks if c.name.startswith("clearance_")),
               key=lambda c: c.value)


def _failed_names(plan: Plan) -> str:
    return ", ".join(c.name for c in plan.failed) or "none"


# --- the cheap tier ------------------------------------------------------------------

def plan_table(plans: Plans) -> str:
    """The paper, its scenario through hopbot's paper method, paper mode."""
    cols = (plans.scenario, plans.paper)
    servo = plans.paper.robot.servo

    def each(fn: Callable[[Plan], str]) -> list[str]:
        return [fn(p) for p in cols]

    def correction(p: Plan) -> str:
        ch = p.choices
        k = ", ".join(f"{v:.3f}" for v in ch["correction_K"])
        miss = max(abs(v) for v in ch["correction_residual"])
        return (f"K = ({k}), {'solved' if ch['correction_converged'] else 'not solved'} "
                f"(residual {miss * 1000:.1f} mm)")

    def torques(p: Plan) -> str:
        return ", ".join(f"{v:.2f} ({ph})" for v, ph in peak_torques(p))

    def speeds(p: Plan) -> str:
        return ", ".join(f"{v:.2f} ({ph})" for v, ph in peak_speeds(p))

    def lines(p: Plan) -> str:
        use = np.max(list(line_use(p).values()), axis=0)
        return ", ".join(f"{v:.2f}" for v in use)

    def peak(p: Plan) -> str:
        t1, a, _ = matching_peak(p)
        return f"{t1:.3f} ({a:.2f} N)"

    def clear(p: Plan) -> str:
        c = worst_clearance(p)
        return f"{c.value * 1000:.1f} mm ({c.name[10:]})"

    rows = [
        "| quantity | paper | the paper's postures, hopbot's paper method | "
        "`--method paper` |",
        "| --- | --- | --- | --- |",
        _row("take-off theta1, theta2, theta3 (rad)", PAPER["takeoff"],
             *each(lambda p: _triple(p.takeoff.theta))),
        _row("touchdown theta1, theta2, theta3 (rad)", PAPER["touchdown"],
             *each(lambda p: _triple(p.flight.spec.touchdown))),
        _row("jumping angle at take-off (deg)", PAPER["jump"],
             *each(lambda p: f"{np.degrees(p.takeoff.jumping_angle):.1f}")),
        _row("inertia matching at take-off (N)", PAPER["im"],
             *each(lambda p: f"{p.takeoff.inertia_matching:.2f}")),
        _row("theta1 of the inertia-matching peak at that jumping angle (rad)",
             PAPER["peak"], *each(peak)),
        _row("hop height (COG apex rise, m)", PAPER["rise"], *each(lambda p: f"{rise(p):.4f}")),
        _row("flight time (s)", PAPER["flight"], *each(lambda p: f"{p.flight.duration:.3f}")),
        _row("stance time (s)", PAPER["stance"], *each(lambda p: f"{p.stance.duration:.3f}")),
        _row("peak GRF normal in the cycle's stance (N)", PAPER["grf"],
             *each(lambda p: f"{p.stance.grf[:, 1].max():.1f}")),
        _row("angular momentum about the COG in flight (kg m^2/s)", PAPER["momentum"],
             *each(lambda p: f"{p.flight.momentum:.4f}")),
        _row(f"peak torque ankle, knee, hip (N m; stall {servo.stall_torque:.2f})",
             PAPER["torque"], *each(torques)),
        _row(f"peak servo speed ankle, knee, hip (rad/s; rated "
             f"{servo.no_load_speed:.2f})", PAPER["speed"], *each(speeds)),
        _row("torque-speed line use ankle, knee, hip (1 = the line)", PAPER["line"],
             *each(lines)),
        _row("foot-lift correction (eqs 25-28): K knee, hip", PAPER["correction"],
             *each(correction)),
        _row("least clearance over the 0.01 x 0.01 m obstacle (margin 5 mm)",
             PAPER["clearance"], *each(clear)),
        _row("failed checks", PAPER["failed"],
             *each(lambda p: f"{len(p.failed)} of {len(p.checks)}")),
        _row("which", "", *each(lambda p: _failed_names(p).replace("_", "\\_"))),
    ]
    return "\n".join(rows) + "\n\n" + _footer(CHEAP_COMMAND)


def cheap_values(robot: Robot, plans: Plans) -> dict[str, str]:
    """Every cheap number of the docs, by marker name."""
    from hopbot.planfile import plan_file
    from hopbot.table.layout import TIMER_HZ
    from hopbot.table.pack import pack_plan

    p, s, cycle = plans.paper, plans.scenario, plans.cycle
    v: dict[str, str] = {"plan-table": plan_table(plans)}

    # Paper mode and the paper's scenario (docs/reproduction.md).
    p_t1, _, p_jump = matching_peak(p)
    s_t1, s_peak, s_jump = matching_peak(s)
    v["paper.im"] = f"{p.takeoff.inertia_matching:.1f}"
    v["paper.peak_theta1"] = f"{p_t1:.2f}"
    v["paper.jump_deg"] = f"{np.degrees(p_jump):.1f}"
    v["scenario.jump_deg"] = f"{np.degrees(s_jump):.1f}"
    v["scenario.peak_theta1"] = f"{s_t1:.3f}"
    v["scenario.im"] = f"{s.takeoff.inertia_matching:.2f}"
    v["scenario.peak_im"] = f"{s_peak:.2f}"
    v["paper.rise"] = f"{rise(p):.3f}"
    fl = p.flight
    swing = (fl.foot[-1, 0] - fl.cog[-1, 0]) - (fl.foot[0, 0] - fl.cog[0, 0])
    v["paper.swing"] = f"{swing:.3f}"
    v["paper.flight"] = f"{fl.duration:.3f}"
    v["paper.momentum"] = f"{fl.momentum:.3f}"
    v["paper.iterations"] = f"{fl.iterations}"
    hip_speed = peak_speeds(p)[2][0]
    v["paper.hip_speed"] = f"{hip_speed:.1f}"
    v["paper.hip_speed_ratio"] = f"{hip_speed / robot.servo.no_load_speed:.1f}"
    v["scenario.momentum"] = f"{s.flight.momentum:.3f}"
    v["scenario.hip_speed"] = f"{peak_speeds(s)[2][0]:.1f}"
    v["scenario.flight"] = f"{s.flight.duration:.3f}"
    v["paper.stance"] = f"{p.stance.duration:.3f}"
    v["paper.knee_stance"] = f"{np.abs(p.stance.torque[:, 1]).max():.2f}"
    v["paper.ankle_launch"] = f"{np.abs(p.launch.torque[:, 0]).max():.2f}"
    v["paper.takeoff"] = _triple(p.takeoff.theta)
    v["paper.correction_miss_mm"] = (
        f"{max(abs(x) for x in p.choices['correction_residual']) * 1000:.1f}")
    v["paper.sole_cut_mm"] = f"{-worst_clearance(p).value * 1000:.1f}"
    v["scenario.K"] = ", ".join(f"{x:.3f}" for x in s.choices["correction_K"])
    sc = worst_clearance(s)
    v["scenario.clearance_mm"] = f"{sc.value * 1000:.1f}"
    v["scenario.clearance_segment"] = sc.name[10:].replace("_", " ")
    v["scenario.clearance_ms"] = f"{(sc.at_time - s.stance.duration) * 1000:.0f}"
    v["scenario.apex_ms"] = f"{s.choices['apex_time'] * 1000:.0f}"

    v |= cycle_values(cycle)
    v["servo-damping"] = damping_table(robot)
    v["tilt-terms"] = tilt_table(robot)

    # The packed default table (README, docs/benchmarks.md): the default plan's.
    _, rep = pack_plan(plan_file(cycle.plan))
    v["table.bytes"] = f"{rep.table_bytes}"
    tick_us = 1e6 / TIMER_HZ
    micro = np.format_float_positional(rep.worst_value_error * tick_us, precision=2,
                                       unique=False, fractional=False)
    v["table.fixed_50"] = f"{rep.worst_value_error:.3g} ticks ({micro} µs)"
    v["table.round_50"] = f"{rep.worst_pulse_error:.4f}"
    return v


def damping_table(robot: Robot) -> str:
    """The servos' own damping ratio and period (``Servo.damping_ratio``, the horn
    with its rotor alone) across the spread's rotor inertia: the S777 as specified,
    the strong servo, and the strong servo with DAMPED's derivative gain."""
    from hopbot.model.spread import Spread
    from hopbot.planner.hoprest_study import Case, case_servo

    base = robot.servo
    rotors = (Spread().rotor_inertia[0], base.rotor_inertia, Spread().rotor_inertia[1])
    servos = (("S777 as specified", base),
              (f"{STRONG['servo_scale']:g} x S777",
               case_servo(Case("x", scale=STRONG["servo_scale"]), base)[0]),
              (f"{STRONG['servo_scale']:g} x S777, derivative gain "
               f"{DAMPED['derivative_gain'] * STRONG['servo_scale']:g} N m s/rad",
               case_servo(Case("x", scale=STRONG["servo_scale"]),
                          replace(base, **DAMPED))[0]))
    rows = ["| servo | kp (N m/rad) | " + " | ".join(
        f"rotor {j:g} kg m^2: damping ratio, period (ms)" for j in rotors) + " |",
            "| --- | --- | " + " | ".join("---" for _ in rotors) + " |"]
    for name, sv in servos:
        cells = []
        for j in rotors:
            r = replace(sv, rotor_inertia=j)
            cells.append(f"{r.damping_ratio():.2f}, "
                         f"{2e3 * np.pi * np.sqrt(j / sv.kp):.0f}")
        rows.append(_row(name, f"{sv.kp:g}", *cells))
    return "\n".join(rows) + "\n\n" + _footer(CHEAP_COMMAND)


def tilt_table(robot: Robot) -> str:
    """The damped plan's touchdown tilt per standard deviation of each segment's mass
    and inertia: planner/tilt.py over its flight (the stored damped seed, its
    problem's optimum), and the planner's rollout of the same targets on the robot
    with that one parameter one sd up."""
    import json
    from importlib.resources import files

    from hopbot.model.spread import Perturbation, Spread
    from hopbot.planner import hoprest as hr
    from hopbot.planner import hoprest_model as hm
    from hopbot.planner import tilt
    from hopbot.planner.hoprest_plan import CycleOptions, cycle_servo
    from hopbot.planner.hoprest_seed import solution_from_dict

    data = json.loads((files("hopbot.data") / "seeds" / DAMPED_SEED).read_text())
    sol = solution_from_dict(data)
    servo, layout = cycle_servo(robot, CycleOptions(**STRONG, **DAMPED))
    T = servo.frame
    terms = tilt.solution_terms(robot, sol, T)

    def touchdown(p: Perturbation) -> float:
        r = p.robot(robot, servo)
        sc = hr.Scenario("p", r, r.servo, hr.SCENARIO_MARGINS)
        return float(hm.rollout(sc, sol, layout, T)["x_flight"][-1, 0])
    nominal = touchdown(Perturbation())
    moved = []
    for k in range(6):
        scale = [1.0] * 3
        scale[k % 3] = 1 + (Spread().mass if k < 3 else Spread().inertia) / np.sqrt(3)
        p = (Perturbation(mass_scale=tuple(scale)) if k < 3
             else Perturbation(inertia_scale=tuple(scale)))
        moved.append(touchdown(p) - nominal)
    rows = ["| | " + " | ".join(tilt.TERMS) + " | root sum square |",
            "| --- |" + " --- |" * 7,
            _row("planner/tilt.py (mrad)", *(f"{v * 1e3:+.1f}" for v in terms),
                 f"{np.linalg.norm(terms) * 1e3:.1f}"),
            _row("rollout, that one 1 sd up (mrad)", *(f"{v * 1e3:+.1f}" for v in moved),
                 f"{np.linalg.norm(moved) * 1e3:.1f}")]
    w = sol.x_push[-1][3:]
    return ("\n".join(rows) + f"\n\nAt the lift-off the body turns at {w[2]:+.1f} rad/s "
            f"(the upper leg {w[1]:+.1f}, the lower leg {w[0]:+.1f}); the stored seed "
            f"`{DAMPED_SEED}`, the damped plan's optimum.\n\n" + _footer(CHEAP_COMMAND))


def cycle_values(cycle: Cycle) -> dict[str, str]:
    """The default plan: the hop-to-rest cycle of the robot as specified."""
    sol, pk = cycle.solution, cycle.peak
    failed = [c for c in cycle.plan.checks if not c.ok]
    return {"cycle.drive": f"{sol.peak_use:.2f}", "cycle.joint": pk.joint,
            "cycle.phase": pk.phase, "cycle.cap": f"{cycle.plan.margins.use:g}",
            "cycle.checks": f"{len(cycle.plan.checks)}", "cycle.failed": f"{len(failed)}",
            "cycle.variables": f"{sol.values['variables']}",
            "cycle.constraints": f"{sol.values['constraints']}"}


def default_plans(robot: Robot) -> Plans:
    """The three plans of the cheap tier (seconds: the cycle from its stored seed)."""
    from hopbot.planner import hoprest as hr
    from hopbot.planner.hoprest_plan import plan_cycle
    from hopbot.planner.plan import PAPER_TAKEOFF
    from hopbot.planner.planner import PlanOptions, plan_hop
    from hopbot.table.layout import TIMER_HZ

    return Plans(cycle=plan_cycle(robot, hr.Obstacle(), pulse_step_us=1e6 / TIMER_HZ),
                 paper=plan_hop(robot, 0.01, 0.01, PlanOptions(method="paper")),
                 scenario=plan_hop(robot, 0.01, 0.01,
                                   PlanOptions(method="paper", takeoff=PAPER_TAKEOFF)))


# --- the slow tier ----------------------------------------------------------------------

# A servo that hops: 2 x the S777 (torque, speed, gain), digital at 330 Hz.
STRONG = dict(servo_scale=2.0, frame_rate=330.0)
STRONG_COMMAND = "hopbot plan --servo-scale 2 --frame-rate 330 --replay 5"
MONTE_CARLO = (50, 5, 0)   # trials, hops, seed (issue 13's acceptance run)
ENDS_HOPS = 3              # hops of each run of the one-at-a-time study
SCALES = (1.0, 1.25, 1.5, 1.75)   # servo scales at 330 Hz below the strong servo's 2
SCALES_ABOVE = (2.5,)             # and above it: what a 20 mm obstacle takes
# The design table's climb (`hopbot limits --loop`): 10 mm up in 5 mm steps, each
# rung held 4 s at rest (the 20 mm landing sways longer than the 2 s default allows,
# docs/closed-loop.md).
LADDER_REST = 4.0
LADDER_HOPS = 5
# The strong servo's plan with a landing that tolerates the spread: the COG and its
# capture point 10 mm inside the sole from the touchdown on, 8 mm of clearance.
# The foot loaded with 0.6 of the weight through the push-off (the 0.1 default lets
# the perturbed push-offs skip, docs/closed-loop.md).
LANDING = dict(capture=0.01, clearance=0.008, normal=0.6)
MARGIN_FLAGS = {"capture": "--capture-margin", "clearance": "--clearance",
                "normal": "--normal-force", "stand_cog": "--stand-margin"}
LANDING_COMMAND = (f"hopbot plan --servo-scale {STRONG['servo_scale']:g} --frame-rate "
                   f"{STRONG['frame_rate']:g} "
                   + " ".join(f"{MARGIN_FLAGS[k]} {v:g}" for k, v in LANDING.items())
                   + " -o landing.json")
# A digital servo's derivative gain (N m s/rad per 1 x the S777; the servo scale
# multiplies it with kp): the strong servo's loop damped to about 0.7 of critical at
# the nominal rotor (docs/closed-loop.md, "A servo with damping").
DAMPED = dict(derivative_gain=0.5)
DAMPED_SEED = "x2-330hz-damped.json"    # its solution, stored (`make seeds`)
DAMPED_COMMAND = LANDING_COMMAND.replace(
    " -o landing.json", f" --derivative-gain {DAMPED['derivative_gain']:g} -o damped.json")
# What weighing the segments leaves of the masses' and inertias' spread.
WEIGHED = 0.25
# The damped plan with its rest posture's COG further inside the sole (20 mm from
# each end, not 10), and what measuring a few of the robot's parameters to WEIGHED
# of their spread then buys (`hopbot robustness --spread --measured`), over two
# seeds' draws.
CENTRED = dict(stand_cog=0.02)
CENTRED_COMMAND = DAMPED_COMMAND.replace(
    " -o damped.json", f" {MARGIN_FLAGS['stand_cog']} {CENTRED['stand_cog']:g} -o centred.json")
CENTRED_MEASURED = ((), ("lower-leg-mass", "body-inertia"), ("masses", "inertias"))
CENTRED_SEEDS = (0, 1)
# The landing plan's Monte Carlo again with the spread narrowed about the nominal
# robot to these shares of issue 13's (model/spread.Spread.narrowed): what measuring
# the built robot buys.
SPREADS = (0.25, 0.35, 0.5)
ACCEPTANCE = 0.80      # issue 13: the share of the trials that make all 5 hops
# The strong servo's plan with the most distance margin within the drive cap.
MARGIN_COMMAND = (f"hopbot plan --servo-scale {STRONG['servo_scale']:g} --frame-rate "
                  f"{STRONG['frame_rate']:g} --objective margin -o margin.json")
MARGIN_NAMES = ("margin.command", "margin.extra", "margin.nodes", "margin.cop",
                "margin.clearance", "margin.stand", "margin.drive", "margin.checks",
                "margin.failed", "margin.seconds", "margin.hops", "margin.loop_hops",
                "margin.mc_share", "ends-margin", "mc-margin")
SLOW_NAMES = frozenset(MARGIN_NAMES) | frozenset({
    "replay-s777", "replay-x2", "loop-s777", "loop-x2", "mc-x2", "ends-x2",
    "ends-landing", "mc-landing", "landing.command", "landing.drive", "landing.checks",
    "landing.failed", "landing.mc_share", "landing.mc_minutes", "scales-330", "scales.least",
    "scales.highest",
    "mc-spread", "spread.met", "spread.met_share",
    "x2.drive", "x2.joint", "x2.phase", "x2.failed", "x2.checks", "x2.hops", "x2.loop_hops",
    "x2.mc_share", "x2.table_bytes",
    "damped.command", "damped.drive", "damped.checks", "damped.failed", "damped.mc_share",
    "damped.weighed_share", "ends-damped", "mc-damped", "mc-damped-weighed",
    "mc-damped-clearance", "centred.command", "centred.drive", "centred.checks",
    "centred.failed", "centred.share", "centred.two_share", "mc-centred"})


def hops_table(hops, planned, head: str, good: int, n: int) -> str:
    """Hop by hop against the plan (judge.py's figures), and how many count in a row."""
    rows = ["| hop | lift-off (ms) | apex (mm) | landing x (mm) | least clearance (mm) "
            "| counts |", "| --- | --- | --- | --- | --- | --- |",
            _row("plan", f"{planned['liftoff'] * 1e3:.1f}", f"{planned['apex'] * 1e3:.1f}",
                 f"{planned['landing_x'] * 1e3:.1f}", "", "")]
    for h in hops:
        rows.append(_row(f"{h.index + 1}", f"{h.liftoff * 1e3:.1f}", f"{h.apex * 1e3:.1f}",
                         f"{h.landing_x * 1e3:.1f}", f"{h.clearance * 1e3:.1f}",
                         "yes" if h.ok else f"no: {h.why}"))
    return (f"{head}:\n\n" + "\n".join(rows) + f"\n\n{good} of {n} hops count in a "
            "row.\n\n" + _footer(SLOW_COMMAND))


def scales_table(robot: Robot, fw, step: float, strong, figure: Path
                 ) -> tuple[str, str, str]:
    """The least servo that hops at 330 Hz: the cycle planned (from the stored seed)
    for each of SCALES and SCALES_ABOVE x the S777 in torque, speed and gain,
    and the strong servo's (``strong``: its cycle and its loop's hops); each
    plan that keeps every margin played by the firmware in the loop for 5 hops,
    and each that makes them climbed (sim/loop_limit.py, LADDER_REST). Returns
    the least scale whose plan keeps every margin and makes the 5 hops, the
    highest obstacle any scale's climb passes, and the table (with the figure
    written to ``figure``)."""
    from hopbot.planfile import plan_file
    from hopbot.planner import hoprest as hr
    from hopbot.planner.hoprest_plan import CycleOptions, plan_cycle
    from hopbot.sim import loop_limit, sil
    from hopbot.sim.figures import plot_servo_scales

    rows = ["| servo (x S777) | least peak drive | where it peaks | checks that pass | "
            "firmware in the loop: hops that count of 5 | highest obstacle through the "
            f"loop ({LADDER_HOPS} hops, {LADDER_REST:g} s rest) | the rung above it |",
            "| --- | --- | --- | --- | --- | --- | --- |"]
    def planned(x):
        return (x, plan_cycle(robot, hr.Obstacle(), CycleOptions(servo_scale=x, frame_rate=330.0),
                              pulse_step_us=step), None)
    runs = ([planned(x) for x in SCALES] + [(STRONG["servo_scale"], *strong)]
            + [planned(x) for x in SCALES_ABOVE])
    points = []
    for x, cycle, hops in runs:
        checks = cycle.plan.checks
        passed = sum(c.ok for c in checks)
        if not cycle.binding and hops is None:
            data = plan_file(cycle.plan)
            hops = sil.run_sil(data, fw, sil.SilOptions(hops=5, servo=data.robot.servo)
                               ).consecutive_ok()
        loop = "not played: a margin is broken" if hops is None else f"{hops}"
        where = f"{cycle.peak.joint}, {cycle.peak.phase}" if cycle.peak else ""
        highest, above, best = "none: the 10 mm plan does not pass", "", None
        if hops == 5:
            first, rise, top = loop_limit.LADDER
            climbed = loop_limit.climb(
                robot, CycleOptions(servo_scale=x, frame_rate=330.0, rest=LADDER_REST), fw,
                loop_limit.heights(first, rise, top), hops=LADDER_HOPS, pulse_step_us=step)
            best = climbed.highest
            highest = "none" if best is None else f"{best.height * 1e3:g} mm"
            failed = climbed.rungs[-1]
            above = ("none tried: the ladder's top" if climbed.reached_top else
                     f"{failed.height * 1e3:g} mm: "
                     + (failed.binding or f"{failed.hops} of {LADDER_HOPS} ({failed.why})"))
        rows.append(_row(f"{x:g}", f"{cycle.solution.peak_use:.3f}", where,
                         f"{passed} of {len(checks)}", loop, highest, above))
        points.append({"scale": x, "drive": cycle.solution.peak_use, "hops": hops, "of": 5,
                       "highest": None if best is None else best.height})
    plot_servo_scales(points, hr.Margins().use, figure)
    ok = [p["scale"] for p in points if p["hops"] == p["of"]]
    least = f"{min(ok):g}" if ok else "none of them"
    heights = [p["highest"] for p in points if p["highest"] is not None]
    highest = f"{max(heights) * 1e3:g} mm" if heights else "none"
    first, rise, top = loop_limit.LADDER
    return least, highest, ("`hopbot plan --servo-scale X --frame-rate 330 -o plan.json`, then "
            "`hopbot sil plan.json --hops 5` (10 x 10 mm obstacle, drive cap 0.85); and "
            f"`hopbot limits --servo-scale X --frame-rate 330 --rest {LADDER_REST:g} --loop "
            f"{LADDER_HOPS}` (from {first * 1e3:g} mm in {rise * 1e3:g} mm steps):\n\n"
            + "\n".join(rows) + f"\n\n![the design table]({figure.relative_to(figure.parents[1])})"
            "\n\n" + _footer(SLOW_COMMAND))


def mc_text(mc, plan: str) -> str:
    """The Monte Carlo's share and failure modes (MONTE_CARLO's run) in a sentence."""
    trials, hops, seed = MONTE_CARLO
    modes = ", ".join(f"{k} {n}" for k, n in mc.failure_modes.items()) or "none"
    return (f"`hopbot robustness {plan} --trials {trials} --hops {hops} --seed {seed}`: "
            f"**{mc.all_ok_share * 100:.0f} % of the trials make all {hops} hops**, "
            f"{mc.share * 100:.1f} % of the {trials * hops} hops count; the trials that do "
            f"not, by the reasons of their first failing hop: {modes}.\n\n"
            + _footer(SLOW_COMMAND))


def widest_met(shares: dict[float, float], acceptance: float = ACCEPTANCE
               ) -> tuple[float, float] | None:
    """The widest spread (its fraction and share) whose share of trials that make
    every hop reaches ``acceptance``, where every narrower one does too; None if
    the narrowest does not."""
    met = None
    for f in sorted(shares):
        if shares[f] < acceptance:
            break
        met = (f, shares[f])
    return met


def spread_table(data, fw, full, plan: str) -> dict[str, str]:
    """The Monte Carlo (MONTE_CARLO's draws) of ``data`` with the spread narrowed to
    each of SPREADS, beside ``full``, the run over the whole spread: the table, and
    the widest spread that meets the acceptance (``widest_met``)."""
    from hopbot.model.spread import Spread
    from hopbot.sim import sil
    from hopbot.sim.robustness import monte_carlo

    trials, hops, seed = MONTE_CARLO
    base = sil.SilOptions(servo=data.robot.servo)
    rows = ["| spread (share of issue 13's) | servo gain | rotor inertia (kg m^2) | "
            "contact time (ms) | trials that make all 5 hops | hops that count | "
            "first failures (trials) |", "| --- | --- | --- | --- | --- | --- | --- |"]
    spreads = {f: Spread().narrowed(f, data.robot.servo, base.model.solref[0])
               for f in sorted(SPREADS + (1.0,))}
    runs = {f: full if f == 1.0 else monte_carlo(data, fw, trials, hops=hops, seed=seed,
                                                 base=base, spread=sp)
            for f, sp in spreads.items()}
    for f, mc in runs.items():
        sp = spreads[f]
        modes = ", ".join(f"{k} {n}" for k, n in mc.failure_modes.items()) or "none"
        rows.append(_row(f"{f:g}", f"x{1 - sp.gain:.3g} to x{1 + sp.gain:.3g}",
                         f"{sp.rotor_inertia[0]:.2g} to {sp.rotor_inertia[1]:.2g}",
                         f"{sp.contact_time[0] * 1e3:.3g} to {sp.contact_time[1] * 1e3:.3g}",
                         f"{mc.all_ok_share * 100:.0f} %", f"{mc.share * 100:.1f} %", modes))
    met = widest_met({f: mc.all_ok_share for f, mc in runs.items()})
    return {"spread.met": "none" if met is None else f"{met[0]:g}",
            "spread.met_share": "" if met is None else f"{met[1] * 100:.0f}",
            "mc-spread": f"`hopbot robustness {plan} --trials {trials} --hops {hops} --seed "
                         f"{seed} --spread F`:\n\n" + "\n".join(rows) + "\n\n"
                         + _footer(SLOW_COMMAND)}


def ends_table(data, fw, plan: str) -> str:
    """``hopbot robustness PLAN --ends``: each uncertainty alone at each end."""
    from hopbot.sim import sil
    from hopbot.sim.robustness import end_trials, monte_carlo

    base = sil.SilOptions(servo=data.robot.servo)
    ends = end_trials(data.robot.servo, contact_time=base.model.solref[0])
    study = monte_carlo(data, fw, len(ends), hops=ENDS_HOPS, base=base,
                        drawn=[t for _, t in ends])
    label = {t.index: name for name, t in ends}
    rows = ["| robot | hops that count | first failure |", "| --- | --- | --- |"]
    for t in study.trials:
        why = next((w for w in t["why"] if w), "")
        rows.append(_row(label[t["index"]], f"{t['ok_hops']} of {ENDS_HOPS}"
                         + (" (fell)" if t["fell"] else ""), why))
    made = sum(t["ok_hops"] == ENDS_HOPS for t in study.trials)
    return (f"`hopbot robustness {plan} --ends --hops {ENDS_HOPS}`:\n\n" + "\n".join(rows)
            + f"\n\n{made} of {len(study.trials)} runs make {ENDS_HOPS} of {ENDS_HOPS}.\n\n"
            + _footer(SLOW_COMMAND))


def slow_values(root: Path, robot: Robot) -> dict[str, str]:
    """The numbers of runs that take minutes each (``make docs-all``): the default
    plan and the strong servo's, replayed in MuJoCo through the servo model and
    played by the firmware in the loop, and the loop's Monte Carlo."""
    from hopbot.planfile import plan_file
    from hopbot.planner import hoprest as hr
    from hopbot.planner.hoprest_plan import CycleOptions, plan_cycle
    from hopbot.sim import sil
    from hopbot.sim.judge import planned_figures
    from hopbot.sim.robustness import monte_carlo
    from hopbot.sim.servo_replay import ReplayOptions, replay
    from hopbot.table.layout import TIMER_HZ
    from hopbot.table.pack import pack_plan

    step = 1e6 / TIMER_HZ
    s777 = plan_file(plan_cycle(robot, hr.Obstacle(), pulse_step_us=step).plan)
    cycle = plan_cycle(robot, hr.Obstacle(), CycleOptions(**STRONG), pulse_step_us=step)
    strong = plan_file(cycle.plan)
    fw = sil.build_firmware(source_dir=root / "firmware")
    v: dict[str, str] = {}
    good = {}
    for name, data, n, command in (
            ("replay-s777", s777, 1, "hopbot replay out/plan.json --hops 1"),
            ("replay-x2", strong, 5, STRONG_COMMAND)):
        rep = replay(data, ReplayOptions(hops=n))
        good[name] = rep.good_hops
        v[name] = hops_table(rep.hops, planned_figures(data), f"`{command}`", rep.good_hops, n)
    for name, data, n, command in (
            ("loop-s777", s777, 1, "hopbot sil out/plan.json --hops 1"),
            ("loop-x2", strong, 5, "hopbot sil plan.json --hops 5")):
        res = sil.run_sil(data, fw, sil.SilOptions(hops=n, servo=data.robot.servo))
        good[name] = res.consecutive_ok()
        v[name] = hops_table(res.judged, res.planned_figures,
                             f"`{command}` ({res.realtime_factor:.1f}x real time)",
                             good[name], n)
    trials, hops, seed = MONTE_CARLO
    mc = monte_carlo(strong, fw, trials, hops=hops, seed=seed,
                     base=sil.SilOptions(servo=strong.robot.servo))
    v["mc-x2"] = mc_text(mc, "plan.json")
    v["ends-x2"] = ends_table(strong, fw, "plan.json")
    landing = plan_cycle(robot, hr.Obstacle(), CycleOptions(
        **STRONG, margins=replace(hr.Margins(), **LANDING)), pulse_step_us=step)
    soft = plan_file(landing.plan)
    t0 = time.perf_counter()
    lmc = monte_carlo(soft, fw, trials, hops=hops, seed=seed,
                      base=sil.SilOptions(servo=soft.robot.servo))
    mc_seconds = time.perf_counter() - t0
    v |= {"landing.command": f"`{LANDING_COMMAND}`",
          "ends-landing": ends_table(soft, fw, "landing.json"),
          "mc-landing": mc_text(lmc, "landing.json"),
          "landing.drive": f"{landing.solution.peak_use:.3f}",
          "landing.checks": f"{len(landing.plan.checks)}",
          "landing.failed": f"{sum(not c.ok for c in landing.plan.checks)}",
          "landing.mc_share": f"{lmc.all_ok_share * 100:.0f}",
          "landing.mc_minutes": f"{mc_seconds / 60:.1f}"}
    v |= spread_table(soft, fw, lmc, "landing.json")
    damped, damped_data, damped_mc = damped_values(robot, fw, step)
    v |= damped
    v |= centred_values(robot, fw, step, damped_data, damped_mc)
    v |= margin_values(robot, fw, step)
    v["scales.least"], v["scales.highest"], v["scales-330"] = scales_table(
        robot, fw, step, (cycle, good["loop-x2"]), root / "docs" / "figures" / "servo-scales.png")
    failed = [c for c in cycle.plan.checks if not c.ok]
    v |= {"x2.drive": f"{cycle.solution.peak_use:.3f}", "x2.joint": cycle.peak.joint,
          "x2.phase": cycle.peak.phase, "x2.failed": f"{len(failed)}",
          "x2.checks": f"{len(cycle.plan.checks)}", "x2.hops": f"{good['replay-x2']}",
          "x2.loop_hops": f"{good['loop-x2']}", "x2.mc_share": f"{mc.all_ok_share * 100:.0f}",
          "x2.table_bytes": f"{pack_plan(strong)[1].table_bytes}"}
    return v


def damped_values(robot: Robot, fw, step: float
                  ) -> tuple[dict[str, str], PlanFile, Robustness]:
    """The strong servo with a derivative gain (DAMPED_COMMAND): its plan, the
    one-at-a-time study, the Monte Carlo over the whole spread and with the
    segments weighed (masses and inertias narrowed to WEIGHED of their spread).
    The values, the plan file and its whole-spread Monte Carlo."""
    from hopbot.model.spread import Spread
    from hopbot.planfile import plan_file
    from hopbot.planner import hoprest as hr
    from hopbot.planner.hoprest_plan import CycleOptions, plan_cycle
    from hopbot.sim import sil
    from hopbot.sim.robustness import monte_carlo

    cycle = plan_cycle(robot, hr.Obstacle(), CycleOptions(
        **STRONG, **DAMPED, margins=replace(hr.Margins(), **LANDING)), pulse_step_us=step)
    data = plan_file(cycle.plan)
    trials, hops, seed = MONTE_CARLO
    base = sil.SilOptions(servo=data.robot.servo)
    mc = monte_carlo(data, fw, trials, hops=hops, seed=seed, base=base)
    quarter = Spread().narrowed(WEIGHED, data.robot.servo)
    weighed = replace(Spread(), mass=quarter.mass, inertia=quarter.inertia)
    wmc = monte_carlo(data, fw, trials, hops=hops, seed=seed, base=base, spread=weighed)
    modes = ", ".join(f"{k} {n}" for k, n in wmc.failure_modes.items()) or "none"
    return {"damped.command": f"`{DAMPED_COMMAND}`",
            "damped.drive": f"{cycle.solution.peak_use:.3f}",
            "damped.checks": f"{len(cycle.plan.checks)}",
            "damped.failed": f"{sum(not c.ok for c in cycle.plan.checks)}",
            "damped.mc_share": f"{mc.all_ok_share * 100:.0f}",
            "damped.weighed_share": f"{wmc.all_ok_share * 100:.0f}",
            "ends-damped": ends_table(data, fw, "damped.json"),
            "mc-damped": mc_text(mc, "damped.json"),
            "mc-damped-clearance": clearance_text(mc, "damped.json"),
            "mc-damped-weighed": (
                f"The same draws with the masses and inertias to {WEIGHED:g} of their "
                f"spread (+-{weighed.mass * 100:g} %), the rest whole: **"
                f"{wmc.all_ok_share * 100:.0f} % of the trials make all {hops} hops**, "
                f"{wmc.share * 100:.1f} % of the hops count; first failures: {modes}.\n\n"
                + _footer(SLOW_COMMAND))}, data, mc


def centred_values(robot: Robot, fw, step: float, damped: PlanFile,
                   damped_mc: Robustness) -> dict[str, str]:
    """The damped plan with the rest further inside the sole (CENTRED_COMMAND): its
    plan, and the Monte Carlo of the damped plan (its plan file ``damped``, whose
    MONTE_CARLO run is ``damped_mc``) and of it, over the whole spread and with
    CENTRED_MEASURED's parameters measured, for each of CENTRED_SEEDS."""
    from hopbot.model.servo import Servo
    from hopbot.planfile import plan_file
    from hopbot.planner import hoprest as hr
    from hopbot.planner.hoprest_plan import CycleOptions, plan_cycle
    from hopbot.sim import robustness as rb
    from hopbot.sim import sil

    trials, hops, mc_seed = MONTE_CARLO
    cycle = plan_cycle(robot, hr.Obstacle(), CycleOptions(
        **STRONG, **DAMPED, margins=replace(hr.Margins(), **LANDING, **CENTRED)),
        pulse_step_us=step)
    plans = {"damped.json": damped, "centred.json": plan_file(cycle.plan)}

    def share(data, seed: int, measured: tuple[str, ...]):
        if data is damped and seed == mc_seed and not measured:
            return damped_mc      # damped_values ran it
        servo: Servo = data.robot.servo
        base = sil.SilOptions(servo=servo)
        drawn = rb.draw_trials(trials, seed)
        if measured:
            names = rb.parameter_names(",".join(measured))
            drawn = rb.measured(drawn, names, WEIGHED,
                                rb.nominal_trial(servo, base.model.solref[0]))
        return rb.monte_carlo(data, fw, trials, hops=hops, seed=seed, base=base, drawn=drawn)

    rows = ["| plan | measured to a quarter of their spread (the rest whole) | "
            + " | ".join(f"seed {k}: trials that make all {hops} hops, first failures"
                         for k in CENTRED_SEEDS) + " |",
            "| --- | --- |" + " --- |" * len(CENTRED_SEEDS)]
    got: dict[tuple[str, tuple[str, ...], int], float] = {}
    for name, data in plans.items():
        for measured in (CENTRED_MEASURED if name == "centred.json" else ((),)):
            cells = []
            for seed in CENTRED_SEEDS:
                mc = share(data, seed, measured)
                got[name, measured, seed] = mc.all_ok_share
                modes = ", ".join(f"{k} {n}" for k, n in mc.failure_modes.items()) or "none"
                cells.append(f"{mc.all_ok_share * 100:.0f} %: {modes}")
            rows.append(_row(name, ", ".join(measured) or "none", *cells))
    cmd = (f"`hopbot robustness PLAN --trials {trials} --hops {hops} --seed S "
           f"[--spread {WEIGHED:g} --measured NAMES]`")
    mean = lambda name, m: sum(got[name, m, k] for k in CENTRED_SEEDS) / len(CENTRED_SEEDS)  # noqa: E731
    return {"centred.command": f"`{CENTRED_COMMAND}`",
            "centred.drive": f"{cycle.solution.peak_use:.3f}",
            "centred.checks": f"{len(cycle.plan.checks)}",
            "centred.failed": f"{sum(not c.ok for c in cycle.plan.checks)}",
            "centred.share": f"{mean('centred.json', ()) * 100:.0f}",
            "centred.two_share": f"{mean('centred.json', CENTRED_MEASURED[1]) * 100:.0f}",
            "mc-centred": cmd + ":\n\n" + "\n".join(rows) + "\n\n" + _footer(SLOW_COMMAND)}


def clearance_text(mc, name: str) -> str:
    """What a Monte Carlo's first-hop clearance depends on (robustness.clearance_sensitivity)."""
    from hopbot.sim.robustness import clearance_sensitivity

    fit = clearance_sensitivity(mc.trials)
    if fit is None:
        return "Too few trials flew for a fit.\n\n" + _footer(SLOW_COMMAND)
    rows = ["| parameter | clearance per sd (mm) |", "| --- | --- |"]
    rows += [_row(p, f"{v * 1e3:+.2f}") for p, v in fit.per_sd]
    return (f"`hopbot robustness {name} --trials {MONTE_CARLO[0]} --hops {MONTE_CARLO[1]} "
            f"--seed {MONTE_CARLO[2]}`: the first hop's least clearance, fitted linearly "
            f"to the drawn parameters over its {fit.trials} trials, explains "
            f"R^2 = {fit.r2:.2f} of its variance:\n\n" + "\n".join(rows) + "\n\n"
            + _footer(SLOW_COMMAND))


def margin_values(robot: Robot, fw, step: float) -> dict[str, str]:
    """The strong servo's most-margin plan (MARGIN_COMMAND): what it keeps, its
    replay, the loop, the one-at-a-time study and the Monte Carlo."""
    from hopbot.planfile import plan_file
    from hopbot.planner import hoprest as hr
    from hopbot.planner.hoprest_plan import CycleOptions, plan_cycle
    from hopbot.sim import sil
    from hopbot.sim.robustness import monte_carlo
    from hopbot.sim.servo_replay import ReplayOptions, replay

    cycle = plan_cycle(robot, hr.Obstacle(), CycleOptions(**STRONG, objective="margin"),
                       pulse_step_us=step)
    data = plan_file(cycle.plan)
    trials, hops, seed = MONTE_CARLO
    base = sil.SilOptions(servo=data.robot.servo)
    mc = monte_carlo(data, fw, trials, hops=hops, seed=seed, base=base)
    loop = sil.run_sil(data, fw, sil.SilOptions(hops=hops, servo=data.robot.servo))
    mg, sol = cycle.plan.margins, cycle.solution
    return {"margin.command": f"`{MARGIN_COMMAND}`",
            "margin.extra": f"{cycle.extra * 1e3:.2f}",
            "margin.nodes": f"{sol.values['extra'] * 1e3:.2f}",
            "margin.cop": f"{mg.cop * 1e3:.2f}", "margin.clearance": f"{mg.clearance * 1e3:.2f}",
            "margin.stand": f"{mg.stand_cog * 1e3:.2f}", "margin.drive": f"{sol.peak_use:.3f}",
            "margin.checks": f"{len(cycle.plan.checks)}",
            "margin.failed": f"{sum(not c.ok for c in cycle.plan.checks)}",
            "margin.seconds": f"{sum(st.solve_time for st in cycle.stages):.0f}",
            "margin.hops": f"{replay(data, ReplayOptions(hops=hops)).good_hops}",
            "margin.loop_hops": f"{loop.consecutive_ok()}",
            "margin.mc_share": f"{mc.all_ok_share * 100:.0f}",
            "ends-margin": ends_table(data, fw, "margin.json"),
            "mc-margin": mc_text(mc, "margin.json")}


# --- writing and checking ---------------------------------------------------------------

def names_in(text: str) -> set[str]:
    return {m.group(1) for m in _INLINE.finditer(text)} | {
        m.group(2) for m in _BLOCK.finditer(text)}


def fill(text: str, values: dict[str, str], skip: frozenset[str] = frozenset()) -> str:
    """The doc with every marker's content replaced by ``values``; ``skip`` names stay."""
    unknown = names_in(text) - set(values) - skip
    if unknown:
        raise DocsError(f"markers no generator writes: {', '.join(sorted(unknown))}")
    opened = text.count("<!-- generated: ")
    if opened != len(_BLOCK.findall(text)):
        raise DocsError("a '<!-- generated: NAME -->' block without its '<!-- end: NAME -->'")

    def inline(m: re.Match) -> str:
        name = m.group(1)
        return m.group(0) if name in skip else f"<!--v:{name}-->{values[name]}<!--/v-->"

    def block(m: re.Match) -> str:
        name = m.group(2)
        return m.group(0) if name in skip else m.group(1) + values[name] + m.group(4)

    return _BLOCK.sub(block, _INLINE.sub(inline, text))


def stale(text: str, values: dict[str, str]) -> list[str]:
    """The names whose committed content differs from ``values`` (for a test's message)."""
    out = [m.group(1) for m in _INLINE.finditer(text)
           if m.group(1) in values and m.group(2) != values[m.group(1)]]
    out += [m.group(2) for m in _BLOCK.finditer(text)
            if m.group(2) in values and m.group(3) != values[m.group(2)]]
    return out


def generated(root: Path, values: dict[str, str],
              skip: frozenset[str] = frozenset()) -> dict[Path, str]:
    return {root / name: fill((root / name).read_text(), values, skip) for name in DOCS}


def parse_tier(args: list[str]) -> tuple[str | None, list[str]]:
    """The tier of the command line and the other arguments: None (cheap only) or
    "all" (``--slow``)."""
    if "--slow" not in args:
        return None, args
    i = args.index("--slow")
    return "all", args[:i] + args[i + 1:]


def main(argv: list[str] | None = None) -> int:
    from hopbot.model.robot import load_robot

    tier, args = parse_tier(list(sys.argv[1:] if argv is None else argv))

    def files(root: Path) -> dict[Path, str]:
        robot = load_robot()
        values = cheap_values(robot, default_plans(robot))
        if tier is None:
            return generated(root, values, SLOW_NAMES)
        return generated(root, values | slow_values(root, robot))

    command = {None: CHEAP_COMMAND, "all": SLOW_COMMAND}[tier]
    return generator_main("hopbot.docsgen", files, DocsError, args, command=command)


if __name__ == "__main__":
    raise SystemExit(main())
