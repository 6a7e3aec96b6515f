"""The command line's arguments: their checks, their groups, and the options they make."""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, NoReturn

from hopbot.cli.exits import EXIT_INPUT

if TYPE_CHECKING:
    from hopbot.model.robot import Robot
    from hopbot.planner.planner import PlanOptions


class Parser(argparse.ArgumentParser):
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


def positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}")
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be positive, got {text}")
    return value


def nonnegative(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}")
    if not value >= 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text}")
    return value


def fraction(text: str) -> float:
    value = nonnegative(text)
    if value > 1:
        raise argparse.ArgumentTypeError(f"must be between 0 and 1, got {text}")
    return value


def _whole(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}")


def nonnegative_int(text: str) -> int:
    value = _whole(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text}")
    return value


def positive_int(text: str) -> int:
    value = _whole(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {text}")
    return value


def run_hops(text: str) -> int:
    """The hops of a run started over the link: 0..65534 (65535 on the wire asks for
    the table's own)."""
    from hopbot.link.protocol import HOPS_TABLE
    value = nonnegative_int(text)
    if value >= HOPS_TABLE:
        raise argparse.ArgumentTypeError(f"must be 0..{HOPS_TABLE - 1}, got {text}")
    return value


def output_file(path: str) -> Path:
    """An output file's path with its folder created (as `report` creates its own)."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    return out


def output_dir(path: str) -> Path:
    """An output folder, created with its parents."""
    out = Path(path)
    out.mkdir(parents=True, exist_ok=True)
    return out


# The options of one method only: given with the other, they are an error (not ignored).
PAPER_ONLY = {"takeoff": "--takeoff", "touchdown": "--touchdown",
              "end_effector": "--end-effector", "weight": "--weight",
              "obstacle_distance": "--obstacle-distance", "servo_limit": "--servo-limit"}
HOPREST_ONLY = {"frame_rate": "--frame-rate", "servo_scale": "--servo-scale",
                "gain": "--gain", "derivative_gain": "--derivative-gain",
                "rotor_inertia": "--rotor-inertia", "drive": "--drive",
                "cop_margin": "--cop-margin", "capture_margin": "--capture-margin",
                "stand_margin": "--stand-margin", "friction_use": "--friction-use",
                "normal_force": "--normal-force", "rest": "--rest",
                "objective": "--objective",
                "solution_out": "--solution-out", "warm_start": "--warm-start",
                "replay": "--replay"}


def add_common_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--robot", metavar="FILE", help="robot TOML (default: the paper's robot)")
    p.add_argument("--obstacle-length", type=positive, default=0.01, metavar="M",
                   help="obstacle length along the hop (default 0.01 m)")
    p.add_argument("--clearance", type=nonnegative, default=None, metavar="M",
                   help="least distance of the robot to the obstacle (default 0.005 m)")


def add_cycle_args(p: argparse.ArgumentParser) -> argparse._ArgumentGroup:
    """The hop-to-rest cycle's servo and margins (planner/hoprest_plan.CycleOptions);
    returns their group, for the options only `plan` has."""
    g = p.add_argument_group("hop-to-rest cycle (the default method)")
    g.add_argument("--frame-rate", type=positive, default=None, metavar="HZ",
                   help="servo pulse rate: 50 analog, up to ~330 digital (default: the "
                        "robot's [servo] frame_rate)")
    g.add_argument("--servo-scale", type=positive, default=None, metavar="X",
                   help="stall torque, speed and gain times X (default 1: the robot's servo)")
    g.add_argument("--gain", type=positive, default=None, metavar="NM_PER_RAD",
                   help="servo position gain before saturation, times --servo-scale "
                        "(default: the robot's [servo] kp)")
    g.add_argument("--derivative-gain", type=nonnegative, default=None,
                   metavar="NM_S_PER_RAD",
                   help="a digital servo's derivative gain on the horn's speed, inside the "
                        "drive's clip, times --servo-scale (default: the robot's [servo] "
                        "derivative_gain, 0 for the S777; docs/closed-loop.md, \"A servo "
                        "with damping\")")
    g.add_argument("--rotor-inertia", type=positive, default=None, metavar="KG_M2",
                   help="reflected rotor inertia per servo (default: the robot's [servo] "
                        "rotor_inertia)")
    g.add_argument("--drive", type=positive, default=None, metavar="FRACTION",
                   help="largest servo drive allowed, a fraction of the DC line "
                        "(default 0.85)")
    g.add_argument("--cop-margin", type=nonnegative, default=None, metavar="M",
                   help="centre of pressure kept this far inside each end of the sole "
                        "(default 0.008 m)")
    g.add_argument("--capture-margin", type=nonnegative, default=None, metavar="M",
                   help="the COG and its capture point kept this far inside each end "
                        "of the sole from the touchdown on (default: no such limit)")
    g.add_argument("--stand-margin", type=nonnegative, default=None, metavar="M",
                   help="the rest posture's COG kept this far inside each end of the "
                        "sole (default 0.010 m)")
    g.add_argument("--friction-use", type=positive, default=None, metavar="FRACTION",
                   help="largest share of the friction coefficient used (default 0.8)")
    g.add_argument("--normal-force", type=nonnegative, default=None, metavar="FRACTION",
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
    g.add_argument("--warm-start", metavar="FILE",
                   help="start from this solution (written by --solution-out) instead of "
                        "the stored seeds: a neighbouring problem (another robot file, "
                        "servo or margins) of the same frame rate")
    g.add_argument("--solution-out", metavar="FILE",
                   help="also write the optimizer's solution (nodes, multipliers): a seed")
    return g


def add_plan_args(p: argparse.ArgumentParser) -> None:
    add_common_args(p)
    p.add_argument("--method", choices=("hoprest", "paper"), default="hoprest",
                   help="hoprest: the hop-to-rest cycle through the servo model, CasADi + "
                        "IPOPT (default); paper: the paper's steady cycle as published")
    g = add_cycle_args(p)
    g.add_argument("--objective", choices=("use", "margin", "tilt"), default=None,
                   help="use: least peak servo drive (default); margin: then the most "
                        "extra distance on the CoP, clearance and rest-COG margins "
                        "within the drive cap; tilt: then the least touchdown tilt "
                        "spread the masses' and inertias' spread causes, within the cap "
                        "(`hopbot limits`: the highest obstacle)")
    g.add_argument("--rest", type=positive, default=None, metavar="S",
                   help="time the stand is held between landing and the next push-off "
                        "(default 2 s: the landed robot sways on its servos for about 1 s)")
    g.add_argument("--replay", type=positive_int, default=None, metavar="N",
                   help="then play N hops of the plan in MuJoCo through the servo model")
    g = p.add_argument_group("the paper's steady cycle (--method paper)")
    g.add_argument("--obstacle-distance", type=positive, default=None, metavar="M",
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


def add_sil_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("plan", help="plan JSON written by `hopbot plan -o`")
    p.add_argument("--hops", type=positive_int, default=3, metavar="N",
                   help="hops after the launch, the table's hop count: the firmware ends "
                        "the run (a hop-to-rest plan: after the N-th landing, in its rest "
                        "posture; each hop judged with its rest); default 3")
    p.add_argument("--compensate", action="store_true",
                   help="add the servo lead and torque feedforward (servocomp.py)")
    p.add_argument("--lead-ms", type=nonnegative, default=0.0, metavar="MS",
                   help="with --compensate: command lead in ms (default 0)")
    p.add_argument("--tune", type=nonnegative_int, default=0, metavar="EVALS",
                   help="tune the launch/flight compensation in the loop first "
                        "(Nelder-Mead, EVALS loop runs; ~0.4 s each)")
    add_firmware_args(p)


def add_firmware_args(p: argparse.ArgumentParser) -> None:
    """Where the firmware for the loop (sim/sil.py) is built from and into."""
    p.add_argument("--firmware", default=None, metavar="DIR",
                   help="firmware source directory (default: $HOPBOT_FIRMWARE, else "
                        "./firmware when run from the checkout)")
    p.add_argument("--build-dir", default=None, metavar="DIR",
                   help="firmware build directory (default: DIR/build)")


def add_link_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--port", required=True, help="serial port, e.g. /dev/ttyUSB0")
    p.add_argument("--baud", type=positive_int, default=250_000,
                   help="line rate the firmware was built for (default 250000)")
    p.add_argument("--timeout", type=positive, default=0.25, metavar="S",
                   help="seconds before a request is sent again (default 0.25)")


def reject(args: argparse.Namespace, options: dict[str, str], method: str) -> None:
    given = [flag for key, flag in options.items() if getattr(args, key, None) not in
             (None, False)]
    if given:
        other = "paper" if method == "hoprest" else "hoprest"
        raise ValueError(f"{', '.join(given)}: not an option of the {method} method; drop "
                         f"it or choose --method {other} (`hopbot plan --help`)")


def robot_of(args: argparse.Namespace) -> Robot:
    """The robot of --robot, with the servo limit of --servo-limit when given."""
    from hopbot.model.robot import load_robot

    robot = load_robot(args.robot)
    if getattr(args, "servo_limit", None) is None:
        return robot
    return replace(robot, servo=replace(robot.servo, limit=args.servo_limit))


def paper_options(args: argparse.Namespace) -> PlanOptions:
    from hopbot.planner.planner import PAPER_TOUCHDOWN, PlanOptions
    from hopbot.planner.posture import Interpretation

    return PlanOptions(method="paper", touchdown=args.touchdown or PAPER_TOUCHDOWN,
                       takeoff=args.takeoff,
                       margin=0.005 if args.clearance is None else args.clearance,
                       obstacle_distance=args.obstacle_distance,
                       interpretation=Interpretation(args.end_effector or "cog",
                                                     args.weight or "inertia"))


def cycle_options(args: argparse.Namespace, objective: str = "use"):
    """CycleOptions of the command line, the defaults where a flag is not given."""
    from hopbot.planner import hoprest as hr
    from hopbot.planner.hoprest_plan import REST, CycleOptions

    if args.cold and args.warm_start:
        raise ValueError("--cold and --warm-start: a cold solve starts from scratch, a "
                         "warm one from the file; give one of them")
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
                        derivative_gain=args.derivative_gain,
                        rest=pick(getattr(args, "rest", None), REST), saturate=args.saturate,
                        objective=objective, cold=args.cold, warm_start=args.warm_start,
                        robust=("weak", "strong") if args.robust else ())
