"""Kinematics checked against finite differences and plain geometry.

Every expected value is computed here from first principles (segment
lengths, directions and mass-weighted means) or by central differences of
the position functions; nothing is copied from the code's own output.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from hopbot.model import dynamics as dyn
from hopbot.model import joints, load_robot, robot_from_dict
from hopbot.model import kinematics as kin

ROBOT = load_robot()


def _odd_robot():
    """A robot with unrelated numbers, so no Table 1 coincidence can hide a bug."""
    data = ROBOT.to_dict()
    for name, (length, a, m, i) in zip(
            ("lower_leg", "upper_leg", "body"),
            ((0.21, 0.30, 0.52, 4.1e-3), (0.47, 0.71, 0.33, 1.2e-3),
             (0.29, 0.46, 1.31, 2.3e-2))):
        data["segments"][name] = {"length": length, "com_ratio": a, "mass": m, "inertia": i}
    return robot_from_dict(data)


ROBOTS = pytest.mark.parametrize("robot", [ROBOT, _odd_robot()], ids=["table1", "odd"])
EXAMPLES = settings(max_examples=50, deadline=None)
STEP = 1e-6

finite = dict(allow_nan=False, allow_infinity=False)
thetas = arrays(np.float64, 3, elements=st.floats(-np.pi, np.pi, **finite))
rates = arrays(np.float64, 3, elements=st.floats(-10.0, 10.0, **finite))
feet = arrays(np.float64, 2, elements=st.floats(-2.0, 2.0, **finite))
batches = arrays(np.float64, (4, 2, 3), elements=st.floats(-np.pi, np.pi, **finite))


def fd_jacobian(f, x):
    """Central-difference Jacobian of f at x, derivative index last."""
    cols = []
    for k in range(x.size):
        e = np.zeros_like(x)
        e[k] = STEP
        cols.append((f(x + e) - f(x - e)) / (2 * STEP))
    return np.stack(cols, axis=-1)


def fd_time(f, theta0, theta_dot):
    """Central-difference d/dt of f(theta0 + theta_dot t) at t = 0."""
    return (f(theta0 + theta_dot * STEP) - f(theta0 - theta_dot * STEP)) / (2 * STEP)


def assert_fd_close(actual, expected):
    np.testing.assert_allclose(actual, expected, rtol=1e-7, atol=1e-9)


def masses_lengths_ratios(robot):
    return (np.array([s.mass for s in robot.segments]),
            np.array([s.length for s in robot.segments]),
            np.array([s.com_ratio for s in robot.segments]))


# --- geometry -------------------------------------------------------------


@ROBOTS
@EXAMPLES
@given(theta=thetas, foot=feet)
def test_joints_preserve_lengths_and_directions(robot, theta, foot):
    """joints(): starts at the foot; each segment has length l_i and direction theta_i."""
    _, lengths, _ = masses_lengths_ratios(robot)
    pts = kin.joints(robot, theta, foot)
    np.testing.assert_allclose(pts[0], foot, atol=1e-15)
    steps = np.diff(pts, axis=0)
    np.testing.assert_allclose(np.linalg.norm(steps, axis=1), lengths, rtol=1e-12)
    expected_dirs = np.stack([np.cos(theta), np.sin(theta)], axis=1)
    np.testing.assert_allclose(steps / lengths[:, None], expected_dirs, atol=1e-12)
    np.testing.assert_allclose(kin.joints(robot, theta), pts - foot, atol=1e-12)


@ROBOTS
@EXAMPLES
@given(theta=thetas)
def test_segment_coms_lie_on_segments_at_alpha(robot, theta):
    """segment_coms(): G_i = P_i + alpha_i (P_{i+1} - P_i) on the segment F->K, K->H, H->T."""
    _, _, ratios = masses_lengths_ratios(robot)
    pts = kin.joints(robot, theta)
    expected = pts[:3] + ratios[:, None] * (pts[1:] - pts[:3])
    np.testing.assert_allclose(kin.segment_coms(robot, theta), expected, atol=1e-14)


@ROBOTS
@EXAMPLES
@given(theta=thetas)
def test_cog_is_mass_weighted_mean_of_segment_coms(robot, theta):
    """cog() equals sum m_i G_i / sum m_i, and jumping_angle is the angle of FG."""
    masses, _, _ = masses_lengths_ratios(robot)
    expected = masses @ kin.segment_coms(robot, theta) / masses.sum()
    np.testing.assert_allclose(kin.cog(robot, theta), expected, atol=1e-14)
    np.testing.assert_allclose(kin.jumping_angle(robot, theta),
                               np.arctan2(expected[1], expected[0]), atol=1e-12)


def test_upright_posture_by_hand():
    """All segments vertical: joints and COG height from Table 1 numbers typed by hand."""
    theta = np.full(3, np.pi / 2)
    pts = kin.joints(ROBOT, theta)
    np.testing.assert_allclose(pts[:, 0], 0.0, atol=1e-15)
    np.testing.assert_allclose(pts[:, 1], [0.0, 0.34, 0.65, 1.02], atol=1e-15)
    y_g = (0.178 * 0.85 * 0.34 + 0.137 * (0.34 + 0.55 * 0.31)
           + 0.851 * (0.65 + 0.15 * 0.37)) / (0.178 + 0.137 + 0.851)
    np.testing.assert_allclose(kin.cog(ROBOT, theta), [0.0, y_g], atol=1e-14)


# --- Jacobians vs finite differences ----------------------------------------


@ROBOTS
@EXAMPLES
@given(theta=thetas)
def test_cog_jacobian_matches_finite_differences(robot, theta):
    """cog_jacobian equals d cog / d theta by central differences."""
    expected = fd_jacobian(lambda t: kin.cog(robot, t), theta)
    assert_fd_close(kin.cog_jacobian(robot, theta), expected)


@ROBOTS
@EXAMPLES
@given(theta=thetas, theta_dot=rates)
def test_cog_jacobian_dot_matches_finite_differences(robot, theta, theta_dot):
    """cog_jacobian_dot equals d/dt J_G along theta(t) = theta0 + theta_dot t."""
    expected = fd_time(lambda t: kin.cog_jacobian(robot, t), theta, theta_dot)
    assert_fd_close(kin.cog_jacobian_dot(robot, theta, theta_dot), expected)


@ROBOTS
@EXAMPLES
@given(theta=thetas, theta_dot=rates)
def test_hip_point_jacobian_matches_finite_differences(robot, theta, theta_dot):
    """point_jacobian(hip_arms) equals d H / d theta of joints()[2]; its time derivative too."""
    arms = kin.hip_arms(robot)
    hip = lambda t: kin.joints(robot, t)[2]  # noqa: E731
    assert_fd_close(kin.point_jacobian(theta, arms), fd_jacobian(hip, theta))
    assert_fd_close(kin.point_jacobian_dot(theta, theta_dot, arms),
                    fd_time(lambda t: kin.point_jacobian(t, arms), theta, theta_dot))


@ROBOTS
@EXAMPLES
@given(theta=thetas)
def test_knee_and_tip_point_jacobians_match_finite_differences(robot, theta):
    """point_jacobian with the knee arms (l1,0,0) and tip arms (l1,l2,l3) matches FD of joints()."""
    _, lengths, _ = masses_lengths_ratios(robot)
    for index, arms in ((1, [lengths[0], 0.0, 0.0]), (3, lengths)):
        expected = fd_jacobian(lambda t: kin.joints(robot, t)[index], theta)
        assert_fd_close(kin.point_jacobian(theta, np.asarray(arms)), expected)


@ROBOTS
@EXAMPLES
@given(theta=thetas, theta_dot=rates)
def test_cog_velocity_is_jacobian_times_rate(robot, theta, theta_dot):
    """d cog / dt along a motion equals J_G theta_dot (chain rule, FD in time)."""
    expected = fd_time(lambda t: kin.cog(robot, t), theta, theta_dot)
    assert_fd_close(kin.cog_jacobian(robot, theta) @ theta_dot, expected)


# --- small helpers ----------------------------------------------------------


@EXAMPLES
@given(theta=thetas, foot_angle=st.floats(-1.0, 1.0, **finite))
def test_servo_angles_are_relative_angles(theta, foot_angle):
    """servo_angles = (theta1 - foot angle, theta2 - theta1, theta3 - theta2); cumsum inverts it."""
    servo = joints.servo_angles(theta, foot_angle)
    np.testing.assert_allclose(
        servo, [theta[0] - foot_angle, theta[1] - theta[0], theta[2] - theta[1]], atol=1e-15)
    np.testing.assert_allclose(np.cumsum(servo) + foot_angle, theta, atol=1e-12)
    flat = joints.servo_angles(theta)
    np.testing.assert_allclose(joints.SERVO_FROM_THETA @ theta, flat, atol=1e-15)
    np.testing.assert_allclose(joints.theta_from_servo(flat), theta, atol=1e-12)
    np.testing.assert_allclose(theta[2] + joints.BODY_RELATIVE @ flat, theta, atol=1e-12)
    assert joints.foot_angle(theta, servo) == pytest.approx(foot_angle, abs=1e-12)


def test_joint_maps_are_inverse_and_give_the_torque_input_matrix():
    """THETA_FROM_SERVO inverts SERVO_FROM_THETA, and eq 3's B_s = -SERVO_FROM_THETA^T:
    the servo torques do their work on the servo angles."""
    np.testing.assert_array_equal(joints.THETA_FROM_SERVO @ joints.SERVO_FROM_THETA, np.eye(3))
    np.testing.assert_array_equal(dyn.B_S, -joints.SERVO_FROM_THETA.T)


@EXAMPLES
@given(foot=feet, foot_angle=st.floats(-1.0, 1.0, **finite))
def test_sole_heel_and_toe(foot, foot_angle):
    """sole(): heel behind and toe ahead of the ankle along the foot angle, at heel/toe
    distances."""
    heel, toe = kin.sole(ROBOT, foot, foot_angle)
    d = np.array([np.cos(foot_angle), np.sin(foot_angle)])
    np.testing.assert_allclose(toe - foot, ROBOT.toe * d, atol=1e-15)
    np.testing.assert_allclose(foot - heel, ROBOT.heel * d, atol=1e-15)


# --- vectorization ----------------------------------------------------------


@settings(max_examples=20, deadline=None)
@given(theta=batches, theta_dot=batches, foot=arrays(np.float64, (4, 2, 2),
                                                     elements=st.floats(-2, 2, **finite)))
def test_batched_calls_equal_per_sample_calls(theta, theta_dot, foot):
    """Every kinematics function on a (4, 2, 3) batch equals the per-sample results."""
    arms = kin.hip_arms(ROBOT)
    funcs = {
        "joints": (lambda t, w, f: kin.joints(ROBOT, t, f)),
        "segment_coms": (lambda t, w, f: kin.segment_coms(ROBOT, t)),
        "cog": (lambda t, w, f: kin.cog(ROBOT, t)),
        "cog_jacobian": (lambda t, w, f: kin.cog_jacobian(ROBOT, t)),
        "cog_jacobian_dot": (lambda t, w, f: kin.cog_jacobian_dot(ROBOT, t, w)),
        "point_jacobian": (lambda t, w, f: kin.point_jacobian(t, arms)),
        "point_jacobian_dot": (lambda t, w, f: kin.point_jacobian_dot(t, w, arms)),
        "jumping_angle": (lambda t, w, f: kin.jumping_angle(ROBOT, t)),
        "servo_angles": (lambda t, w, f: joints.servo_angles(t)),
    }
    for name, f in funcs.items():
        batched = f(theta, theta_dot, foot)
        for idx in np.ndindex(theta.shape[:-1]):
            np.testing.assert_allclose(batched[idx], f(theta[idx], theta_dot[idx], foot[idx]),
                                       rtol=0, atol=1e-14, err_msg=name)
