"""Equations of motion in stance (eq 3) and flight, the impact map (eqs 30-34).

Stance: q_s = theta, foot pinned at the origin,
    D_s theta'' + H_s theta' + G_s = B_s Gamma_s                      (eq 3)
Flight: q_f = (theta1, theta2, theta3, X_F, Y_F), massless foot, so the ankle
torque tau_F is zero and D_f q'' + H_f q' + G_f = S Gamma with S = [B_s; 0].

With absolute angles the mass matrix is D_jk = P_jk cos(theta_j - theta_k)
+ I_j delta_jk and the Christoffel Coriolis matrix is exactly
H_jk = P_jk sin(theta_j - theta_k) theta'_k, so D' - 2H is skew.
All functions are vectorized over leading axes.
"""

from __future__ import annotations

import numpy as np

from hopbot.model import kinematics as kin
from hopbot.model.robot import Robot

# Gamma_s enters as B_s Gamma_s (eq 3): B_S = -joints.SERVO_FROM_THETA^T, the servo
# torques doing work on the servo angles (tests/test_dynamics.py checks the relation).
B_S = np.array([[-1.0, 1.0, 0.0],
                [0.0, -1.0, 1.0],
                [0.0, 0.0, -1.0]])
B_S_INV = np.linalg.inv(B_S)


def _diff(theta: np.ndarray) -> np.ndarray:
    theta = np.asarray(theta, float)
    return theta[..., :, None] - theta[..., None, :]


def stance_mass(robot: Robot, theta: np.ndarray) -> np.ndarray:
    """D_s(theta) of eq 3, shape (..., 3, 3)."""
    return robot.mass_products * np.cos(_diff(theta)) + np.diag(robot.inertias)


def stance_coriolis(robot: Robot, theta: np.ndarray, theta_dot: np.ndarray) -> np.ndarray:
    """H_s(theta, theta') of eq 3 (Christoffel form), shape (..., 3, 3)."""
    theta_dot = np.asarray(theta_dot, float)
    return robot.mass_products * np.sin(_diff(theta)) * theta_dot[..., None, :]


def stance_gravity(robot: Robot, theta: np.ndarray) -> np.ndarray:
    """G_s(theta) of eq 3, shape (..., 3)."""
    return robot.gravity * robot.total_mass * robot.cog_arms * np.cos(np.asarray(theta, float))


def flight_mass(robot: Robot, theta: np.ndarray) -> np.ndarray:
    """D_f for q_f = (theta, X_F, Y_F), shape (..., 5, 5)."""
    theta = np.asarray(theta, float)
    m = robot.total_mass
    jg = kin.cog_jacobian(robot, theta)                       # (..., 2, 3)
    out = np.zeros(theta.shape[:-1] + (5, 5))
    out[..., :3, :3] = stance_mass(robot, theta)
    out[..., 3:, :3] = m * jg
    out[..., :3, 3:] = m * np.swapaxes(jg, -1, -2)
    out[..., 3, 3] = out[..., 4, 4] = m
    return out


def flight_coriolis(robot: Robot, theta: np.ndarray, theta_dot: np.ndarray) -> np.ndarray:
    """H_f (Christoffel form), shape (..., 5, 5); the base columns are zero."""
    theta = np.asarray(theta, float)
    out = np.zeros(theta.shape[:-1] + (5, 5))
    out[..., :3, :3] = stance_coriolis(robot, theta, theta_dot)
    out[..., 3:, :3] = robot.total_mass * kin.cog_jacobian_dot(robot, theta, theta_dot)
    return out


def flight_gravity(robot: Robot, theta: np.ndarray) -> np.ndarray:
    """G_f, shape (..., 5)."""
    theta = np.asarray(theta, float)
    out = np.zeros(theta.shape[:-1] + (5,))
    out[..., :3] = stance_gravity(robot, theta)
    out[..., 4] = robot.total_mass * robot.gravity
    return out


def _mv(a: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.einsum("...ij,...j->...i", a, v)


def stance_torques(robot: Robot, theta: np.ndarray, theta_dot: np.ndarray,
                   theta_ddot: np.ndarray) -> np.ndarray:
    """Gamma_s = B_s^-1 (D_s theta'' + H_s theta' + G_s), (tau_F, tau_K, tau_H)."""
    lhs = (_mv(stance_mass(robot, theta), theta_ddot)
           + _mv(stance_coriolis(robot, theta, theta_dot), theta_dot)
           + stance_gravity(robot, theta))
    return np.einsum("ij,...j->...i", B_S_INV, lhs)


def stance_grf(robot: Robot, theta: np.ndarray, theta_dot: np.ndarray,
               theta_ddot: np.ndarray) -> np.ndarray:
    """Ground reaction force on the pinned foot, M (R_G'' - g), shape (..., 2)."""
    acc = (_mv(kin.cog_jacobian(robot, theta), theta_ddot)
           + _mv(kin.cog_jacobian_dot(robot, theta, theta_dot), theta_dot))
    acc = acc + np.array([0.0, robot.gravity])
    return robot.total_mass * acc


def stance_forward(robot: Robot, theta: np.ndarray, theta_dot: np.ndarray,
                   torques: np.ndarray) -> np.ndarray:
    """theta'' from eq 3 for given Gamma_s."""
    rhs = (np.einsum("ij,...j->...i", B_S, torques)
           - _mv(stance_coriolis(robot, theta, theta_dot), theta_dot)
           - stance_gravity(robot, theta))
    return np.linalg.solve(stance_mass(robot, theta), rhs[..., None])[..., 0]


def flight_generalized_forces(torques: np.ndarray) -> np.ndarray:
    """S Gamma for q_f: the ankle torque acts on the massless foot and is dropped."""
    torques = np.asarray(torques, float)
    out = np.zeros(torques.shape[:-1] + (5,))
    out[..., :3] = np.einsum("ij,...j->...i", B_S[:, 1:], torques[..., 1:])
    return out


def flight_forward(robot: Robot, q: np.ndarray, q_dot: np.ndarray,
                   torques: np.ndarray) -> np.ndarray:
    """q_f'' in flight for joint torques Gamma (tau_F ignored: massless foot)."""
    theta, theta_dot = q[..., :3], q_dot[..., :3]
    rhs = (flight_generalized_forces(torques)
           - _mv(flight_coriolis(robot, theta, theta_dot), q_dot)
           - flight_gravity(robot, theta))
    return np.linalg.solve(flight_mass(robot, theta), rhs[..., None])[..., 0]


def flight_torques(robot: Robot, theta: np.ndarray, theta_dot: np.ndarray,
                   theta_ddot: np.ndarray, foot_acc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Knee and hip torques of a flight motion, and the residual.

    Returns Gamma = (0, tau_K, tau_H) and the residual of the five flight
    equations; the residual vanishes when the motion is ballistic (COG on its
    parabola and angular momentum about the COG conserved).
    """
    q_ddot = np.concatenate([theta_ddot, foot_acc], axis=-1)
    q_dot = np.concatenate([theta_dot, np.zeros_like(foot_acc)], axis=-1)
    lhs = (_mv(flight_mass(robot, theta), q_ddot)
           + _mv(flight_coriolis(robot, theta, theta_dot), q_dot)
           + flight_gravity(robot, theta))
    # Rows 2 and 1 of B_s Gamma give tau_H, then tau_K (tau_F = 0).
    tau_h = -lhs[..., 2]
    tau_k = tau_h - lhs[..., 1]
    torques = np.stack([np.zeros_like(tau_h), tau_k, tau_h], axis=-1)
    residual = lhs - flight_generalized_forces(torques)
    return torques, residual


def momentum_coefficients(robot: Robot, theta: np.ndarray) -> np.ndarray:
    """f_mu(theta) of eq 18: mu_G = f_mu . theta', shape (..., 3).

    f_k = sum_j (P_jk - M c_j c_k) cos(theta_j - theta_k) + I_k; it depends on
    angle differences only, i.e. on q1 and q2 (eq 19).
    """
    c = robot.cog_arms
    centroidal = robot.mass_products - robot.total_mass * np.outer(c, c)
    return (centroidal * np.cos(_diff(theta))).sum(axis=-2) + robot.inertias


def momentum_coefficients_dot(robot: Robot, theta: np.ndarray,
                              theta_dot: np.ndarray) -> np.ndarray:
    """d f_mu / dt, shape (..., 3)."""
    c = robot.cog_arms
    centroidal = robot.mass_products - robot.total_mass * np.outer(c, c)
    theta_dot = np.asarray(theta_dot, float)
    rate = theta_dot[..., :, None] - theta_dot[..., None, :]
    return (-centroidal * np.sin(_diff(theta)) * rate).sum(axis=-2)


def angular_momentum_cog(robot: Robot, theta: np.ndarray, theta_dot: np.ndarray) -> np.ndarray:
    """mu_G of eq 18 (independent of the foot velocity)."""
    return np.einsum("...k,...k->...", momentum_coefficients(robot, theta), theta_dot)


def angular_momentum_foot(robot: Robot, theta: np.ndarray, theta_dot: np.ndarray,
                          foot_vel: np.ndarray | None = None) -> np.ndarray:
    """mu_F about the (ground) foot point, eq 35: mu_G + FG x M v_G."""
    mu = angular_momentum_cog(robot, theta, theta_dot)
    r = kin.cog(robot, theta)
    v = _mv(kin.cog_jacobian(robot, theta), theta_dot)
    if foot_vel is not None:
        v = v + foot_vel
    return mu + robot.total_mass * (r[..., 0] * v[..., 1] - r[..., 1] * v[..., 0])


FOOT_JACOBIAN = np.hstack([np.zeros((2, 3)), np.eye(2)])


def impact(robot: Robot, theta: np.ndarray, q_dot_minus: np.ndarray) -> np.ndarray:
    """Inelastic impact (eqs 30-32): q_f' after touchdown, foot velocity zero.

    dq' = D_f^-1 J^T (J D_f^-1 J^T)^-1 dR_F', J = dR_F/dq_f = [0 I],
    dR_F' = -R_F'^-.
    """
    d_inv = np.linalg.inv(flight_mass(robot, theta))
    j = FOOT_JACOBIAN
    lam = j @ d_inv @ j.T if d_inv.ndim == 2 else np.einsum("ij,...jk,lk->...il", j, d_inv, j)
    dv = -np.asarray(q_dot_minus, float)[..., 3:]
    impulse = np.linalg.solve(lam, dv[..., None])[..., 0]
    return q_dot_minus + _mv(d_inv, np.einsum("ji,...j->...i", j, impulse))


def impact_impulse(robot: Robot, theta: np.ndarray, q_dot_minus: np.ndarray) -> np.ndarray:
    """Ground impulse (N s) of the impact: M times the jump of the COG velocity."""
    q_plus = impact(robot, theta, q_dot_minus)
    jg = kin.cog_jacobian(robot, theta)
    v_minus = _mv(jg, q_dot_minus[..., :3]) + q_dot_minus[..., 3:]
    v_plus = _mv(jg, q_plus[..., :3]) + q_plus[..., 3:]
    return robot.total_mass * (v_plus - v_minus)


def flight_energy(robot: Robot, q: np.ndarray, q_dot: np.ndarray) -> np.ndarray:
    """Kinetic plus potential energy in flight coordinates."""
    ke = 0.5 * np.einsum("...i,...ij,...j->...", q_dot, flight_mass(robot, q[..., :3]), q_dot)
    y_g = q[..., 4] + kin.cog(robot, q[..., :3])[..., 1]
    return ke + robot.total_mass * robot.gravity * y_g
