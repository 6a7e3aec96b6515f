"""Planar kinematics in the paper's absolute angles theta = (theta1..theta3).

Positions are relative to the foot F unless a foot position is given. Every
function is vectorized over leading axes: ``theta`` has shape (..., 3).
Segment COMs are G_i = F + sum_j A[i, j] u(theta_j) with u = (cos, sin)
(Fig. 1), so every Jacobian is analytic.
"""

from __future__ import annotations

import numpy as np

from hopbot.model.robot import Robot


def unit(theta: np.ndarray) -> np.ndarray:
    """u(theta) = (cos theta, sin theta), shape (..., 3, 2)."""
    return np.stack([np.cos(theta), np.sin(theta)], axis=-1)


def normal(theta: np.ndarray) -> np.ndarray:
    """du/dtheta = (-sin theta, cos theta), shape (..., 3, 2)."""
    return np.stack([-np.sin(theta), np.cos(theta)], axis=-1)


def joints(robot: Robot, theta: np.ndarray, foot: np.ndarray | None = None) -> np.ndarray:
    """Points F, K, H and the body tip T, shape (..., 4, 2)."""
    theta = np.asarray(theta, dtype=float)
    steps = robot.lengths[:, None] * unit(theta)
    pts = np.concatenate([np.zeros_like(steps[..., :1, :]), np.cumsum(steps, axis=-2)], axis=-2)
    if foot is not None:
        pts = pts + np.asarray(foot)[..., None, :]
    return pts


def segment_coms(robot: Robot, theta: np.ndarray) -> np.ndarray:
    """G_i - F, shape (..., 3, 2)."""
    return np.einsum("ij,...jk->...ik", robot.com_arms, unit(np.asarray(theta, float)))


def cog(robot: Robot, theta: np.ndarray) -> np.ndarray:
    """E_G(theta) = R_G - R_F (eq 14), shape (..., 2)."""
    return np.einsum("j,...jk->...k", robot.cog_arms, unit(np.asarray(theta, float)))


def cog_jacobian(robot: Robot, theta: np.ndarray) -> np.ndarray:
    """J_G = dE_G/dtheta (eq 14), shape (..., 2, 3)."""
    return point_jacobian(theta, robot.cog_arms)


def cog_jacobian_dot(robot: Robot, theta: np.ndarray, theta_dot: np.ndarray) -> np.ndarray:
    """dJ_G/dt, shape (..., 2, 3)."""
    return point_jacobian_dot(theta, theta_dot, robot.cog_arms)


def point_jacobian(theta: np.ndarray, arms: np.ndarray) -> np.ndarray:
    """Jacobian of F + sum_j arms_j u(theta_j) with respect to theta, (..., 2, 3)."""
    return np.swapaxes(np.asarray(arms)[:, None] * normal(np.asarray(theta, float)), -1, -2)


def point_jacobian_dot(theta: np.ndarray, theta_dot: np.ndarray,
                       arms: np.ndarray) -> np.ndarray:
    """d/dt of :func:`point_jacobian`, (..., 2, 3)."""
    theta_dot = np.asarray(theta_dot, float)
    cols = -np.asarray(arms)[:, None] * unit(np.asarray(theta, float)) * theta_dot[..., None]
    return np.swapaxes(cols, -1, -2)


def hip_arms(robot: Robot) -> np.ndarray:
    """Arms of the hip H = F + l1 u1 + l2 u2."""
    return np.array([robot.lengths[0], robot.lengths[1], 0.0])


def jumping_angle(robot: Robot, theta: np.ndarray) -> np.ndarray:
    """Angle of FG from the horizontal (the paper's theta_jump)."""
    g = cog(robot, theta)
    return np.arctan2(g[..., 1], g[..., 0])


def sole(robot: Robot, foot: np.ndarray, foot_angle: np.ndarray | float = 0.0) -> np.ndarray:
    """Heel and toe points of the sole, shape (..., 2, 2)."""
    foot = np.asarray(foot, float)
    ang = np.asarray(foot_angle, float)
    d = np.stack([np.cos(ang), np.sin(ang)], axis=-1)
    heel = foot - robot.heel * d
    toe = foot + robot.toe * d
    return np.stack([heel, toe], axis=-2)
