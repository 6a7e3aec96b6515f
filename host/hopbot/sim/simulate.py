"""Forward simulation of a plan: ideal position servos on the multibody model.

The input is what the robot executes, the plan JSON's ``phases`` (servo
polynomials in local time) with its ``robot`` and ``obstacle``; nothing else
of the plan drives the motion, the rest is only the reference the result is
compared against. The rules (docs/design.md, "Forward simulation"):

- Commands follow the firmware: the launch and stance phases end on time,
  the flight phase ends at the touchdown the simulation detects, and after
  its polynomial runs out the flight phase holds its last servo angles.
- Ideal servos: the servo angles equal their commands at all times.
- Stance (foot pinned and flat): ankle = theta1, so the three servos
  prescribe theta completely; the ground reaction force follows from the
  prescribed motion, M (R_G'' - g) (eq 3 with the foot pinned). The contact
  is unilateral: the foot leaves when GRF_y drops below zero (the ground
  would have to pull), at the root of GRF_y, whichever command is running.
  If GRF_y stays positive to the end of the stance, the foot stays down
  under the flight command until GRF_y <= 0.
- Flight: q_f = (theta1, theta2, theta3, X_F, Y_F) = S u + r(q1, q2) with
  the unactuated u = (theta3, X_F, Y_F). The knee and hip torques act only
  on q1, q2 and S^T B = 0, so u obeys S^T (D_f q'' + H_f q' + G_f) = 0
  (the flight equations projected on the free directions: COG ballistic and
  angular momentum about the COG conserved, eqs 18-19). The ankle angle
  only turns the massless foot. A jump in the commanded joint velocity
  (the hold after the flight polynomial) keeps S^T D_f q' continuous.
- Touchdown: Y_F = 0 descending, looked for from TOUCHDOWN_GUARD after the
  lift-off; the inelastic impact of eqs 30-32 (dynamics.impact) gives the
  post-impact velocities, then the servos impose the stance command (the
  difference is reported as the jump the servos take). A touchdown while
  the launch/stance command still runs is a bounce: the firmware does not
  switch phase, the stance command goes on.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from hopbot.model import dynamics as dyn
from hopbot.model import joints
from hopbot.model import kinematics as kin
from hopbot.model.robot import Robot
from hopbot.planfile import PlanFile
from hopbot.planner import checks as chk
from hopbot.poly import Piecewise

SAMPLE_DT = 5e-4          # spacing of the output series (as the plan's samples)
SCAN_DT = 2.5e-4          # GRF scan for the lift-off root
GRF_TOL = chk.GRF_TOL     # N: the plan's own tolerance on GRF_y >= 0
TOUCHDOWN_GUARD = 1e-3    # s after lift-off before Y_F = 0 counts as touchdown
MAX_FLIGHT = 2.0          # s: give up on a flight that never comes down
MAX_BOUNCES = 20          # per hop: more is contact chatter, not a hop
RTOL, ATOL = 1e-10, 1e-12

# q_f = S u + r with u = (theta3, X_F, Y_F): theta = theta3 (1, 1, 1) + R servo in flight.
S = np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 0.0, 0.0],
              [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
R = joints.BODY_RELATIVE


class SimulationInputError(ValueError):
    """The simulation's own arguments (start, number of hops) are out of range."""


@dataclass(frozen=True)
class _Piece:
    """One command piece: a polynomial from ``offset``, or its end value held."""

    poly: Piecewise
    offset: float
    hold: bool

    def states(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if self.hold:
            s = self.poly(np.full(np.shape(t), self.poly.end))
            return s, np.zeros_like(s), np.zeros_like(s)
        # The schedule ends the piece itself: no hold inside the polynomial.
        return self.poly.states(np.asarray(t, float) - self.offset, hold=False)


@dataclass(frozen=True)
class _Schedule:
    """The commands of one hop: launch/stance from ``start``, then flight, then hold."""

    start: float
    first: Piecewise
    flight: Piecewise

    @property
    def flight_start(self) -> float:
        return self.start + self.first.end

    @property
    def flight_end(self) -> float:
        return self.flight_start + self.flight.end

    def pieces(self) -> list[tuple[float, float, _Piece]]:
        return [(self.start, self.flight_start, _Piece(self.first, self.start, False)),
                (self.flight_start, self.flight_end, _Piece(self.flight, self.flight_start, False)),
                (self.flight_end, np.inf, _Piece(self.flight, self.flight_start, True))]

    def piece_at(self, t: float) -> _Piece:
        """The piece running just after t (right limit)."""
        for lo, hi, piece in self.pieces():
            if lo <= t < hi:
                return piece
        raise ValueError(f"t = {t} is before the hop starts at {self.start}")

    def servo_left(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Commanded servo states just before t (the piece that ran up to t)."""
        for lo, hi, piece in self.pieces():
            if lo < t <= hi:
                return piece.states(t)
        return self.piece_at(t).states(t)

    def servo(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Commanded servo angles and derivatives at times t (right limits), (n, 3)."""
        t = np.atleast_1d(np.asarray(t, float))
        out = [np.zeros((len(t), 3)) for _ in range(3)]
        for lo, hi, piece in self.pieces():
            m = (t >= lo) & (t < hi)
            if m.any():
                for o, v in zip(out, piece.states(t[m])):
                    o[m] = v
        return out[0], out[1], out[2]


@dataclass(frozen=True)
class Planned:
    """What the plan says for one hop (the reference of the comparison)."""

    stance_time: float        # lift-off after the stance (or launch) start
    flight_time: float
    apex_rise: float          # COG apex above its take-off height
    foot_apex: float
    landing_x: float          # from the take-off foot
    clearance: dict[str, float]


@dataclass(frozen=True)
class Impact:
    """One inelastic touchdown (eqs 30-32) and the jump the servos then impose."""

    time: float
    q: tuple[float, ...]                        # q_f at the impact
    q_dot_before: tuple[float, ...]
    q_dot_after: tuple[float, ...]              # eqs 30-32
    energy_before: float
    energy_lost: float
    foot_velocity_before: tuple[float, float]
    foot_velocity_after: tuple[float, float]
    foot_angle: float                           # theta1 - ankle command: 0 is a flat landing
    theta_jump: tuple[float, float, float]      # stance command minus actual theta
    rate_jump: tuple[float, float, float]       # stance command minus post-impact theta'


@dataclass(frozen=True)
class Hop:
    """One simulated hop: stance (or launch) from ``start_time``, flight, touchdown."""

    index: int
    first_phase: str
    start_time: float
    liftoff_time: float
    touchdown_time: float
    takeoff_x: float
    landing_x: float          # from the take-off foot
    apex_rise: float
    foot_apex: float
    clearance: dict[str, float]
    obstacle: chk.Obstacle    # in the hop's frame (x from the take-off foot)
    heel: float
    bounces: tuple[Impact, ...]
    impact: Impact
    planned: Planned

    @property
    def stance_time(self) -> float:
        return self.liftoff_time - self.start_time

    @property
    def flight_time(self) -> float:
        return self.touchdown_time - self.liftoff_time

    @property
    def min_clearance(self) -> tuple[str, float]:
        name = min(self.clearance, key=self.clearance.__getitem__)
        return name, self.clearance[name]

    @property
    def cleared(self) -> bool:
        return self.min_clearance[1] > 0.0

    @property
    def landed(self) -> bool:
        """Touched down with the heel beyond the obstacle's far edge."""
        return self.landing_x - self.heel >= self.obstacle.far_edge_x

    def differences(self) -> dict[str, float]:
        """Simulated minus planned."""
        p = self.planned
        out = {"liftoff_time": self.stance_time - p.stance_time,
               "touchdown_time": self.flight_time - p.flight_time,
               "apex_rise": self.apex_rise - p.apex_rise,
               "foot_apex": self.foot_apex - p.foot_apex,
               "landing_x": self.landing_x - p.landing_x}
        for name, value in self.clearance.items():
            out[f"clearance_{name}"] = value - p.clearance[name]
        return out


@dataclass(frozen=True)
class Series:
    """The simulated motion, sampled about every SAMPLE_DT plus every event."""

    t: np.ndarray
    theta: np.ndarray
    theta_dot: np.ndarray
    foot: np.ndarray
    foot_angle: np.ndarray
    cog: np.ndarray
    grf: np.ndarray           # zero in flight
    phase: np.ndarray         # "stance" (foot pinned) or "flight"
    hop: np.ndarray


@dataclass(frozen=True)
class Simulation:
    robot: Robot
    start: str
    requested: int
    hops: tuple[Hop, ...]
    series: Series
    failure: str | None

    @property
    def ok(self) -> bool:
        """Every requested hop happened, cleared the obstacle and landed beyond it."""
        return (self.failure is None and len(self.hops) == self.requested
                and all(h.cleared and h.landed for h in self.hops))


# --- the phases of motion --------------------------------------------------------

@dataclass(frozen=True)
class _Chunk:
    t: np.ndarray
    theta: np.ndarray
    theta_dot: np.ndarray
    foot: np.ndarray
    foot_angle: np.ndarray
    grf: np.ndarray
    phase: str


def _pinned_motion(robot: Robot, sched: _Schedule, t: np.ndarray):
    """theta, theta', theta'' and GRF of the prescribed stance motion (foot flat)."""
    s, sd, sdd = sched.servo(t)
    th, thd, thdd = (v @ joints.THETA_FROM_SERVO.T for v in (s, sd, sdd))
    return th, thd, dyn.stance_grf(robot, th, thd, thdd)


def _grid(a: float, b: float, dt: float, extra: tuple[float, ...] = ()) -> np.ndarray:
    n = max(int(np.ceil((b - a) / dt)), 1)
    pts = np.concatenate([np.linspace(a, b, n + 1), [x for x in extra if a < x < b]])
    return np.unique(pts)


def _stance(robot: Robot, sched: _Schedule, t_a: float, foot_x: float) -> tuple[
        float | None, _Chunk]:
    """Pinned from t_a: the lift-off time (None if the foot never leaves) and samples.

    The foot leaves at the first downward crossing of GRF_y = 0 that goes
    below -GRF_TOL; the window ends with the flight command, after which the
    hold is static and the ground would keep pushing.
    """
    t_end = sched.flight_end
    grid = _grid(t_a, t_end, SCAN_DT, (sched.flight_start,))
    grf_y = _pinned_motion(robot, sched, grid)[2][:, 1]
    below = np.nonzero(grf_y < -GRF_TOL)[0]
    t_lo: float | None
    if not below.size:
        t_lo, stop = None, t_end
    elif below[0] == 0:
        t_lo = stop = t_a
    else:
        i = int(below[0])
        if grf_y[i - 1] > 0:
            t_lo = brentq(lambda t: _pinned_motion(robot, sched, np.array([t]))[2][0, 1],
                          grid[i - 1], grid[i], xtol=1e-12)
        else:
            t_lo = float(grid[i - 1])
        stop = t_lo
    t = _grid(t_a, stop, SAMPLE_DT, (sched.flight_start,)) if stop > t_a else np.array([t_a])
    th, thd, grf = _pinned_motion(robot, sched, t)
    foot = np.column_stack([np.full(len(t), foot_x), np.zeros(len(t))])
    return t_lo, _Chunk(t, th, thd, foot, np.zeros(len(t)), grf, "stance")


def _flight_theta(u: np.ndarray, s: np.ndarray, sd: np.ndarray):
    """theta and theta' from u = (theta3, X_F, Y_F, rates) and the servo commands."""
    u = np.asarray(u)
    theta = u[..., :1] + s @ R.T
    theta_dot = u[..., 3:4] + sd @ R.T
    return theta, theta_dot


def _rhs(robot: Robot, piece: _Piece) -> Callable[[float, np.ndarray], np.ndarray]:
    """u'' from S^T (D_f q'' + H_f q' + G_f) = 0 with q'' = S u'' + r''."""
    def f(t: float, y: np.ndarray) -> np.ndarray:
        s, sd, sdd = piece.states(t)
        theta, theta_dot = _flight_theta(y, s, sd)
        q_dot = np.concatenate([theta_dot, y[4:]])
        d = dyn.flight_mass(robot, theta)
        r_dd = np.concatenate([R @ sdd, np.zeros(2)])
        rhs = -S.T @ (d @ r_dd + dyn.flight_coriolis(robot, theta, theta_dot) @ q_dot
                      + dyn.flight_gravity(robot, theta))
        return np.concatenate([y[3:], np.linalg.solve(S.T @ d @ S, rhs)])
    return f


def _switch(robot: Robot, y: np.ndarray, t: float, before: _Piece, after: _Piece) -> np.ndarray:
    """New u' where the commanded joint rates jump: S^T D_f q' is continuous.

    The servo impulse acts only along the joints, and S^T B = 0, so the
    momentum conjugate to the free coordinates u does not jump.
    """
    s, sd0, _ = before.states(t)
    _, sd1, _ = after.states(t)
    if np.allclose(sd0, sd1, rtol=0.0, atol=1e-12):
        return y
    theta, _ = _flight_theta(y, s, sd0)
    d = dyn.flight_mass(robot, theta)
    dr = np.concatenate([R @ (sd0 - sd1), np.zeros(2)])
    out = y.copy()
    out[3:] += np.linalg.solve(S.T @ d @ S, S.T @ d @ dr)
    return out


TOUCHDOWN_TIE = 1e-7   # m: foot height that counts as down where a command ends


def _touchdown_event(t: float, y: np.ndarray) -> float:
    return float(y[2])


_touchdown_event.terminal = True    # type: ignore[attr-defined]
_touchdown_event.direction = -1.0   # type: ignore[attr-defined]


def _flight_chunk(robot: Robot, piece: _Piece, t: np.ndarray, y: np.ndarray) -> _Chunk:
    s, sd, _ = piece.states(t)
    theta, theta_dot = _flight_theta(y, s, sd)
    return _Chunk(t, theta, theta_dot, y[:, 1:3], joints.foot_angle(theta, s),
                  np.zeros((len(t), 2)), "flight")


def _flight(robot: Robot, sched: _Schedule, t_lo: float, y0: np.ndarray) -> tuple[
        float | None, np.ndarray, list[_Chunk]]:
    """Integrate the free coordinates from lift-off to touchdown.

    Returns the touchdown time (None after MAX_FLIGHT), the state u there and
    the samples. Segments break where the command changes piece.
    """
    t_max = t_lo + MAX_FLIGHT
    cuts = sorted({t_lo + TOUCHDOWN_GUARD, t_max}
                  | {b for b in (sched.flight_start, sched.flight_end) if t_lo < b < t_max})
    chunks: list[_Chunk] = []
    y, a = np.asarray(y0, float), t_lo
    piece = sched.piece_at(t_lo)
    for b in cuts:
        guard = b <= t_lo + TOUCHDOWN_GUARD
        sol = solve_ivp(_rhs(robot, piece), (a, b), y, method="DOP853", rtol=RTOL, atol=ATOL,
                        dense_output=True, events=None if guard else _touchdown_event)
        t_stop = float(sol.t[-1])
        t = _grid(a, t_stop, SAMPLE_DT)
        chunks.append(_flight_chunk(robot, piece, t, sol.sol(t).T))
        y = sol.y[:, -1]
        if sol.status == 1:
            return t_stop, y, chunks
        if guard and y[2] <= 0.0:
            # The foot came back within the guard: a contact that never really opened.
            return t_stop, y, chunks
        if b >= t_max:
            return None, y, chunks
        if y[2] <= TOUCHDOWN_TIE and y[5] < 0.0:
            # A plan lands as its flight command ends: the foot is down (to the
            # integrator's tolerance) before the hold could start.
            return b, y, chunks
        nxt = sched.piece_at(b)
        y = _switch(robot, y, b, piece, nxt)
        piece, a = nxt, b
    return None, y, chunks


def _impact(robot: Robot, sched_before: _Schedule, sched_after: _Schedule, t: float,
            y: np.ndarray) -> Impact:
    """Eqs 30-32 at the touchdown, then the servos impose the stance command."""
    s, sd, _ = sched_before.servo_left(t)
    theta, theta_dot = _flight_theta(y, s, sd)
    q = np.concatenate([theta, y[1:3]])
    qd_minus = np.concatenate([theta_dot, y[4:6]])
    qd_plus = dyn.impact(robot, theta, qd_minus)
    e_minus = float(dyn.flight_energy(robot, q, qd_minus))
    e_plus = float(dyn.flight_energy(robot, q, qd_plus))
    c, cd, _ = sched_after.servo(np.array([t]))
    th_cmd, thd_cmd = joints.THETA_FROM_SERVO @ c[0], joints.THETA_FROM_SERVO @ cd[0]
    return Impact(time=t, q=tuple(float(v) for v in q),
                  q_dot_before=tuple(float(v) for v in qd_minus),
                  q_dot_after=tuple(float(v) for v in qd_plus), energy_before=e_minus,
                  energy_lost=e_minus - e_plus,
                  foot_velocity_before=(float(y[4]), float(y[5])),
                  foot_velocity_after=(float(qd_plus[3]), float(qd_plus[4])),
                  foot_angle=float(theta[0] - s[0]),
                  theta_jump=tuple(float(v) for v in th_cmd - theta),  # type: ignore[arg-type]
                  rate_jump=tuple(float(v) for v in thd_cmd - qd_plus[:3]))  # type: ignore[arg-type]

# --- the hops -----------------------------------------------------------------------

def _hop(robot: Robot, index: int, first: str, sched: _Schedule, t_lo: float,
         t_td: float, takeoff_x: float, y_td: np.ndarray, flight_chunks: list[_Chunk],
         bounces: list[Impact], impact: Impact,
         obstacle: chk.Obstacle, planned: Planned) -> Hop:
    # Clearance over the flight from the final lift-off, as the plan's checks
    # count it; x from the take-off foot.
    fl_theta = np.concatenate([c.theta for c in flight_chunks])
    fl_foot = np.concatenate([c.foot for c in flight_chunks])
    segs = chk.body_segments(robot, fl_theta, fl_foot - np.array([takeoff_x, 0.0]),
                             np.concatenate([c.foot_angle for c in flight_chunks]))
    clearance = {n: float(chk.segment_clearance(a, b, obstacle).min())
                 for n, (a, b) in segs.items()}
    cog_y = fl_foot[:, 1] + kin.cog(robot, fl_theta)[:, 1]
    return Hop(index=index, first_phase=first, start_time=sched.start, liftoff_time=t_lo,
               touchdown_time=t_td, takeoff_x=takeoff_x,
               landing_x=float(y_td[1] - takeoff_x), apex_rise=float(cog_y.max() - cog_y[0]),
               foot_apex=float(fl_foot[:, 1].max()), clearance=clearance, obstacle=obstacle,
               heel=robot.heel, bounces=tuple(bounces), impact=impact, planned=planned)


def simulate_plan(plan: PlanFile, hops: int = 3, start: str = "cycle") -> Simulation:
    """Run ``hops`` consecutive hops of a plan.

    ``start="cycle"`` begins where the plan's samples do, at the stance after
    an impact (the stance command at its start, foot at x = 0); ``"launch"``
    begins at rest in the standing posture with the launch phase. Every hop
    after the first starts at the touchdown the simulation detects.
    """
    if start not in ("cycle", "launch"):
        raise SimulationInputError(f"start must be 'cycle' or 'launch', got {start!r}")
    if hops < 1:
        raise SimulationInputError(f"number of hops must be >= 1, got {hops}")
    robot = plan.robot
    obstacle = plan.obstacle.box
    phases = {p.name: p.servo for p in plan.phases}
    ref = plan.reference
    cycle = Planned(ref.stance_time, ref.flight_time, ref.apex_rise, ref.foot_apex,
                    ref.landing_x, dict(ref.clearance))
    launch_time = ref.launch_time
    t, foot_x = 0.0, 0.0
    done: list[Hop] = []
    series: list[tuple[_Chunk, int]] = []
    failure: str | None = None
    for k in range(hops):
        first = "launch" if start == "launch" and k == 0 else "stance"
        sched = _Schedule(t, phases[first], phases["flight"])
        planned = cycle if first == "stance" else Planned(
            launch_time, cycle.flight_time, cycle.apex_rise, cycle.foot_apex,
            cycle.landing_x, cycle.clearance)
        chunks: list[_Chunk] = []
        bounces: list[Impact] = []
        t_a = t
        while True:
            t_lo, pinned = _stance(robot, sched, t_a, foot_x)
            chunks.append(pinned)
            if t_lo is None:
                failure = (f"hop {k + 1}: the foot never leaves the ground "
                           f"(GRF_y > 0 to the end of the flight command)")
                break
            th, thd = pinned.theta[-1], pinned.theta_dot[-1]
            t_td, y, flying = _flight(robot, sched, t_lo, np.array(
                [th[2], foot_x, 0.0, thd[2], 0.0, 0.0]))
            chunks.extend(flying)
            if t_td is None:
                failure = f"hop {k + 1}: no touchdown within {MAX_FLIGHT} s of the lift-off"
                break
            if t_td < sched.flight_start:
                # The foot came down while the stance command still runs.
                bounces.append(_impact(robot, sched, sched, t_td, y))
                t_a, foot_x = t_td, float(y[1])
                if len(bounces) > MAX_BOUNCES:
                    failure = f"hop {k + 1}: contact chatter ({len(bounces)} bounces)"
                    break
                continue
            nxt = _Schedule(t_td, phases["stance"], phases["flight"])
            impact = _impact(robot, sched, nxt, t_td, y)
            done.append(_hop(robot, k, first, sched, t_lo, t_td, foot_x, y, flying,
                             bounces, impact, obstacle, planned))
            t, foot_x = t_td, float(y[1])
            break
        series.extend((c, k) for c in chunks)
        if failure:
            break
    return Simulation(robot=robot, start=start, requested=hops, hops=tuple(done),
                      series=_series(robot, series), failure=failure)


def _series(robot: Robot, chunks: list[tuple[_Chunk, int]]) -> Series:
    def cat(name: str) -> np.ndarray:
        return np.concatenate([getattr(c, name) for c, _ in chunks])

    theta, foot = cat("theta"), cat("foot")
    return Series(t=cat("t"), theta=theta, theta_dot=cat("theta_dot"), foot=foot,
                  foot_angle=cat("foot_angle"), cog=foot + kin.cog(robot, theta),
                  grf=cat("grf"),
                  phase=np.concatenate([np.full(len(c.t), c.phase) for c, _ in chunks]),
                  hop=np.concatenate([np.full(len(c.t), k) for c, k in chunks]))


# --- output -------------------------------------------------------------------------

def _impact_dict(i: Impact) -> dict[str, Any]:
    return {"time": i.time, "q": list(i.q), "q_dot_before": list(i.q_dot_before),
            "q_dot_after": list(i.q_dot_after), "energy_before": i.energy_before,
            "energy_lost": i.energy_lost,
            "foot_velocity_before": list(i.foot_velocity_before),
            "foot_velocity_after": list(i.foot_velocity_after), "foot_angle": i.foot_angle,
            "theta_jump": list(i.theta_jump), "rate_jump": list(i.rate_jump)}


def result_to_dict(result: Simulation) -> dict[str, Any]:
    """The simulation as JSON-ready data (``hopbot simulate -o``)."""
    s = result.series
    hops = []
    for h in result.hops:
        p = h.planned
        hops.append({
            "index": h.index, "first_phase": h.first_phase, "start_time": h.start_time,
            "liftoff_time": h.liftoff_time, "touchdown_time": h.touchdown_time,
            "stance_time": h.stance_time, "flight_time": h.flight_time,
            "takeoff_x": h.takeoff_x, "landing_x": h.landing_x, "apex_rise": h.apex_rise,
            "foot_apex": h.foot_apex, "clearance": h.clearance, "cleared": h.cleared,
            "landed": h.landed, "bounces": [_impact_dict(b) for b in h.bounces],
            "impact": _impact_dict(h.impact),
            "planned": {"stance_time": p.stance_time, "flight_time": p.flight_time,
                        "apex_rise": p.apex_rise, "foot_apex": p.foot_apex,
                        "landing_x": p.landing_x, "clearance": p.clearance},
            "differences": h.differences()})
    return {"format": "hopbot-simulation", "version": 1, "start": result.start,
            "requested": result.requested, "ok": result.ok, "failure": result.failure,
            "hops": hops,
            "series": {"t": s.t.tolist(), "theta": s.theta.tolist(),
                       "theta_dot": s.theta_dot.tolist(), "foot": s.foot.tolist(),
                       "foot_angle": s.foot_angle.tolist(), "cog": s.cog.tolist(),
                       "grf": s.grf.tolist(), "phase": s.phase.tolist(),
                       "hop": s.hop.tolist()}}


def write_result(result: Simulation, path: str | Path) -> None:
    Path(path).write_text(json.dumps(result_to_dict(result)))


def summary(result: Simulation) -> str:
    """A short human summary: per hop, simulated against planned."""
    lines = [f"forward simulation, {len(result.hops)} of {result.requested} hop(s) "
             f"from the {result.start} start (ideal servos)"]
    for h in result.hops:
        p, d = h.planned, h.differences()
        name, clear = h.min_clearance
        lines += [
            f"hop {h.index + 1} ({h.first_phase}):",
            f"  lift-off {h.stance_time * 1e3:8.2f} ms after the {h.first_phase} start, "
            f"plan {p.stance_time * 1e3:8.2f} ms ({d['liftoff_time'] * 1e3:+.3f} ms)",
            f"  flight   {h.flight_time * 1e3:8.2f} ms, "
            f"plan {p.flight_time * 1e3:8.2f} ms ({d['touchdown_time'] * 1e3:+.3f} ms)",
            f"  COG apex rise {h.apex_rise * 1e3:.2f} mm ({d['apex_rise'] * 1e3:+.3f}), "
            f"foot apex {h.foot_apex * 1e3:.2f} mm ({d['foot_apex'] * 1e3:+.3f}), "
            f"landing x {h.landing_x:.4f} m ({d['landing_x'] * 1e3:+.3f} mm)",
            f"  min clearance {clear * 1e3:.2f} mm ({name}), plan "
            f"{p.clearance[name] * 1e3:.2f} mm; " + ", ".join(
                f"{n} {v * 1e3:.2f}" for n, v in h.clearance.items()),
            f"  impact: {h.impact.energy_lost * 1e3:.2f} mJ lost, foot angle "
            f"{h.impact.foot_angle:+.2e} rad, servo jump |dtheta'| "
            f"{np.abs(h.impact.rate_jump).max():.2e} rad/s"
            + (f"; {len(h.bounces)} bounce(s) in stance" if h.bounces else ""),
            f"  {'clears' if h.cleared else 'HITS'} the obstacle, "
            f"{'lands beyond it' if h.landed else 'does NOT land beyond it'}"]
    if result.failure:
        lines.append(f"failed: {result.failure}")
    lines.append("all hops clear the obstacle and land" if result.ok
                 else "NOT every hop clears the obstacle and lands")
    return "\n".join(lines)
