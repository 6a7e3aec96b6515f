"""A hop-to-rest solution as a plan: its targets as the firmware's phases, the
motion it predicts, and the checks of that motion.

The firmware plays a plan as launch -> flight (ends at the foot switch) ->
stance -> flight -> ... (docs/plan-format.md). A hop-to-rest cycle maps onto
it without a new phase kind:

- launch: the push-off frames from the stand (the first hop);
- flight: the flight frames, ended by the touchdown;
- stance: the landing frames, the rest (the stand held for ``rest`` s),
  then the push-off frames again (every later hop).

Each phase is the per-frame targets as polynomial pieces evaluated at the
frames' starts (the firmware evaluates its tables there only): each piece
of degree <= 6 as long as every frame stays within a tolerance of its
target (at least :data:`PIECE_FRAMES` frames, through which a sextic is
exact), and one constant piece for the rest. Piece boundaries sit half a
frame before a frame start, so no rounding of a boundary can hand a frame
to the neighbouring piece.

The prediction is the optimizer's own model (``hoprest_model.Model``) integrated
from each shooting node over its frame in steps of at most ``dt``: what the
plan says the robot will do, sampled densely enough to check the limits
between the nodes (the NLP holds them only at its RK4 substeps).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import casadi as ca
import numpy as np

from hopbot.model import JOINTS, Robot, joints
from hopbot.model import kinematics as kin
from hopbot.model.servo import Servo
from hopbot.model.spread import Spread, corners
from hopbot.planner import checks as chk
from hopbot.planner import hoprest as hr
from hopbot.planner import hoprest_model as hm
from hopbot.planner import hoprest_seed as seeds
from hopbot.planner import hoprest_stages as hs
from hopbot.planner import tilt
from hopbot.planner.hoprest_study import Case, case_servo

PIECE_FRAMES = 7            # a sextic through 7 frame values is exact
# s of the stand between landing and push-off: after the landing the robot sways
# on its servos (~0.2 s period, decaying); after 1 s it still moves at ~1 cm/s,
# after 2 s it is at rest (docs/hop-to-rest.md, replay of 2 x S777 at 330 Hz).
REST = 2.0
# s the flight phase goes on holding its last target after the planned
# touchdown: the firmware leaves the flight at the debounced touchdown, up to a
# frame and the 2 ms debounce after it, and a phase that ran out first would
# hand it the hold posture for those frames (measured at 330 Hz: 1-2 frames).
FLIGHT_HOLD = 0.02


@dataclass(frozen=True)
class Prediction:
    """One cycle as the plan predicts it: the landing from the impact, the rest,
    the push-off, then the flight to the touchdown (read-only arrays; SI units).

    ``torque`` is Gamma_s of eq 3 (minus the servo torques), ``drive`` the
    drive fraction |kp e| / stall of each servo (its use of the DC line),
    ``cop`` the centre of pressure from the ankle (NaN in flight).
    """

    t: np.ndarray
    phase: np.ndarray            # "stance" | "flight"
    theta: np.ndarray
    theta_dot: np.ndarray
    theta_ddot: np.ndarray
    servo: np.ndarray            # servo angles (the horns)
    foot: np.ndarray             # ankle point F from the take-off foot
    foot_angle: np.ndarray
    cog: np.ndarray
    torque: np.ndarray
    grf: np.ndarray
    drive: np.ndarray
    cop: np.ndarray
    liftoff_frame_t: float       # s from the impact to the frame in which the foot lifts
    unloading_t: float           # s from the impact to the frames that unload the foot
    landing_t: float             # s from the impact to the end of the landing (the rest)


@dataclass(frozen=True)
class HopRestPlan:
    """Everything a hop-to-rest plan file holds (written by ``planfile``)."""

    robot: Robot
    servo: Servo
    obstacle: hr.Obstacle
    near_edge_x: float
    margins: hr.Margins
    solution: hr.Solution
    rest: float                  # s the stand is held between landing and push-off
    launch: np.ndarray           # (frames, 3) servo targets per frame, rad
    flight: np.ndarray
    stance: np.ndarray
    stand: np.ndarray            # the rest targets (the firmware's stand and hold)
    stand_theta: np.ndarray
    prediction: Prediction
    checks: tuple[chk.Check, ...]
    pieces: dict[str, list[tuple[float, np.ndarray]]]   # launch, flight, stance

    @property
    def ok(self) -> bool:
        return all(c.ok for c in self.checks)


def frame_pieces(targets: np.ndarray, frame: float, tol: np.ndarray | float = 0.0,
                 ) -> list[tuple[float, np.ndarray]]:
    """(duration, coefficients (3, 7) ascending in local time) pieces whose value at
    each frame start is within ``tol`` (rad, per joint) of that frame's target.

    Each piece is as long as a least-squares polynomial of degree <= 6 keeps
    every frame of it within ``tol`` (with ``tol`` 0, seven frames: the
    interpolating sextic); a run of equal targets is one constant piece. The
    durations add up to ``len(targets) * frame``.
    """
    targets = np.asarray(targets, float)
    tol = np.broadcast_to(np.asarray(tol, float), (3,))
    n = len(targets)

    def fit(a: int, b: int) -> np.ndarray | None:
        """Coefficients (3, 7) in frames from a over a..b-1, or None if beyond tol."""
        k = np.arange(b - a, dtype=float)
        deg = min(PIECE_FRAMES - 1, b - a - 1)
        if np.all(targets[a:b] == targets[a]):
            c = np.zeros((3, PIECE_FRAMES))
            c[:, 0] = targets[a]
            return c
        # fitted on a scaled abscissa for conditioning, then mapped back to frames
        scale = max(1.0, float(b - a - 1))
        V = np.vander(k / scale, deg + 1, increasing=True)
        sol, *_ = np.linalg.lstsq(V, targets[a:b], rcond=None)
        err = np.abs(V @ sol - targets[a:b]).max(axis=0)
        if b - a > PIECE_FRAMES and np.any(err > tol):
            return None
        c = np.zeros((3, PIECE_FRAMES))
        c[:, :deg + 1] = (sol / scale ** np.arange(deg + 1)[:, None]).T
        return c

    pieces = []
    a = 0
    while a < n:
        b = min(n, a + PIECE_FRAMES)
        best = fit(a, b)
        while b < n and b - a < 255:
            c = fit(a, b + 1)
            if c is None:
                break
            b, best = b + 1, c
        assert best is not None
        start = 0.0 if a == 0 else (a - 0.5) * frame
        stop = n * frame if b == n else (b - 0.5) * frame
        # frames -> seconds of the piece's local time (its origin half a frame early)
        off = a * frame - start
        per_frame = best / frame ** np.arange(PIECE_FRAMES)
        # shift the origin from frame a to the piece start: p(t) = q(t - off)
        coeffs = np.zeros_like(per_frame)
        for j in range(PIECE_FRAMES):
            for i in range(j + 1):
                coeffs[:, i] += per_frame[:, j] * math.comb(j, i) * (-off) ** (j - i)
        pieces.append((stop - start, coeffs))
        a = b
    return pieces


def predict(m: hm.Model, sol: hr.Solution, rest: float, dt: float = 5e-4,
            margins: hr.Margins = hr.Margins()) -> Prediction:
    """The cycle the solution predicts through the model ``m`` (see the module doc),
    sampled every <= ``dt``."""
    robot, servo = m.robot, m.servo
    T, lay = servo.frame, sol.layout
    nP, nF, nL = lay.n_push, lay.n_flight, lay.n_land
    U = sol.targets
    rows: list[tuple] = []
    t = 0.0
    # Each interval is sampled to its end under its own target, and the next
    # starts at the same state under a new one: the frame's two extremes of
    # the drive's sawtooth. The end sample is put EDGE s early so that time
    # increases strictly.
    EDGE = 1e-7

    def when(i: int, n: int, h: float) -> float:
        return t + (h - EDGE if i == n else i * h / n)

    def stance(x0, u, h):
        nonlocal t
        n = max(1, math.ceil(h / dt - 1e-9))
        x = ca.DM(x0)
        for i in range(n + 1):
            grf, tau, volt, _, cop, thdd = (np.array(a).ravel() for a in m.f_stance_out(x, u))
            xv = np.array(x).ravel()
            rows.append((when(i, n, h), "stance", xv[:3], xv[3:], thdd,
                         joints.SERVO_FROM_THETA @ xv[:3], np.zeros(2), 0.0,
                         -tau, grf, np.abs(volt), cop[0]))
            if i < n:
                x = m.rk4(m.f_stance, x, ca.DM(u), h / n)
        t += h
        return np.array(x).ravel()

    def flight(x0, u, h):
        nonlocal t
        n = max(1, math.ceil(h / dt - 1e-9))
        x = ca.DM(x0)
        for i in range(n + 1):
            tau, volt, _ = (np.array(a).ravel() for a in m.f_flight_out(x, u))
            xv = np.array(x).ravel()
            acc = np.array(m.f_flight(x, ca.DM(u))).ravel()
            s = np.array([xv[5], xv[1] - xv[0], xv[2] - xv[1]])
            rows.append((when(i, n, h), "flight", xv[:3], xv[6:9], acc[6:9], s,
                         xv[3:5], xv[0] - xv[5], -tau, np.zeros(2), np.abs(volt), np.nan))
            if i < n:
                x = m.rk4(m.f_flight, x, ca.DM(u), h / n)
        t += h
        return np.array(x).ravel()

    # landing: from the impact (the touchdown frame's rest), then the landing frames
    j0 = nP + nF - 1
    for i in range(nL + 1):
        h = T - sol.h_td if i == 0 else T
        stance(sol.x_land[i], U[j0 + i], h)
    landing_t = t
    n_rest = round(rest / T)
    for _ in range(n_rest):
        stance(sol.x_land[nL + 1], sol.u_rest, T)
    n_robust = nP - hr.unloading_frames(margins, T)
    for k in range(nP):
        h = T if k < nP - 1 else sol.h_lo
        liftoff_frame_t = t
        if k == n_robust:
            unloading_t = t
        stance(sol.x_push[k], U[k], h)
    hs = [T - sol.h_lo] + [T] * (nF - 1) + [sol.h_td]
    for i, h in enumerate(hs):
        flight(sol.x_flight[i], U[nP - 1 + i], h)
    cols = list(zip(*rows))
    arr = [np.array(c, dtype=str if i == 1 else float) for i, c in enumerate(cols)]
    for a in arr:
        a.flags.writeable = False
    theta, foot, fa = arr[2], arr[6], arr[7]
    cog = foot + kin.cog(robot, theta)
    cog.flags.writeable = False
    return Prediction(t=arr[0], phase=arr[1], theta=theta, theta_dot=arr[3], theta_ddot=arr[4],
                      servo=arr[5], foot=foot, foot_angle=fa, cog=cog,
                      torque=arr[8], grf=arr[9], drive=arr[10], cop=arr[11],
                      liftoff_frame_t=liftoff_frame_t,
                      unloading_t=unloading_t, landing_t=landing_t)


def plan_checks(model: hm.Model, margins: hr.Margins, pred: Prediction,
                obstacle: chk.Obstacle, landing_x: float) -> tuple[chk.Check, ...]:
    """Every limit of the plan on its predicted motion, with the margins."""
    out: list[chk.Check] = []
    robot, servo = model.robot, model.servo
    t = pred.t
    st = pred.phase == "stance"
    for j, name in enumerate(JOINTS):
        for phase, sel in (("stance", st), ("flight", ~st)):
            d = np.where(sel, pred.drive[:, j], -np.inf)
            i = int(np.argmax(d))
            out.append(chk.Check(f"drive_{phase}_{name}", bool(d[i] <= margins.use + 1e-6),
                                 float(d[i]), margins.use, float(t[i])))
    # the normal force falls to 0 in the lift-off frame, by design
    n = np.where(st & (t < pred.liftoff_frame_t), pred.grf[:, 1], np.inf)
    i = int(np.argmin(n))
    weight = robot.total_mass * robot.gravity
    out.append(chk.Check("stance_normal_force", bool(n[i] >= margins.normal * weight - 1e-6),
                         float(n[i]), margins.normal * weight, float(t[i])))
    # Friction and CoP as fractions where the foot is loaded; while it unloads
    # (the last Margins.unloading s, N falls to 0 by design), in force form (N,
    # and N m about the ankle).
    loaded = st & (t < pred.unloading_t)
    lim = margins.friction * robot.friction
    ratio = np.where(loaded, np.abs(pred.grf[:, 0]) / np.maximum(pred.grf[:, 1], 1e-12), 0.0)
    i = int(np.argmax(ratio))
    out.append(chk.Check("stance_friction", bool(ratio[i] <= lim + 1e-6), float(ratio[i]), lim,
                         float(t[i])))
    cop = np.where(loaded, pred.cop, np.nan)
    toe_in, heel_in = robot.toe - margins.cop, robot.heel - margins.cop
    for name, sign, limit in (("cop_toe", 1.0, toe_in), ("cop_heel", -1.0, heel_in)):
        i = int(np.nanargmax(sign * cop))
        value = float(sign * cop[i])
        out.append(chk.Check(name, bool(value <= limit + 1e-6), value, limit, float(t[i])))
    # While the foot unloads the optimizer holds the nominal limits (no margin
    # survives N -> 0), so the pulse's half tick of torque error is all that may
    # remain: the ankle's, as moment (N m), and the ground force's worst
    # response to all three, as force (N).
    # (Where the rounded targets take N below 0 the foot simply lifts a little
    # earlier: the replay judges the lift-off's time.)
    lift = st & (t >= pred.unloading_t) & (pred.grf[:, 1] > 0)
    n, fx, tau = pred.grf[lift, 1], pred.grf[lift, 0], -pred.torque[lift, 0]
    dtau = hr.pulse_torque_error(servo, margins)
    gain = model.f_grf_gain
    dgrf = np.array([np.abs(np.array(gain(np.r_[th, thd]))) @ dtau
                     for th, thd in zip(pred.theta[lift], pred.theta_dot[lift])])
    excess = np.maximum.reduce([np.abs(fx) - lim * n - dgrf[:, 0],
                                tau - toe_in * n - dtau[0], -tau - heel_in * n - dtau[0]])
    i = int(np.argmax(excess))
    out.append(chk.Check("unloading_contact", bool(excess[i] <= 1e-6), float(excess[i]), 0.0,
                         float(t[lift][i])))
    if margins.capture is not None:
        # the landing's COG and capture point over the sole (Margins.capture)
        land = st & (t <= pred.landing_t)
        th, thd = pred.theta[land], pred.theta_dot[land]
        x = kin.cog(robot, th)
        vx = np.einsum("nj,nj->n", kin.cog_jacobian(robot, th)[:, 0, :], thd)
        capture = x[:, 0] + vx * np.sqrt(x[:, 1] / robot.gravity)
        for what, v in (("cog", x[:, 0]), ("capture", capture)):
            for end, sign, limit in (("toe", 1.0, robot.toe), ("heel", -1.0, robot.heel)):
                i = int(np.argmax(sign * v))
                out.append(chk.Check(f"landing_{what}_{end}",
                                     bool(sign * v[i] <= limit - margins.capture + 1e-6),
                                     float(sign * v[i]), limit - margins.capture,
                                     float(t[land][i])))
    lo, hi = robot.range_min + margins.range, robot.range_max - margins.range
    for j, name in enumerate(JOINTS):
        s = pred.servo[:, j]
        i, k = int(np.argmin(s)), int(np.argmax(s))
        out.append(chk.Check(f"range_{name}_min", bool(s[i] >= lo[j] - 1e-6), float(s[i]),
                             float(lo[j]), float(t[i])))
        out.append(chk.Check(f"range_{name}_max", bool(s[k] <= hi[j] + 1e-6), float(s[k]),
                             float(hi[j]), float(t[k])))
    fl = ~st
    out += chk.clearance_checks(robot, t[fl], pred.theta[fl], pred.foot[fl],
                                pred.foot_angle[fl], obstacle, margins.clearance)
    out += chk.footing_checks(robot, obstacle, landing_x, margins.clearance)
    return tuple(out)


def quantize(servo: Servo, angles: np.ndarray, step_us: float) -> np.ndarray:
    """Servo angles moved to the nearest pulse the firmware can send (a whole
    number of ``step_us`` through each joint's calibration)."""
    out = np.array(angles, float)
    for j, c in enumerate(servo.calibration):
        us = c.neutral_us + c.direction * c.us_per_rad * (out[..., j] - c.zero_angle)
        us = np.round(us / step_us) * step_us
        out[..., j] = c.zero_angle + (us - c.neutral_us) / (c.direction * c.us_per_rad)
    return out


def make_plan(robot: Robot, servo: Servo, sol: hr.Solution, obstacle: hr.Obstacle,
              margins: hr.Margins = hr.Margins(), rest: float = REST,
              saturate: float = 0.0, pulse_step_us: float | None = None,
              best_attempt: bool = False) -> HopRestPlan:
    """The plan of a solution: its phases, prediction and checks.

    With ``pulse_step_us`` (the firmware's timer tick) every target is first
    moved to the nearest pulse the firmware can send, and the pieces keep
    within 0.4 of that step of it, so that the table, which rounds the
    pieces to whole ticks, sends exactly those pulses (within 0.5 tick of
    the optimizer's targets). Without it the pieces pass exactly through
    the targets, seven frames a piece. A solution IPOPT did not finish makes a
    plan only as the ``best_attempt`` (its checks say what it breaks).
    """
    if not sol.ok and not best_attempt:
        raise ValueError("the optimizer found no cycle: there is no plan to write")
    lay = sol.layout
    nP, nF = lay.n_push, lay.n_flight
    U = sol.targets
    if pulse_step_us is not None:
        U = quantize(servo, U, pulse_step_us)
        sol = replace(sol, targets=U, u_rest=quantize(servo, sol.u_rest, pulse_step_us))
    n_rest = round(rest / servo.frame)
    launch = U[:nP]
    flight = np.vstack([U[nP:nP + nF],
                        np.tile(U[nP + nF - 1], (math.ceil(FLIGHT_HOLD / servo.frame - 1e-9), 1))])
    stance = np.vstack([U[nP + nF:], np.tile(sol.u_rest, (n_rest, 1)), U[:nP]])
    model = hm.Model(robot, servo, saturate)
    pred = predict(model, sol, rest, margins=margins)
    near = float(sol.values["obstacle_x"])
    box = chk.Obstacle(obstacle.height, obstacle.length, near)
    landing_x = float(sol.values["hop"])
    checks = plan_checks(model, margins, pred, box, landing_x)
    tol = np.zeros(3) if pulse_step_us is None else np.array(
        [0.4 * pulse_step_us / c.us_per_rad for c in servo.calibration])
    pieces = {name: frame_pieces(tg, servo.frame, tol)
              for name, tg in (("launch", launch), ("flight", flight), ("stance", stance))}
    return HopRestPlan(robot=robot, servo=servo, obstacle=obstacle, near_edge_x=near,
                       margins=margins, solution=sol, rest=rest, launch=launch, flight=flight,
                       stance=stance, stand=np.asarray(sol.u_rest, float),
                       stand_theta=np.asarray(sol.theta_rest, float), prediction=pred,
                       checks=checks, pieces=pieces)


@dataclass(frozen=True)
class CycleOptions:
    """How to plan a hop-to-rest cycle (the CLI's `hopbot plan` options).

    The servo is the robot's, changed by ``frame_rate`` (the phases keep their
    durations: more frames), ``servo_scale`` (stall torque, no-load speed and
    gain, the derivative gain with them), ``gain``, ``derivative_gain`` and
    ``rotor_inertia`` when given.
    """

    margins: hr.Margins = hr.Margins()
    frame_rate: float | None = None
    servo_scale: float = 1.0
    gain: float | None = None
    rotor_inertia: float | None = None
    derivative_gain: float | None = None
    rest: float = REST
    saturate: bool = False          # plan through the drive's clip at the line (no margin)
    objective: str = "use"          # hr.OBJECTIVES
    cold: bool = False              # ignore the stored seeds: every stage from scratch
    warm_start: str | None = None   # start from this solution file instead of the seeds
    # plan through these corners of the robot's spread too (scenario NLP); () = nominal only
    robust: tuple[str, ...] = ()


@dataclass(frozen=True)
class Cycle:
    """A planned cycle: the optimizer's stages, the plan of the last (if it has
    one), where the drive peaks, and what keeps the cycle from the margins."""

    robot: Robot                    # with the servo planned for
    servo: Servo
    obstacle: hr.Obstacle           # the highest obstacle with objective "height"
    stages: tuple[hr.Solution, ...]
    plan: HopRestPlan | None
    peak: hm.Peak | None
    binding: str                    # '' when every margin holds
    extra: float = 0.0              # m the margin objective widened the distance margins by

    @property
    def solution(self) -> hr.Solution:
        return self.stages[-1]


def cycle_servo(robot: Robot, options: CycleOptions) -> tuple[Servo, hr.Layout]:
    """The servo and frame layout ``options`` ask for (``hoprest_study.case_servo``)."""
    base = robot.servo
    if options.rotor_inertia is not None:
        base = replace(base, rotor_inertia=options.rotor_inertia)
    if options.derivative_gain is not None:
        base = replace(base, derivative_gain=options.derivative_gain)
    case = Case(label="plan", frame_rate=options.frame_rate, scale=options.servo_scale,
                   kp=options.gain)
    return case_servo(case, base)


def cycle_scenarios(robot: Robot, servo: Servo, names: tuple[str, ...],
                    spread: Spread = Spread()) -> tuple[hr.Scenario, ...]:
    """The scenarios of the named corners of the robot's spread (model/spread.py),
    each the planned robot and servo perturbed, keeping hr.SCENARIO_MARGINS."""
    have = corners(spread)
    unknown = [n for n in names if n not in have]
    if unknown:
        raise ValueError(f"no corner of the spread named {', '.join(unknown)} "
                         f"(there are {', '.join(have)})")
    out = []
    for name in names:
        p = have[name]
        planned = p.robot(robot, servo)
        out.append(hr.Scenario(name, planned, planned.servo, hr.SCENARIO_MARGINS,
                               perturbation=p))
    return tuple(out)


def plan_cycle(robot: Robot, obstacle: hr.Obstacle, options: CycleOptions = CycleOptions(),
               pulse_step_us: float | None = None,
               start: tuple[hr.Solution, str] | None = None) -> Cycle:
    """Plan the hop-to-rest cycle: least servo drive (or the highest obstacle, or
    the most distance margin, within the drive cap), from ``start`` (a solution
    of the same frames and what to call it) or ``options.warm_start`` when
    given, else from a stored seed when one fits, else in stages.

    ``binding`` names the limit that keeps the cycle from the margins and by how
    much (the drive's peak over its cap, or IPOPT's failure and the checks the
    best attempt breaks); the plan is made of the last stage, feasible or not,
    so that it can be inspected.
    """
    servo, layout = cycle_servo(robot, options)
    if start is not None:
        seed, seed_name = start
    elif options.warm_start is not None:
        seed = seeds.read_start(options.warm_start, servo, layout)
        seed_name = f"the warm start {options.warm_start}"
    else:
        seed = None if options.cold else seeds.load_seed(
            servo, layout, scenarios=options.robust, objective=options.objective)
        seed_name = "the stored seed"
    stages = hs.solve_staged(robot, obstacle, servo, options.margins, layout,
                             saturate=options.saturate, objective=options.objective, seed=seed,
                             scenarios=cycle_scenarios(robot, servo, options.robust),
                             seed_name=seed_name)
    sol = stages[-1]
    if options.objective == "height" and sol.ok:
        obstacle = replace(obstacle, height=float(sol.values["height"]))
    planned = replace(robot, servo=servo)

    def plan_with(extra: float) -> HopRestPlan:
        return make_plan(planned, servo, sol, obstacle, options.margins.widened(extra),
                         rest=options.rest, saturate=1.0 if options.saturate else 0.0,
                         pulse_step_us=pulse_step_us, best_attempt=True)
    extra = hs.kept_extra(sol) if options.objective == "margin" and sol.ok else 0.0
    plan = plan_with(extra)
    short = distance_shortfall(plan.checks)
    if extra > 0 and short > 0:
        # The optimizer keeps the extra at its nodes; between them (the 20 ms hold's
        # CoP sawtooth, the pulses' rounding) the predicted motion may come closer.
        # The plan keeps, and is checked against, what holds densely.
        extra = hs.floor_extra(extra - short)
        plan = plan_with(extra)
    peak = hm.peak_of(robot, servo, sol)
    failed = [c for c in plan.checks if not c.ok]
    cap = options.margins.use
    if not sol.ok:
        binding = (f"IPOPT found no cycle ({sol.status}); its last point breaks "
                   + (", ".join(c.describe() for c in failed[:3]) if failed else "no check"))
    elif not options.saturate and sol.peak_use > cap + 1e-6:
        binding = (f"servo drive: {sol.peak_use:.2f} of the DC line needed at the "
                   f"{peak.joint} in the {peak.phase} (t = {peak.time:.3f} s), "
                   f"{cap:g} allowed ({sol.peak_use - cap:+.2f})")
    elif failed:
        binding = "the predicted motion breaks " + ", ".join(c.describe() for c in failed[:3])
    else:
        binding = ""
    return Cycle(robot=planned, servo=servo, obstacle=obstacle, stages=tuple(stages),
                 plan=plan, peak=peak, binding=binding, extra=extra)


# The checks of a distance margin (Margins.widened): each limit moves 1:1 with it.
DISTANCE_CHECKS = ("cop_", "clearance_", "landing_cog_", "landing_capture_",
                   "takeoff_before", "landing_beyond")


def flight_tilt(plan: HopRestPlan) -> tuple[float, np.ndarray]:
    """The plan's touchdown tilt spread (rad, 1 sd) and its terms (tilt.TERMS), over
    its predicted flight."""
    p = plan.prediction
    fl = p.phase == "flight"
    return tilt.tilt_spread(plan.robot, p.t[fl], p.theta[fl], p.theta_dot[fl])


def distance_shortfall(checks) -> float:
    """How far (m) the worst failed distance-margin check is on the wrong side of
    its limit (0 when they all pass)."""
    return max([abs(c.value - c.limit) for c in checks
                if not c.ok and c.name.startswith(DISTANCE_CHECKS)], default=0.0)
