"""The plan file (docs/plan-format.md): the one reader and writer of the plan JSON.

A plan leaves the planner once, as JSON, and everything downstream (table,
sim, report, CLI) reads it back through :func:`read_plan` or
:func:`plan_from_dict` into a frozen :class:`PlanFile`, validated here once:
every consumer can rely on its types and shapes, and a bad file fails with
one :class:`PlanFileError` naming the key. The core fields are what every
planner method writes; the method's own sections (``takeoff``,
``touchdown``, ``flight``, ``stance``, ``launch``, ``choices``) are optional,
so consumers take durations from the phases, not from those sections.
"""

from __future__ import annotations

import copy
import json
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import numpy as np

from hopbot.model import JOINTS, Robot, RobotConfigError, joints, robot_from_dict
from hopbot.planner import checks as chk
from hopbot.poly import Piecewise

if TYPE_CHECKING:
    from hopbot.planner import Plan
    from hopbot.planner.hoprest_plan import HopRestPlan

FORMAT = "hopbot-plan"
VERSION = 1
PHASE_NAMES = ("launch", "flight", "stance")
END_RULES = ("time", "touchdown")
COEFFS = 7                   # ascending coefficients of each servo sextic
SAMPLE_KEYS = {"theta": 3, "theta_dot": 3, "theta_ddot": 3, "servo": 3, "foot": 2, "cog": 2,
               "torque": 3, "grf": 2}
CORE_KEYS = ("format", "version", "method", "robot", "obstacle", "phases", "hold", "stand",
             "samples", "checks")


class PlanFileError(ValueError):
    """A plan file is unreadable, not a hopbot plan, or a key is missing or malformed."""


# --- the typed plan -------------------------------------------------------------------

@dataclass(frozen=True)
class Obstacle:
    """The obstacle the plan hops over, x from the take-off foot, and the planned margin."""

    height: float
    length: float
    near_edge_x: float
    margin: float

    @property
    def far_edge_x(self) -> float:
        return self.near_edge_x + self.length

    @property
    def box(self) -> chk.Obstacle:
        """The bare box, as the clearance checks take it."""
        return chk.Obstacle(self.height, self.length, self.near_edge_x)


@dataclass(frozen=True)
class Phase:
    """One phase as the firmware runs it: servo angles (ankle, knee, hip) over local time.

    ``ends_on`` is ``"time"`` (the phase ends with its polynomial) or
    ``"touchdown"`` (the flight: it ends at the foot switch and holds its last
    angles until then).
    """

    name: str
    ends_on: str
    servo: Piecewise

    @property
    def duration(self) -> float:
        return self.servo.end


@dataclass(frozen=True)
class Samples:
    """One cycle every 0.5 ms: the stance from the impact, then the flight (read-only arrays)."""

    t: np.ndarray
    phase: np.ndarray            # "stance" or "flight" per sample
    theta: np.ndarray
    theta_dot: np.ndarray
    theta_ddot: np.ndarray
    servo: np.ndarray
    foot: np.ndarray
    cog: np.ndarray
    torque: np.ndarray           # Gamma_s (eq 3)
    grf: np.ndarray

    @property
    def flight(self) -> np.ndarray:
        return self.phase == "flight"


@dataclass(frozen=True)
class Reference:
    """The planned figures of one hop, what every execution of the plan is compared with.

    Times come from the phases and the figures from the samples, so a plan of
    any method has them.
    """

    launch_time: float           # s from the launch start to lift-off
    stance_time: float           # s from the stance start (the impact) to lift-off
    flight_time: float           # s from lift-off to touchdown
    apex_rise: float             # m: COG apex above its take-off height
    foot_apex: float             # m
    landing_x: float             # m from the take-off foot
    clearance: Mapping[str, float]   # m per body segment, least over the flight

    @property
    def min_clearance(self) -> float:
        return min(self.clearance.values())

    def __reduce__(self) -> tuple[Any, ...]:
        # MappingProxyType does not pickle; process pools pass results across.
        return (_unpickled_reference, (self.launch_time, self.stance_time, self.flight_time,
                             self.apex_rise, self.foot_apex, self.landing_x,
                             dict(self.clearance)))

    def to_dict(self) -> dict[str, float]:
        return {"flight_time": self.flight_time, "apex_rise": self.apex_rise,
                "foot_apex": self.foot_apex, "landing_x": self.landing_x,
                "min_clearance": self.min_clearance, "stance_time": self.stance_time,
                "launch_time": self.launch_time}


@dataclass(frozen=True)
class Takeoff:
    """The take-off state and posture choice (eqs 4-13), as the method wrote it."""

    theta: tuple[float, float, float]
    theta_dot: tuple[float, float, float]
    inertia_matching: float
    jumping_angle: float
    cog_velocity: tuple[float, float]
    end_effector: str
    weight: str


@dataclass(frozen=True)
class Touchdown:
    """The touchdown posture, eq 16's k and the impact velocities (eqs 30-32)."""

    theta: tuple[float, float, float]
    k: tuple[float, float, float, float]
    theta_dot_before: tuple[float, float, float]
    theta_dot_after: tuple[float, float, float]
    foot_velocity: tuple[float, float]


@dataclass(frozen=True)
class Flight:
    """The flight's own figures (eqs 15-24); ``cog_vx`` is None in paper mode."""

    duration: float
    angular_momentum_cog: float
    iterations: int
    body_rate_takeoff: float
    apex_rise: float
    foot_apex: float
    landing_x: float
    shape: tuple[float, float, float]
    cog_vx: float | None


@dataclass(frozen=True)
class Stance:
    """The stance time and its sextics' shape coefficients (eqs 29-36)."""

    duration: float
    shape: tuple[float, ...]


@dataclass(frozen=True)
class Launch:
    """The push-off from rest: time, shapes and the standing posture."""

    duration: float
    shape: tuple[float, ...]
    stand_theta: tuple[float, float, float]


@dataclass(frozen=True)
class PlanFile:
    """A plan as read from its JSON, built by :func:`plan_from_dict` (a derived plan, e.g.
    servocomp's compensated commands, by ``dataclasses.replace`` of one)."""

    format: str
    version: int
    method: str
    robot: Robot
    obstacle: Obstacle
    phases: tuple[Phase, ...]
    hold: tuple[float, float, float]     # servo angles held after the landing
    stand: tuple[float, float, float]    # servo angles of the standing posture
    stand_theta: tuple[float, float, float]   # its absolute angles (derived, not written)
    hold_theta: tuple[float, float, float]    # the landing posture's (derived, not written)
    samples: Samples
    checks: tuple[chk.Check, ...]
    reference: Reference
    takeoff: Takeoff | None = None
    touchdown: Touchdown | None = None
    flight: Flight | None = None
    stance: Stance | None = None
    launch: Launch | None = None
    choices: Mapping[str, Any] | None = None
    extra: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))
    # extra: sections this hopbot does not know, kept as they are (written back unchanged)

    def __reduce__(self) -> tuple[Any, ...]:
        # Pickled as its JSON object (process pools): MappingProxyType does not pickle.
        return (_from_dict_keeping, (self.to_dict(), self.stand_theta, self.hold_theta,
                                     self.reference))

    def phase(self, name: str) -> Phase:
        """The phase ``name`` (launch, flight and stance are always there)."""
        for p in self.phases:
            if p.name == name:
                return p
        raise KeyError(f"the plan has no {name!r} phase, only "
                       f"{', '.join(p.name for p in self.phases)}")

    def to_dict(self) -> dict[str, Any]:
        """The JSON object (docs/plan-format.md) this plan was read from."""
        return _to_dict(self)


def _unpickled_reference(launch_time: float, stance_time: float, flight_time: float,
                         apex_rise: float, foot_apex: float, landing_x: float,
                         clearance: dict[str, float]) -> Reference:
    return Reference(launch_time, stance_time, flight_time, apex_rise, foot_apex, landing_x,
                     MappingProxyType(clearance))


def _from_dict_keeping(data: dict[str, Any], stand_theta: tuple[float, float, float],
                       hold_theta: tuple[float, float, float], reference: Reference,
                       ) -> PlanFile:
    """Unpickle: the derived fields as they were (a compensated plan keeps its own)."""
    return replace(plan_from_dict(data), stand_theta=stand_theta, hold_theta=hold_theta,
                   reference=reference)


# --- reading ---------------------------------------------------------------------------

def _fail(key: str, what: str) -> PlanFileError:
    return PlanFileError(f"plan key '{key}' {what}")


def _section(data: Mapping[str, Any], key: str, where: str = "") -> Mapping[str, Any]:
    name = f"{where}{key}"
    if key not in data:
        return _missing(name)
    value = data[key]
    if not isinstance(value, Mapping):
        raise _fail(name, "must be an object")
    return value


def _missing(name: str) -> Any:
    raise _fail(name, "is missing: write the plan with `hopbot plan -o`")


def _number(data: Mapping[str, Any], key: str, where: str = "") -> float:
    name = f"{where}{key}"
    if key not in data:
        return _missing(name)
    value = data[key]
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise _fail(name, f"must be a number, got {value!r:.40}")
    if not np.isfinite(value):
        raise _fail(name, f"must be finite, got {value}")
    return float(value)


def _optional_number(data: Mapping[str, Any], key: str, where: str = "") -> float | None:
    """A number or null (a check without a limit or time); NaN and inf pass as values."""
    value = data.get(key)
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise _fail(f"{where}{key}", f"must be a number or null, got {value!r:.40}")
    return float(value)


def _array(data: Mapping[str, Any], key: str, where: str, shape: tuple[int | None, ...],
           ) -> np.ndarray:
    """A read-only float array; None in ``shape`` is any length."""
    name = f"{where}{key}"
    if key not in data:
        return _missing(name)
    try:
        arr = np.array(data[key], float)
    except (TypeError, ValueError):
        raise _fail(name, f"must be numbers of shape {_shape_text(shape)}") from None
    if arr.ndim != len(shape) or any(n is not None and n != m for n, m in zip(shape, arr.shape)):
        raise _fail(name, f"must have shape {_shape_text(shape)}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise _fail(name, "must be finite numbers")
    arr.flags.writeable = False
    return arr


def _shape_text(shape: tuple[int | None, ...]) -> str:
    return " x ".join("n" if n is None else str(n) for n in shape)


def _vector(data: Mapping[str, Any], key: str, where: str, n: int) -> tuple[float, ...]:
    return tuple(float(v) for v in _array(data, key, where, (n,)))


def _vec3(data: Mapping[str, Any], key: str, where: str) -> tuple[float, float, float]:
    x, y, z = _vector(data, key, where, 3)
    return x, y, z


def _vec2(data: Mapping[str, Any], key: str, where: str) -> tuple[float, float]:
    x, y = _vector(data, key, where, 2)
    return x, y


def _phases(entries: Any) -> tuple[Phase, ...]:
    """Consecutive entries of one name are the pieces of one phase."""
    if not isinstance(entries, list) or not entries:
        raise _fail("phases", "must be a non-empty list")
    groups: list[tuple[str, str, list[tuple[float, np.ndarray]]]] = []
    for i, ph in enumerate(entries):
        where = f"phases[{i}]."
        if not isinstance(ph, Mapping):
            raise _fail(f"phases[{i}]", "must be an object")
        name, ends = ph.get("name"), ph.get("ends_on")
        if name not in PHASE_NAMES:
            raise _fail(f"{where}name", f"is {name!r}, not one of {', '.join(PHASE_NAMES)}")
        if ends not in END_RULES:
            raise _fail(f"{where}ends_on", f"is {ends!r}, not one of {', '.join(END_RULES)}")
        duration = _number(ph, "duration", where)
        if duration <= 0:
            raise _fail(f"{where}duration", f"must be positive, got {duration}")
        coeffs = _array(ph, "servo_coeffs", where, (len(JOINTS), COEFFS))
        if groups and groups[-1][0] == name:
            if groups[-1][1] != ends:
                raise _fail(f"{where}ends_on", f"disagrees with the earlier pieces of the "
                            f"{name} phase ({groups[-1][1]!r})")
            groups[-1][2].append((duration, coeffs))
        elif any(g[0] == name for g in groups):
            raise _fail(f"{where}name", f"repeats the {name} phase after another phase")
        else:
            groups.append((name, ends, [(duration, coeffs)]))
    for name in PHASE_NAMES:
        if not any(g[0] == name for g in groups):
            raise _fail("phases", f"has no '{name}' phase")
    return tuple(Phase(name, ends, Piecewise.of(pieces)) for name, ends, pieces in groups)


def _samples(data: Mapping[str, Any]) -> Samples:
    where = "samples."
    t = _array(data, "t", where, (None,))
    n = len(t)
    phase = data.get("phase")
    if not isinstance(phase, list) or len(phase) != n or any(
            p not in ("stance", "flight") for p in phase):
        raise _fail(f"{where}phase", f"must list 'stance' or 'flight' for each of the {n} "
                    "samples")
    arrays = {k: _array(data, k, where, (n, m)) for k, m in SAMPLE_KEYS.items()}
    phases = np.array(phase, dtype=str)
    phases.flags.writeable = False
    if not (phases == "flight").any() or not (phases == "stance").any():
        raise _fail(f"{where}phase", "must hold stance and flight samples")
    return Samples(t=t, phase=phases, **arrays)


def _checks(entries: Any) -> tuple[chk.Check, ...]:
    if not isinstance(entries, list):
        raise _fail("checks", "must be a list")
    out = []
    for i, c in enumerate(entries):
        where = f"checks[{i}]."
        if not isinstance(c, Mapping) or not isinstance(c.get("name"), str) \
                or not isinstance(c.get("ok"), (bool, np.bool_)):
            raise _fail(f"checks[{i}]", "must be an object with a name and ok (true/false)")
        out.append(chk.Check(c["name"], bool(c["ok"]), _optional_number(c, "value", where),
                             _optional_number(c, "limit", where),
                             _optional_number(c, "at_time", where)))
    return tuple(out)


def _reference(robot: Robot, obstacle: Obstacle, phases: tuple[Phase, ...],
               samples: Samples) -> Reference:
    """The planned figures: times from the phases, the flight from the samples.

    The samples' flight starts after the take-off instant, which is the last
    stance sample; the foot lands at the last sample.
    """
    by_name = {p.name: p for p in phases}
    fly = samples.flight
    takeoff = int(np.nonzero(~fly)[0][-1])
    theta, foot = samples.theta[fly], samples.foot[fly]
    foot_angle = joints.foot_angle(theta, samples.servo[fly])
    segs = chk.body_segments(robot, theta, foot, foot_angle)
    clearance = {n: float(chk.segment_clearance(a, b, obstacle.box).min())
                 for n, (a, b) in segs.items()}
    return Reference(launch_time=by_name["launch"].duration,
                     stance_time=by_name["stance"].duration,
                     flight_time=by_name["flight"].duration,
                     apex_rise=float(samples.cog[fly, 1].max() - samples.cog[takeoff, 1]),
                     foot_apex=float(foot[:, 1].max()), landing_x=float(foot[-1, 0]),
                     clearance=MappingProxyType(clearance))


def _optional(data: Mapping[str, Any], key: str, build: Any) -> Any:
    return build(_section(data, key), f"{key}.") if key in data else None


def _takeoff(d: Mapping[str, Any], w: str) -> Takeoff:
    interp = _section(d, "interpretation", w)
    ee, weight = interp.get("end_effector"), interp.get("weight")
    if not isinstance(ee, str) or not isinstance(weight, str):
        raise _fail(f"{w}interpretation", "needs end_effector and weight (strings)")
    return Takeoff(_vec3(d, "theta", w), _vec3(d, "theta_dot", w),
                   _number(d, "inertia_matching", w), _number(d, "jumping_angle", w),
                   _vec2(d, "cog_velocity", w), ee, weight)


def _touchdown(d: Mapping[str, Any], w: str) -> Touchdown:
    k1, k2, k3, k4 = _vector(d, "k", w, 4)
    return Touchdown(_vec3(d, "theta", w), (k1, k2, k3, k4), _vec3(d, "theta_dot_before", w),
                     _vec3(d, "theta_dot_after", w), _vec2(d, "foot_velocity", w))


def _flight(d: Mapping[str, Any], w: str) -> Flight:
    iterations = d.get("iterations")
    if isinstance(iterations, bool) or not isinstance(iterations, (int, np.integer)):
        raise _fail(f"{w}iterations", f"must be a whole number, got {iterations!r}")
    if d.get("cog_vx") is not None:
        _number(d, "cog_vx", w)
    return Flight(_number(d, "duration", w), _number(d, "angular_momentum_cog", w),
                  int(iterations), _number(d, "body_rate_takeoff", w),
                  _number(d, "apex_rise", w), _number(d, "foot_apex", w),
                  _number(d, "landing_x", w), _vec3(d, "shape", w),
                  _optional_number(d, "cog_vx", w))


def _stance(d: Mapping[str, Any], w: str) -> Stance:
    return Stance(_number(d, "duration", w),
                  tuple(float(v) for v in _array(d, "shape", w, (None,))))


def _launch(d: Mapping[str, Any], w: str) -> Launch:
    return Launch(_number(d, "duration", w),
                  tuple(float(v) for v in _array(d, "shape", w, (None,))),
                  _vec3(d, "stand_theta", w))


def _frozen_json(value: Any) -> Any:
    """A JSON value made read-only (objects as mappings, lists as tuples)."""
    if isinstance(value, Mapping):
        return MappingProxyType({k: _frozen_json(v) for k, v in value.items()})
    if isinstance(value, (list, tuple)):
        return tuple(_frozen_json(v) for v in value)
    return value


def _thawed_json(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {k: _thawed_json(v) for k, v in value.items()}
    if isinstance(value, tuple):
        return [_thawed_json(v) for v in value]
    return value


def _flat(servo: tuple[float, float, float]) -> tuple[float, float, float]:
    """Absolute angles of a posture with the foot flat. The planner writes its postures'
    own angles in the launch and touchdown sections; plans without them use this."""
    a, b, c = joints.theta_from_servo(np.asarray(servo)).tolist()
    return a, b, c


def plan_from_dict(data: Any) -> PlanFile:
    """Validate a plan JSON object once and return it typed."""
    if not isinstance(data, Mapping) or data.get("format") != FORMAT:
        raise PlanFileError(f"not a hopbot plan (no \"format\": \"{FORMAT}\")")
    if data.get("version") != VERSION:
        raise PlanFileError(f"plan version {data.get('version')}, this hopbot reads version "
                            f"{VERSION}: replan it")
    if "method" not in data:
        _missing("method")
    method = data["method"]
    if not isinstance(method, str):
        raise _fail("method", "must be the planner method's name")
    try:
        robot = robot_from_dict(dict(_section(data, "robot")))
    except RobotConfigError as exc:
        raise _fail("robot", f"is not a valid robot: {exc}") from exc
    ob = _section(data, "obstacle")
    obstacle = Obstacle(*(_number(ob, k, "obstacle.")
                          for k in ("height", "length", "near_edge_x", "margin")))
    if not (obstacle.height > 0 and obstacle.length > 0):
        raise _fail("obstacle", "needs a positive height and length")
    if "phases" not in data:
        _missing("phases")
    phases = _phases(data["phases"])
    samples = _samples(_section(data, "samples"))
    if "checks" not in data:
        _missing("checks")
    stand_section = _section(data, "stand")
    stand = _vec3(stand_section, "servo", "stand.")
    hold_section = _section(data, "hold")
    hold = _vec3(hold_section, "servo", "hold.")
    launch = _optional(data, "launch", _launch)
    touchdown = _optional(data, "touchdown", _touchdown)
    known = set(CORE_KEYS) | {"takeoff", "touchdown", "flight", "stance", "launch", "choices"}
    choices = data.get("choices")
    if choices is not None and not isinstance(choices, Mapping):
        raise _fail("choices", "must be an object")
    return PlanFile(
        format=FORMAT, version=VERSION, method=method, robot=robot, obstacle=obstacle,
        phases=phases, hold=hold, stand=stand,
        stand_theta=(_vec3(stand_section, "theta", "stand.") if "theta" in stand_section
                     else launch.stand_theta if launch else _flat(stand)),
        hold_theta=(_vec3(hold_section, "theta", "hold.") if "theta" in hold_section
                    else touchdown.theta if touchdown else _flat(hold)),
        samples=samples, checks=_checks(data["checks"]),
        reference=_reference(robot, obstacle, phases, samples),
        takeoff=_optional(data, "takeoff", _takeoff),
        touchdown=touchdown,
        flight=_optional(data, "flight", _flight), stance=_optional(data, "stance", _stance),
        launch=launch,
        choices=None if choices is None else _frozen_json(copy.deepcopy(dict(choices))),
        extra=_frozen_json({k: copy.deepcopy(v) for k, v in data.items() if k not in known}))


def read_plan(path: str | Path) -> PlanFile:
    """The plan JSON at ``path``, validated (PlanFileError names the file and the key)."""
    try:
        data = json.loads(Path(path).read_text())
    except OSError as exc:
        raise PlanFileError(f"cannot read plan {path}: {exc.strerror}") from exc
    except json.JSONDecodeError as exc:
        raise PlanFileError(f"{path} is not JSON: {exc}") from exc
    try:
        return plan_from_dict(data)
    except PlanFileError as exc:
        raise PlanFileError(f"{path}: {exc}") from exc


# --- writing ---------------------------------------------------------------------------

def _list(a: Any) -> Any:
    return np.asarray(a, float).tolist()


def _phase_entries(phase: Phase) -> list[dict[str, Any]]:
    return [{"name": phase.name, "duration": float(d), "ends_on": phase.ends_on,
             "servo_coeffs": _list(c)}
            for d, c in zip(phase.servo.durations, phase.servo.coeffs)]


def _to_dict(p: PlanFile) -> dict[str, Any]:
    s = p.samples
    out: dict[str, Any] = {
        "format": p.format, "version": p.version, "method": p.method,
        "robot": p.robot.to_dict(),
        "obstacle": {"height": p.obstacle.height, "length": p.obstacle.length,
                     "near_edge_x": p.obstacle.near_edge_x, "margin": p.obstacle.margin}}
    if p.takeoff is not None:
        t = p.takeoff
        out["takeoff"] = {"theta": list(t.theta), "theta_dot": list(t.theta_dot),
                          "inertia_matching": t.inertia_matching,
                          "jumping_angle": t.jumping_angle, "cog_velocity": list(t.cog_velocity),
                          "interpretation": {"end_effector": t.end_effector,
                                             "weight": t.weight}}
    if p.touchdown is not None:
        d = p.touchdown
        out["touchdown"] = {"theta": list(d.theta), "k": list(d.k),
                            "theta_dot_before": list(d.theta_dot_before),
                            "theta_dot_after": list(d.theta_dot_after),
                            "foot_velocity": list(d.foot_velocity)}
    if p.flight is not None:
        f = p.flight
        out["flight"] = {"duration": f.duration, "angular_momentum_cog": f.angular_momentum_cog,
                         "iterations": f.iterations, "body_rate_takeoff": f.body_rate_takeoff,
                         "apex_rise": f.apex_rise, "foot_apex": f.foot_apex,
                         "landing_x": f.landing_x, "shape": list(f.shape), "cog_vx": f.cog_vx}
    if p.stance is not None:
        out["stance"] = {"duration": p.stance.duration, "shape": list(p.stance.shape)}
    if p.launch is not None:
        out["launch"] = {"duration": p.launch.duration, "shape": list(p.launch.shape),
                         "stand_theta": list(p.launch.stand_theta)}
    out["phases"] = [e for ph in p.phases for e in _phase_entries(ph)]
    out["hold"] = {"servo": list(p.hold)}
    out["stand"] = {"servo": list(p.stand)}
    if p.choices is not None:
        out["choices"] = _thawed_json(p.choices)
    out["samples"] = {"t": _list(s.t), "phase": s.phase.tolist(), **{
        k: _list(getattr(s, k)) for k in ("theta", "theta_dot", "theta_ddot", "servo", "foot",
                                          "cog", "torque", "grf")}}
    out["checks"] = [{"name": c.name, "ok": c.ok, "value": c.value, "limit": c.limit,
                      "at_time": c.at_time} for c in p.checks]
    out.update(_thawed_json(p.extra))
    return out


def _segments(name: str, ends: str, part: Any) -> list[dict[str, Any]]:
    """One entry per polynomial segment of a planner phase; consecutive entries form one phase."""
    coeffs = np.asarray(part.coeffs).reshape(-1, 3, COEFFS)
    durations = part.durations or (part.duration,)
    return [{"name": name, "duration": float(d), "ends_on": ends, "servo_coeffs": _list(c)}
            for d, c in zip(durations, coeffs)]


def plan_to_dict(plan: Plan) -> dict[str, Any]:
    """The planner's result as the plan JSON object: summary values, phases, samples, checks."""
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
        "phases": (_segments("launch", "time", plan.launch)
                   + [{"name": "flight", "duration": float(fl.duration), "ends_on": "touchdown",
                       "servo_coeffs": _list(fl.coeffs)}]
                   + _segments("stance", "time", st)),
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


def plan_file(plan: Plan | HopRestPlan) -> PlanFile:
    """The planner's result as the downstream side sees it (exactly what its JSON reads as)."""
    from hopbot.planner.hoprest_plan import HopRestPlan
    data = hoprest_to_dict(plan) if isinstance(plan, HopRestPlan) else plan_to_dict(plan)
    return plan_from_dict(json.loads(json.dumps(data, default=_default)))


def _default(o: Any) -> Any:
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.bool_):
        return bool(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def write_plan(plan: Plan | PlanFile | HopRestPlan, path: str | Path) -> dict[str, Any]:
    """Write the plan JSON; returns the object written."""
    from hopbot.planner.hoprest_plan import HopRestPlan
    if isinstance(plan, PlanFile):
        data = plan.to_dict()
    elif isinstance(plan, HopRestPlan):
        data = hoprest_to_dict(plan)
    else:
        data = plan_to_dict(plan)
    Path(path).write_text(json.dumps(data, default=_default))
    return data


def _pieces(name: str, ends: str, pieces: list[tuple[float, np.ndarray]]) -> list[dict[str, Any]]:
    return [{"name": name, "duration": float(d), "ends_on": ends, "servo_coeffs": _list(c)}
            for d, c in pieces]


def hoprest_to_dict(p: HopRestPlan) -> dict[str, Any]:
    """A hop-to-rest plan (planner/hoprest_plan.py) as the plan JSON object.

    Its phases are the per-frame servo targets as polynomial pieces through
    every frame's target; its samples are the motion the optimizer's model
    predicts (the landing from the impact, the rest, the push-off, the
    flight); its own figures go to the ``hoprest`` section.
    """
    pr, sol, mg = p.prediction, p.solution, p.margins
    return {
        "format": FORMAT, "version": VERSION, "method": "hoprest",
        "robot": p.robot.to_dict(),
        "obstacle": {"height": p.obstacle.height, "length": p.obstacle.length,
                     "near_edge_x": p.near_edge_x, "margin": mg.clearance},
        "phases": (_pieces("launch", "time", p.pieces["launch"])
                   + _pieces("flight", "touchdown", p.pieces["flight"])
                   + _pieces("stance", "time", p.pieces["stance"])),
        # The servos stand deflected under the robot's weight: the posture is not the
        # targets' (theta is written, not derived).
        "hold": {"servo": _list(p.stand), "theta": _list(p.stand_theta)},
        "stand": {"servo": _list(p.stand), "theta": _list(p.stand_theta)},
        "hoprest": {"frame_rate": p.servo.frame_rate, "rest": p.rest,
                    "liftoff_in_frame": sol.h_lo, "touchdown_in_frame": sol.h_td,
                    "hop_length": sol.values.get("hop"), "peak_drive": sol.peak_use,
                    "phase_drive": sol.values.get("phase_use"),
                    "frames": {"push": sol.layout.n_push, "flight": sol.layout.n_flight,
                               "land": sol.layout.n_land},
                    "margins": {k: getattr(mg, k) for k in mg.__dataclass_fields__},
                    "solver": {"status": sol.status, "seconds": sol.solve_time,
                               "iterations": sol.values.get("iterations")}},
        "samples": {"t": _list(pr.t), "phase": pr.phase.tolist(),
                    **{k: _list(getattr(pr, k)) for k in ("theta", "theta_dot", "theta_ddot",
                                                          "servo", "foot", "cog", "torque",
                                                          "grf")}},
        "checks": [{"name": c.name, "ok": c.ok, "value": c.value, "limit": c.limit,
                    "at_time": c.at_time} for c in p.checks],
    }
