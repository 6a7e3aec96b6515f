"""The hop-to-rest solution file: the optimizer's solution as JSON (targets, shooting
nodes, multipliers, scenario motions), and the stored seeds (`make seeds`) a solve
starts from."""

from __future__ import annotations

import json
from importlib.resources import files
from pathlib import Path

import numpy as np

from ..model.servo import Servo
from .hoprest import Layout, Obstacle, Solution

SOLUTION_FORMAT = "hopbot-hoprest-solution"
SOLUTION_VERSION = 2     # 2: the layout's substeps and the constraints' multipliers
# (an optional "scenarios" section: each scenario's motion, for a scenario NLP's seed)


def solution_to_dict(sol: Solution, servo: Servo, obstacle: Obstacle) -> dict:
    """A solution as JSON: per-frame targets (rad, servo time), the shooting nodes and
    the multipliers (so it can seed a neighbouring problem, :func:`load_seed`)."""
    lay = sol.layout
    return {"format": SOLUTION_FORMAT, "version": SOLUTION_VERSION, "ok": sol.ok,
            "status": sol.status, "frame": servo.frame,
            "derivative_gain": servo.derivative_gain, "peak_drive": sol.peak_use,
            "phase_drive": sol.values.get("phase_use"),
            "obstacle": {"height": obstacle.height, "length": obstacle.length,
                         "near_edge_x": sol.values.get("obstacle_x")},
            "layout": {"push": lay.n_push, "flight": lay.n_flight, "land": lay.n_land,
                       "sub_stance": lay.sub_stance, "sub_flight": lay.sub_flight},
            "liftoff_in_frame": sol.h_lo, "touchdown_in_frame": sol.h_td,
            "hop_length": sol.values.get("hop"),
            "objective": sol.values.get("objective", "use"),
            "extra_margin": sol.values.get("extra", 0.0),
            "rest": {"theta": sol.theta_rest.tolist(), "targets": sol.u_rest.tolist()},
            "targets": sol.targets.tolist(),
            "nodes": {"push": sol.x_push.tolist(), "flight": sol.x_flight.tolist(),
                      "land": sol.x_land.tolist()},
            "multipliers": None if sol.lam_g is None else sol.lam_g.tolist(),
            "scenarios": {name: {k: (v.tolist() if isinstance(v, np.ndarray) else v)
                                 for k, v in d.items()} for name, d in sol.scenarios.items()},
            "solve_seconds": sol.solve_time}


def solution_from_dict(d: dict) -> Solution:
    """The inverse of :func:`solution_to_dict` (ValueError names what is wrong)."""
    if d.get("format") != SOLUTION_FORMAT or d.get("version") != SOLUTION_VERSION:
        raise ValueError(f"not a {SOLUTION_FORMAT} version {SOLUTION_VERSION} file "
                         f"(format {d.get('format')!r}, version {d.get('version')!r})")
    try:
        lay, n = d["layout"], d["nodes"]
        layout = Layout(n_push=int(lay["push"]), n_flight=int(lay["flight"]),
                        n_land=int(lay["land"]), sub_stance=int(lay["sub_stance"]),
                        sub_flight=int(lay["sub_flight"]))
        lam = d.get("multipliers")
        return Solution(ok=bool(d["ok"]), status=str(d["status"]),
                        targets=np.array(d["targets"], float),
                        u_rest=np.array(d["rest"]["targets"], float),
                        theta_rest=np.array(d["rest"]["theta"], float),
                        h_lo=float(d["liftoff_in_frame"]), h_td=float(d["touchdown_in_frame"]),
                        layout=layout, peak_use=float(d["peak_drive"]),
                        x_push=np.array(n["push"], float), x_flight=np.array(n["flight"], float),
                        x_land=np.array(n["land"], float),
                        solve_time=float(d.get("solve_seconds", 0.0)),
                        values={"hop": d.get("hop_length"),
                                "obstacle_x": d["obstacle"].get("near_edge_x"),
                                "phase_use": d.get("phase_drive"),
                                "height": d["obstacle"]["height"],
                                "objective": str(d.get("objective", "use")),
                                "extra": float(d.get("extra_margin", 0.0)),
                                # files of before the derivative gain: the S777's, none
                                "derivative_gain": float(d.get("derivative_gain", 0.0))},
                        lam_g=None if lam is None else np.array(lam, float),
                        scenarios={name: {k: (tuple(int(i) for i in v) if k == "shift"
                                              else np.array(v, float) if isinstance(v, list)
                                              else float(v)) for k, v in sc.items()}
                                   for name, sc in (d.get("scenarios") or {}).items()})
    except (KeyError, TypeError) as exc:
        raise ValueError(f"solution file lacks or mangles {exc}") from None


def read_start(path: str | Path, servo: Servo, layout: Layout) -> Solution:
    """The solution in ``path`` (`hopbot plan --solution-out`) as the start of a solve
    on ``servo``'s frames and ``layout`` (`hopbot plan --warm-start`), feasible or
    not: a start only, like a stored seed. ValueError names what does not fit."""
    try:
        d = json.loads(Path(path).read_text())
    except OSError as exc:
        raise ValueError(f"cannot read the start solution {path}: {exc.strerror}") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not JSON ({exc.msg}, line {exc.lineno}): give a file "
                         "that `hopbot plan --solution-out` wrote") from None
    try:
        sol = solution_from_dict(d)
        frame = float(d["frame"])
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise ValueError(f"{path}: {exc}") from None
    misfit = _misfit(sol, frame, servo, layout)
    if misfit:
        raise ValueError(f"{path}: {misfit}")
    return sol


def _misfit(sol: Solution, frame: float, servo: Servo, layout: Layout) -> str:
    """Why a solution on ``frame`` s frames cannot start a solve on ``servo``'s frames
    and ``layout``; '' when it can."""
    if abs(frame - servo.frame) > 1e-12:
        return (f"solved on {1 / frame:g} Hz frames, this plan is on {1 / servo.frame:g} "
                f"Hz: give --frame-rate {1 / frame:g} or a solution of "
                f"{1 / servo.frame:g} Hz frames")
    if sol.layout != layout:
        return (f"its frame layout ({sol.layout}) is not this plan's ({layout}): start "
                "from a solution of the same frame rate and phase lengths")
    return ""


SEEDS = "seeds"     # hopbot/data/seeds/*.json: stored cycles to start from (`make seeds`)


def load_seed(servo: Servo, layout: Layout, paths=None,
              scenarios: tuple[str, ...] = (), objective: str = "use") -> Solution | None:
    """A stored solution to start from: the first of ``paths`` (default: the stored
    seeds) solved on the same frame grid (frame period and layout), one that
    carries the motion of every named scenario first, then one of the servo's
    derivative gain (``hopbot plan --derivative-gain``); None if none is, and the
    stages start from scratch. The margin objective starts from a seed of its
    own objective if there is one, else from a least-drive seed; the others
    from a least-drive seed only. A seed is only a start: the problem (robot,
    servo, obstacle, margins) may differ from the seed's."""
    if paths is None:
        folder = files("hopbot.data") / SEEDS
        paths = sorted((f for f in folder.iterdir() if f.name.endswith(".json")),
                       key=lambda f: f.name) if folder.is_dir() else []
    fits: list[Solution] = []
    for source in paths:
        try:
            d = json.loads(source.read_text())
            sol = solution_from_dict(d)
        except (OSError, ValueError):
            continue
        if sol.ok and not _misfit(sol, float(d["frame"]), servo, layout):
            fits.append(sol)
    # the height objective starts from a least-drive seed like the least-drive one
    own = [s for s in fits if objective == "margin" and s.values["objective"] == "margin"]
    fits = own + [s for s in fits if s.values["objective"] == "use"]
    # a seed of the same servo loop first: a derivative gain changes the optimum's
    # targets throughout (a start from an undamped seed takes many more iterations)
    fits.sort(key=lambda s: abs(s.values["derivative_gain"] - servo.derivative_gain) > 1e-12)
    with_all = [s for s in fits if scenarios and set(scenarios) <= set(s.scenarios)]
    return (with_all or fits or [None])[0]
