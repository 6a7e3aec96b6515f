"""The robot description: segments, servo, joint ranges, foot and ground.

The robot is the paper's planar one-legged hopper (Fig. 1, Table 1): a
massless foot F, lower leg F->K, upper leg K->H and upper body from H.
Descriptions are TOML files; the embedded default is Table 1 with GWS S777
servos. Every value is validated on load and a bad one raises
:class:`RobotConfigError` naming its key.
"""

from __future__ import annotations

import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, fields, replace
from functools import cached_property
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from hopbot.model.servo import KINDS, LIMIT_FORMS, Servo, ServoCalibration

SEGMENTS = ("lower_leg", "upper_leg", "body")
JOINTS = ("ankle", "knee", "hip")
# The TOML keys are the dataclasses' fields: [servo] all of Servo's but its
# calibration, which is the per-joint [calibration] tables. A file may give
# the no-load speed under its older name, max_speed.
SERVO_KEYS = tuple(f.name for f in fields(Servo) if f.name != "calibration")
CALIBRATION_KEYS = tuple(f.name for f in fields(ServoCalibration))


class RobotConfigError(ValueError):
    """A robot description is missing a value or holds a non-physical one."""


@dataclass(frozen=True)
class Segment:
    """One rigid link (Table 1 row): l_i, alpha_i, m_i, I_i."""

    length: float
    com_ratio: float
    mass: float
    inertia: float


@dataclass(frozen=True)
class JointRange:
    """Allowed servo angle of one joint, rad."""

    min: float
    max: float


@dataclass(frozen=True)
class Robot:
    """A validated robot description. SI units, radians."""

    name: str
    segments: tuple[Segment, Segment, Segment]
    servo: Servo
    joint_ranges: tuple[JointRange, JointRange, JointRange]
    toe: float
    heel: float
    friction: float
    gravity: float

    @cached_property
    def lengths(self) -> np.ndarray:
        return np.array([s.length for s in self.segments])

    @cached_property
    def masses(self) -> np.ndarray:
        return np.array([s.mass for s in self.segments])

    @cached_property
    def inertias(self) -> np.ndarray:
        return np.array([s.inertia for s in self.segments])

    @cached_property
    def total_mass(self) -> float:
        return float(self.masses.sum())

    @cached_property
    def com_arms(self) -> np.ndarray:
        """A[i, j]: G_i = F + sum_j A[i, j] u(theta_j), u = (cos, sin)."""
        l1, l2, l3 = self.lengths
        a1, a2, a3 = (s.com_ratio for s in self.segments)
        return np.array([[a1 * l1, 0.0, 0.0],
                         [l1, a2 * l2, 0.0],
                         [l1, l2, a3 * l3]])

    @cached_property
    def cog_arms(self) -> np.ndarray:
        """c_j: R_G = F + sum_j c_j u(theta_j)."""
        return self.masses @ self.com_arms / self.total_mass

    @cached_property
    def mass_products(self) -> np.ndarray:
        """P[j, k] = sum_i m_i A[i, j] A[i, k] (the mass matrix's cos terms)."""
        a = self.com_arms
        return a.T @ (self.masses[:, None] * a)

    @cached_property
    def range_min(self) -> np.ndarray:
        return np.array([r.min for r in self.joint_ranges])

    @cached_property
    def range_max(self) -> np.ndarray:
        return np.array([r.max for r in self.joint_ranges])

    def scaled(self, mass: float | Sequence[float] = 1.0,
               inertia: float | Sequence[float] = 1.0) -> "Robot":
        """The same robot with masses and inertias scaled, all alike or per segment
        (lower leg, upper leg, body): the perturbed robots of the Monte Carlo."""
        n = len(self.segments)
        ms, js = np.broadcast_to(mass, n), np.broadcast_to(inertia, n)
        segs = tuple(replace(s, mass=s.mass * float(m), inertia=s.inertia * float(j))
                     for s, m, j in zip(self.segments, ms, js))
        return replace(self, segments=segs)

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "name": self.name,
            "segments": {n: {"length": s.length, "com_ratio": s.com_ratio,
                             "mass": s.mass, "inertia": s.inertia}
                         for n, s in zip(SEGMENTS, self.segments)},
            "servo": {k: getattr(self.servo, k) for k in SERVO_KEYS},
            "joints": {n: {"min": r.min, "max": r.max}
                       for n, r in zip(JOINTS, self.joint_ranges)},
            "foot": {"toe": self.toe, "heel": self.heel},
            "ground": {"friction": self.friction, "gravity": self.gravity},
        }
        out["calibration"] = {n: {k: getattr(c, k) for k in CALIBRATION_KEYS}
                              for n, c in zip(JOINTS, self.servo.calibration)}
        return out


def _table(data: dict[str, Any], key: str, path: str) -> dict[str, Any]:
    if key not in data:
        raise RobotConfigError(f"missing table [{path}{key}]")
    value = data[key]
    if not isinstance(value, dict):
        raise RobotConfigError(f"[{path}{key}] must be a table")
    return value


def _number(data: dict[str, Any], key: str, path: str, *, lo: float | None = None,
            hi: float | None = None, lo_open: bool = True,
            hi_open: bool = True) -> float:
    name = f"{path}{key}"
    if key not in data:
        raise RobotConfigError(f"missing value '{name}'")
    value = data[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise RobotConfigError(f"'{name}' must be a number, got {value!r}")
    value = float(value)
    if not np.isfinite(value):
        raise RobotConfigError(f"'{name}' must be finite, got {value}")
    if lo is not None and (value <= lo if lo_open else value < lo):
        bound = ">" if lo_open else ">="
        raise RobotConfigError(f"'{name}' = {value} is not physical: must be {bound} {lo}")
    if hi is not None and (value >= hi if hi_open else value > hi):
        bound = "<" if hi_open else "<="
        raise RobotConfigError(f"'{name}' = {value} is not physical: must be {bound} {hi}")
    return value


def _reject_unknown(data: dict[str, Any], allowed: set[str], path: str) -> None:
    unknown = sorted(set(data) - allowed)
    if unknown:
        raise RobotConfigError(
            f"unknown key '{path}{unknown[0]}' (allowed here: {', '.join(sorted(allowed))})")


def _choice(data: dict[str, Any], key: str, path: str, choices: tuple[str, ...]) -> str:
    value = data[key]
    if value not in choices:
        raise RobotConfigError(f"'{path}{key}' must be one of {', '.join(choices)}, "
                               f"got {value!r}")
    return value


def _servo(data: dict[str, Any], calibration: tuple[ServoCalibration, ...]) -> Servo:
    """The [servo] table: the rating is required, the drive train defaults to the S777's."""
    table, path = _table(data, "servo", ""), "servo."
    if "kd" in table:
        # The closed loop's servo had a derivative gain before the one law
        # (docs/design.md, "Servo"): say why it is gone rather than "unknown".
        raise RobotConfigError("'servo.kd' is no longer a servo value: an analog servo's "
                               "damping is its motor's back-EMF, 'servo.damping' "
                               "(docs/design.md, \"Servo\"); remove the key")
    _reject_unknown(table, {*SERVO_KEYS, "max_speed"}, path)
    speed_key = "no_load_speed"
    if "max_speed" in table:
        if speed_key in table:
            raise RobotConfigError("'servo.max_speed' is the older name of "
                                   "'servo.no_load_speed': give one of them")
        speed_key = "max_speed"
    given: dict[str, Any] = {}
    # Every drive-train value is a magnitude; (key, whether 0 itself is refused).
    for key, lo_open in (("damping", False), ("rotor_inertia", False), ("friction", False),
                         ("kp", True), ("derivative_gain", False), ("deadband_us", False),
                         ("frame_rate", True)):
        if key in table:
            given[key] = _number(table, key, path, lo=0.0, lo_open=lo_open)
    for key, choices in (("limit", LIMIT_FORMS), ("kind", KINDS)):
        if key in table:
            given[key] = _choice(table, key, path, choices)
    return Servo(stall_torque=_number(table, "stall_torque", path, lo=0.0),
                 no_load_speed=_number(table, speed_key, path, lo=0.0),
                 calibration=calibration, **given)


def _calibration(data: dict[str, Any]) -> tuple[ServoCalibration, ...]:
    table = _table(data, "calibration", "")
    _reject_unknown(table, set(JOINTS), "calibration.")
    out = []
    for joint in JOINTS:
        entry = _table(table, joint, "calibration.")
        path = f"calibration.{joint}."
        _reject_unknown(entry, set(CALIBRATION_KEYS), path)
        direction = entry.get("direction")
        if direction not in (1, -1) or isinstance(direction, bool):
            raise RobotConfigError(f"'{path}direction' must be 1 or -1, got {direction!r}")
        lo = _number(entry, "min_us", path, lo=0.0)
        hi = _number(entry, "max_us", path, lo=0.0)
        if hi <= lo:
            raise RobotConfigError(f"'{path}max_us' = {hi} must exceed '{path}min_us' = {lo}")
        neutral = _number(entry, "neutral_us", path, lo=lo, hi=hi,
                          lo_open=False, hi_open=False)
        out.append(ServoCalibration(
            neutral_us=neutral,
            us_per_rad=_number(entry, "us_per_rad", path, lo=0.0),
            direction=int(direction),
            zero_angle=_number(entry, "zero_angle", path),
            min_us=lo, max_us=hi))
    return tuple(out)


def robot_from_dict(data: dict[str, Any]) -> Robot:
    """Validate a parsed description and build a :class:`Robot`."""
    _reject_unknown(data, {"name", "segments", "servo", "joints", "foot",
                           "ground", "calibration"}, "")
    name = data.get("name", "robot")
    if not isinstance(name, str):
        raise RobotConfigError("'name' must be a string")
    seg_table = _table(data, "segments", "")
    _reject_unknown(seg_table, set(SEGMENTS), "segments.")
    segments = []
    for seg in SEGMENTS:
        entry = _table(seg_table, seg, "segments.")
        path = f"segments.{seg}."
        _reject_unknown(entry, {"length", "com_ratio", "mass", "inertia"}, path)
        segments.append(Segment(
            length=_number(entry, "length", path, lo=0.0),
            com_ratio=_number(entry, "com_ratio", path, lo=0.0, hi=1.0),
            mass=_number(entry, "mass", path, lo=0.0),
            inertia=_number(entry, "inertia", path, lo=0.0)))
    joints = _table(data, "joints", "")
    _reject_unknown(joints, set(JOINTS), "joints.")
    ranges = []
    for joint in JOINTS:
        entry = _table(joints, joint, "joints.")
        path = f"joints.{joint}."
        _reject_unknown(entry, {"min", "max"}, path)
        lo = _number(entry, "min", path, lo=-np.pi, hi=np.pi, lo_open=False, hi_open=False)
        hi = _number(entry, "max", path, lo=-np.pi, hi=np.pi, lo_open=False, hi_open=False)
        if hi <= lo:
            raise RobotConfigError(f"'{path}max' = {hi} must exceed '{path}min' = {lo}")
        ranges.append(JointRange(lo, hi))
    foot = _table(data, "foot", "")
    _reject_unknown(foot, {"toe", "heel"}, "foot.")
    ground = _table(data, "ground", "")
    _reject_unknown(ground, {"friction", "gravity"}, "ground.")
    return Robot(
        name=name,
        segments=tuple(segments),  # type: ignore[arg-type]
        servo=_servo(data, _calibration(data)),
        joint_ranges=tuple(ranges),  # type: ignore[arg-type]
        toe=_number(foot, "toe", "foot.", lo=0.0, lo_open=False),
        heel=_number(foot, "heel", "foot.", lo=0.0, lo_open=False),
        friction=_number(ground, "friction", "ground.", lo=0.0),
        gravity=_number(ground, "gravity", "ground.", lo=0.0),
    )


def default_robot_text() -> str:
    return resources.files("hopbot").joinpath("data/default_robot.toml").read_text()


def load_robot(path: str | Path | None = None) -> Robot:
    """Load a robot TOML (the embedded default when ``path`` is None)."""
    if path is None:
        text, where = default_robot_text(), "embedded default robot"
    else:
        where = str(path)
        try:
            text = Path(path).read_text()
        except OSError as exc:
            raise RobotConfigError(f"cannot read robot file {where}: {exc.strerror}") from exc
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise RobotConfigError(f"{where} is not valid TOML: {exc}") from exc
    try:
        return robot_from_dict(data)
    except RobotConfigError as exc:
        raise RobotConfigError(f"{where}: {exc}") from exc
