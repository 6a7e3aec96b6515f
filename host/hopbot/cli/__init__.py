"""The hopbot command line: plan a hop over an obstacle."""

# Every hopbot module outside hopbot.cli (and numpy, scipy, matplotlib, MuJoCo, CasADi)
# is imported inside the command that needs it; the top level of each hopbot.cli module
# imports only the standard library and other hopbot.cli modules. The link commands
# (status, start, stop, upload) then run without scipy, matplotlib, MuJoCo or CasADi, and
# status, start and stop without numpy too (docs/benchmarks.md; tests/test_cli.py checks it).
from __future__ import annotations

import argparse
import sys

from hopbot.cli.args import (
    Parser,
    add_common_args,
    add_cycle_args,
    add_firmware_args,
    add_link_args,
    add_plan_args,
    add_sil_args,
    fraction,
    nonnegative,
    nonnegative_int,
    positive,
    positive_int,
    run_hops,
)
from hopbot.cli.board import cmd_start, cmd_status, cmd_stop, cmd_upload
from hopbot.cli.exits import (
    EXIT_CODES,
    EXIT_DEVICE,
    EXIT_INFEASIBLE,
    EXIT_INPUT,
    EXIT_INTERRUPTED,
    EXIT_NO_ANSWER,
    EXIT_OK,
    EXIT_PORT,
    EXIT_REFUSED,
    EXIT_VERSION,
    EXIT_VIOLATIONS,
    epilog,
    exit_code_table,
)
from hopbot.cli.loop import cmd_replay, cmd_robustness, cmd_sil
from hopbot.cli.plan import cmd_limits, cmd_plan, cmd_report, cmd_simulate
from hopbot.cli.table import cmd_expect, cmd_pack

__all__ = ["EXIT_CODES", "EXIT_DEVICE", "EXIT_INFEASIBLE", "EXIT_INPUT", "EXIT_INTERRUPTED",
           "EXIT_NO_ANSWER", "EXIT_OK", "EXIT_PORT", "EXIT_REFUSED", "EXIT_VERSION",
           "EXIT_VIOLATIONS", "build_parser", "exit_code_table", "main"]


def _command(sub: argparse._SubParsersAction, name: str,
             line: str) -> argparse.ArgumentParser:
    """A subcommand with its one-line description and its exit codes as the epilog."""
    return sub.add_parser(name, help=line, description=line, epilog=epilog(name),
                          formatter_class=argparse.RawDescriptionHelpFormatter)


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="hopbot", description=__doc__,
                    epilog="exit codes of each command: `hopbot COMMAND --help`, or the "
                           "README's \"Exit codes\"")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    p = _command(sub, "plan", "plan a hop over an obstacle and check it against every limit: "
                 "the hop-to-rest cycle through the servo model (default) or the paper's")
    add_plan_args(p)
    p.add_argument("--obstacle-height", type=positive, default=0.01, metavar="M",
                   help="obstacle height (default 0.01 m)")
    p.add_argument("-o", "--output", metavar="FILE",
                   help="write the plan JSON here (its folder is created); with exit 3 the "
                        "best attempt")
    p.set_defaults(func=cmd_plan)
    p = _command(sub, "limits", "the highest obstacle whose hop-to-rest cycle keeps every "
                 "margin, and the limits that bind above it")
    add_common_args(p)
    g = add_cycle_args(p)
    g.add_argument("--rest", type=positive, default=None, metavar="S",
                   help="time the stand is held between landing and the next push-off "
                        "(default 2 s)")
    g = p.add_argument_group("the loop's limit (sim/loop_limit.py)")
    g.add_argument("--loop", type=positive_int, default=None, metavar="N",
                   help="instead of the optimizer's limit: climb obstacle heights from "
                        "10 mm, each planned for the least drive and played by the "
                        "firmware in the loop for N hops; the highest of the unbroken "
                        "climb")
    g.add_argument("--rise", type=positive, default=None, metavar="M",
                   help="with --loop: the ladder's step (default 0.005 m)")
    g.add_argument("--top", type=positive, default=None, metavar="M",
                   help="with --loop: the highest rung tried (default 0.04 m)")
    add_firmware_args(g)
    p.add_argument("-o", "--output", metavar="FILE",
                   help="write the plan at the limit here (with --loop: the highest "
                        "rung's that passes)")
    p.set_defaults(func=cmd_limits)
    p = _command(sub, "report", "write a plan's figures as PNGs (the paper's Figs 3-13) with "
                 "index.md and report.json")
    p.add_argument("plan", help="plan JSON written by `hopbot plan -o`")
    p.add_argument("-o", "--output", required=True, metavar="DIR",
                   help="directory for the figures, index.md and report.json")
    p.set_defaults(func=cmd_report)
    p = _command(sub, "simulate", "forward-simulate a plan under ideal servos (multibody "
                 "dynamics) and compare each hop with the plan")
    p.add_argument("plan", help="plan JSON written by `hopbot plan -o`")
    p.add_argument("--hops", type=positive_int, default=3, metavar="N",
                   help="consecutive hops to simulate (default 3)")
    p.add_argument("--start", choices=("cycle", "launch"), default="cycle",
                   help="start at the plan's stance after impact (cycle) or from "
                        "standing with the launch phase")
    p.add_argument("-o", "--output", metavar="FILE", help="write the simulation JSON here")
    p.set_defaults(func=cmd_simulate)
    p = _command(sub, "pack", "pack a plan into a firmware trajectory table (.hbt)")
    p.add_argument("plan", help="plan JSON written by `hopbot plan -o`")
    p.add_argument("-o", "--output", required=True, metavar="FILE", help="table file")
    p.add_argument("--c-header", metavar="FILE",
                   help="also write the table as a C header (firmware/default_table.h)")
    p.add_argument("--frame-rate", type=positive, default=None, metavar="HZ",
                   help="servo frame rate: 50 analog, up to ~330 digital (default: the "
                        "plan robot's [servo] frame_rate)")
    p.add_argument("--hops", type=nonnegative_int, default=5, metavar="N",
                   help="touchdowns in a run (default 5): a hop-to-rest plan's run ends "
                        "after the N-th landing in its rest posture, a steady cycle's "
                        "holds the landing posture from the N-th touchdown; 0 = never stop")
    p.add_argument("--idle", type=nonnegative, default=1.0, metavar="S",
                   help="seconds of standing posture before the launch (default 1)")
    p.add_argument("--debounce-ms", type=positive, default=2.0, metavar="MS",
                   help="foot switch must stay closed this long (default 2)")
    p.add_argument("--blank", type=fraction, default=0.5, metavar="FRACTION",
                   help="part of the planned flight that ignores the switch (default 0.5)")
    p.set_defaults(func=cmd_pack)
    p = _command(sub, "expect", "the per-frame pulses the firmware emits for a table and a "
                 "foot-switch timeline (bit-exact)")
    p.add_argument("table", help="table written by `hopbot pack`")
    p.add_argument("--contacts", required=True, metavar="TIMELINE",
                   help="foot switch timeline (docs: shared/trajectory_format/README.md)")
    p.add_argument("-o", "--output", required=True, metavar="CSV",
                   help="frame,time_s,ankle,knee,hip,phase (pulses in 0.5 us ticks)")
    p.add_argument("--frames", type=nonnegative_int, default=None, metavar="N",
                   help="frames to model (default: until 10 frames after the run ends)")
    p.add_argument("--fault", action="store_true",
                   help="model a boot after a watchdog reset (hold posture)")
    p.set_defaults(func=cmd_expect)
    p = _command(sub, "sil", "run the firmware (simavr) in the loop with a MuJoCo robot and "
                 "servo model")
    add_sil_args(p)
    p.add_argument("-o", "--output", metavar="DIR", help="figures, GIF, JSON and CSV here")
    p.add_argument("--no-gif", action="store_true", help="skip the stick-figure GIF")
    p.set_defaults(func=cmd_sil)
    p = _command(sub, "replay", "play a plan in MuJoCo, no firmware: a hop-to-rest plan "
                 "through the robot's servo model, a steady-cycle plan under ideal servos")
    p.add_argument("plan", help="plan JSON written by `hopbot plan -o`")
    p.add_argument("--hops", type=positive_int, default=3, metavar="N",
                   help="hops after the launch (default 3)")
    p.add_argument("--ankle", choices=("position", "torque"), default="position",
                   help="torque: in contact the ankle applies the plan's ankle torque "
                        "(an experiment: no servo does this open loop)")
    p.add_argument("-o", "--output", metavar="DIR", help="JSON, CSV, figures and GIF here")
    p.add_argument("--no-gif", action="store_true", help="skip the stick-figure GIF")
    p.set_defaults(func=cmd_replay)
    p = _command(sub, "robustness", "Monte Carlo of the closed loop: masses, inertias, servo "
                 "gain, deadband, speed, rotor inertia, friction and switch delay perturbed")
    add_sil_args(p)
    p.add_argument("--trials", type=positive_int, default=20, metavar="N",
                   help="perturbed closed-loop runs (default 20)")
    p.add_argument("--seed", type=nonnegative_int, default=0,
                   help="random seed of the perturbations (default 0)")
    p.add_argument("--require", type=fraction, default=1.0, metavar="SHARE",
                   help="exit 1 when the share of trials that make every hop is below "
                        "SHARE (default 1.0: any failed trial)")
    p.add_argument("--workers", type=positive_int, default=None, metavar="N",
                   help="processes (default: one per CPU)")
    p.add_argument("--ends", action="store_true",
                   help="instead of random trials: the nominal robot, then each parameter "
                        "at each end of its range, the others nominal (17 runs; --trials "
                        "and --seed unused): which uncertainty breaks the plan")
    p.add_argument("--scan", default=None, metavar="NAME",
                   help="instead of random trials: this one parameter (lower-leg-mass, "
                        "body-inertia, servo-gain, ...) stepped across its range, the "
                        "others nominal, each run's touchdown tilt, clearance and landing "
                        "printed: where along it the plan stops hopping, and on which side")
    p.add_argument("--points", type=positive_int, default=9, metavar="N",
                   help="with --scan: runs across the range, its ends included (default 9)")
    p.add_argument("--spread", type=fraction, default=1.0, metavar="FRACTION",
                   help="the spread narrowed to this share of its width about the "
                        "nominal robot (default 1: issue 13's ranges): what measuring "
                        "the built robot to that share buys")
    p.add_argument("--measured", default=None, metavar="NAMES",
                   help="narrow only these to --spread, the rest whole, on the same "
                        "draws: comma-separated parameters (lower-leg-mass, body-inertia, "
                        "servo-gain, ...) or groups (masses, inertias, servo); e.g. "
                        "`--spread 0.25 --measured masses,inertias` for weighed and "
                        "swing-tested segments")
    p.add_argument("-o", "--output", metavar="DIR", help="robustness.json and .png here")
    p.set_defaults(func=cmd_robustness)
    p = _command(sub, "upload", "send a table (or a plan JSON, packed) to the board, verify "
                 "it and make it active")
    p.add_argument("table", help="table from `hopbot pack` (.hbt), or a plan JSON")
    add_link_args(p)
    p.add_argument("--start", type=run_hops, default=None, metavar="N",
                   help="then start a run of N hops as `hopbot start --hops N` does "
                        "(0 = hop on until stopped)")
    p.set_defaults(func=cmd_upload)
    p = _command(sub, "status", "print the board's state, active table and link statistics")
    add_link_args(p)
    p.set_defaults(func=cmd_status)
    p = _command(sub, "start", "start a run of hops (from stop, done or fault)")
    add_link_args(p)
    p.add_argument("--hops", type=run_hops, default=None, metavar="N",
                   help="touchdowns in the run (default: the table's `hops`). A hop-to-rest "
                        "table's run ends after the N-th landing, its landing and settling "
                        "played, holding the rest posture; a steady cycle's holds the "
                        "landing posture from the N-th touchdown. 0 = hop on until "
                        "`hopbot stop`")
    p.set_defaults(func=cmd_start)
    p = _command(sub, "stop", "hold the landing posture now, whatever the robot is doing")
    add_link_args(p)
    p.set_defaults(func=cmd_stop)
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
