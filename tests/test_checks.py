"""checks.motor_line_use: the S777's DC-motor torque-speed line, by hand."""

import numpy as np
import pytest

from hopbot.checks import motor_line_use


def test_motoring_samples_use_the_line_braking_ones_the_box(robot):
    half_t, half_w = robot.stall_torque / 2, robot.max_speed / 2
    # Gamma = -half: the servo's torque on its joint is +half, at +half speed
    # (power out: 0.5 + 0.5 of the line); at -half speed it brakes: box 0.5.
    torque = np.array([[-half_t, -half_t, 0.0],
                       [0.0, 0.0, 0.0]])
    servo_dot = np.array([[half_w, -half_w, 0.9 * robot.max_speed],
                          [0.0, 0.0, 0.0]])
    np.testing.assert_allclose(motor_line_use(robot, servo_dot, torque), [1.0, 0.5, 0.9])


def test_the_peak_over_samples_per_joint(robot):
    torque = -np.array([[1.0, 2.0, 0.5], [3.0, 1.0, 0.5]])
    servo_dot = np.array([[1.0, 1.0, 1.0], [1.0, -4.0, 2.0]])
    want = [3.0 / robot.stall_torque + 1.0 / robot.max_speed,
            max(2.0 / robot.stall_torque + 1.0 / robot.max_speed, 4.0 / robot.max_speed),
            0.5 / robot.stall_torque + 2.0 / robot.max_speed]
    assert motor_line_use(robot, servo_dot, torque) == pytest.approx(want)
