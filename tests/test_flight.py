"""Flight planning (eqs 15-24): ballistic, momentum-consistent, lands as asked."""

import numpy as np
import pytest

from hopbot.model import dynamics as dyn
from hopbot.planner.flight import FlightSpec, plan_flight

SPEC = FlightSpec(duration=0.15, takeoff=(1.28, 1.82, 1.47), touchdown=(1.35, 2.15, 1.40),
                  k=(0.3, 0.5, 0.0, 0.2), shape=(0.1e6, -0.2e6, 0.3e6))


@pytest.fixture(scope="module")
def flight(robot):
    return plan_flight(robot, SPEC)


def test_motion_satisfies_flight_equations(robot, flight):
    """All five Lagrange equations hold with zero ankle torque (residual ~ 0)."""
    assert flight.residual < 1e-9


def test_momentum_about_cog_is_conserved(robot, flight):
    """mu_G is the same at every sample (eq 18)."""
    mu = dyn.angular_momentum_cog(robot, flight.theta, flight.theta_dot)
    np.testing.assert_allclose(mu, flight.momentum, atol=1e-9)


def test_boundary_conditions(robot, flight):
    """Foot leaves still, lands at ground level with v_F = k v_G (eq 16), theta^td met."""
    np.testing.assert_allclose(flight.foot[0], 0.0, atol=1e-12)
    np.testing.assert_allclose(flight.foot_vel[0], 0.0, atol=1e-9)
    np.testing.assert_allclose(flight.theta[-1], SPEC.touchdown, atol=1e-8)
    assert abs(flight.foot[-1, 1]) < 1e-8
    v_td = flight.cog_vel_takeoff + np.array([0.0, -robot.gravity * SPEC.duration])
    np.testing.assert_allclose(flight.foot_vel[-1], [SPEC.k[0] * v_td[0], SPEC.k[1] * v_td[1]],
                               atol=1e-7)


def test_velocity_is_along_jumping_angle(robot, flight):
    """The take-off COG velocity points along FG (eq 17)."""
    from hopbot.model import kinematics as kin
    fg = kin.cog(robot, np.array(SPEC.takeoff))
    v = flight.cog_vel_takeoff
    assert abs(fg[0] * v[1] - fg[1] * v[0]) < 1e-12


def test_paper_iteration_matches_secant(robot):
    """Eq 24 repeated and the secant finish converge to the same take-off body rate."""
    spec = FlightSpec(duration=0.12, takeoff=(1.01, 1.74, np.pi / 2),
                      touchdown=(1.35, 2.15, 1.40))
    a = plan_flight(robot, spec, iteration="paper")
    b = plan_flight(robot, spec, iteration="secant")
    assert a.iterations > b.iterations
    assert abs(a.body_rate_takeoff - b.body_rate_takeoff) < 1e-7
