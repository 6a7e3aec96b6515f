"""The joint map: servo angles (ankle, knee, hip) <-> the paper's absolute angles.

The paper's state is theta_i, each segment's angle from the horizontal; the
servos turn relative angles. With the foot angle phi (the sole's angle from
the ground, 0 when flat):

    ankle = theta1 - phi,  knee = q1 = theta2 - theta1,  hip = q2 = theta3 - theta2

This module is the one place that map lives; the matrices are for callers
that map whole series at once (rates and accelerations map the same way,
the map is linear).
"""

from __future__ import annotations

import numpy as np

# servo = SERVO_FROM_THETA @ theta (foot flat); theta = THETA_FROM_SERVO @ servo.
SERVO_FROM_THETA = np.array([[1.0, 0.0, 0.0],
                             [-1.0, 1.0, 0.0],
                             [0.0, -1.0, 1.0]])
THETA_FROM_SERVO = np.array([[1.0, 0.0, 0.0],
                             [1.0, 1.0, 0.0],
                             [1.0, 1.0, 1.0]])
# theta = theta3 (1, 1, 1) + BODY_RELATIVE @ servo: the angles relative to the body, which
# the flight coordinates use (the body angle theta3 is the free one).
BODY_RELATIVE = np.array([[0.0, -1.0, -1.0],
                          [0.0, 0.0, -1.0],
                          [0.0, 0.0, 0.0]])
for _m in (SERVO_FROM_THETA, THETA_FROM_SERVO, BODY_RELATIVE):
    _m.flags.writeable = False
del _m


def servo_angles(theta: np.ndarray, foot_angle: np.ndarray | float = 0.0) -> np.ndarray:
    """Servo angles (ankle, knee, hip) = (theta1 - foot, q1, q2), shape (..., 3)."""
    theta = np.asarray(theta, float)
    return np.stack([theta[..., 0] - foot_angle,
                     theta[..., 1] - theta[..., 0],
                     theta[..., 2] - theta[..., 1]], axis=-1)


def theta_from_servo(servo: np.ndarray) -> np.ndarray:
    """Absolute angles (..., 3) of servo angles with the foot flat (the pinned stance)."""
    return np.asarray(servo, float) @ THETA_FROM_SERVO.T


def foot_angle(theta: np.ndarray, servo: np.ndarray) -> np.ndarray:
    """The sole's angle from the ground: theta1 minus the ankle servo angle, shape (...)."""
    return np.asarray(theta, float)[..., 0] - np.asarray(servo, float)[..., 0]
