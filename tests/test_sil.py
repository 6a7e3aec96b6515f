"""Closed loop: firmware ELF in simavr (lockstep library) + MuJoCo robot + servo model.

docs/closed-loop.md describes the loop and what these tests found.
"""

import dataclasses
import json
import math
import re
from pathlib import Path
from types import SimpleNamespace

import firmware_sim as fs
import numpy as np
import pytest
from matplotlib.patches import Rectangle

from hopbot.cli import main
from hopbot.model import dynamics as dyn
from hopbot.model import load_robot
from hopbot.model.servo import drive_torque, pulse_to_angle
from hopbot.model.spread import Spread
from hopbot.sim import figures, servo_replay, sil, simulate
from hopbot.sim import mjmodel as mm
from hopbot.sim.replay import ReplayOptions, replay
from hopbot.sim.robustness import monte_carlo
from hopbot.sim.servocomp import compensate, tune_first_hop
from hopbot.table import expect as fm
from hopbot.table import layout as L
from hopbot.table.codec import encode
from hopbot.table.pack import PackOptions, pack_plan

HOPS = 3
REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def default_loop(loop_fw, plan_files):
    return sil.run_sil(plan_files["steady"], loop_fw, sil.SilOptions(hops=HOPS))


@pytest.fixture(scope="session")
def compensated_loop(loop_fw, plan_files):
    return sil.run_sil(compensate(plan_files["steady"]), loop_fw, sil.SilOptions(hops=HOPS))


def _double(servo):
    """Twice the S777 in torque, speed and gain (the back-EMF stall / no-load is the
    same): the default plan's push-off then needs 0.85 of its line, not 1.71."""
    return dataclasses.replace(servo, stall_torque=2 * servo.stall_torque,
                               no_load_speed=2 * servo.no_load_speed, kp=2 * servo.kp)


@pytest.fixture(scope="session")
def double_loops(loop_fw, plan_files):
    """The first hop, open loop and compensated, with the servo of ``_double``."""
    plan = plan_files["steady"]
    opts = sil.SilOptions(hops=1, after=0.3, servo=_double(plan.robot.servo))
    return (sil.run_sil(plan, loop_fw, opts),
            sil.run_sil(compensate(plan, opts.servo), loop_fw, opts))


# --- the MuJoCo model ------------------------------------------------------------------

def _reference_mass(robot, theta):
    a = mm.HOPBOT_FROM_MUJOCO
    return a.T @ dyn.flight_mass(robot, theta) @ a


@pytest.mark.parametrize("scale", [(1.0, 1.0), (1.3, 0.7), (0.8, 1.25)])
def test_mass_matrix_matches_dynamics(robot, scale):
    """Without the sole the MuJoCo model is the paper's flight model exactly."""
    rob = robot.scaled(*scale)
    model, data = mm.build(rob, mm.ModelOptions(sole=False))
    assert model.nv == 5
    rng = np.random.default_rng(7)
    for _ in range(40):
        theta = rng.uniform(-np.pi, np.pi, 3)
        mm.set_state(model, data, theta, 0.0, rng.uniform(-1, 1, 2))
        m = mm.mass_matrix(model, data)
        ref = _reference_mass(rob, theta)
        assert np.abs(m - ref).max() <= 1e-9 * np.abs(ref).max()


def test_sole_adds_only_its_own_mass(robot):
    """The light sole sits at the ankle: it adds m_s to x and z and I_s to theta1, nothing else."""
    opts = mm.ModelOptions(sole=True)
    model, data = mm.build(robot, opts)
    rng = np.random.default_rng(3)
    for _ in range(20):
        theta = rng.uniform(-np.pi, np.pi, 3)
        ankle = rng.uniform(-1, 1)
        mm.set_state(model, data, theta, ankle, rng.uniform(-1, 1, 2))
        m = mm.mass_matrix(model, data)
        extra = m[:5, :5] - _reference_mass(robot, theta)
        want = np.diag([opts.sole_mass, opts.sole_mass, opts.sole_inertia, 0.0, 0.0])
        assert np.abs(extra - want).max() < 1e-12
        # ankle hinge turns the sole about -theta1's axis
        assert m[5, 5] == pytest.approx(opts.sole_inertia + opts.ankle_armature, rel=1e-9)
        assert m[2, 5] == pytest.approx(-opts.sole_inertia, rel=1e-9)


def test_paper_state_roundtrip(robot):
    model, data = mm.build(robot)
    theta, foot = np.array([1.1, 2.0, 1.4]), np.array([0.3, 0.05])
    mm.set_state(model, data, theta, 0.7, foot)
    th, f, ankle = mm.paper_state(data)
    assert np.allclose(th, theta) and np.allclose(f, foot) and ankle == pytest.approx(0.7)


def test_firmware_sources_are_found_by_option_or_environment(tmp_path):
    assert sil.firmware_source(REPO / "firmware", environ={}) == (REPO / "firmware").resolve()
    env = {sil.FIRMWARE_ENV: str(REPO / "firmware")}
    assert sil.firmware_source(None, environ=env) == (REPO / "firmware").resolve()
    with pytest.raises(sil.SilError, match="pass --firmware DIR .* or set HOPBOT_FIRMWARE"):
        sil.firmware_source(tmp_path, environ={})


def test_standing_robot_is_static(robot, plan_files):
    """The plan's standing posture on the sole, the servos' law holding it (rotor inertia,
    back-EMF and friction on the hinges) for the firmware's 1 s idle: no fall, no
    flight, and the sway of the robot on its servos (period ~0.4 s) decays, so the
    explicit drive at the 0.25 ms step adds no energy."""
    import mujoco

    plan = plan_files["steady"]
    model, data, stand, drive = sil.loop_model(robot, plan, sil.SilOptions())
    state = drive.bank.start(stand)
    contact, speed = [], []
    for _ in range(int(1.0 / model.opt.timestep)):
        drive.apply(data, state)
        mujoco.mj_step(model, data)
        state = drive.bank.step(state, model.opt.timestep)
        contact.append(data.ncon > 0)
        speed.append(np.abs(data.qvel).max())
    theta, foot, _ = mm.paper_state(data)
    settle = int(0.02 / model.opt.timestep)     # the soft contact settles from zero depth
    assert all(contact[settle:])
    assert abs(foot[1]) < 1e-3
    assert np.abs(theta - plan.stand_theta).max() < 0.1
    # measured: 0.37 rad/s peak in the first 0.25 s, 0.10 in the last
    quarter = len(speed) // 4
    assert max(speed[-quarter:]) < 0.5 * max(speed[:quarter])


def test_joints_are_found_by_name(robot):
    """JOINT_NAMES is the model's joint order; the servo hinges are looked up by name."""
    model, _ = mm.build(robot)
    assert tuple(model.joint(i).name for i in range(model.njnt)) == mm.JOINT_NAMES
    np.testing.assert_array_equal(mm.servo_qpos(model), [5, 3, 4])
    np.testing.assert_array_equal(mm.servo_dofs(model), [5, 3, 4])


# --- the servo model: the one law (model/servo.py; by hand in tests/test_servo.py) -------

def test_the_loops_hinges_carry_the_drive_train(robot, plan_files):
    """sil's MuJoCo model has the servo's rotor inertia as armature (replacing the ideal
    replay's 1e-4 kg m^2 on the ankle), the back-EMF as damping and the gear friction
    as friction loss on the ankle, knee and hip, and nowhere else."""
    sv = dataclasses.replace(robot.servo, rotor_inertia=0.02, friction=0.3)
    model, data, _, _ = sil.loop_model(robot, plan_files["steady"], sil.SilOptions(servo=sv))
    dofs = mm.servo_dofs(model)
    others = np.setdiff1d(np.arange(model.nv), dofs)
    np.testing.assert_array_equal(model.dof_armature[dofs], 0.02)
    np.testing.assert_allclose(model.dof_damping[dofs], 4.12 / 8.72)
    np.testing.assert_array_equal(model.dof_frictionloss[dofs], 0.3)
    for field in (model.dof_armature, model.dof_damping, model.dof_frictionloss):
        assert not field[others].any()
    # the ankle's inertia is the sole's plus the rotor's
    assert mm.mass_matrix(model, data)[5, 5] == pytest.approx(
        mm.ModelOptions().sole_inertia + 0.02, rel=1e-9)


@pytest.mark.parametrize("kd", [0.0, 0.5])
def test_sil_and_servo_replay_apply_the_same_hinge_torque(robot, plan_files, kd):
    """One code path: for the same state and targets both simulators put the same drive
    on the hinges and MuJoCo the same back-EMF damping and friction on top of it; a
    derivative gain acts on the hinges' own speeds."""
    import mujoco

    robot = dataclasses.replace(robot, servo=dataclasses.replace(robot.servo,
                                                                  derivative_gain=kd))
    sil_model, sil_data, _, sil_drive = sil.loop_model(robot, plan_files["steady"],
                                                       sil.SilOptions(servo=robot.servo))
    rep_model, rep_data, rep_drive = servo_replay.build(robot, robot.servo)
    theta, ankle = np.array([1.2, 2.3, 1.4]), 0.9
    target = np.array([0.95, 1.05, -0.95])          # (ankle, knee, hip) servo angles
    rate = np.array([0.5, -2.0, 3.0])
    drives = []
    for model, data, drive in ((sil_model, sil_data, sil_drive),
                               (rep_model, rep_data, rep_drive)):
        mm.set_state(model, data, theta, ankle, np.array([0.0, 0.3]), theta_dot=rate)
        state = drive.bank.command(drive.bank.start(target), target)
        drives.append(drive.apply(data, state))
        mujoco.mj_forward(model, data)
        dofs = mm.servo_dofs(model)
        drives.append(data.qfrc_actuator[dofs] + data.qfrc_passive[dofs])
    np.testing.assert_array_equal(drives[0], drives[2])
    np.testing.assert_allclose(drives[1], drives[3], rtol=1e-12)
    angles = sil_data.qpos[mm.servo_qpos(sil_model)]
    speed = sil_data.qvel[mm.servo_dofs(sil_model)]
    np.testing.assert_allclose(drives[0], drive_torque(robot.servo, target, angles, speed))
    stall = robot.servo.stall_torque
    np.testing.assert_allclose(drives[0], np.clip(drive_torque(robot.servo, target, angles,
                                                               0.0) - kd * speed,
                                                  -stall, stall), rtol=1e-12)
    np.testing.assert_allclose(drives[1], drives[0] - robot.servo.damping * speed, rtol=1e-12)


@pytest.mark.parametrize("kind", ["analog", "digital"])
def test_an_analog_servo_in_the_loop_goes_limp(robot, plan_files, kind):
    """When the pulses stop, the loop's analog servos neither drive nor brake (their
    motors float: no back-EMF damping); digital ones hold their last target."""
    sv = dataclasses.replace(robot.servo, kind=kind)
    model, data, stand, drive = sil.loop_model(robot, plan_files["steady"],
                                               sil.SilOptions(servo=sv))
    state = drive.bank.command(drive.bank.start(stand), stand + 0.2)
    dofs, ctrl = mm.servo_dofs(model), mm.servo_actuators(model)
    assert np.abs(drive.apply(data, state)).min() > 1.0
    state = drive.bank.step(state, 0.035)               # 1.75 frames without a pulse
    drive.apply(data, state)
    if kind == "analog":
        assert not data.ctrl[ctrl].any() and not model.dof_damping[dofs].any()
    else:
        assert np.abs(data.ctrl[ctrl]).min() > 1.0
        np.testing.assert_allclose(model.dof_damping[dofs], sv.damping)
    assert (model.dof_frictionloss[dofs] == sv.friction).all()   # the gears stay


def test_pulse_to_angle_inverts_the_packed_calibration(plan_files):
    plan = plan_files["steady"]
    table, _ = pack_plan(plan)
    robot = load_robot()
    for j, cal in enumerate(robot.servo.calibration):
        angle = pulse_to_angle(cal, table.joints[j].stand_tick * 1e6 / L.TIMER_HZ)
        half_tick = 0.5 * 1e6 / L.TIMER_HZ / cal.us_per_rad
        assert abs(angle - plan.stand[j]) <= half_tick + 1e-12


# --- the lockstep library -------------------------------------------------------------

def test_lockstep_pulses_bit_exact(loop_fw, plan_files):
    """Driven with a contact timeline, the library latches exactly what hopbot expect says."""
    table, _ = pack_plan(plan_files["steady"], PackOptions(hops=3))
    data = encode(table)
    timeline = fs.make_timeline(table, "on_time", np.random.default_rng(5))
    model = fm.simulate(table, timeline)
    frames = len(model.pulses)
    with sil.Avr(loop_fw, data) as avr:
        avr.set_switch(timeline.initial_closed)
        step = 16000
        while avr.frame0 == 0:
            avr.run_to(avr.cycle + step)
            assert avr.cycle < 16_000_000, "timer never started"
        f0, period = avr.frame0, avr.period
        assert period == table.frame_ticks * L.PRESCALER
        events = [(f0 + c, "edge", closed) for c, closed in timeline.edges]
        events += [(f0 + k * period + 8, "frame", k) for k in range(frames)]
        events.sort(key=lambda e: e[0])
        pulses, phases = [], []
        for cycle, kind, value in events:
            avr.run_to(cycle)
            if kind == "edge":
                avr.set_switch(value)
            else:
                assert avr.frames == value + 1
                pulses.append(avr.latched())
                phases.append(avr.phase_id())
    pulses = np.array(pulses)
    bad = np.nonzero((pulses != model.pulses).any(axis=1) | (np.array(phases) != model.phase))[0]
    assert bad.size == 0, f"first mismatch at frame {bad[0]}"
    assert len(model.touchdowns) == 3


# --- the loop ---------------------------------------------------------------------------

def test_loop_runs_faster_than_real_time_and_the_s777_cannot_push_off(default_loop,
                                                                       plan_files):
    """The firmware plays launch and flight; the default plan's push-off needs 1.71 of
    the S777's line (docs/closed-loop.md 5), which the law enforces through the back-EMF:
    at the planned lift-off the knee is still far behind the plan and the foot is down,
    and the robot leaves late if at all."""
    r = default_loop
    assert r.realtime_factor > 1.0
    assert (r.series.phase == L.KIND_LAUNCH).any() and (r.series.phase == L.KIND_FLIGHT).any()
    ref, launch = plan_files["steady"].reference, plan_files["steady"].phase("launch")
    t0 = sil.launch_time(r)
    i = int(np.searchsorted(r.series.t, t0 + ref.launch_time))
    # knee (servo 1): measured 0.58 rad behind (1.69 against the plan's 1.11 rad)
    assert r.series.servo[i, 1] - launch.servo(ref.launch_time)[1] > 0.3
    assert r.series.contact[i]
    assert all(h.liftoff_time - t0 > ref.launch_time + 0.1 for h in r.hops)


def test_a_servo_with_line_margin_launches_as_planned(double_loops):
    """Twice the S777 (the push-off at 0.85 of its line): the launch leaves the ground
    for a real flight within 0.1 s of the plan (measured +49 ms, flight +30 ms)."""
    first = double_loops[0].hops[0]
    assert first.flight_time > 0.1
    assert abs(first.errors()["liftoff_time"]) < 0.1


@pytest.mark.xfail(strict=True, reason="issue 5 blocked (docs/closed-loop.md 1, 3c): the "
                   "S777's line cannot carry the push-off (the knee falls behind), and every "
                   "landing's attitude error makes the position-held ankle throw the robot "
                   "off its toe")
def test_default_plan_clears_three_hops_in_the_loop(default_loop):
    assert default_loop.consecutive_ok() >= HOPS, sil.summary(default_loop)


@pytest.mark.xfail(strict=True, reason="issue 5 blocked (docs/closed-loop.md 2, 5): no "
                   "feedforward gives the S777 more than its line: the robot still leaves "
                   "late and falls")
def test_compensated_plan_clears_three_hops_in_the_loop(compensated_loop):
    assert compensated_loop.consecutive_ok() >= HOPS, sil.summary(compensated_loop)


def test_feedforward_brings_the_lift_off_closer_to_the_plan(double_loops):
    """With line margin (``_double``) the law inverted (servocomp) supplies the torque
    before the error has built up: the robot leaves closer to the planned lift-off
    (measured +49 -> +16 ms)."""
    before, after = (r.hops[0].errors()["liftoff_time"] for r in double_loops)
    assert abs(after) < abs(before)


def test_tuning_in_the_loop_does_not_get_worse(loop_fw, plan_files):
    tuning = tune_first_hop(plan_files["steady"], loop_fw, evaluations=6)
    assert tuning.cost <= tuning.start_cost
    assert tuning.evaluations >= 6
    assert {name for name, _ in tuning.compensation.phase_scale} == {"launch", "flight"}


def test_robustness_small_run(loop_fw, plan_files):
    res = monte_carlo(plan_files["steady"], loop_fw, trials=4, hops=1, seed=11, workers=4)
    assert len(res.trials) == 4
    s = Spread()
    speeds = [t["servo_speed"] for t in res.trials]
    assert len(set(speeds)) == 4
    for t in res.trials:
        assert all(abs(m - 1) <= s.mass for m in t["mass_scale"])
        assert all(abs(i - 1) <= s.inertia for i in t["inertia_scale"])
        assert abs(t["servo_speed"] - 1) <= s.speed and 0 <= t["switch_delay"] <= s.max_delay
        assert abs(t["servo_gain"] - 1) <= s.gain
        assert s.deadband_us[0] <= t["deadband_us"] <= s.deadband_us[1]
        assert s.rotor_inertia[0] <= t["rotor_inertia"] <= s.rotor_inertia[1]
        assert s.friction[0] <= t["friction"] <= s.friction[1]
        assert s.contact_time[0] <= t["contact_time"] <= s.contact_time[1]
        assert t["requested"] == 1 and t["ok_hops"] in (0, 1)
    assert 0.0 <= res.share <= 1.0
    assert res.share == sum(t["ok_hops"] for t in res.trials) / 4


def test_cli_sil_writes_figures_and_gif(tmp_path, plan_dicts, loop_fw, capsys):
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(plan_dicts["steady"]))
    out = tmp_path / "sil"
    code = main(["sil", str(path), "--hops", "1", "--build-dir", str(loop_fw.elf.parent),
                 "-o", str(out)])
    text = capsys.readouterr().out
    assert code in (0, 1) and "hop 0:" in text
    for name in ("joints.png", "paths.png", "pulses.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (out / "stick.gif").read_bytes()[:6] in (b"GIF89a", b"GIF87a")
    # index.md: every figure opens with a caption line, just before its image.
    md = (out / "index.md").read_text().splitlines()
    for name in ("stick.gif", "joints.png", "paths.png", "pulses.png"):
        image = next(i for i, line in enumerate(md)
                     if line.startswith("![") and f"({name})" in line)
        caption = [line for line in md[:image] if line.strip()][-1]
        assert name in caption and len(caption) > len(name) + 20
    summary = json.loads((out / "sil.json").read_text())
    assert summary["requested"] == 1 and len(summary["hops"]) >= 1
    assert math.isfinite(summary["realtime_factor"])


def test_simavr_loader_prints_nothing(loop_fw, plan_files, capfd):
    """simavr's "Loaded ... .text" lines (C stdout) do not reach the user's output."""
    table = sil.table_for(plan_files["steady"], sil.SilOptions(hops=1))
    for _ in range(2):
        with sil.Avr(loop_fw, table) as avr:
            avr.run_to(1000)
    out = capfd.readouterr().out
    assert "Loaded" not in out and ".text" not in out


def _hop(planned, phase_start):
    return sil.HopResult(index=0, liftoff_time=1.0, touchdown_time=1.25,
                         phase_start_time=phase_start, takeoff_x=0.0, landing_x=0.12,
                         apex_rise=0.08, foot_apex=0.03, clearance={"sole": 0.006},
                         landed=True, cleared=True, planned=planned)


def test_summary_without_a_push_off_says_so(plan_files, robot):
    """replay times no push-off (no firmware phases): no "push -, error +nan ms"."""
    ref = plan_files["steady"].reference
    result = sil.SilResult(robot=robot, obstacle=plan_files["steady"].obstacle.box,
                           requested=1, hops=(_hop(ref, None),), series=None, fell=False,
                           sim_time=2.0, wall_time=1.0)
    text = sil.summary(result)
    assert "no push-off measured" in text and "nan" not in text
    timed = sil.SilResult(robot=robot, obstacle=plan_files["steady"].obstacle.box,
                          requested=1, hops=(_hop(ref, 0.7),), series=None, fell=False,
                          sim_time=2.0, wall_time=1.0)
    want = f"push 300.0 ms, error {(0.3 - ref.launch_time) * 1000:+.1f} ms"
    assert want in sil.summary(timed)


def test_summary_times_are_from_the_launch(plan_files, robot):
    """The text gives the same time base as the plots: seconds from the launch phase's start."""
    ref = plan_files["steady"].reference
    series = SimpleNamespace(phase=np.array([0, L.KIND_LAUNCH, L.KIND_FLIGHT]),
                             frame_t=np.array([0.0, 0.7, 0.98]))
    result = sil.SilResult(robot=robot, obstacle=plan_files["steady"].obstacle.box,
                           requested=1, hops=(_hop(ref, 0.7),), series=series, fell=False,
                           sim_time=2.0, wall_time=1.0)
    text = sil.summary(result)
    # _hop lifts off at 1.0 s and touches down at 1.25 s of simulation.
    assert "lift-off 0.3000 s" in text and "touchdown 0.5500 s" in text
    assert "from the launch" in text


# --- figures ------------------------------------------------------------------------

@pytest.fixture(scope="module")
def replayed(plan_files):
    plan = plan_files["steady"]
    return (replay(plan, ReplayOptions(hops=2)),
            simulate.simulate_plan(plan, hops=2, start="launch"))


def test_stick_gif_frame_has_title_mm_axes_solid_obstacles_and_hop_labels(replayed, plan_files):
    result, ideal = replayed
    ob = plan_files["steady"].obstacle
    fig, draw, frames = figures.stick_animation(result, ideal)
    draw(frames // 2)
    (ax,) = fig.axes
    assert ax.get_title().strip()
    assert "(mm)" in ax.get_xlabel() and "(mm)" in ax.get_ylabel()
    boxes = [p for p in ax.patches if isinstance(p, Rectangle)]
    assert len(boxes) == len(result.hops) >= 1
    for box, hop in zip(boxes, result.hops):
        assert box.get_fill() and box.get_facecolor()[3] == 1.0     # solid, opaque
        assert box.get_width() == pytest.approx(ob.length * 1e3)
        assert box.get_height() == pytest.approx(ob.height * 1e3)
        assert box.get_x() == pytest.approx((hop.takeoff_x + ob.near_edge_x) * 1e3)
    labels = [t.get_text() for t in ax.texts if t.get_text().startswith("hop ")]
    assert len(labels) == len(result.hops)
    for text, hop in zip(labels, result.hops):
        number, clearance = re.fullmatch(r"hop (\d+)\n([-+0-9.]+) mm", text).groups()
        assert int(number) == hop.index + 1
        assert float(clearance) == pytest.approx(hop.min_clearance * 1e3, abs=0.051)
    # The plan's COG path, faint, beside the loop's.
    ghost = [ln for ln in ax.lines if len(ln.get_xdata()) == len(ideal.series.t)
             and np.allclose(ln.get_ydata(), ideal.series.cog[:, 1] * 1e3)]
    assert ghost and all((ln.get_alpha() or 1.0) < 1.0 for ln in ghost)
    assert any("from the launch" in t.get_text() for t in ax.texts)


def test_robustness_plot_is_titled_with_hop_axes_when_every_trial_fails():
    trials = [{"servo_speed": s, "ok_hops": 0, "switch_delay": 0.001, "requested": 3}
              for s in (0.9, 1.0, 1.1)]
    fig = figures.robustness_figure(trials)
    assert fig.get_suptitle().strip()
    scatter = fig.axes[0]
    lo, hi = scatter.get_ylim()
    assert lo < 0 and hi >= 3                       # 0..3 hops, not -0.04..0.04
    assert set(scatter.get_yticks()) == {0, 1, 2, 3}
    assert "(" in scatter.get_xlabel()              # a unit
