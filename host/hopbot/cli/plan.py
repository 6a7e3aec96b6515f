"""Planning: `plan` and `limits`, then `report` and `simulate` of a written plan."""

from __future__ import annotations

import argparse
import sys
from typing import TYPE_CHECKING

from hopbot.cli.args import (
    HOPREST_ONLY,
    PAPER_ONLY,
    cycle_options,
    output_file,
    paper_options,
    reject,
    robot_of,
)
from hopbot.cli.exits import EXIT_INFEASIBLE, EXIT_INTERRUPTED, EXIT_OK, EXIT_VIOLATIONS
from hopbot.cli.loop import print_servo_replay

if TYPE_CHECKING:
    from hopbot.planner.planner import Plan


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
        from hopbot.planner.hoprest_plan import flight_tilt
        from hopbot.planner.tilt import TERMS
        spread, terms = flight_tilt(plan)
        big = max(range(len(terms)), key=lambda k: abs(terms[k]))
        lines.append(f"touchdown tilt spread {spread * 1e3:.1f} mrad (1 sd over the masses' and "
                     f"inertias' spread; most from the {TERMS[big]}, "
                     f"{terms[big] * 1e3:+.1f} mrad)")
        failed = [c for c in plan.checks if not c.ok]
        lines.append(f"predicted motion: {len(plan.checks) - len(failed)} of "
                     f"{len(plan.checks)} checks pass"
                     + "".join(f"\n  failed {c.describe()}" for c in failed))
    return "\n".join(lines)


def cmd_plan(args: argparse.Namespace) -> int:
    if args.method == "paper":
        reject(args, {**HOPREST_ONLY, "saturate": "--saturate", "cold": "--cold",
                     "robust": "--robust"}, "paper")
        return _plan_paper(args)
    reject(args, PAPER_ONLY, "hoprest")
    return _plan_cycle(args)


def _plan_paper(args: argparse.Namespace) -> int:
    from hopbot.planfile import write_plan
    from hopbot.planner.planner import PlanError, plan_hop

    robot = robot_of(args)
    output = output_file(args.output) if args.output else None
    try:
        plan = plan_hop(robot, args.obstacle_height, args.obstacle_length,
                        paper_options(args))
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
            output_file(path)
    try:
        cycle = plan_cycle(robot, obstacle, cycle_options(args, objective),
                           pulse_step_us=1e6 / layout.TIMER_HZ)
    except KeyboardInterrupt:
        print("hopbot: interrupted: the optimizer was stopped, nothing written",
              file=sys.stderr)
        return None
    print(cycle_summary(cycle))
    if args.solution_out:
        output_file(args.solution_out).write_text(json.dumps(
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
        write_plan(cycle.plan, output_file(args.output))
        print(f"{'best attempt' if cycle.binding else 'plan'} written to {args.output}")
    if cycle.binding:
        print(f"hopbot: no cycle within the margins: {cycle.binding} (docs/hop-to-rest.md)",
              file=sys.stderr)
        return EXIT_INFEASIBLE
    if args.replay:
        from hopbot.sim.servo_replay import ReplayOptions, replay
        data = plan_file(cycle.plan)
        rep = replay(data, ReplayOptions(hops=args.replay))
        print_servo_replay(data, rep)
        if rep.good_hops < args.replay:
            return EXIT_VIOLATIONS
    return EXIT_OK


def cmd_limits(args: argparse.Namespace) -> int:
    """The highest obstacle of --obstacle-length whose cycle keeps every margin:
    the hop-to-rest NLP with the obstacle's height as the objective."""
    from hopbot.planfile import write_plan

    if args.loop is None:
        given = [f for f, v in (("--rise", args.rise), ("--top", args.top)) if v is not None]
        if given:
            raise ValueError(f"{' and '.join(given)}: options of the loop's ladder; add "
                             "--loop N")
    elif args.solution_out:
        raise ValueError("--solution-out and --loop: the climb writes no solution; drop "
                         "--solution-out (-o writes the highest rung's plan)")
    else:
        return _limits_in_the_loop(args)
    cycle = _solve_cycle(args, 0.01, "height")
    if cycle is None:
        return EXIT_INTERRUPTED
    length = args.obstacle_length * 1e3
    if cycle.binding:
        print(f"hopbot: no {length:g} mm-long obstacle is within the margins: "
              f"{cycle.binding}", file=sys.stderr)
        if args.output:
            write_plan(cycle.plan, output_file(args.output))
            print(f"best attempt written to {args.output}")
        return EXIT_INFEASIBLE
    active = [n for n, _ in cycle.solution.values.get("active") or []]
    print(f"highest obstacle: {cycle.obstacle.height * 1e3:.1f} mm high x {length:g} mm long")
    print("binding limits above it: " + (", ".join(active) or "none reported"))
    if args.output:
        write_plan(cycle.plan, output_file(args.output))
        print(f"plan at the limit written to {args.output}")
    return EXIT_OK


def _limits_in_the_loop(args: argparse.Namespace) -> int:
    """`hopbot limits --loop N`: the ladder of sim/loop_limit.py. Exit 0 when its first
    rung passes (the highest that does is printed and written with -o), 3 when its
    plan breaks a margin, 1 when the loop does not make the N hops."""
    from hopbot.model.robot import load_robot
    from hopbot.planfile import write_plan
    from hopbot.sim import loop_limit, sil
    from hopbot.table import layout

    first, rise, top = loop_limit.LADDER
    rise = rise if args.rise is None else args.rise
    top = top if args.top is None else args.top
    ladder = loop_limit.heights(first, rise, top)
    robot = load_robot(args.robot)
    options = cycle_options(args)
    output = output_file(args.output) if args.output else None
    fw = sil.build_firmware(args.build_dir, args.firmware)

    def shown(rung) -> None:
        loop = ("not played: " + rung.binding if rung.hops is None
                else f"{rung.hops} of {args.loop} hops count in the loop"
                + (f" ({rung.why})" if rung.why else ""))
        print(f"{rung.height * 1e3:g} mm: peak drive {rung.drive:.3f} of the line "
              f"({rung.seconds:.0f} s of IPOPT); {loop}", flush=True)

    climbed = loop_limit.climb(robot, options, fw, ladder, hops=args.loop,
                               length=args.obstacle_length,
                               pulse_step_us=1e6 / layout.TIMER_HZ, on_rung=shown)
    print(loop_limit.ladder_table(climbed))
    high = climbed.highest
    if high is not None:
        print(f"highest obstacle through the loop: {high.height * 1e3:g} mm high x "
              f"{args.obstacle_length * 1e3:g} mm long, {args.loop} of {args.loop} hops"
              + (": the ladder's top, raise --top" if climbed.reached_top else ""))
        if output is not None:
            write_plan(climbed.plan, output)
            print(f"its plan written to {args.output}")
    if climbed.interrupted:
        print("hopbot: interrupted: the climb was stopped", file=sys.stderr)
        return EXIT_INTERRUPTED
    if high is not None:
        return EXIT_OK
    first_rung = climbed.rungs[0]
    print(f"hopbot: the {first * 1e3:g} mm obstacle does not pass the loop: "
          f"{first_rung.binding or first_rung.why}", file=sys.stderr)
    return EXIT_INFEASIBLE if first_rung.binding else EXIT_VIOLATIONS


def cmd_report(args: argparse.Namespace) -> int:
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


def cmd_simulate(args: argparse.Namespace) -> int:
    """Forward-simulate a plan JSON; exit 0 only if every hop clears and lands."""
    from hopbot.planfile import read_plan
    from hopbot.sim import simulate

    data = read_plan(args.plan)
    output = output_file(args.output) if args.output else None
    result = simulate.simulate_plan(data, hops=args.hops, start=args.start)
    print(simulate.summary(result))
    if output:
        simulate.write_result(result, output)
        print(f"simulation written to {args.output}")
    return EXIT_OK if result.ok else EXIT_VIOLATIONS
