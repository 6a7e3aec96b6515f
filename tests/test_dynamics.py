"""Dynamics checked against Pinocchio and against physical invariants.

The reference is an independent Pinocchio model: the flight system is a
planar floating base built from chained prismatic X, prismatic Y and a
revolute Z at the foot (not JointModelPlanar, whose Coriolis matrix is
reported wrong upstream, pinocchio issue 2053), then revolute Z at knee and
hip. Pinocchio uses q_pin = (X_F, Y_F, theta1, theta2 - theta1,
theta3 - theta2) = T q_abs with a constant T, so kinetic energy gives
M_abs = T^T M_pin T, C_abs = T^T C_pin T and forces Q_abs = T^T Q_pin.
The stance reference is the same chain with the foot fixed (no PX/PY).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import Phase, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.integrate import solve_ivp

from hopbot.model import dynamics as dyn
from hopbot.model import kinematics as kin
from hopbot.model import load_robot, robot_from_dict

ROBOT = load_robot()


def _odd_robot():
    """A robot with unrelated numbers, so no Table 1 coincidence can hide a bug."""
    data = ROBOT.to_dict()
    for name, (length, a, m, i) in zip(
            ("lower_leg", "upper_leg", "body"),
            ((0.21, 0.30, 0.52, 4.1e-3), (0.47, 0.71, 0.33, 1.2e-3),
             (0.29, 0.46, 1.31, 2.3e-2))):
        data["segments"][name] = {"length": length, "com_ratio": a, "mass": m, "inertia": i}
    data["ground"]["gravity"] = 9.7
    return robot_from_dict(data)


ROBOTS = pytest.mark.parametrize("robot", [ROBOT, _odd_robot()], ids=["table1", "odd"])
EXAMPLES = settings(max_examples=50, deadline=None)
# ODE tests: few examples and no shrinking, so a broken model fails in seconds.
FEW = settings(max_examples=4, deadline=None,
               phases=[Phase.explicit, Phase.reuse, Phase.generate])
TOL = 1e-9

# q_pin = T_F q_abs (flight), q_pin = T_S theta (stance).
T_S = np.array([[1.0, 0.0, 0.0],
                [-1.0, 1.0, 0.0],
                [0.0, -1.0, 1.0]])
T_F = np.zeros((5, 5))
T_F[0, 3] = T_F[1, 4] = 1.0
T_F[2:, :3] = T_S
T_F_INV = np.linalg.inv(T_F)

finite = dict(allow_nan=False, allow_infinity=False)


def vectors(n, bound):
    return arrays(np.float64, n, elements=st.floats(-bound, bound, **finite))


thetas = vectors(3, np.pi)
rates = vectors(3, 10.0)
accels = vectors(3, 100.0)
feet = vectors(2, 1.0)
foot_rates = vectors(2, 3.0)
torques = vectors(3, 5.0)


# --- the Pinocchio reference ----------------------------------------------


@lru_cache(maxsize=None)
def pin_model(robot, floating):
    """Pinocchio model of the hopper; floating=True adds PX, PY at the foot."""
    model = pin.Model()
    model.gravity.linear = np.array([0.0, -robot.gravity, 0.0])
    parent = 0
    if floating:
        parent = model.addJoint(parent, pin.JointModelPX(), pin.SE3.Identity(), "foot_x")
        parent = model.addJoint(parent, pin.JointModelPY(), pin.SE3.Identity(), "foot_y")
    offset = 0.0
    for name, seg in zip(("ankle", "knee", "hip"), robot.segments):
        placement = pin.SE3(np.eye(3), np.array([offset, 0.0, 0.0]))
        parent = model.addJoint(parent, pin.JointModelRZ(), placement, name)
        inertia = pin.Inertia(seg.mass, np.array([seg.com_ratio * seg.length, 0.0, 0.0]),
                              np.diag([1e-6, 1e-6, seg.inertia]))
        model.appendBodyToJoint(parent, inertia, pin.SE3.Identity())
        offset = seg.length
    model.addFrame(pin.Frame("foot", model.getJointId("ankle"), 0, pin.SE3.Identity(),
                             pin.FrameType.OP_FRAME))
    return model, model.createData()


def flight_state(theta, foot, theta_dot=None, foot_vel=None):
    """(q_abs, v_abs, q_pin, v_pin) of a flight state."""
    q = np.concatenate([theta, foot])
    v = np.concatenate([theta_dot if theta_dot is not None else np.zeros(3),
                        foot_vel if foot_vel is not None else np.zeros(2)])
    return q, v, T_F @ q, T_F @ v


def sym(upper):
    """Pinocchio's crba fills the upper triangle only."""
    return np.triu(upper) + np.triu(upper, 1).T


def pin_mass(robot, floating, q_pin):
    model, data = pin_model(robot, floating)
    return sym(pin.crba(model, data, q_pin))


def pin_nonlinear_without_gravity(robot, floating, q_pin, v_pin):
    model, data = pin_model(robot, floating)
    zero = np.zeros(model.nv)
    return pin.rnea(model, data, q_pin, v_pin, zero) - pin.rnea(model, data, q_pin, zero, zero)


def pin_world_momentum_about(robot, q_pin, v_pin, point):
    """Angular momentum (z) about a world point, summed body by body in Pinocchio."""
    model, data = pin_model(robot, True)
    pin.forwardKinematics(model, data, q_pin, v_pin)
    total = pin.Force.Zero()
    for j in range(1, model.njoints):
        total += data.oMi[j].act(model.inertias[j] * data.v[j])
    lin, ang = total.linear, total.angular
    return ang[2] - (point[0] * lin[1] - point[1] * lin[0])


def pin_foot_jacobian(robot, q_pin):
    """World-aligned linear Jacobian (2 x 5) of the foot point, from Pinocchio."""
    model, data = pin_model(robot, True)
    pin.computeJointJacobians(model, data, q_pin)
    pin.updateFramePlacements(model, data)
    jac = pin.getFrameJacobian(model, data, model.getFrameId("foot"),
                               pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    return jac[:2]


def assert_close(actual, expected, tol=TOL):
    np.testing.assert_allclose(actual, expected, rtol=tol, atol=tol)


# --- the reference model itself ---------------------------------------------


@ROBOTS
@EXAMPLES
@given(theta=thetas, foot=feet)
def test_pinocchio_model_geometry_matches_joints(robot, theta, foot):
    """Sanity of the reference: Pinocchio joint origins and COM are the robot's F, K, H and G."""
    model, data = pin_model(robot, True)
    _, _, q_pin, _ = flight_state(theta, foot)
    pin.forwardKinematics(model, data, q_pin)
    origins = np.array([data.oMi[model.getJointId(n)].translation[:2]
                        for n in ("ankle", "knee", "hip")])
    assert_close(origins, kin.joints(robot, theta, foot)[:3])
    com = pin.centerOfMass(model, data, q_pin)
    assert_close(com[:2], foot + kin.cog(robot, theta))
    assert model.nq == model.nv == 5


# --- flight dynamics vs Pinocchio -------------------------------------------


@ROBOTS
@EXAMPLES
@given(theta=thetas, foot=feet)
def test_flight_mass_matches_crba(robot, theta, foot):
    """flight_mass equals T^T crba T."""
    _, _, q_pin, _ = flight_state(theta, foot)
    assert_close(dyn.flight_mass(robot, theta), T_F.T @ pin_mass(robot, True, q_pin) @ T_F)


@ROBOTS
@EXAMPLES
@given(theta=thetas, foot=feet, theta_dot=rates, foot_vel=foot_rates)
def test_flight_coriolis_times_velocity_matches_rnea(robot, theta, foot, theta_dot, foot_vel):
    """flight_coriolis @ q_dot equals T^T (rnea(q, v, 0) - rnea(q, 0, 0))."""
    _, v, q_pin, v_pin = flight_state(theta, foot, theta_dot, foot_vel)
    expected = T_F.T @ pin_nonlinear_without_gravity(robot, True, q_pin, v_pin)
    assert_close(dyn.flight_coriolis(robot, theta, theta_dot) @ v, expected)


@ROBOTS
@EXAMPLES
@given(theta=thetas, foot=feet, theta_dot=rates, foot_vel=foot_rates)
def test_flight_coriolis_matrix_matches_pinocchio(robot, theta, foot, theta_dot, foot_vel):
    """flight_coriolis equals T^T computeCoriolisMatrix T (both Christoffel-consistent)."""
    model, data = pin_model(robot, True)
    _, _, q_pin, v_pin = flight_state(theta, foot, theta_dot, foot_vel)
    expected = T_F.T @ pin.computeCoriolisMatrix(model, data, q_pin, v_pin) @ T_F
    assert_close(dyn.flight_coriolis(robot, theta, theta_dot), expected)


@ROBOTS
@EXAMPLES
@given(theta=thetas, foot=feet)
def test_flight_gravity_matches_pinocchio(robot, theta, foot):
    """flight_gravity equals T^T computeGeneralizedGravity."""
    model, data = pin_model(robot, True)
    _, _, q_pin, _ = flight_state(theta, foot)
    expected = T_F.T @ pin.computeGeneralizedGravity(model, data, q_pin)
    assert_close(dyn.flight_gravity(robot, theta), expected)


@ROBOTS
@EXAMPLES
@given(theta=thetas, foot=feet, theta_dot=rates, foot_vel=foot_rates, tau=torques)
def test_flight_forward_matches_aba(robot, theta, foot, theta_dot, foot_vel, tau):
    """flight_forward equals Pinocchio's aba with knee/hip joint torques -tau_K, -tau_H.

    B_S = -T_S^T, so hopbot's Gamma is minus Pinocchio's joint torque; the
    ankle torque acts on the massless foot and must have no effect in flight.
    """
    model, data = pin_model(robot, True)
    q, v, q_pin, v_pin = flight_state(theta, foot, theta_dot, foot_vel)
    tau_pin = np.array([0.0, 0.0, 0.0, -tau[1], -tau[2]])
    expected = T_F_INV @ pin.aba(model, data, q_pin, v_pin, tau_pin)
    assert_close(dyn.flight_forward(robot, q, v, tau), expected, tol=1e-8)
    assert_close(dyn.flight_forward(robot, q, v, tau * [0.0, 1.0, 1.0]), expected, tol=1e-8)


@ROBOTS
@EXAMPLES
@given(theta=thetas, foot=feet, theta_dot=rates, theta_ddot=accels, foot_acc=vectors(2, 20.0))
def test_flight_torques_match_rnea(robot, theta, foot, theta_dot, theta_ddot, foot_acc):
    """flight_torques: (tau_K, tau_H) = -rnea joint torques; residual = T^T (base rows, 0, 0)."""
    model, data = pin_model(robot, True)
    _, _, q_pin, v_pin = flight_state(theta, foot, theta_dot, np.zeros(2))
    a_pin = T_F @ np.concatenate([theta_ddot, foot_acc])
    tau_pin = pin.rnea(model, data, q_pin, v_pin, a_pin)
    gamma, residual = dyn.flight_torques(robot, theta, theta_dot, theta_ddot, foot_acc)
    assert_close(gamma, [0.0, -tau_pin[3], -tau_pin[4]])
    assert_close(residual, T_F.T @ np.concatenate([tau_pin[:3], [0.0, 0.0]]))


@ROBOTS
@EXAMPLES
@given(theta=thetas, foot=feet, theta_dot=rates, foot_vel=foot_rates)
def test_flight_energy_matches_pinocchio(robot, theta, foot, theta_dot, foot_vel):
    """flight_energy equals Pinocchio's kinetic plus potential energy."""
    model, data = pin_model(robot, True)
    q, v, q_pin, v_pin = flight_state(theta, foot, theta_dot, foot_vel)
    expected = (pin.computeKineticEnergy(model, data, q_pin, v_pin)
                + pin.computePotentialEnergy(model, data, q_pin))
    assert_close(dyn.flight_energy(robot, q, v), expected)


# --- stance dynamics vs Pinocchio (foot fixed) -------------------------------


@ROBOTS
@EXAMPLES
@given(theta=thetas, theta_dot=rates)
def test_stance_blocks_are_theta_block_of_flight(robot, theta, theta_dot):
    """stance_mass/coriolis/gravity are the theta block of the flight ones."""
    assert_close(dyn.stance_mass(robot, theta), dyn.flight_mass(robot, theta)[:3, :3])
    assert_close(dyn.stance_coriolis(robot, theta, theta_dot),
                 dyn.flight_coriolis(robot, theta, theta_dot)[:3, :3])
    assert_close(dyn.stance_gravity(robot, theta), dyn.flight_gravity(robot, theta)[:3])


@ROBOTS
@EXAMPLES
@given(theta=thetas, theta_dot=rates)
def test_stance_matches_fixed_foot_pinocchio(robot, theta, theta_dot):
    """stance_mass, stance_coriolis (matrix and times rate), stance_gravity vs the
    fixed-foot model."""
    model, data = pin_model(robot, False)
    q_pin, v_pin = T_S @ theta, T_S @ theta_dot
    assert_close(dyn.stance_mass(robot, theta), T_S.T @ pin_mass(robot, False, q_pin) @ T_S)
    coriolis = dyn.stance_coriolis(robot, theta, theta_dot)
    assert_close(coriolis, T_S.T @ pin.computeCoriolisMatrix(model, data, q_pin, v_pin) @ T_S)
    assert_close(coriolis @ theta_dot,
                 T_S.T @ pin_nonlinear_without_gravity(robot, False, q_pin, v_pin))
    assert_close(dyn.stance_gravity(robot, theta),
                 T_S.T @ pin.computeGeneralizedGravity(model, data, q_pin))


@ROBOTS
@EXAMPLES
@given(theta=thetas, theta_dot=rates, theta_ddot=accels)
def test_stance_torques_match_rnea(robot, theta, theta_dot, theta_ddot):
    """B_S @ stance_torques equals T_S^T rnea of the fixed-foot model."""
    model, data = pin_model(robot, False)
    tau_pin = pin.rnea(model, data, T_S @ theta, T_S @ theta_dot, T_S @ theta_ddot)
    gamma = dyn.stance_torques(robot, theta, theta_dot, theta_ddot)
    assert_close(dyn.B_S @ gamma, T_S.T @ tau_pin, tol=1e-8)
    assert_close(gamma, -tau_pin, tol=1e-8)


@ROBOTS
@EXAMPLES
@given(theta=thetas, theta_dot=rates, tau=torques)
def test_stance_forward_matches_aba(robot, theta, theta_dot, tau):
    """stance_forward equals T_S^-1 aba(fixed-foot model, joint torques -Gamma)."""
    model, data = pin_model(robot, False)
    expected = np.linalg.solve(T_S, pin.aba(model, data, T_S @ theta, T_S @ theta_dot, -tau))
    assert_close(dyn.stance_forward(robot, theta, theta_dot, tau), expected, tol=1e-8)


@ROBOTS
@EXAMPLES
@given(theta=thetas, theta_dot=rates, theta_ddot=accels)
def test_stance_grf_matches_pinocchio(robot, theta, theta_dot, theta_ddot):
    """stance_grf equals M (a_G - g) from pin.centerOfMass and the base rows of flight rnea."""
    model, data = pin_model(robot, False)
    pin.centerOfMass(model, data, T_S @ theta, T_S @ theta_dot, T_S @ theta_ddot)
    mass = sum(model.inertias[j].mass for j in range(1, model.njoints))
    expected = mass * (data.acom[0] - model.gravity.linear)[:2]
    grf = dyn.stance_grf(robot, theta, theta_dot, theta_ddot)
    assert_close(grf, expected, tol=1e-8)
    flight, fdata = pin_model(robot, True)
    base = pin.rnea(flight, fdata, T_F @ np.r_[theta, 0.0, 0.0], T_F @ np.r_[theta_dot, 0.0, 0.0],
                    T_F @ np.r_[theta_ddot, 0.0, 0.0])[:2]
    assert_close(grf, base, tol=1e-8)


# --- momentum vs Pinocchio ----------------------------------------------------


@ROBOTS
@EXAMPLES
@given(theta=thetas, foot=feet, theta_dot=rates, foot_vel=foot_rates)
def test_angular_momentum_cog_matches_centroidal_momentum(robot, theta, foot, theta_dot, foot_vel):
    """angular_momentum_cog equals computeCentroidalMomentum(...).angular[2] for any foot motion."""
    model, data = pin_model(robot, True)
    _, _, q_pin, v_pin = flight_state(theta, foot, theta_dot, foot_vel)
    expected = pin.computeCentroidalMomentum(model, data, q_pin, v_pin).angular[2]
    assert_close(dyn.angular_momentum_cog(robot, theta, theta_dot), expected)
    assert_close(dyn.momentum_coefficients(robot, theta) @ theta_dot, expected)


@ROBOTS
@EXAMPLES
@given(theta=thetas, foot=feet, theta_dot=rates, foot_vel=foot_rates)
def test_angular_momentum_foot_matches_pinocchio(robot, theta, foot, theta_dot, foot_vel):
    """angular_momentum_foot equals the body-by-body Pinocchio momentum about the foot point."""
    _, _, q_pin, v_pin = flight_state(theta, foot, theta_dot, foot_vel)
    expected = pin_world_momentum_about(robot, q_pin, v_pin, foot)
    assert_close(dyn.angular_momentum_foot(robot, theta, theta_dot, foot_vel), expected)
    _, _, q_pin, v_pin = flight_state(theta, foot, theta_dot, np.zeros(2))
    assert_close(dyn.angular_momentum_foot(robot, theta, theta_dot),
                 pin_world_momentum_about(robot, q_pin, v_pin, foot))


@ROBOTS
@EXAMPLES
@given(theta=thetas, theta_dot=rates, shift=st.floats(-np.pi, np.pi, **finite))
def test_momentum_coefficients_depend_on_relative_angles_and_rate(robot, theta, theta_dot, shift):
    """f_mu is invariant to a common rotation; momentum_coefficients_dot matches FD in time."""
    assert_close(dyn.momentum_coefficients(robot, theta + shift),
                 dyn.momentum_coefficients(robot, theta))
    h = 1e-6
    expected = (dyn.momentum_coefficients(robot, theta + h * theta_dot)
                - dyn.momentum_coefficients(robot, theta - h * theta_dot)) / (2 * h)
    np.testing.assert_allclose(dyn.momentum_coefficients_dot(robot, theta, theta_dot),
                               expected, rtol=1e-7, atol=1e-9)


# --- impact vs Pinocchio ------------------------------------------------------


def pin_impact(robot, theta, foot, q_dot_minus):
    """Post-impact velocity (abs coords) and impulse from a KKT solve with Pinocchio M and J."""
    _, _, q_pin, v_pin = flight_state(theta, foot, q_dot_minus[:3], q_dot_minus[3:])
    mass = pin_mass(robot, True, q_pin)
    jac = pin_foot_jacobian(robot, q_pin)
    kkt = np.block([[mass, -jac.T], [jac, np.zeros((2, 2))]])
    sol = np.linalg.solve(kkt, np.concatenate([mass @ v_pin, np.zeros(2)]))
    return T_F_INV @ sol[:5], sol[5:]


@ROBOTS
@EXAMPLES
@given(theta=thetas, foot=feet, theta_dot=rates, foot_vel=foot_rates)
def test_impact_matches_pinocchio_kkt(robot, theta, foot, theta_dot, foot_vel):
    """impact and impact_impulse equal the KKT solution M v+ = M v- + J^T L, J v+ = 0."""
    q_dot_minus = np.concatenate([theta_dot, foot_vel])
    v_plus, impulse = pin_impact(robot, theta, foot, q_dot_minus)
    assert_close(dyn.impact(robot, theta, q_dot_minus), v_plus)
    assert_close(dyn.impact_impulse(robot, theta, q_dot_minus), impulse)


# --- invariants -----------------------------------------------------------------


@ROBOTS
@EXAMPLES
@given(theta=thetas)
def test_mass_matrices_symmetric_positive_definite(robot, theta):
    """stance_mass and flight_mass are symmetric (to rounding) and positive definite."""
    for mass in (dyn.stance_mass(robot, theta), dyn.flight_mass(robot, theta)):
        np.testing.assert_allclose(mass, mass.T, rtol=1e-14, atol=1e-16)
        assert np.linalg.eigvalsh(mass).min() > 0.0


def fd_mass_dot(mass_fn, theta, theta_dot, h=1e-6):
    return (mass_fn(theta + h * theta_dot) - mass_fn(theta - h * theta_dot)) / (2 * h)


@ROBOTS
@EXAMPLES
@given(theta=thetas, theta_dot=rates)
def test_mass_dot_minus_two_coriolis_is_skew(robot, theta, theta_dot):
    """D_dot - 2H is skew-symmetric in stance and flight (D_dot by FD along the motion)."""
    for mass_fn, cor_fn in ((dyn.stance_mass, dyn.stance_coriolis),
                            (dyn.flight_mass, dyn.flight_coriolis)):
        n = fd_mass_dot(lambda t: mass_fn(robot, t), theta, theta_dot) \
            - 2 * cor_fn(robot, theta, theta_dot)
        np.testing.assert_allclose(n + n.T, 0.0, atol=1e-8)


MAX_RHS_CALLS = 8_000  # a sound model needs under 2,500; a broken one must fail, not hang


def simulate_flight(robot, q0, v0, torque_fn, t_end=0.5):
    calls = [0]

    def rhs(t, y):
        calls[0] += 1
        if calls[0] > MAX_RHS_CALLS:
            raise AssertionError("flight integration does not converge (dynamics unstable?)")
        return np.concatenate([y[5:], dyn.flight_forward(robot, y[:5], y[5:], torque_fn(t))])

    t = np.linspace(0.0, t_end, 26)
    sol = solve_ivp(rhs, (0.0, t_end), np.concatenate([q0, v0]), method="DOP853",
                    t_eval=t, rtol=1e-10, atol=1e-12)
    assert sol.success
    return sol.t, sol.y[:5].T, sol.y[5:].T


def assert_ballistic(robot, t, q, v):
    """COG on the parabola of its initial state and mu_G constant."""
    r_g = q[:, 3:] + kin.cog(robot, q[:, :3])
    v_g0 = kin.cog_jacobian(robot, q[0, :3]) @ v[0, :3] + v[0, 3:]
    parabola = (r_g[0] + np.outer(t, v_g0)
                + np.outer(t ** 2, [0.0, -0.5 * robot.gravity]))
    np.testing.assert_allclose(r_g, parabola, atol=1e-8)
    mu = dyn.angular_momentum_cog(robot, q[:, :3], v[:, :3])
    np.testing.assert_allclose(mu, mu[0], atol=1e-8 * max(1.0, abs(mu[0])))


@ROBOTS
@FEW
@given(theta=thetas, foot=feet, theta_dot=vectors(3, 5.0), foot_vel=foot_rates)
def test_passive_flight_conserves_energy_and_momentum(robot, theta, foot, theta_dot, foot_vel):
    """Zero-torque flight: energy constant, mu_G constant, COG on its parabola."""
    q0, v0 = np.concatenate([theta, foot]), np.concatenate([theta_dot, foot_vel])
    t, q, v = simulate_flight(robot, q0, v0, lambda t: np.zeros(3))
    energy = dyn.flight_energy(robot, q, v)
    scale = max(abs(energy[0]), robot.total_mass * robot.gravity * robot.lengths.sum())
    np.testing.assert_allclose(energy, energy[0], rtol=0, atol=1e-8 * scale)
    assert_ballistic(robot, t, q, v)


@ROBOTS
@FEW
@given(theta=thetas, foot=feet, theta_dot=vectors(3, 5.0), foot_vel=foot_rates,
       amp=vectors(3, 1.0))
def test_actuated_flight_keeps_centroidal_momentum(robot, theta, foot, theta_dot, foot_vel, amp):
    """Knee/hip (and ignored ankle) torques leave mu_G and the COG parabola unchanged."""
    q0, v0 = np.concatenate([theta, foot]), np.concatenate([theta_dot, foot_vel])
    torque_fn = lambda t: amp * np.array([1.0, np.cos(7 * t), np.sin(11 * t) + 0.5])  # noqa: E731
    t, q, v = simulate_flight(robot, q0, v0, torque_fn)
    assert_ballistic(robot, t, q, v)


@ROBOTS
@EXAMPLES
@given(theta=thetas, theta_dot=rates, foot_vel=foot_rates)
def test_impact_stops_foot_and_keeps_foot_momentum(robot, theta, theta_dot, foot_vel):
    """After impact the foot is at rest, mu about the contact is unchanged and KE does not grow."""
    q_dot_minus = np.concatenate([theta_dot, foot_vel])
    q_dot_plus = dyn.impact(robot, theta, q_dot_minus)
    np.testing.assert_allclose(q_dot_plus[3:], 0.0, atol=1e-12)
    before = dyn.angular_momentum_foot(robot, theta, theta_dot, foot_vel)
    after = dyn.angular_momentum_foot(robot, theta, q_dot_plus[:3], q_dot_plus[3:])
    assert_close(after, before)
    mass = dyn.flight_mass(robot, theta)
    assert q_dot_plus @ mass @ q_dot_plus <= q_dot_minus @ mass @ q_dot_minus * (1 + 1e-12) + 1e-15


@ROBOTS
@EXAMPLES
@given(theta=thetas, foot=feet, theta_dot=rates, foot_vel=foot_rates,
       sink=st.floats(0.01, 3.0, **finite))
def test_impact_impulse_is_momentum_jump_and_points_up(robot, theta, foot, theta_dot, foot_vel,
                                                       sink):
    """impact_impulse = M * (Pinocchio COG velocity jump); it opposes the foot velocity."""
    model, data = pin_model(robot, True)
    q_dot_minus = np.concatenate([theta_dot, foot_vel])
    q_dot_plus = dyn.impact(robot, theta, q_dot_minus)
    vcom = []
    for q_dot in (q_dot_minus, q_dot_plus):
        _, _, q_pin, v_pin = flight_state(theta, foot, q_dot[:3], q_dot[3:])
        pin.centerOfMass(model, data, q_pin, v_pin)
        vcom.append(data.vcom[0][:2].copy())
    impulse = dyn.impact_impulse(robot, theta, q_dot_minus)
    assert_close(impulse, robot.total_mass * (vcom[1] - vcom[0]))
    assert impulse @ foot_vel <= 1e-12
    down = np.concatenate([theta_dot, [0.0, -sink]])
    assert dyn.impact_impulse(robot, theta, down)[1] > 0.0


# --- vectorization ----------------------------------------------------------------


@settings(max_examples=10, deadline=None)
@given(theta=arrays(np.float64, (3, 2, 3), elements=st.floats(-np.pi, np.pi, **finite)),
       rate=arrays(np.float64, (3, 2, 5), elements=st.floats(-5, 5, **finite)),
       acc=arrays(np.float64, (3, 2, 5), elements=st.floats(-20, 20, **finite)))
def test_batched_calls_equal_per_sample_calls(theta, rate, acc):
    """Every dynamics function on a (3, 2, ...) batch equals the per-sample results."""
    r = ROBOT
    foot = acc[..., 3:] / 20.0
    q = np.concatenate([theta, foot], axis=-1)
    funcs = {
        "stance_mass": lambda i: dyn.stance_mass(r, theta[i]),
        "stance_coriolis": lambda i: dyn.stance_coriolis(r, theta[i], rate[i][..., :3]),
        "stance_gravity": lambda i: dyn.stance_gravity(r, theta[i]),
        "flight_mass": lambda i: dyn.flight_mass(r, theta[i]),
        "flight_coriolis": lambda i: dyn.flight_coriolis(r, theta[i], rate[i][..., :3]),
        "flight_gravity": lambda i: dyn.flight_gravity(r, theta[i]),
        "stance_torques": lambda i: dyn.stance_torques(r, theta[i], rate[i][..., :3],
                                                       acc[i][..., :3]),
        "stance_grf": lambda i: dyn.stance_grf(r, theta[i], rate[i][..., :3], acc[i][..., :3]),
        "stance_forward": lambda i: dyn.stance_forward(r, theta[i], rate[i][..., :3],
                                                       acc[i][..., :3]),
        "flight_forward": lambda i: dyn.flight_forward(r, q[i], rate[i], acc[i][..., :3]),
        "flight_torques": lambda i: np.concatenate(
            dyn.flight_torques(r, theta[i], rate[i][..., :3], acc[i][..., :3], acc[i][..., 3:]),
            axis=-1),
        "momentum_coefficients": lambda i: dyn.momentum_coefficients(r, theta[i]),
        "momentum_coefficients_dot": lambda i: dyn.momentum_coefficients_dot(
            r, theta[i], rate[i][..., :3]),
        "angular_momentum_cog": lambda i: dyn.angular_momentum_cog(r, theta[i], rate[i][..., :3]),
        "angular_momentum_foot": lambda i: dyn.angular_momentum_foot(
            r, theta[i], rate[i][..., :3], rate[i][..., 3:]),
        "impact": lambda i: dyn.impact(r, theta[i], rate[i]),
        "impact_impulse": lambda i: dyn.impact_impulse(r, theta[i], rate[i]),
        "flight_energy": lambda i: dyn.flight_energy(r, q[i], rate[i]),
    }
    everything = (slice(None), slice(None))
    for name, f in funcs.items():
        batched = f(everything)
        for idx in np.ndindex(theta.shape[:-1]):
            np.testing.assert_allclose(batched[idx], f(idx), rtol=1e-12, atol=1e-12,
                                       err_msg=name)
