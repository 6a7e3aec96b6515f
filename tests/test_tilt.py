"""The flight's tilt from the spread of the masses and inertias (planner/tilt.py):
its derivatives against finite differences of the numpy dynamics (eq 18-19),
and its first-order prediction against the planner's rollout of a perturbed
robot."""

import json
from dataclasses import replace
from importlib.resources import files

import casadi as ca
import numpy as np
import pytest

from hopbot.model import dynamics as dyn
from hopbot.model.spread import Perturbation, Spread
from hopbot.planner import hoprest as hr
from hopbot.planner import hoprest_model as hm
from hopbot.planner import hoprest_plan as hp
from hopbot.planner import hoprest_stages as hs
from hopbot.planner import tilt
from hopbot.planner.hoprest_seed import solution_from_dict


def _attitude_rate(robot, th, thd, th_lo, thd_lo):
    """theta1' in flight from mu_G conserved (eq 18), by the numpy dynamics."""
    mu = dyn.angular_momentum_cog(robot, th_lo, thd_lo)
    f = dyn.momentum_coefficients(robot, th)
    q1d, q2d = thd[1] - thd[0], thd[2] - thd[1]
    return (mu - (f[1] + f[2]) * q1d - f[2] * q2d) / f.sum()


@pytest.mark.parametrize("spread", [Spread(), Spread(mass=0.05, inertia=0.2)])
def test_rate_sensitivity_is_the_finite_difference_of_the_dynamics(robot, spread):
    rng = np.random.default_rng(3)
    fn = tilt.rate_sensitivity(robot, spread)
    for _ in range(4):
        th, th_lo = rng.uniform(0.3, 2.5, 3), rng.uniform(0.3, 2.5, 3)
        thd, thd_lo = rng.uniform(-8, 8, 3), rng.uniform(-8, 8, 3)
        got = np.array(fn(th, thd, th_lo, thd_lo)).ravel()
        want = []
        for kind, frac in (("mass", spread.mass), ("inertia", spread.inertia)):
            for i in range(3):
                h = 1e-6
                up, dn = np.ones(3), np.ones(3)
                up[i], dn[i] = 1 + h, 1 - h
                pick = (lambda s: robot.scaled(s)) if kind == "mass" else (
                    lambda s: robot.scaled(1.0, s))
                d = (_attitude_rate(pick(up), th, thd, th_lo, thd_lo)
                     - _attitude_rate(pick(dn), th, thd, th_lo, thd_lo)) / (2 * h)
                want.append(d * frac / np.sqrt(3))      # per sd of the relative factor
        np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-9)


def test_an_inertias_term_is_its_segments_change_of_turning_rate(robot):
    """d theta1' / d I_k = (w_k(lift-off) - w_k) / (f1 + f2 + f3) in a flight whose
    attitude rate is the one mu_G gives (docs/closed-loop.md)."""
    rng = np.random.default_rng(5)
    th, th_lo = rng.uniform(0.3, 2.5, 3), rng.uniform(0.3, 2.5, 3)
    q_rate, thd_lo = rng.uniform(-5, 5, 2), rng.uniform(-5, 5, 3)
    f = dyn.momentum_coefficients(robot, th)
    mu = dyn.angular_momentum_cog(robot, th_lo, thd_lo)
    w1 = (mu - (f[1] + f[2]) * q_rate[0] - f[2] * q_rate[1]) / f.sum()
    w = w1 + np.r_[0.0, q_rate[0], q_rate.sum()]
    got = np.array(tilt.rate_sensitivity(robot)(th, w, th_lo, thd_lo)).ravel()[3:]
    sd = Spread().inertia / np.sqrt(3) * robot.inertias
    np.testing.assert_allclose(got / sd, (thd_lo - w) / f.sum(), rtol=1e-9)


def test_tilt_terms_want_one_step_between_states(robot):
    with pytest.raises(ValueError, match="5 flight states need 4 time steps, got 3"):
        tilt.tilt_terms(robot, ca.DM.zeros(3, 5), ca.DM.zeros(3, 5), ca.DM.zeros(6), [0.01] * 3)


def test_a_still_flight_does_not_tip(robot):
    """No joint motion and no spin: no mass or inertia can tip the flight."""
    th = np.tile([0.8, 2.3, 1.4], (20, 1))
    spread_, terms = tilt.tilt_spread(robot, np.linspace(0, 0.15, 20), th, np.zeros((20, 3)))
    assert spread_ == 0.0 and terms.shape == (6,)


@pytest.fixture(scope="module")
def damped(robot):
    """The stored damped seed (2 x S777, 330 Hz, kd 0.5 x 2) and its servo."""
    data = json.loads((files("hopbot.data") / "seeds" / "x2-330hz-damped.json").read_text())
    servo, layout = hp.cycle_servo(robot, hp.CycleOptions(
        servo_scale=2, frame_rate=330, derivative_gain=data["derivative_gain"] / 2))
    return servo, layout, solution_from_dict(data)


@pytest.mark.parametrize("segment", [1, 2])
def test_tilt_predicts_the_rollout_of_a_perturbed_inertia(robot, damped, segment):
    """The planner's rollout of the same targets on a robot with one segment's
    inertia one sd up touches down tipped by the predicted term, within 10 %
    (the rest is the push-off's and the servos' response to the changed load)."""
    servo, layout, sol = damped
    T = servo.frame
    terms = tilt.solution_terms(robot, sol, T)

    def touchdown(p):
        r = p.robot(robot, servo)
        sc = hr.Scenario("p", r, r.servo, hr.SCENARIO_MARGINS)
        return hm.rollout(sc, sol, layout, T)["x_flight"][-1, 0]
    scale = [1.0] * 3
    scale[segment] = 1 + Spread().inertia / np.sqrt(3)
    moved = touchdown(Perturbation(inertia_scale=tuple(scale))) - touchdown(Perturbation())
    want = terms[3 + segment]
    assert abs(want) > 2e-3          # the case tests something
    assert moved == pytest.approx(want, rel=0.10)


def test_the_tilt_objective_defines_its_terms_in_the_last_rows(robot, seeded):
    """The tilt objective appends its terms' definition as the NLP's last rows (a
    least-drive solution starts it with its multipliers), the terms start at the
    seed's own tilt, and the objective is their sum of squares (with the
    targets' smoothing)."""
    servo, layout, seed = seeded
    plain = hr.HopToRest(robot, hr.Obstacle(), servo, hr.Margins(), layout)
    nlp = hr.HopToRest(robot, hr.Obstacle(), servo, hr.Margins(), layout, objective="tilt")
    assert plain.n_tilt_rows == 0 and plain.tilt is None
    assert nlp.n_tilt_rows == len(tilt.TERMS)
    assert nlp.opti.ng == plain.opti.ng + nlp.n_tilt_rows
    assert nlp.names[:plain.opti.ng] == plain.names
    assert nlp.names[-nlp.n_tilt_rows:] == ["flight tilt terms"] * 6
    nlp.guess(seed)
    start = np.array(nlp.opti.value(nlp.tilt[0], nlp.opti.initial())).ravel()
    T, n = servo.frame, len(seed.x_flight)
    steps = [T - seed.h_lo] + [T] * (n - 3) + [seed.h_td]
    fl = seed.x_flight.T
    want = np.array(tilt.tilt_terms(robot, ca.DM(fl[:3]), ca.DM(fl[6:9]),
                                    ca.DM(seed.x_push[-1]), steps)).ravel()
    np.testing.assert_allclose(start, want, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(tilt.solution_terms(robot, seed, T), want, rtol=1e-12,
                               atol=1e-15)
    objective = float(nlp.opti.value(nlp.opti.f, nlp.opti.initial()))
    reg = float(nlp.opti.value(nlp.reg, nlp.opti.initial()))
    assert objective == pytest.approx(hr.TILT_WEIGHT * float(want @ want) + reg, rel=1e-12)


def test_the_plans_tilt_is_its_dense_flights(robot, damped):
    """flight_tilt reads the plan's dense predicted flight: within 1 % of the
    trapezoid over the optimizer's nodes at 330 Hz (at 50 Hz 6 %)."""
    servo, layout, seed = damped
    plan = hp.make_plan(replace(robot, servo=servo), servo, seed, hr.Obstacle(), hr.Margins())
    spread, terms = hp.flight_tilt(plan)
    assert spread == pytest.approx(np.linalg.norm(terms)) and spread > 0.005
    nodes = tilt.solution_terms(robot, seed, servo.frame)
    assert spread == pytest.approx(np.linalg.norm(nodes), rel=0.01)


def test_the_tilt_stage_follows_the_least_drive_one_within_the_cap(robot, seeded,
                                                                   monkeypatch):
    """From a seed: the least-drive stage, then the tilt stage with the drive capped
    at the margin (IPOPT replaced by a stand-in: what is under test is the sequence
    of problems); above the cap at its least drive, no tilt stage."""
    import dataclasses
    servo, layout, seed = seeded
    posed = []

    def solve(self, init=None, max_iter=3000, verbose=False, ipopt_options=None):
        posed.append((self.objective, self.use_cap, self.n_tilt_rows))
        return dataclasses.replace(init, peak_use=drive)
    monkeypatch.setattr(hr.HopToRest, "solve", solve)
    drive = 0.8
    stages = hs.solve_staged(robot, hr.Obstacle(), servo, hr.Margins(), layout,
                             objective="tilt", seed=seed)
    assert posed == [("use", 3.0, 0), ("tilt", hr.Margins().use, 6)]
    assert stages[-1].values["stage"] == "least tilt spread within 0.85 of the line"
    posed.clear()
    drive = 0.9
    hs.solve_staged(robot, hr.Obstacle(), servo, hr.Margins(), layout, objective="tilt",
                    seed=seed)
    assert posed == [("use", 3.0, 0)]
