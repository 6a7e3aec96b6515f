"""The paper method from a given take-off posture (PlanOptions.takeoff, `--takeoff`).

The paper's own scenario, its take-off (1.01, 1.74, pi/2) and touchdown
(1.35, 2.15, 1.40), goes through hopbot's paper method this way
(docs/reproduction.md). What must hold is the method's definition, checked
here from the plan's samples: the flight starts in the given posture, the
COG leaves along that posture's jumping angle (P along FG), and it rises
H_o + margin (eq 15).
"""

import json

import numpy as np
import pytest

from hopbot.cli import EXIT_INPUT, EXIT_VIOLATIONS, main
from hopbot.model import kinematics as kin
from hopbot.planner import PlanOptions
from hopbot.planner.flight import SAMPLE_DT
from hopbot.planner.plan import PAPER_TAKEOFF

HEIGHT, LENGTH, MARGIN = 0.01, 0.01, 0.005


@pytest.fixture(scope="module")
def scenario(paper_scenario):
    """conftest's: 0.01 x 0.01 m, the default 5 mm margin."""
    opts = paper_scenario.options
    assert (paper_scenario.obstacle.height, paper_scenario.obstacle.length, opts.margin) == (
        HEIGHT, LENGTH, MARGIN)
    return paper_scenario


def test_the_flight_leaves_from_the_given_posture(scenario, planned):
    assert scenario.takeoff.theta == PAPER_TAKEOFF
    np.testing.assert_allclose(scenario.flight.theta[0], PAPER_TAKEOFF, atol=1e-12)
    # Without the option the paper method takes eq 13's posture, another one.
    assert not np.allclose(planned["paper"].takeoff.theta, PAPER_TAKEOFF, atol=0.01)


def test_the_cog_leaves_along_the_postures_jumping_angle(robot, scenario):
    jump = kin.jumping_angle(robot, np.array(PAPER_TAKEOFF))
    v = scenario.flight.cog_vel_takeoff
    assert np.arctan2(v[1], v[0]) == pytest.approx(jump, abs=1e-9)
    assert scenario.takeoff.jumping_angle == pytest.approx(jump, abs=1e-12)


def test_the_cog_rises_obstacle_height_plus_margin(robot, scenario):
    cog = scenario.flight.cog[:, 1]
    # The samples straddle the apex: the highest is at most SAMPLE_DT / 2 from it,
    # so below it by at most g (SAMPLE_DT / 2)^2 / 2 (3e-7 m).
    drop = robot.gravity * (SAMPLE_DT / 2) ** 2 / 2
    assert HEIGHT + MARGIN - drop - 1e-9 <= cog.max() - cog[0] <= HEIGHT + MARGIN + 1e-9


def test_the_steady_cycle_options_are_the_paper_methods():
    with pytest.raises(ValueError, match="method must be 'paper'"):
        PlanOptions(method="optimal", takeoff=PAPER_TAKEOFF)


def test_cli_takeoff(tmp_path, capsys):
    out = tmp_path / "p.json"
    argv = ["plan", "--method", "paper", "--takeoff", ",".join(map(repr, PAPER_TAKEOFF)),
            "-o", str(out)]
    assert main(argv) == EXIT_VIOLATIONS    # the paper's scenario breaks limits (reported)
    assert tuple(json.loads(out.read_text())["takeoff"]["theta"]) == PAPER_TAKEOFF
    assert main(["plan", "--takeoff", "1.01,1.74,1.57"]) == EXIT_INPUT
    assert "--takeoff: not an option of the hoprest method" in capsys.readouterr().err
