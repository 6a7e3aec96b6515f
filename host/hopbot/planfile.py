"""The plan JSON (docs/plan-format.md): one hop cycle, its phases and checks."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from hopbot.planner.planner import Plan

FORMAT = "hopbot-plan"
VERSION = 1


def _list(a: Any) -> Any:
    return np.asarray(a, float).tolist()


def _phase(name: str, duration: float, ends: str, coeffs: np.ndarray) -> dict[str, Any]:
    return {"name": name, "duration": float(duration), "ends_on": ends,
            "servo_coeffs": _list(coeffs)}


def _segments(name: str, stance) -> list[dict[str, Any]]:
    """One entry per polynomial segment; consecutive entries form one phase."""
    coeffs = np.asarray(stance.coeffs).reshape(-1, 3, 7)
    durations = stance.durations or (stance.duration,)
    return [_phase(name, d, "time", c) for d, c in zip(durations, coeffs)]


def plan_to_dict(plan: Plan) -> dict[str, Any]:
    """Everything downstream needs: summary values, phase polynomials, samples, checks."""
    st, fl = plan.stance, plan.flight
    t = np.concatenate([st.t, st.duration + fl.t[1:]])
    phase = ["stance"] * len(st.t) + ["flight"] * (len(fl.t) - 1)
    cat = lambda a, b: np.concatenate([a, b[1:]])   # noqa: E731
    torque = cat(st.torque, fl.torque)
    grf = np.concatenate([st.grf, np.zeros((len(fl.t) - 1, 2))])
    foot = cat(np.zeros((len(st.t), 2)), fl.foot)
    cog = cat(st.cog, fl.cog)
    q_plus = st.theta_dot[0]
    return {
        "format": FORMAT, "version": VERSION, "method": plan.options.method,
        "robot": plan.robot.to_dict(),
        "obstacle": {"height": plan.obstacle.height, "length": plan.obstacle.length,
                     "near_edge_x": plan.obstacle.near_edge_x,
                     "margin": plan.options.margin},
        "takeoff": {"theta": list(plan.takeoff.theta),
                    "theta_dot": _list(fl.theta_dot[0]),
                    "inertia_matching": plan.takeoff.inertia_matching,
                    "jumping_angle": plan.takeoff.jumping_angle,
                    "cog_velocity": _list(fl.cog_vel_takeoff),
                    "interpretation": {"end_effector": plan.takeoff.interpretation.end_effector,
                                       "weight": plan.takeoff.interpretation.weight}},
        "touchdown": {"theta": list(fl.spec.touchdown), "k": list(fl.spec.k),
                      "theta_dot_before": _list(fl.theta_dot[-1]),
                      "theta_dot_after": _list(q_plus),
                      "foot_velocity": _list(fl.foot_vel[-1])},
        "flight": {"duration": fl.duration, "angular_momentum_cog": fl.momentum,
                   "iterations": fl.iterations, "body_rate_takeoff": fl.body_rate_takeoff,
                   "apex_rise": float(fl.cog[:, 1].max() - fl.cog[0, 1]),
                   "foot_apex": float(fl.foot[:, 1].max()),
                   "landing_x": fl.landing_x, "shape": list(fl.spec.shape),
                   "cog_vx": fl.spec.cog_vx},
        "stance": {"duration": st.duration, "shape": list(st.shape)},
        "launch": {"duration": plan.launch.duration, "shape": list(plan.launch.shape),
                   "stand_theta": list(plan.stand)},
        "phases": (_segments("launch", plan.launch)
                   + [_phase("flight", fl.duration, "touchdown", fl.coeffs)]
                   + _segments("stance", st)),
        "hold": {"servo": _list(fl.servo[-1])},
        "stand": {"servo": _list(plan.launch.servo[0])},
        "choices": plan.choices,
        "samples": {"t": _list(t), "phase": phase,
                    "theta": _list(cat(st.theta, fl.theta)),
                    "theta_dot": _list(cat(st.theta_dot, fl.theta_dot)),
                    "theta_ddot": _list(cat(st.theta_ddot, fl.theta_ddot)),
                    "servo": _list(cat(st.servo, fl.servo)),
                    "foot": _list(foot), "cog": _list(cog),
                    "torque": _list(torque), "grf": _list(grf)},
        "checks": [{"name": c.name, "ok": c.ok, "value": c.value, "limit": c.limit,
                    "at_time": c.at_time} for c in plan.checks],
    }


def _default(o: Any) -> Any:
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.bool_):
        return bool(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def write_plan(plan: Plan, path: str | Path) -> dict[str, Any]:
    data = plan_to_dict(plan)
    Path(path).write_text(json.dumps(data, default=_default))
    return data


class PlanFileError(ValueError):
    """A plan file is unreadable or not a hopbot plan."""


def read_plan(path: str | Path) -> dict[str, Any]:
    try:
        data = json.loads(Path(path).read_text())
    except OSError as exc:
        raise PlanFileError(f"cannot read plan {path}: {exc.strerror}") from exc
    except json.JSONDecodeError as exc:
        raise PlanFileError(f"{path} is not JSON: {exc}") from exc
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise PlanFileError(f"{path} is not a hopbot plan (no \"format\": \"{FORMAT}\")")
    if data.get("version") != VERSION:
        raise PlanFileError(f"{path} has plan version {data.get('version')}, "
                            f"this hopbot reads version {VERSION}: replan it")
    return data
