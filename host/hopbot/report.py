"""Figures of a plan, numbered as in the paper: `hopbot report plan.json -o DIR`.

Paper figure -> file (and the data function that computes what it plots):
  Fig 3   5th-order joint polynomial, before/after a changed boundary
          condition                                 fig03_quintic.png  (polynomial_orders)
  Fig 4   6th-order polynomial, same change         fig04_sextic.png   (polynomial_orders)
  Fig 6   stick diagram of consecutive hops         fig06_stick.png    (stick_hops)
  Fig 7   inertia matching vs take-off posture      fig07_inertia_matching.png
                                                                       (inertia_matching_curve)
  Fig 9   ground reaction force in stance           fig09_grf.png      (ground_reaction)
  Fig 10  angular momentum (COG; foot in stance)    fig10_angular_momentum.png
                                                                       (angular_momentum)
  Fig 11  joint (servo) angles and their ranges     fig11_joint_angles.png (joint_angles)
  Fig 12  joint torques and the servo stall torque  fig12_torques.png  (joint_torques)
  Fig 13  foot height with/without the foot-lift
          correction over the obstacle (eqs 25-28)  fig13_foot_height.png (foot_lift)

Data flows plan JSON -> report: the numbers come from the plan's samples
except where the plan cannot hold them, which are recomputed from the
plan's own parameters: the polynomial comparison (Figs 3-4), the inertia
matching sweep (Fig 7) and the flight without the correction (Fig 13).
Drawing uses matplotlib ``Figure`` objects, never pyplot, so no figure
state outlives a call. Fig 9 of the paper varies the take-off posture; that
needs re-planning, so here it is the plan's own stance.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Callable

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle
from numpy.polynomial import polynomial as P
from scipy.integrate import trapezoid

from hopbot import poly
from hopbot.model import dynamics as dyn
from hopbot.model import joints
from hopbot.model import kinematics as kin
from hopbot.model.robot import JOINTS, Robot
from hopbot.planfile import Obstacle, PlanFile, PlanFileError
from hopbot.planner import posture
from hopbot.planner.flight import FlightSpec, plan_flight

# Figs 3-4: the changed boundary condition is the touchdown foot velocity
# factor k2 (eq 16), raised by 0.8 of the COG's sink speed: large enough to
# move the joints' touchdown velocities by several rad/s, yet a foot that
# still lands no faster than the COG for the paper's k2 = 0.2.
K2_STEP = 0.8
STICK_HOPS = 3
STICK_EVERY = 0.04     # s between drawn postures (Fig 6)
SWEEP_POINTS = 321     # theta1 grid of Fig 7
DPI = 100              # keeps each PNG well under 150 KB


@dataclass(frozen=True)
class Cycle:
    """One hop cycle of the plan's samples (docs/plan-format.md): stance, then flight."""

    t: np.ndarray
    stance: np.ndarray          # bool mask of the stance samples
    theta: np.ndarray
    theta_dot: np.ndarray
    servo: np.ndarray
    foot: np.ndarray
    cog: np.ndarray
    torque: np.ndarray
    grf: np.ndarray

    @property
    def takeoff_index(self) -> int:
        """The last stance sample is the take-off instant (the flight's t = 0)."""
        return int(np.nonzero(self.stance)[0][-1])

    @property
    def stance_duration(self) -> float:
        return float(self.t[self.takeoff_index])


def cycle(plan: PlanFile) -> Cycle:
    s = plan.samples
    return Cycle(t=s.t, stance=~s.flight, theta=s.theta, theta_dot=s.theta_dot, servo=s.servo,
                 foot=s.foot, cog=s.cog, torque=s.torque, grf=s.grf)


def has_flight_parameters(plan: PlanFile) -> bool:
    """The plan carries the paper's flight parameters (eqs 15-28) that Figs 3, 4, 7 and 13
    re-plan from; a method without them (no takeoff, touchdown or flight section) gets
    the other figures only."""
    return None not in (plan.takeoff, plan.touchdown, plan.flight)


def flight_spec(plan: PlanFile) -> FlightSpec:
    """The plan's flight parameters (eqs 15-28) as a :class:`FlightSpec`."""
    if plan.takeoff is None or plan.touchdown is None or plan.flight is None:
        raise PlanFileError(f"the {plan.method} plan has no takeoff, touchdown and flight "
                            "sections: the paper's flight figures need them")
    return FlightSpec(duration=plan.flight.duration, takeoff=plan.takeoff.theta,
                      touchdown=plan.touchdown.theta, k=plan.touchdown.k,
                      shape=plan.flight.shape, cog_vx=plan.flight.cog_vx)


def _ends(curve: poly.Piecewise) -> tuple[np.ndarray, np.ndarray]:
    """(x, v, a) of each polynomial at its start and its end, shapes (..., 3)."""
    x, v, a = curve.states(np.array([0.0, curve.end]), hold=False)
    start, end = np.stack([x, v, a], axis=-1)
    return start, end


def _shifted(c: np.ndarray, start: float) -> np.ndarray:
    """Coefficients of c(start + x) in x (c ascending, (..., n))."""
    if start == 0.0:
        return c
    out = np.zeros_like(c)
    power = np.array([1.0])                      # (start + x)^k
    for k in range(c.shape[-1]):
        out[..., :len(power)] += c[..., k, None] * power
        power = P.polymul(power, [start, 1.0])
    return out


# --- Figs 3-4: quintic vs sextic ------------------------------------------------

@dataclass(frozen=True)
class PolynomialOrders:
    """Knee and hip (q1, q2) flight polynomials before and after a changed condition.

    Each curve is a :class:`poly.Piecewise` of (knee, hip) in local time on
    [0, duration]. The sextic before is the plan's own flight, all its
    pieces; the quintic before is the one through that flight's end
    conditions. After the change the quintic is the new one and the sextic
    adds the t^3 (T - t)^3 term that stays closest (least squares over the
    flight) to the trajectory before.
    """

    duration: float
    k_before: tuple[float, ...]
    k_after: tuple[float, ...]
    quintic_before: poly.Piecewise
    quintic_after: poly.Piecewise
    sextic_before: poly.Piecewise
    sextic_after: poly.Piecewise
    range_min: np.ndarray
    range_max: np.ndarray

    def curves(self, which: str) -> tuple[poly.Piecewise, poly.Piecewise]:
        """(before, after) of ``"quintic"`` or ``"sextic"``."""
        if which == "quintic":
            return self.quintic_before, self.quintic_after
        return self.sextic_before, self.sextic_after


def _integral(c: np.ndarray, duration: float) -> float:
    """Exact integral over [0, duration] of the polynomial with ascending coefficients c."""
    return float(P.polyval(duration, P.polyint(c)))


def polynomial_orders(plan: PlanFile, robot: Robot, k2_step: float = K2_STEP) -> PolynomialOrders:
    """Figs 3-4 (eqs 21-22): the same change of k2 (eq 16) for both polynomial orders.

    The quintic is fixed by the six boundary conditions, so a changed
    condition moves the whole trajectory. The sextic adds c t^3 (T - t)^3
    (poly.py): its c can absorb the change, here by minimizing the squared
    distance to the before-change trajectory, c = <s_before - quintic_after, b> / <b, b>,
    the inner product summed over the plan's flight pieces.
    """
    spec = flight_spec(plan)
    k_after = (spec.k[0], spec.k[1] + k2_step, spec.k[2], spec.k[3])
    changed = plan_flight(robot, replace(spec, k=k_after))
    t_f = spec.duration
    flight = plan.phase("flight").servo
    before = poly.Piecewise(flight.coeffs[:, 1:], flight.durations)
    after = poly.Piecewise(changed.coeffs[None, 1:], [t_f])
    quintics = [poly.quintic(t_f, *_ends(c)) for c in (before, after)]
    bump = poly.bump(t_f)
    b2 = _integral(P.polymul(bump, bump), t_f)
    pad = np.concatenate([quintics[1], np.zeros((2, 1))], axis=-1)
    dot = np.zeros(2)
    for start, d, piece in zip(before.starts, before.durations, before.coeffs):
        local_pad, local_bump = _shifted(pad, start), _shifted(bump, start)
        dot += [_integral(P.polymul(P.polysub(s, q), local_bump), d)
                for s, q in zip(piece, local_pad)]
    shape = dot / b2
    one = lambda c: poly.Piecewise(c[None], [t_f])  # noqa: E731
    return PolynomialOrders(t_f, tuple(spec.k), k_after, one(quintics[0]), one(quintics[1]),
                            before, one(pad + shape[:, None] * bump),
                            robot.range_min[1:], robot.range_max[1:])


def _draw_orders(data: PolynomialOrders, which: str) -> Figure:
    before, after = data.curves(which)
    order = 5 if which == "quintic" else 6
    t = np.linspace(0.0, data.duration, 301)
    fig = Figure(figsize=(6.4, 4.6), layout="constrained")
    axes = fig.subplots(2, 1, sharex=True)
    for j, ax in enumerate(axes):
        for c, style, label in ((before, "-", f"k2 = {data.k_before[1]:.2f}"),
                                (after, "--", f"k2 = {data.k_after[1]:.2f} (changed)")):
            ax.plot(t * 1e3, c(t)[:, j], style, label=label)
        _limits(ax, data.range_min[j], data.range_max[j], "joint range")
        ax.set_ylabel(f"{JOINTS[j + 1]} q{j + 1} (rad)")
        ax.legend(fontsize=7, loc="best")
    axes[-1].set_xlabel("flight time (ms)")
    fig.suptitle(f"Fig {3 if order == 5 else 4}: {order}th-order flight polynomial "
                 f"(eq {21 if order == 5 else 22}) under a changed touchdown condition",
                 fontsize=9)
    return fig


# --- Fig 6: stick diagram ---------------------------------------------------------

@dataclass(frozen=True)
class Hop:
    """One hop of Fig 6 in world coordinates: drawn postures and the COG path."""

    t: np.ndarray               # cycle time of each drawn posture
    flight: np.ndarray          # bool per drawn posture
    points: np.ndarray          # (m, 4, 2): foot F, knee K, hip H, body tip
    sole: np.ndarray            # (m, 2, 2): heel, toe
    cog: np.ndarray             # (n, 2) every sample
    sole_path: np.ndarray       # (n, 2, 2) heel, toe at every sample
    takeoff_x: float
    landing_x: float
    obstacle_x: float           # near edge of this hop's obstacle


def stick_hops(plan: PlanFile, robot: Robot, hops: int = STICK_HOPS,
               every: float = STICK_EVERY) -> list[Hop]:
    """Fig 6: steady consecutive hopping (eq 29), one cycle repeated end to end.

    Steady hopping repeats the same cycle, so hop i is the plan's cycle moved
    forward by i strides; postures every ``every`` s plus take-off and touchdown.
    """
    cy = cycle(plan)
    stride = float(cy.foot[-1, 0])
    picks = np.searchsorted(cy.t, np.arange(0.0, cy.t[-1], every))
    idx = np.unique(np.concatenate([picks, [cy.takeoff_index, len(cy.t) - 1]]))
    foot_angle = joints.foot_angle(cy.theta[idx], cy.servo[idx])
    angle_all = joints.foot_angle(cy.theta, cy.servo)
    out = []
    for i in range(hops):
        shift = np.array([i * stride, 0.0])
        foot = cy.foot[idx] + shift
        out.append(Hop(t=cy.t[idx], flight=~cy.stance[idx],
                       points=kin.joints(robot, cy.theta[idx], foot),
                       sole=kin.sole(robot, foot, foot_angle), cog=cy.cog + shift,
                       sole_path=kin.sole(robot, cy.foot + shift, angle_all),
                       takeoff_x=float(foot[np.searchsorted(idx, cy.takeoff_index), 0]),
                       landing_x=float(foot[-1, 0]),
                       obstacle_x=plan.obstacle.near_edge_x + i * stride))
    return out


STICK_HIGHLIGHT = 1    # the hop of Fig 6 drawn in full (the others faint)
FAINT_FLIGHT = "#cfe0f0"   # the other hops of Fig 6: flight and stance postures
FAINT_STANCE = "0.88"


def _draw_stick(hops: list[Hop], plan: PlanFile) -> Figure:
    """Fig 6 in mm: one hop highlighted over the stride, and a zoom on its obstacle."""
    ob = plan.obstacle
    mm = 1e3
    hi = min(STICK_HIGHLIGHT, len(hops) - 1)
    fig = Figure(figsize=(8.0, 4.6), layout="constrained")
    whole, zoom = fig.subplots(1, 2, width_ratios=(0.75, 1.5))
    for ax in (whole, zoom):
        for i, hop in enumerate(hops):
            if ax is zoom and i != hi:
                continue            # the zoom shows only the highlighted hop's obstacle
            main = i == hi
            # Faint: pale solid colours, not alpha (overlaid alpha lines bloat the PNG).
            fly_c, stance_c = ("C0", "0.45") if main else (FAINT_FLIGHT, FAINT_STANCE)
            for pts, sole, fly in zip(hop.points, hop.sole, hop.flight):
                colour = fly_c if fly else stance_c
                ax.plot(pts[:, 0] * mm, pts[:, 1] * mm, "-", color=colour,
                        lw=0.8 if main else 0.6, zorder=2 if main else 1, antialiased=main)
                ax.plot(sole[:, 0] * mm, sole[:, 1] * mm, "-", color=colour, lw=1.5,
                        zorder=2 if main else 1)
            ax.plot(hop.cog[:, 0] * mm, hop.cog[:, 1] * mm, ":", color="C3" if main else "#f4b6b6",
                    lw=1.0, label="COG" if main else None, zorder=2)
            ax.add_patch(Rectangle((hop.obstacle_x * mm, 0.0), ob.length * mm, ob.height * mm,
                                   facecolor="k", edgecolor="k", alpha=1.0, zorder=3,
                                   label="obstacle" if i == hi else None))
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("height (mm)")
    h = hops[hi]
    for k, colour in ((0, "C1"), (1, "C2")):
        zoom.plot(h.sole_path[:, k, 0] * mm, h.sole_path[:, k, 1] * mm, "-", color=colour,
                  lw=1.0, label=("heel" if k == 0 else "toe") + " path")
    top = float(max(hp.points[..., 1].max() for hp in hops))
    # The highlighted hop's stride and a sole's length around it, not all the hops.
    side = max(0.4 * (h.landing_x - h.takeoff_x), plan.robot.toe + 0.01)
    whole.set_xlim((h.takeoff_x - side) * mm, (h.landing_x + side) * mm)
    whole.set_ylim(-10.0, top * mm + 20.0)
    whole.set_aspect("equal")
    whole.set_title(f"hop {hi + 1}, every {STICK_EVERY * 1e3:.0f} ms", fontsize=9)
    pad = max(3.0 * ob.length, 0.04)
    zoom.set_xlim((h.obstacle_x - pad) * mm, (h.obstacle_x + ob.length + pad) * mm)
    zoom.set_ylim(-2.0, (ob.height + max(4.0 * ob.height, 0.03)) * mm)
    zoom.set_aspect("equal")
    zoom.set_title("zoom on the obstacle: the sole's heel and toe", fontsize=9)
    zoom.plot([], [], "-", color="0.45", label="stance posture")
    zoom.plot([], [], "-", color="C0", label="flight posture")
    zoom.legend(fontsize=7, loc="upper right")
    fig.suptitle(f"Fig 6: {len(hops)} consecutive hops (eq 29) over a {ob.height * mm:.0f} x "
                 f"{ob.length * mm:.0f} mm obstacle, hop {hi + 1} highlighted", fontsize=10)
    return fig


# --- Fig 7: inertia matching -----------------------------------------------------

@dataclass(frozen=True)
class MatchingCurve:
    """A_IM (eq 11) over theta1 at the take-off posture's jumping angle and theta3.

    theta2 is re-solved at each theta1 to keep the jumping angle (NaN where
    no posture inside the joint ranges has it).
    """

    theta1: np.ndarray
    theta2: np.ndarray
    inertia_matching: np.ndarray
    theta3: float
    jumping_angle: float
    takeoff_theta: np.ndarray
    takeoff_matching: float

    @property
    def peak_theta1(self) -> float:
        return float(self.theta1[np.nanargmax(self.inertia_matching)])


def inertia_matching_curve(plan: PlanFile, robot: Robot,
                           points: int = SWEEP_POINTS) -> MatchingCurve:
    """Fig 7: eqs 5, 11-13 swept over the ankle angle theta1 (posture.sweep).

    The jumping angle is that of the plan's take-off posture itself, not the
    recorded eq 13 value: a planner may move the take-off off the eq 13
    optimum, and the marked take-off must lie on the plotted curve.
    """
    takeoff = plan.takeoff
    if takeoff is None:
        raise PlanFileError(f"the {plan.method} plan has no takeoff section: Fig 7 needs it")
    interp = posture.Interpretation(takeoff.end_effector, takeoff.weight)
    theta = np.asarray(takeoff.theta, float)
    jump = float(kin.jumping_angle(robot, theta))
    theta1 = np.linspace(robot.range_min[0], robot.range_max[0], points)
    t2, a = posture.sweep(robot, jump, theta1, np.array([theta[2]]), interp)
    p = np.array([np.cos(jump), np.sin(jump)])
    return MatchingCurve(theta1, t2[:, 0], a[:, 0], float(theta[2]), jump, theta,
                         float(posture.inertia_matching(robot, theta, p, interp)))


def _draw_matching(data: MatchingCurve) -> Figure:
    fig = Figure(figsize=(6.4, 4.2), layout="constrained")
    ax = fig.add_subplot()
    ax.plot(data.theta1, data.inertia_matching, label="A_IM = sqrt(DM_IM)")
    ax.plot(data.takeoff_theta[0], data.takeoff_matching, "o", color="C3",
            label=f"take-off theta = ({', '.join(f'{v:.2f}' for v in data.takeoff_theta)})")
    ax.set_xlabel("theta1 (rad)")
    ax.set_ylabel("inertia matching (N)")
    right = ax.twinx()
    right.plot(data.theta1, data.theta2, ":", color="0.5")
    right.set_ylabel("theta2 keeping the jumping angle (rad, dotted)")
    ax.legend(fontsize=7, loc="best")
    ax.set_title(f"Fig 7: inertia matching (eqs 5, 11-13), jumping angle "
                 f"{data.jumping_angle:.3f} rad, theta3 = {data.theta3:.3f} rad", fontsize=9)
    return fig


# --- Figs 9-12: stance forces, momentum, joint series ---------------------------

@dataclass(frozen=True)
class GroundReaction:
    """Fig 9: GRF over the stance (eq 3 inverse dynamics), with weight and friction."""

    t: np.ndarray
    grf: np.ndarray             # (n, 2): tangential, normal
    weight: float
    friction: float

    @property
    def impulse(self) -> np.ndarray:
        """Integral of GRF minus weight over the stance, N s."""
        return trapezoid(self.grf - np.array([0.0, self.weight]), self.t, axis=0)


def ground_reaction(plan: PlanFile, robot: Robot) -> GroundReaction:
    cy = cycle(plan)
    return GroundReaction(cy.t[cy.stance], cy.grf[cy.stance],
                          robot.total_mass * robot.gravity, robot.friction)


def _draw_grf(data: GroundReaction) -> Figure:
    fig = Figure(figsize=(6.4, 4.0), layout="constrained")
    ax = fig.add_subplot()
    t = data.t * 1e3
    ax.plot(t, data.grf[:, 1], label="normal N")
    ax.plot(t, data.grf[:, 0], label="tangential")
    ax.fill_between(t, -data.friction * data.grf[:, 1], data.friction * data.grf[:, 1],
                    color="C1", alpha=0.15, label=f"friction cone |F| <= {data.friction:g} N")
    ax.axhline(data.weight, color="0.4", ls="--", lw=0.8, label="weight M g")
    ax.axhline(0.0, color="k", lw=0.5)
    ax.set_xlabel("stance time from touchdown (ms)")
    ax.set_ylabel("ground reaction force (N)")
    ax.legend(fontsize=7, loc="best")
    ax.set_title("Fig 9: ground reaction force over the stance", fontsize=9)
    return fig


@dataclass(frozen=True)
class Momentum:
    """Fig 10: mu_G (eq 18) over the cycle and mu_F (eq 35) over the stance."""

    t: np.ndarray
    about_cog: np.ndarray
    stance_t: np.ndarray
    about_foot: np.ndarray
    stance_duration: float


def angular_momentum(plan: PlanFile, robot: Robot) -> Momentum:
    cy = cycle(plan)
    st = cy.stance
    return Momentum(cy.t, dyn.angular_momentum_cog(robot, cy.theta, cy.theta_dot),
                    cy.t[st], dyn.angular_momentum_foot(robot, cy.theta[st], cy.theta_dot[st]),
                    cy.stance_duration)


def _draw_momentum(data: Momentum) -> Figure:
    fig = Figure(figsize=(6.4, 4.0), layout="constrained")
    ax = fig.add_subplot()
    _shade_stance(ax, data.stance_duration)
    ax.plot(data.t * 1e3, data.about_cog, label="about the COG, mu_G (eq 18)")
    ax.plot(data.stance_t * 1e3, data.about_foot, "--", label="about the foot, mu_F (eq 35)")
    ax.axhline(0.0, color="k", lw=0.5)
    ax.set_xlabel("cycle time from touchdown (ms)")
    ax.set_ylabel("angular momentum (kg m^2/s)")
    ax.legend(fontsize=7, loc="best")
    ax.set_title("Fig 10: angular momentum (constant about the COG in flight)", fontsize=9)
    return fig


@dataclass(frozen=True)
class JointSeries:
    """Figs 11-12: one value per joint (ankle, knee, hip) over the cycle, with bounds."""

    t: np.ndarray
    values: np.ndarray          # (n, 3)
    lower: np.ndarray           # (3,)
    upper: np.ndarray
    stance_duration: float

    @property
    def margin(self) -> np.ndarray:
        """Least distance inside the bounds per joint (negative: outside)."""
        return np.minimum(self.values - self.lower, self.upper - self.values).min(axis=0)


def joint_angles(plan: PlanFile, robot: Robot) -> JointSeries:
    """Fig 11: servo angles (ankle = theta1 - foot angle, q1, q2) against the joint ranges."""
    cy = cycle(plan)
    return JointSeries(cy.t, cy.servo, robot.range_min, robot.range_max, cy.stance_duration)


def joint_torques(plan: PlanFile, robot: Robot) -> JointSeries:
    """Fig 12: Gamma_s = (tau_F, tau_K, tau_H) (eq 3) against +-stall torque."""
    cy = cycle(plan)
    limit = np.full(3, robot.servo.stall_torque)
    return JointSeries(cy.t, cy.torque, -limit, limit, cy.stance_duration)


def _draw_joints(data: JointSeries, title: str, unit: str, bound: str) -> Figure:
    fig = Figure(figsize=(6.4, 5.2), layout="constrained")
    axes = fig.subplots(3, 1, sharex=True)
    for j, ax in enumerate(axes):
        _shade_stance(ax, data.stance_duration)
        ax.plot(data.t * 1e3, data.values[:, j])
        _limits(ax, data.lower[j], data.upper[j], bound)
        ax.set_ylabel(f"{JOINTS[j]} ({unit})")
        ax.legend(fontsize=7, loc="best")
    axes[-1].set_xlabel("cycle time from touchdown (ms)")
    fig.suptitle(title, fontsize=9)
    return fig


# --- Fig 13: foot lift -----------------------------------------------------------

@dataclass(frozen=True)
class FootLift:
    """Fig 13: the flight with and without the knee/hip t^3 (T - t)^3 terms (eqs 25-28)."""

    t: np.ndarray
    foot_with: np.ndarray       # (n, 2)
    foot_without: np.ndarray
    coeffs_with: np.ndarray     # (3, 7) servo sextics (ankle, knee, hip), local time
    coeffs_without: np.ndarray
    shape: np.ndarray           # (3,) the plan's shape coefficients (ankle, knee, hip)
    obstacle: Obstacle

    def lowest_over_obstacle(self, foot: np.ndarray) -> float:
        """Least foot height above the obstacle's top while over its span (NaN: never)."""
        x0 = self.obstacle.near_edge_x
        over = (foot[:, 0] >= x0) & (foot[:, 0] <= x0 + self.obstacle.length)
        return float(foot[over, 1].min() - self.obstacle.height) if over.any() else np.nan


def foot_lift(plan: PlanFile, robot: Robot) -> FootLift:
    """Recompute the plan's flight twice: as planned and with knee/hip shape zeroed.

    The plan stores one coefficient per joint for the sextic term and the
    correction together (poly.py), so zeroing knee and hip removes the
    foot-lift correction and leaves the quintic (eq 21) for q1, q2; the
    ankle keeps its term because it only turns the massless foot.
    """
    spec = flight_spec(plan)
    with_c = plan_flight(robot, spec)
    without = plan_flight(robot, replace(spec, shape=(spec.shape[0], 0.0, 0.0)))
    return FootLift(with_c.t, with_c.foot, without.foot, with_c.coeffs, without.coeffs,
                    np.asarray(spec.shape, float), plan.obstacle)


def _draw_foot(data: FootLift) -> Figure:
    ob = data.obstacle
    fig = Figure(figsize=(6.4, 4.0), layout="constrained")
    ax = fig.add_subplot()
    ax.plot(data.foot_with[:, 0], data.foot_with[:, 1] * 1e3, label="with correction (eq 26)")
    ax.plot(data.foot_without[:, 0], data.foot_without[:, 1] * 1e3, "--",
            label="without correction")
    ax.add_patch(Rectangle((ob.near_edge_x, 0.0), ob.length, ob.height * 1e3,
                           color="k", alpha=0.8, label="obstacle"))
    ax.axhline((ob.height + ob.margin) * 1e3, color="0.5", ls=":", lw=0.8,
               label="obstacle + margin")
    ax.axhline(0.0, color="k", lw=0.5)
    ax.set_xlabel("foot x from the take-off foot (m)")
    ax.set_ylabel("foot height (mm)")
    ax.legend(fontsize=7, loc="best")
    ax.set_title("Fig 13: vertical position of the foot in flight", fontsize=9)
    return fig


# --- shared drawing helpers -------------------------------------------------------

def _limits(ax: Any, lo: float, hi: float, label: str) -> None:
    ax.axhline(lo, color="C3", ls="--", lw=0.8, label=label)
    ax.axhline(hi, color="C3", ls="--", lw=0.8)


def _shade_stance(ax: Any, duration: float) -> None:
    ax.axvspan(0.0, duration * 1e3, color="0.9", label="stance")


# --- the report ------------------------------------------------------------------

@dataclass(frozen=True)
class FigureEntry:
    """One written figure: its file, the paper's figure number, caption, key numbers."""

    file: str
    paper_figure: int
    caption: str
    numbers: dict[str, Any]


def _number(value: Any) -> Any:
    """JSON-safe numbers: arrays to lists, NaN (no value) to None."""
    arr = np.asarray(value, float)
    if arr.ndim:
        return [_number(v) for v in arr]
    return round(float(arr), 6) if np.isfinite(arr) else None


def _entries(plan: PlanFile, robot: Robot) -> list[tuple[FigureEntry, Callable[[], Figure]]]:
    hops = stick_hops(plan, robot)
    grf = ground_reaction(plan, robot)
    mom = angular_momentum(plan, robot)
    angles, torques = joint_angles(plan, robot), joint_torques(plan, robot)
    flight_mu = mom.about_cog[~cycle(plan).stance]
    entries = [
        (FigureEntry("fig06_stick.png", 6,
                     f"Stick diagram of {len(hops)} consecutive hops (mm), hop "
                     f"{min(STICK_HIGHLIGHT, len(hops) - 1) + 1} highlighted, with a zoom on "
                     "its obstacle",
                     {"stride_m": hops[0].landing_x - hops[0].takeoff_x,
                      "cycle_s": float(hops[0].t[-1])}),
         lambda: _draw_stick(hops, plan)),
        (FigureEntry("fig09_grf.png", 9, "Ground reaction force over the stance",
                     {"peak_normal_N": float(grf.grf[:, 1].max()),
                      "least_normal_N": float(grf.grf[:, 1].min()),
                      "stance_s": float(grf.t[-1])}),
         lambda: _draw_grf(grf)),
        (FigureEntry("fig10_angular_momentum.png", 10,
                     "Angular momentum about the COG (cycle) and the foot (stance)",
                     {"flight_about_cog": float(flight_mu.mean()),
                      "flight_spread": float(np.ptp(flight_mu))}),
         lambda: _draw_momentum(mom)),
        (FigureEntry("fig11_joint_angles.png", 11, "Servo angles against the joint ranges",
                     {"least_range_margin_rad": angles.margin}),
         lambda: _draw_joints(angles, "Fig 11: joint (servo) angles and their ranges",
                              "rad", "joint range")),
        (FigureEntry("fig12_torques.png", 12, "Joint torques against the servo stall torque",
                     {"peak_abs_Nm": np.abs(torques.values).max(axis=0),
                      "stall_Nm": robot.servo.stall_torque}),
         lambda: _draw_joints(torques, "Fig 12: joint torques Gamma_s (eq 3) and the "
                              "servo stall torque", "N m", "stall torque")),
    ]
    if has_flight_parameters(plan):
        entries += _flight_entries(plan, robot)
    return sorted(entries, key=lambda e: e[0].paper_figure)


def _flight_entries(plan: PlanFile, robot: Robot,
                    ) -> list[tuple[FigureEntry, Callable[[], Figure]]]:
    """Figs 3, 4, 7 and 13: re-planned from the paper's flight parameters."""
    orders = polynomial_orders(plan, robot)
    t_mid = np.linspace(0.0, orders.duration, 301)

    def change(which: str) -> np.ndarray:
        """Largest |after - before| per joint over the flight, rad."""
        before, after = orders.curves(which)
        return np.abs(after(t_mid) - before(t_mid)).max(axis=0)

    im = inertia_matching_curve(plan, robot)
    lift = foot_lift(plan, robot)
    return [
        (FigureEntry("fig03_quintic.png", 3,
                     f"Knee and hip quintics (eq 21) with k2 = {orders.k_before[1]:.2f} and "
                     f"{orders.k_after[1]:.2f} (eq 16)",
                     {"max_change_rad_knee_hip": change("quintic")}),
         lambda: _draw_orders(orders, "quintic")),
        (FigureEntry("fig04_sextic.png", 4,
                     "The same change with sextics (eq 22), the t^3 (T - t)^3 term refitted",
                     {"max_change_rad_knee_hip": change("sextic")}),
         lambda: _draw_orders(orders, "sextic")),
        (FigureEntry("fig07_inertia_matching.png", 7,
                     "Inertia matching over theta1 at the take-off jumping angle",
                     {"peak_theta1_rad": im.peak_theta1,
                      "peak_N": float(np.nanmax(im.inertia_matching)),
                      "takeoff_theta1_rad": float(im.takeoff_theta[0]),
                      "takeoff_N": im.takeoff_matching}),
         lambda: _draw_matching(im)),
        (FigureEntry("fig13_foot_height.png", 13,
                     "Foot height in flight with and without the foot-lift correction",
                     {"foot_apex_with_m": float(lift.foot_with[:, 1].max()),
                      "foot_apex_without_m": float(lift.foot_without[:, 1].max()),
                      "over_obstacle_with_m": lift.lowest_over_obstacle(lift.foot_with),
                      "over_obstacle_without_m": lift.lowest_over_obstacle(lift.foot_without)}),
         lambda: _draw_foot(lift)),
    ]


def write_report(plan: PlanFile, out_dir: str | Path) -> list[FigureEntry]:
    """Write every figure as PNG plus ``report.json`` and ``index.md`` into ``out_dir``."""
    robot = plan.robot
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    entries = []
    for entry, draw in _entries(plan, robot):
        draw().savefig(out / entry.file, dpi=DPI, format="png")
        entries.append(replace(entry, numbers={k: _number(v) for k, v in entry.numbers.items()}))
    (out / "report.json").write_text(json.dumps(
        {"format": "hopbot-report", "method": plan.method,
         "figures": [vars(e) for e in entries]}, indent=1))
    (out / "index.md").write_text(index_markdown(plan.method, entries))
    return entries


def index_markdown(method: str, entries: list[FigureEntry]) -> str:
    """``index.md``: each figure opens with its one-line caption, then the image and numbers."""
    lines = [f"# hopbot report ({method} plan)", "",
             "Figure numbers are the paper's; each figure opens with its caption.", ""]
    for e in entries:
        lines += [f"**Fig {e.paper_figure}.** {e.caption}.", "",
                  f"![Fig {e.paper_figure}: {e.caption}]({e.file})", "",
                  "Key numbers: " + "; ".join(f"{k} = {v}" for k, v in e.numbers.items()), ""]
    return "\n".join(lines)
