"""Issue 12's acceptance in MuJoCo, and issue 13's in the loop (the firmware in simavr):
a hop-to-rest plan that keeps every margin makes five hops in a row through the
servo model, as planned (a 330 Hz solve and minutes of simulation: slow).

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
from hopbot.sim import judge, sil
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


def test_five_hops_to_rest_in_mujoco_as_planned(digital_plan):
    """Each hop clears the box by 2 mm (whole robot), lands its heel past the far
    edge, keeps contact, comes to rest; lift-off within 5 ms, apex within 3 mm,
    landing within 5 mm of the plan (issue 12)."""
    pf = plan_file(digital_plan)
    rep = sr.replay(pf, sr.ReplayOptions(hops=5))
    assert rep.good_hops == 5, [h.why for h in rep.hops]
    planned = judge.planned_figures(pf)
    for h in rep.hops:
        assert abs(h.liftoff - planned["liftoff"]) <= 0.005
        assert abs(h.apex - planned["apex"]) <= 0.003
        assert abs(h.landing_x - planned["landing_x"]) <= 0.005


def test_five_hops_to_rest_in_the_loop_as_planned(digital_plan, loop_fw):
    """The firmware plays the plan's table in simavr, the robot hops in MuJoCo with the
    plan robot's servo and the nominal model: five hops in a row count, lift-off
    within 5 ms, apex within 3 mm, landing x within 5 mm of the plan, faster than
    real time (issue 13)."""
    pf = plan_file(digital_plan)
    r = sil.run_sil(pf, loop_fw, sil.SilOptions(hops=5))
    assert r.consecutive_ok() == 5, sil.summary(r)
    for h in r.judged:
        e = h.errors(r.planned_figures)
        assert abs(e["liftoff"]) <= 0.005 and abs(e["apex"]) <= 0.003
        assert abs(e["landing_x"]) <= 0.005
    assert r.realtime_factor > 1.0
