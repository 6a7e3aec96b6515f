"""The servo concept (model/servo.py): read from the robot TOML, validated, one use(),
and the one object every planner check and simulator takes its numbers from."""

import dataclasses
import tomllib

import numpy as np
import pytest

from hopbot.cli import EXIT_INPUT, main
from hopbot.model import RobotConfigError, default_robot_text, load_robot, robot_from_dict
from hopbot.model.servo import ServoBank, drive_torque, motor_torque, target_for

# Every [servo] key at a value unlike its default, so that a key that is not read,
# or not written, shows.
EVERY_KEY = {"stall_torque": 5.0, "no_load_speed": 7.5, "limit": "line", "damping": 0.9,
             "rotor_inertia": 0.02, "friction": 0.35, "kp": 45.0, "derivative_gain": 0.8,
             "deadband_us": 6.0, "frame_rate": 100.0, "kind": "digital"}


def _data(**servo) -> dict:
    data = tomllib.loads(default_robot_text())
    data["servo"] = {"stall_torque": 4.12, "no_load_speed": 8.72, **servo}
    return data


def _robot_file(tmp_path, old: str, new: str):
    text = default_robot_text()
    assert old in text
    path = tmp_path / "robot.toml"
    path.write_text(text.replace(old, new, 1))
    return path


def test_every_servo_key_round_trips(robot):
    """robot.to_dict -> robot_from_dict keeps every [servo] key and the calibration."""
    r = robot_from_dict(_data(**EVERY_KEY))
    for key, value in EVERY_KEY.items():
        assert getattr(r.servo, key) == value, key
    out = r.to_dict()
    assert out["servo"] == EVERY_KEY
    assert robot_from_dict(out) == r
    assert robot_from_dict(robot.to_dict()) == robot
    assert out["calibration"]["hip"] == {"neutral_us": 1500.0, "us_per_rad": 381.97,
                                         "direction": -1, "zero_angle": -0.70,
                                         "min_us": 900.0, "max_us": 2100.0}


def test_defaults_and_the_old_speed_key(robot):
    """Without the drive-train keys the S777's values hold, the damping is stall / no-load
    (4.12 / 8.72 = 0.4725 N m s/rad); an older file's max_speed is the no-load speed."""
    data = _data()
    data["servo"] = {"stall_torque": 4.12, "max_speed": 8.72}
    old = robot_from_dict(data)
    assert old.servo == robot.servo
    assert old.servo.damping == pytest.approx(0.4725, abs=1e-4)
    assert (old.servo.rotor_inertia, old.servo.friction, old.servo.kp,
            old.servo.deadband_us, old.servo.frame_rate, old.servo.kind, old.servo.limit) == (
        1e-2, 0.2, 60.0, 4.0, 50.0, "analog", "box")
    data["servo"]["no_load_speed"] = 8.72
    with pytest.raises(RobotConfigError, match=r"servo\.max_speed.*servo\.no_load_speed"):
        robot_from_dict(data)


@pytest.mark.parametrize("key,value,message", [
    ("rotor_inertia", -1e-3, r"'servo\.rotor_inertia' = -0\.001 is not physical"),
    ("friction", -0.1, r"'servo\.friction' = -0\.1 is not physical"),
    ("damping", -0.5, r"'servo\.damping' = -0\.5 is not physical"),
    ("kp", 0.0, r"'servo\.kp' = 0\.0 is not physical: must be > 0"),
    ("derivative_gain", -0.1, r"'servo\.derivative_gain' = -0\.1 is not physical"),
    ("kd", 0.3, r"'servo\.kd' is no longer a servo value: .*back-EMF, 'servo\.damping'"),
    ("deadband_us", -4.0, r"'servo\.deadband_us' = -4\.0 is not physical"),
    ("frame_rate", 0.0, r"'servo\.frame_rate' = 0\.0 is not physical: must be > 0"),
    ("frame_rate", "fast", r"'servo\.frame_rate' must be a number"),
    ("kind", "foo", r"'servo\.kind' must be one of analog, digital, got 'foo'"),
    ("limit", "triangle", r"'servo\.limit' must be one of box, line, got 'triangle'"),
    ("gain", 60.0, r"unknown key 'servo\.gain'"),
])
def test_bad_servo_value_names_its_key(key, value, message):
    with pytest.raises(RobotConfigError, match=message):
        robot_from_dict(_data(**{key: value}))


def test_the_calibration_is_required():
    data = _data()
    del data["calibration"]
    with pytest.raises(RobotConfigError, match=r"missing table \[calibration\]"):
        robot_from_dict(data)


@pytest.mark.parametrize("old,new,key", [
    ("rotor_inertia = 1e-2", "rotor_inertia = -1e-2", "servo.rotor_inertia"),
    ('kind = "analog"', 'kind = "foo"', "servo.kind"),
    ('limit = "box"', 'limit = "triangle"', "servo.limit"),
    ("frame_rate = 50.0", "frame_rate = 0", "servo.frame_rate"),
])
def test_the_cli_exits_2_naming_the_servo_key(tmp_path, capsys, old, new, key):
    path = _robot_file(tmp_path, old, new)
    assert main(["plan", "--robot", str(path)]) == EXIT_INPUT
    assert key in capsys.readouterr().err


def test_use_box_and_line_by_hand(robot):
    """Stall 4 N m, no-load 8 rad/s. Box: max(|tau|/4, |w|/8). Line while motoring
    (tau w > 0): |tau|/4 + |w|/8; braking: the box."""
    sv = dataclasses.replace(robot.servo, stall_torque=4.0, no_load_speed=8.0)
    torque = np.array([2.0, 2.0, -1.0, 0.0, 3.0])
    speed = np.array([2.0, -2.0, -6.0, 4.0, 0.0])
    # box:      max(0.5, 0.25), max(0.5, 0.25), max(0.25, 0.75), 0.5, 0.75
    np.testing.assert_allclose(sv.use(speed, torque, "box"), [0.5, 0.5, 0.75, 0.5, 0.75])
    # line: motoring 0.5 + 0.25; braking box 0.5; motoring 0.25 + 0.75; no torque or
    # no speed: no power, the box
    np.testing.assert_allclose(sv.use(speed, torque, "line"), [0.75, 0.5, 1.0, 0.5, 0.75])
    # the servo's own form unless one is given
    np.testing.assert_allclose(sv.use(speed, torque), sv.use(speed, torque, "box"))
    line = dataclasses.replace(sv, limit="line")
    np.testing.assert_allclose(line.use(speed, torque), [0.75, 0.5, 1.0, 0.5, 0.75])


# --- the one law (model/servo.py) by hand: the S777, kp 60 N m/rad, stall 4.12 N m,
# deadband 4 us / 381.97 us/rad = 0.010472 rad, back-EMF 4.12 / 8.72 = 0.47248 N m s/rad

DB = 4.0 / 381.97


def test_the_drive_below_saturation_saturated_and_inside_the_deadband(robot):
    sv = robot.servo
    angle = np.array([0.3, -1.0, 2.0])
    # e = 0.05, -0.03: kp (e -+ db); e = 0.005 inside the deadband: nothing
    np.testing.assert_allclose(drive_torque(sv, angle + [0.05, -0.03, 0.005], angle, 0.0),
                               [60 * (0.05 - DB), 60 * (-0.03 + DB), 0.0], rtol=1e-12)
    # e = +-0.2 asks 60 * 0.19 = 11.4 N m, e = 0.078 just 4.05: the supply clips at stall
    np.testing.assert_allclose(drive_torque(sv, angle + [0.2, -0.2, 0.078], angle, 0.0),
                               [4.12, -4.12, 60 * (0.078 - DB)], rtol=1e-12)
    # the edge of the deadband: continuous, no step
    assert drive_torque(sv, angle + DB * (1 + 1e-9), angle, 0.0) == pytest.approx(0.0,
                                                                               abs=1e-7)


def test_full_drive_is_the_dc_line(robot):
    """drive = stall: the motor gives stall (1 - w / no-load), 0 at the no-load speed;
    against the motion (braking) the back-EMF adds to the drive."""
    sv = robot.servo
    assert sv.damping == pytest.approx(4.12 / 8.72)
    w = np.array([0.0, 4.36, 8.72, -4.36])
    np.testing.assert_allclose(motor_torque(sv, np.full(4, 4.12), w),
                               4.12 * (1 - w / 8.72), rtol=1e-12)
    np.testing.assert_allclose(motor_torque(sv, np.full(4, 4.12), w), [4.12, 2.06, 0.0, 6.18],
                               atol=1e-12)
    # the law's full drive is exactly use() == 1 on the line while it motors
    tau = motor_torque(sv, 4.12, w[:3])
    np.testing.assert_allclose(sv.use(w[:3], tau, "line")[1:], 1.0, rtol=1e-12)


def test_target_for_inverts_the_law(robot):
    """tau 1 N m at 2 rad/s and 10 rad/s^2: the drive carries the load, the rotor
    (0.01 * 10), the back-EMF (0.47248 * 2) and the friction (0.2): y = 2.24495 N m,
    e = y / 60 + db = 0.047888 rad; the law at that target gives tau back."""
    sv = robot.servo
    angle, tau, w, a = np.full(3, 0.4), np.array([1.0, -1.0, 0.0]), np.array([2.0, 2.0, 0.0]), \
        np.array([10.0, 10.0, 0.0])
    target = target_for(sv, angle, tau, w, a)
    y = 1.0 + 0.01 * 10 + 4.12 / 8.72 * 2 + 0.2
    assert target[0] - angle[0] == pytest.approx(y / 60 + DB, rel=1e-12)
    assert target[0] - angle[0] == pytest.approx(0.047888, abs=1e-6)
    back = (motor_torque(sv, drive_torque(sv, target, angle, w), w)
            - sv.friction * np.sign(w) - sv.rotor_inertia * a)
    np.testing.assert_allclose(back, tau, atol=1e-12)


def test_a_derivative_gain_acts_inside_the_clip(robot):
    """kd 0.5 N m s/rad: e = 0.05 at 2 rad/s drives 60 (0.05 - db) - 0.5 * 2 = 1.3717 N m;
    at 10 rad/s the term alone asks -5 N m, which the supply clips at -4.12; the DC
    line at full drive is unchanged (the back-EMF is outside the clip)."""
    sv = dataclasses.replace(robot.servo, derivative_gain=0.5)
    angle = np.full(3, 0.3)
    got = drive_torque(sv, angle + [0.05, 0.05, 0.0], angle, np.array([2.0, 0.0, 10.0]))
    np.testing.assert_allclose(got, [60 * (0.05 - DB) - 1.0, 60 * (0.05 - DB), -4.12],
                               rtol=1e-12)
    assert got[0] == pytest.approx(1.3717, abs=1e-4)
    # the S777's law (kd 0): the speed acts only through the back-EMF, outside the drive
    np.testing.assert_allclose(drive_torque(robot.servo, angle + 0.05, angle, 5.0),
                               drive_torque(robot.servo, angle + 0.05, angle, 0.0))
    assert motor_torque(sv, 4.12, 4.36) == pytest.approx(2.06)


def test_target_for_inverts_the_law_with_a_derivative_gain(robot):
    """With kd the error also carries kd w: y = 2.24495 + 0.5 * 2 = 3.24495 N m."""
    sv = dataclasses.replace(robot.servo, derivative_gain=0.5)
    angle, tau, w, a = np.full(3, 0.4), np.array([1.0, -1.0, 0.0]), np.array([2.0, 2.0, 0.0]), \
        np.array([10.0, 10.0, 0.0])
    target = target_for(sv, angle, tau, w, a)
    y = 1.0 + 0.01 * 10 + 4.12 / 8.72 * 2 + 0.2 + 0.5 * 2
    assert target[0] - angle[0] == pytest.approx(y / 60 + DB, rel=1e-12)
    back = (motor_torque(sv, drive_torque(sv, target, angle, w), w)
            - sv.friction * np.sign(w) - sv.rotor_inertia * a)
    np.testing.assert_allclose(back, tau, atol=1e-12)


def test_the_damping_ratio_by_hand(robot):
    """S777: b = 4.12 / 8.72 = 0.47248, kp 60, J 0.01: 0.47248 / (2 sqrt(0.6)) = 0.30498;
    a 0.02 kg m^2 load on the hinge: / sqrt(3); kd 0.5 adds to b."""
    sv = robot.servo
    assert sv.damping_ratio() == pytest.approx(0.30498, abs=1e-5)
    assert sv.damping_ratio(0.02) == pytest.approx(0.30498 / np.sqrt(3), abs=1e-5)
    kd = dataclasses.replace(sv, derivative_gain=0.5)
    assert kd.damping_ratio() == pytest.approx((0.47248 + 0.5) / (2 * np.sqrt(0.6)), abs=1e-5)


def test_the_spread_and_the_scale_carry_the_derivative_gain(robot):
    """The drawn gain scales the whole controller (kp and kd); so does a servo scale."""
    from hopbot.model.spread import Perturbation
    from hopbot.planner.hoprest_study import Case, case_servo

    sv = dataclasses.replace(robot.servo, derivative_gain=0.5)
    got = Perturbation(servo_gain=0.7).servo(sv)
    assert (got.kp, got.derivative_gain) == pytest.approx((42.0, 0.35))
    scaled, _ = case_servo(Case("x2", scale=2.0), sv)
    assert (scaled.kp, scaled.derivative_gain) == pytest.approx((120.0, 1.0))


@pytest.mark.parametrize("kind,limp", [("analog", True), ("digital", False)])
def test_an_analog_servo_goes_limp_when_the_pulses_stop(robot, kind, limp):
    """50 Hz frames: an analog servo is limp 1.5 frames (30 ms) after its last pulse,
    a digital one keeps pushing towards the last target. Before the first pulse both
    hold (the robot is held on the bench)."""
    sv = dataclasses.replace(robot.servo, kind=kind, deadband_us=0.0)
    bank = ServoBank(sv)
    state = bank.start(np.zeros(3))
    far = np.full(3, -1.0)                # 1 rad below the target: saturated at stall
    for _ in range(100):                  # 100 ms before any pulse
        state = bank.step(state, 1e-3)
    drive, on = bank.drive(state, far, 0.0)
    np.testing.assert_allclose(drive, 4.12)
    assert on.all()
    state = bank.receive(state, np.array([1500.0, np.nan, 1500.0]))
    assert state.idle.tolist() == [0.0, -np.inf, 0.0]
    for _ in range(25):
        state = bank.step(state, 1e-3)
    np.testing.assert_allclose(bank.drive(state, state.target - 1.0, 0.0)[0], 4.12)
    for _ in range(10):                   # 35 ms since the pulse
        state = bank.step(state, 1e-3)
    drive, on = bank.drive(state, state.target - 1.0, 0.0)
    # the knee never had a pulse: held either way
    np.testing.assert_allclose(drive, [0.0, 4.12, 0.0] if limp else 4.12)
    assert on.tolist() == ([False, True, False] if limp else [True, True, True])


@pytest.fixture(scope="module")
def changed(tmp_path_factory):
    """The default robot with stall 5.0 N m, rotor inertia 0.02 kg m^2, 100 Hz frames."""
    text = default_robot_text()
    for old, new in (("stall_torque = 4.12", "stall_torque = 5.0"),
                     ("rotor_inertia = 1e-2", "rotor_inertia = 0.02"),
                     ("frame_rate = 50.0", "frame_rate = 100.0")):
        assert old in text
        text = text.replace(old, new)
    path = tmp_path_factory.mktemp("robot") / "robot.toml"
    path.write_text(text)
    return load_robot(path)


def test_planner_checks_read_the_toml(changed):
    from hopbot.planner.checks import servo_checks

    t = np.array([0.0, 0.1])
    torque = np.array([[4.9, 0.0, 0.0], [0.0, 5.1, 0.0]])
    checks = {c.name: c for c in servo_checks(changed, t, np.ones((2, 3)), np.zeros((2, 3)),
                                              torque)}
    assert checks["torque_ankle"].limit == 5.0 and checks["torque_ankle"].ok
    assert checks["torque_knee"].limit == 5.0 and not checks["torque_knee"].ok


def test_hoprest_reads_the_toml(changed):
    from hopbot.planner import hoprest as hr
    from hopbot.planner import hoprest_model as hm
    from hopbot.planner.hoprest_study import Case, case_servo

    sv = hr.Servo.of(changed)
    assert sv is changed.servo and sv.frame == pytest.approx(0.01)
    # saturated drive (1 rad error, 60 N m/rad >> 5 N m) at rest: the stall torque
    out = float(hm.Model(changed, sv, saturate=1.0).f_servo(1.0, 0.0)[0])
    assert out == pytest.approx(5.0, rel=1e-5)
    # the study's layout keeps its durations at the robot's 100 Hz: twice the frames
    case_sv, lay = case_servo(Case("toml"), sv)
    assert case_sv.frame == pytest.approx(0.01) and lay.n_push == 2 * hr.Layout().n_push


def test_the_simulators_read_the_toml(changed, plan_files):
    from hopbot.sim import mjmodel, servo_replay
    from hopbot.table.pack import pack_plan

    sv = changed.servo
    np.testing.assert_allclose(drive_torque(sv, np.full(3, 1.0), np.zeros(3), 0.0), 5.0)
    model, _, drive = servo_replay.build(changed, sv)
    for d in mjmodel.servo_dofs(model):
        assert model.dof_armature[d] == 0.02
        assert model.dof_damping[d] == pytest.approx(5.0 / 8.72)
    assert drive.bank.servo is sv
    # the packer's frame is the servo's: 2 MHz timer / 100 Hz = 20000 ticks
    plan = dataclasses.replace(plan_files["steady"], robot=changed)
    _, report = pack_plan(plan)
    assert report.frame_ticks == 20000


def test_an_old_plan_file_reads_with_the_default_drive_train(robot, plan_dicts):
    """Plan files written before the servo keys hold stall_torque and max_speed only."""
    from hopbot.planfile import plan_from_dict

    old = dict(plan_dicts["steady"])
    old["robot"] = {**old["robot"], "servo": {"stall_torque": 4.12, "max_speed": 8.72}}
    assert plan_from_dict(old).robot == robot


@pytest.mark.parametrize("argv,limit", [(["plan", "--method", "paper"], "box"),
                                        (["plan", "--method", "paper", "--servo-limit", "line"],
                                         "line")])
def test_the_cli_servo_limit_replaces_the_robots(argv, limit):
    from hopbot.cli import build_parser
    from hopbot.cli.args import robot_of

    r = robot_of(build_parser().parse_args(argv))
    assert r.servo.limit == limit
    assert dataclasses.replace(r.servo, limit="box") == load_robot().servo
