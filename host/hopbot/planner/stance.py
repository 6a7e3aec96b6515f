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

from hopbot import poly
from hopbot.model import dynamics as dyn
from hopbot.model import joints
from hopbot.model import kinematics as kin
from hopbot.model.robot import Robot

SAMPLE_DT = 5e-4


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
    coeffs: np.ndarray        # (segments, 3, 7) servo-angle sextics in local time
    durations: tuple[float, ...] = ()   # of the segments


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
    return plan_stance_segments(robot, [start, end], [duration], [shape])


def plan_stance_segments(robot: Robot, states: list[State], durations: list[float],
                         shapes: list[tuple[float, float, float]] | np.ndarray,
                         sample_dt: float = SAMPLE_DT, nodes: int | None = None) -> Stance:
    """Stance as consecutive sextics (eq 29) through knot states, C2 at the knots.

    ``states`` has one (theta, theta', theta'') per knot, the first the
    stance start and the last the take-off; segment i joins knots i and i+1
    in ``durations[i]`` with shape coefficient ``shapes[i]``.
    """
    if len(states) != len(durations) + 1 or len(shapes) != len(durations):
        raise ValueError("a stance needs one more knot state than segments")
    if min(durations) <= 0:
        raise ValueError(f"stance segment times must be positive, got {list(durations)}")
    coeffs, ts, parts = [], [], []
    t0 = 0.0
    for i, (d, c) in enumerate(zip(durations, shapes)):
        tc = poly.sextic(d, np.stack(states[i], axis=-1), np.stack(states[i + 1], axis=-1),
                         np.asarray(c, float))
        if nodes is None:
            n = max(int(np.ceil(d / sample_dt)), 8)
            local = np.linspace(0.0, d, n + 1)
        else:
            local = 0.5 * d * (1.0 - np.cos(np.linspace(0.0, np.pi, nodes + 1)))
        local = local[(1 if i else 0):]
        parts.append(poly.states(tc, local))
        ts.append(t0 + local)
        coeffs.append(joints.SERVO_FROM_THETA @ tc)
        t0 += d
    th, thd, thdd = (np.concatenate([p[k] for p in parts]) for k in range(3))
    shape0 = tuple(float(v) for v in np.asarray(shapes[0], float))
    return Stance(
        duration=float(t0), shape=shape0, t=np.concatenate(ts),
        theta=th, theta_dot=thd, theta_ddot=thdd,
        servo=th @ joints.SERVO_FROM_THETA.T, servo_dot=thd @ joints.SERVO_FROM_THETA.T,
        torque=dyn.stance_torques(robot, th, thd, thdd),
        grf=dyn.stance_grf(robot, th, thd, thdd), cog=kin.cog(robot, th),
        coeffs=np.stack(coeffs), durations=tuple(float(d) for d in durations))


def zero_ankle_residual(robot: Robot, stance: Stance) -> float:
    """Eq 36 residual: mu_F(T) - mu_F(0) + M g int X_G dt (zero iff no net ankle moment).

    From eq 3, d(mu_F)/dt = -M g X_G - tau_F for the pinned foot, so the
    residual equals -int tau_F dt, the net ankle moment the stance needs.
    """
    mu = dyn.angular_momentum_foot(robot, stance.theta, stance.theta_dot)
    weight = robot.total_mass * robot.gravity
    return float(mu[-1] - mu[0] + weight * simpson(stance.cog[:, 0], x=stance.t))
