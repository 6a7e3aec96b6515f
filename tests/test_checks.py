"""checks.motor_line_use: the S777's DC-motor torque-speed line, by hand."""


import numpy as np
import pytest

from hopbot.planner.checks import line_checks, motor_line_use


def test_motoring_samples_use_the_line_braking_ones_the_box(robot):
    half_t, half_w = robot.servo.stall_torque / 2, robot.servo.no_load_speed / 2
    # Gamma = -half: the servo's torque on its joint is +half, at +half speed
    # (power out: 0.5 + 0.5 of the line); at -half speed it brakes: box 0.5.
    torque = np.array([[-half_t, -half_t, 0.0],
                       [0.0, 0.0, 0.0]])
    servo_dot = np.array([[half_w, -half_w, 0.9 * robot.servo.no_load_speed],
                          [0.0, 0.0, 0.0]])
    np.testing.assert_allclose(motor_line_use(robot, servo_dot, torque), [1.0, 0.5, 0.9])


def test_the_peak_over_samples_per_joint(robot):
    torque = -np.array([[1.0, 2.0, 0.5], [3.0, 1.0, 0.5]])
    servo_dot = np.array([[1.0, 1.0, 1.0], [1.0, -4.0, 2.0]])
    stall, speed = robot.servo.stall_torque, robot.servo.no_load_speed
    want = [3.0 / stall + 1.0 / speed,
            max(2.0 / stall + 1.0 / speed, 4.0 / speed),
            0.5 / stall + 2.0 / speed]
    assert motor_line_use(robot, servo_dot, torque) == pytest.approx(want)


def test_line_checks_name_the_joint_value_and_time(robot):
    t = np.array([0.0, 0.1])
    torque = -np.array([[0.0, 4.12, 0.0], [0.0, 2.06, 1.0]])
    servo_dot = np.array([[0.0, 0.0, 0.0], [0.0, 6.0, -8.72]])
    ankle, knee, hip = line_checks(robot, t, servo_dot, torque)
    assert knee.name == "line_knee" and not knee.ok
    assert knee.value == pytest.approx(0.5 + 6.0 / 8.72) and knee.at_time == 0.1
    assert hip.ok and hip.value == pytest.approx(1.0)          # braking: the box
    assert ankle.ok and ankle.value == 0.0


def test_footing_exactly_on_the_margin_passes(robot):
    """The paper-mode case: the obstacle's near edge exactly 5 mm beyond the toe, as float
    sums give it (off by ~1e-10 m either way), passes; 1e-8 m short fails."""
    from hopbot.planner.checks import Obstacle, footing_checks

    margin = 0.005
    for near in (robot.toe + margin - 1e-10, robot.toe + margin, robot.toe + margin + 1e-10):
        far = near + 0.01
        checks = {c.name: c.ok for c in footing_checks(
            robot, Obstacle(0.01, 0.01, near), far + margin + robot.heel - 1e-10, margin)}
        assert checks == {"takeoff_before_obstacle": True, "landing_beyond_obstacle": True}
    near = robot.toe + margin - 1e-8
    checks = {c.name: c.ok for c in footing_checks(
        robot, Obstacle(0.01, 0.01, near), near + 0.01 + margin + robot.heel - 1e-8, margin)}
    assert checks == {"takeoff_before_obstacle": False, "landing_beyond_obstacle": False}


def test_clearance_exactly_on_the_margin_passes(robot):
    """A sole sliding level 5 mm (+- 1e-10 m) over a 10 mm box passes; 1e-8 m lower fails."""
    from hopbot.planner.checks import Obstacle, clearance_checks

    obstacle = Obstacle(0.01, 0.01, 0.1)
    theta = np.tile([np.pi / 2, np.pi / 2, np.pi / 2], (3, 1))   # leg upright, body up
    foot_angle = np.zeros(3)

    def sole_ok(gap):
        # The sole (foot flat) is the lowest segment: at height 0.01 + gap over the box.
        foot = np.array([[0.1 - 0.2, 0.01 + gap], [0.105, 0.01 + gap], [0.3, 0.01 + gap]])
        checks = clearance_checks(robot, np.arange(3.0), theta, foot, foot_angle, obstacle,
                                  0.005)
        return next(c.ok for c in checks if c.name == "clearance_sole")

    assert sole_ok(0.005 - 1e-10) and sole_ok(0.005) and sole_ok(0.005 + 1e-10)
    assert not sole_ok(0.005 - 1e-8)
