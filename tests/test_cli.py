"""The hopbot CLI: plan JSON contents, exit codes and error messages."""

import json

import numpy as np
import pytest

from hopbot.cli import EXIT_INPUT, EXIT_VIOLATIONS, main
from hopbot.model import default_robot_text, load_robot
from hopbot.model import dynamics as dyn


@pytest.fixture(scope="module")
def paper_plan(tmp_path_factory):
    out = tmp_path_factory.mktemp("plan") / "plan.json"
    code = main(["plan", "--method", "paper", "-o", str(out)])
    return code, json.loads(out.read_text())


def test_paper_plan_reports_servo_violations(paper_plan):
    """--method paper plans literally and reports the hip overspeed the notes predict."""
    code, data = paper_plan
    assert code == EXIT_VIOLATIONS
    failed = {c["name"] for c in data["checks"] if not c["ok"]}
    assert "flight_speed_hip" in failed


def test_plan_json_has_documented_fields(paper_plan):
    """docs/plan-format.md fields exist with the documented shapes."""
    _, data = paper_plan
    for key in ("robot", "obstacle", "takeoff", "touchdown", "flight", "stance", "samples",
                "checks", "phases"):
        assert key in data
    assert {"height", "length", "near_edge_x"} <= set(data["obstacle"])
    s = data["samples"]
    n = len(s["t"])
    assert np.diff(s["t"]).max() <= 1e-3
    for key, width in (("theta", 3), ("theta_dot", 3), ("theta_ddot", 3), ("torque", 3),
                       ("foot", 2), ("cog", 2), ("grf", 2)):
        assert np.shape(s[key]) == (n, width)
    assert set(s["phase"]) == {"stance", "flight"}


def test_stance_samples_obey_equation_3(paper_plan):
    """D_s theta'' + H_s theta' + G_s = B_s Gamma_s on every stance sample."""
    _, data = paper_plan
    robot = load_robot()
    s = data["samples"]
    st = np.array(s["phase"]) == "stance"
    th, thd, thdd = (np.array(s[k])[st] for k in ("theta", "theta_dot", "theta_ddot"))
    lhs = (np.einsum("nij,nj->ni", dyn.stance_mass(robot, th), thdd)
           + np.einsum("nij,nj->ni", dyn.stance_coriolis(robot, th, thd), thd)
           + dyn.stance_gravity(robot, th))
    rhs = np.array(s["torque"])[st] @ dyn.B_S.T
    np.testing.assert_allclose(lhs, rhs, atol=1e-9)


def test_bad_robot_file_exits_with_key(tmp_path, capsys):
    """A negative mass exits 2 and the message names the key."""
    path = tmp_path / "robot.toml"
    path.write_text(default_robot_text().replace("mass = 0.851", "mass = -1"))
    assert main(["plan", "--robot", str(path)]) == EXIT_INPUT
    assert "segments.body.mass" in capsys.readouterr().err


def test_bad_argument_exits_2(capsys):
    """A non-positive obstacle height is refused by the argument parser."""
    with pytest.raises(SystemExit) as exc:
        main(["plan", "--obstacle-height", "-0.01"])
    assert exc.value.code == 2
    assert "must be positive" in capsys.readouterr().err
