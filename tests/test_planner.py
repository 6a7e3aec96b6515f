"""The default planner end to end: plan -> every limit holds -> the simulation clears.

The limits are re-derived here from the plan's samples and polynomials with
finite differences and the equations of motion, not read from the plan's
own checks.
"""

import numpy as np
import pytest

from hopbot import cli
from hopbot.model import dynamics as dyn
from hopbot.model import kinematics as kin
from hopbot.planner import PlanError, PlanOptions, optimal, plan_hop
from hopbot.planner.limits import highest_obstacle
from hopbot.poly import evaluate
from hopbot.sim.simulate import simulate_plan


def test_default_plan_passes_every_check(planned):
    plan = planned["optimal"]
    assert plan.checks and not plan.failed, [c.describe() for c in plan.failed]


@pytest.mark.slow
def test_cold_start_finds_a_plan_too(robot):
    """Without the stored nominal cycle the optimizer still finds a hop."""
    plan = plan_hop(robot, 0.01, 0.01, PlanOptions(warm_start=False))
    assert not plan.failed, [c.describe() for c in plan.failed]
    assert plan.choices["optimizer_iterations"] > 0


def test_servo_limits_hold_on_the_samples(robot, plan_dicts):
    s = plan_dicts["optimal"]["samples"]
    t, servo = np.array(s["t"]), np.array(s["servo"])
    speed = np.abs(np.diff(servo, axis=0) / np.diff(t)[:, None])
    assert speed.max() <= robot.servo.no_load_speed * 1.001
    assert np.all(servo >= robot.range_min - 1e-9) and np.all(servo <= robot.range_max + 1e-9)
    stance = np.array(s["phase"]) == "stance"
    th, thd, thdd = (np.array(s[k])[stance] for k in ("theta", "theta_dot", "theta_ddot"))
    torque = dyn.stance_torques(robot, th, thd, thdd)
    assert np.abs(torque).max() <= robot.servo.stall_torque * (1 + 1e-9)


def test_contact_holds_in_stance(robot, plan_dicts):
    """N >= 0, |F_x| <= mu N and the CoP -tau_F / N on the sole (eq 3 forces)."""
    s = plan_dicts["optimal"]["samples"]
    stance = np.array(s["phase"]) == "stance"
    th, thd, thdd = (np.array(s[k])[stance][:-1] for k in ("theta", "theta_dot", "theta_ddot"))
    # The GRF from Newton on the whole robot: M (a_G + g).
    acc = (np.einsum("nij,nj->ni", kin.cog_jacobian(robot, th), thdd)
           + np.einsum("nij,nj->ni", kin.cog_jacobian_dot(robot, th, thd), thd))
    grf = robot.total_mass * (acc + np.array([0.0, robot.gravity]))
    np.testing.assert_allclose(grf, np.array(s["grf"])[stance][:-1], atol=1e-9)
    n = grf[:, 1]
    assert n.min() >= -1e-6
    assert np.all(np.abs(grf[:, 0]) <= robot.friction * n + 1e-6)
    ankle = dyn.stance_torques(robot, th, thd, thdd)[:, 0]
    assert np.all(-ankle <= robot.toe * n + 1e-6) and np.all(ankle <= robot.heel * n + 1e-6)


def test_phases_join_smoothly(plan_dicts):
    """Consecutive polynomials meet in angle, rate and acceleration (steady cycle)."""
    phases = plan_dicts["optimal"]["phases"]
    cycle = [p for p in phases if p["name"] != "launch"]
    order = cycle + cycle[:1]     # ... stance ends where the flight begins
    for a, b in zip(order[:-1], order[1:]):
        if a["ends_on"] == "touchdown":
            continue              # the impact changes the rates (eqs 30-34)
        for d in range(3):
            end = evaluate(np.array(a["servo_coeffs"]), np.array(a["duration"]), d)
            start = evaluate(np.array(b["servo_coeffs"]), np.array(0.0), d)
            np.testing.assert_allclose(end, start, atol=1e-6 * 10 ** d)
    launch_end = [p for p in phases if p["name"] == "launch"][-1]
    for d in range(3):
        np.testing.assert_allclose(
            evaluate(np.array(launch_end["servo_coeffs"]), np.array(launch_end["duration"]), d),
            evaluate(np.array(cycle[0]["servo_coeffs"]), np.array(0.0), d), atol=1e-6 * 10 ** d)


def test_simulation_clears_the_obstacle(plan_files):
    plan = plan_files["optimal"]
    sim = simulate_plan(plan, hops=3)
    assert sim.ok, sim.failure
    margin = plan.obstacle.margin
    for hop in sim.hops:
        assert min(hop.clearance.values()) >= margin - 1e-4
        assert hop.liftoff_time - hop.start_time == pytest.approx(
            plan.phase("stance").duration, abs=1e-3)
        assert hop.flight_time == pytest.approx(plan.phase("flight").duration, abs=1e-3)
        # The planned stance starts in the simulated post-impact state (eqs 30-34).
        assert np.abs(hop.impact.rate_jump).max() < 1e-5


@pytest.mark.slow
def test_too_high_an_obstacle_names_the_binding_limit(robot, capsys):
    code = cli.main(["plan", "--obstacle-height", "0.2"])
    err = capsys.readouterr().err
    assert code == cli.EXIT_INFEASIBLE
    assert "within the limits" in err and "against its limit" in err and "at t =" in err


@pytest.mark.slow
def test_limit_search_brackets_a_feasible_height(robot):
    found = highest_obstacle(robot, 0.01, PlanOptions(), start=0.01, tolerance=0.01)
    assert found.height is not None and found.plan is not None
    assert not found.plan.failed
    assert found.plan.obstacle.height == pytest.approx(found.height)
    assert found.upper is not None and found.upper > found.height
    assert [a.feasible for a in found.attempts if a.height == found.upper] == [False]
    assert "against its limit" in found.binding


def test_a_seed_that_builds_no_cycle_is_a_plan_error(robot):
    """PlanOptions(seed=...) of the right size that builds no motion: PlanError naming it."""
    size = len(optimal._Cycle(robot, 0.01, 0.01, PlanOptions(), optimal._NODES[0]).seed())
    with np.errstate(invalid="ignore", divide="ignore"):
        with pytest.raises(PlanError, match="start builds no hop cycle"):
            plan_hop(robot, 0.01, 0.01, PlanOptions(seed=(0.0,) * size))
