"""`hopbot report`: the figures' files and the physics of the numbers they plot."""

import json
import struct
from dataclasses import replace

import numpy as np
import pytest
from matplotlib.image import imread
from matplotlib.patches import Rectangle
from numpy.polynomial import Polynomial
from scipy.integrate import trapezoid

from hopbot import poly, report
from hopbot.cli import EXIT_INPUT, EXIT_OK, main
from hopbot.model import kinematics as kin
from hopbot.planfile import plan_file
from hopbot.planner import posture

PAPER_FIGURES = {3, 4, 6, 7, 9, 10, 11, 12, 13}


@pytest.fixture(scope="module")
def plan(planned):
    return plan_file(planned["paper"])


@pytest.fixture(scope="module")
def written(plan, tmp_path_factory):
    """The CLI run once on the paper plan: (exit code, output directory)."""
    base = tmp_path_factory.mktemp("report")
    path = base / "plan.json"
    path.write_text(json.dumps(plan.to_dict()))
    out = base / "figures"
    return main(["report", str(path), "-o", str(out)]), out


def _png_size(path):
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n" and head[12:16] == b"IHDR"
    return struct.unpack(">II", head[16:24])


def test_cli_writes_every_paper_figure(written):
    """Exit 0; one valid, non-blank PNG under 150 KB per paper figure, all indexed."""
    code, out = written
    assert code == EXIT_OK
    index = json.loads((out / "report.json").read_text())
    assert {f["paper_figure"] for f in index["figures"]} == PAPER_FIGURES
    md = (out / "index.md").read_text()
    for fig in index["figures"]:
        path = out / fig["file"]
        width, height = _png_size(path)
        assert width >= 400 and height >= 300
        assert 5_000 < path.stat().st_size < 150_000
        rgb = np.round(imread(path)[..., :3] * 255).astype(np.int64)
        # A drawn plot has many colours (lines, text, antialiasing), not one flat fill.
        assert len(np.unique(rgb @ np.array([65536, 256, 1]))) > 20
        assert fig["file"] in md and fig["caption"] in md
    # Each figure opens with its one-line caption: the last text line before its image.
    lines = md.splitlines()
    for fig in index["figures"]:
        image = next(i for i, line in enumerate(lines)
                     if line.startswith("![") and line.endswith(f"({fig['file']})"))
        opening = [line for line in lines[:image] if line.strip()][-1]
        assert fig["caption"] in opening and f"Fig {fig['paper_figure']}" in opening


@pytest.mark.parametrize("content, message", [
    (None, "cannot read plan"),
    ("not json", "is not JSON"),
    ('{"some": "thing"}', "not a hopbot plan"),
    ('{"format": "hopbot-plan", "version": 1}', "plan key 'method' is missing"),
])
def test_bad_input_exits_2(tmp_path, capsys, content, message):
    """Missing file, not JSON, not a plan, an incomplete plan: exit 2 with a clear message."""
    path = tmp_path / "plan.json"
    if content is not None:
        path.write_text(content)
    assert main(["report", str(path), "-o", str(tmp_path / "out")]) == EXIT_INPUT
    assert message in capsys.readouterr().err
    assert not (tmp_path / "out" / "index.md").exists()


def test_quintic_and_sextic_meet_the_same_boundary_conditions(plan, robot):
    """Figs 3-4: both orders meet x, x', x'' at both ends; before = the plan's flight."""
    d = report.polynomial_orders(plan, robot)
    t_f = d.duration
    ends = np.array([0.0, t_f])
    for k in range(3):
        for quintic, sextic in zip(d.curves("quintic"), d.curves("sextic")):
            np.testing.assert_allclose(quintic(ends, k), sextic(ends, k),
                                       atol=1e-9 * max(1.0, t_f ** -k))
    cy = report.cycle(plan)
    np.testing.assert_allclose(d.sextic_before(ends), cy.servo[[cy.takeoff_index, -1], 1:],
                               atol=1e-9)
    # The change is real: the touchdown knee/hip velocities move.
    before, after = d.curves("quintic")
    assert np.abs(before(t_f, 1) - after(t_f, 1)).max() > 0.5


def _with_flight(plan, servo):
    return replace(plan, phases=tuple(replace(p, servo=servo) if p.name == "flight" else p
                                      for p in plan.phases))


def test_figs_3_4_read_the_whole_piecewise_flight(plan, robot):
    """The flight cut into two pieces (each in its own local time) gives the same curves;
    a second piece that ends elsewhere moves the quintic's end conditions with it."""
    flight = plan.phase("flight")
    (c,), (t_f,) = flight.servo.coeffs, flight.servo.durations
    cut = 0.4 * t_f
    shifted = [Polynomial(row)(Polynomial([cut, 1.0])).coef for row in c]   # c(cut + x)
    later = np.array([np.pad(s, (0, c.shape[-1] - len(s))) for s in shifted])
    two = poly.Piecewise([c, later], [cut, t_f - cut])
    one, split = (report.polynomial_orders(p, robot) for p in (plan, _with_flight(plan, two)))
    t = np.linspace(0.0, t_f, 201)
    for which in ("quintic", "sextic"):
        for a, b in zip(one.curves(which), split.curves(which)):
            np.testing.assert_allclose(b(t), a(t), atol=1e-9)
    np.testing.assert_allclose(split.sextic_after.coeffs, one.sextic_after.coeffs,
                               rtol=1e-7, atol=1e-9)
    bent = later.copy()
    bent[1:, 3] += 5.0                      # knee and hip + 5 x^3 in the second piece
    other = poly.Piecewise([c, bent], [cut, t_f - cut])
    d = report.polynomial_orders(_with_flight(plan, other), robot)
    np.testing.assert_allclose(d.sextic_before(t), other(t)[:, 1:], atol=1e-12)
    ends = np.array([0.0, t_f])
    for k in range(3):
        np.testing.assert_allclose(d.quintic_before(ends, k), other(ends, k)[:, 1:],
                                   atol=1e-8 * max(1.0, t_f ** -k))
    assert np.abs(d.quintic_before(t_f) - one.quintic_before(t_f)).min() > 1e-3


def test_sextic_refit_stays_closest_to_the_trajectory_before(plan, robot):
    """Fig 4: the refitted t^3 (T - t)^3 term minimizes the change, so it beats the quintic."""
    d = report.polynomial_orders(plan, robot)
    t = np.linspace(0.0, d.duration, 2001)
    bump = poly.evaluate(poly.bump(d.duration), t)[:, None]
    before = d.sextic_before(t)
    after = d.sextic_after(t)

    def dist(curve):
        return trapezoid((curve - before) ** 2, t, axis=0)

    change_q = d.quintic_after(t) - d.quintic_before(t)
    assert np.all(dist(after) <= trapezoid(change_q ** 2, t, axis=0) + 1e-15)
    eps = 0.01 * np.abs(d.sextic_after.coeffs[0, :, -1])
    assert np.all(dist(after) < dist(after + eps * bump))
    assert np.all(dist(after) < dist(after - eps * bump))


def test_stick_hops_are_laid_end_to_end(plan, robot):
    """Fig 6: each hop takes off where the previous one landed; the obstacle lies between."""
    hops = report.stick_hops(plan, robot, hops=4)
    ob = plan.obstacle
    for prev, hop in zip(hops, hops[1:]):
        assert hop.points[0, 0, 0] == pytest.approx(prev.points[-1, 0, 0], abs=1e-12)
        assert hop.takeoff_x == pytest.approx(prev.landing_x, abs=1e-12)
    for hop in hops:
        stance = hop.points[~hop.flight, 0]
        np.testing.assert_allclose(stance, np.broadcast_to(stance[0], stance.shape), atol=1e-12)
        assert hop.takeoff_x + robot.toe < hop.obstacle_x
        assert hop.obstacle_x + ob.length < hop.landing_x - robot.heel
        assert hop.flight.any() and (~hop.flight).any()


def test_inertia_matching_curve_peaks_at_the_eq13_optimum(plan, robot):
    """Fig 7: the sweep's maximum sits where posture.optimize_takeoff puts theta1."""
    d = report.inertia_matching_curve(plan, robot)
    best = posture.optimize_takeoff(robot, d.jumping_angle)
    assert best.theta[2] == pytest.approx(d.theta3, abs=1e-6)
    step = d.theta1[1] - d.theta1[0]
    assert abs(d.peak_theta1 - best.theta[0]) <= step
    assert np.nanmax(d.inertia_matching) <= best.inertia_matching * (1 + 1e-9)
    ok = np.isfinite(d.theta2)
    th = np.stack([d.theta1[ok], d.theta2[ok], np.full(ok.sum(), d.theta3)], axis=-1)
    np.testing.assert_allclose(kin.jumping_angle(robot, th), d.jumping_angle, atol=1e-4)
    assert ok.sum() > 20   # a curve, not a few isolated postures


def test_grf_impulse_is_the_stance_momentum_change(plan, robot):
    """Fig 9: integral of (GRF - M g) over the stance = M (v_G(take-off) - v_G(touchdown+))."""
    d = report.ground_reaction(plan, robot)
    cy = report.cycle(plan)
    th, thd = cy.theta[cy.stance], cy.theta_dot[cy.stance]
    v = np.einsum("nij,nj->ni", kin.cog_jacobian(robot, th[[0, -1]]), thd[[0, -1]])
    np.testing.assert_allclose(d.impulse, robot.total_mass * (v[1] - v[0]), atol=1e-4)
    assert d.weight == pytest.approx(robot.total_mass * robot.gravity)


def test_angular_momentum_is_conserved_in_flight_and_balanced_in_stance(plan, robot):
    """Fig 10: mu_G constant in flight (eq 18); in stance d(mu_F)/dt = -M g X_G - tau_F (eq 3)."""
    d = report.angular_momentum(plan, robot)
    cy = report.cycle(plan)
    flight = d.about_cog[~cy.stance]
    np.testing.assert_allclose(flight, plan.flight.angular_momentum_cog, atol=1e-9)
    rate = np.gradient(d.about_foot, d.stance_t)
    expected = (-robot.total_mass * robot.gravity * cy.cog[cy.stance, 0]
                - cy.torque[cy.stance, 0])
    inner = slice(2, -2)
    scale = np.abs(expected).max()
    assert np.abs(rate[inner] - expected[inner]).max() < 1e-3 * scale


def test_joint_series_agree_with_the_plan_checks(plan, robot):
    """Figs 11-12: range margins and peak torques match the planner's own checks."""
    checks = {c.name: c.value for c in plan.checks}
    angles = report.joint_angles(plan, robot)
    torques = report.joint_torques(plan, robot)
    for j, name in enumerate(("ankle", "knee", "hip")):
        margin = min(min(checks[f"{ph}_range_{name}_min"] - robot.range_min[j],
                         robot.range_max[j] - checks[f"{ph}_range_{name}_max"])
                     for ph in ("stance", "flight"))
        assert angles.margin[j] == pytest.approx(margin, abs=1e-6)
        peak = max(checks[f"{ph}_torque_{name}"] for ph in ("stance", "flight"))
        assert np.abs(torques.values[:, j]).max() == pytest.approx(peak, abs=1e-6)
    np.testing.assert_array_equal(torques.upper, -torques.lower)
    assert torques.upper[0] == robot.servo.stall_torque


def test_foot_lift_differs_only_through_the_knee_hip_shape_terms(plan, robot):
    """Fig 13: the t^6 coefficients differ by exactly the knee/hip shape (eqs 22, 26).

    The rest is the quintic re-solved from the same postures, moved only by
    the re-iterated take-off body rate (eq 24), so the foot starts and ends alike.
    """
    d = report.foot_lift(plan, robot)
    cy = report.cycle(plan)
    np.testing.assert_allclose(d.foot_with, cy.foot[cy.takeoff_index:], atol=1e-9)
    # bump = t^3 (T - t)^3 has t^6 coefficient -1.
    six = d.coeffs_with[:, 6] - d.coeffs_without[:, 6]
    np.testing.assert_allclose(six, -np.array([0.0, *d.shape[1:]]), rtol=1e-9, atol=1e-9)
    assert np.abs(d.shape[1:]).min() > 0
    np.testing.assert_allclose(d.coeffs_with[:, 0], d.coeffs_without[:, 0], atol=1e-12)
    np.testing.assert_allclose(d.foot_without[[0, -1]], d.foot_with[[0, -1]], atol=1e-9)
    assert np.abs(d.foot_with[:, 1] - d.foot_without[:, 1]).max() > 1e-3


def test_fig6_is_titled_in_mm_with_solid_obstacles_and_a_zoom_on_one(plan, robot):
    """Fig 6: a title, mm axes, every obstacle a solid box, one panel zoomed on an obstacle."""
    hops = report.stick_hops(plan, robot)
    ob = plan.obstacle
    fig = report._draw_stick(hops, plan)
    assert fig.get_suptitle().strip()
    stride_mm = (hops[0].landing_x - hops[0].takeoff_x) * 1e3
    spans = []
    for ax in fig.axes:
        assert "(mm)" in ax.get_xlabel() and "(mm)" in ax.get_ylabel()
        boxes = [p for p in ax.patches if isinstance(p, Rectangle)]
        assert boxes
        for box in boxes:
            assert box.get_fill() and box.get_facecolor()[3] == 1.0
            assert box.get_width() == pytest.approx(ob.length * 1e3)
            assert box.get_height() == pytest.approx(ob.height * 1e3)
            assert any(box.get_x() == pytest.approx(h.obstacle_x * 1e3) for h in hops)
        lo, hi = ax.get_xlim()
        spans.append((hi - lo, ax.get_ylim()))
        assert hi - lo < 2.5 * stride_mm         # about one hop's stride, not all three
    width, (y_lo, y_hi) = min(spans)
    # The zoom: a few obstacle lengths wide, a few obstacle heights tall.
    assert width < 10 * ob.length * 1e3 and y_hi < 6 * ob.height * 1e3
