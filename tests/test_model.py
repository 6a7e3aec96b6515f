"""Robot description: the embedded default and validation of bad files."""

import pytest

from hopbot.model import RobotConfigError, default_robot_text, load_robot


def test_default_is_table_1(robot):
    """The embedded robot holds the paper's Table 1 and the S777 ratings."""
    assert [s.length for s in robot.segments] == [0.34, 0.31, 0.37]
    assert [s.mass for s in robot.segments] == [0.178, 0.137, 0.851]
    assert robot.servo.stall_torque == pytest.approx(42 * 9.80665 / 100, abs=0.01)
    assert robot.servo.no_load_speed == pytest.approx((60 / 180 * 3.141592653589793) / 0.12,
                                                      abs=0.01)


@pytest.mark.parametrize("old,new,key", [
    ("mass = 0.178", "mass = -0.178", "segments.lower_leg.mass"),
    ("com_ratio = 0.85", "com_ratio = 1.2", "segments.lower_leg.com_ratio"),
    ("length = 0.31", "length = 0", "segments.upper_leg.length"),
    ("stall_torque = 4.12", "stall_torque = \"strong\"", "servo.stall_torque"),
    ("friction = 0.6", "friction = 0.6\nbounce = 1", "ground.bounce"),
    ("inertia = 7.98e-3\n", "", "segments.body.inertia"),
])
def test_bad_value_names_its_key(tmp_path, old, new, key):
    """A missing, unknown or non-physical value is an error naming the key."""
    text = default_robot_text()
    assert old in text
    path = tmp_path / "robot.toml"
    path.write_text(text.replace(old, new, 1))
    with pytest.raises(RobotConfigError, match=key.replace(".", r"\.")):
        load_robot(path)


def test_unreadable_and_invalid_toml(tmp_path):
    """A missing file or broken TOML is a clear error, not a traceback."""
    with pytest.raises(RobotConfigError, match="cannot read"):
        load_robot(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[segments\n")
    with pytest.raises(RobotConfigError, match="not valid TOML"):
        load_robot(bad)
