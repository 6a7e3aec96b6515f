"""Stance phase: the foot pinned, sextics in theta from landing to take-off.

For steady consecutive hopping (eq 29) the stance starts in the post-impact
state (theta+, theta'+, theta''+) and ends in the take-off state of the next
flight. Eqs 33-34: the joint torques do not jump at the impact, so theta''+
follows from eq 3 with the torques of the last flight instant. A launch
stance (from standing at rest) uses the same machinery.

Eqs 35-36 would fix the stance time with no ankle moment. With the paper's
postures they have no root (docs/reproduction.md): the ankle must supply a
net moment, carried by the sole. :func:`zero_ankle_residual` is eq 36 as a
function of the stance time so a planner can use it where it has a root.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import simpson

from . import dynamics as dyn
from . import kinematics as kin
from . import poly
from .model import Robot

SAMPLE_DT = 5e-4
SERVO_FROM_THETA = np.array([[1.0, 0.0, 0.0],
                             [-1.0, 1.0, 0.0],
                             [0.0, -1.0, 1.0]])


@dataclass(frozen=True)
class Stance:
    """A planned stance, sampled from its start (t = 0) to lift-off (t = T)."""

    duration: float
    shape: tuple[float, float, float]
    t: np.ndarray
    theta: np.ndarray
    theta_dot: np.ndarray
    theta_ddot: np.ndarray
    servo: np.ndarray
    servo_dot: np.ndarray
    torque: np.ndarray
    grf: np.ndarray
    cog: np.ndarray
    coeffs: np.ndarray        # (3, 7) servo-angle sextics in local time


State = tuple[np.ndarray, np.ndarray, np.ndarray]


def post_impact_state(robot: Robot, theta: np.ndarray, q_dot_minus: np.ndarray,
                      torque_minus: np.ndarray) -> State:
    """theta+, theta'+ (eqs 30-32) and theta''+ (eqs 33-34)."""
    q_plus = dyn.impact(robot, theta, q_dot_minus)
    thd = q_plus[:3]
    torque = np.array([0.0, torque_minus[1], torque_minus[2]])
    thdd = dyn.stance_forward(robot, theta, thd, torque)
    return np.asarray(theta, float), thd, thdd


def plan_stance(robot: Robot, start: State, end: State, duration: float,
                shape: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> Stance:
    """Sextic stance trajectories theta_i(t) (eq 29) with torques and GRF."""
    if duration <= 0:
        raise ValueError(f"stance time must be positive, got {duration}")
    bc0 = np.stack(start, axis=-1)
    bc1 = np.stack(end, axis=-1)
    theta_coeffs = poly.sextic(duration, bc0, bc1, np.asarray(shape, float))
    n = max(int(np.ceil(duration / SAMPLE_DT)), 8)
    t = np.linspace(0.0, duration, n + 1)
    th, thd, thdd = poly.states(theta_coeffs, t)
    torque = dyn.stance_torques(robot, th, thd, thdd)
    grf = dyn.stance_grf(robot, th, thd, thdd)
    return Stance(
        duration=float(duration), shape=tuple(float(s) for s in shape), t=t,
        theta=th, theta_dot=thd, theta_ddot=thdd,
        servo=th @ SERVO_FROM_THETA.T, servo_dot=thd @ SERVO_FROM_THETA.T,
        torque=torque, grf=grf, cog=kin.cog(robot, th),
        coeffs=SERVO_FROM_THETA @ theta_coeffs)


def zero_ankle_residual(robot: Robot, stance: Stance) -> float:
    """Eq 36 residual: mu_F(T) - mu_F(0) + M g int X_G dt (zero iff no net ankle moment).

    From eq 3, d(mu_F)/dt = -M g X_G - tau_F for the pinned foot, so the
    residual equals -int tau_F dt, the net ankle moment the stance needs.
    """
    mu = dyn.angular_momentum_foot(robot, stance.theta, stance.theta_dot)
    weight = robot.total_mass * robot.gravity
    return float(mu[-1] - mu[0] + weight * simpson(stance.cog[:, 0], x=stance.t))
