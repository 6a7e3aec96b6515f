"""The planner: from robot and obstacle to a complete, checked hop cycle.

Two methods share every model:
- ``paper`` follows the paper literally: the COG rises H_o + margin (eq 15),
  the landing is the nearest one past the obstacle, the take-off posture is
  the eq 13 optimum at the resulting jumping angle, the flight uses the
  quintic plus the foot-lift correction of eqs 25-28, and the stance time
  comes from eq 36 (or, without a root, the time that comes closest to it).
  Violated limits are reported, not repaired.
- ``optimal`` keeps the eq 13 take-off posture and chooses the flight time,
  the touchdown posture (in a band around the requested one), the flight
  and stance shape coefficients and the stance time so that every limit
  holds with the least peak servo use (SLSQP, epigraph form).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from scipy.optimize import brentq, minimize, minimize_scalar, root

from . import checks as chk
from . import kinematics as kin
from .flight import Flight, FlightError, FlightSpec, plan_flight
from .model import Robot
from .posture import Interpretation, Posture, PostureError, optimize_takeoff
from .stance import Stance, plan_stance, post_impact_state, zero_ankle_residual

PAPER_TOUCHDOWN = (1.35, 2.15, 1.40)
STANCE_TIME_RANGE = (0.04, 0.60)


class PlanError(ValueError):
    """No plan within the limits; the message names the binding limit."""


@dataclass(frozen=True)
class PlanOptions:
    method: str = "optimal"
    touchdown: tuple[float, float, float] = PAPER_TOUCHDOWN
    takeoff_band: float = 0.10
    takeoff_shift: float = 0.40
    touchdown_band: float = 0.15
    k: tuple[float, float, float, float] = (0.0, 0.2, 0.0, 0.0)
    margin: float = 0.005
    interpretation: Interpretation = Interpretation()
    obstacle_distance: float | None = None

    def __post_init__(self) -> None:
        if self.method not in ("optimal", "paper"):
            raise ValueError(f"method must be 'optimal' or 'paper', got {self.method!r}")
        if self.margin < 0:
            raise ValueError(f"clearance margin must be >= 0, got {self.margin}")


@dataclass(frozen=True)
class Plan:
    robot: Robot
    obstacle: chk.Obstacle
    options: PlanOptions
    takeoff: Posture
    flight: Flight
    stance: Stance
    launch: Stance
    stand: tuple[float, float, float]
    checks: tuple[chk.Check, ...]
    choices: dict[str, Any] = field(default_factory=dict)

    @property
    def failed(self) -> list[chk.Check]:
        return [c for c in self.checks if not c.ok]


def _landing_min(robot: Robot, length: float, opts: PlanOptions) -> float:
    """The nearest landing past the obstacle (eq 15): toe, obstacle, heel and margins."""
    if opts.obstacle_distance is not None:
        return opts.obstacle_distance + length + opts.margin + robot.heel
    return robot.toe + length + robot.heel + 2 * opts.margin


def stand_posture(robot: Robot, touchdown: np.ndarray) -> np.ndarray:
    """The touchdown shape rotated about the ankle until the COG is over it (rest)."""
    return np.asarray(touchdown) + (np.pi / 2 - kin.jumping_angle(robot, np.asarray(touchdown)))


def _takeoff_state(robot: Robot, flight: Flight):
    th = np.asarray(flight.spec.takeoff)
    return th, flight.theta_dot[0], flight.theta_ddot[0]


def _rest_state(theta: np.ndarray):
    return np.asarray(theta, float), np.zeros(3), np.zeros(3)


def _flight_time(robot: Robot, takeoff: np.ndarray, touchdown: np.ndarray, rise: float) -> float:
    """T_f for a COG apex ``rise`` above take-off (eq 17)."""
    g = robot.gravity
    vy = np.sqrt(2 * g * rise)
    drop = kin.cog(robot, touchdown)[1] - kin.cog(robot, takeoff)[1]
    disc = vy * vy - 2 * g * drop
    if disc < 0:
        raise PlanError(f"the touchdown COG height is {drop:.4f} m above take-off, "
                        f"more than the hop's apex rise {rise:.4f} m")
    return (vy + np.sqrt(disc)) / g


def _takeoff_for_landing(robot: Robot, touchdown: np.ndarray, rise: float, landing: float,
                         opts: PlanOptions) -> tuple[Posture, float]:
    """Fixed point of eq 13 and eq 17: jumping angle <-> COG travel to the landing."""
    td = np.asarray(touchdown)

    def jump_of(beta: float) -> tuple[float, Posture, float]:
        post = optimize_takeoff(robot, beta, opts.takeoff_band, opts.interpretation)
        th = np.array(post.theta)
        t_f = _flight_time(robot, th, td, rise)
        vy = np.sqrt(2 * robot.gravity * rise)
        vx = (landing - kin.cog(robot, th)[0] + kin.cog(robot, td)[0]) / t_f
        return float(np.arctan2(vy, vx)) - beta, post, t_f

    grid, resid = np.arange(0.9, 2.25, 0.05), []
    for beta in grid:
        try:
            resid.append(jump_of(float(beta))[0])
        except (PlanError, PostureError, FlightError):
            resid.append(np.nan)
    resid = np.array(resid)
    cross = np.nonzero((resid[:-1] > 0) & (resid[1:] <= 0))[0]
    if not cross.size:
        raise PlanError(
            f"no take-off posture reaches the landing {landing:.3f} m with a COG rise of "
            f"{rise:.3f} m: the jumping angle (eq 13 with eq 17) has no solution "
            f"inside the joint ranges")
    i = int(cross[0])
    beta = brentq(lambda b: jump_of(b)[0], grid[i], grid[i + 1], xtol=1e-9)
    _, post, t_f = jump_of(beta)
    return post, t_f


def _impact_and_stance(robot: Robot, flight: Flight, duration: float,
                       shape: tuple[float, float, float]) -> Stance:
    start = post_impact_state(robot, np.asarray(flight.spec.touchdown),
                              flight.touchdown_q_dot, flight.torque[-1])
    return plan_stance(robot, start, _takeoff_state(robot, flight), duration, shape)


def _stance_time(robot: Robot, start, end) -> tuple[float, str]:
    """Stance time from eq 36; without a root, the time of least peak servo use."""
    grid = np.linspace(*STANCE_TIME_RANGE, 57)
    res = np.array([zero_ankle_residual(robot, plan_stance(robot, start, end, t)) for t in grid])
    sign = np.nonzero(np.sign(res[:-1]) != np.sign(res[1:]))[0]
    if sign.size:
        i = sign[0]
        root = brentq(lambda t: zero_ankle_residual(robot, plan_stance(robot, start, end, t)),
                      grid[i], grid[i + 1], xtol=1e-9)
        return float(root), "eq 36 root"

    def peak(t: float) -> float:
        st = plan_stance(robot, start, end, t)
        return float(max(np.abs(st.torque).max() / robot.stall_torque,
                         np.abs(st.servo_dot).max() / robot.max_speed))

    best = minimize_scalar(peak, bounds=STANCE_TIME_RANGE, method="bounded",
                           options={"xatol": 1e-4})
    return float(best.x), "eq 36 has no root: least peak servo use"


def _centred_obstacle(robot: Robot, height: float, length: float, landing_x: float,
                      opts: PlanOptions) -> chk.Obstacle:
    """The given obstacle, or (auto) one centred between take-off toe and landing heel."""
    if opts.obstacle_distance is not None:
        return chk.Obstacle(height, length, opts.obstacle_distance)
    mid = 0.5 * (robot.toe + landing_x - robot.heel)
    return chk.Obstacle(height, length, mid - 0.5 * length)


def evaluate_checks(robot: Robot, obstacle: chk.Obstacle, flight: Flight, stance: Stance,
                    launch: Stance, margin: float) -> tuple[chk.Check, ...]:
    """All limits of a plan: stance, launch and flight servo use, contact, clearance."""
    out: list[chk.Check] = []
    t_s = stance.t
    t_f = stance.duration + flight.t
    for name, ph, t in (("", stance, t_s), ("launch_", launch, launch.t)):
        for c in chk.servo_checks(robot, t, ph.servo, ph.servo_dot, ph.torque):
            out.append(replace(c, name=f"{name}stance_{c.name}"))
        out.extend(chk.contact_checks(robot, t[:-1], ph.grf[:-1], ph.torque[:-1, 0],
                                      prefix=f"{name}stance_"))
    for c in chk.servo_checks(robot, t_f, flight.servo, flight.servo_dot, flight.torque):
        out.append(replace(c, name=f"flight_{c.name}"))
    out.extend(chk.clearance_checks(robot, t_f, flight.theta, flight.foot, flight.foot_angle,
                                    obstacle, margin))
    out.extend(chk.footing_checks(robot, obstacle, flight.landing_x, margin))
    out.append(chk.Check("flight_attitude", bool(abs(flight.theta3_error) < 1e-8),
                         abs(flight.theta3_error), 1e-8, float(t_f[-1])))
    return tuple(out)


def plan_hop(robot: Robot, height: float = 0.01, length: float = 0.01,
             options: PlanOptions = PlanOptions()) -> Plan:
    """Plan a steady hop over an obstacle of ``height`` x ``length`` (m)."""
    if not height > 0 or not length > 0:
        raise PlanError(f"obstacle height and length must be positive, got "
                        f"{height} m x {length} m")
    if options.obstacle_distance is not None and (
            options.obstacle_distance < robot.toe + options.margin):
        raise PlanError(f"obstacle distance {options.obstacle_distance} m puts it under the "
                        f"take-off foot: it must be at least toe + margin = "
                        f"{robot.toe + options.margin:.3f} m")
    td = np.asarray(options.touchdown, float)
    rise = height + options.margin
    landing = _landing_min(robot, length, options)
    try:
        takeoff, t_f = _takeoff_for_landing(robot, td, rise, landing, options)
    except (FlightError, np.linalg.LinAlgError) as exc:
        raise PlanError(str(exc)) from exc
    if options.method == "paper":
        return _plan_paper(robot, height, length, options, takeoff, t_f)
    return _plan_optimal(robot, height, length, options, takeoff, t_f, landing)


def _plan_paper(robot, height, length, opts, takeoff, t_f) -> Plan:
    spec = FlightSpec(duration=t_f, takeoff=takeoff.theta, touchdown=opts.touchdown, k=opts.k)
    base = plan_flight(robot, spec, iteration="paper")
    vy = base.cog_vel_takeoff[1]
    t_star = vy / robot.gravity
    target = height + opts.margin
    i_star = int(round(t_star / t_f * (len(base.t) - 1)))

    def foot_at_apex(c: np.ndarray) -> np.ndarray:
        f = plan_flight(robot, replace(spec, shape=(0.0, c[0], c[1])), iteration="secant")
        return np.array([f.foot[i_star, 1] - target, f.foot_vel[i_star, 1]])

    # Eqs 25-28: the correction K_i t^3 (T - t)^3 / (t*^3 (T - t*)^3) lifts the
    # foot to the obstacle height at t*, where Y_G' = 0 and Y_F' = 0.
    shape_scale = (0.5 * t_f) ** 6
    sol = root(lambda a: foot_at_apex(a / shape_scale), np.zeros(2), method="hybr",
               options={"xtol": 1e-12})
    c = sol.x / shape_scale
    flight = plan_flight(robot, replace(spec, shape=(0.0, c[0], c[1])), iteration="paper")
    start = post_impact_state(robot, np.asarray(opts.touchdown), flight.touchdown_q_dot,
                              flight.torque[-1])
    end = _takeoff_state(robot, flight)
    t_s, stance_rule = _stance_time(robot, start, end)
    stance = plan_stance(robot, start, end, t_s)
    stand = stand_posture(robot, np.asarray(opts.touchdown))
    t_l, launch_rule = _stance_time(robot, _rest_state(stand), end)
    launch = plan_stance(robot, _rest_state(stand), end, t_l)
    obstacle = _centred_obstacle(robot, height, length, flight.landing_x, opts)
    checks = evaluate_checks(robot, obstacle, flight, stance, launch, opts.margin)
    choices = {"flight_time": t_f, "apex_time": float(t_star),
               "correction_K": [float(v * t_star ** 3 * (t_f - t_star) ** 3) for v in c],
               "correction_converged": bool(sol.success),
               "correction_residual": [float(v) for v in sol.fun],
               "stance_time": t_s, "stance_time_rule": stance_rule,
               "launch_time": t_l, "launch_time_rule": launch_rule,
               "touchdown": list(opts.touchdown)}
    return Plan(robot, obstacle, opts, takeoff, flight, stance, launch,
                tuple(float(v) for v in stand), checks, choices)


# --- optimal method ---------------------------------------------------------

_NODES = 80   # the optimizer sees each phase at 80 instants; the final checks use all


def _nodes(a: np.ndarray, drop_last: bool = False) -> np.ndarray:
    n = len(a) - (2 if drop_last else 1)
    return a[np.round(np.linspace(0, n, _NODES)).astype(int)]


def _utilization(robot: Robot, servo_dot: np.ndarray, torque: np.ndarray) -> np.ndarray:
    return np.concatenate([(np.abs(_nodes(torque)) / robot.stall_torque).ravel(),
                           (np.abs(_nodes(servo_dot)) / robot.max_speed).ravel()])


def _plan_optimal(robot, height, length, opts, takeoff, t_f0, landing) -> Plan:
    td0 = np.asarray(opts.touchdown, float)
    stand0 = stand_posture(robot, td0)
    margin = opts.margin
    cache: dict[bytes, Any] = {}

    def build(x: np.ndarray):
        key = x.tobytes()
        if key in cache:
            return cache[key]
        t_f, t_s, t_l = x[0], x[7], x[11]
        td = td0 + x[1:4]
        to = np.asarray(takeoff.theta) + x[15:18]
        k = (x[18], x[19], opts.k[2], opts.k[3])
        try:
            flight = plan_flight(robot, FlightSpec(
                duration=t_f, takeoff=tuple(to), touchdown=tuple(td), k=k,
                shape=tuple(x[4:7] / (0.5 * t_f) ** 6)))
            stance = _impact_and_stance(robot, flight, t_s, tuple(x[8:11] / (0.5 * t_s) ** 6))
            launch = plan_stance(robot, _rest_state(stand_posture(robot, td)),
                                 _takeoff_state(robot, flight), t_l,
                                 tuple(x[12:15] / (0.5 * t_l) ** 6))
            out = (flight, stance, launch)
        except (FlightError, np.linalg.LinAlgError, ValueError):
            out = None
        cache[key] = out
        return out

    def constraints(z: np.ndarray) -> np.ndarray:
        s, x = z[0], z[1:]
        built = build(x)
        if built is None:
            return np.full(size[0], -10.0)
        flight, stance, launch = built
        obstacle = _centred_obstacle(robot, height, length, flight.landing_x, opts)
        parts = [s - _utilization(robot, flight.servo_dot, flight.torque)]
        for ph in (stance, launch):
            parts.append(s - _utilization(robot, ph.servo_dot, ph.torque))
            grf, ankle = _nodes(ph.grf, True), _nodes(ph.torque, True)[:, 0]
            weight = robot.total_mass * robot.gravity
            parts.append(grf[:, 1] / weight)
            parts.append((robot.friction * grf[:, 1] - np.abs(grf[:, 0])) / weight)
            parts.append((robot.toe * grf[:, 1] + ankle) / weight / robot.toe)
            parts.append((robot.heel * grf[:, 1] - ankle) / weight / max(robot.heel, 1e-3))
            parts.append(np.concatenate([_nodes(ph.servo) - robot.range_min,
                                         robot.range_max - _nodes(ph.servo)]).ravel())
        parts.append(np.concatenate([_nodes(flight.servo) - robot.range_min,
                                     robot.range_max - _nodes(flight.servo)]).ravel())
        segs = chk.body_segments(robot, flight.theta, flight.foot, flight.foot_angle)
        clear = [chk.segment_clearance(a, b, obstacle).min() for a, b in segs.values()]
        parts.append((np.array(clear) - margin) / 0.01)
        inner = slice(1, -1)
        parts.append(_nodes(np.minimum(flight.foot[inner, 1], segs["sole"][1][inner, 1]))
                     / 0.01)
        parts.append(np.array([(flight.landing_x - robot.heel - obstacle.far_edge_x - margin),
                               obstacle.near_edge_x - robot.toe - margin]) / 0.01)
        return np.concatenate(parts)

    band = opts.touchdown_band
    tb = opts.takeoff_shift
    x0 = np.array([t_f0, 0, 0, 0, 0, 0, 0, 0.18, 0, 0, 0, 0.30, 0, 0, 0, 0, 0, 0,
                   opts.k[0], opts.k[1]])
    lo = [0.5 * t_f0, -band, -band, -band, -1, -1, -1, STANCE_TIME_RANGE[0], -1, -1, -1,
          STANCE_TIME_RANGE[0], -1, -1, -1, -tb, -tb, -tb, 0.0, 0.0]
    hi = [0.6, band, band, band, 1, 1, 1, STANCE_TIME_RANGE[1], 1, 1, 1,
          1.0, 1, 1, 1, tb, tb, tb, 1.0, 1.0]
    z0 = np.concatenate([[2.0], x0])
    size = [0]
    size[0] = len(constraints(z0))
    bounds = [(0.0, 10.0)] + list(zip(lo, hi))
    res = minimize(lambda z: z[0], z0, method="SLSQP", bounds=bounds,
                   constraints=[{"type": "ineq", "fun": constraints}],
                   options={"maxiter": 300, "ftol": 1e-6})
    z = res.x
    built = build(z[1:])
    if built is None:
        raise PlanError("the optimizer found no flight that reaches the touchdown posture")
    flight, stance, launch = built
    td = td0 + z[2:5]
    takeoff = replace(takeoff, theta=tuple(float(v) for v in flight.spec.takeoff))
    obstacle = _centred_obstacle(robot, height, length, flight.landing_x, opts)
    checks = evaluate_checks(robot, obstacle, flight, stance, launch, margin)
    choices = {"flight_time": float(z[1]), "touchdown": [float(v) for v in td],
               "flight_shape_rad": [float(v) for v in z[5:8]],
               "stance_time": float(z[8]), "stance_shape_rad": [float(v) for v in z[9:12]],
               "launch_time": float(z[12]), "launch_shape_rad": [float(v) for v in z[13:16]],
               "takeoff_shift_from_eq13": [float(v) for v in z[16:19]],
               "k": [float(v) for v in flight.spec.k],
               "peak_servo_use": float(z[0]), "optimizer": res.message,
               "optimizer_success": bool(res.success)}
    return Plan(robot, obstacle, opts, takeoff, flight, stance, launch,
                tuple(float(v) for v in stand_posture(robot, td)), checks, choices)
