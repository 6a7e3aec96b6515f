"""The hop-to-rest NLP solved in warm-started stages (planner/hoprest.py's
problem): from a stored seed, else the obstacle, the drive's clip and the
deadband brought in step by step; then the objective's stage (the highest
obstacle, the most margin, the least tilt) and the scenario stages."""

from __future__ import annotations

import math
from dataclasses import replace

from ..model import Robot
from ..model.servo import Servo
from .hoprest import HopToRest, Layout, Margins, Obstacle, Scenario, Solution
from .hoprest_model import rollout

# The scenarios come in by these fractions of their perturbation, each stage from
# the last (the whole spread at once starts too far from feasible, and so did
# 60 % after 30 %: IPOPT stalls; docs/hop-to-rest.md).
SCENARIO_PATH = (0.3, 0.45, 0.6, 0.8, 1.0)
# The scenario NLP ends on IPOPT's acceptable level: its perturbed cycles make the
# last digits slow (the plan's checks re-simulate the nominal cycle regardless).
SCENARIO_IPOPT = {"tol": 1e-5, "acceptable_tol": 1e-3, "acceptable_iter": 5,
                  "acceptable_constr_viol_tol": 1e-4}

SATURATION_PATH = (3.0, 2.0, 1.6, 1.4, 1.25, 1.1, 1.0)
DEADBAND_PATH = (0.5, 1.0)      # fractions of the servo's deadband, stage by stage


def solve_staged(robot: Robot, obstacle: Obstacle = Obstacle(), servo: Servo | None = None,
                 margins: Margins = Margins(), layout: Layout = Layout(),
                 use_cap: float = 3.0, verbose: bool = False,
                 saturate: bool = False, objective: str = "use",
                 seed: "Solution | None" = None,
                 scenarios: tuple[Scenario, ...] = (),
                 seed_name: str = "the stored seed") -> list[Solution]:
    """Least peak servo drive, in warm-started stages (one Solution each); with
    ``objective="height"`` a last stage raises the obstacle as far as the
    servos clear it within ``margins.use`` (the servos' drive then binds), with
    ``objective="margin"`` it widens the distance margins as far as they go
    within ``margins.use`` (Margins.widened; the extra is ``values["extra"]``),
    with ``objective="tilt"`` it seeks the least touchdown tilt spread within
    ``margins.use`` (planner/tilt.py).

    With a ``seed`` (a stored solution of a neighbouring problem of the same
    layout, :func:`load_seed`; ``seed_name`` says which in the stage names) the
    whole problem is solved from it at once, primal and dual; only if that
    fails do the stages run from the start:
    0. from the seed (if any);
    1. no obstacle, servo without deadband and gear friction (smooth);
    2. the obstacle added;
    with ``saturate``: the drive's clip brought down from 3x the line to
    the line itself (SATURATION_PATH), each level from the last;
    3. the whole servo model, its deadband in two steps (DEADBAND_PATH).
    A cold start of the whole problem stalls (the notes' experience, and
    ours), and so does a cold start with the clip at the line.
    """
    servo = Servo.of(robot) if servo is None else servo
    plain = replace(servo, deadband_us=0.0, friction=0.0)
    stages: list[tuple[Servo, bool, float]] = [(plain, False, 0.0), (plain, True, 0.0)]
    if saturate:
        stages += [(plain, True, lev) for lev in SATURATION_PATH]
    # the deadband comes in by halves: switched on at once, the start is so far from
    # feasible that the KKT system's factorisation runs out of memory (330 Hz frames)
    stages += [(replace(servo, deadband_us=servo.deadband_us * f), True,
                1.0 if saturate else 0.0) for f in DEADBAND_PATH]
    out: list[Solution] = []
    whole = stages[-1]          # the last stage's servo and clip: the problem as posed
    names = tuple(sc.name for sc in scenarios)
    if (seed is not None and scenarios and objective == "use"
            and set(names) <= set(seed.scenarios)):
        # a seed that carries these scenarios' motion starts the scenario NLP itself
        sv, _, lev = whole
        nlp = HopToRest(robot, obstacle, sv, margins, layout, use_cap=use_cap, saturate=lev,
                        scenarios=tuple(replace(sc, shift=seed.scenarios[sc.name]["shift"])
                                        for sc in scenarios))
        sol = nlp.solve(seed, verbose=verbose, ipopt_options=SCENARIO_IPOPT)
        out.append(replace(sol, values={**sol.values, "stage": f"from {seed_name}, "
                                        "through the scenarios " + ", ".join(names)}))
        if sol.ok:
            return out
    if (seed is not None and objective == "margin" and not scenarios
            and seed.values.get("objective") == "margin"):
        # a seed of the margin objective starts its problem itself, primal and dual
        sv, _, lev = whole
        nlp = HopToRest(robot, obstacle, sv, margins, layout, use_cap=margins.use,
                        saturate=lev, objective="margin")
        sol = nlp.solve(seed, verbose=verbose)
        out.append(replace(sol, values={**sol.values, "stage": f"from {seed_name}, most "
                                        f"margin within {margins.use:g} of the line"}))
        if sol.ok:
            return out
    if seed is not None:
        sv, _, lev = whole
        nlp = HopToRest(robot, obstacle, sv, margins, layout, use_cap=use_cap, saturate=lev)
        sol = nlp.solve(seed, verbose=verbose)
        out.append(replace(sol, values={**sol.values, "stage": f"from {seed_name}, "
                                        + _stage_name(True, lev, sv)}))
        if sol.ok:
            stages = []
    for sv, with_ob, lev in stages:
        nlp = HopToRest(robot, obstacle, sv, margins, layout, use_cap=use_cap,
                        with_obstacle=with_ob, saturate=lev)
        sol = nlp.solve(out[-1] if out and out[-1].ok else None, verbose=verbose)
        out.append(replace(sol, values={**sol.values, "stage": _stage_name(with_ob, lev, sv)}))
        if not sol.ok:
            break
    # Above the cap at its least drive, no plan keeps the cap: the objective's
    # stage would search an infeasible problem for minutes (the S777's).
    if (objective in ("height", "margin", "tilt") and out[-1].ok
            and out[-1].peak_use <= margins.use):
        sv, _, lev = whole
        nlp = HopToRest(robot, obstacle, sv, margins, layout, use_cap=margins.use,
                        saturate=lev, objective=objective)
        sol = nlp.solve(out[-1], verbose=verbose)
        what = {"height": "highest obstacle", "margin": "most margin",
                "tilt": "least tilt spread"}[objective]
        out.append(replace(sol, values={**sol.values, "stage": f"{what} within "
                                        f"{margins.use:g} of the line"}))
        # the scenario stages keep the margin found
        margins = margins.widened(kept_extra(sol))
    if scenarios and out[-1].ok:
        # the nominal optimum, then the same targets made to carry every scenario,
        # each started from its rollout (where it lifts off and lands under them)
        sv, _, lev = whole
        ob = replace(obstacle, height=float(out[-1].values["height"]))
        for f in SCENARIO_PATH:
            base = out[-1]
            part = tuple(sc.toward(f, robot, sv) for sc in scenarios)
            rolled = {sc.name: rollout(sc, base, layout, sv.frame, find_shift=True)
                      for sc in part}
            shifted = tuple(replace(sc, shift=rolled[sc.name]["shift"]) for sc in part)
            nlp = HopToRest(robot, ob, sv, margins, layout, use_cap=use_cap, saturate=lev,
                            scenarios=shifted)
            sol = nlp.solve(replace(base, scenarios=rolled), verbose=verbose,
                            ipopt_options=SCENARIO_IPOPT)
            out.append(replace(sol, values={**sol.values, "stage": "through the scenarios "
                                            + ", ".join(sc.name for sc in scenarios)
                                            + f" at {f:.0%} of their spread"}))
            if not sol.ok:
                break
    return out


def floor_extra(extra: float) -> float:
    """An extra distance rounded down to 0.01 mm (and not below 0): the margins a
    plan is checked against then hold with the optimizer's tolerance to spare."""
    return math.floor(max(0.0, extra) * 1e5 + 1e-6) / 1e5


def kept_extra(sol: Solution) -> float:
    """The margin objective's extra distance (floor_extra)."""
    return floor_extra(sol.values.get("extra", 0.0))


def _stage_name(with_obstacle: bool, level: float, servo: Servo) -> str:
    parts = ["obstacle" if with_obstacle else "no obstacle"]
    if level:
        parts.append(f"clip at {level:g}x the line")
    parts.append("whole servo" if servo.friction or servo.deadband else "smooth servo")
    return ", ".join(parts)
