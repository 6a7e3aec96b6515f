"""The optimal method: the hop cycle and the launch as nonlinear programs.

The eq 13 take-off posture, the flight time, the take-off COG speed and
body rate, the touchdown posture (in a band around the requested one), the
flight and stance shapes and the stance knots are chosen so that every
limit holds with the least peak servo use (SLSQP, epigraph form;
docs/design.md, "Optimal method").
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.optimize import OptimizeResult, minimize

from hopbot import poly
from hopbot.model import kinematics as kin
from hopbot.model.robot import Robot
from hopbot.planner import checks as chk
from hopbot.planner.flight import Flight, FlightError, FlightSpec, flight_for_body_rate, plan_flight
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
from hopbot.planner.posture import Posture, inertia_matching
from hopbot.planner.stance import SAMPLE_DT as SAMPLE_STEP
from hopbot.planner.stance import Stance, plan_stance_segments, post_impact_state

# --- optimal method ---------------------------------------------------------
#
# One hop cycle (flight, impact, stance back to the same take-off) is an NLP
# in a flat vector x; SLSQP minimizes the peak servo use s (epigraph form)
# with every limit of docs/design.md as an inequality at ``nodes`` instants
# per phase or segment; where the full-rate checks still find a violation
# between the nodes, it solves again from there with twice the nodes. The
# take-off body rate is a variable and theta3 landing on its touchdown value
# an equality, so no eq 24 iteration runs inside the
# optimizer; the final flight is re-planned with the iteration at full rate.
# The launch from standing is a second, smaller NLP once the cycle is fixed.

_TARGET_USE = 0.97       # peak servo use at which the optimizer may stop
_NODES = (30, 60)        # per flight and per stance segment, first and refined
_KNOT_SCALE = np.array([1.0, 10.0, 100.0])   # theta, theta', theta'' of a knot
_CONTACT_MARGIN = 0.02                         # of the weight, for N and friction
# The final checks sample every 0.5 ms, the optimizer only at its nodes:
# these keep the optimizer's solution inside the limits between the nodes.
_COP_MARGIN = 0.005                            # m inside each end of the sole
_RANGE_MARGIN = 0.01                           # rad inside each joint range
_CLEAR_MARGIN = 0.0015                         # m beyond the clearance margin
_LINE_POWER = 0.05                             # W: width of the motoring switch
_SEED = {"flight_time": 0.167, "cog_vx": 0.10, "takeoff": (1.09, 2.08, 1.46),
         "touchdown_shift": (0.35, -0.40, -0.50), "k2": 1.0, "stance_time": 0.67}
# A solved cycle of the default robot and obstacle (3 stance segments), the
# optimizer's start when ``PlanOptions.warm_start``: the plan is still solved
# and checked in full, this only saves the search from the rule-based start.
_NOMINAL = (
    0.17361238788803943, 0.09853177186999172, 1.0375537830480739, 2.146769686792,
    1.4914991028369198, 1.6808286861770705, 1.7989823093589914, 0.9000000000000004,
    0.9999999999999994, -0.0840763397028145, 0.15373704202585134, -0.16855172625190243,
    0.30557205407817456, 0.6789062166133094, 1.0664776323193577, -0.26246569707813266,
    0.4100513667616108, 2.567640181045407, 0.32518406997422883, -0.14647786223641987,
    0.9656621209978695, 0.3665312509692592, -1.7753880897736756, 0.869650150774838,
    -0.07078506501911465, -0.39429824287985626, 2.853174605020428, -0.11131238736962065,
    -0.46274630188301136, 0.8894901320217491, 0.2502437993268015, 2.7053654337532294,
    -0.03439539702708373, 0.007481661168737539, 0.10046494664869311,
    0.023795884624678968, 0.01661134577330547, -0.13753104158221366,
    0.03322231532298535, -0.026446060041928496, -0.04415887023485995
)
_NOMINAL_LAUNCH = (
    0.8506666425009761, 2.839139843148247, 0.8672334848007588, 0.27973010262883535,
    0.8664712067485673, 0.03419112413920157, -0.03607215395367908, 2.6755601555923905,
    -0.23466843838290655, -0.06408650989588768, 0.9724923918509565, 0.1692956289933345,
    0.47712931202600456, -0.007467648523179847, -0.010415673083215381,
    0.051536918571937006, 0.010028558588814105, -0.020200826007388914,
    0.029724465063454563
)


def _grid_dt(duration: float, nodes: int) -> float:
    """A sample step that gives exactly ``nodes`` intervals (fixed constraint count)."""
    return duration / (nodes - 0.5)


class _Vector:
    """Named slices of the optimizer's flat vector."""

    def __init__(self, sizes: dict[str, int]) -> None:
        self.slices, start = {}, 0
        for name, n in sizes.items():
            self.slices[name] = slice(start, start + n)
            start += n
        self.size = start

    def get(self, x: np.ndarray, name: str) -> np.ndarray:
        return x[self.slices[name]]

    def pack(self, values: dict[str, Any]) -> np.ndarray:
        x = np.zeros(self.size)
        for name, v in values.items():
            x[self.slices[name]] = v
        return x


def _servo_rows(robot: Robot, s: float, servo: np.ndarray, servo_dot: np.ndarray,
                torque: np.ndarray, line: bool = False) -> list[np.ndarray]:
    rows = [s - np.abs(servo_dot).ravel() / robot.servo.no_load_speed,
            s - np.abs(torque).ravel() / robot.servo.stall_torque,
            (servo - robot.range_min - _RANGE_MARGIN).ravel(),
            (robot.range_max - _RANGE_MARGIN - servo).ravel()]
    if line:
        # The torque-speed line while the servo delivers power; a tanh of the
        # power in place of its sign keeps the rows smooth for SLSQP.
        power = -torque * servo_dot
        on = 0.5 * (1.0 + np.tanh(power / _LINE_POWER))
        use = (np.abs(torque) / robot.servo.stall_torque
               + np.abs(servo_dot) / robot.servo.no_load_speed)
        rows.append(s - (on * use).ravel())
    return rows


def _contact_rows(robot: Robot, st: Stance) -> list[np.ndarray]:
    """N > 0, friction cone and centre of pressure on the sole, up to the take-off.

    The take-off instant itself is left out: there N = 0 by construction.
    """
    weight = robot.total_mass * robot.gravity
    grf, ankle = st.grf[:-1], st.torque[:-1, 0]
    n = grf[:, 1]
    return [n / weight - _CONTACT_MARGIN,
            (robot.friction * n - np.abs(grf[:, 0])) / weight - _CONTACT_MARGIN,
            ((robot.toe - _COP_MARGIN) * n + ankle) / weight / robot.toe,
            ((robot.heel - _COP_MARGIN) * n - ankle) / weight / robot.heel]


def _knot_states(knots: np.ndarray) -> list:
    return [tuple(k.T) for k in knots.reshape(-1, 3, 3) * _KNOT_SCALE]


def _initial_knots(start, end, segments: int, duration: float) -> np.ndarray:
    """Knots on the single sextic (shape 0) from start to end, so that the
    segmented start equals the one-piece trajectory of eq 29."""
    coeffs = poly.sextic(duration, np.stack(start, axis=-1), np.stack(end, axis=-1))
    t = duration * np.arange(1, segments) / segments
    th, thd, thdd = poly.states(coeffs, t)
    return (np.stack([th, thd, thdd], axis=-1) / _KNOT_SCALE).ravel()


def _solve(fun_ineq, fun_eq, x0: np.ndarray, bounds, maxiter: int = 300, restarts: int = 2):
    """SLSQP on (s, x): lower the peak servo use s until it is at most _TARGET_USE.

    It stops at the first iterate that keeps every limit at the nodes with
    that headroom (the rest of the servo's rating is margin for what the
    model leaves out), else runs to SLSQP's optimum. On this non-convex
    problem SLSQP sometimes stops on a failed line search; it is restarted
    from there, up to ``restarts`` times, unless it stopped inside the limits.
    """
    # Start s at the peak use of x0 (the rows that move with s), so that a
    # start already inside the limits is recognised at once.
    r0, r1 = fun_ineq(np.concatenate([[0.0], x0])), fun_ineq(np.concatenate([[1.0], x0]))
    moved = r1 - r0 > 0.5
    s0 = float(np.clip(-r0[moved].min(), 0.0, 10.0)) if moved.any() else 2.0
    z = np.concatenate([[s0], x0])
    cons = [{"type": "ineq", "fun": fun_ineq}]
    if fun_eq is not None:
        cons.append({"type": "eq", "fun": fun_eq})

    def good(v: np.ndarray) -> bool:
        return bool(v[0] <= _TARGET_USE and fun_ineq(v).min() > -1e-6
                    and (fun_eq is None or abs(fun_eq(v)) < 1e-6))

    def stop(v: np.ndarray) -> None:
        if good(v):
            raise StopIteration

    nit = 0
    if good(z):
        return OptimizeResult(x=z, nit=0, success=True, message="the start keeps every limit")
    for _ in range(restarts + 1):
        res = minimize(lambda v: v[0], z, method="SLSQP", bounds=[(0.0, 10.0)] + bounds,
                       constraints=cons, callback=stop,
                       options={"maxiter": maxiter, "ftol": 1e-7})
        nit += res.nit
        z = res.x
        if good(z) or ((res.success or z[0] <= 1.0) and fun_ineq(z).min() > -1e-6):
            break
    res.nit = nit
    return res


class _Cycle:
    """Flight + impact + stance of a steady hop as a function of x."""

    def __init__(self, robot: Robot, height: float, length: float, opts: PlanOptions,
                 nodes: int):
        self.robot, self.height, self.length, self.opts = robot, height, length, opts
        self.seg, self.nodes = opts.stance_segments, nodes
        self.v = _Vector({"flight_time": 1, "cog_vx": 1, "takeoff": 3, "touchdown": 3,
                          "k2": 1, "flight_shape": 3, "body_rate": 1, "stance_time": 1,
                          "knots": 9 * (self.seg - 1), "stance_shape": 3 * self.seg})
        self._cache: dict[bytes, Any] = {}
        self._n_rows: int | None = None     # counted at the first point that builds

    def spec(self, x: np.ndarray) -> FlightSpec:
        g = lambda n: self.v.get(x, n)   # noqa: E731
        t_f = float(g("flight_time")[0])
        k = (self.opts.k[0], float(g("k2")[0]), self.opts.k[2], self.opts.k[3])
        return FlightSpec(duration=t_f, takeoff=tuple(g("takeoff")),
                          touchdown=tuple(g("touchdown")), k=k,
                          shape=tuple(g("flight_shape") / (0.5 * t_f) ** 6),
                          cog_vx=float(g("cog_vx")[0]))

    def stance(self, x: np.ndarray, flight: Flight, sample_dt: float | None = None) -> Stance:
        g = lambda n: self.v.get(x, n)   # noqa: E731
        start = post_impact_state(self.robot, np.asarray(flight.spec.touchdown),
                                  flight.touchdown_q_dot, flight.torque[-1])
        states = [start] + _knot_states(g("knots")) + [takeoff_state(self.robot, flight)]
        d = float(g("stance_time")[0]) / self.seg
        shapes = g("stance_shape").reshape(self.seg, 3) / (0.5 * d) ** 6
        if sample_dt is None:
            return plan_stance_segments(self.robot, states, [d] * self.seg, shapes,
                                        nodes=self.nodes)
        return plan_stance_segments(self.robot, states, [d] * self.seg, shapes, sample_dt)

    def build(self, x: np.ndarray):
        key = x.tobytes()
        if key not in self._cache:
            try:
                spec = self.spec(x)
                rate = 10.0 * float(self.v.get(x, "body_rate")[0])
                flight = flight_for_body_rate(self.robot, spec, rate,
                                              _grid_dt(spec.duration, self.nodes))
                self._cache[key] = (flight, self.stance(x, flight))
            except (FlightError, np.linalg.LinAlgError, ValueError):
                self._cache[key] = None
        return self._cache[key]

    def obstacle(self, flight: Flight) -> chk.Obstacle:
        return centred_obstacle(self.robot, self.height, self.length, flight.landing_x,
                                 self.opts)

    def rows(self, z: np.ndarray) -> np.ndarray:
        built = self.build(z[1:])
        if built is None:
            return _unbuilt_rows(self._n_rows, "hop cycle")
        s, (flight, stance), r = z[0], built, self.robot
        obstacle = self.obstacle(flight)
        line = r.servo.limit == "line"
        parts = _servo_rows(r, s, flight.servo, flight.servo_dot, flight.torque, line)
        parts += _servo_rows(r, s, stance.servo, stance.servo_dot, stance.torque, line)
        parts += _contact_rows(r, stance)
        segs = chk.body_segments(r, flight.theta, flight.foot, flight.foot_angle)
        clear = [chk.segment_clearance(a, b, obstacle).min() for a, b in segs.values()]
        margin = self.opts.margin
        parts.append((np.array(clear) - margin - _CLEAR_MARGIN) / 0.01)
        inner = slice(1, -1)
        parts.append(np.minimum(flight.foot[inner, 1], segs["sole"][1][inner, 1]) / 0.01)
        parts.append(np.array([flight.landing_x - r.heel - obstacle.far_edge_x - margin,
                               obstacle.near_edge_x - r.toe - margin]) / 0.01)
        out = np.concatenate(parts)
        self._n_rows = len(out)
        return out

    def attitude(self, z: np.ndarray) -> float:
        built = self.build(z[1:])
        return 1.0 if built is None else built[0].theta3_error

    def bounds(self) -> list[tuple[float | None, float | None]]:
        o, r = self.opts, self.robot
        half = np.pi / 2
        td = np.asarray(o.touchdown)
        out: dict[str, list] = {
            "flight_time": [(0.05, 0.6)], "cog_vx": [(0.0, 2.0)],
            "takeoff": [(0.2, 2.9), (0.2, np.pi), (half - o.body_band, half + o.body_band)],
            "touchdown": [(v - o.touchdown_band, v + o.touchdown_band) for v in td],
            "k2": [(0.0, 1.0)], "flight_shape": [(-1.0, 1.0)] * 3, "body_rate": [(-5.0, 5.0)],
            "stance_time": [(0.05, 1.0)], "knots": [(None, None)] * 9 * (self.seg - 1),
            "stance_shape": [(-1.0, 1.0)] * 3 * self.seg}
        del r
        return [b for name in self.v.slices for b in out[name]]

    def seed(self) -> np.ndarray:
        """The optimizer's start: the stored nominal cycle (``_NOMINAL``) when it
        has this problem's size and lies inside its bounds, else one built
        from the nominal gait parameters (``_SEED``)."""
        if self.opts.warm_start and len(_NOMINAL) == self.v.size:
            x = np.array(_NOMINAL)
            inside = all((lo is None or v >= lo) and (hi is None or v <= hi)
                         for v, (lo, hi) in zip(x, self.bounds()))
            if inside:
                return x
        o = self.opts
        td = np.asarray(o.touchdown) + np.clip(_SEED["touchdown_shift"], -o.touchdown_band,
                                               o.touchdown_band)
        to = np.array(_SEED["takeoff"])
        to[2] = np.clip(to[2], np.pi / 2 - o.body_band, np.pi / 2 + o.body_band)
        spec = FlightSpec(_SEED["flight_time"], tuple(to), tuple(td),
                          (o.k[0], _SEED["k2"], o.k[2], o.k[3]), cog_vx=_SEED["cog_vx"])
        try:
            flight = plan_flight(self.robot, spec, sample_dt=_grid_dt(spec.duration, self.nodes))
            rate = flight.body_rate_takeoff
            start = post_impact_state(self.robot, td, flight.touchdown_q_dot, flight.torque[-1])
            knots = _initial_knots(start, takeoff_state(self.robot, flight), self.seg,
                                   _SEED["stance_time"])
        except FlightError:
            rate = 0.0
            knots = _initial_knots(rest_state(td), rest_state(to), self.seg,
                                   _SEED["stance_time"])
        return self.v.pack({"flight_time": spec.duration, "cog_vx": spec.cog_vx,
                            "takeoff": to, "touchdown": td, "k2": _SEED["k2"],
                            "body_rate": rate / 10.0, "stance_time": _SEED["stance_time"],
                            "knots": knots})


class _Launch:
    """The push-off from standing at rest to a given take-off state."""

    def __init__(self, robot: Robot, end, opts: PlanOptions, nodes: int):
        self.robot, self.end, self.seg, self.nodes = robot, end, opts.launch_segments, nodes
        self.opts = opts
        self.v = _Vector({"stand": 3, "launch_time": 1, "knots": 9 * (self.seg - 1),
                          "shape": 3 * self.seg})
        self._cache: dict[bytes, Any] = {}
        self._n_rows: int | None = None     # counted at the first point that builds

    def build(self, x: np.ndarray, sample_dt: float | None = None) -> Stance | None:
        key = x.tobytes()
        if sample_dt is None and key in self._cache:
            return self._cache[key]
        g = lambda n: self.v.get(x, n)   # noqa: E731
        d = float(g("launch_time")[0]) / self.seg
        states = [rest_state(g("stand"))] + _knot_states(g("knots")) + [self.end]
        try:
            shapes = g("shape").reshape(self.seg, 3) / (0.5 * d) ** 6
            if sample_dt is None:
                out = plan_stance_segments(self.robot, states, [d] * self.seg, shapes,
                                           nodes=self.nodes)
            else:
                out = plan_stance_segments(self.robot, states, [d] * self.seg, shapes,
                                           sample_dt)
        except (np.linalg.LinAlgError, ValueError):
            out = None
        if sample_dt is None:
            self._cache[key] = out
        return out

    def rows(self, z: np.ndarray) -> np.ndarray:
        st = self.build(z[1:])
        if st is None:
            return _unbuilt_rows(self._n_rows, "launch")
        r = self.robot
        stand_x = kin.cog(r, self.v.get(z[1:], "stand"))[0]
        parts = _servo_rows(r, z[0], st.servo, st.servo_dot, st.torque,
                            r.servo.limit == "line") + _contact_rows(r, st)
        # Standing still: the COG over the sole, with the margin of the contact rows.
        parts.append(np.array([r.toe - stand_x, stand_x + r.heel]) / 0.01 - 0.5)
        out = np.concatenate(parts)
        self._n_rows = len(out)
        return out

    def bounds(self) -> list:
        out = {"stand": [(0.2, 2.9), (0.2, np.pi), (0.2, np.pi)],
               "launch_time": [(0.1, 1.5)], "knots": [(None, None)] * 9 * (self.seg - 1),
               "shape": [(-1.0, 1.0)] * 3 * self.seg}
        return [b for name in self.v.slices for b in out[name]]

    def seed(self, stand: np.ndarray, warm: bool) -> np.ndarray:
        """The stored nominal launch when it fits, else a rest-to-take-off start."""
        if warm and len(_NOMINAL_LAUNCH) == self.v.size:
            return np.array(_NOMINAL_LAUNCH)
        return self.v.pack({"stand": stand, "launch_time": 0.6,
                            "knots": _initial_knots(rest_state(stand), self.end, self.seg,
                                                    0.6)})


def _binding(checks: tuple[chk.Check, ...]) -> str:
    """The worst failed check, worded for an error message."""
    failed = [c for c in checks if not c.ok]
    if not failed:
        return ""
    worst = max(failed, key=lambda c: abs(c.value - c.limit) / max(abs(c.limit), 1e-9))
    return (f"{worst.name} is {worst.value:.4g} against its limit {worst.limit:.4g} "
            f"at t = {worst.at_time:.3f} s")


def _met(res, rows) -> bool:
    """Whether a solution keeps every limit at the optimizer's own nodes."""
    return bool(res.x[0] <= 1.0 and rows(res.x).min() > -1e-6)


def _unbuilt_rows(n_rows: int | None, what: str) -> np.ndarray:
    """All rows violated where x builds no motion; SLSQP needs the count it saw first."""
    if n_rows is None:
        raise PlanError(f"the optimizer's start builds no {what} (a flight that never lands "
                        "or a singular stance): pass PlanOptions(seed=...) a solution of the "
                        "same problem, or no seed")
    return np.full(n_rows, -10.0)


def _solve_cycle(robot, height, length, opts):
    """The hop cycle, refined until the full-rate checks pass or nodes run out.

    Returns the attempt with the fewest failed full-rate checks.
    """
    x, best = None, None
    for nodes in _NODES:
        cycle = _Cycle(robot, height, length, opts, nodes)
        if x is None:
            x = cycle.seed() if opts.seed is None else np.asarray(opts.seed, float)
        cycle.rows(np.concatenate([[2.0], x]))       # the start must build
        res = _solve(cycle.rows, cycle.attitude, x, cycle.bounds())
        rough = cycle.build(res.x[1:])
        if rough is None:
            break
        x = res.x[1:]
        flight = plan_flight(robot, cycle.spec(x), body_rate=rough[0].body_rate_takeoff)
        stance = cycle.stance(x, flight, SAMPLE_STEP)
        checks = evaluate_checks(robot, cycle.obstacle(flight), flight, stance, stance,
                                 opts.margin)
        failed = sum(not c.ok for c in checks)
        if best is None or (failed, res.x[0]) < best[0]:
            best = ((failed, res.x[0]), (cycle, x, res, flight, stance))
        if not failed or not _met(res, cycle.rows):
            break   # done, or infeasible even at the nodes: more nodes cannot help
    if best is None:
        raise PlanError("the optimizer found no flight that reaches the touchdown "
                        f"posture ({res.message})")
    return best[1]


def _solve_launch(robot, flight: Flight, opts):
    """The launch to the cycle's take-off, refined like the cycle."""
    y = None
    for nodes in _NODES:
        problem = _Launch(robot, takeoff_state(robot, flight), opts, nodes)
        if y is None:
            y = problem.seed(stand_posture(robot, np.asarray(flight.spec.touchdown)),
                             opts.warm_start)
        problem.rows(np.concatenate([[2.0], y]))     # the start must build
        res = _solve(problem.rows, None, y, problem.bounds())
        y = res.x[1:]
        launch = problem.build(y, SAMPLE_STEP)
        if launch is None:
            raise PlanError(f"no launch from standing reaches the take-off state "
                            f"({res.message})")
        t = launch.t
        ok = all(c.ok for c in chk.servo_checks(robot, t, launch.servo, launch.servo_dot,
                                                launch.torque))
        if robot.servo.limit == "line":
            ok = ok and all(c.ok for c in chk.line_checks(robot, t, launch.servo_dot,
                                                          launch.torque))
        ok = ok and all(c.ok for c in chk.contact_checks(robot, t[:-1], launch.grf[:-1],
                                                         launch.torque[:-1, 0]))
        if ok or not _met(res, problem.rows):
            break
    return problem, y, res, launch


def plan_optimal(robot: Robot, height: float, length: float, opts: PlanOptions) -> Plan:
    """The optimal hop cycle and launch over a ``height`` x ``length`` obstacle."""
    cycle, x, res, flight, stance = _solve_cycle(robot, height, length, opts)
    launch_problem, y, lres, launch = _solve_launch(robot, flight, opts)
    stand = launch_problem.v.get(y, "stand")

    obstacle = cycle.obstacle(flight)
    checks = evaluate_checks(robot, obstacle, flight, stance, launch, opts.margin)
    post = Posture(theta=tuple(float(v) for v in flight.spec.takeoff),
                   inertia_matching=float(inertia_matching(
                       robot, np.asarray(flight.spec.takeoff),
                       flight.cog_vel_takeoff / np.linalg.norm(flight.cog_vel_takeoff),
                       opts.interpretation)),
                   jumping_angle=float(np.arctan2(*flight.cog_vel_takeoff[::-1])),
                   interpretation=opts.interpretation)
    g = lambda n: cycle.v.get(x, n)   # noqa: E731
    choices = {"flight_time": flight.duration, "cog_vx": float(g("cog_vx")[0]),
               "touchdown": [float(v) for v in flight.spec.touchdown],
               "k": [float(v) for v in flight.spec.k],
               "flight_shape_rad": [float(v) for v in g("flight_shape")],
               "stance_time": stance.duration, "stance_segments": cycle.seg,
               "stance_shape_rad": [float(v) for v in g("stance_shape")],
               "launch_time": launch.duration, "launch_segments": launch_problem.seg,
               "peak_servo_use": float(res.x[0]), "launch_peak_servo_use": float(lres.x[0]),
               "optimizer": str(res.message), "optimizer_iterations": int(res.nit),
               "launch_optimizer": str(lres.message), "solution": [float(v) for v in x],
               "launch_solution": [float(v) for v in y]}
    plan = Plan(robot, obstacle, opts, post, flight, stance, launch,
                tuple(float(v) for v in stand), checks, choices)
    if plan.failed:
        raise PlanError(f"no hop over the {height * 1000:.1f} x {length * 1000:.1f} mm "
                        f"obstacle within the limits: {_binding(checks)} "
                        f"({len(plan.failed)} checks fail; optimizer: {res.message})",
                        plan)
    return plan
