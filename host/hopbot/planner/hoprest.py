"""Servo-true trajectory optimization of the hop-to-rest cycle (CasADi + IPOPT).

The decision variables are what the firmware sends: one target per servo per
50 Hz frame, held for the frame. The robot's motion follows from those
targets through the servo model (position gain with deadband, back-EMF
damping, reflected rotor inertia on the joint diagonal, gear friction) and
the multibody dynamics of the paper (eq 3 in stance, the flight equations
with the massless foot, the impact map of eqs 30-32 extended by the sole's
moment impulse for a flat-foot landing): planner/hoprest_model.py. Direct
multiple shooting, one shooting interval per frame, RK4 substeps inside;
IPOPT with exact derivatives (CasADi's automatic differentiation), solved in
the warm-started stages of planner/hoprest_stages.py.

The cycle, in servo time (the grid on which the servo sees new targets):

    rest (u_rest, theta_rest, at rest)
    -> push-off: frames 0 .. n_push-1, foot flat and pinned; lift-off inside
       the last push-off frame, where the normal force reaches zero
    -> flight: the rest of that frame, then n_flight frames of flight
       targets; touchdown (foot flat, Y_F = 0) inside the last of them
    -> impact (flat foot: foot point and foot rotation stop)
    -> landing: the rest of the touchdown frame, then n_land frames that
       absorb and settle to the same rest state shifted by the hop length.

The firmware plays it as launch (push-off) -> flight (ends on touchdown)
-> stance (landing, rest, push-off) -> flight ...
"""

from __future__ import annotations

import math
import signal
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass, field, replace

import casadi as ca
import numpy as np

from ..model import JOINTS, Robot
from ..model.servo import Servo  # the robot's, from its TOML (drive train: model/servo.py)
from ..model.spread import Perturbation
from . import tilt as tilt_spread
from .hoprest_model import FRICTION_SPEED, S_MAP, Model, rollout


@dataclass(frozen=True)
class Margins:
    """Limits the plan keeps, with the margin a real robot needs."""

    use: float = 0.85                  # servo voltage fraction (the DC line)
    cop: float = 0.008                 # m inside each end of the sole
    friction: float = 0.8              # fraction of mu
    normal: float = 0.10               # min normal force / weight in stance
    clearance: float = 0.005           # m, whole robot to the obstacle
    stand_cog: float = 0.010           # m, COG inside the sole at rest
    range: float = 0.02                # rad inside the joint ranges
    pulse_us: float = 0.5              # the pulse resolution the contact limits must survive
    unloading: float = 0.02            # s before lift-off where they need not (the foot unloads)
    capture: float | None = None       # m: landing COG and capture point inside the sole

    def widened(self, extra: float) -> "Margins":
        """These margins with ``extra`` m more on each distance: the CoP inside the
        sole (stance and impact), the whole-robot clearance, the rest COG inside
        the sole, and the landing's capture margin when it is set."""
        return replace(self, cop=self.cop + extra, clearance=self.clearance + extra,
                       stand_cog=self.stand_cog + extra,
                       capture=None if self.capture is None else self.capture + extra)


@dataclass(frozen=True)
class Layout:
    """Frame counts of the phases."""

    n_push: int = 16
    n_flight: int = 8
    n_land: int = 50
    sub_stance: int = 2
    sub_flight: int = 4


# least peak servo drive | highest obstacle within the cap | most distance margin
# within the cap (Margins.widened) | least touchdown tilt spread within the cap
# (planner/tilt.py)
OBJECTIVES = ("use", "height", "margin", "tilt")
MAX_EXTRA = 0.05        # m: a bound on the margin objective's extra distance
# Without a band on the body angle the optimizer folds the body flat (notes).
BODY_BAND = (0.9, 2.2)
# The tilt objective's weight per rad^2 of tilt spread: the least-drive plans'
# 0.03 rad weigh 0.09, the targets' smoothing term some 0.001 (the damped plan):
# the tilt decides, the smoothing only settles what it leaves free.
TILT_WEIGHT = 100.0
LAYOUT_RATE = 50.0      # Hz: the frame rate Layout()'s frame counts are written for


def pulse_torque_error(servo: Servo, margins: Margins) -> np.ndarray:
    """The torque error of half a pulse step per servo (N m): kp times that angle."""
    return np.array([servo.kp * 0.5 * margins.pulse_us / c.us_per_rad
                     for c in servo.calibration])


def unloading_frames(margins: Margins, frame: float) -> int:
    """The push-off's last frames, Margins.unloading long (at least the lift-off frame)."""
    return max(1, math.ceil(margins.unloading / frame - 1e-9))


@contextmanager
def _interrupts():
    """Notes a Ctrl-C during the block (a callable tells whether one came). CasADi
    turns the KeyboardInterrupt inside IPOPT into a failed solve
    ("NonIpopt_Exception_Thrown"); the flag tells the user's stop from a failure,
    so that the stages do not go on from it."""
    seen = []
    if threading.current_thread() is not threading.main_thread():
        yield lambda: False
        return

    def note(signum, frame):
        seen.append(signum)
        raise KeyboardInterrupt
    old = signal.signal(signal.SIGINT, note)
    try:
        yield lambda: bool(seen)
    finally:
        signal.signal(signal.SIGINT, old)


def smax(vals, k):
    """A smooth max that never exceeds the true max (log-sum-exp minus log n / k)."""
    v = ca.vertcat(*vals)
    m = ca.mmax(v)
    return m + ca.log(ca.sum1(ca.exp(k * (v - m)))) / k - math.log(len(vals)) / k


@dataclass(frozen=True)
class GuessShape:
    """The first guess's postures: rest COG height and body angle, the push's
    COG travel, the take-off and landing body angles, the landing COG behind
    the foot (m, rad). The stages that follow do not depend on it much."""

    rest_height: float = 0.42
    rest_body: float = 1.3
    push_dx: float = 0.03
    push_dy: float = 0.08
    takeoff_body: float = 1.3
    land_dx: float = 0.03
    land_body: float = 1.0


@dataclass(frozen=True)
class Obstacle:
    height: float = 0.01
    length: float = 0.01


@dataclass(frozen=True)
class Scenario:
    """A perturbed robot the same targets must carry over the obstacle too (the
    scenario NLP): the robot's masses and inertias, its servo's gain, speed,
    deadband, rotor inertia and friction as drawn, and the margins it keeps."""

    name: str
    robot: Robot
    servo: Servo
    margins: Margins
    # its lift-off and touchdown this many frames after the nominal ones (rollout)
    shift: tuple[int, int] = (0, 0)
    # the spread's perturbation it is made of, if any (the scenario stage's homotopy
    # brings it in by SCENARIO_PATH's fractions)
    perturbation: Perturbation | None = None

    def toward(self, fraction: float, robot: Robot, servo: Servo) -> "Scenario":
        """The scenario ``fraction`` of the way from the nominal ``robot`` and ``servo``
        (the same scenario if it has no perturbation, or at 1)."""
        if self.perturbation is None or fraction >= 1.0:
            return self
        part = self.perturbation.toward(fraction, servo).robot(robot, servo)
        return replace(self, robot=part, servo=part.servo)


# What a scenario must keep: the hop judgement's limits (clearance 2 mm, the
# heel past the far edge) and the physical ones (the drive on its own line,
# CoP inside the sole, friction within mu, the foot loaded), not the design
# margins of the nominal plan, which the scenarios stand in for.
SCENARIO_MARGINS = Margins(use=0.98, cop=0.003, friction=0.95, normal=0.03, clearance=0.002,
                           stand_cog=0.005, range=0.0, pulse_us=0.0)
# A scenario ends the landing within 0.01 rad of its own rest posture, each
# angle moving at most 0.05 rad/s (the COG then at ~2 cm/s at most).
SCENARIO_SETTLE = (0.01, 0.05)


@dataclass(frozen=True)
class _Body:
    """One robot the targets drive in the NLP: the nominal one or a scenario's."""

    robot: Robot
    servo: Servo
    m: "Model"
    margins: Margins
    tag: str            # appended to its constraints' names ("" for the nominal robot)


@dataclass(frozen=True)
class Solution:
    """Everything the optimizer found (numpy arrays, servo time from the push-off)."""

    ok: bool
    status: str
    targets: np.ndarray            # (frames, 3) servo targets, rad
    u_rest: np.ndarray
    theta_rest: np.ndarray
    h_lo: float
    h_td: float
    layout: Layout
    peak_use: float
    x_push: np.ndarray
    x_flight: np.ndarray
    x_land: np.ndarray
    solve_time: float
    values: dict = field(default_factory=dict)
    lam_g: np.ndarray | None = None   # the constraints' multipliers (a warm start's duals)
    # each scenario's motion (name -> theta_rest, h_lo, h_td, x_push, x_flight, x_land)
    scenarios: dict = field(default_factory=dict)


class HopToRest:
    """The NLP of one hop-to-rest cycle."""

    def __init__(self, robot: Robot, obstacle: Obstacle = Obstacle(), servo: Servo | None = None,
                 margins: Margins = Margins(), layout: Layout = Layout(),
                 use_cap: float | None = None, with_obstacle: bool = True,
                 saturate: float = 0.0, guess: "GuessShape | None" = None,
                 objective: str = "use", scenarios: tuple[Scenario, ...] = ()):
        guess = GuessShape() if guess is None else guess
        servo = Servo.of(robot) if servo is None else servo
        self.robot, self.ob, self.sv, self.mg, self.lay = robot, obstacle, servo, margins, layout
        self.saturate = saturate
        if objective not in OBJECTIVES:
            raise ValueError(f"objective must be one of {', '.join(OBJECTIVES)}, "
                             f"got {objective!r}")
        self.objective = objective
        self.m = Model(robot, servo, saturate)
        self.use_cap = margins.use if use_cap is None else use_cap
        self.with_obstacle = with_obstacle
        self.guess_shape = guess
        self.scenarios = tuple(scenarios)
        self._build()

    # ----------------------------------------------------------------- build
    def _build(self):
        r, lay, mg = self.robot, self.lay, self.mg
        opti = ca.Opti()
        self.opti = opti
        self.names: list[str] = []      # what each row of g is (binding limits)
        nU = lay.n_push + lay.n_flight + lay.n_land
        self.nU = nU
        U = opti.variable(3, nU)
        u_rest = opti.variable(3)
        use = opti.variable()
        uses = opti.variable(3)          # peak use in push-off, flight, landing
        if self.objective == "height":
            height = opti.variable()
            self._con(height >= 0, "obstacle height >= 0")
            opti.set_initial(height, self.ob.height)
        else:
            height = self.ob.height
        if self.objective == "margin":
            extra = opti.variable()
            self._con(opti.bounded(0.0, extra, MAX_EXTRA), "extra margin in its bounds")
            opti.set_initial(extra, 0.0)
        else:
            extra = 0.0
        self.height, self.uses, self.extra = height, uses, extra
        # The motor current stays below stall (braking included); when the
        # drive may saturate, the drive fraction is no longer the use.
        mot_cap = float(self.saturate) if self.saturate else use
        body = _Body(r, self.sv, self.m, mg, "")
        nominal = self._cycle(body, U, u_rest, uses, mot_cap, height, extra=extra)
        self.v = dict(U=U, u_rest=u_rest, use=use, **nominal)
        self.x_td, self.obstacle_x = nominal["x_td"], nominal["x0"]
        # Each scenario: the same targets drive a perturbed robot, which must
        # clear, land and settle too, within the scenario margins.
        self.scenario_vars = [self._cycle(_Body(sc.robot, sc.servo, Model(sc.robot, sc.servo),
                                          sc.margins, f" ({sc.name})"),
                                    U, u_rest, ca.DM([sc.margins.use] * 3),
                                    sc.margins.use, height, x0=nominal["x0"], shift=sc.shift)
                        for sc in self.scenarios]
        self._con(use <= self.use_cap, "drive cap")
        self._con(uses <= use, "phase drive")     # each phase's drive bound is the peak's
        self.n_tilt_rows, self.tilt = 0, None
        if self.objective == "tilt":
            # Last, so that a solution of the same problem without them starts this
            # one with its multipliers (solve). The terms are variables: their sum
            # of squares alone would couple every flight node with every other in
            # the Hessian (measured: iterations some 3 times slower).
            steps = tilt_spread.flight_steps(self.sv.frame, lay.n_flight, nominal["h_lo"],
                                             nominal["h_td"])
            terms = opti.variable(len(tilt_spread.TERMS))
            XF = nominal["XF"]
            self.tilt = (terms, tilt_spread.tilt_terms(r, XF[:3, :], XF[6:9, :],
                                                       nominal["XP"][:, lay.n_push], steps))
            ng = opti.ng
            self._con(terms == self.tilt[1], "flight tilt terms")
            self.n_tilt_rows = opti.ng - ng
        dU = U[:, 1:] - U[:, :-1]
        ddU = U[:, 2:] - 2 * U[:, 1:-1] + U[:, :-2]
        self.reg = ca.sumsqr(dU) * 1e-2 + ca.sumsqr(ddU) * 1e-2
        if self.objective == "height":
            # the highest obstacle of this length the servos clear within use_cap
            opti.minimize(-100.0 * height + self.reg)
        elif self.objective == "margin":
            # the most distance to the contact and obstacle limits within use_cap
            opti.minimize(-100.0 * extra + self.reg)
        elif self.objective == "tilt":
            # the flight the spread of the masses and inertias tips least, within use_cap
            opti.minimize(TILT_WEIGHT * ca.sumsqr(self.tilt[0]) + self.reg)
        else:
            opti.minimize(use + self.reg + 0.1 * ca.sum1(uses))
        assert len(self.names) == opti.ng

    def _con(self, c, name: str) -> None:
        self.opti.subject_to(c)
        self.names += [name] * (self.opti.ng - len(self.names))

    def _cycle(self, b: "_Body", U, u_rest, uses, mot_cap, height, x0=None,
               shift: tuple[int, int] = (0, 0), extra=0.0) -> dict:
        """One robot's cycle under the targets ``U``: its rest, push-off, flight, impact
        and landing, with their limits. ``x0`` (a scenario's): the obstacle's near
        edge, where the nominal cycle put it. ``shift`` (a scenario's): its lift-off
        and its touchdown come that many frames after the nominal ones (negative:
        before). The launch and the flight run on the firmware's clock, so a late
        lift-off pushes with the first flight targets, an early one flies with the
        last push-off targets, and a touchdown past the flight's frames holds its
        last target; the landing starts at the touchdown, on the landing's
        targets, whenever that comes. ``extra`` (the margin objective's variable)
        widens this robot's distance margins (Margins.widened)."""
        r, m, mg, lay, T, opti = b.robot, b.m, b.margins, self.lay, self.sv.frame, self.opti
        tag = b.tag

        def con(c, name: str) -> None:
            self._con(c, name + tag)
        W = r.total_mass * r.gravity
        S = ca.DM(S_MAP)
        nP, nF, nL = lay.n_push, lay.n_flight, lay.n_land
        nU = self.nU
        d, e = shift
        nP, nF = nP + d, nF - d + e          # this robot's push-off and flight frames
        j_land = lay.n_push + lay.n_flight - 1   # landing targets follow this one

        def at(a, z=None):
            """The targets of the frames a..z-1 on the firmware's clock (the flight's
            last target held past its frames)."""
            idx = [min(k, j_land) for k in (range(a, z) if z is not None else [a])]
            return U[:, idx]
        th_rest = opti.variable(3)
        h_lo = opti.variable()
        h_td = opti.variable()
        XP = opti.variable(6, nP + 1)
        XF = opti.variable(12, nF + 2)
        XL = opti.variable(6, nL + 2)
        x_rest = ca.vertcat(th_rest, ca.DM.zeros(3))
        # rest: equilibrium with u_rest, COG over the sole
        con(m.f_stance(x_rest, u_rest)[3:] == 0, "rest equilibrium")
        cog_rest = m.f_cog(th_rest)
        con(opti.bounded(-r.heel + mg.stand_cog + extra, cog_rest[0],
                         r.toe - mg.stand_cog - extra), "rest COG over the sole")
        con(XP[:, 0] == x_rest, "push-off from rest")
        con(opti.bounded(r.range_min + mg.range, S @ th_rest, r.range_max - mg.range),
            "rest in range")
        if not tag:
            con(U[:, nU - 1] == u_rest, "rest target")

        def shoot(interval, X, Uk, h, p):
            """Shooting intervals of one kind at once (their Function mapped over them)."""
            F, lb, ub, names = interval
            n = X.shape[1]
            xe, g = F.map(n)(X, Uk, h, p)
            opti.subject_to(opti.bounded(ca.repmat(lb, 1, n), g, ca.repmat(ub, 1, n)))
            self.names += [name + tag for name in names] * n
            return xe

        # push-off; the frames of the last `unloading` s keep the nominal contact limits
        n_robust = nP - unloading_frames(mg, T)
        if not tag:
            self.n_robust = n_robust
        robust = self._stance_interval(b, lay.sub_stance, robust=True)
        nominal = self._stance_interval(b, lay.sub_stance, robust=False)
        p_push = ca.vertcat(uses[0], mot_cap, mg.normal * W, extra)
        ends = []
        for F, a, z in ((robust, 0, max(0, n_robust)), (nominal, max(0, n_robust), nP - 1)):
            if z > a:
                ends.append(shoot(F, XP[:, a:z], at(a, z), T, p_push))
        # The lift-off frame's limits are checked twice as densely: the normal force
        # falls to 0 in it, and between sparser nodes the friction ratio of a plan
        # held tight at them rose past mu (the margin objective's, at 330 Hz).
        lift = self._stance_interval(b, 2 * lay.sub_stance, robust=False)
        ends.append(shoot(lift, XP[:, nP - 1], at(nP - 1), h_lo,
                          ca.vertcat(uses[0], mot_cap, 0.0, extra)))
        con(XP[:, 1:] == ca.horzcat(*ends), "push-off continuity")
        grf_lo = m.f_stance_out(XP[:, nP], at(nP - 1))[0]
        con(grf_lo[1] == 0, "lift-off at N = 0")
        con(opti.bounded(min(0.002, 0.1 * T), h_lo, T), "lift-off in its frame")
        # flight
        xlo = XP[:, nP]
        x0f = ca.vertcat(xlo[:3], 0, 0, xlo[0], xlo[3:], 0, 0, xlo[3])
        con(XF[:, 0] == x0f, "flight from lift-off")
        ob, cl = self.ob, mg.clearance + extra
        x_td = XF[:, nF + 1]
        hop = x_td[3]
        if x0 is None:
            gap = (hop - r.heel - r.toe - ob.length) / 2
            x0 = r.toe + gap
        else:
            gap = x0 - r.toe
        p_fl = ca.vertcat(uses[1], mot_cap, x0, height, extra)
        first = self._flight_interval(b, max(1, lay.sub_flight // 2))
        whole = self._flight_interval(b, lay.sub_flight)
        ends = [shoot(first, XF[:, 0], at(nP - 1), T - h_lo, p_fl)]
        if nF > 1:
            ends.append(shoot(whole, XF[:, 1:nF], at(nP, nP + nF - 1), T, p_fl))
        ends.append(shoot(whole, XF[:, nF], at(nP + nF - 1), h_td, p_fl))
        con(XF[:, 1:] == ca.horzcat(*ends), "flight continuity")
        # A scenario touches down anywhere in the frame the nominal cycle does.
        window = ((min(0.003, 0.15 * T), min(0.014, 0.7 * T)) if not tag
                  else (0.02 * T, T))
        con(opti.bounded(window[0], h_td, window[1]), "touchdown in its frame")
        con(x_td[4] == 0, "touchdown on the floor")
        con(x_td[0] - x_td[5] == 0, "touchdown foot flat")
        con(x_td[10] <= -0.05, "touchdown descending")         # descending
        thd_plus, lam = m.f_impact(x_td)
        mu = r.friction * mg.friction
        con(lam[1] >= 0, "impact pushes")
        con(opti.bounded(-mu * lam[1], lam[0], mu * lam[1]), "impact friction")
        con(lam[2] <= (r.toe - mg.cop - extra) * lam[1], "impact CoP toe")
        con(lam[2] >= -(r.heel - mg.cop - extra) * lam[1], "impact CoP heel")
        con(hop - r.heel >= x0 + ob.length + cl, "landing heel past the far edge")
        con(gap >= cl, "take-off toe before the near edge")
        con(XL[:, 0] == ca.vertcat(x_td[:3], thd_plus), "impact map")
        # landing
        j = j_land
        p_land = ca.vertcat(uses[2], mot_cap, mg.normal * W, extra)
        first = self._stance_interval(b, max(1, lay.sub_stance // 2), robust=True)
        ends = [shoot(first, XL[:, 0], at(nP + nF - 1), T - h_td, p_land),
                shoot(robust, XL[:, 1:nL + 1], U[:, j + 1:j + nL + 1], T, p_land)]
        con(XL[:, 1:] == ca.horzcat(*ends), "landing continuity")
        if mg.capture is not None:
            # With the landing's COG and capture point over the sole, the robot
            # comes to rest on it with its CoP there, and so does a touchdown a
            # little slower, faster or further off (the robot's spread). Held at
            # every node under its frame's target; between nodes a figure moving
            # at rate w may pass its node value by w T / 2: that sweep is added.
            Un = ca.horzcat(at(nP + nF - 1), U[:, j + 1:j + nL + 1], U[:, j + nL])
            cp, cp_rate, cg, cg_rate = m.f_capture.map(nL + 2)(XL, Un)
            for v, w, name in ((cp, cp_rate, "landing capture point in the sole"),
                               (cg, cg_rate, "landing COG over the sole")):
                sweep = 0.5 * T * ca.sqrt(w ** 2 + 1e-8)
                con(-r.heel + mg.capture + extra <= v - sweep, name)
                con(v + sweep <= r.toe - mg.capture - extra, name)
        end = XL[:, nL + 1]
        if not tag:
            con(end == x_rest, "settle to rest")
        else:
            # a perturbed robot cannot be asked to stop dead on the frame; it
            # ends the landing near its own rest, slowly enough to be at rest
            # within the rest's first second (docs/hop-to-rest.md)
            con(opti.bounded(-SCENARIO_SETTLE[0], end[:3] - th_rest, SCENARIO_SETTLE[0]),
                "settle near rest")
            con(opti.bounded(-SCENARIO_SETTLE[1], end[3:], SCENARIO_SETTLE[1]),
                "settle near rest")
        return dict(th_rest=th_rest, h_lo=h_lo, h_td=h_td, XP=XP, XF=XF, XL=XL, x_td=x_td,
                    x0=x0)

    def _interval(self, name: str, f, nx: int, n: int, path, n_par: int
                  ) -> tuple[ca.Function, ca.DM, ca.DM, list[str]]:
        """One shooting interval: ``n`` RK4 substeps of ``f`` under a held target, and
        the path limits at every substep's start and at the interval's end. The
        drive sawtooths within a frame (largest at the frame's start, smallest at
        its end), so the normal force and the CoP are at their extremes at the
        ends of the frame, not inside it.

        Returns (F, lbg, ubg, names): F maps (x, u, h, p) to (x at the interval's end,
        g); names says what each row of g is.
        """
        x0, u, h, p = ca.SX.sym("x", nx), ca.SX.sym("u", 3), ca.SX.sym("h"), ca.SX.sym("p", n_par)
        rows: list[tuple[ca.SX, float, float, str]] = []
        x, dt = x0, h / n
        for _ in range(n):
            path(x, u, dt, p, rows)
            x = Model.rk4(f, x, u, dt)
        path(x, u, dt, p, rows)
        F = ca.Function(name, [x0, u, h, p], [x, ca.vertcat(*[row[0] for row in rows])])
        return (F, ca.DM([row[1] for row in rows]), ca.DM([row[2] for row in rows]),
                [row[3] for row in rows])

    def _common_path(self, b: "_Body", s, body, knee, volt, mot, pu, mot_cap, rows):
        """Limits of every phase: drive, motor current, servo ranges, the body's band."""
        r, mg, inf = b.robot, b.margins, ca.inf
        # A target can only be sent to the nearest pulse, up to half the pulse
        # resolution off: the drive cap holds for the rounded targets the table
        # sends, not only for the exact ones.
        dtau = pulse_torque_error(b.servo, mg)
        cap = dtau / b.servo.stall_torque
        # The servo follows the rounded target, up to half a pulse off the exact one:
        # the ranges keep that much more room.
        off = dtau / b.servo.kp
        for j in range(3):
            name = JOINTS[j]
            rows += [(volt[j] + cap[j] - pu, -inf, 0.0, f"drive {name}"),
                     (volt[j] - cap[j] + pu, 0.0, inf, f"drive {name}"),
                     (mot[j] - mot_cap, -inf, 0.0, f"motor current {name}"),
                     (mot[j] + mot_cap, 0.0, inf, f"motor current {name}"),
                     (s[j], r.range_min[j] + mg.range + off[j],
                      r.range_max[j] - mg.range - off[j], f"range {name}")]
        rows += [(body, BODY_BAND[0], BODY_BAND[1], "body angle band"),
                 (knee, -inf, math.pi - 0.05, "knee straight")]

    def _stance_interval(self, b: "_Body", n: int, robust: bool
                         ) -> tuple[ca.Function, ca.DM, ca.DM, list[str]]:
        """Foot flat; p = (phase drive bound, motor current cap, least normal force,
        extra CoP margin)."""
        r, m, mg, inf = b.robot, b.m, b.margins, ca.inf
        mu = r.friction * mg.friction
        S = ca.DM(S_MAP)
        # Half a pulse is kp times that angle in torque. Where the foot must stay
        # flat, the contact limits hold for every such torque error (its worst
        # case through the ground force's gain); at light load they are what
        # binds. The last `Margins.unloading` s before lift-off, where N falls to
        # 0, keep the nominal limits.
        dtau = pulse_torque_error(b.servo, mg)

        def path(x, u, dt, p, rows):
            pu, mot_cap, n_min = p[0], p[1], p[2]
            toe_in, heel_in = r.toe - mg.cop - p[3], r.heel - mg.cop - p[3]
            grf, tau, volt, mot, cop, _ = m.f_stance_out(x, u)
            self._common_path(b, S @ x[:3], x[2], x[1], volt, mot, pu, mot_cap, rows)
            rows.append((grf[1] - n_min, 0.0, inf, "normal force"))
            if robust and mg.pulse_us > 0:
                gain = m.f_grf_gain(x)
                soft_abs = lambda v: ca.sqrt(v ** 2 + 1e-8)  # noqa: E731
                dfx = sum(soft_abs(gain[0, j]) * dtau[j] for j in range(3))
                dn = sum(soft_abs(gain[1, j]) * dtau[j] for j in range(3))
                n_low = grf[1] - dn
                rows += [(n_low - n_min, 0.0, inf, "normal force"),
                         (mu * n_low - grf[0] - dfx, 0.0, inf, "friction"),
                         (mu * n_low + grf[0] - dfx, 0.0, inf, "friction"),
                         (toe_in * n_low - tau[0] - dtau[0], 0.0, inf, "CoP toe"),
                         (tau[0] - dtau[0] + heel_in * n_low, 0.0, inf, "CoP heel")]
            else:
                rows += [(mu * grf[1] - grf[0], 0.0, inf, "friction"),
                         (mu * grf[1] + grf[0], 0.0, inf, "friction"),
                         (toe_in * grf[1] - tau[0], 0.0, inf, "CoP toe"),
                         (tau[0] + heel_in * grf[1], 0.0, inf, "CoP heel")]
        return self._interval("stance", m.f_stance, 6, n, path, 4)

    def _flight_interval(self, b: "_Body", n: int) -> tuple[ca.Function, ca.DM, ca.DM, list[str]]:
        """p = (phase drive bound, motor current cap, obstacle's near edge x, its height,
        extra clearance)."""
        r, m, mg, inf = b.robot, b.m, b.margins, ca.inf
        ob, cl = self.ob, mg.clearance

        def path(x, u, dt, p, rows):
            pu, mot_cap, x0, height, extra = p[0], p[1], p[2], p[3], p[4]
            tau, volt, mot = m.f_flight_out(x, u)
            s = ca.vertcat(x[5], x[1] - x[0], x[2] - x[1])
            self._common_path(b, s, x[2], x[1], volt, mot, pu, mot_cap, rows)
            phi = x[0] - x[5]
            xf, yf = x[3], x[4]
            c, sn = ca.cos(phi), ca.sin(phi)
            toe = ca.vertcat(xf + r.toe * c, yf + r.toe * sn)
            heel = ca.vertcat(xf - r.heel * c, yf - r.heel * sn)
            rows += [(toe[1], 0.0, inf, "toe above the floor"),
                     (heel[1], 0.0, inf, "heel above the floor")]
            if self.with_obstacle:
                k = 2000.0
                # Checked every dt, a sole point moving at v may come v dt / 2
                # closer between two checks: the margin grows by that sweep.
                spin = ca.sqrt((x[6] - x[11]) ** 2 + 1e-6) * max(r.toe, r.heel)
                # (smoothed at 0: the foot starts the flight at rest)
                sweep = 0.5 * dt * (ca.sqrt(x[9] ** 2 + x[10] ** 2 + 1e-6) + spin)
                cs = cl + extra + sweep
                top = height + cs
                for pt, name in ((toe, "toe"), (heel, "heel")):
                    rows.append((smax([x0 - cs - pt[0], pt[0] - (x0 + ob.length + cs),
                                       pt[1] - top], k), 0.0, inf, f"clearance {name}"))
                for cx, name in ((x0, "near"), (x0 + ob.length, "far")):
                    ys = yf + (cx - xf) * sn / c
                    rows.append((smax([heel[0] - cx - cs, cx - toe[0] - cs, ys - top], k),
                                 0.0, inf, f"clearance sole over the {name} edge"))
        return self._interval("flight", m.f_flight, 12, n, path, 5)

    # ----------------------------------------------------------------- guess
    def guess(self, init: "Solution | None" = None):
        opti, v = self.opti, self.v
        if init is not None:
            for name in ("XP", "XF", "XL"):
                opti.set_initial(v[name], getattr(init, {"XP": "x_push", "XF": "x_flight",
                                                         "XL": "x_land"}[name]).T)
            opti.set_initial(v["U"], init.targets.T)
            opti.set_initial(v["u_rest"], init.u_rest)
            opti.set_initial(v["th_rest"], init.theta_rest)
            opti.set_initial(v["h_lo"], init.h_lo)
            opti.set_initial(v["h_td"], init.h_td)
            opti.set_initial(v["use"], init.peak_use)
            opti.set_initial(self.uses, init.peak_use)
            by_name = {sc.name: sc for sc in self.scenarios}
            self._set_scenarios(lambda name: init.scenarios.get(name) or rollout(
                by_name[name], init, self.lay, self.sv.frame))
        else:
            g = self.initial_guess()
            self._set(g)
            self._set_scenarios(lambda name: {"theta_rest": g["th_rest"], "h_lo": g["h_lo"],
                                              "h_td": g["h_td"], "x_push": g["XP"],
                                              "x_flight": g["XF"], "x_land": g["XL"]})
        if self.tilt is not None:
            # the tilt terms start as what the start's flight makes them
            opti.set_initial(self.tilt[0], opti.value(self.tilt[1], opti.initial()))

    def _set(self, g: dict) -> None:
        opti, v = self.opti, self.v
        for name in ("XP", "XF", "XL", "U"):
            opti.set_initial(v[name], g[name].T)
        for name in ("u_rest", "th_rest", "h_lo", "h_td", "use"):
            opti.set_initial(v[name], g[name])
        opti.set_initial(self.uses, g["use"])

    def _set_scenarios(self, start) -> None:
        """Each scenario's motion from ``start(name)`` (a scenario's own, stored, or the
        nominal motion: the same targets move a perturbed robot nearly alike)."""
        for sc, v in zip(self.scenarios, self.scenario_vars):
            d = start(sc.name)
            for key, name in (("XP", "x_push"), ("XF", "x_flight"), ("XL", "x_land")):
                self.opti.set_initial(v[key], np.asarray(d[name]).T)
            self.opti.set_initial(v["th_rest"], d["theta_rest"])
            self.opti.set_initial(v["h_lo"], d["h_lo"])
            self.opti.set_initial(v["h_td"], d["h_td"])

    def _posture(self, cog: np.ndarray, body: float, near: np.ndarray) -> np.ndarray:
        """A posture with its COG at ``cog`` (foot at the origin), body angle ``body``."""
        from scipy.optimize import least_squares
        def residual(th: np.ndarray) -> np.ndarray:
            return np.concatenate([(np.array(self.m.f_cog(th)).ravel() - cog) * 10,
                                   [th[2] - body], 0.05 * (th - near)])
        return least_squares(residual, near).x

    def initial_guess(self) -> dict:
        """A dynamically consistent start: paths through inverse dynamics, then simulated.

        Stance paths (constant acceleration from rest, a smooth blend to rest)
        give the servo targets by inverting the servo model at each frame's
        middle; the states are those targets simulated, so every shooting
        defect starts at zero.
        """
        lay, T, m, sv = self.lay, self.sv.frame, self.m, self.sv
        nP, nF, nL = lay.n_push, lay.n_flight, lay.n_land
        gs = self.guess_shape
        th_rest = self._posture(np.array([0.01, gs.rest_height]), gs.rest_body,
                                np.array([1.0, 2.4, 1.2]))
        cog_r = np.array(m.f_cog(th_rest)).ravel()
        th_to = self._posture(cog_r + np.array([gs.push_dx, gs.push_dy]), gs.takeoff_body,
                              np.array([1.2, 2.2, 1.2]))
        Tp = nP * T

        def servo_inverse(th, thd, thdd):
            D, Hq, G, _, _ = (np.array(a) for a in m.f_DHG(th, thd))
            Dt = D + sv.rotor_inertia * S_MAP.T @ S_MAP
            tau = np.linalg.solve(S_MAP.T, Dt @ thdd + Hq.ravel() + G.ravel())
            sd = S_MAP @ thd
            y = (tau + (sv.damping + sv.derivative_gain) * sd
                 + sv.friction * np.tanh(sd / FRICTION_SPEED))
            lead = (sv.deadband * np.tanh(y / (0.2 * sv.kp * sv.deadband))
                    if sv.deadband > 0 else 0.0)
            return S_MAP @ th + y / sv.kp + lead

        sim = Model.simulate

        def path_push(t):
            a = 2 * (th_to - th_rest) / Tp ** 2
            return th_rest + 0.5 * a * t * t, a * t, a
        # rest targets: the static servo inverse
        u_rest = servo_inverse(th_rest, np.zeros(3), np.zeros(3))
        U = np.zeros((self.nU, 3))
        XP = np.zeros((nP + 1, 6))
        XP[0] = np.r_[th_rest, 0, 0, 0]
        for k in range(nP):
            U[k] = servo_inverse(*path_push((k + 0.5) * T))
            XP[k + 1] = sim(m.f_stance, XP[k], U[k], T, lay.sub_stance)
        # flight: targets move the shape from take-off to a landing posture
        xlo = XP[nP]
        cog_to = np.array(m.f_cog(xlo[:3])).ravel()
        th_td = self._posture(np.array([-gs.land_dx, cog_to[1] - 0.01]), gs.land_body,
                              xlo[:3])
        s_to, s_td = S_MAP @ xlo[:3], S_MAP @ th_td
        tuck = np.array([0.0, 0.5, -0.4])
        XF = np.zeros((nF + 2, 12))
        XF[0] = np.r_[xlo[:3], 0, 0, xlo[0], xlo[3:], 0, 0, xlo[3]]
        XF[1] = XF[0]
        for i in range(nF):
            w = (i + 1) / nF
            U[nP + i] = s_to + w * (s_td - s_to) + np.sin(np.pi * w) * tuck
            h = T if i < nF - 1 else min(0.008, 0.5 * T)
            XF[i + 2] = sim(m.f_flight, XF[i + 1], U[nP + i], h, lay.sub_flight)
        xtd = XF[nF + 1]
        thd_plus = np.array(m.f_impact(ca.DM(xtd))[0]).ravel()
        XL = np.zeros((nL + 2, 6))
        XL[0] = np.r_[xtd[:3], thd_plus]
        XL[1] = sim(m.f_stance, XL[0], U[nP + nF - 1], T - min(0.008, 0.5 * T), 2)
        Tl = nL * T
        th0, thd0 = XL[1, :3], XL[1, 3:]

        def path_land(t):
            # cubic Hermite from (th0, thd0) to (th_rest, 0) over Tl
            s = t / Tl
            d = th_rest - th0
            h10 = s ** 3 - 2 * s ** 2 + s
            p = th0 + (3 * s ** 2 - 2 * s ** 3) * d + h10 * Tl * thd0
            pd = (6 * s - 6 * s ** 2) * d / Tl + (3 * s ** 2 - 4 * s + 1) * thd0
            pdd = (6 - 12 * s) * d / Tl ** 2 + (6 * s - 4) * thd0 / Tl
            return p, pd, pdd
        for i in range(nL):
            k = nP + nF + i
            U[k] = servo_inverse(*path_land((i + 0.5) * T)) if i < nL - 1 else u_rest
            XL[i + 2] = sim(m.f_stance, XL[i + 1], U[k], T, lay.sub_stance)
        return dict(XP=XP, XF=XF, XL=XL, U=U, u_rest=u_rest, th_rest=th_rest, h_lo=T,
                    h_td=min(0.008, 0.5 * T), use=1.0)

    # ----------------------------------------------------------------- solve
    # Continuity and the other equalities are always "active"; these are the limits.
    LIMITS = ("drive", "motor current", "range", "body angle band", "knee straight",
              "normal force", "friction", "CoP", "toe above", "heel above", "clearance",
              "impact pushes", "impact friction", "impact CoP", "landing heel",
              "take-off toe", "rest COG", "rest in range", "lift-off in", "touchdown in")

    def active_limits(self, lam_g: np.ndarray, top: int = 6) -> list[tuple[str, float]]:
        """The limits with the largest multipliers at a point (name, largest |lambda|),
        largest first: what holds the optimum where it is. A multiplier is the
        objective's rate of change with its limit, so within one limit it ranks
        where it binds most; across limits of different units it only says which
        are active."""
        best: dict[str, float] = {}
        for name, lam in zip(self.names, np.abs(lam_g)):
            if name.startswith(self.LIMITS) and lam > best.get(name, 0.0):
                best[name] = float(lam)
        ranked = sorted(best.items(), key=lambda kv: -kv[1])
        return [(k, v) for k, v in ranked[:top] if v > 1e-6]

    def solve(self, init: "Solution | None" = None, max_iter: int = 3000,
              verbose: bool = False, ipopt_options: dict | None = None) -> Solution:
        self.guess(init)
        ipopt = {"max_iter": max_iter, "print_level": 5 if verbose else 0, "sb": "yes",
                 "tol": 1e-6, "acceptable_tol": 1e-4, "mu_strategy": "adaptive",
                 "linear_solver": "mumps", "mumps_mem_percent": 4000}
        lam = None if init is None else init.lam_g
        if lam is not None and self.n_tilt_rows and lam.size == self.opti.ng - self.n_tilt_rows:
            lam = np.r_[lam, np.zeros(self.n_tilt_rows)]   # the start had no tilt rows
        if lam is not None and lam.size == self.opti.ng:
            # The same constraints as the start's (a later stage, a neighbouring
            # obstacle): start from its multipliers with a small barrier, so IPOPT
            # does not push the start off its active limits first.
            self.opti.set_initial(self.opti.lam_g, lam)
            ipopt.update(warm_start_init_point="yes", mu_init=1e-4,
                         warm_start_bound_push=1e-6, warm_start_slack_bound_push=1e-6,
                         warm_start_mult_bound_push=1e-6)
        ipopt.update(ipopt_options or {})
        opts = {"expand": False, "print_time": False, "ipopt": ipopt}
        self.opti.solver("ipopt", opts)
        t0 = time.perf_counter()
        with _interrupts() as stopped:
            try:
                sol = self.opti.solve()
                ok, stats = True, self.opti.stats()
                val = sol.value
            except RuntimeError:
                if stopped():
                    raise KeyboardInterrupt from None
                ok, stats = False, self.opti.stats()
                val = self.opti.debug.value
        dt = time.perf_counter() - t0
        v = self.v
        lam_g = np.array(val(self.opti.lam_g)).ravel()
        return Solution(ok=ok, status=stats.get("return_status", "?"),
                        targets=np.array(val(v["U"])).T, u_rest=np.array(val(v["u_rest"])).ravel(),
                        theta_rest=np.array(val(v["th_rest"])).ravel(),
                        h_lo=float(val(v["h_lo"])), h_td=float(val(v["h_td"])), layout=self.lay,
                        peak_use=float(val(v["use"])), x_push=np.array(val(v["XP"])).T,
                        x_flight=np.array(val(v["XF"])).T, x_land=np.array(val(v["XL"])).T,
                        solve_time=dt, lam_g=lam_g,
                        scenarios={sc.name: {
                            "theta_rest": np.array(val(sv["th_rest"])).ravel(),
                            "h_lo": float(val(sv["h_lo"])), "h_td": float(val(sv["h_td"])),
                            "x_push": np.array(val(sv["XP"])).T,
                            "x_flight": np.array(val(sv["XF"])).T,
                            "x_land": np.array(val(sv["XL"])).T,
                            "hop": float(val(sv["x_td"][3])), "shift": sc.shift}
                            for sc, sv in zip(self.scenarios, self.scenario_vars)},
                        values={"active": self.active_limits(lam_g),
                                "variables": int(self.opti.nx),
                                "constraints": int(self.opti.ng),
                                "hop": float(val(self.x_td[3])),
                                "obstacle_x": float(val(self.obstacle_x)),
                                "iterations": stats.get("iter_count"),
                                "phase_use": np.array(val(self.uses)).ravel().tolist(),
                                "height": (float(val(self.height))
                                           if self.objective == "height"
                                           else self.ob.height),
                                "extra": (float(val(self.extra))
                                          if self.objective == "margin" else 0.0),
                                "objective": self.objective})
