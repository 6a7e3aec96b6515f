"""The hopbot command line: plan a hop over an obstacle."""

from __future__ import annotations

import argparse
import sys

import numpy as np

from .model import JOINTS, RobotConfigError, load_robot
from . import simulate
from .planfile import PlanFileError, read_plan, write_plan
from .planner import PAPER_TOUCHDOWN, Plan, PlanError, PlanOptions, plan_hop
from .posture import Interpretation

EXIT_OK = 0
EXIT_VIOLATIONS = 1      # a plan was written but some limit is broken
EXIT_INPUT = 2           # bad arguments or robot file
EXIT_INFEASIBLE = 3      # no plan exists within the limits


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


def _add_plan_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--robot", help="robot TOML (default: the paper's robot)")
    p.add_argument("--obstacle-length", type=_positive, default=0.01, metavar="M")
    p.add_argument("--obstacle-distance", type=_positive, default=None, metavar="M",
                   help="near edge of the obstacle from the take-off foot (default: "
                        "centred between take-off toe and landing heel)")
    p.add_argument("--touchdown", type=_triple, default=PAPER_TOUCHDOWN, metavar="T1,T2,T3",
                   help="touchdown posture, absolute angles in rad (default 1.35,2.15,1.40)")
    p.add_argument("--method", choices=("optimal", "paper"), default="optimal")
    p.add_argument("--margin", type=float, default=0.005, metavar="M",
                   help="clearance margin over the obstacle (default 0.005 m)")
    p.add_argument("--end-effector", choices=("cog", "hip"), default="cog",
                   help="inertia matching end effector (eq 5)")
    p.add_argument("--weight", choices=("inertia", "identity"), default="inertia",
                   help="pseudo-inverse weight W of eq 5")


def _options(args: argparse.Namespace) -> PlanOptions:
    return PlanOptions(method=args.method, touchdown=args.touchdown, margin=args.margin,
                       obstacle_distance=args.obstacle_distance,
                       interpretation=Interpretation(args.end_effector, args.weight))


def summary(plan: Plan) -> str:
    """A short human summary of a plan."""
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
    for j, name in enumerate(JOINTS):
        tau = max(np.abs(ph.torque[:, j]).max() for ph in (st, fl, plan.launch))
        spd = max(np.abs(ph.servo_dot[:, j]).max() for ph in (st, fl, plan.launch))
        lines.append(f"  {name:5s}: peak torque {tau:5.2f} / {r.stall_torque:.2f} N m, "
                     f"peak speed {spd:5.2f} / {r.max_speed:.2f} rad/s")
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


def cmd_plan(args: argparse.Namespace) -> int:
    robot = load_robot(args.robot)
    try:
        plan = plan_hop(robot, args.obstacle_height, args.obstacle_length, _options(args))
    except PlanError as exc:
        if exc.plan is not None and args.output:
            # Keep the best attempt for inspection; the exit code still says "no plan".
            write_plan(exc.plan, args.output)
            print(f"best infeasible attempt written to {args.output}", file=sys.stderr)
        raise
    print(summary(plan))
    if args.output:
        write_plan(plan, args.output)
        print(f"plan written to {args.output}")
    return EXIT_VIOLATIONS if plan.failed else EXIT_OK


def _cmd_report(args: argparse.Namespace) -> int:
    """Write the paper's figures of a plan JSON into a directory (report.py)."""
    # Imported here so that `hopbot plan` does not pay for loading matplotlib.
    from .planfile import read_plan
    from .report import write_report

    data = read_plan(args.plan)
    try:
        entries = write_report(data, args.output)
    except KeyError as exc:
        raise PlanFileError(f"{args.plan} is not a complete hopbot plan: no {exc}") from exc
    except OSError as exc:
        raise PlanFileError(f"cannot write the report to {args.output}: {exc}") from exc
    print(f"{len(entries)} figures and index.md written to {args.output}")
    return EXIT_OK


def _cmd_simulate(args: argparse.Namespace) -> int:
    """Forward-simulate a plan JSON; exit 0 only if every hop clears and lands."""
    result = simulate.simulate_plan(read_plan(args.plan), hops=args.hops, start=args.start)
    print(simulate.summary(result))
    if args.output:
        simulate.write_result(result, args.output)
        print(f"simulation written to {args.output}")
    return EXIT_OK if result.ok else EXIT_VIOLATIONS


def _cmd_pack(args: argparse.Namespace) -> int:
    """Pack a plan JSON into a firmware trajectory table (pack.py)."""
    from .pack import PackOptions, c_header, pack_plan
    from .table import encode

    options = PackOptions(frame_rate=args.frame_rate, idle=args.idle, hops=args.hops,
                          debounce=args.debounce_ms / 1000.0, blank=args.blank)
    table, report = pack_plan(read_plan(args.plan), options)
    data = encode(table)
    try:
        with open(args.output, "wb") as f:
            f.write(data)
        if args.c_header:
            with open(args.c_header, "w") as f:
                f.write(c_header(data, f"hopbot pack {args.plan}", report))
    except OSError as exc:
        raise PlanFileError(f"cannot write {exc.filename}: {exc.strerror}") from exc
    print(report.describe())
    print(f"table written to {args.output}"
          + (f", C header to {args.c_header}" if args.c_header else ""))
    return EXIT_OK


def _cmd_expect(args: argparse.Namespace) -> int:
    """Pulses the firmware emits for a table and a contact timeline (firmware_model.py)."""
    from . import firmware_model as fm
    from .table import decode

    try:
        with open(args.table, "rb") as f:
            table = decode(f.read())
    except OSError as exc:
        raise PlanFileError(f"cannot read table {args.table}: {exc.strerror}") from exc
    timeline = fm.read_timeline(args.contacts)
    for hazard in fm.hazards(table, timeline):
        print(f"hopbot: warning: {hazard}: the firmware may differ by a frame there",
              file=sys.stderr)
    run = fm.simulate(table, timeline, frames=args.frames, fault=args.fault)
    try:
        with open(args.output, "w") as f:
            f.write(fm.to_csv(table, run))
    except OSError as exc:
        raise PlanFileError(f"cannot write {args.output}: {exc.strerror}") from exc
    print(f"{len(run.pulses)} frames, {len(run.touchdowns)} touchdowns"
          + (f", done at frame {run.done_frame}" if run.done_frame is not None else "")
          + f"; written to {args.output}")
    return EXIT_OK


def _nonnegative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}")
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text}")
    return value


def _cmd_limits(args: argparse.Namespace) -> int:
    """Search the highest obstacle the robot clears within its limits (limits.py)."""
    from .limits import highest_obstacle

    robot = load_robot(args.robot)
    opts = PlanOptions(method="optimal", touchdown=args.touchdown, margin=args.margin)
    found = highest_obstacle(robot, args.obstacle_length, opts, start=args.start,
                             tolerance=args.tolerance)
    for a in found.attempts:
        print(f"  {a.height * 1000:6.1f} mm: {'plan' if a.feasible else 'no plan'}"
              f"{'' if not a.feasible else ' (' + a.detail + ')'}")
    if found.height is None:
        print(f"no obstacle of length {args.obstacle_length * 1000:.1f} mm is feasible "
              f"from {args.start * 1000:.1f} mm down: {found.binding}")
        return EXIT_INFEASIBLE
    print(f"highest obstacle: {found.height * 1000:.1f} mm high x "
          f"{args.obstacle_length * 1000:.1f} mm long (no plan found at "
          f"{(found.upper or 0) * 1000:.1f} mm)")
    print(f"binding limit above it: {found.binding}")
    if args.output and found.plan is not None:
        write_plan(found.plan, args.output)
        print(f"plan at the limit written to {args.output}")
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="hopbot", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("plan", help="plan a hop over an obstacle")
    _add_plan_args(p)
    p.add_argument("--obstacle-height", type=_positive, default=0.01, metavar="M")
    p.add_argument("-o", "--output", help="write the plan JSON here")
    p.set_defaults(func=cmd_plan)
    p = sub.add_parser("limits", help="the highest obstacle the robot can clear")
    p.add_argument("--robot", help="robot TOML (default: the paper's robot)")
    p.add_argument("--obstacle-length", type=_positive, default=0.01, metavar="M")
    p.add_argument("--touchdown", type=_triple, default=PAPER_TOUCHDOWN, metavar="T1,T2,T3")
    p.add_argument("--margin", type=float, default=0.005, metavar="M")
    p.add_argument("--start", type=_positive, default=0.01, metavar="M",
                   help="first height tried (default 0.01 m); it doubles, then bisects")
    p.add_argument("--tolerance", type=_positive, default=0.002, metavar="M",
                   help="stop when the bracket is this narrow (default 0.002 m)")
    p.add_argument("-o", "--output", help="write the plan at the limit here")
    p.set_defaults(func=_cmd_limits)
    p = sub.add_parser("report", help="PNG figures of a plan (the paper's Figs 3-13)")
    p.add_argument("plan", help="plan JSON written by `hopbot plan -o`")
    p.add_argument("-o", "--output", required=True, metavar="DIR",
                   help="directory for the figures, index.md and report.json")
    p.set_defaults(func=_cmd_report)
    p = sub.add_parser("simulate", help="forward-simulate a plan under ideal servos")
    p.add_argument("plan", help="plan JSON written by `hopbot plan -o`")
    p.add_argument("--hops", type=int, default=3, metavar="N",
                   help="consecutive hops to simulate (default 3)")
    p.add_argument("--start", choices=("cycle", "launch"), default="cycle",
                   help="start at the plan's stance after impact (cycle) or from "
                        "standing with the launch phase")
    p.add_argument("-o", "--output", help="write the simulation JSON here")
    p.set_defaults(func=_cmd_simulate)
    p = sub.add_parser("pack", help="pack a plan into a firmware trajectory table (.hbt)")
    p.add_argument("plan", help="plan JSON written by `hopbot plan -o`")
    p.add_argument("-o", "--output", required=True, metavar="FILE", help="table file")
    p.add_argument("--c-header", metavar="FILE",
                   help="also write the table as a C header (firmware/default_table.h)")
    p.add_argument("--frame-rate", type=_positive, default=50.0, metavar="HZ",
                   help="servo frame rate: 50 analog, up to ~330 digital (default 50)")
    p.add_argument("--hops", type=_nonnegative_int, default=5, metavar="N",
                   help="touchdowns before holding the landing posture, 0 = never "
                        "stop (default 5)")
    p.add_argument("--idle", type=float, default=1.0, metavar="S",
                   help="seconds of standing posture before the launch (default 1)")
    p.add_argument("--debounce-ms", type=_positive, default=2.0, metavar="MS",
                   help="foot switch must stay closed this long (default 2)")
    p.add_argument("--blank", type=float, default=0.5, metavar="FRACTION",
                   help="part of the planned flight that ignores the switch (default 0.5)")
    p.set_defaults(func=_cmd_pack)
    p = sub.add_parser("expect", help="per-frame pulses the firmware emits for a table")
    p.add_argument("table", help="table written by `hopbot pack`")
    p.add_argument("--contacts", required=True, metavar="TIMELINE",
                   help="foot switch timeline (docs: shared/trajectory_format/README.md)")
    p.add_argument("-o", "--output", required=True, metavar="CSV",
                   help="frame,time_s,ankle,knee,hip,phase (pulses in 0.5 us ticks)")
    p.add_argument("--frames", type=_nonnegative_int, default=None, metavar="N",
                   help="frames to model (default: until 10 frames after the last hop)")
    p.add_argument("--fault", action="store_true",
                   help="model a boot after a watchdog reset (hold posture)")
    p.set_defaults(func=_cmd_expect)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (RobotConfigError, PlanFileError, ValueError) as exc:
        if isinstance(exc, PlanError):
            print(f"hopbot: infeasible: {exc}", file=sys.stderr)
            return EXIT_INFEASIBLE
        print(f"hopbot: error: {exc}", file=sys.stderr)
        return EXIT_INPUT


if __name__ == "__main__":
    sys.exit(main())
