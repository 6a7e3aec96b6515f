"""The plan replayed in MuJoCo by ideal servos (replay.py): the planner's
flight physics against an independent engine, without firmware or servo model.

docs/closed-loop.md ("Replay under ideal servos") has the figures.
"""

import json

import numpy as np
import pytest

from hopbot.cli import main
from hopbot.planfile import PlanFileError, plan_from_dict
from hopbot.poly import Piecewise
from hopbot.sim import replay as rp


@pytest.fixture(scope="module")
def replayed(plan_files):
    return rp.replay(plan_files["steady"], rp.ReplayOptions(hops=1))


def _row(*c):
    return [list(c) + [0.0] * (7 - len(c))] * 3


def test_phase_command_is_the_polynomial_and_holds_after_its_end():
    # Two segments of one phase, in local time: 1 + 2t + 3t^2, then 4 - t.
    phase = Piecewise.of([(0.5, _row(1, 2, 3)), (0.25, _row(4, -1))])
    assert phase.end == pytest.approx(0.75)
    angle, rate = rp.command(phase, 0.2)
    np.testing.assert_allclose(angle, 1 + 0.4 + 0.12)
    np.testing.assert_allclose(rate, 2 + 1.2)
    angle, rate = rp.command(phase, 0.6)
    np.testing.assert_allclose(angle, 4 - 0.1)
    np.testing.assert_allclose(rate, -1.0)
    angle, rate = rp.command(phase, 2.0)
    np.testing.assert_allclose(angle, 4 - 0.25)
    np.testing.assert_allclose(rate, 0.0)


def test_a_plan_without_a_stance_is_refused(plan_dicts):
    plan = dict(plan_dicts["steady"])
    plan["phases"] = [p for p in plan["phases"] if p["name"] != "stance"]
    with pytest.raises(PlanFileError, match="plan key 'phases' has no 'stance' phase"):
        plan_from_dict(plan)


def test_first_hop_agrees_with_the_plan(replayed):
    """Launch and flight of the default plan in MuJoCo, ideal servos: the
    plan's own dynamics (eqs 3, 18-19) are not used, yet the hop matches."""
    hop = replayed.hops[0]
    e = hop.errors()
    assert abs(e["liftoff_time"]) < 0.005
    assert abs(e["flight_time"]) < 0.010
    assert abs(e["apex_rise"]) < 0.006
    assert abs(e["landing_x"]) < 0.015
    assert hop.cleared and hop.landed


def test_replay_options_refuse_an_unknown_ankle_mode():
    with pytest.raises(ValueError, match="ankle must be 'position' or 'torque'"):
        rp.ReplayOptions(ankle="spring")


def test_torque_ankle_carries_the_stance_to_the_next_takeoff(plan_files):
    """The finding of docs/closed-loop.md 3c: with the ankle applying the
    planned torque in contact, the stance after the first landing runs to
    its end and the robot takes off again when the plan says (the position
    ankle rebounds off the ground within 14 ms instead)."""
    plan = plan_files["steady"]
    res = rp.replay(plan, rp.ReplayOptions(hops=2, ankle="torque"))
    first = res.hops[0]
    assert first.cleared and first.landed
    again = [h for h in res.hops[1:] if h.apex_rise > 0.02]
    assert again, "no second hop"
    stance = again[0].liftoff_time - first.touchdown_time
    assert abs(stance - plan.phase("stance").duration) < 0.015
    held = rp.replay(plan, rp.ReplayOptions(hops=2))
    assert held.hops[1].liftoff_time - held.hops[0].touchdown_time < 0.02


def test_cli_replay(tmp_path, plan_dicts, capsys):
    plan = tmp_path / "plan.json"
    plan.write_text(json.dumps(plan_dicts["steady"]))
    out = tmp_path / "replay"
    assert main(["replay", str(plan), "--hops", "1", "--no-gif", "-o", str(out)]) == 0
    assert "1 consecutive hop(s) clear and land" in capsys.readouterr().out
    data = json.loads((out / "replay.json").read_text())
    assert data["hops"][0]["cleared"] and data["consecutive_ok"] >= 1
    for name in ("series.csv", "joints.png", "paths.png"):
        assert (out / name).stat().st_size > 0
