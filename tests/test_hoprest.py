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
from hopbot.planfile import plan_file, read_plan, write_plan
from hopbot.planner import hoprest as hr
from hopbot.planner import hoprest_model as hm
from hopbot.planner import hoprest_plan as hp
from hopbot.poly import Piecewise
from hopbot.sim import mjmodel
from hopbot.table.pack import PackOptions, pack_plan

RNG = np.random.default_rng(7)


@pytest.fixture(scope="module")
def ideal(robot):
    """No drive train: the servo is a pure spring kp about its target."""
    sv = dataclasses.replace(hr.Servo.of(robot), rotor_inertia=0.0, deadband_us=0.0,
                             friction=0.0, damping=0.0)
    return hm.Model(robot, sv, sole_inertia=1e-12), sv


def _state():
    th = np.array([1.0, 2.3, 1.4]) + RNG.normal(size=3) * 0.2
    return th, RNG.normal(size=3), hm.S_MAP @ th + RNG.normal(size=3) * 0.05


def test_stance_matches_eq3(robot, ideal):
    """theta'' and the GRF equal eq 3's with Gamma_s = -tau (B_s = -S^T)."""
    np.testing.assert_allclose(dyn.B_S, -hm.S_MAP.T)
    m, sv = ideal
    for _ in range(5):
        th, thd, u = _state()
        tau = sv.kp * (u - hm.S_MAP @ th)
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
    m = hm.Model(robot, sv)
    th, thd, _ = _state()
    foot_v = np.array([0.2, -0.9])
    a_dot = thd[0] - 1.5                                 # the sole spins before
    x = np.r_[th, 0.0, 0.0, th[0], thd, foot_v, a_dot]
    plus, lam = (np.array(a).ravel() for a in m.f_impact(x))
    jac = kin.cog_jacobian(robot, th)
    np.testing.assert_allclose(robot.total_mass * (jac @ plus - (jac @ thd + foot_v)),
                               lam[:2], atol=1e-9)
    s = hm.S_MAP[1:]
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
    s = hm.S_MAP[1:]
    ours[:3, :3] += j * (s.T @ s)
    np.testing.assert_allclose(t.T @ mj @ t, ours, rtol=1e-9, atol=1e-12)


def test_servo_law_by_hand(robot):
    """tau = kp (e - clip(e, db)) - b w - F tanh(w / w_f), deadband smoothed."""
    sv = hr.Servo.of(robot)
    m = hm.Model(robot, sv)
    e, w = 0.1, 2.0
    out, drive, motor = (float(a) for a in m.f_servo(e, w))
    db = sv.deadband
    eps = 0.5 * db
    clip = 0.5 * (np.hypot(e + db, eps) - np.hypot(e - db, eps))
    assert clip == pytest.approx(db, rel=1e-2)
    assert drive == pytest.approx(sv.kp * (e - clip) / sv.stall_torque)
    assert motor == pytest.approx(drive - sv.damping * w / sv.stall_torque)
    assert out == pytest.approx(sv.kp * (e - clip) - sv.damping * w
                                - sv.friction * np.tanh(w / hm.FRICTION_SPEED))
    # The damping is the line's slope: at full drive, torque = stall (1 - w/w0).
    assert sv.damping == pytest.approx(sv.stall_torque / sv.no_load_speed)
    # a derivative gain is part of the drive (the error's torque), not of the back-EMF
    kd = hm.Model(robot, dataclasses.replace(sv, derivative_gain=0.5))
    out_kd, drive_kd, motor_kd = (float(a) for a in kd.f_servo(e, w))
    assert drive_kd == pytest.approx((sv.kp * (e - clip) - 0.5 * w) / sv.stall_torque)
    assert motor_kd == pytest.approx(drive_kd - sv.damping * w / sv.stall_torque)
    assert out_kd == pytest.approx(out - 0.5 * w)


def test_smooth_max_never_exceeds_the_max():
    import casadi as ca
    for _ in range(20):
        v = RNG.normal(size=3) * 0.01
        got = float(hr.smax([ca.DM(x) for x in v], 2000.0))
        assert got <= v.max() + 1e-15
        assert got >= v.max() - np.log(3) / 2000.0 - 1e-15


def _stance_rhs(robot, sv, u):
    s_map = hm.S_MAP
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
    m = hm.Model(robot, sv)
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


def test_mujoco_pushes_off_as_the_optimizer_predicts(robot, shuffle_plan):
    """MuJoCo (its own dynamics, soft contacts, armature, joint damping) under the
    plan file's frame targets follows the optimizer's push-off.

    The plan's drive is not clipped (it needs up to ~1.8 of the line), so the
    replay's servo clips at 3x stall torque with the same gain and damping:
    the same law as the plan's. The targets are the plan file's pieces at
    the frames, within 0.5 tick (1.3 mrad) of the optimizer's: 60 N m/rad x
    1.3 mrad = 0.08 N m, a fraction of a millimetre of COG over the push.
    The tolerance is the contact's: 5 ms time constant under ~30 N sinks the
    sole by a fraction of a millimetre.
    """
    from hopbot.model import kinematics as kin
    from hopbot.sim.servo_replay import ReplayOptions, replay
    plan, sol, sv = shuffle_plan
    strong = dataclasses.replace(sv, stall_torque=3 * sv.stall_torque)
    rep = replay(plan_file(plan), ReplayOptions(hops=1), servo=strong)
    start = ReplayOptions().settle_first
    tr = rep.track
    for k in range(sol.layout.n_push - 2):
        i = np.argmin(abs(tr.t - (start + k * sv.frame)))
        planned = kin.cog(robot, sol.x_push[k, :3])
        np.testing.assert_allclose(tr.cog[i] - [tr.foot[0][0], 0.0], planned, atol=1e-3)


def _piecewise(pieces):
    return Piecewise.of([(d, c) for d, c in pieces])


def test_frame_pieces_pass_through_every_frame():
    """Without a tolerance every frame's value is its target (to rounding): the
    interpolating sextic of seven frames, or one constant piece for a run."""
    T = 0.02
    targets = np.vstack([RNG.normal(size=(23, 3)), np.tile([0.5, 1.0, -0.5], (12, 1)),
                         RNG.normal(size=(5, 3))])
    pieces = hp.frame_pieces(targets, T)
    pw = _piecewise(pieces)
    got = np.array([pw(k * T) for k in range(len(targets))])
    np.testing.assert_allclose(got, targets, atol=1e-9)
    assert sum(d for d, _ in pieces) == pytest.approx(len(targets) * T, abs=1e-12)
    # the 12-frame stand is one constant piece
    assert any(np.all(c[:, 1:] == 0) and np.allclose(c[:, 0], [0.5, 1.0, -0.5])
               for _, c in pieces)
    # boundaries lie half a frame from any frame start
    edges = np.cumsum([d for d, _ in pieces])[:-1] / T
    np.testing.assert_allclose(edges % 1.0, 0.5, atol=1e-9)


def test_frame_pieces_keep_the_tolerance_and_save_pieces():
    """With a tolerance a smooth run is fitted by fewer, longer pieces, each frame
    within it."""
    T = 0.02
    t = np.arange(120) * T
    targets = np.stack([np.sin(3 * t), np.cos(2 * t), 0.3 * t], axis=1)
    tol = np.array([1e-4, 2e-4, 3e-4])
    pieces = hp.frame_pieces(targets, T, tol)
    assert len(pieces) < 120 / hp.PIECE_FRAMES
    got = np.array([_piecewise(pieces)(k * T) for k in range(120)])
    assert np.all(np.abs(got - targets) <= tol + 1e-12)


def test_quantize_moves_targets_to_whole_ticks(robot):
    """pulse = neutral + direction us_per_rad (angle - zero) (docs/hardware.md): the
    quantized angles give whole multiples of the step, the nearest ones."""
    sv = robot.servo
    step = 0.5
    angles = RNG.uniform(0.2, 1.5, size=(50, 3))
    q = hp.quantize(sv, angles, step)
    for j, c in enumerate(sv.calibration):
        us = c.neutral_us + c.direction * c.us_per_rad * (q[:, j] - c.zero_angle)
        np.testing.assert_allclose(us / step, np.round(us / step), atol=1e-6)
        exact = c.neutral_us + c.direction * c.us_per_rad * (angles[:, j] - c.zero_angle)
        assert np.all(np.abs(us - exact) <= step / 2 + 1e-9)


def _firmware_pulses(segments):
    """The firmware's integer recurrence (docs/plan-format.md: D0 Q16 with its
    rounding bias, D1..D6 in Q(16 + shift)) written out for one joint."""
    out = []
    for seg in segments:
        d = list(seg.d)
        for _ in range(seg.frames):
            out.append(d[0] >> 16)
            d[0] += d[1] >> seg.shift
            for k in range(1, 6):
                d[k] += d[k + 1]
    return out


def test_the_table_sends_exactly_the_planned_pulses(shuffle_plan, tmp_path):
    """Packed at 50 Hz, every frame's pulse is the optimizer's target rounded to a
    whole tick (so within 0.5 tick of it), the flight holding its last target
    FLIGHT_HOLD (20 ms: one frame) past the planned touchdown, and the table fits
    the EEPROM's halves (2040 bytes)."""
    plan, sol, sv = shuffle_plan
    path = tmp_path / "plan.json"
    write_plan(plan, path)
    pf = read_plan(path)
    assert pf.method == "hoprest"
    table, report = pack_plan(pf, PackOptions(frame_rate=sv.frame_rate))
    assert report.table_bytes <= 2040
    lay = sol.layout
    nP, nF = lay.n_push, lay.n_flight
    n_rest = round(plan.rest / sv.frame)
    flight = sol.targets[nP:nP + nF]
    planned = {"launch": sol.targets[:nP], "flight": np.vstack([flight, flight[-1:]]),
               "stance": np.vstack([sol.targets[nP + nF:], np.tile(sol.u_rest, (n_rest, 1)),
                                    sol.targets[:nP]])}
    for phase, name in zip(table.phases, ("launch", "flight", "stance")):
        assert phase.frames == len(planned[name])
        for j, c in enumerate(sv.calibration):
            ticks = 2 * (c.neutral_us + c.direction * c.us_per_rad
                         * (planned[name][:, j] - c.zero_angle))
            assert _firmware_pulses(phase.segments[j]) == np.round(ticks).astype(int).tolist()


def test_the_plan_checks_its_predicted_motion(shuffle_plan):
    """The prediction starts at the impact and takes off at the lift-off node; a
    margin the motion does not keep fails its check, naming it."""
    plan, sol, sv = shuffle_plan
    pr = plan.prediction
    st = pr.phase == "stance"
    assert pr.t[0] == 0.0 and np.all(np.diff(pr.t) > 0)
    last = np.nonzero(st)[0][-1]
    # The prediction integrates the targets moved to whole ticks (up to 0.65 mrad
    # off) in 0.5 ms steps from each node; the nodes come from the optimizer's
    # own targets: after the lift-off frame they agree to well under a mrad,
    # and the normal force at the take-off is near 0 (kp x 0.65 mrad = 0.04 N m
    # of torque error moves it by a few percent of the weight at most).
    np.testing.assert_allclose(pr.theta[last], sol.x_push[-1, :3], atol=1e-3)
    assert abs(pr.grf[last, 1]) < 0.05 * plan.robot.total_mass * plan.robot.gravity
    names = {c.name for c in plan.checks}
    assert {"drive_stance_knee", "stance_normal_force", "cop_toe", "cop_heel",
            "stance_friction", "clearance_sole", "landing_beyond_obstacle"} <= names
    tight = hp.plan_checks(hm.Model(plan.robot, sv), dataclasses.replace(plan.margins, cop=0.029),
                           pr,
                           hp.chk.Obstacle(0.01, 0.01, plan.near_edge_x),
                           sol.values["hop"])
    assert not {c.name: c for c in tight}["cop_heel"].ok


def test_cli_replays_and_packs_a_hop_to_rest_plan(shuffle_plan, tmp_path, capsys):
    """`hopbot replay` plays a hop-to-rest plan through the servo model and says why a
    hop does not count; `hopbot pack` packs it. This first-stage plan ignores the
    obstacle and asks ~1.9 of the S777's line, so the S777 does not carry it over."""
    from hopbot.cli import EXIT_OK, EXIT_VIOLATIONS, main
    plan, _, _ = shuffle_plan
    path = tmp_path / "plan.json"
    write_plan(plan, path)
    assert main(["replay", str(path), "--hops", "1"]) == EXIT_VIOLATIONS
    out = capsys.readouterr().out
    assert "plan : lift-off" in out and "hop 1:" in out and "fails (" in out
    assert main(["pack", str(path), "-o", str(tmp_path / "t.hbt")]) == EXIT_OK
    assert (tmp_path / "t.hbt").stat().st_size <= 2040
