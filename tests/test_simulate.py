"""Forward simulation (simulate.py): ideal servos on the multibody model.

The plans come from the planner; the simulation sees only their phase
polynomials, robot and obstacle. Reference values come from the plan's own
samples or from physics (ballistic COG, conserved momentum, Carnot's impact
loss), never from a previous run of the simulation.
"""

import json

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from hopbot.cli import EXIT_INPUT, EXIT_OK, EXIT_VIOLATIONS, main
from hopbot.model import dynamics as dyn
from hopbot.planfile import plan_from_dict
from hopbot.sim.simulate import simulate_plan

# The plan integrates theta3 with cumulative Simpson at 0.5 ms and iterates eq 24
# to 1e-10 rad; the simulation integrates the projected equations with DOP853 at
# rtol 1e-10. Both agree to ~1e-9 rad/m; 1e-6 leaves room, while a wrong
# projection or a missing Coriolis term moves the attitude by milliradians.
FLIGHT_TOL = 1e-6


@pytest.fixture(scope="module")
def plans(plan_dicts):
    return {m: plan_dicts[m]
            for m in ("paper", "steady")}


@pytest.fixture(scope="module")
def sims(plans):
    return {m: simulate_plan(plan_from_dict(p), hops=2) for m, p in plans.items()}


def _plan_flight(plan):
    s = plan["samples"]
    fl = np.array(s["phase"]) == "flight"
    t = np.array(s["t"])[fl] - plan["stance"]["duration"]
    return t, np.array(s["theta"])[fl], np.array(s["foot"])[fl]


def _sim_flight(sim, hop):
    """Samples of one hop's final flight, local time from its lift-off."""
    s, h = sim.series, sim.hops[hop]
    m = (s.hop == hop) & (s.phase == "flight") & (s.t >= h.liftoff_time)
    t, keep = np.unique(s.t[m], return_index=True)
    return (t - h.liftoff_time, s.theta[m][keep], s.theta_dot[m][keep],
            s.foot[m][keep] - [h.takeoff_x, 0.0], s.cog[m][keep])


@pytest.mark.parametrize("method", ["paper", "steady"])
def test_flight_matches_plan(plans, sims, method):
    """theta and the foot path equal the planned flight up to the simulated touchdown."""
    t_p, theta_p, foot_p = _plan_flight(plans[method])
    t, theta, _, foot, _ = _sim_flight(sims[method], 0)
    upto = t_p <= t[-1]
    assert upto.sum() > 100
    np.testing.assert_allclose(CubicSpline(t, theta)(t_p[upto]), theta_p[upto],
                               rtol=0, atol=FLIGHT_TOL)
    np.testing.assert_allclose(CubicSpline(t, foot)(t_p[upto]), foot_p[upto],
                               rtol=0, atol=FLIGHT_TOL)


@pytest.mark.parametrize("method", ["paper", "steady"])
def test_touchdown_where_planned_foot_first_meets_ground(plans, sims, method):
    """Touchdown is the planned foot's first descent to Y_F = 0 (the paper's dips early)."""
    t_p, _, foot_p = _plan_flight(plans[method])
    spline = CubicSpline(t_p, foot_p[:, 1])
    roots = [r for r in spline.roots(extrapolate=False)
             if r > 1e-3 and spline(r, 1) <= 0]
    first = min(roots + [t_p[-1]])
    # The steady plan lands tangentially (foot speed ~1e-7 m/s), so a 1e-9 m
    # height error moves its crossing by tens of microseconds.
    assert abs(sims[method].hops[0].flight_time - first) < 1e-4


@pytest.mark.parametrize("method", ["paper", "steady"])
def test_flight_is_ballistic_with_constant_momentum(sims, robot, method):
    """S^T (D q'' + H q' + G) = 0 is right: mu_G constant (eq 18), COG a parabola under g."""
    for hop in range(2):
        t, theta, theta_dot, _, cog = _sim_flight(sims[method], hop)
        mu = dyn.angular_momentum_cog(robot, theta, theta_dot)
        assert np.ptp(mu) < 1e-8 * max(abs(mu).max(), 1e-3)
        fit_y = np.polyfit(t, cog[:, 1], 2)
        assert fit_y[0] == pytest.approx(-robot.gravity / 2, rel=1e-8)
        assert np.abs(np.polyval(fit_y, t) - cog[:, 1]).max() < 1e-9
        fit_x = np.polyfit(t, cog[:, 0], 1)
        assert np.abs(np.polyval(fit_x, t) - cog[:, 0]).max() < 1e-9


def test_liftoff_at_stance_end_and_bounce_after_impact(plans, sims):
    """The paper stance needs GRF_y < 0 just after the impact: the foot bounces, then
    stays down to the planned lift-off, where GRF_y reaches zero."""
    grf0 = plans["paper"]["samples"]["grf"][0][1]
    assert grf0 < -0.1
    for method, sim in sims.items():
        for h in sim.hops:
            assert h.stance_time == pytest.approx(plans[method]["stance"]["duration"], abs=1e-9)
    paper = sims["paper"].hops[0]
    assert len(paper.bounces) == 1
    # "Right after the impact": a skip, not a second flight. The bound is the
    # stance's first tenth, not a timing of the skip, which moves with the
    # library versions (21.6 ms with the lock's, 20 ms once was the bound).
    stance = plans["paper"]["stance"]["duration"]
    assert paper.bounces[0].time - paper.start_time < 0.1 * stance
    assert not sims["steady"].hops[0].bounces


def test_launch_start(plans):
    """From standing, the first lift-off is at the end of the launch phase."""
    sim = simulate_plan(plan_from_dict(plans["paper"]), hops=1, start="launch")
    h = sim.hops[0]
    assert h.first_phase == "launch"
    assert h.stance_time == pytest.approx(plans["paper"]["launch"]["duration"], abs=1e-9)
    np.testing.assert_allclose(sim.series.theta[0], plans["paper"]["launch"]["stand_theta"],
                               atol=1e-12)


def test_impact_energy_and_foot_velocity(sims, robot):
    """Eqs 30-32: the foot stops, and the loss is Carnot's 1/2 dq'^T D_f dq' >= 0."""
    hits = [h.impact for s in sims.values() for h in s.hops]
    hits += [b for s in sims.values() for h in s.hops for b in h.bounces]
    assert max(np.hypot(*i.foot_velocity_before) for i in hits) > 0.05
    for i in hits:
        np.testing.assert_allclose(i.foot_velocity_after, 0.0, atol=1e-12)
        jump = np.subtract(i.q_dot_before, i.q_dot_after)
        carnot = 0.5 * jump @ dyn.flight_mass(robot, np.array(i.q[:3])) @ jump
        assert i.energy_lost >= -1e-12
        assert i.energy_lost == pytest.approx(carnot, rel=1e-9, abs=1e-12)


def _with_flight(plan, change):
    """The plan with its flight phase replaced by change(phase)."""
    return dict(plan, phases=[change(dict(ph)) if ph["name"] == "flight" else ph
                              for ph in plan["phases"]])


def _ankle_waved(ph):
    """Ankle command plus a 0.3 rad bump t^4 (T - t)^2: no jerk at the switch, so a
    foot that stays pinned into the flight command leaves at the same instant."""
    t_f = ph["duration"]
    c = np.array(ph["servo_coeffs"])
    c[0] += 0.3 * np.array([0, 0, 0, 0, t_f ** 2, -2 * t_f, 1]) / (
        (2 * t_f / 3) ** 4 * (t_f / 3) ** 2)
    ph["servo_coeffs"] = c.tolist()
    return ph


@pytest.mark.parametrize("method", ["paper", "steady"])
def test_ankle_command_only_turns_the_massless_foot(plans, sims, method):
    """Waving the flight ankle servo changes the foot angle but not the motion."""
    base = sims[method].hops[0]
    waved = simulate_plan(plan_from_dict(_with_flight(plans[method], _ankle_waved)), hops=1)
    assert waved.hops[0].touchdown_time == pytest.approx(base.touchdown_time, abs=1e-9)
    _, theta0, _, foot0, _ = _sim_flight(sims[method], 0)
    _, theta1, _, foot1, _ = _sim_flight(waved, 0)
    np.testing.assert_allclose(theta1, theta0, atol=1e-9)
    np.testing.assert_allclose(foot1, foot0, atol=1e-9)

    def foot_angle(sim):
        s, h = sim.series, sim.hops[0]
        m = (s.hop == 0) & (s.phase == "flight") & (s.t >= h.liftoff_time)
        return s.foot_angle[m][np.unique(s.t[m], return_index=True)[1]]

    assert np.abs(foot_angle(waved) - foot_angle(sims[method])).max() > 0.1


@pytest.mark.parametrize("method", ["paper", "steady"])
def test_stronger_gravity_lands_sooner(plans, sims, method):
    """The plan executed under 10 % more gravity: the COG falls faster, the flight is
    shorter (the attitude about the COG does not depend on g)."""
    robot = dict(plans[method]["robot"])
    robot["ground"] = dict(robot["ground"], gravity=1.1 * robot["ground"]["gravity"])
    heavy = simulate_plan(plan_from_dict(dict(plans[method], robot=robot)), hops=1).hops[0]
    assert heavy.flight_time < sims[method].hops[0].flight_time - 1e-3


def test_hold_after_flight_polynomial_keeps_momentum(plans, robot):
    """The flight command cut short: after it the servos hold, the joint rates jump
    to zero, and the servo impulse acts along the joints only, so mu_G and the
    COG velocity do not jump."""
    def cut(ph):
        ph["duration"] = 0.7 * ph["duration"]
        return ph

    sim = simulate_plan(plan_from_dict(_with_flight(plans["steady"], cut)), hops=1)
    h = sim.hops[0]
    assert h.flight_time > 0.7 * plans["steady"]["flight"]["duration"] + 1e-3
    t, theta, theta_dot, _, cog = _sim_flight(sim, 0)
    mu = dyn.angular_momentum_cog(robot, theta, theta_dot)
    assert np.ptp(mu) < 1e-8 * abs(mu).max()
    fit_y = np.polyfit(t, cog[:, 1], 2)
    assert np.abs(np.polyval(fit_y, t) - cog[:, 1]).max() < 1e-9


def test_clearance_of_every_hop_matches_plan_checks(plans, sims):
    """Each hop's segment clearance, in its own take-off frame, is the plan's."""
    planned = {c["name"][len("clearance_"):]: c["value"] for c in plans["steady"]["checks"]
               if c["name"].startswith("clearance_")}
    # The body's minimum is at the touchdown, which the tangential landing moves
    # by ~30 us while the body tip moves at ~2 m/s: 0.1 mm.
    for h in sims["steady"].hops:
        assert h.clearance == pytest.approx(planned, abs=1e-4)


def _write(tmp_path, data, name="plan.json"):
    path = tmp_path / name
    path.write_text(json.dumps(data))
    return str(path)


def test_cli_exit_codes(plans, tmp_path, capsys):
    """0: every hop clears and lands; 1: a hop hits the obstacle; 2: bad input."""
    low = dict(plans["steady"], obstacle=dict(plans["steady"]["obstacle"], height=1e-4))
    out = tmp_path / "sim.json"
    assert main(["simulate", _write(tmp_path, low), "--hops", "2", "-o", str(out)]) == EXIT_OK
    result = json.loads(out.read_text())
    assert result["ok"] and len(result["hops"]) == 2
    tall = dict(low, obstacle=dict(low["obstacle"], height=0.5))
    assert main(["simulate", _write(tmp_path, tall)]) == EXIT_VIOLATIONS
    assert "HITS the obstacle" in capsys.readouterr().out
    assert main(["simulate", str(tmp_path / "missing.json")]) == EXIT_INPUT
    assert "cannot read plan" in capsys.readouterr().err
    assert main(["simulate", _write(tmp_path, {"hello": 1}, "x.json")]) == EXIT_INPUT
    assert "not a hopbot plan" in capsys.readouterr().err
    no_phases = {k: v for k, v in low.items() if k != "phases"}
    assert main(["simulate", _write(tmp_path, no_phases, "y.json")]) == EXIT_INPUT
    assert "plan key 'phases' is missing" in capsys.readouterr().err
