"""Limits of a plan: servo torque and speed, joint ranges, contact, clearance.

Every check returns a :class:`Check` (name, ok, value, limit, at_time) so a
plan carries the evidence that it is executable, and a failed one names the
limit, its value and when it is broken.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hopbot.model import kinematics as kin
from hopbot.model.robot import JOINTS, Robot

GRF_TOL = 1e-6
# m: a clearance or footing margin met to within this counts as met. The planner
# places the paper-mode obstacle exactly on its 5 mm margins, and the sums that
# compare with them round by ~1e-10 m; 1e-9 m (a nanometre) is far below anything
# the robot or the sampling can resolve.
MARGIN_TOL = 1e-9


@dataclass(frozen=True)
class Obstacle:
    """A box on the ground: near edge at x = near_edge_x from the take-off foot."""

    height: float
    length: float
    near_edge_x: float

    @property
    def far_edge_x(self) -> float:
        return self.near_edge_x + self.length


@dataclass(frozen=True)
class Check:
    name: str
    ok: bool
    value: float
    limit: float
    at_time: float | None

    def describe(self) -> str:
        when = "" if self.at_time is None else f" at t = {self.at_time:.4f} s"
        return f"{self.name}: {self.value:.4g} against limit {self.limit:.4g}{when}"


def segment_clearance(a: np.ndarray, b: np.ndarray, obstacle: Obstacle) -> np.ndarray:
    """Signed clearance of segments a->b (arrays (..., 2)) from the obstacle box.

    Positive: the Euclidean gap. Negative: how deep the segment dips below the
    obstacle's top over its span (it passes through the box).
    """
    x0, x1, h = obstacle.near_edge_x, obstacle.far_edge_x, obstacle.height
    ax, ay, bx, by = a[..., 0], a[..., 1], b[..., 0], b[..., 1]
    lo, hi = np.minimum(ax, bx), np.maximum(ax, bx)
    s0, s1 = np.maximum(x0, lo), np.minimum(x1, hi)
    overlap = s0 <= s1
    dx = bx - ax
    safe = np.where(np.abs(dx) < 1e-15, 1.0, dx)

    def y_at(x):
        return np.where(np.abs(dx) < 1e-15, np.minimum(ay, by), ay + (x - ax) / safe * (by - ay))

    gap_over = np.minimum(y_at(s0), y_at(s1)) - h

    def point_box(px, py):
        ddx = np.maximum.reduce([x0 - px, np.zeros_like(px), px - x1])
        ddy = np.maximum(py - h, 0.0)
        inside = (ddx == 0) & (py <= h)
        depth = np.minimum.reduce([px - x0, x1 - px, h - py])
        return np.where(inside, -depth, np.hypot(ddx, ddy))

    def corner(cx):
        vx, vy = bx - ax, by - ay
        den = np.maximum(vx * vx + vy * vy, 1e-30)
        u = np.clip(((cx - ax) * vx + (h - ay) * vy) / den, 0.0, 1.0)
        return np.hypot(ax + u * vx - cx, ay + u * vy - h)

    euclid = np.minimum.reduce([point_box(ax, ay), point_box(bx, by), corner(x0), corner(x1)])
    return np.where(overlap & (gap_over <= 0), gap_over, euclid)


def body_segments(robot: Robot, theta: np.ndarray, foot: np.ndarray,
                  foot_angle: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """The robot's outline as segments: sole, lower leg, upper leg, body."""
    pts = kin.joints(robot, theta, foot)
    heel_toe = kin.sole(robot, foot, foot_angle)
    return {"sole": (heel_toe[..., 0, :], heel_toe[..., 1, :]),
            "lower_leg": (pts[..., 0, :], pts[..., 1, :]),
            "upper_leg": (pts[..., 1, :], pts[..., 2, :]),
            "body": (pts[..., 2, :], pts[..., 3, :])}


def _worst(t: np.ndarray, excess: np.ndarray) -> tuple[float, float]:
    i = int(np.argmax(excess))
    return float(excess[i]), float(t[i])


def servo_checks(robot: Robot, t: np.ndarray, servo: np.ndarray, servo_dot: np.ndarray,
                 torque: np.ndarray) -> list[Check]:
    """Torque, speed and range of each joint's servo (the box, limit by limit)."""
    out = []
    stall, speed = robot.servo.stall_torque, robot.servo.no_load_speed
    for j, name in enumerate(JOINTS):
        i = int(np.argmax(np.abs(torque[:, j])))
        out.append(Check(f"torque_{name}", bool(abs(torque[i, j]) <= stall),
                         float(abs(torque[i, j])), stall, float(t[i])))
        i = int(np.argmax(np.abs(servo_dot[:, j])))
        out.append(Check(f"speed_{name}", bool(abs(servo_dot[i, j]) <= speed),
                         float(abs(servo_dot[i, j])), speed, float(t[i])))
        i, k = int(np.argmin(servo[:, j])), int(np.argmax(servo[:, j]))
        lo, hi = robot.range_min[j], robot.range_max[j]
        out.append(Check(f"range_{name}_min", bool(servo[i, j] >= lo), float(servo[i, j]), lo,
                         float(t[i])))
        out.append(Check(f"range_{name}_max", bool(servo[k, j] <= hi), float(servo[k, j]), hi,
                         float(t[k])))
    return out


def _line_use(robot: Robot, servo_dot: np.ndarray, torque: np.ndarray) -> np.ndarray:
    # Gamma_s is the joint's torque on the servo: the servo's own is -Gamma_s.
    return robot.servo.use(servo_dot, -np.asarray(torque, float), "line")


def motor_line_use(robot: Robot, servo_dot: np.ndarray, torque: np.ndarray) -> np.ndarray:
    """Peak use of each servo's DC-motor torque-speed line (``Servo.use``, form "line").

    A DC motor delivering power (its torque on the joint, -Gamma, and its
    speed of one sign) reaches |tau| / stall + |omega| / no-load <= 1; braking,
    only the box applies. Returns the largest use per joint (ankle, knee,
    hip); docs/closed-loop.md, finding 5. A limit of the planner only when
    the robot's ``[servo] limit`` is "line".
    """
    return _line_use(robot, servo_dot, torque).max(axis=0)


def line_checks(robot: Robot, t: np.ndarray, servo_dot: np.ndarray,
                torque: np.ndarray) -> list[Check]:
    """Each servo within its torque-speed line (use <= 1)."""
    use = _line_use(robot, servo_dot, torque)
    out = []
    for j, name in enumerate(JOINTS):
        i = int(np.argmax(use[:, j]))
        out.append(Check(f"line_{name}", bool(use[i, j] <= 1.0), float(use[i, j]), 1.0,
                         float(t[i])))
    return out


def contact_checks(robot: Robot, t: np.ndarray, grf: np.ndarray, ankle: np.ndarray,
                   prefix: str = "") -> list[Check]:
    """GRF normal >= 0, friction cone, centre of pressure inside the sole.

    The massless foot carries the ankle moment: the CoP sits at -tau_F / N
    from the ankle, so it lies on the sole iff -toe N <= tau_F <= heel N.
    """
    n, f = grf[:, 1], grf[:, 0]
    i = int(np.argmin(n))
    out = [Check(f"{prefix}grf_normal", bool(n[i] >= -GRF_TOL), float(n[i]), 0.0, float(t[i]))]
    slip, at = _worst(t, np.abs(f) - robot.friction * n)
    out.append(Check(f"{prefix}friction", bool(slip <= GRF_TOL), slip, 0.0, at))
    cop, at = _worst(t, np.maximum(-ankle - robot.toe * n, ankle - robot.heel * n))
    out.append(Check(f"{prefix}centre_of_pressure", bool(cop <= GRF_TOL), cop, 0.0, at))
    return out


def clearance_checks(robot: Robot, t: np.ndarray, theta: np.ndarray, foot: np.ndarray,
                     foot_angle: np.ndarray, obstacle: Obstacle, margin: float) -> list[Check]:
    """Every segment clears the obstacle by ``margin`` and stays above the ground.

    Compared with a tolerance of :data:`MARGIN_TOL` (1e-9 m): a segment exactly
    ``margin`` away passes, though its float sum rounds either way.
    """
    out = []
    segs = body_segments(robot, theta, foot, foot_angle)
    for name, (a, b) in segs.items():
        c = segment_clearance(a, b, obstacle)
        i = int(np.argmin(c))
        out.append(Check(f"clearance_{name}", bool(c[i] >= margin - MARGIN_TOL), float(c[i]),
                         margin, float(t[i])))
    inner = slice(1, -1)
    low = np.minimum.reduce([segs["sole"][0][inner, 1], segs["sole"][1][inner, 1],
                             segs["upper_leg"][0][inner, 1]])
    i = int(np.argmin(low))
    out.append(Check("ground_clearance", bool(low[i] >= -1e-9), float(low[i]), 0.0,
                     float(t[inner][i])))
    return out


def footing_checks(robot: Robot, obstacle: Obstacle, landing_x: float,
                   margin: float) -> list[Check]:
    """Take-off toe before the obstacle and landing heel beyond it, each by ``margin``.

    Compared with a tolerance of :data:`MARGIN_TOL` (1e-9 m): paper mode puts
    the obstacle exactly ``margin`` from the toe, which must pass
    (``takeoff_before_obstacle: 0.05 against limit 0.05``).
    """
    toe = robot.toe
    heel_land = landing_x - robot.heel
    return [
        Check("takeoff_before_obstacle",
              bool(toe + margin <= obstacle.near_edge_x + MARGIN_TOL),
              toe, obstacle.near_edge_x - margin, 0.0),
        Check("landing_beyond_obstacle",
              bool(heel_land >= obstacle.far_edge_x + margin - MARGIN_TOL),
              heel_land, obstacle.far_edge_x + margin, None),
    ]
