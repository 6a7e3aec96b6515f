"""The numbers of the docs that the code computes, written into them by a command.

README.md and docs/{reproduction,closed-loop,benchmarks}.md keep their
prose by hand; every number in them that hopbot computes sits between
markers and is rewritten from the code:

    <!--v:NAME-->4.98<!--/v-->                          one value in a sentence
    <!-- generated: NAME -->                           a block (a table)
    ...
    <!-- end: NAME -->

Two tiers, by cost. The cheap values (seconds: the default and paper-mode
plans, the paper's own scenario, manipulability, the packed table, a
simulation) are written by ``make docs`` (``python -m hopbot.docsgen
--write``) and checked by ``make test`` (tests/test_docs_current.py). The
slow ones (``hopbot limits`` sweeps and the SLSQP searches of the torque-
speed line, ~54 min on 2 cores, and the closed-loop runs, ~4 min) are
written by ``make docs-all`` (``--slow``) and checked by the test-all suite.
``--slow loop`` (``make docs-loop``) recomputes only the closed-loop runs
(LOOP_NAMES: firmware in simavr, MuJoCo, the one servo law) and keeps the
committed values of the searches, which do not depend on the simulators'
servo law. Timings are not generated: they carry their machine and date
(docs/benchmarks.md).
"""

from __future__ import annotations

import re
import sys
from collections.abc import Callable, Iterable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hopbot.codegen import generator_main
from hopbot.model.robot import JOINTS, Robot

if TYPE_CHECKING:
    from hopbot.model.servo import Servo
    from hopbot.planfile import PlanFile
    from hopbot.planner.checks import Check
    from hopbot.planner.flight import Flight
    from hopbot.planner.limits import Limit
    from hopbot.planner.plan import Plan, PlanOptions
    from hopbot.planner.stance import Stance
    from hopbot.sim.sil import FirmwareFiles, SilOptions, SilResult

DOCS = ("README.md", "docs/reproduction.md", "docs/closed-loop.md", "docs/benchmarks.md")
CHEAP_COMMAND = "make docs"
SLOW_COMMAND = "make docs-all"
LOOP_COMMAND = "make docs-loop"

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

    default: Plan            # method optimal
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
    flag = {SLOW_COMMAND: " --slow", LOOP_COMMAND: " --slow loop"}.get(command, "")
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


@dataclass(frozen=True)
class LinePeak:
    """Where a phase uses its torque-speed line most: joint, use, torque, speed."""

    joint: str
    use: float
    torque: float        # N m, the servo's torque on its joint
    speed: float         # rad/s
    power: float         # W, the largest servo output (torque times speed) of the phase


def line_peak(robot: Robot, phase: Stance | Flight) -> LinePeak:
    """The sample of most line use, as checks.line_checks finds it."""
    from hopbot.planner.checks import line_checks

    worst = line_checks(robot, phase.t, phase.servo_dot, phase.torque)
    j = int(np.argmax([c.value for c in worst]))
    i = int(np.flatnonzero(phase.t == worst[j].at_time)[0])
    return LinePeak(JOINTS[j], worst[j].value, float(abs(phase.torque[i, j])),
                    float(abs(phase.servo_dot[i, j])),
                    float((-phase.torque * phase.servo_dot).max()))


def joint_power(phase: Stance | Flight, joint: int) -> float:
    """A servo's largest mechanical output in a phase (its torque times its speed), W."""
    return float((-phase.torque[:, joint] * phase.servo_dot[:, joint]).max())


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
    """The paper, its scenario through hopbot's paper method, paper mode, default."""
    cols = (plans.scenario, plans.paper, plans.default)
    servo = plans.default.robot.servo

    def each(fn: Callable[[Plan], str]) -> list[str]:
        return [fn(p) for p in cols]

    def correction(p: Plan) -> str:
        if p.options.method != "paper":
            return "none (the optimizer shapes the flight)"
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
        "`--method paper` | default (`optimal`) |",
        "| --- | --- | --- | --- | --- |",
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


def line_table(plan: Plan) -> str:
    """Finding 5 of docs/closed-loop.md: each phase's most line use, and its power."""
    s = plan.robot.servo
    rows = ["| phase | most line use | at | torque (N m) | speed (rad/s) | line allows (N m) "
            "| largest servo output (W) |", "| --- | --- | --- | --- | --- | --- | --- |"]
    for name, ph in _phases(plan):
        pk = line_peak(plan.robot, ph)
        allows = s.stall_torque * max(0.0, 1 - pk.speed / s.no_load_speed)
        rows.append(_row(name, f"{pk.use:.2f}", pk.joint, f"{pk.torque:.2f}", f"{pk.speed:.2f}",
                         f"{allows:.2f}", f"{pk.power:.1f}"))
    return "\n".join(rows) + "\n\n" + _footer(CHEAP_COMMAND)


def cheap_values(robot: Robot, plans: Plans) -> dict[str, str]:
    """Every cheap number of the docs, by marker name."""
    from hopbot.planfile import plan_file
    from hopbot.sim.simulate import simulate_plan
    from hopbot.table.layout import TIMER_HZ
    from hopbot.table.pack import PackOptions, pack_plan

    d, p, s = plans.default, plans.paper, plans.scenario
    v: dict[str, str] = {"plan-table": plan_table(plans)}
    dfile = plan_file(d)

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
    v["default.rise_mm"] = f"{rise(d) * 1000:.0f}"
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

    # The default plan (README, reproduction, closed-loop).
    torque, speed = peak_torques(d), peak_speeds(d)
    v["default.checks"] = f"{len(d.checks)}"
    # SLSQP's vector is the epigraph variable (the peak servo use) and the solution.
    v["default.variables"] = f"{len(d.choices['solution']) + 1}"
    v["default.failed"] = f"{len(d.failed)}"
    v["default.use"] = f"{d.choices['peak_servo_use']:.3f}"
    v["default.use2"] = f"{d.choices['peak_servo_use']:.2f}"
    v["default.use_pct"] = f"{d.choices['peak_servo_use'] * 100:.0f}"
    v["default.knee_torque"] = f"{torque[1][0]:.2f}"
    v["default.knee_speed"] = f"{speed[1][0]:.2f}"
    v["default.hip_speed"] = f"{speed[2][0]:.2f}"
    v["default.clearance_mm"] = f"{worst_clearance(d).value * 1000:.1f}"
    v["default.momentum"] = f"{d.flight.momentum:.3f}"
    weight = robot.total_mass * robot.gravity
    grf0 = float(d.stance.grf[0, 1])
    v["default.stance_grf0"] = f"{grf0:.2f}"
    v["default.stance_grf0_pct"] = f"{grf0 / weight * 100:.0f}"
    v["default.landing_knee"] = f"{d.stance.servo[0, 1]:.2f}"
    sim = simulate_plan(dfile, hops=3)
    err = max(max(abs(h.differences()["liftoff_time"]), abs(h.differences()["touchdown_time"]))
              for h in sim.hops)
    v["default.sim_ok"] = f"{sum(h.cleared and h.landed for h in sim.hops)}"
    v["default.sim_err_ms"] = f"{err * 1000:.1f}"

    # Finding 5 (closed-loop) and the README's "60-70 %".
    v["line-table"] = line_table(d)
    use = np.max(list(line_use(d).values()), axis=0)
    v["default.line_use"] = ", ".join(f"{n} {u:.2f}" for n, u in zip(JOINTS, use))
    pushes = [line_peak(robot, ph).use for ph in (d.launch, d.stance)]
    v["default.push_excess"] = f"{(min(pushes) - 1) * 100:.0f}-{(max(pushes) - 1) * 100:.0f}"
    v["default.knee_line_use"] = f"{use[1]:.2f}"
    lp = line_peak(robot, d.launch)
    sv = robot.servo
    v["default.launch_peak_torque"] = f"{lp.torque:.2f}"
    v["default.launch_peak_speed"] = f"{lp.speed:.1f}"
    v["default.launch_peak_allows"] = (
        f"{sv.stall_torque * max(0.0, 1 - lp.speed / sv.no_load_speed):.2f}")
    # Finding 4: the fastest servo the Monte Carlo draws, and its line use in the launch.
    from hopbot.planner.checks import motor_line_use
    from hopbot.sim.robustness import Spread, draw_trials

    trials, _, seed = MONTE_CARLO
    fast = max(t.servo_speed for t in draw_trials(trials, seed, Spread()))
    fast_robot = replace(robot, servo=replace(sv, no_load_speed=sv.no_load_speed * fast))
    v["mc.fastest"] = f"{fast:.2f}"
    v["mc.fastest_use"] = (
        f"{motor_line_use(fast_robot, d.launch.servo_dot, d.launch.torque).max():.2f}")
    v["servo.line_power"] = f"{robot.servo.stall_torque * robot.servo.no_load_speed / 4:.1f}"
    v["default.knee_power_launch"] = f"{joint_power(d.launch, 1):.1f}"
    v["default.knee_power_stance"] = f"{joint_power(d.stance, 1):.1f}"
    v["default.hip_power_stance"] = f"{joint_power(d.stance, 2):.1f}"

    # The packed default table (README, docs/benchmarks.md).
    _, rep50 = pack_plan(dfile)
    _, rep330 = pack_plan(dfile, replace(PackOptions(), frame_rate=330.0))
    v["table.bytes"] = f"{rep50.table_bytes}"
    for name, rep in (("50", rep50), ("330", rep330)):
        tick_us = 1e6 / TIMER_HZ
        micro = np.format_float_positional(rep.worst_value_error * tick_us, precision=2,
                                           unique=False, fractional=False)
        v[f"table.fixed_{name}"] = f"{rep.worst_value_error:.3g} ticks ({micro} µs)"
        v[f"table.round_{name}"] = f"{rep.worst_pulse_error:.4f}"
    return v


def default_plans(robot: Robot) -> Plans:
    """The three plans of the cheap tier (a few seconds; paper mode dominates)."""
    from hopbot.planner.plan import PAPER_TAKEOFF
    from hopbot.planner.planner import PlanOptions, plan_hop

    return Plans(default=plan_hop(robot, 0.01, 0.01, PlanOptions()),
                 paper=plan_hop(robot, 0.01, 0.01, PlanOptions(method="paper")),
                 scenario=plan_hop(robot, 0.01, 0.01,
                                   PlanOptions(method="paper", takeoff=PAPER_TAKEOFF)))


# --- the slow tier ----------------------------------------------------------------------

# The closed-loop runs (``--slow loop``): they follow the simulators' servo law.
LOOP_NAMES = frozenset({"loop-open", "loop-compensated", "loop-tuned", "loop-replay",
                        "loop-robustness", "loop.open.late", "loop.open.apex", "loop.open.knee",
                        "loop.open.knee_plan", "loop.comp.late", "loop.tuned.late",
                        "loop.tuned.cost_start", "loop.tuned.cost", "loop.double.use",
                        "loop.double.late", "loop.double.flight", "loop.double.comp_late"})
# The planner's searches (``hopbot limits``, the line as a limit): the planner's law only.
SEARCH_NAMES = frozenset({"limits-box", "limits.height", "limits.upper", "limits-line",
                          "plan-line", "plan-wide"})
SLOW_NAMES = SEARCH_NAMES | LOOP_NAMES
TUNE_RUNS = 150      # the loop runs of `hopbot sil --tune` that docs/closed-loop.md quotes


def _attempts_table(limit: Limit) -> str:
    rows = ["| obstacle height (mm) | plan within every limit | peak servo use, or the worst "
            "broken limit |", "| --- | --- | --- |"]
    for a in sorted(limit.attempts, key=lambda a: a.height):
        rows.append(_row(f"{a.height * 1000:.2f}", "yes" if a.feasible else "no",
                         a.detail.replace("|", "\\|")))
    return "\n".join(rows)


def _failure(robot: Robot, height: float, options: PlanOptions) -> str:
    """One plan's outcome: its peak servo use, or why there is none and its line use."""
    from hopbot.planner.planner import PlanError, plan_hop

    try:
        plan = plan_hop(robot, height, 0.01, options)
    except PlanError as exc:
        text = f"no plan: {exc}"
        if exc.plan is not None:
            use = np.max(list(line_use(exc.plan).values()), axis=0)
            text += ("; its torque-speed line use " +
                     ", ".join(f"{n} {u:.3f}" for n, u in zip(JOINTS, use)))
        return text
    body = abs(plan.flight.spec.touchdown[2] - np.pi / 2)
    return (f"a plan, peak servo use {plan.choices['peak_servo_use']:.3f}, the body "
            f"{np.pi / 2 - body:.2f} rad from the horizontal at touchdown")


def loop_table(result: SilResult, command: str) -> str:
    """The first hop (the launch's) of a closed-loop or replay run against its plan."""
    from hopbot.sim.sil import launch_time

    head = f"`{command}`:\n\n"
    if not result.hops:
        return head + "no flight: the robot does not leave the ground as a hop\n\n"
    h, e = result.hops[0], result.hops[0].errors()
    p = h.planned
    push = h.liftoff_time - launch_time(result)
    seg = min(h.clearance, key=h.clearance.__getitem__).replace("_", " ")
    rows = ["| hop 0 (launch) | run | plan | error |", "| --- | --- | --- | --- |",
            _row("push (launch start to lift-off)", f"{push * 1000:.1f} ms",
                 f"{p.launch_time * 1000:.1f} ms", f"{(push - p.launch_time) * 1000:+.1f} ms"),
            _row("flight", f"{h.flight_time * 1000:.1f} ms", f"{p.flight_time * 1000:.1f} ms",
                 f"{e['flight_time'] * 1000:+.1f} ms"),
            _row("COG apex rise", f"{h.apex_rise * 1000:.1f} mm", f"{p.apex_rise * 1000:.1f} mm",
                 f"{e['apex_rise'] * 1000:+.1f} mm"),
            _row("foot apex", f"{h.foot_apex * 1000:.1f} mm", f"{p.foot_apex * 1000:.1f} mm",
                 f"{e['foot_apex'] * 1000:+.1f} mm"),
            _row("min clearance", f"{h.min_clearance * 1000:.1f} mm ({seg})",
                 f"{p.min_clearance * 1000:.1f} mm", f"{e['min_clearance'] * 1000:+.1f} mm"),
            _row("landing x (from the take-off foot)", f"{h.landing_x:.3f} m",
                 f"{p.landing_x:.3f} m", f"{e['landing_x'] * 1000:+.1f} mm")]
    fell = "; the robot falls" if result.fell else ""
    return (head + "\n".join(rows) + f"\n\n{result.consecutive_ok()} of {result.requested} "
            f"consecutive hops clear and land{fell}.\n\n")


MONTE_CARLO = (20, 3, 0)   # trials, hops, seed of docs/closed-loop.md's finding 4


def robustness_table(plans: dict[str, PlanFile], fw: FirmwareFiles, base: SilOptions) -> str:
    """Finding 4: the Monte Carlo of each variant (robustness.monte_carlo, as the CLI)."""
    from hopbot.sim.robustness import monte_carlo

    trials, hops, seed = MONTE_CARLO
    rows = ["| commands | hops that clear and land | first hops that do (their servo speed) "
            "| trials with all hops |", "| --- | --- | --- | --- |"]
    for name, data in plans.items():
        res = monte_carlo(data, fw, trials, hops=hops, seed=seed, base=base)
        first = [t["servo_speed"] for t in res.trials if t["cleared"] and t["cleared"][0]
                 and t["landed"][0]]
        speeds = f" (x{min(first):.2f}-{max(first):.2f})" if first else ""
        rows.append(_row(name, f"{res.share * 100:.1f} % of {trials * hops}",
                         f"{len(first)}{speeds}", f"{res.all_ok_share * 100:.0f} %"))
    return (f"`hopbot robustness /tmp/plan.json --trials {trials} --hops {hops} --seed {seed} "
            f"[--compensate | --tune {TUNE_RUNS}]`:\n\n" + "\n".join(rows) + "\n\n")


def _double(servo: Servo) -> Servo:
    """Twice the S777 in torque, speed and gain (tests/test_sil.py ``_double``): the
    servo with line margin of docs/closed-loop.md findings 2 and 5."""
    return replace(servo, stall_torque=2 * servo.stall_torque,
                   no_load_speed=2 * servo.no_load_speed, kp=2 * servo.kp)


def loop_values(root: Path, robot: Robot) -> dict[str, str]:
    """The default plan in the closed loop (firmware in simavr, MuJoCo) and replayed.

    The loop is built as ``hopbot sil`` builds it (cli._sil_options): the plan
    robot's servo by the one servo law (model/servo.drive_torque, the DC line
    always in it); ``--compensate`` from the servo's defaults, ``--tune`` in
    the loop with that servo; ``hopbot robustness`` perturbs that base.
    """
    from hopbot.planfile import plan_file
    from hopbot.planner.checks import motor_line_use
    from hopbot.planner.planner import PlanOptions, plan_hop
    from hopbot.sim import sil
    from hopbot.sim.replay import ReplayOptions, replay
    from hopbot.sim.servocomp import Compensation, compensate, tune_first_hop

    planned = plan_hop(robot, 0.01, 0.01, PlanOptions())
    plan = plan_file(planned)
    fw = sil.build_firmware(source_dir=root / "firmware")
    opts = sil.SilOptions(hops=3, servo=plan.robot.servo)
    comp = compensate(plan, comp=Compensation())
    tuning = tune_first_hop(plan, fw, evaluations=TUNE_RUNS, servo=opts.servo)
    tuned = compensate(plan, comp=tuning.compensation)

    base = "hopbot sil /tmp/plan.json --hops 3"
    runs = {"loop-open": (base, sil.run_sil(plan, fw, opts)),
            "loop-compensated": (f"{base} --compensate", sil.run_sil(comp, fw, opts)),
            "loop-tuned": (f"{base} --tune {TUNE_RUNS}", sil.run_sil(tuned, fw, opts))}
    cmd = _footer(LOOP_COMMAND)
    v = {name: loop_table(res, command) + cmd for name, (command, res) in runs.items()}
    v["loop-replay"] = loop_table(replay(plan, ReplayOptions(hops=1)),
                                  "hopbot replay /tmp/plan.json --hops 1") + cmd
    v["loop-robustness"] = robustness_table(
        {"open loop": plan, "`--compensate`": comp, f"`--tune {TUNE_RUNS}`": tuned},
        fw, opts) + cmd

    # Figures of the prose around the tables.
    def late(res: SilResult) -> str:
        """The first lift-off after the planned one (push minus the plan's launch), ms."""
        if not res.hops:
            return "none"
        h = res.hops[0]
        return f"{(h.liftoff_time - sil.launch_time(res) - h.planned.launch_time) * 1000:+.0f}"

    v["loop.open.late"] = late(runs["loop-open"][1])
    v["loop.open.apex"] = (f"{runs['loop-open'][1].hops[0].errors()['apex_rise'] * 1000:+.0f}"
                           if runs["loop-open"][1].hops else "none")
    v["loop.comp.late"] = late(runs["loop-compensated"][1])
    v["loop.tuned.late"] = late(runs["loop-tuned"][1])
    v["loop.tuned.cost_start"] = f"{tuning.start_cost:.0f}"
    v["loop.tuned.cost"] = f"{tuning.cost:.0f}"
    # The knee at the planned lift-off (launch start + the plan's launch time).
    res = runs["loop-open"][1]
    i = int(np.searchsorted(res.series.t, sil.launch_time(res) + planned.launch.duration))
    v["loop.open.knee"] = f"{res.series.servo[i, 1]:.2f}"
    v["loop.open.knee_plan"] = f"{planned.launch.servo[-1, 1]:.2f}"
    # Finding 5: twice the S777 (line margin), as tests/test_sil.py runs it.
    double = _double(plan.robot.servo)
    drobot = replace(robot, servo=double)
    push = planned.launch
    v["loop.double.use"] = f"{motor_line_use(drobot, push.servo_dot, push.torque).max():.2f}"
    dopts = sil.SilOptions(hops=1, after=0.3, servo=double)
    d_open = sil.run_sil(plan, fw, dopts)
    d_comp = sil.run_sil(compensate(plan, double), fw, dopts)
    v["loop.double.late"] = late(d_open)
    v["loop.double.flight"] = (f"{d_open.hops[0].flight_time * 1000:.0f}"
                               if d_open.hops else "none")
    v["loop.double.comp_late"] = late(d_comp)
    return v


def search_values(robot: Robot) -> dict[str, str]:
    """The planner's minutes-long searches (``hopbot limits``, the line as a limit)."""
    from hopbot.planner.limits import highest_obstacle
    from hopbot.planner.planner import PlanOptions

    # As `hopbot limits --servo-limit line` / `hopbot plan --servo-limit line` (cli._robot).
    line_robot = replace(robot, servo=replace(robot.servo, limit="line"))
    box = highest_obstacle(robot)
    line = highest_obstacle(line_robot)
    cmd = _footer(SLOW_COMMAND)
    v = {"limits-box": "`hopbot limits`:\n\n" + _attempts_table(box) + "\n\n" + cmd,
         "limits.height": f"{box.height * 1000:.2f}" if box.height else "none",
         "limits.upper": f"{box.upper * 1000:.2f}" if box.upper else "none",
         "limits-line": "`hopbot limits --servo-limit line`:\n\n" + _attempts_table(line)
                        + "\n\n" + cmd,
         "plan-line": "`hopbot plan --servo-limit line`: "
                      + _failure(line_robot, 0.01, PlanOptions()) + "\n\n" + cmd}
    wide = replace(PlanOptions(), touchdown_band=1.0, body_band=0.8, warm_start=False)
    v["plan-wide"] = ("\n".join(f"- {h * 1000:.0f} mm: " + _failure(robot, h, wide)
                                for h in (0.02, 0.03)) + "\n\n" + cmd)
    return v


def slow_values(root: Path, robot: Robot, tier: str = "all") -> dict[str, str]:
    """The numbers of searches and runs that take minutes each: ``tier`` "all"
    (``make docs-all``) or "loop" (``make docs-loop``: the closed-loop runs only)."""
    loop = loop_values(root, robot)
    return loop if tier == "loop" else search_values(robot) | loop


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
    """The tier of the command line and the other arguments: None (cheap only),
    "all" (``--slow``) or "loop" (``--slow loop``: the closed-loop runs only)."""
    if "--slow" not in args:
        return None, args
    i = args.index("--slow")
    tier = "loop" if args[i + 1:i + 2] == ["loop"] else "all"
    return tier, args[:i] + args[i + (2 if tier == "loop" else 1):]


def main(argv: list[str] | None = None) -> int:
    from hopbot.model.robot import load_robot

    tier, args = parse_tier(list(sys.argv[1:] if argv is None else argv))

    def files(root: Path) -> dict[Path, str]:
        robot = load_robot()
        values = cheap_values(robot, default_plans(robot))
        if tier is None:
            return generated(root, values, SLOW_NAMES)
        skip = SEARCH_NAMES if tier == "loop" else frozenset()
        return generated(root, values | slow_values(root, robot, tier), skip)

    command = {None: CHEAP_COMMAND, "all": SLOW_COMMAND, "loop": LOOP_COMMAND}[tier]
    return generator_main("hopbot.docsgen", files, DocsError, args, command=command)


if __name__ == "__main__":
    raise SystemExit(main())
