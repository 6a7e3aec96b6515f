"""Flight phase: ballistic COG, joint polynomials, body attitude from momentum.

Given the take-off posture, the flight time and the touchdown posture, the
COG parabola fixes the take-off COG velocity along the jumping angle
(eqs 15, 17); the foot leaves with zero velocity and acceleration and lands
with velocity (k1 X_G', k2 Y_G') and acceleration (k3 X_G'', k4 Y_G'')
(eq 16). Knee and hip follow sextics in the relative angles q1, q2 (eq 22);
the body angle theta3 follows from conservation of the angular momentum
about the COG (eqs 18, 19, 23), and the take-off body rate is corrected by
the iteration of eq 24 until theta3 lands on its desired value. The ankle
servo follows its own sextic between the take-off and touchdown ankle states,
so the massless foot is flat at both ends.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import cumulative_simpson

from hopbot import poly
from hopbot.model import dynamics as dyn
from hopbot.model import joints
from hopbot.model import kinematics as kin
from hopbot.model.robot import Robot

SAMPLE_DT = 5e-4
TOLERANCE = 1e-10
MAX_ITERATIONS = 200


class FlightError(ValueError):
    """The requested flight has no solution (e.g. the COG cannot reach the landing)."""


@dataclass(frozen=True)
class FlightSpec:
    """The free parameters of one flight."""

    duration: float
    takeoff: tuple[float, float, float]
    touchdown: tuple[float, float, float]
    k: tuple[float, float, float, float] = (0.0, 0.2, 0.0, 0.0)
    shape: tuple[float, float, float] = (0.0, 0.0, 0.0)   # ankle, knee, hip sextic c
    cog_vx: float | None = None   # take-off COG speed forward; None: along FG (paper)


@dataclass(frozen=True)
class Flight:
    """A planned flight, sampled from take-off (t = 0) to touchdown (t = T)."""

    spec: FlightSpec
    t: np.ndarray
    theta: np.ndarray
    theta_dot: np.ndarray
    theta_ddot: np.ndarray
    servo: np.ndarray           # servo angles (ankle, knee, hip)
    servo_dot: np.ndarray
    foot: np.ndarray
    foot_vel: np.ndarray
    foot_angle: np.ndarray
    cog: np.ndarray
    torque: np.ndarray
    residual: float
    momentum: float
    body_rate_takeoff: float
    iterations: int
    theta3_error: float
    cog_vel_takeoff: np.ndarray
    coeffs: np.ndarray          # (3, 7) servo-angle sextics in local time
    touchdown_q_dot: np.ndarray  # (5,) flight velocities just before impact

    @property
    def duration(self) -> float:
        return self.spec.duration

    @property
    def landing_x(self) -> float:
        return float(self.foot[-1, 0])


def _accel_rows(robot: Robot, theta: np.ndarray, theta_dot: np.ndarray,
                foot_acc: np.ndarray) -> np.ndarray:
    """theta'' with the COG ballistic, the foot at ``foot_acc`` and d(mu_G)/dt = 0."""
    a = np.vstack([kin.cog_jacobian(robot, theta), dyn.momentum_coefficients(robot, theta)])
    rhs = np.concatenate([
        np.array([0.0, -robot.gravity]) - foot_acc
        - kin.cog_jacobian_dot(robot, theta, theta_dot) @ theta_dot,
        [-dyn.momentum_coefficients_dot(robot, theta, theta_dot) @ theta_dot]])
    return np.linalg.solve(a, rhs)


def takeoff_cog_velocity(robot: Robot, spec: FlightSpec) -> np.ndarray:
    """COG velocity at take-off along the jumping angle (eq 17).

    Y_G rises from its take-off height to the touchdown posture's COG height
    in T_f; the horizontal part follows from the jumping angle FG, or is
    given (``spec.cog_vx``) when the planner decouples the two.
    """
    th_to, th_td, t_f = np.array(spec.takeoff), np.array(spec.touchdown), spec.duration
    y_to, y_td = kin.cog(robot, th_to)[1], kin.cog(robot, th_td)[1]
    vy = (y_td - y_to + 0.5 * robot.gravity * t_f ** 2) / t_f
    if spec.cog_vx is not None:
        return np.array([spec.cog_vx, vy])
    beta = kin.jumping_angle(robot, th_to)
    if not 0.05 < beta < np.pi - 0.05:
        raise FlightError(f"jumping angle {beta:.3f} rad of the take-off posture is too flat")
    return np.array([vy / np.tan(beta), vy])


def _boundary(robot: Robot, spec: FlightSpec, body_rate: float):
    th_to, th_td = np.array(spec.takeoff), np.array(spec.touchdown)
    g = robot.gravity
    v_to = takeoff_cog_velocity(robot, spec)
    # Take-off: foot still (eq 16), body rate given; foot acceleration zero.
    a = np.vstack([kin.cog_jacobian(robot, th_to), [0.0, 0.0, 1.0]])
    thd_to = np.linalg.solve(a, np.append(v_to, body_rate))
    mu = float(dyn.momentum_coefficients(robot, th_to) @ thd_to)
    thdd_to = _accel_rows(robot, th_to, thd_to, np.zeros(2))
    # Touchdown: foot velocity/acceleration proportional to the COG's (eq 16).
    k1, k2, k3, k4 = spec.k
    v_td = v_to + np.array([0.0, -g * spec.duration])
    foot_v = np.array([k1 * v_td[0], k2 * v_td[1]])
    foot_a = np.array([0.0 * k3, -g * k4])
    a = np.vstack([kin.cog_jacobian(robot, th_td), dyn.momentum_coefficients(robot, th_td)])
    thd_td = np.linalg.solve(a, np.append(v_td - foot_v, mu))
    thdd_td = _accel_rows(robot, th_td, thd_td, foot_a)
    return (th_to, thd_to, thdd_to), (th_td, thd_td, thdd_td), mu, v_to, foot_v


def _relative(theta, theta_dot, theta_ddot):
    """q1 = theta2 - theta1, q2 = theta3 - theta2 with derivatives, shape (2, 3)."""
    d = joints.SERVO_FROM_THETA[1:]
    return np.stack([d @ theta, d @ theta_dot, d @ theta_ddot], axis=-1)


def _attitude(robot: Robot, t: np.ndarray, q: np.ndarray, q_dot: np.ndarray,
              mu: float, theta3_0: float):
    """theta3(t) and theta3'(t) from mu_G = const (eq 23)."""
    rel = np.stack([-q[:, 0] - q[:, 1], -q[:, 1], np.zeros_like(t)], axis=-1)
    f = dyn.momentum_coefficients(robot, rel)
    total = f.sum(axis=-1)
    rate = (mu + f[:, 0] * q_dot[:, 0] + (f[:, 0] + f[:, 1]) * q_dot[:, 1]) / total
    theta3 = theta3_0 + cumulative_simpson(rate, x=t, initial=0.0)
    return theta3, rate


def _grid(duration: float, sample_dt: float) -> np.ndarray:
    n = max(int(np.ceil(duration / sample_dt)), 8)
    return np.linspace(0.0, duration, n + 1)


def _coefficients(spec: FlightSpec, start, end) -> np.ndarray:
    """Servo sextics (ankle, knee, hip); ankle = theta1 at both ends (foot flat)."""
    rel0 = _relative(*start)
    rel1 = _relative(*end)
    ankle0 = np.array([start[0][0], start[1][0], start[2][0]])
    ankle1 = np.array([end[0][0], end[1][0], end[2][0]])
    bc0 = np.vstack([ankle0, rel0])
    bc1 = np.vstack([ankle1, rel1])
    return poly.sextic(spec.duration, bc0, bc1, np.array(spec.shape))


def _simulate(robot: Robot, spec: FlightSpec, body_rate: float, t: np.ndarray):
    start, end, mu, v_to, foot_v = _boundary(robot, spec, body_rate)
    coeffs = _coefficients(spec, start, end)
    s, sd = poly.evaluate(coeffs, t), poly.evaluate(coeffs, t, 1)
    theta3, rate3 = _attitude(robot, t, s[:, 1:], sd[:, 1:], mu, spec.takeoff[2])
    return start, end, mu, v_to, foot_v, coeffs, theta3, rate3


def _solve_body_rate(robot: Robot, spec: FlightSpec, t: np.ndarray, iteration: str,
                     rate: float = 0.0):
    """Find the take-off body rate that lands theta3 on its touchdown value.

    ``iteration="paper"`` repeats eq 24 until the tolerance; it converges
    linearly (tens of steps). ``"secant"`` takes one eq-24 step and then
    secant steps on the same residual theta3_td - theta3(T_f).
    """
    target = spec.touchdown[2]
    out = _simulate(robot, spec, rate, t)
    err = target - out[6][-1]
    prev: tuple[float, float] | None = None
    for count in range(1, MAX_ITERATIONS + 1):
        if abs(err) < TOLERANCE or not np.isfinite(err):
            return rate, err, out, count
        if iteration == "secant" and prev is not None and prev[1] != err:
            step = -err * (rate - prev[0]) / (err - prev[1])
        else:
            step = err / spec.duration                                   # eq 24
        prev = (rate, err)
        rate = rate + step
        out = _simulate(robot, spec, rate, t)
        err = target - out[6][-1]
    return rate, err, out, MAX_ITERATIONS


def plan_flight(robot: Robot, spec: FlightSpec, iteration: str = "secant",
                sample_dt: float = SAMPLE_DT, body_rate: float = 0.0) -> Flight:
    """Plan one flight (eqs 15-24), iterating the take-off body rate (eq 24).

    ``body_rate`` is the first guess of the iteration (eq 24 starts at 0).
    """
    if spec.duration <= 0:
        raise FlightError(f"flight time must be positive, got {spec.duration}")
    t = _grid(spec.duration, sample_dt)
    body_rate, err, out, iterations = _solve_body_rate(robot, spec, t, iteration, body_rate)
    if not np.isfinite(err) or abs(err) > 1e-8:
        raise FlightError(f"body attitude iteration (eq 24) did not converge: "
                          f"theta3 misses its touchdown value by {err:.3g} rad")
    return _assemble(robot, spec, t, body_rate, out, err, iterations)


def flight_for_body_rate(robot: Robot, spec: FlightSpec, body_rate: float,
                         sample_dt: float = SAMPLE_DT) -> Flight:
    """One flight for a given take-off body rate, without the eq 24 iteration.

    ``theta3_error`` then says how far theta3 lands from ``spec.touchdown[2]``;
    an optimizer can hold it at zero as an equality constraint instead of
    iterating inside every evaluation.
    """
    if spec.duration <= 0:
        raise FlightError(f"flight time must be positive, got {spec.duration}")
    t = _grid(spec.duration, sample_dt)
    out = _simulate(robot, spec, body_rate, t)
    return _assemble(robot, spec, t, body_rate, out, spec.touchdown[2] - out[6][-1], 0)


def _assemble(robot: Robot, spec: FlightSpec, t: np.ndarray, body_rate: float, out,
              err: float, iterations: int) -> Flight:
    start, end, mu, v_to, foot_v, coeffs, theta3, rate3 = out
    s, sd, sdd = poly.states(coeffs, t)
    q, q_dot, q_ddot = s[:, 1:], sd[:, 1:], sdd[:, 1:]
    theta = np.stack([theta3 - q[:, 0] - q[:, 1], theta3 - q[:, 1], theta3], axis=-1)
    rate = np.stack([rate3 - q_dot[:, 0] - q_dot[:, 1], rate3 - q_dot[:, 1], rate3], axis=-1)
    # theta3'' from differentiating eq 23.
    f = dyn.momentum_coefficients(robot, theta)
    fd = dyn.momentum_coefficients_dot(robot, theta, rate)
    total, total_d = f.sum(-1), fd.sum(-1)
    num_d = (fd[:, 0] * q_dot[:, 0] + f[:, 0] * q_ddot[:, 0]
             + (fd[:, 0] + fd[:, 1]) * q_dot[:, 1] + (f[:, 0] + f[:, 1]) * q_ddot[:, 1])
    acc3 = (num_d - total_d * rate3) / total
    acc = np.stack([acc3 - q_ddot[:, 0] - q_ddot[:, 1], acc3 - q_ddot[:, 1], acc3], axis=-1)
    g = np.array([0.0, -robot.gravity])
    r_g0 = kin.cog(robot, np.array(spec.takeoff))
    cog = r_g0 + v_to * t[:, None] + 0.5 * g * t[:, None] ** 2
    cog_vel = v_to + g * t[:, None]
    foot = cog - kin.cog(robot, theta)
    jg = kin.cog_jacobian(robot, theta)
    foot_vel = cog_vel - np.einsum("nij,nj->ni", jg, rate)
    foot_acc = g - np.einsum("nij,nj->ni", jg, acc) - np.einsum(
        "nij,nj->ni", kin.cog_jacobian_dot(robot, theta, rate), rate)
    torque, residual = dyn.flight_torques(robot, theta, rate, acc, foot_acc)
    q_dot_td = np.concatenate([rate[-1], foot_vel[-1]])
    return Flight(
        spec=spec, t=t, theta=theta, theta_dot=rate, theta_ddot=acc,
        servo=s, servo_dot=sd, foot=foot, foot_vel=foot_vel,
        foot_angle=joints.foot_angle(theta, s), cog=cog, torque=torque,
        residual=float(np.abs(residual).max()), momentum=mu,
        body_rate_takeoff=body_rate, iterations=iterations,
        theta3_error=float(err), cog_vel_takeoff=v_to, coeffs=coeffs,
        touchdown_q_dot=q_dot_td)
