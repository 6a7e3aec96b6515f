"""The scenario NLP (planner/hoprest.py): the same targets drive perturbed robots.

Checked without solving: every scenario is a whole cycle of its own robot
(its constraints are the nominal cycle's, written for the scenario's model),
sharing only the targets. A scenario of the nominal robot is the nominal
cycle again, so at the stored seed its rows hold exactly as the nominal ones
do; a heavier robot under the same targets and the same motion breaks its
rest equilibrium by the weight it adds.
"""

import dataclasses

import numpy as np
import pytest

from hopbot.model.spread import Perturbation, Spread, corners
from hopbot.planner import hoprest as hr
from hopbot.planner import hoprest_model as hm
from hopbot.planner import hoprest_plan as hp
from hopbot.planner import hoprest_seed as seeds


def _g_at(nlp: hr.HopToRest, seed: hr.Solution) -> np.ndarray:
    nlp.guess(seed)
    return np.array(nlp.opti.value(nlp.opti.g, nlp.opti.initial())).ravel()


def _rows(nlp: hr.HopToRest, tag: str) -> np.ndarray:
    return np.array([n.endswith(tag) for n in nlp.names])


def test_a_scenario_of_the_nominal_robot_is_the_nominal_cycle(robot, seeded):
    servo, layout, seed = seeded
    same = hr.Scenario("same", robot, servo, hr.Margins())
    nlp = hr.HopToRest(robot, hr.Obstacle(), servo, hr.Margins(), layout, use_cap=3.0,
                       scenarios=(same,))
    plain = hr.HopToRest(robot, hr.Obstacle(), servo, hr.Margins(), layout, use_cap=3.0)
    # the scenario starts from the nominal motion itself
    motion = {"theta_rest": seed.theta_rest, "h_lo": seed.h_lo, "h_td": seed.h_td,
              "x_push": seed.x_push, "x_flight": seed.x_flight, "x_land": seed.x_land}
    g = _g_at(nlp, dataclasses.replace(seed, scenarios={"same": motion}))
    g0 = _g_at(plain, seed)
    mine = _rows(nlp, " (same)")
    nominal = np.flatnonzero(~mine)
    np.testing.assert_allclose(g[nominal], g0, rtol=0, atol=1e-12)
    # the scenario's rows are the nominal cycle's but the rest target's (shared) and
    # the exact settle, which a scenario relaxes to its settle band
    names = [n for n, m in zip(nlp.names, mine) if m]
    assert "rest target (same)" not in names and "settle near rest (same)" in names
    by_name = {}
    for n, v in zip(nlp.names, g):
        by_name.setdefault(n, []).append(v)
    for name in ("rest equilibrium", "push-off continuity", "flight continuity",
                 "impact map", "landing continuity", "lift-off at N = 0"):
        np.testing.assert_allclose(by_name[name + " (same)"], by_name[name], atol=1e-12)


def test_a_heavier_scenario_feels_its_own_weight(robot, seeded):
    """10 % more mass in every segment: at the nominal rest posture and targets the
    ankle, knee and hip carry 10 % more gravity torque, so the rest equilibrium's
    residual (theta'') is no longer zero, while the nominal one stays zero."""
    servo, layout, seed = seeded
    heavy = Perturbation(mass_scale=(1.1,) * 3, inertia_scale=(1.1,) * 3).robot(robot, servo)
    sc = hr.Scenario("heavy", heavy, heavy.servo, hr.SCENARIO_MARGINS)
    nlp = hr.HopToRest(robot, hr.Obstacle(), servo, hr.Margins(), layout, use_cap=3.0,
                       scenarios=(sc,))
    motion = {"theta_rest": seed.theta_rest, "h_lo": seed.h_lo, "h_td": seed.h_td,
              "x_push": seed.x_push, "x_flight": seed.x_flight, "x_land": seed.x_land}
    g = _g_at(nlp, dataclasses.replace(seed, scenarios={"heavy": motion}))
    names = np.array(nlp.names)
    rest = g[names == "rest equilibrium"]
    rest_heavy = g[names == "rest equilibrium (heavy)"]
    assert np.abs(rest).max() < 1e-6
    assert np.abs(rest_heavy).max() > 1e-2
    # started from its rollout instead, the heavy robot rests where its servos
    # hold its own weight: a posture of its own, in equilibrium
    g = _g_at(nlp, seed)
    assert np.abs(g[names == "rest equilibrium (heavy)"]).max() < 1e-8
    rolled = hm.rollout(sc, seed, layout, servo.frame)["theta_rest"]
    assert np.abs(rolled - seed.theta_rest).max() > 1e-3


def test_the_corners_are_the_spreads_ends(robot):
    s = Spread()
    c = corners(s)
    weak, strong = c["weak"], c["strong"]
    assert weak.mass_scale == (1 + s.mass,) * 3 and strong.mass_scale == (1 - s.mass,) * 3
    assert weak.servo_gain == 1 - s.gain and strong.servo_gain == 1 + s.gain
    assert weak.rotor_inertia == s.rotor_inertia[1] and strong.rotor_inertia == s.rotor_inertia[0]
    sv = weak.servo(robot.servo)
    assert sv.kp == pytest.approx(0.7 * robot.servo.kp)
    assert sv.no_load_speed == pytest.approx(0.8 * robot.servo.no_load_speed)
    # the line keeps its stall torque: back-EMF damping = stall / no-load speed
    assert sv.damping == pytest.approx(sv.stall_torque / sv.no_load_speed)


def test_an_unknown_corner_is_refused_by_name(robot):
    with pytest.raises(ValueError, match="no corner of the spread named middling"):
        hp.cycle_scenarios(robot, robot.servo, ("weak", "middling"))


def test_the_scenarios_follow_the_planned_servo(robot):
    """The corners perturb the servo the plan is made for (scaled, its frame rate),
    not the robot file's."""
    servo, _ = hp.cycle_servo(robot, hp.CycleOptions(servo_scale=2.0, frame_rate=330.0))
    (weak,) = hp.cycle_scenarios(robot, servo, ("weak",))
    assert weak.servo.frame_rate == 330.0
    assert weak.servo.stall_torque == pytest.approx(2 * robot.servo.stall_torque)
    assert weak.robot.total_mass == pytest.approx(1.1 * robot.total_mass)
    assert weak.margins == hr.SCENARIO_MARGINS


def test_a_seed_keeps_its_scenarios_and_is_preferred_for_them(seeded, tmp_path):
    """A solution's scenario motion survives the seed file; a scenario solve picks a
    seed that carries all its scenarios over an earlier one that does not."""
    import json
    servo, layout, seed = seeded
    motion = {"theta_rest": seed.theta_rest + 0.01, "h_lo": 0.5 * seed.h_lo,
              "h_td": seed.h_td, "x_push": seed.x_push, "x_flight": seed.x_flight,
              "x_land": seed.x_land, "hop": 0.1}
    with_weak = dataclasses.replace(seed, scenarios={"weak": motion})
    ob = hr.Obstacle()
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    a.write_text(json.dumps(seeds.solution_to_dict(seed, servo, ob)))
    b.write_text(json.dumps(seeds.solution_to_dict(with_weak, servo, ob)))
    back = seeds.solution_from_dict(json.loads(b.read_text()))
    np.testing.assert_array_equal(back.scenarios["weak"]["x_land"], seed.x_land)
    assert back.scenarios["weak"]["h_lo"] == 0.5 * seed.h_lo
    assert seeds.load_seed(servo, layout, [a, b]).scenarios == {}
    assert set(seeds.load_seed(servo, layout, [a, b], scenarios=("weak",)).scenarios) == {"weak"}
    # a scenario no seed carries: the first seed that fits, as without scenarios
    assert seeds.load_seed(servo, layout, [a, b], scenarios=("strong",)).scenarios == {}


def test_the_rollout_of_the_nominal_robot_is_the_solution(robot, seeded):
    """Simulating a solution's own targets through its own robot gives back its
    shooting nodes (the defects of an optimum are zero); a heavier robot under the
    same targets lands elsewhere."""
    servo, layout, seed = seeded
    d = hm.rollout(hr.Scenario("same", robot, servo, hr.Margins()), seed, layout, servo.frame)
    for key in ("x_push", "x_flight", "x_land"):
        np.testing.assert_allclose(d[key], getattr(seed, key), atol=1e-5)
    heavy = Perturbation(mass_scale=(1.1,) * 3).robot(robot, servo)
    h = hm.rollout(hr.Scenario("heavy", heavy, heavy.servo, hr.SCENARIO_MARGINS), seed,
                   layout, servo.frame)
    assert abs(h["x_flight"][-1][3] - seed.x_flight[-1][3]) > 1e-3


def test_the_rollout_finds_the_nominal_events_where_the_optimum_put_them(robot, seeded):
    """At the optimum the normal force reaches zero at the lift-off and the foot the
    floor at the touchdown: searched for in the nominal robot's rollout, both are
    found in the planned frames at the planned fractions."""
    servo, layout, seed = seeded
    same = hr.Scenario("same", robot, servo, hr.Margins())
    d = hm.rollout(same, seed, layout, servo.frame, find_shift=True)
    assert d["shift"] == (0, 0)
    assert d["h_lo"] == pytest.approx(seed.h_lo, abs=1e-5)
    assert d["h_td"] == pytest.approx(seed.h_td, abs=1e-5)
    # a softer, slower servo under the same targets lands later or not at all in
    # the planned frame: the touchdown moves
    weak = corners()["weak"].robot(robot, servo)
    w = hm.rollout(hr.Scenario("weak", weak, weak.servo, hr.SCENARIO_MARGINS), seed, layout,
                   servo.frame, find_shift=True)
    assert (w["shift"], round(w["h_td"], 5)) != ((0, 0), round(seed.h_td, 5))
    n_push = layout.n_push + w["shift"][0]
    assert len(w["x_push"]) == n_push + 1
    assert len(w["x_flight"]) == layout.n_flight - w["shift"][0] + w["shift"][1] + 2


def test_a_scenario_comes_in_by_fractions_of_its_perturbation(robot):
    """The homotopy's stages: 0 is the nominal robot, 1 the corner, in between the
    factors linearly and the rotor inertia geometrically."""
    servo = robot.servo
    (weak,) = hp.cycle_scenarios(robot, servo, ("weak",))
    s = Spread()
    half = weak.toward(0.5, robot, servo)
    assert half.robot.total_mass == pytest.approx((1 + s.mass / 2) * robot.total_mass)
    assert half.servo.kp == pytest.approx((1 - s.gain / 2) * servo.kp)
    assert half.servo.rotor_inertia == pytest.approx(
        (servo.rotor_inertia * s.rotor_inertia[1]) ** 0.5)
    assert half.servo.deadband_us == pytest.approx((servo.deadband_us + s.deadband_us[1]) / 2)
    nominal = weak.toward(0.0, robot, servo)
    assert nominal.servo == servo and nominal.robot.total_mass == pytest.approx(robot.total_mass)
    assert weak.toward(1.0, robot, servo) is weak


def test_the_landing_margin_rows_are_the_capture_point_and_the_cog(robot, seeded):
    """Margins.capture: at every landing node the COG and its capture point
    (x + vx sqrt(y / g), the point over which the COG comes to rest with the
    centre of pressure held there) keep that far inside the sole, and by half a
    frame's sweep more (|rate| T / 2: between nodes a figure may pass its node
    value by that much). At the seed the rows equal the same figures from the
    kinematics (model/kinematics.py): the COG's rate by central differences
    along the joint speeds, the capture point's by central differences along
    the stance dynamics integrated a microsecond either way under the node's
    held target; and the seed's landing breaks the margin."""
    from hopbot.model import kinematics as kin
    servo, layout, seed = seeded
    nlp = hr.HopToRest(robot, hr.Obstacle(), servo, hr.Margins(capture=0.01), layout,
                       use_cap=3.0)
    g = _g_at(nlp, seed)
    names = np.array(nlp.names)
    lb = np.array(nlp.opti.value(nlp.opti.lbg)).ravel()
    ub = np.array(nlp.opti.value(nlp.opti.ubg)).ravel()
    lay, T = layout, servo.frame
    j = lay.n_push + lay.n_flight - 1
    held = [seed.targets[j]] + [seed.targets[j + k] for k in range(1, lay.n_land + 1)] \
        + [seed.targets[j + lay.n_land]]

    def figures(x):
        c = kin.cog(robot, x[:3])
        vx = kin.cog_jacobian(robot, x[:3])[0] @ x[3:]
        return c[0], c[0] + vx * np.sqrt(c[1] / robot.gravity)

    eps, model = 1e-6, nlp.m
    cg, cp, cg_rate, cp_rate = [], [], [], []
    for x, u in zip(seed.x_land, held):
        a, b = figures(x)
        cg.append(a)
        cp.append(b)
        ahead = figures(hm.Model.simulate(model.f_stance, x, u, eps, 1))
        back = figures(hm.Model.simulate(model.f_stance, x, u, -eps, 1))
        cg_rate.append((ahead[0] - back[0]) / (2 * eps))
        cp_rate.append((ahead[1] - back[1]) / (2 * eps))
    n = len(cg)
    for name, v, w in (("landing capture point in the sole", cp, cp_rate),
                       ("landing COG over the sole", cg, cg_rate)):
        rows = names == name
        sweep = 0.5 * T * np.abs(w)
        # against the heel-side bound, then the toe side
        np.testing.assert_allclose(g[rows], np.r_[np.array(v) - sweep, np.array(v) + sweep],
                                   rtol=0, atol=1e-6)
        np.testing.assert_allclose(lb[rows][:n], -robot.heel + 0.01)
        np.testing.assert_allclose(ub[rows][n:], robot.toe - 0.01)
    # the seed lands with its COG behind the heel: those rows break the margin
    assert min(cg) < -robot.heel


def test_the_plan_checks_its_landing_margin_on_the_predicted_motion(robot, seeded):
    """With Margins.capture the plan's checks hold the predicted landing (every
    sample, not only the nodes) to it: the seed lands with its COG behind the
    heel, so the COG's heel check fails by at least what its nodes show; without
    the margin there is no such check."""
    from hopbot.model import kinematics as kin
    servo, layout, seed = seeded
    m = hr.Margins(capture=0.01)
    checks = {c.name: c for c in hp.make_plan(robot, servo, seed, hr.Obstacle(), m,
                                               best_attempt=True).checks}
    names = {f"landing_{w}_{e}" for w in ("cog", "capture") for e in ("toe", "heel")}
    assert names <= set(checks)
    behind = -min(kin.cog(robot, x[:3])[0] for x in seed.x_land)     # m behind the ankle
    heel = checks["landing_cog_heel"]
    assert not heel.ok and heel.limit == pytest.approx(robot.heel - 0.01)
    assert heel.value >= behind - 1e-9
    plain = hp.make_plan(robot, servo, seed, hr.Obstacle(), hr.Margins(), best_attempt=True)
    assert not names & {c.name for c in plain.checks}
