"""Issue 12's acceptance in MuJoCo: a hop-to-rest plan that keeps every margin makes
five hops in a row through the servo model, as planned (a 330 Hz solve and a
MuJoCo replay of minutes: slow).

The S777 at 50 Hz has no cycle within the margins (docs/hop-to-rest.md); the
smallest servo of the study that keeps them is twice the S777's torque, speed
and gain at 330 Hz (a digital servo), so that is the one played here, planned
as `hopbot plan --servo-scale 2 --frame-rate 330` plans it (from its stored
seed when that fits).
"""

import pytest

from hopbot.planfile import plan_file
from hopbot.planner import hoprest as hr
from hopbot.planner.hoprest_plan import CycleOptions, plan_cycle
from hopbot.sim import servo_replay as sr
from hopbot.table import layout

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def digital(robot):
    return plan_cycle(robot, hr.Obstacle(), CycleOptions(servo_scale=2.0, frame_rate=330.0),
                      pulse_step_us=1e6 / layout.TIMER_HZ)


@pytest.fixture(scope="module")
def digital_plan(digital):
    assert digital.solution.ok, digital.solution.status
    return digital.plan


def test_the_plan_keeps_every_margin(digital, digital_plan):
    assert digital.binding == "", digital.binding
    failed = [c.describe() for c in digital_plan.checks if not c.ok]
    assert not failed, failed


def test_five_hops_to_rest_in_mujoco_as_planned(digital_plan):
    """Each hop clears the box by 2 mm (whole robot), lands its heel past the far
    edge, keeps contact, comes to rest; lift-off within 5 ms, apex within 3 mm,
    landing within 5 mm of the plan (issue 12)."""
    pf = plan_file(digital_plan)
    rep = sr.replay(pf, sr.ReplayOptions(hops=5))
    assert rep.good_hops == 5, [h.why(rep.options) for h in rep.hops]
    planned = sr.planned_figures(pf)
    for h in rep.hops:
        assert abs(h.liftoff - planned["liftoff"]) <= 0.005
        assert abs(h.apex - planned["apex"]) <= 0.003
        assert abs(h.landing_x - planned["landing_x"]) <= 0.005
