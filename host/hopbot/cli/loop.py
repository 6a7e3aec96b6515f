"""The plan in MuJoCo: `replay` without firmware, `sil` and `robustness` with it in the loop."""

from __future__ import annotations

import argparse
import sys
from typing import TYPE_CHECKING

from hopbot.cli.args import output_dir
from hopbot.cli.exits import EXIT_INTERRUPTED, EXIT_OK, EXIT_VIOLATIONS

if TYPE_CHECKING:
    from hopbot.planfile import PlanFile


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


def _loop_inputs(args: argparse.Namespace):
    """What the firmware in the loop needs: the plan as read, the output folder (made
    first, so a bad path fails before the build), the built firmware, and the plan
    the loop plays (None when Ctrl-C stopped --tune)."""
    from hopbot.planfile import read_plan
    from hopbot.sim import sil

    plan = read_plan(args.plan)
    out = output_dir(args.output) if args.output else None
    fw = sil.build_firmware(args.build_dir, args.firmware)
    return plan, out, fw, _sil_plan(args, plan, fw)


def cmd_sil(args: argparse.Namespace) -> int:
    """Firmware in simavr in lockstep with MuJoCo (sil.py); exit 0 if N hops clear and land."""
    from hopbot.sim import sil, simulate

    plan, output, fw, data = _loop_inputs(args)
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


def cmd_replay(args: argparse.Namespace) -> int:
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
        print_servo_replay(data, rep)
        return EXIT_OK if rep.good_hops == args.hops else EXIT_VIOLATIONS
    out = output_dir(args.output) if args.output else None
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


def print_servo_replay(plan, rep) -> None:
    """A hop-to-rest replay, hop by hop, against the plan's own figures."""
    from hopbot.sim.judge import describe, planned_figures
    f = planned_figures(plan)
    print(f"plan : lift-off {f['liftoff'] * 1e3:.1f} ms, touchdown {f['touchdown'] * 1e3:.1f} "
          f"ms, apex {f['apex'] * 1e3:.1f} mm, landing {f['landing_x'] * 1e3:.1f} mm")
    for h in rep.hops:
        print(describe(h, f))
    print(f"{rep.good_hops} of {len(rep.hops)} hops counted in a row")


def cmd_robustness(args: argparse.Namespace) -> int:
    """Monte Carlo of the closed loop (robustness.py)."""
    import json

    from hopbot.model.spread import Spread
    from hopbot.progress import Progress
    from hopbot.sim.robustness import (
        clearance_sensitivity,
        draw_trials,
        end_trials,
        measured,
        monte_carlo,
        nominal_trial,
        parameter_names,
        scan_trials,
    )

    # bad names fail before the firmware is built or the output folder made
    names = parameter_names(args.measured) if args.measured else ()
    if names and args.spread == 1.0:
        raise ValueError("--measured narrows the named parameters to --spread's share of "
                         "their range: give --spread below 1 (e.g. --spread 0.25)")
    scan = None
    if args.scan is not None:
        if args.ends or names:
            raise ValueError("--scan runs one parameter across its range: leave out "
                             f"{'--ends' if args.ends else '--measured'}")
        scan = parameter_names(args.scan, "--scan")
        if len(scan) != 1:
            raise ValueError(f"--scan takes one parameter, not {args.scan!r}: name one "
                             "(e.g. body-inertia)")
    elif args.points != 9:
        raise ValueError("--points sets --scan's runs: give --scan NAME too")
    _, out, fw, data = _loop_inputs(args)
    if data is None:
        return EXIT_INTERRUPTED
    base = _sil_options(args, data)
    labels: dict[int, str] = {}
    drawn = None
    trials = args.trials
    servo, contact = base.servo or data.robot.servo, base.model.solref[0]
    # --measured: the whole spread's draws, the named parameters pulled in
    spread = Spread() if names else Spread().narrowed(args.spread, servo, contact_time=contact)
    chosen = (scan_trials(scan[0], servo, spread, args.points, contact) if scan
              else end_trials(servo, spread=spread, contact_time=contact) if args.ends
              else None)
    if chosen:
        labels = {t.index: label for label, t in chosen}
        drawn = [t for _, t in chosen]
        trials = len(drawn)
    if names:
        drawn = measured(drawn or draw_trials(trials, args.seed, spread), names, args.spread,
                         nominal_trial(servo, contact))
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
            first = (f"; first hop: touchdown tilt {t['touchdown_tilt'][0] * 1e3:+.1f} mrad, "
                     f"clearance {t['min_clearance'][0] * 1e3:.1f} mm, landing "
                     f"{t['landing_x'][0] * 1e3:.1f} mm" if scan and t.get("touchdown_tilt")
                     else "")
            print(f"  {t['label']}: {t['ok_hops']}/{t['requested']} hops {counted}"
                  f"{' (fell)' if t['fell'] else ''}{first}"
                  + (f"; first failure: {why}" if why else ""))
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
          + (f", the spread narrowed to {args.spread:g} of its width" if args.spread < 1
             and not names else "")
          + (f", {', '.join(names)} narrowed to {args.spread:g} of their spread, the rest "
             "whole" if names else ""))
    if modes:
        print(f"failure modes (trials, by their first hop that fails): {modes}")
    fit = None if labels else clearance_sensitivity(res.trials)
    if fit is not None:
        print(f"the first hop's clearance, linear in the drawn parameters (R^2 {fit.r2:.2f} "
              f"over {fit.trials} trials), per standard deviation: "
              + ", ".join(f"{name} {v * 1e3:+.1f} mm" for name, v in fit.per_sd[:4]))
    if out:
        from hopbot.sim.figures import plot_robustness, plot_scan, write_index
        (out / "robustness.json").write_text(json.dumps(
            {"share": res.share, "all_ok_share": res.all_ok_share, "hops": res.hops,
             "spread": args.spread, "measured": list(names),
             "failure_modes": res.failure_modes,
             "clearance_per_sd": None if fit is None else {
                 "r2": fit.r2, "trials": fit.trials, "m": dict(fit.per_sd)},
             "trials": list(res.trials)}, indent=1))
        if scan:
            plot_scan(res.trials, scan[0], args.hops, out / "robustness.png")
        else:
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
