"""The servo-true trajectory optimizer's model, checked against independent ones.

The CasADi equations of planner/hoprest.py are written anew for automatic
differentiation; these tests hold them to the project's numpy dynamics
(themselves checked against Pinocchio in test_dynamics.py), to MuJoCo's
armature for the reflected rotor inertia, to momentum and constraint
identities for the flat-foot impact, and to the servo law computed by hand.
"""

import dataclasses

import numpy as np
import pytest

from hopbot.model import dynamics as dyn
from hopbot.model import kinematics as kin
from hopbot.planner import hoprest as hr
from hopbot.sim import mjmodel

RNG = np.random.default_rng(7)


@pytest.fixture(scope="module")
def ideal(robot):
    """No drive train: the servo is a pure spring kp about its target."""
    sv = dataclasses.replace(hr.Servo.of(robot), rotor_inertia=0.0, deadband_us=0.0,
                             friction=0.0, damping=0.0)
    return hr.Model(robot, sv, sole_inertia=1e-12), sv


def _state():
    th = np.array([1.0, 2.3, 1.4]) + RNG.normal(size=3) * 0.2
    return th, RNG.normal(size=3), hr.S_MAP @ th + RNG.normal(size=3) * 0.05


def test_stance_matches_eq3(robot, ideal):
    """theta'' and the GRF equal eq 3's with Gamma_s = -tau (B_s = -S^T)."""
    np.testing.assert_allclose(dyn.B_S, -hr.S_MAP.T)
    m, sv = ideal
    for _ in range(5):
        th, thd, u = _state()
        tau = sv.kp * (u - hr.S_MAP @ th)
        out = np.array(m.f_stance(np.r_[th, thd], u)).ravel()
        ref = dyn.stance_forward(robot, th, thd, -tau)
        np.testing.assert_allclose(out[:3], thd)
        np.testing.assert_allclose(out[3:], ref, rtol=1e-10, atol=1e-9)
        grf = np.array(m.f_stance_out(np.r_[th, thd], u)[0]).ravel()
        np.testing.assert_allclose(grf, dyn.stance_grf(robot, th, thd, ref), rtol=1e-10,
                                   atol=1e-9)


def test_flight_matches_the_flight_equations(robot, ideal):
    """Legs: dynamics.flight_forward (ankle torque on the massless foot dropped)."""
    m, sv = ideal
    for _ in range(5):
        th, thd, u = _state()
        foot, foot_v = RNG.normal(size=2) * 0.1, RNG.normal(size=2)
        x = np.r_[th, foot, th[0], thd, foot_v, thd[0]]
        out = np.array(m.f_flight(x, u)).ravel()
        tau = sv.kp * (u - np.r_[th[0], th[1] - th[0], th[2] - th[1]])
        ref = dyn.flight_forward(robot, np.r_[th, foot], np.r_[thd, foot_v], -tau)
        np.testing.assert_allclose(out[6:11], ref, rtol=1e-9, atol=1e-8)


def test_impact_without_rotor_is_eq31(robot, ideal):
    """With no inertia on the ankle the foot's moment impulse vanishes: eq 31."""
    m, _ = ideal
    th, thd, _ = _state()
    foot_v = np.array([0.3, -0.8])
    x = np.r_[th, 0.0, 0.0, th[0], thd, foot_v, thd[0] + 0.7]
    plus, lam = (np.array(a).ravel() for a in m.f_impact(x))
    ref = dyn.impact(robot, th, np.r_[thd, foot_v])
    np.testing.assert_allclose(plus, ref[:3], rtol=1e-6, atol=1e-6)
    assert abs(lam[2]) < 1e-9


def test_flat_impact_with_rotor_is_an_impulse_on_the_sole(robot):
    """Rotor inertia J on the ankle: after the impact the sole neither moves nor
    spins (the ankle turns with the leg), and the impulse (P_x, P_y, P_m) on
    the sole is what changed the momenta: M dv_G = (P_x, P_y); the legs'
    angular momentum about the foot point (armature included) by P_m; the
    ankle rotor's J a' by -P_m (the moment reaches the leg through the gear)."""
    sv = hr.Servo.of(robot)
    m = hr.Model(robot, sv)
    th, thd, _ = _state()
    foot_v = np.array([0.2, -0.9])
    a_dot = thd[0] - 1.5                                 # the sole spins before
    x = np.r_[th, 0.0, 0.0, th[0], thd, foot_v, a_dot]
    plus, lam = (np.array(a).ravel() for a in m.f_impact(x))
    jac = kin.cog_jacobian(robot, th)
    np.testing.assert_allclose(robot.total_mass * (jac @ plus - (jac @ thd + foot_v)),
                               lam[:2], atol=1e-9)
    s = hr.S_MAP[1:]
    arm = sv.rotor_inertia * (s.T @ s)
    mu_minus = dyn.angular_momentum_foot(robot, th, thd, foot_v) + np.ones(3) @ arm @ thd
    mu_plus = dyn.angular_momentum_foot(robot, th, plus) + np.ones(3) @ arm @ plus
    assert mu_plus - mu_minus == pytest.approx(lam[2], abs=1e-9)
    ja = sv.rotor_inertia + m.sole_inertia
    assert ja * (plus[0] - a_dot) == pytest.approx(-lam[2], abs=1e-9)


def test_armature_is_mujocos(robot):
    """Reflected rotor inertia on the servo coordinates = MuJoCo's armature."""
    j = 1e-2
    opts = dataclasses.replace(mjmodel.ModelOptions(), sole=False)
    model, data = mjmodel.build(robot, opts)
    for name in ("knee", "hip"):
        model.dof_armature[model.joint(name).dofadr[0]] = j
    th = np.array([1.1, 2.2, 1.5])
    mjmodel.set_state(model, data, th, 0.0, np.zeros(2))
    mj = mjmodel.mass_matrix(model, data)
    # q_mujoco = (x, z, theta1, q1, q2) = T q_hopbot, so M_hopbot = T^T M T
    t = np.linalg.pinv(mjmodel.HOPBOT_FROM_MUJOCO)
    ours = dyn.flight_mass(robot, th)
    s = hr.S_MAP[1:]
    ours[:3, :3] += j * (s.T @ s)
    np.testing.assert_allclose(t.T @ mj @ t, ours, rtol=1e-9, atol=1e-12)


def test_servo_law_by_hand(robot):
    """tau = kp (e - clip(e, db)) - b w - F tanh(w / w_f), deadband smoothed."""
    sv = hr.Servo.of(robot)
    m = hr.Model(robot, sv)
    e, w = 0.1, 2.0
    out, drive, motor = (float(a) for a in m.f_servo(e, w))
    db = sv.deadband
    eps = 0.5 * db
    clip = 0.5 * (np.hypot(e + db, eps) - np.hypot(e - db, eps))
    assert clip == pytest.approx(db, rel=1e-2)
    assert drive == pytest.approx(sv.kp * (e - clip) / sv.stall_torque)
    assert motor == pytest.approx(drive - sv.damping * w / sv.stall_torque)
    assert out == pytest.approx(sv.kp * (e - clip) - sv.damping * w
                                - sv.friction * np.tanh(w / hr.FRICTION_SPEED))
    # The damping is the line's slope: at full drive, torque = stall (1 - w/w0).
    assert sv.damping == pytest.approx(sv.stall_torque / sv.no_load_speed)


def test_smooth_max_never_exceeds_the_max():
    import casadi as ca
    for _ in range(20):
        v = RNG.normal(size=3) * 0.01
        got = float(hr.smax([ca.DM(x) for x in v], 2000.0))
        assert got <= v.max() + 1e-15
        assert got >= v.max() - np.log(3) / 2000.0 - 1e-15


@pytest.fixture(scope="module")
def shuffle(robot):
    """The first stage of the staged solve: no obstacle, no deadband or friction."""
    sv = dataclasses.replace(hr.Servo.of(robot), deadband_us=0.0, friction=0.0)
    nlp = hr.HopToRest(robot, hr.Obstacle(), sv, hr.Margins(), hr.Layout(), use_cap=3.0,
                       with_obstacle=False)
    return nlp.solve(), sv


def _stance_rhs(robot, sv, u):
    s_map = hr.S_MAP
    arm = sv.rotor_inertia * s_map.T @ s_map

    def rhs(_t, x):
        th, thd = x[:3], x[3:]
        tau = sv.kp * (u - s_map @ th) - sv.damping * (s_map @ thd)
        d = dyn.stance_mass(robot, th) + arm
        f = (s_map.T @ tau - dyn.stance_coriolis(robot, th, thd) @ thd
             - dyn.stance_gravity(robot, th))
        return np.r_[thd, np.linalg.solve(d, f)]
    return rhs


def test_the_push_off_is_the_physics_of_its_targets(robot, shuffle):
    """The optimizer's push-off states are what its targets do to the robot.

    Integrated independently (scipy's adaptive RK45 at 1e-10 on the numpy
    dynamics of eq 3 with the armature and the servo law) from the rest
    state, frame by frame with the solution's held targets. RK4 with two
    10 ms substeps on a servo mode of ~45 rad/s has a local error of about
    (45 x 0.01)^5 / 120 = 1.5e-4 of the state per substep; over 16 frames
    the states agree to 3e-3 rad and 3e-2 rad/s.
    """
    from scipy.integrate import solve_ivp
    sol, sv = shuffle
    assert sol.ok, sol.status
    x = sol.x_push[0].copy()
    np.testing.assert_allclose(x, np.r_[sol.theta_rest, 0, 0, 0], atol=1e-9)
    lay, T = sol.layout, sv.frame
    for k in range(lay.n_push):
        h = T if k < lay.n_push - 1 else sol.h_lo
        x = solve_ivp(_stance_rhs(robot, sv, sol.targets[k]), (0, h), x, rtol=1e-10,
                      atol=1e-12).y[:, -1]
        np.testing.assert_allclose(x[:3], sol.x_push[k + 1, :3], atol=3e-3)
        np.testing.assert_allclose(x[3:], sol.x_push[k + 1, 3:], atol=3e-2)


def test_the_solution_keeps_its_limits_at_the_nodes(robot, shuffle):
    """Lift-off at N = 0, flat touchdown at the ground, rest at rest, hop >= the box.

    To IPOPT's constraint tolerance (tol 1e-6 on the unscaled rows)."""
    sol, sv = shuffle
    m = hr.Model(robot, sv)
    lay = sol.layout
    grf = np.array(m.f_stance_out(sol.x_push[-1], sol.targets[lay.n_push - 1])[0]).ravel()
    assert abs(grf[1]) < 1e-6
    td = sol.x_flight[-1]
    assert abs(td[4]) < 1e-6 and abs(td[0] - td[5]) < 1e-6
    np.testing.assert_allclose(sol.x_land[-1], np.r_[sol.theta_rest, 0, 0, 0], atol=1e-6)
    assert sol.values["hop"] >= robot.toe + robot.heel + 0.01 + 2 * 0.005 - 1e-6
    w = robot.total_mass * robot.gravity
    for k in range(lay.n_push - 1):
        g, tau = (np.array(a).ravel() for a in m.f_stance_out(sol.x_push[k],
                                                               sol.targets[k])[:2])
        assert g[1] >= 0.1 * w - 1e-6
        assert -(robot.heel - 0.008) - 1e-6 <= tau[0] / g[1] <= robot.toe - 0.008 + 1e-6


def test_mujoco_pushes_off_as_the_optimizer_predicts(robot, shuffle):
    """MuJoCo (its own dynamics, soft contacts, armature, joint damping) under the
    solution's held targets follows the optimizer's push-off.

    The plan's drive is not clipped (it needs up to ~1.8 of the line), so the
    replay's servo clips at 3x stall torque with the same gain and damping:
    the same law as the plan's. The tolerance is the contact's: 5 ms time
    constant under ~30 N sinks the sole by a fraction of a millimetre.
    """
    from hopbot.model import kinematics as kin
    from hopbot.sim.servo_replay import ReplayOptions, replay
    sol, sv = shuffle
    strong = dataclasses.replace(sv, stall_torque=3 * sv.stall_torque)
    rep = replay(robot, strong, sol, hr.Obstacle(), ReplayOptions(hops=1, rest=0.1))
    start = ReplayOptions().settle_first
    for k in range(sol.layout.n_push - 2):
        i = np.argmin(abs(rep.t - (start + k * sv.frame)))
        planned = kin.cog(robot, sol.x_push[k, :3])
        np.testing.assert_allclose(rep.cog[i] - [rep.foot[0][0], 0.0], planned, atol=1e-3)
