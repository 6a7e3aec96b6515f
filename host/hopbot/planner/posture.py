"""Take-off posture from the inertia matching ellipsoid (eqs 4-13).

Q(theta) = B_s^-1 [J^T + D_s J# / m_l]                              (eq 5)
J# = W^-1 J^T (J W^-1 J^T)^-1 (weighted pseudo-inverse, 2x3 J)
DM_IM = [P^T Q^T L^-2 Q P]^-1                                       (eq 12)
and eq 13 maximizes DM_IM over the posture with the jumping angle (the
direction of FG) fixed and theta3 held in a band around pi/2. The reported
inertia matching A_IM = sqrt(DM_IM) is the largest force along P that unit
normalized torques produce (eq 11), in N.

The paper does not say which point is the end effector, what the load is
or what W is; :class:`Interpretation` holds the choice (docs/design.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from hopbot.model import dynamics as dyn
from hopbot.model import joints
from hopbot.model import kinematics as kin
from hopbot.model.robot import Robot


class PostureError(ValueError):
    """No take-off posture meets the jumping angle inside the joint ranges."""


@dataclass(frozen=True)
class Interpretation:
    """How eq 5 is read: end effector ('cog' or 'hip'), weight ('inertia' or 'identity')."""

    end_effector: str = "cog"
    weight: str = "inertia"

    def __post_init__(self) -> None:
        if self.end_effector not in ("cog", "hip"):
            raise ValueError(f"end effector must be 'cog' or 'hip', got {self.end_effector!r}")
        if self.weight not in ("inertia", "identity"):
            raise ValueError(f"weight must be 'inertia' or 'identity', got {self.weight!r}")


@dataclass(frozen=True)
class Posture:
    theta: tuple[float, float, float]
    inertia_matching: float          # A_IM = sqrt(DM_IM), N
    jumping_angle: float
    interpretation: Interpretation


def _jacobian_and_load(robot: Robot, theta: np.ndarray, interp: Interpretation):
    if interp.end_effector == "cog":
        return kin.cog_jacobian(robot, theta), robot.total_mass
    return kin.point_jacobian(theta, kin.hip_arms(robot)), robot.masses[2]


def matching_matrix(robot: Robot, theta: np.ndarray,
                    interp: Interpretation = Interpretation()) -> np.ndarray:
    """Q(theta) of eq 5, shape (..., 3, 2)."""
    theta = np.asarray(theta, float)
    j, load = _jacobian_and_load(robot, theta, interp)
    d = dyn.stance_mass(robot, theta)
    w_inv = np.linalg.inv(d) if interp.weight == "inertia" else np.broadcast_to(np.eye(3), d.shape)
    jt = np.swapaxes(j, -1, -2)
    j_pinv = w_inv @ jt @ np.linalg.inv(j @ w_inv @ jt)
    return dyn.B_S_INV @ (jt + d @ j_pinv / load)


def directional_manipulability(robot: Robot, theta: np.ndarray, direction: np.ndarray,
                               interp: Interpretation = Interpretation()) -> np.ndarray:
    """DM_IM of eq 12 along ``direction`` (unit 2-vectors, broadcast), N^2."""
    qp = np.einsum("...ij,...j->...i", matching_matrix(robot, theta, interp),
                   np.asarray(direction, float))
    scaled = qp / robot.servo.stall_torque
    return 1.0 / np.einsum("...i,...i->...", scaled, scaled)


def inertia_matching(robot: Robot, theta: np.ndarray, direction: np.ndarray,
                     interp: Interpretation = Interpretation()) -> np.ndarray:
    """A_IM = sqrt(DM_IM), the IME radius along the direction (eq 11), N."""
    return np.sqrt(directional_manipulability(robot, theta, direction, interp))


def solve_theta2(robot: Robot, theta1: np.ndarray, theta3: np.ndarray,
                 jump: float, grid: int = 721) -> np.ndarray:
    """theta2 giving jumping angle ``jump`` for each (theta1, theta3), NaN if none.

    The root nearest the knee range's middle is taken; roots outside the knee
    and hip ranges are discarded.
    """
    theta1, theta3 = np.broadcast_arrays(np.asarray(theta1, float), np.asarray(theta3, float))
    knee = np.linspace(robot.range_min[1], robot.range_max[1], grid)
    th = np.stack(np.broadcast_arrays(theta1[..., None], theta1[..., None] + knee,
                                      theta3[..., None]), axis=-1)
    resid = np.angle(np.exp(1j * (kin.jumping_angle(robot, th) - jump)))
    crossing = (np.sign(resid[..., :-1]) != np.sign(resid[..., 1:])) & (
        np.abs(resid[..., :-1] - resid[..., 1:]) < 1.0)
    frac = resid[..., :-1] / np.where(crossing, resid[..., :-1] - resid[..., 1:], 1.0)
    root = knee[:-1] + frac * (knee[1] - knee[0])
    theta2 = theta1[..., None] + root
    hip = theta3[..., None] - theta2
    ok = crossing & (hip >= robot.range_min[2]) & (hip <= robot.range_max[2])
    mid = 0.5 * (robot.range_min[1] + robot.range_max[1])
    score = np.where(ok, np.abs(root - mid), np.inf)
    best = np.argmin(score, axis=-1)
    pick = np.take_along_axis(theta2, best[..., None], axis=-1)[..., 0]
    return np.where(np.isfinite(np.take_along_axis(score, best[..., None], -1)[..., 0]),
                    pick, np.nan)


def sweep(robot: Robot, jump: float, theta1: np.ndarray, theta3: np.ndarray,
          interp: Interpretation = Interpretation()) -> tuple[np.ndarray, np.ndarray]:
    """theta2 and A_IM over a (theta1, theta3) grid at a fixed jumping angle (Fig 7)."""
    t1, t3 = np.meshgrid(theta1, theta3, indexing="ij")
    t2 = solve_theta2(robot, t1, t3, jump)
    th = np.stack([t1, np.nan_to_num(t2, nan=t1 + 0.5), t3], axis=-1)
    p = np.array([np.cos(jump), np.sin(jump)])
    a = inertia_matching(robot, th, p, interp)
    return t2, np.where(np.isfinite(t2), a, np.nan)


def optimize_takeoff(robot: Robot, jump: float, band: float = 0.1,
                     interp: Interpretation = Interpretation()) -> Posture:
    """Eq 13: maximize DM_IM at jumping angle ``jump`` with |theta3 - pi/2| <= band.

    A vectorized grid over (theta1, theta3), theta2 re-solved for the jumping
    angle, then SLSQP on (theta1, theta2, theta3) with the equality constraint.
    """
    lo1, hi1 = robot.range_min[0], robot.range_max[0]
    theta1 = np.linspace(lo1, hi1, 141)
    theta3 = np.linspace(np.pi / 2 - band, np.pi / 2 + band, 9)
    t2, a = sweep(robot, jump, theta1, theta3, interp)
    if not np.isfinite(a).any():
        raise PostureError(
            f"no take-off posture has jumping angle {jump:.3f} rad within the joint ranges")
    i, k = np.unravel_index(np.nanargmax(a), a.shape)
    x0 = np.array([theta1[i], t2[i, k], theta3[k]])
    p = np.array([np.cos(jump), np.sin(jump)])

    def objective(x: np.ndarray) -> float:
        return -float(directional_manipulability(robot, x, p, interp)) / 100.0

    lo = np.array([lo1, -np.inf, np.pi / 2 - band])
    hi = np.array([hi1, np.inf, np.pi / 2 + band])
    servo_lo, servo_hi = robot.range_min, robot.range_max
    cons = [
        {"type": "eq",
         "fun": lambda x: np.angle(np.exp(1j * (kin.jumping_angle(robot, x) - jump)))},
        {"type": "ineq", "fun": lambda x: joints.servo_angles(x) - servo_lo},
        {"type": "ineq", "fun": lambda x: servo_hi - joints.servo_angles(x)},
    ]
    res = minimize(objective, x0, method="SLSQP", constraints=cons,
                   bounds=list(zip(lo, hi)), options={"ftol": 1e-12, "maxiter": 200})
    x = res.x if res.success and -res.fun >= -objective(x0) - 1e-9 else x0
    return Posture(theta=tuple(float(v) for v in x),
                   inertia_matching=float(inertia_matching(robot, x, p, interp)),
                   jumping_angle=float(jump), interpretation=interp)
