"""The Monte Carlo's draws (sim/robustness.py) and a hop-to-rest plan's trials.

The steady cycle's small run is in tests/test_sil.py (test_robustness_small_run).
"""

import dataclasses

import numpy as np
import pytest

from hopbot.planfile import plan_file
from hopbot.sim import robustness as rb
from hopbot.sim import sil


def test_the_contact_time_constant_is_drawn_log_uniform_in_its_range():
    """2-20 ms, log-uniform: the median of many draws is near the geometric mean
    sqrt(2 x 20) = 6.3 ms (a uniform draw's would be 11 ms); a tenth of the decade's
    log width lies below 2 x 10^0.1 = 2.5 ms."""
    trials = rb.draw_trials(400, seed=3)
    c = np.array([t.contact_time for t in trials])
    assert c.min() >= 0.002 and c.max() <= 0.020
    assert 0.0053 < float(np.median(c)) < 0.0075
    assert 0.06 < float(np.mean(c < 0.002 * 10 ** 0.1)) < 0.14


def test_adding_the_contact_time_keeps_a_seeds_other_draws():
    """The contact time has its own stream: the other values of a seed are those a
    generator of that seed draws in the order they always were drawn."""
    (t,) = rb.draw_trials(1, seed=5)
    rng = np.random.default_rng(5)
    assert t.mass_scale == tuple(rng.uniform(0.9, 1.1, 3))
    assert t.inertia_scale == tuple(rng.uniform(0.9, 1.1, 3))
    assert t.servo_gain == rng.uniform(0.7, 1.3)


def test_the_trials_contact_time_reaches_the_mujoco_model(robot, plan_files):
    """The loop of a trial has the drawn time constant as solref[0] on the heel and
    toe spheres (the contacts' damping ratio unchanged)."""
    trial = dataclasses.replace(rb.draw_trials(1, seed=2)[0], contact_time=0.0137)
    plan = plan_files["steady"]
    opts = rb.trial_options(plan, trial, hops=1)
    model, _, _, _ = sil.loop_model(robot, plan, opts)
    for name in ("heel", "toe"):
        np.testing.assert_array_equal(model.geom_solref[model.geom(name).id], [0.0137, 1.0])


def test_hop_to_rest_trials_are_judged_and_their_failures_counted(loop_fw, shuffle_plan):
    """Two trials of the quick hop-to-rest plan (a servo of three times the stall
    torque; planned without the obstacle and with a 0.3 s rest, so its hops do not
    count): each trial's hop is judged, and the report counts every reason of
    each trial's first failing hop."""
    plan, _, sv = shuffle_plan
    strong = dataclasses.replace(sv, stall_torque=3 * sv.stall_torque)
    res = rb.monte_carlo(plan_file(plan), loop_fw, trials=2, hops=1, seed=4, workers=2,
                         base=sil.SilOptions(servo=strong))
    assert len(res.trials) == 2
    want: dict[str, int] = {}
    for t in res.trials:
        assert 0.002 <= t["contact_time"] <= 0.020
        assert t["ok_hops"] == 0 and t["consecutive_ok"] == 0
        assert t["reasons"][0] and t["why"][0]
        for r in t["reasons"][0]:
            want[r] = want.get(r, 0) + 1
    assert res.all_ok_share == 0.0
    assert res.failure_modes == want


@pytest.mark.parametrize("reasons, consecutive, want", [
    ([["heel short"], []], 0, {"heel short": 1}),
    ([[], ["contact lost", "not at rest"]], 1, {"contact lost": 1, "not at rest": 1}),
    ([[], []], 2, {}),
])
def test_failure_modes_count_the_first_failing_hop_of_each_trial(reasons, consecutive, want):
    trial = {"reasons": reasons, "consecutive_ok": consecutive}
    res = rb.Robustness(trials=(trial, dict(trial)), hops=2)
    assert res.failure_modes == {k: 2 * n for k, n in want.items()}


def test_the_plot_shows_the_failure_modes():
    """A third panel: one bar per failure mode, the trials counted under it."""
    from hopbot.sim.figures import robustness_figure
    trials = [{"servo_speed": s, "ok_hops": 0, "switch_delay": 0.001, "requested": 2}
              for s in (0.9, 1.1)]
    fig = robustness_figure(trials, {"clearance": 2, "not at rest": 1})
    panel = next(ax for ax in fig.axes if ax.get_title().startswith("failure modes"))
    assert [t.get_text() for t in panel.get_yticklabels()] == ["clearance", "not at rest"]
    assert [p.get_width() for p in panel.patches] == [2, 1]


def test_the_ends_move_one_parameter_at_a_time(robot):
    """The nominal robot and each parameter at each end of its range, every other at
    its nominal value, each differing from the nominal in one field; the switch
    delay's and the contact time's low ends are the loop's nominal values (0, 2 ms),
    so they are not run again: 1 + 2 x 9 - 2 runs."""
    spread = rb.Spread()
    ends = rb.end_trials(robot.servo, spread)
    assert len(ends) == 1 + 2 * len(rb.END_PARAMETERS) - 2
    label, nominal = ends[0]
    assert label == "nominal" and nominal.servo_gain == 1.0
    assert nominal.rotor_inertia == robot.servo.rotor_inertia
    fields = [f.name for f in dataclasses.fields(rb.Trial) if f.name != "index"]
    for (label, t) in ends[1:]:
        changed = [f for f in fields if getattr(t, f) != getattr(nominal, f)]
        assert len(changed) == 1, (label, changed)
    by = dict(ends)
    assert by["gain low"].servo_gain == 1 - spread.gain
    assert by["rotor inertia high"].rotor_inertia == spread.rotor_inertia[1]
    assert by["contact time high"].contact_time == spread.contact_time[1]
    assert [t.index for _, t in ends] == list(range(len(ends)))


def test_a_narrowed_spread_shrinks_each_range_about_the_nominal_robot(robot):
    """Half the spread: factors half as far from 1, the deadband and friction
    ranges halfway to the servo's own values, the rotor inertia and the contact
    time halfway in log; the whole spread is the spread itself, none of it the
    nominal robot alone, and a fraction outside [0, 1] is refused."""
    servo = dataclasses.replace(robot.servo, deadband_us=4.0, rotor_inertia=1e-2,
                                friction=0.2)
    full = rb.Spread()
    half = full.narrowed(0.5, servo, contact_time=0.002)
    assert (half.mass, half.inertia, half.gain, half.speed) == pytest.approx(
        (0.05, 0.05, 0.15, 0.10))
    assert half.deadband_us == pytest.approx((3.0, 5.0))
    assert half.friction == pytest.approx((0.15, 0.30))
    assert half.rotor_inertia == pytest.approx((1e-2 * 0.3 ** 0.5, 1e-2 * 3.0 ** 0.5))
    assert half.contact_time == pytest.approx((0.002, 0.002 * 10 ** 0.5))
    assert half.max_delay == pytest.approx(0.0025)
    assert full.narrowed(1.0, servo, contact_time=0.002) == full
    none = full.narrowed(0.0, servo, contact_time=0.002)
    trials = rb.draw_trials(5, 0, none)
    assert {t.servo_gain for t in trials} == {1.0}
    assert [t.rotor_inertia for t in trials] == pytest.approx([1e-2] * 5)
    assert [t.contact_time for t in trials] == pytest.approx([0.002] * 5)
    with pytest.raises(ValueError, match="fraction in \\[0, 1\\]"):
        full.narrowed(1.5, servo)


def test_the_design_table_figure_marks_each_scale(tmp_path):
    """One point per servo scale at its drive, each labelled with its loop result
    (or "not played"), and the cap as a horizontal line; written as a PNG."""
    from hopbot.sim.figures import plot_servo_scales, servo_scales_figure
    rows = [{"scale": 1.0, "drive": 1.2, "hops": None, "of": 5},
            {"scale": 2.0, "drive": 0.75, "hops": 3, "of": 5}]
    fig = servo_scales_figure(rows, 0.85)
    assert len(fig.axes) == 1               # no climb: no second panel
    ax = fig.axes[0]
    curve, cap = ax.get_lines()
    np.testing.assert_array_equal(curve.get_xydata(), [[1.0, 1.2], [2.0, 0.75]])
    assert list(cap.get_ydata()) == [0.85, 0.85]
    notes = {t.get_text(): t.xy for t in ax.texts}
    assert notes == {"not played": (1.0, 1.2), "3/5 hops": (2.0, 0.75)}
    path = tmp_path / "scales.png"
    plot_servo_scales(rows, 0.85, path)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_design_table_figure_shows_the_highest_obstacle_through_the_loop():
    """With the climb's results, a second panel: a bar per scale at its highest
    obstacle in mm, "none" where no rung passes."""
    from hopbot.sim.figures import servo_scales_figure
    rows = [{"scale": 1.0, "drive": 1.2, "hops": None, "of": 5, "highest": None},
            {"scale": 2.0, "drive": 0.75, "hops": 5, "of": 5, "highest": 0.015}]
    fig = servo_scales_figure(rows, 0.85)
    assert len(fig.axes) == 2
    bars = fig.axes[1].patches
    assert [round(b.get_height(), 9) for b in bars] == [0.0, 15.0]
    assert [b.get_x() + b.get_width() / 2 for b in bars] == [1.0, 2.0]
    assert {t.get_text() for t in fig.axes[1].texts} == {"none", "15 mm"}


def _as_trial_dicts(trials, clearance):
    return [dict(dataclasses.asdict(t), min_clearance=[c] if c is not None else [])
            for t, c in zip(trials, clearance)]


def test_the_clearance_fit_finds_a_known_linear_law():
    """Clearances made by hand from the drawn parameters: 6 mm per unit of body
    inertia factor, -3 mm per unit of lower-leg mass factor, 1 mm per log of the
    rotor inertia. The fit gives back those slopes times each parameter's
    standard deviation, R^2 1, largest first."""
    drawn = rb.draw_trials(60, seed=4)
    m0 = np.array([t.mass_scale[0] for t in drawn])
    i2 = np.array([t.inertia_scale[2] for t in drawn])
    rotor = np.log([t.rotor_inertia for t in drawn])
    y = 0.010 + 0.006 * (i2 - 1) / 0.1 - 0.003 * (m0 - 1) / 0.1 + 0.001 * rotor
    fit = rb.clearance_sensitivity(_as_trial_dicts(drawn, y))
    assert fit.r2 == pytest.approx(1.0, abs=1e-12) and fit.trials == 60
    got = dict(fit.per_sd)
    assert [n for n, _ in fit.per_sd[:3]] == ["body inertia", "lower leg mass", "rotor inertia"]
    assert got["body inertia"] == pytest.approx(0.06 * i2.std(), rel=1e-9)
    assert got["lower leg mass"] == pytest.approx(-0.03 * m0.std(), rel=1e-9)
    assert got["rotor inertia"] == pytest.approx(0.001 * rotor.std(), rel=1e-9)
    assert abs(got["servo gain"]) < 1e-12


def test_the_clearance_fit_wants_enough_trials_that_flew():
    drawn = rb.draw_trials(30, seed=1)
    # 13 parameters vary: 26 trials that flew are needed; 25 did here
    clearance = [0.01] * 25 + [None] * 5
    assert rb.clearance_sensitivity(_as_trial_dicts(drawn, clearance)) is None
    assert rb.clearance_sensitivity(_as_trial_dicts(drawn, [0.01] * 26 + [None] * 4)) \
        is not None


def test_measuring_every_parameter_draws_what_the_narrowed_spread_draws(robot):
    """Pulling every parameter of the whole spread's draws to F of its distance from
    the nominal robot (linearly, the rotor inertia and the contact time in log) gives
    the draws of Spread.narrowed(F): the two ways of narrowing agree."""
    from hopbot.model.spread import Spread

    servo, contact = robot.servo, 0.002
    names = tuple(name for name, *_ in rb.PARAMETERS)
    pulled = rb.measured(rb.draw_trials(20, seed=4), names, 0.35,
                         rb.nominal_trial(servo, contact))
    narrow = rb.draw_trials(20, seed=4, spread=Spread().narrowed(0.35, servo, contact))
    for a, b in zip(pulled, narrow):
        for field in dataclasses.fields(a):
            assert np.allclose(getattr(a, field.name), getattr(b, field.name),
                               rtol=1e-12, atol=1e-15), field.name


def test_a_measured_parameter_keeps_the_others_and_its_nominal(robot):
    """Fraction 0 sets the named parameter to the nominal robot's value, 1 keeps the
    draw; the rotor inertia is pulled in log: half way is the geometric mean."""
    nominal = rb.nominal_trial(robot.servo)
    (t,) = rb.draw_trials(1, seed=9)
    (zero,) = rb.measured([t], ("servo gain", "upper leg inertia"), 0.0, nominal)
    assert zero.servo_gain == 1.0 and zero.inertia_scale[1] == 1.0
    assert dataclasses.replace(zero, servo_gain=t.servo_gain,
                               inertia_scale=t.inertia_scale) == t
    assert rb.measured([t], ("servo gain",), 1.0, nominal) == [t]
    (half,) = rb.measured([t], ("rotor inertia",), 0.5, nominal)
    assert half.rotor_inertia == pytest.approx(np.sqrt(t.rotor_inertia
                                                       * robot.servo.rotor_inertia))
    with pytest.raises(ValueError, match="fraction in"):
        rb.measured([t], ("servo gain",), 1.5, nominal)


def test_parameter_names_read_the_groups_and_refuse_the_unknown():
    assert rb.parameter_names("Body-Inertia, masses,body_mass") == (
        "body inertia", "lower leg mass", "upper leg mass", "body mass")
    assert rb.parameter_names("servo") == rb.GROUPS["servo"]
    with pytest.raises(ValueError, match="no parameter 'knee'; .*contact-time.*inertias"):
        rb.parameter_names("knee")


def test_a_scan_steps_one_parameter_across_its_range(robot):
    """`--scan`: evenly from the low to the high end of the named parameter's range,
    in log for the rotor inertia (its middle point the geometric mean), every other
    field at the nominal robot's value; fewer than two points are refused."""
    spread = rb.Spread()
    steps = rb.scan_trials("body inertia", robot.servo, spread, points=5)
    nominal = rb.nominal_trial(robot.servo)
    assert [label for label, _ in steps] == [f"body inertia x{v:.3f}"
                                             for v in (0.9, 0.95, 1.0, 1.05, 1.1)]
    assert [t.inertia_scale for _, t in steps] == [
        (1.0, 1.0, pytest.approx(v)) for v in (0.9, 0.95, 1.0, 1.05, 1.1)]
    assert [t.index for _, t in steps] == list(range(5))
    for _, t in steps:
        assert dataclasses.replace(t, index=0, inertia_scale=(1.0,) * 3) == nominal
    rotor = [t.rotor_inertia for _, t in rb.scan_trials("rotor inertia", robot.servo,
                                                        spread, points=3)]
    assert rotor == pytest.approx([3e-3, (3e-3 * 3e-2) ** 0.5, 3e-2])
    delay = [t.switch_delay for _, t in rb.scan_trials("switch delay", robot.servo,
                                                       spread, points=2)]
    assert delay == [0.0, spread.max_delay]
    with pytest.raises(ValueError, match="at least 2 points"):
        rb.scan_trials("body inertia", robot.servo, spread, points=1)


def test_the_loop_tilts_by_the_body_inertia_as_the_flight_integral_says(robot, loop_fw,
                                                                         shuffle_plan):
    """Three trials of the quick plan with the body's inertia at the ends and the
    middle of its spread: each records its hop's touchdown tilt (the sole's angle,
    + toe up) and landing, and the tilt grows with the inertia at the rate
    planner/tilt.py's first-order flight integral gives for that plan (its term
    is per standard deviation, spread / sqrt 3), within a third."""
    from hopbot.planner.tilt import TERMS, solution_terms
    plan, sol, sv = shuffle_plan
    strong = dataclasses.replace(sv, stall_torque=3 * sv.stall_torque)
    steps = rb.scan_trials("body inertia", sv, points=3)
    res = rb.monte_carlo(plan_file(plan), loop_fw, trials=3, hops=1, workers=2,
                         base=sil.SilOptions(servo=strong), drawn=[t for _, t in steps])
    tilt = np.array([t["touchdown_tilt"][0] for t in res.trials])
    assert all(len(t["landing_x"]) == 1 for t in res.trials)
    term = solution_terms(robot, sol, sv.frame)[TERMS.index("body inertia")]
    per_end = term * np.sqrt(3)          # the tilt of +-0.10, the spread's end
    # the central difference: the first-order term is the slope at the nominal robot
    assert (tilt[2] - tilt[0]) / 2 == pytest.approx(per_end, rel=1 / 3)
    assert tilt[0] < tilt[1] < tilt[2]


def test_the_scan_figure_marks_the_runs_that_hop_and_names_the_failures():
    """Each run at its scanned value: its first touchdown tilt and clearance in mrad
    and mm, the runs that make every hop apart from those that do not, these
    labelled with their first failing hop's reasons; a run that never flew has no
    point."""
    from hopbot.sim.figures import scan_figure

    def trial(i, scale, tilt, ok, reasons):
        return {"index": i, "inertia_scale": [1.0, 1.0, scale], "consecutive_ok": ok,
                "fell": not ok, "why": ["x" if reasons else ""],
                "reasons": [reasons], "touchdown_tilt": [tilt] if tilt is not None else [],
                "min_clearance": [0.004] if tilt is not None else []}
    trials = [trial(0, 0.9, -0.05, 0, ["clearance"]), trial(1, 1.0, 0.001, 2, []),
              trial(2, 1.1, 0.04, 0, ["contact lost", "not at rest"]),
              trial(3, 1.05, None, 0, ["not made"])]
    fig = scan_figure(trials, "body inertia", hops=2)
    tilt_ax = fig.axes[0]
    good, bad = tilt_ax.collections
    np.testing.assert_allclose(good.get_offsets(), [[1.0, 1.0]])
    np.testing.assert_allclose(bad.get_offsets(), [[0.9, -50.0], [1.1, 40.0]])
    assert [t.get_text() for t in tilt_ax.texts] == ["clearance", "contact lost, not at rest"]
    assert "body inertia (x nominal)" in tilt_ax.get_xlabel()
    assert "1 of 4 runs make all 2 hop(s)" in fig.texts[0].get_text()
