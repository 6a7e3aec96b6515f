"""The hopbot command line: plan a hop over an obstacle."""

# Every hopbot module is imported inside the command that needs it: the link
# commands (status, start, stop, upload) then run without scipy, matplotlib,
# MuJoCo or CasADi, and status, start and stop without numpy too
# (docs/benchmarks.md; tests/test_cli.py checks it).
from __future__ import annotations

import argparse
import sys
import textwrap
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, NoReturn

if TYPE_CHECKING:
    from hopbot.model.robot import Robot
    from hopbot.planfile import PlanFile
    from hopbot.planner.planner import Plan, PlanOptions
    from hopbot.table.codec import Table

EXIT_OK = 0
EXIT_VIOLATIONS = 1      # a plan was written but some limit is broken
EXIT_INPUT = 2           # bad arguments or robot file
EXIT_INFEASIBLE = 3      # no plan exists within the limits
# Serial link commands (upload, status, start, stop; link.py)
EXIT_PORT = 4            # no such serial port, or it cannot be opened
EXIT_NO_ANSWER = 5       # the board does not answer
EXIT_VERSION = 6         # firmware protocol / table format differs: reflash
EXIT_REFUSED = 7         # the board refused the table (reason printed)
EXIT_DEVICE = 8          # any other error the board reports (e.g. busy)
EXIT_INTERRUPTED = 130   # Ctrl-C (128 + SIGINT, as a shell reports it)


class _Parser(argparse.ArgumentParser):
    """argparse with its errors on one line: the problem and where to read more."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_INPUT, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _triple(text: str) -> tuple[float, float, float]:
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected three numbers T1,T2,T3, got {text!r}")
    if len(values) != 3:
        raise argparse.ArgumentTypeError(f"expected three numbers T1,T2,T3, got {text!r}")
    return values  # type: ignore[return-value]


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}")
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be positive, got {text}")
    return value


def _nonnegative(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}")
    if not value >= 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text}")
    return value


def _fraction(text: str) -> float:
    value = _nonnegative(text)
    if value > 1:
        raise argparse.ArgumentTypeError(f"must be between 0 and 1, got {text}")
    return value


def _whole(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}")


def _nonnegative_int(text: str) -> int:
    value = _whole(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text}")
    return value


def _run_hops(text: str) -> int:
    """The hops of a run started over the link: 0..65534 (65535 on the wire asks for
    the table's own)."""
    from hopbot.link.protocol import HOPS_TABLE
    value = _nonnegative_int(text)
    if value >= HOPS_TABLE:
        raise argparse.ArgumentTypeError(f"must be 0..{HOPS_TABLE - 1}, got {text}")
    return value


def _run_text(hops: int | None) -> str:
    """What a started run does, for `start` and `upload --start`."""
    if hops is None:
        return "the table's hops"
    if hops == 0:
        return "hopping on until `hopbot stop` (hops 0)"
    return f"a run of {hops} hop{'s' if hops != 1 else ''}"


def _positive_int(text: str) -> int:
    value = _whole(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {text}")
    return value


def _output_file(path: str) -> Path:
    """An output file's path with its folder created (as `report` creates its own)."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    return out


def _output_dir(path: str) -> Path:
    """An output folder, created with its parents."""
    out = Path(path)
    out.mkdir(parents=True, exist_ok=True)
    return out


# The options of one method only: given with the other, they are an error (not ignored).
_PAPER_ONLY = {"takeoff": "--takeoff", "touchdown": "--touchdown",
               "end_effector": "--end-effector", "weight": "--weight",
               "obstacle_distance": "--obstacle-distance", "servo_limit": "--servo-limit"}
_HOPREST_ONLY = {"frame_rate": "--frame-rate", "servo_scale": "--servo-scale",
                 "gain": "--gain", "rotor_inertia": "--rotor-inertia", "drive": "--drive",
                 "cop_margin": "--cop-margin", "capture_margin": "--capture-margin",
                 "stand_margin": "--stand-margin", "friction_use": "--friction-use",
                 "normal_force": "--normal-force", "rest": "--rest",
                 "objective": "--objective",
                 "solution_out": "--solution-out", "replay": "--replay"}


def _add_common_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--robot", metavar="FILE", help="robot TOML (default: the paper's robot)")
    p.add_argument("--obstacle-length", type=_positive, default=0.01, metavar="M",
                   help="obstacle length along the hop (default 0.01 m)")
    p.add_argument("--clearance", type=_nonnegative, default=None, metavar="M",
                   help="least distance of the robot to the obstacle (default 0.005 m)")


def _add_cycle_args(p: argparse.ArgumentParser) -> argparse._ArgumentGroup:
    """The hop-to-rest cycle's servo and margins (planner/hoprest_plan.CycleOptions);
    returns their group, for the options only `plan` has."""
    g = p.add_argument_group("hop-to-rest cycle (the default method)")
    g.add_argument("--frame-rate", type=_positive, default=None, metavar="HZ",
                   help="servo pulse rate: 50 analog, up to ~330 digital (default: the "
                        "robot's [servo] frame_rate)")
    g.add_argument("--servo-scale", type=_positive, default=None, metavar="X",
                   help="stall torque, speed and gain times X (default 1: the robot's servo)")
    g.add_argument("--gain", type=_positive, default=None, metavar="NM_PER_RAD",
                   help="servo position gain before saturation (default: the robot's "
                        "[servo] kp)")
    g.add_argument("--rotor-inertia", type=_positive, default=None, metavar="KG_M2",
                   help="reflected rotor inertia per servo (default: the robot's [servo] "
                        "rotor_inertia)")
    g.add_argument("--drive", type=_positive, default=None, metavar="FRACTION",
                   help="largest servo drive allowed, a fraction of the DC line "
                        "(default 0.85)")
    g.add_argument("--cop-margin", type=_nonnegative, default=None, metavar="M",
                   help="centre of pressure kept this far inside each end of the sole "
                        "(default 0.008 m)")
    g.add_argument("--capture-margin", type=_nonnegative, default=None, metavar="M",
                   help="the COG and its capture point kept this far inside each end "
                        "of the sole from the touchdown on (default: no such limit)")
    g.add_argument("--stand-margin", type=_nonnegative, default=None, metavar="M",
                   help="the rest posture's COG kept this far inside each end of the "
                        "sole (default 0.010 m)")
    g.add_argument("--friction-use", type=_positive, default=None, metavar="FRACTION",
                   help="largest share of the friction coefficient used (default 0.8)")
    g.add_argument("--normal-force", type=_nonnegative, default=None, metavar="FRACTION",
                   help="least normal force in stance, a fraction of the weight "
                        "(default 0.10; the lift-off frame excepted)")
    g.add_argument("--saturate", action="store_true",
                   help="let the drive saturate on the line (no margin): the least a "
                        "servo that clips can do")
    g.add_argument("--cold", action="store_true",
                   help="solve every stage from scratch, not from the stored seeds "
                        "(minutes; `make seeds` writes the seeds this way)")
    g.add_argument("--robust", action="store_true",
                   help="also carry the robot's spread: the same targets must clear, land "
                        "and settle for its weak and strong corners too (scenario NLP, "
                        "docs/hop-to-rest.md; several minutes more)")
    g.add_argument("--solution-out", metavar="FILE",
                   help="also write the optimizer's solution (nodes, multipliers): a seed")
    return g


def _add_plan_args(p: argparse.ArgumentParser) -> None:
    _add_common_args(p)
    p.add_argument("--method", choices=("hoprest", "paper"), default="hoprest",
                   help="hoprest: the hop-to-rest cycle through the servo model, CasADi + "
                        "IPOPT (default); paper: the paper's steady cycle as published")
    g = _add_cycle_args(p)
    g.add_argument("--objective", choices=("use", "margin"), default=None,
                   help="use: least peak servo drive (default); margin: then the most "
                        "extra distance on the CoP, clearance and rest-COG margins "
                        "within the drive cap (`hopbot limits`: the highest obstacle)")
    g.add_argument("--rest", type=_positive, default=None, metavar="S",
                   help="time the stand is held between landing and the next push-off "
                        "(default 2 s: the landed robot sways on its servos for about 1 s)")
    g.add_argument("--replay", type=_positive_int, default=None, metavar="N",
                   help="then play N hops of the plan in MuJoCo through the servo model")
    g = p.add_argument_group("the paper's steady cycle (--method paper)")
    g.add_argument("--obstacle-distance", type=_positive, default=None, metavar="M",
                   help="near edge of the obstacle from the take-off foot (default: "
                        "centred between take-off toe and landing heel)")
    g.add_argument("--touchdown", type=_triple, default=None, metavar="T1,T2,T3",
                   help="touchdown posture, absolute angles in rad (default 1.35,2.15,1.40)")
    g.add_argument("--takeoff", type=_triple, default=None, metavar="T1,T2,T3",
                   help="this take-off posture (absolute angles, rad) instead of eq 13's, "
                        "e.g. the paper's 1.01,1.74,1.5708")
    g.add_argument("--end-effector", choices=("cog", "hip"), default=None,
                   help="inertia matching end effector (eq 5; default cog)")
    g.add_argument("--weight", choices=("inertia", "identity"), default=None,
                   help="pseudo-inverse weight W of eq 5 (default inertia)")
    _add_servo_limit(g)


def _add_servo_limit(p) -> None:
    p.add_argument("--servo-limit", choices=("box", "line"), default=None,
                   help="box: stall torque and rated speed apart; line: also the DC "
                        "motor's torque-speed line (docs/closed-loop.md 5); default: the "
                        "robot's [servo] limit")


def _reject(args: argparse.Namespace, options: dict[str, str], method: str) -> None:
    given = [flag for key, flag in options.items() if getattr(args, key, None) not in
             (None, False)]
    if given:
        other = "paper" if method == "hoprest" else "hoprest"
        raise ValueError(f"{', '.join(given)}: not an option of the {method} method; drop "
                         f"it or choose --method {other} (`hopbot plan --help`)")


def _robot(args: argparse.Namespace) -> Robot:
    """The robot of --robot, with the servo limit of --servo-limit when given."""
    from hopbot.model.robot import load_robot

    robot = load_robot(args.robot)
    if getattr(args, "servo_limit", None) is None:
        return robot
    return replace(robot, servo=replace(robot.servo, limit=args.servo_limit))


def _options(args: argparse.Namespace) -> PlanOptions:
    from hopbot.planner.planner import PAPER_TOUCHDOWN, PlanOptions
    from hopbot.planner.posture import Interpretation

    return PlanOptions(method="paper", touchdown=args.touchdown or PAPER_TOUCHDOWN,
                       takeoff=args.takeoff,
                       margin=0.005 if args.clearance is None else args.clearance,
                       obstacle_distance=args.obstacle_distance,
                       interpretation=Interpretation(args.end_effector or "cog",
                                                     args.weight or "inertia"))


def _cycle_options(args: argparse.Namespace, objective: str = "use"):
    """CycleOptions of the command line, the defaults where a flag is not given."""
    from hopbot.planner import hoprest as hr
    from hopbot.planner.hoprest_plan import REST, CycleOptions

    d = hr.Margins()
    pick = lambda value, default: default if value is None else value  # noqa: E731
    margins = replace(d, use=pick(args.drive, d.use), cop=pick(args.cop_margin, d.cop),
                      friction=pick(args.friction_use, d.friction),
                      normal=pick(args.normal_force, d.normal),
                      clearance=pick(args.clearance, d.clearance),
                      capture=pick(args.capture_margin, d.capture),
                      stand_cog=pick(args.stand_margin, d.stand_cog))
    return CycleOptions(margins=margins, frame_rate=args.frame_rate,
                        servo_scale=pick(args.servo_scale, 1.0), gain=args.gain,
                        rotor_inertia=args.rotor_inertia,
                        rest=pick(getattr(args, "rest", None), REST), saturate=args.saturate,
                        objective=objective, cold=args.cold,
                        robust=("weak", "strong") if args.robust else ())



def summary(plan: Plan) -> str:
    """A short human summary of a plan."""
    import numpy as np

    from hopbot.model.robot import JOINTS
    from hopbot.planner.checks import motor_line_use

    r, fl, st = plan.robot, plan.flight, plan.stance
    lines = [
        f"method {plan.options.method}; obstacle {plan.obstacle.height * 1000:.1f} x "
        f"{plan.obstacle.length * 1000:.1f} mm, near edge {plan.obstacle.near_edge_x:.3f} m",
        "take-off posture theta = (" + ", ".join(f"{v:.3f}" for v in plan.takeoff.theta)
        + f") rad, inertia matching {plan.takeoff.inertia_matching:.2f} N, "
          f"jumping angle {plan.takeoff.jumping_angle:.3f} rad",
        "touchdown posture theta = (" + ", ".join(f"{v:.3f}" for v in fl.spec.touchdown)
        + ") rad, k = (" + ", ".join(f"{v:g}" for v in fl.spec.k) + ")",
        f"stance {st.duration * 1000:.1f} ms, flight {fl.duration * 1000:.1f} ms, "
        f"launch {plan.launch.duration * 1000:.1f} ms; COG apex rise "
        f"{(fl.cog[:, 1].max() - fl.cog[0, 1]) * 1000:.1f} mm; landing at "
        f"{fl.landing_x:.3f} m",
        f"angular momentum about the COG {fl.momentum:.4f} kg m^2/s "
        f"({fl.iterations} attitude iterations)",
    ]
    ch = plan.choices
    lines.append(f"stance time rule: {ch['stance_time_rule']}; foot-lift correction "
                 f"{'converged' if ch['correction_converged'] else 'did not converge'}")
    for j, name in enumerate(JOINTS):
        tau = max(np.abs(ph.torque[:, j]).max() for ph in (st, fl, plan.launch))
        spd = max(np.abs(ph.servo_dot[:, j]).max() for ph in (st, fl, plan.launch))
        lines.append(f"  {name:5s}: peak torque {tau:5.2f} / {r.servo.stall_torque:.2f} N m, "
                     f"peak speed {spd:5.2f} / {r.servo.no_load_speed:.2f} rad/s")
    line = np.max([motor_line_use(r, ph.servo_dot, ph.torque)
                   for ph in (st, fl, plan.launch)], axis=0)
    lines.append("torque-speed line use (a planner limit only with --servo-limit line; "
                 "docs/closed-loop.md 5): "
                 + ", ".join(f"{n} {u:.2f}" for n, u in zip(JOINTS, line)))
    clear = [c for c in plan.checks if c.name.startswith("clearance_")]
    worst = min(clear, key=lambda c: c.value)
    lines.append(f"clearance {worst.value * 1000:.1f} mm ({worst.name[10:]}), "
                 f"margin {plan.options.margin * 1000:.1f} mm")
    failed = plan.failed
    if failed:
        lines.append(f"{len(failed)} failed check(s):")
        lines.extend("  " + c.describe() for c in failed)
    else:
        lines.append(f"all {len(plan.checks)} checks pass")
    return "\n".join(lines)


def cycle_summary(cycle) -> str:
    """A short human summary of a planned hop-to-rest cycle (hoprest_plan.Cycle)."""
    sol, sv = cycle.solution, cycle.servo
    lines = [f"hop-to-rest cycle over {cycle.obstacle.height * 1e3:.1f} x "
             f"{cycle.obstacle.length * 1e3:.1f} mm; servo: stall {sv.stall_torque:.2f} N m, "
             f"no-load {sv.no_load_speed:.2f} rad/s, gain {sv.kp:g} N m/rad, "
             f"{sv.frame_rate:g} Hz frames"]
    for st in cycle.stages:
        lines.append(f"  {st.values['stage']}: {st.status}, peak drive {st.peak_use:.3f} of "
                     f"the line, {st.values.get('iterations')} iterations, "
                     f"{st.solve_time:.1f} s")
    if cycle.peak is not None and sol.values.get("phase_use"):
        pk, pu = cycle.peak, sol.values["phase_use"]
        lines.append(f"peak drive {sol.peak_use:.3f} of the line at the {pk.joint}, {pk.phase}, "
                     f"t = {pk.time:.3f} s (push-off {pu[0]:.2f}, flight {pu[1]:.2f}, "
                     f"landing {pu[2]:.2f}); hop {sol.values['hop'] * 1e3:.1f} mm")
    if sol.values.get("extra"):
        mg = cycle.plan.margins
        lines.append(f"most margin: {cycle.extra * 1e3:.2f} mm more on the CoP, clearance "
                     f"and rest-COG margins (now {mg.cop * 1e3:.2f}, "
                     f"{mg.clearance * 1e3:.2f} and {mg.stand_cog * 1e3:.2f} mm; "
                     f"{sol.values['extra'] * 1e3:.2f} mm at the optimizer's nodes)")
    active = sol.values.get("active") or []
    if active:
        lines.append("active limits at the optimum: " + ", ".join(n for n, _ in active))
    plan = cycle.plan
    if plan is not None:
        failed = [c for c in plan.checks if not c.ok]
        lines.append(f"predicted motion: {len(plan.checks) - len(failed)} of "
                     f"{len(plan.checks)} checks pass"
                     + "".join(f"\n  failed {c.describe()}" for c in failed))
    return "\n".join(lines)


def cmd_plan(args: argparse.Namespace) -> int:
    if args.method == "paper":
        _reject(args, {**_HOPREST_ONLY, "saturate": "--saturate", "cold": "--cold",
                      "robust": "--robust"}, "paper")
        return _plan_paper(args)
    _reject(args, _PAPER_ONLY, "hoprest")
    return _plan_cycle(args)


def _plan_paper(args: argparse.Namespace) -> int:
    from hopbot.planfile import write_plan
    from hopbot.planner.planner import PlanError, plan_hop

    robot = _robot(args)
    output = _output_file(args.output) if args.output else None
    try:
        plan = plan_hop(robot, args.obstacle_height, args.obstacle_length, _options(args))
    except PlanError as exc:
        if exc.plan is not None and output:
            # Keep the best attempt for inspection; the exit code still says "no plan".
            write_plan(exc.plan, output)
            print(f"best infeasible attempt written to {args.output}", file=sys.stderr)
        print(f"hopbot: infeasible: {exc}", file=sys.stderr)
        return EXIT_INFEASIBLE
    print(summary(plan))
    if output:
        write_plan(plan, output)
        print(f"plan written to {args.output}")
    return EXIT_VIOLATIONS if plan.failed else EXIT_OK


def _solve_cycle(args: argparse.Namespace, height: float, objective: str):
    """The cycle of the command line, its solution written with --solution-out; None
    when Ctrl-C stopped the optimizer."""
    import json

    from hopbot.model.robot import load_robot
    from hopbot.planner import hoprest as hr
    from hopbot.planner import hoprest_seed as seeds
    from hopbot.planner.hoprest_plan import plan_cycle
    from hopbot.table import layout

    robot = load_robot(args.robot)
    obstacle = hr.Obstacle(height=height, length=args.obstacle_length)
    # The output folders first: a path that cannot be written fails before minutes of IPOPT.
    for path in (args.output, args.solution_out):
        if path:
            _output_file(path)
    try:
        cycle = plan_cycle(robot, obstacle, _cycle_options(args, objective),
                           pulse_step_us=1e6 / layout.TIMER_HZ)
    except KeyboardInterrupt:
        print("hopbot: interrupted: the optimizer was stopped, nothing written",
              file=sys.stderr)
        return None
    print(cycle_summary(cycle))
    if args.solution_out:
        _output_file(args.solution_out).write_text(json.dumps(
            seeds.solution_to_dict(cycle.solution, cycle.servo, obstacle), indent=1))
        print(f"solution written to {args.solution_out}")
    return cycle


def _plan_cycle(args: argparse.Namespace) -> int:
    """Exit 0 when the cycle keeps every margin (and, with --replay, MuJoCo makes
    every hop), 3 when none does (what binds is named; -o writes the best attempt),
    1 when the replay fails."""
    from hopbot.planfile import plan_file, write_plan

    cycle = _solve_cycle(args, args.obstacle_height, args.objective or "use")
    if cycle is None:
        return EXIT_INTERRUPTED
    if args.output:
        write_plan(cycle.plan, _output_file(args.output))
        print(f"{'best attempt' if cycle.binding else 'plan'} written to {args.output}")
    if cycle.binding:
        print(f"hopbot: no cycle within the margins: {cycle.binding} (docs/hop-to-rest.md)",
              file=sys.stderr)
        return EXIT_INFEASIBLE
    if args.replay:
        from hopbot.sim.servo_replay import ReplayOptions, replay
        data = plan_file(cycle.plan)
        rep = replay(data, ReplayOptions(hops=args.replay))
        _print_servo_replay(data, rep)
        if rep.good_hops < args.replay:
            return EXIT_VIOLATIONS
    return EXIT_OK


def _cmd_limits(args: argparse.Namespace) -> int:
    """The highest obstacle of --obstacle-length whose cycle keeps every margin:
    the hop-to-rest NLP with the obstacle's height as the objective."""
    from hopbot.planfile import write_plan

    cycle = _solve_cycle(args, 0.01, "height")
    if cycle is None:
        return EXIT_INTERRUPTED
    length = args.obstacle_length * 1e3
    if cycle.binding:
        print(f"hopbot: no {length:g} mm-long obstacle is within the margins: "
              f"{cycle.binding}", file=sys.stderr)
        if args.output:
            write_plan(cycle.plan, _output_file(args.output))
            print(f"best attempt written to {args.output}")
        return EXIT_INFEASIBLE
    active = [n for n, _ in cycle.solution.values.get("active") or []]
    print(f"highest obstacle: {cycle.obstacle.height * 1e3:.1f} mm high x {length:g} mm long")
    print("binding limits above it: " + (", ".join(active) or "none reported"))
    if args.output:
        write_plan(cycle.plan, _output_file(args.output))
        print(f"plan at the limit written to {args.output}")
    return EXIT_OK



def _cmd_report(args: argparse.Namespace) -> int:
    """Write the paper's figures of a plan JSON into a directory (report.py)."""
    # Imported here so that `hopbot plan` does not pay for loading matplotlib.
    from hopbot.planfile import PlanFileError, read_plan
    from hopbot.report import write_report

    data = read_plan(args.plan)
    try:
        entries = write_report(data, args.output)
    except OSError as exc:
        raise PlanFileError(f"cannot write the report to {args.output}: {exc}") from exc
    print(f"{len(entries)} figures and index.md written to {args.output}")
    return EXIT_OK


def _cmd_simulate(args: argparse.Namespace) -> int:
    """Forward-simulate a plan JSON; exit 0 only if every hop clears and lands."""
    from hopbot.planfile import read_plan
    from hopbot.sim import simulate

    data = read_plan(args.plan)
    output = _output_file(args.output) if args.output else None
    result = simulate.simulate_plan(data, hops=args.hops, start=args.start)
    print(simulate.summary(result))
    if output:
        simulate.write_result(result, output)
        print(f"simulation written to {args.output}")
    return EXIT_OK if result.ok else EXIT_VIOLATIONS


def _cmd_pack(args: argparse.Namespace) -> int:
    """Pack a plan JSON into a firmware trajectory table (pack.py)."""
    from hopbot.planfile import read_plan
    from hopbot.table.codec import encode
    from hopbot.table.pack import PackOptions, c_header, pack_plan

    options = PackOptions(frame_rate=args.frame_rate, idle=args.idle, hops=args.hops,
                          debounce=args.debounce_ms / 1000.0, blank=args.blank)
    table, report = pack_plan(read_plan(args.plan), options)
    data = encode(table)
    _output_file(args.output).write_bytes(data)
    if args.c_header:
        _output_file(args.c_header).write_text(
            c_header(data, f"hopbot pack {args.plan}", report))
    print(report.describe())
    from hopbot.link.client import UPLOAD_CAPACITY
    if len(data) > UPLOAD_CAPACITY:
        print(f"hopbot: warning: {len(data)} bytes exceed the {UPLOAD_CAPACITY} bytes "
              "`hopbot upload` can send; it fits the built-in flash table (--c-header)",
              file=sys.stderr)
    print(f"table written to {args.output}"
          + (f", C header to {args.c_header}" if args.c_header else ""))
    return EXIT_OK


def _cmd_expect(args: argparse.Namespace) -> int:
    """Pulses the firmware emits for a table and a contact timeline (table/expect.py)."""
    from hopbot.table import expect as fm

    table = _decode_file(args.table)
    timeline = fm.read_timeline(args.contacts)
    for hazard in fm.hazards(table, timeline):
        print(f"hopbot: warning: {hazard}: the firmware may differ by a frame there",
              file=sys.stderr)
    run = fm.simulate(table, timeline, frames=args.frames, fault=args.fault)
    _output_file(args.output).write_text(fm.to_csv(table, run))
    print(f"{len(run.pulses)} frames, {len(run.touchdowns)} touchdowns"
          + (f", done at frame {run.done_frame}" if run.done_frame is not None else "")
          + f"; written to {args.output}")
    return EXIT_OK


def _sil_plan(args: argparse.Namespace, data: PlanFile, fw=None) -> PlanFile | None:
    """The plan, servo-compensated with --compensate or --tune (servocomp.py); None when
    Ctrl-C stopped the tuning (its best compensation so far is printed)."""
    if data.method == "hoprest" and (args.tune or args.compensate):
        from hopbot.planfile import PlanFileError
        raise PlanFileError(f"{args.plan} is a hop-to-rest plan: its targets are planned "
                            "through the servo law already; --compensate and --tune are "
                            "for steady-cycle plans")
    if args.tune:
        from hopbot.progress import Progress
        from hopbot.sim.servocomp import compensate, tune_first_hop

        # Nelder-Mead stops at --tune loop runs, or earlier when it converges.
        with Progress("sil --tune", total=args.tune + 1, unit="run") as bar:
            tuning = tune_first_hop(
                data, fw, evaluations=args.tune, servo=_sil_options(args, data).servo,
                on_evaluation=lambda c, best: bar.step(f"cost {c:.2f}, best {best:.2f}"))
        print(f"{'interrupted: best so far' if tuning.interrupted else 'tuned'}: the launch "
              f"and flight compensation in the loop: cost {tuning.start_cost:.2f} -> "
              f"{tuning.cost:.2f} in {tuning.evaluations} runs; {tuning.compensation}")
        if tuning.interrupted:
            return None
        return compensate(data, comp=tuning.compensation)
    if args.compensate:
        from hopbot.sim.servocomp import Compensation, compensate
        data = compensate(data, comp=Compensation(lead=args.lead_ms / 1000.0))
    return data


def _sil_options(args: argparse.Namespace, data: PlanFile):
    """SilOptions of the command line: hops, and the plan robot's servo."""
    from hopbot.sim.sil import SilOptions

    return SilOptions(hops=args.hops, servo=data.robot.servo)


def _cmd_sil(args: argparse.Namespace) -> int:
    """Firmware in simavr in lockstep with MuJoCo (sil.py); exit 0 if N hops clear and land."""
    from hopbot.planfile import read_plan
    from hopbot.sim import sil, simulate

    plan = read_plan(args.plan)
    output = _output_dir(args.output) if args.output else None
    fw = sil.build_firmware(args.build_dir, args.firmware)
    data = _sil_plan(args, plan, fw)
    if data is None:
        return EXIT_INTERRUPTED
    result = sil.run_sil(data, fw, _sil_options(args, data))
    print(sil.summary(result))
    if output:
        from hopbot.sim.figures import write_outputs
        # The reference: the plan as planned (not its compensated commands), ideal servos;
        # a hop-to-rest plan has no steady cycle to simulate.
        ideal = (None if plan.method == "hoprest"
                 else simulate.simulate_plan(plan, hops=args.hops, start="launch"))
        files = write_outputs(result, ideal, output, gif=not args.no_gif)
        print(f"{len(files)} files written to {args.output}")
    return EXIT_OK if result.ok else EXIT_VIOLATIONS


def _cmd_replay(args: argparse.Namespace) -> int:
    """The plan in MuJoCo: a hop-to-rest plan through the servo model (servo_replay.py),
    a steady-cycle plan under ideal servos (replay.py); exit 0 if N hops count."""
    import json

    from hopbot.planfile import read_plan
    from hopbot.sim import sil, simulate
    from hopbot.sim.replay import ReplayOptions, replay

    data = read_plan(args.plan)
    if data.method == "hoprest":
        from hopbot.sim import servo_replay
        rep = servo_replay.replay(data, servo_replay.ReplayOptions(hops=args.hops))
        _print_servo_replay(data, rep)
        return EXIT_OK if rep.good_hops == args.hops else EXIT_VIOLATIONS
    out = _output_dir(args.output) if args.output else None
    result = replay(data, ReplayOptions(hops=args.hops, ankle=args.ankle))
    print(sil.summary(result))
    if out:
        from hopbot.sim.figures import (
            plot_joints,
            plot_paths,
            stick_title,
            write_gif,
            write_index,
            write_series_csv,
        )
        (out / "replay.json").write_text(json.dumps(sil.result_to_dict(result), indent=1))
        write_series_csv(result, out / "series.csv")
        ideal = simulate.simulate_plan(data, hops=args.hops, start="launch")
        plot_joints(result, ideal, out / "joints.png")
        plot_paths(result, ideal, out / "paths.png")
        files = [out / n for n in ("joints.png", "paths.png", "series.csv", "replay.json")]
        if not args.no_gif:
            write_gif(result, out / "stick.gif", ideal)
            files.insert(0, out / "stick.gif")
        write_index(out, files, stick_title(result))
        print(f"{', '.join(f.name for f in files)} and index.md written to {args.output}")
    return EXIT_OK if result.ok else EXIT_VIOLATIONS


def _print_servo_replay(plan, rep) -> None:
    """A hop-to-rest replay, hop by hop, against the plan's own figures."""
    from hopbot.sim.judge import describe, planned_figures
    f = planned_figures(plan)
    print(f"plan : lift-off {f['liftoff'] * 1e3:.1f} ms, touchdown {f['touchdown'] * 1e3:.1f} "
          f"ms, apex {f['apex'] * 1e3:.1f} mm, landing {f['landing_x'] * 1e3:.1f} mm")
    for h in rep.hops:
        print(describe(h, f))
    print(f"{rep.good_hops} of {len(rep.hops)} hops counted in a row")


def _cmd_robustness(args: argparse.Namespace) -> int:
    """Monte Carlo of the closed loop (robustness.py)."""
    import json

    from hopbot.model.spread import Spread
    from hopbot.planfile import read_plan
    from hopbot.progress import Progress
    from hopbot.sim import sil
    from hopbot.sim.robustness import end_trials, monte_carlo

    plan = read_plan(args.plan)
    out = _output_dir(args.output) if args.output else None
    fw = sil.build_firmware(args.build_dir, args.firmware)
    data = _sil_plan(args, plan, fw)
    if data is None:
        return EXIT_INTERRUPTED
    base = _sil_options(args, data)
    labels: dict[int, str] = {}
    drawn = None
    trials = args.trials
    servo, contact = base.servo or data.robot.servo, base.model.solref[0]
    spread = Spread().narrowed(args.spread, servo, contact_time=contact)
    if args.ends:
        ends = end_trials(servo, spread=spread, contact_time=contact)
        labels = {t.index: label for label, t in ends}
        drawn = [t for _, t in ends]
        trials = len(drawn)
    with Progress("robustness", total=trials, unit="trial") as bar:
        res = monte_carlo(
            data, fw, trials, hops=args.hops, seed=args.seed, workers=args.workers,
            spread=spread, base=base, drawn=drawn,
            on_trial=lambda t: bar.step(
                f"trial {t['index']}: {t['ok_hops']}/{t['requested']} hops"))
    # A hop-to-rest plan's hops count by the hop-to-rest judgement (judge.py).
    counted = "count" if data.method == "hoprest" else "clear and land"
    for t in res.trials:
        why = next((w for w in t["why"] if w), "")
        if labels:
            t["label"] = labels[t["index"]]
            print(f"  {t['label']}: {t['ok_hops']}/{t['requested']} hops {counted}"
                  f"{' (fell)' if t['fell'] else ''}" + (f"; first failure: {why}" if why else ""))
            continue
        print(f"  trial {t['index']}: gain x{t['servo_gain']:.2f}, deadband "
              f"{t['deadband_us']:.1f} us, speed x{t['servo_speed']:.3f}, rotor "
              f"{t['rotor_inertia']:.1e} kg m^2, friction {t['friction']:.2f} N m, delay "
              f"{t['switch_delay'] * 1000:.2f} ms, contact {t['contact_time'] * 1000:.1f} ms: "
              f"{t['ok_hops']}/{t['requested']} hops {counted}{' (fell)' if t['fell'] else ''}"
              + (f"; first failure: {why}" if why else ""))
    modes = "; ".join(f"{reason}: {n}" for reason, n in res.failure_modes.items())
    if res.interrupted:
        print(f"interrupted after {len(res.trials)} of {trials} trials: "
              f"{res.share * 100:.1f} % of their hops {counted}; "
              f"{res.all_ok_share * 100:.1f} % of them do all {args.hops} (nothing written)")
        return EXIT_INTERRUPTED
    print(f"{res.share * 100:.1f} % of {trials * args.hops} hops {counted}; "
          f"{res.all_ok_share * 100:.1f} % of trials do all {args.hops} "
          f"(required: {args.require * 100:.1f} %)"
          + (f", the spread narrowed to {args.spread:g} of its width" if args.spread < 1 else ""))
    if modes:
        print(f"failure modes (trials, by their first hop that fails): {modes}")
    if out:
        from hopbot.sim.figures import plot_robustness, write_index
        (out / "robustness.json").write_text(json.dumps(
            {"share": res.share, "all_ok_share": res.all_ok_share, "hops": res.hops,
             "spread": args.spread,
             "failure_modes": res.failure_modes, "trials": list(res.trials)}, indent=1))
        plot_robustness(res.trials, out / "robustness.png", res.failure_modes)
        write_index(out, [out / "robustness.png", out / "robustness.json"],
                    f"robustness: {len(res.trials)} closed-loop trials of {args.hops} hop(s)",
                    timed=False)
        print(f"robustness.json, robustness.png and index.md written to {args.output}")
    # k / n against a decimal SHARE: 1e-12 absorbs the float rounding of either side.
    if res.all_ok_share < args.require - 1e-12:
        print(f"hopbot: {res.all_ok_share * 100:.1f} % of trials make every hop, below the "
              f"{args.require * 100:.1f} % of --require", file=sys.stderr)
        return EXIT_VIOLATIONS
    return EXIT_OK


def _add_sil_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("plan", help="plan JSON written by `hopbot plan -o`")
    p.add_argument("--hops", type=_positive_int, default=3, metavar="N",
                   help="hops after the launch, the table's hop count: the firmware ends "
                        "the run (a hop-to-rest plan: after the N-th landing, in its rest "
                        "posture; each hop judged with its rest); default 3")
    p.add_argument("--compensate", action="store_true",
                   help="add the servo lead and torque feedforward (servocomp.py)")
    p.add_argument("--lead-ms", type=_nonnegative, default=0.0, metavar="MS",
                   help="with --compensate: command lead in ms (default 0)")
    p.add_argument("--tune", type=_nonnegative_int, default=0, metavar="EVALS",
                   help="tune the launch/flight compensation in the loop first "
                        "(Nelder-Mead, EVALS loop runs; ~0.4 s each)")
    p.add_argument("--firmware", default=None, metavar="DIR",
                   help="firmware source directory (default: $HOPBOT_FIRMWARE, else "
                        "./firmware when run from the checkout)")
    p.add_argument("--build-dir", default=None, metavar="DIR",
                   help="firmware build directory (default: DIR/build)")


def _link_errors(fn):
    """Serial link errors -> a message on stderr and a distinct exit code."""
    def run(args: argparse.Namespace) -> int:
        from hopbot import link

        codes = ((link.PortError, EXIT_PORT), (link.NoAnswer, EXIT_NO_ANSWER),
                 (link.VersionMismatch, EXIT_VERSION), (link.Refused, EXIT_REFUSED))
        try:
            return fn(args)
        except link.LinkError as exc:
            print(f"hopbot: {exc}", file=sys.stderr)
            return next((code for kind, code in codes if isinstance(exc, kind)), EXIT_DEVICE)
        except KeyboardInterrupt:
            print("hopbot: interrupted; an unfinished upload is never activated, the "
                  "board keeps its table", file=sys.stderr)
            return EXIT_INTERRUPTED
    run.__doc__ = fn.__doc__
    return run


def _connect(args: argparse.Namespace):
    """Open the port and check protocol version and table format."""
    from hopbot import link

    client = link.Client(link.SerialTransport(args.port, args.baud), timeout=args.timeout)
    return client, client.handshake()


def _table_bytes(path: str) -> bytes:
    """A .hbt file as is, or a plan JSON packed with the default options."""
    from hopbot.planfile import read_plan
    from hopbot.table import layout as L
    from hopbot.table.codec import encode
    from hopbot.table.pack import pack_plan

    data = _read_bytes(path, "table or plan")
    if data[:4] == L.MAGIC.to_bytes(4, "little"):
        _decode_file(path, data)   # refuse a broken file before the board does
        return data
    table, report = pack_plan(read_plan(path))
    print(f"packed {path}: {report.table_bytes} bytes, {report.segments} segments",
          file=sys.stderr)
    return encode(table)


def _read_bytes(path: str, what: str) -> bytes:
    from hopbot.planfile import PlanFileError

    try:
        return Path(path).read_bytes()
    except OSError as exc:
        raise PlanFileError(f"cannot read {what} {path}: {exc.strerror}") from exc


def _decode_file(path: str, data: bytes | None = None) -> Table:
    """The table in the file ``path`` (or its bytes ``data``), decoded; a TableError
    names the file."""
    from hopbot.table.codec import TableError, decode

    try:
        return decode(_read_bytes(path, "table") if data is None else data)
    except TableError as exc:
        raise TableError(f"{path}: {exc}") from exc


def _upload_progress(done: int, total: int) -> None:
    width = 30
    fill = width * done // total
    print(f"\rupload [{'#' * fill}{'.' * (width - fill)}] {done}/{total} bytes",
          end="\n" if done == total else "", file=sys.stderr, flush=True)


@_link_errors
def _cmd_upload(args: argparse.Namespace) -> int:
    """Upload a table (or plan JSON), verify it by read-back, optionally start."""
    import time

    from hopbot.planfile import PlanFileError

    data = _table_bytes(args.table)
    client, ident = _connect(args)
    if len(data) > ident.capacity:
        raise PlanFileError(f"{args.table}: the table needs {len(data)} bytes, the board "
                            f"takes {ident.capacity} over the link: pack it with a lower "
                            "--frame-rate, or build it in (hopbot pack --c-header)")
    t0 = time.perf_counter()
    client.upload(data, ident.capacity, progress=_upload_progress)
    took = time.perf_counter() - t0
    if client.read_table(len(data)) != data:
        from hopbot.link.client import LinkError
        raise LinkError("read-back differs from the uploaded table")
    st = client.status()
    print(f"table uploaded, verified and active: {len(data)} bytes in {took * 1000:.0f} ms, "
          f"id {st.table_id}, CRC {st.table_crc:#06x}; robot stopped (holding)")
    if args.start is not None:
        client.start(args.start)
        print(f"started: {_run_text(args.start)}")
    return EXIT_OK


@_link_errors
def _cmd_status(args: argparse.Namespace) -> int:
    """Print the board's state, active table and link statistics."""
    client, ident = _connect(args)
    print(f"board: protocol {ident.proto_version}, table format {ident.format_version} "
          f"(hash {ident.format_hash:#010x}), upload capacity {ident.capacity} bytes")
    print(client.status().describe())
    return EXIT_OK


@_link_errors
def _cmd_start(args: argparse.Namespace) -> int:
    """Start a run from stop, done or fault: the table's hops, or --hops N (0 = hop on)."""
    client, _ = _connect(args)
    client.start(args.hops)
    print(f"started: {_run_text(args.hops)}")
    return EXIT_OK


@_link_errors
def _cmd_stop(args: argparse.Namespace) -> int:
    """Hold the landing posture now, whatever the robot is doing."""
    client, _ = _connect(args)
    client.stop()
    print("stopped: holding the landing posture")
    return EXIT_OK


def _add_link_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--port", required=True, help="serial port, e.g. /dev/ttyUSB0")
    p.add_argument("--baud", type=_positive_int, default=250_000,
                   help="line rate the firmware was built for (default 250000)")
    p.add_argument("--timeout", type=_positive, default=0.25, metavar="S",
                   help="seconds before a request is sent again (default 0.25)")


# The exit codes of each subcommand: the README's "Exit codes" table and each --help
# epilog are written from this one table (tests/test_cli.py compares the README).
_BAD_INPUT = (EXIT_INPUT, "bad input: an argument, robot file, plan, table or output path "
                          "(the message names it)")
_INTERRUPTED = (EXIT_INTERRUPTED, "interrupted (Ctrl-C): what was found so far is printed")
_LINK = ((EXIT_PORT, "no such serial port, or it cannot be opened"),
         (EXIT_NO_ANSWER, "no answer from the board (power, cable, port, baud rate)"),
         (EXIT_VERSION, "the firmware speaks another protocol or table format: reflash it "
                        "(`make -C firmware flash PROGRAMMER=avrisp2 PORT=usb`)"))
_DEVICE = (EXIT_DEVICE, "another error reported by the board (e.g. `start` while it moves)")
_LINK_INTERRUPTED = (EXIT_INTERRUPTED, "interrupted (Ctrl-C): the board keeps its table")
EXIT_CODES: dict[str, tuple[tuple[int, str], ...]] = {
    "plan": ((EXIT_OK, "a plan that passes every check (and, with --replay, every hop "
                       "counts in MuJoCo)"),
             (EXIT_VIOLATIONS, "plan written but some limit is broken (the paper method), or "
                               "a --replay hop fails"),
             _BAD_INPUT,
             (EXIT_INFEASIBLE, "no plan within the limits: the binding limit and by how much "
                               "are named; -o still writes the best attempt"),
             (EXIT_INTERRUPTED, "interrupted (Ctrl-C) in the optimizer: nothing written")),
    "limits": ((EXIT_OK, "the highest obstacle found, the limits binding above it named"),
               _BAD_INPUT,
               (EXIT_INFEASIBLE, "no obstacle of that length within the margins (what binds "
                                 "is named)"),
               (EXIT_INTERRUPTED, "interrupted (Ctrl-C) in the optimizer: nothing written")),
    "report": ((EXIT_OK, "figures written"), _BAD_INPUT),
    "simulate": ((EXIT_OK, "every hop clears the obstacle and lands"),
                 (EXIT_VIOLATIONS, "a hop hits the obstacle or does not land"), _BAD_INPUT),
    "pack": ((EXIT_OK, "table written"), _BAD_INPUT),
    "expect": ((EXIT_OK, "pulses written"), _BAD_INPUT),
    "sil": ((EXIT_OK, "the requested hops clear and land in the loop (a hop-to-rest plan: "
                      "every hop counts by the hop-to-rest judgement)"),
            (EXIT_VIOLATIONS, "they do not"),
            (EXIT_INPUT, _BAD_INPUT[1] + ", or the firmware cannot be built"),
            (EXIT_INTERRUPTED, "interrupted (Ctrl-C) during --tune: the best compensation "
                               "so far is printed")),
    "replay": ((EXIT_OK, "the requested hops clear and land (a hop-to-rest plan: every hop "
                         "counts, through the servo model)"),
               (EXIT_VIOLATIONS, "they do not"), _BAD_INPUT),
    "robustness": ((EXIT_OK, "the share of trials that make every hop is at least --require"),
                   (EXIT_VIOLATIONS, "it is below --require (the share is printed)"),
                   (EXIT_INPUT, _BAD_INPUT[1] + ", or the firmware cannot be built"),
                   _INTERRUPTED),
    "upload": ((EXIT_OK, "table uploaded, verified and active"), _BAD_INPUT, *_LINK,
               (EXIT_REFUSED, "the board refused the table (the reason is printed)"),
               _DEVICE,
               (EXIT_INTERRUPTED, "interrupted (Ctrl-C): an unfinished upload is never "
                                  "activated, the board keeps its table")),
    "status": ((EXIT_OK, "done"), _BAD_INPUT, *_LINK, _DEVICE, _LINK_INTERRUPTED),
    "start": ((EXIT_OK, "started"), _BAD_INPUT, *_LINK, _DEVICE, _LINK_INTERRUPTED),
    "stop": ((EXIT_OK, "holding the landing posture"), _BAD_INPUT, *_LINK, _DEVICE,
             _LINK_INTERRUPTED),
}


def _epilog(command: str) -> str:
    return "exit codes:\n" + "\n".join(
        textwrap.fill(meaning, 79, initial_indent=f"  {code:3d}  ", subsequent_indent=" " * 7)
        for code, meaning in EXIT_CODES[command])


def exit_code_table() -> str:
    """The README's "Exit codes" table (markdown), one row per subcommand."""
    rows = ["| command | exit codes |", "| --- | --- |"]
    rows += [f"| `{command}` | " + "; ".join(f"{code} {meaning}" for code, meaning in codes)
             + " |" for command, codes in EXIT_CODES.items()]
    return "\n".join(rows)


def _command(sub: argparse._SubParsersAction, name: str,
             line: str) -> argparse.ArgumentParser:
    """A subcommand with its one-line description and its exit codes as the epilog."""
    return sub.add_parser(name, help=line, description=line, epilog=_epilog(name),
                          formatter_class=argparse.RawDescriptionHelpFormatter)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="hopbot", description=__doc__,
                     epilog="exit codes of each command: `hopbot COMMAND --help`, or the "
                            "README's \"Exit codes\"")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    p = _command(sub, "plan", "plan a hop over an obstacle and check it against every limit: "
                 "the hop-to-rest cycle through the servo model (default) or the paper's")
    _add_plan_args(p)
    p.add_argument("--obstacle-height", type=_positive, default=0.01, metavar="M",
                   help="obstacle height (default 0.01 m)")
    p.add_argument("-o", "--output", metavar="FILE",
                   help="write the plan JSON here (its folder is created); with exit 3 the "
                        "best attempt")
    p.set_defaults(func=cmd_plan)
    p = _command(sub, "limits", "the highest obstacle whose hop-to-rest cycle keeps every "
                 "margin, and the limits that bind above it")
    _add_common_args(p)
    _add_cycle_args(p)
    p.add_argument("-o", "--output", metavar="FILE", help="write the plan at the limit here")
    p.set_defaults(func=_cmd_limits)
    p = _command(sub, "report", "write a plan's figures as PNGs (the paper's Figs 3-13) with "
                 "index.md and report.json")
    p.add_argument("plan", help="plan JSON written by `hopbot plan -o`")
    p.add_argument("-o", "--output", required=True, metavar="DIR",
                   help="directory for the figures, index.md and report.json")
    p.set_defaults(func=_cmd_report)
    p = _command(sub, "simulate", "forward-simulate a plan under ideal servos (multibody "
                 "dynamics) and compare each hop with the plan")
    p.add_argument("plan", help="plan JSON written by `hopbot plan -o`")
    p.add_argument("--hops", type=_positive_int, default=3, metavar="N",
                   help="consecutive hops to simulate (default 3)")
    p.add_argument("--start", choices=("cycle", "launch"), default="cycle",
                   help="start at the plan's stance after impact (cycle) or from "
                        "standing with the launch phase")
    p.add_argument("-o", "--output", metavar="FILE", help="write the simulation JSON here")
    p.set_defaults(func=_cmd_simulate)
    p = _command(sub, "pack", "pack a plan into a firmware trajectory table (.hbt)")
    p.add_argument("plan", help="plan JSON written by `hopbot plan -o`")
    p.add_argument("-o", "--output", required=True, metavar="FILE", help="table file")
    p.add_argument("--c-header", metavar="FILE",
                   help="also write the table as a C header (firmware/default_table.h)")
    p.add_argument("--frame-rate", type=_positive, default=None, metavar="HZ",
                   help="servo frame rate: 50 analog, up to ~330 digital (default: the "
                        "plan robot's [servo] frame_rate)")
    p.add_argument("--hops", type=_nonnegative_int, default=5, metavar="N",
                   help="touchdowns in a run (default 5): a hop-to-rest plan's run ends "
                        "after the N-th landing in its rest posture, a steady cycle's "
                        "holds the landing posture from the N-th touchdown; 0 = never stop")
    p.add_argument("--idle", type=_nonnegative, default=1.0, metavar="S",
                   help="seconds of standing posture before the launch (default 1)")
    p.add_argument("--debounce-ms", type=_positive, default=2.0, metavar="MS",
                   help="foot switch must stay closed this long (default 2)")
    p.add_argument("--blank", type=_fraction, default=0.5, metavar="FRACTION",
                   help="part of the planned flight that ignores the switch (default 0.5)")
    p.set_defaults(func=_cmd_pack)
    p = _command(sub, "expect", "the per-frame pulses the firmware emits for a table and a "
                 "foot-switch timeline (bit-exact)")
    p.add_argument("table", help="table written by `hopbot pack`")
    p.add_argument("--contacts", required=True, metavar="TIMELINE",
                   help="foot switch timeline (docs: shared/trajectory_format/README.md)")
    p.add_argument("-o", "--output", required=True, metavar="CSV",
                   help="frame,time_s,ankle,knee,hip,phase (pulses in 0.5 us ticks)")
    p.add_argument("--frames", type=_nonnegative_int, default=None, metavar="N",
                   help="frames to model (default: until 10 frames after the run ends)")
    p.add_argument("--fault", action="store_true",
                   help="model a boot after a watchdog reset (hold posture)")
    p.set_defaults(func=_cmd_expect)
    p = _command(sub, "sil", "run the firmware (simavr) in the loop with a MuJoCo robot and "
                 "servo model")
    _add_sil_args(p)
    p.add_argument("-o", "--output", metavar="DIR", help="figures, GIF, JSON and CSV here")
    p.add_argument("--no-gif", action="store_true", help="skip the stick-figure GIF")
    p.set_defaults(func=_cmd_sil)
    p = _command(sub, "replay", "play a plan in MuJoCo, no firmware: a hop-to-rest plan "
                 "through the robot's servo model, a steady-cycle plan under ideal servos")
    p.add_argument("plan", help="plan JSON written by `hopbot plan -o`")
    p.add_argument("--hops", type=_positive_int, default=3, metavar="N",
                   help="hops after the launch (default 3)")
    p.add_argument("--ankle", choices=("position", "torque"), default="position",
                   help="torque: in contact the ankle applies the plan's ankle torque "
                        "(an experiment: no servo does this open loop)")
    p.add_argument("-o", "--output", metavar="DIR", help="JSON, CSV, figures and GIF here")
    p.add_argument("--no-gif", action="store_true", help="skip the stick-figure GIF")
    p.set_defaults(func=_cmd_replay)
    p = _command(sub, "robustness", "Monte Carlo of the closed loop: masses, inertias, servo "
                 "gain, deadband, speed, rotor inertia, friction and switch delay perturbed")
    _add_sil_args(p)
    p.add_argument("--trials", type=_positive_int, default=20, metavar="N",
                   help="perturbed closed-loop runs (default 20)")
    p.add_argument("--seed", type=_nonnegative_int, default=0,
                   help="random seed of the perturbations (default 0)")
    p.add_argument("--require", type=_fraction, default=1.0, metavar="SHARE",
                   help="exit 1 when the share of trials that make every hop is below "
                        "SHARE (default 1.0: any failed trial)")
    p.add_argument("--workers", type=_positive_int, default=None, metavar="N",
                   help="processes (default: one per CPU)")
    p.add_argument("--ends", action="store_true",
                   help="instead of random trials: the nominal robot, then each parameter "
                        "at each end of its range, the others nominal (17 runs; --trials "
                        "and --seed unused): which uncertainty breaks the plan")
    p.add_argument("--spread", type=_fraction, default=1.0, metavar="FRACTION",
                   help="the spread narrowed to this share of its width about the "
                        "nominal robot (default 1: issue 13's ranges): what measuring "
                        "the built robot to that share buys")
    p.add_argument("-o", "--output", metavar="DIR", help="robustness.json and .png here")
    p.set_defaults(func=_cmd_robustness)
    p = _command(sub, "upload", "send a table (or a plan JSON, packed) to the board, verify "
                 "it and make it active")
    p.add_argument("table", help="table from `hopbot pack` (.hbt), or a plan JSON")
    _add_link_args(p)
    p.add_argument("--start", type=_run_hops, default=None, metavar="N",
                   help="then start a run of N hops as `hopbot start --hops N` does "
                        "(0 = hop on until stopped)")
    p.set_defaults(func=_cmd_upload)
    p = _command(sub, "status", "print the board's state, active table and link statistics")
    _add_link_args(p)
    p.set_defaults(func=_cmd_status)
    p = _command(sub, "start", "start a run of hops (from stop, done or fault)")
    _add_link_args(p)
    p.add_argument("--hops", type=_run_hops, default=None, metavar="N",
                   help="touchdowns in the run (default: the table's `hops`). A hop-to-rest "
                        "table's run ends after the N-th landing, its landing and settling "
                        "played, holding the rest posture; a steady cycle's holds the "
                        "landing posture from the N-th touchdown. 0 = hop on until "
                        "`hopbot stop`")
    p.set_defaults(func=_cmd_start)
    p = _command(sub, "stop", "hold the landing posture now, whatever the robot is doing")
    _add_link_args(p)
    p.set_defaults(func=_cmd_stop)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except ValueError as exc:
        # The errors of bad input are all ValueErrors that name it: RobotConfigError,
        # PlanFileError, PackError, TableError, TimelineError, SilError and the
        # validators'. Caught by their base so that the link commands need not import
        # the modules (numpy) that define them.
        print(f"hopbot: error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except OSError as exc:
        # An output that cannot be written (its folder is a file, no permission, disk full).
        print(f"hopbot: error: cannot write {exc.filename or 'the output'}: "
              f"{exc.strerror or exc}: choose another output path", file=sys.stderr)
        return EXIT_INPUT


if __name__ == "__main__":
    sys.exit(main())
