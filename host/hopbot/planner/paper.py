"""The paper's method, literally: eqs 13, 15 and 17 for the take-off, the
quintic and the foot-lift correction of eqs 25-28 in flight, eq 29 in
stance with the stance time of eq 36. Violated limits are reported, not
repaired (docs/reproduction.md).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from scipy.optimize import brentq, minimize_scalar, root

from hopbot import poly
from hopbot.model import kinematics as kin
from hopbot.model.robot import Robot
from hopbot.planner.flight import FlightError, FlightSpec, plan_flight
from hopbot.planner.plan import (
    Plan,
    PlanError,
    PlanOptions,
    centred_obstacle,
    evaluate_checks,
    rest_state,
    stand_posture,
    takeoff_state,
)
from hopbot.planner.posture import Posture, PostureError, inertia_matching, optimize_takeoff
from hopbot.planner.stance import plan_stance, post_impact_state, zero_ankle_residual

STANCE_TIME_RANGE = (0.04, 0.60)


def _landing_min(robot: Robot, length: float, opts: PlanOptions) -> float:
    """The nearest landing past the obstacle (eq 15): toe, obstacle, heel and margins."""
    if opts.obstacle_distance is not None:
        return opts.obstacle_distance + length + opts.margin + robot.heel
    return robot.toe + length + robot.heel + 2 * opts.margin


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
        return float(robot.servo.use(st.servo_dot, -st.torque).max())

    best = minimize_scalar(peak, bounds=STANCE_TIME_RANGE, method="bounded",
                           options={"xatol": 1e-4})
    return float(best.x), "eq 36 has no root: least peak servo use"


def given_takeoff(robot: Robot, theta: tuple[float, float, float],
                  opts: PlanOptions) -> Posture:
    """A take-off posture as given, with its inertia matching along its own jumping angle."""
    th = np.asarray(theta, float)
    jump = float(kin.jumping_angle(robot, th))
    p = np.array([np.cos(jump), np.sin(jump)])
    return Posture(theta=tuple(float(v) for v in th),
                   inertia_matching=float(inertia_matching(robot, th, p, opts.interpretation)),
                   jumping_angle=jump, interpretation=opts.interpretation)


def plan_paper(robot: Robot, height: float, length: float, options: PlanOptions) -> Plan:
    """The paper's hop over a ``height`` x ``length`` obstacle (checked, not repaired).

    With ``options.takeoff`` the take-off posture is the given one, not eq 13's;
    the flight time still comes from the COG rise (eq 17), and the landing is
    where the posture's jumping angle carries the COG, not the nearest one.
    """
    td = np.asarray(options.touchdown, float)
    rise = height + options.margin
    try:
        if options.takeoff is not None:
            takeoff = given_takeoff(robot, options.takeoff, options)
            t_f = _flight_time(robot, np.array(takeoff.theta), td, rise)
        else:
            landing = _landing_min(robot, length, options)
            takeoff, t_f = _takeoff_for_landing(robot, td, rise, landing, options)
    except (FlightError, np.linalg.LinAlgError) as exc:
        raise PlanError(str(exc)) from exc
    return _plan(robot, height, length, options, takeoff, t_f)


def _plan(robot, height, length, opts, takeoff, t_f) -> Plan:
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
    end = takeoff_state(robot, flight)
    t_s, stance_rule = _stance_time(robot, start, end)
    stance = plan_stance(robot, start, end, t_s)
    stand = stand_posture(robot, np.asarray(opts.touchdown))
    t_l, launch_rule = _stance_time(robot, rest_state(stand), end)
    launch = plan_stance(robot, rest_state(stand), end, t_l)
    obstacle = centred_obstacle(robot, height, length, flight.landing_x, opts)
    checks = evaluate_checks(robot, obstacle, flight, stance, launch, opts.margin)
    choices = {"flight_time": t_f, "apex_time": float(t_star),
               "correction_K": [float(v / poly.correction_scale(t_f, t_star)) for v in c],
               "correction_converged": bool(sol.success),
               "correction_residual": [float(v) for v in sol.fun],
               "stance_time": t_s, "stance_time_rule": stance_rule,
               "launch_time": t_l, "launch_time_rule": launch_rule,
               "touchdown": list(opts.touchdown)}
    return Plan(robot, obstacle, opts, takeoff, flight, stance, launch,
                tuple(float(v) for v in stand), checks, choices)
