"""The hop-to-rest judgement (sim/judge.py) on synthetic tracks with hand-computed answers.

The track: a sole (heel 30 mm behind the ankle, toe 50 mm ahead) standing at
x = 0 until 0.2 s, flying level at ``fly_y`` while the ankle moves on to
``land_x``, and down again from 0.4 s; the COG 0.2 m over the ankle. Sampled
every millisecond; the obstacle 10 x 10 mm, its near edge 50 mm ahead of the
take-off ankle (so its far edge at 60 mm).
"""

import numpy as np
import pytest

from hopbot.model import kinematics as kin
from hopbot.model.robot import load_robot
from hopbot.planner import checks as chk
from hopbot.sim import judge as jd

DT = 0.001
OBSTACLE = chk.Obstacle(height=0.010, length=0.010, near_edge_x=0.050)
HEEL, TOE = 0.030, 0.050


def _track(land_x=0.10, fly_y=0.015, off=(), blips=(), speed=(), heel_up=(), end=2.0,
           lands=True):
    """``off``: (from, to) spans the sole is off the floor after landing; ``blips``:
    times of a single-sample touch in flight; ``speed``: (until, m/s) of COG speed;
    ``heel_up``: (from, to) spans with the toe only down."""
    t = np.round(np.arange(0.0, end + DT / 2, DT), 9)
    air = (t >= 0.2) & ((t < 0.4) | (not lands))
    down = ~air
    for a, b in off:
        down &= ~((t >= a - 1e-12) & (t < b - 1e-12))
    for b in blips:
        down |= np.isclose(t, b)
    x = np.where(t < 0.2, 0.0, np.where(air, land_x * (t - 0.2) / 0.2, land_x))
    y = np.where(air, fly_y, 0.0)
    foot = np.stack([x, y], axis=1)
    heel, toe = foot - [HEEL, 0.0], foot + [TOE, 0.0]
    v = np.zeros_like(foot)
    for until, value in speed:
        v[t < until - 1e-12, 0] = value
    heel_down = down.copy()
    for a, b in heel_up:
        heel_down &= ~((t >= a - 1e-12) & (t < b - 1e-12))
    return jd.Track(t=t, heel_down=heel_down, toe_down=down, foot=foot, heel=heel,
                    cog=foot + [0.0, 0.2], cog_v=v, segments={"sole": (heel, toe)})


def _one(track, end=2.0):
    (hop,) = jd.judge(track, [0.0], [end], OBSTACLE)
    return hop


def test_a_clean_hop_counts_with_its_figures():
    """Lift-off 0.2 s, touchdown 0.4 s, apex 15 mm, landing 100 mm; the level sole
    passes 15 - 10 = 5 mm over the box; the heel lands at 70 mm, 10 mm past its far
    edge; at rest from the touchdown to the end, 1.6 s."""
    h = _one(_track())
    assert h.ok and h.why == "" and h.reasons == ()
    assert h.liftoff == pytest.approx(0.2) and h.touchdown == pytest.approx(0.4)
    assert h.apex == pytest.approx(0.015) and h.landing_x == pytest.approx(0.10)
    assert h.clearance == pytest.approx(0.005) and h.clearance_part == "sole"
    assert h.heel_past == pytest.approx(0.010)
    assert h.contact_gap == 0.0 and h.rest_time == pytest.approx(1.6)


def test_a_foot_through_the_box_fails_clearance_by_its_depth():
    """Flying level at 6 mm the sole crosses the 10 mm box 4 mm below its top."""
    h = _one(_track(fly_y=0.006))
    assert h.reasons == ("clearance",)
    assert h.clearance == pytest.approx(-0.004)
    assert h.why == "clearance -4.0 mm (sole) < 2.0 mm"


def test_a_heel_short_of_the_far_edge_fails():
    """Landing at 80 mm puts the heel at 50 mm, 10 mm short of the far edge at 60 mm
    (and the sole, on the floor across the box, 10 mm inside it)."""
    h = _one(_track(land_x=0.08))
    assert h.heel_past == pytest.approx(-0.010)
    assert h.clearance == pytest.approx(-0.010)
    assert h.reasons == ("clearance", "heel short")
    assert "heel 10.0 mm short of the far edge" in h.why


def test_a_15_ms_contact_loss_fails_and_a_9_ms_one_counts():
    h = _one(_track(off=[(0.6, 0.615)]))
    assert h.contact_gap == pytest.approx(0.015)
    assert h.reasons == ("contact lost",)
    assert h.why == "contact lost 15.0 ms after touchdown"
    assert _one(_track(off=[(0.6, 0.609)])).ok


def test_a_robot_not_at_rest_long_enough_fails():
    """COG at 2 cm/s until 1.7 s: at rest the last 0.3 s of the 0.5 s asked; with the
    heel up until 1.6 s (COG still): 0.4 s."""
    h = _one(_track(speed=[(1.7, 0.02)]))
    assert h.rest_time == pytest.approx(0.3)
    assert h.reasons == ("not at rest",)
    assert h.why == "at rest 0.30 s of the 0.50 s before the next push-off"
    h = _one(_track(heel_up=[(0.4, 1.6)]))
    assert h.rest_time == pytest.approx(0.4) and h.reasons == ("not at rest",)
    # 9 mm/s is at rest
    assert _one(_track(speed=[(1.7, 0.009)])).ok


def test_a_touch_shorter_than_the_hold_is_not_the_touchdown():
    """A 1 ms touch at 0.3 s (the switch's debounce is 2 ms) is chatter: the touchdown
    stays at 0.4 s and the landing at 100 mm."""
    h = _one(_track(blips=[0.3]))
    assert h.touchdown == pytest.approx(0.4) and h.landing_x == pytest.approx(0.10)
    assert h.ok


def test_a_sole_skipping_before_the_flight_is_not_the_lift_off():
    """Off the floor 20 ms from 0.1 s, 3 ms at 0.15 s, 1 ms at 0.17 s (a flight lasts
    30 ms at least): the lift-off is the flight's, at 0.2 s, and the hop counts; a
    30 ms loss from 0.1 s is the lift-off, so the hop lands at 0.13 s where it left;
    with no loss at all there is no lift-off."""
    h = _one(_track(off=[(0.1, 0.12), (0.15, 0.153), (0.17, 0.171)]))
    assert h.liftoff == pytest.approx(0.2) and h.ok
    h = _one(_track(off=[(0.1, 0.13)]))
    assert h.liftoff == pytest.approx(0.1) and h.touchdown == pytest.approx(0.13)
    assert h.landing_x == 0.0 and "heel short" in h.reasons
    assert _one(_track(blips=np.arange(0.2, 0.4, DT))).reasons == ("no lift-off",)


def test_a_flight_that_never_lands():
    h = _one(_track(lands=False))
    assert h.reasons == ("no touchdown",) and not h.ok
    assert np.isnan(h.touchdown) and h.liftoff == pytest.approx(0.2)


def test_each_hop_places_the_box_at_its_own_take_off_foot():
    """Two hops of 100 mm: the second's box starts at 150 mm, so its heel lands 10 mm
    past it as the first's does; a hop the track never reaches is not judged."""
    a = _track()
    b = _track()
    shift = np.array([0.10, 0.0])
    two = jd.Track(t=np.r_[a.t, b.t[1:] + 2.0],
                   heel_down=np.r_[a.heel_down, b.heel_down[1:]],
                   toe_down=np.r_[a.toe_down, b.toe_down[1:]],
                   foot=np.vstack([a.foot, b.foot[1:] + shift]),
                   heel=np.vstack([a.heel, b.heel[1:] + shift]),
                   cog=np.vstack([a.cog, b.cog[1:] + shift]),
                   cog_v=np.vstack([a.cog_v, b.cog_v[1:]]),
                   segments={"sole": (np.vstack([a.heel, b.heel[1:] + shift]),
                                      np.vstack([a.segments["sole"][1],
                                                 b.segments["sole"][1][1:] + shift]))})
    hops = jd.judge(two, [0.0, 2.0, 4.5], [2.0, 4.0, 6.0], OBSTACLE)
    assert len(hops) == 2 and jd.consecutive(hops) == 2
    assert hops[1].heel_past == pytest.approx(0.010)
    assert hops[1].landing_x == pytest.approx(0.10)
    assert hops[1].liftoff == pytest.approx(0.2)     # from its own push-off start, 2.0 s


def test_consecutive_stops_at_the_first_hop_that_fails():
    good, bad = _one(_track()), _one(_track(fly_y=0.006))
    assert jd.consecutive([good, bad, good]) == 1 and jd.consecutive([bad, good]) == 0


def test_track_of_a_robot_has_the_cog_velocity_of_its_motion():
    """The COG velocity from the joint rates (the COG Jacobian) is the COG path's slope
    (central differences of kinematics.cog)."""
    robot = load_robot()
    t = np.linspace(0.0, 0.1, 101)
    theta = np.array([1.2, 2.1, 1.5]) + np.outer(t, [0.8, -1.5, 2.0])
    foot = np.outer(t, [0.3, 0.5])
    tr = jd.Track.of(robot, t, theta, np.tile([0.8, -1.5, 2.0], (101, 1)),
                     foot, np.tile([0.3, 0.5], (101, 1)), np.zeros(101),
                     np.ones(101, bool), np.ones(101, bool))
    cog = foot + kin.cog(robot, theta)
    slope = np.gradient(cog, t, axis=0)
    np.testing.assert_allclose(tr.cog_v[1:-1], slope[1:-1], atol=1e-4)
    np.testing.assert_allclose(tr.heel, foot - [robot.heel, 0.0])
