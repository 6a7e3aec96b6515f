"""Servo-aware commands: a plan rewritten so a position servo delivers it.

An open-loop plan commands the servo angle it wants the joint to have. A
hobby servo (model/servo.py, the one law) makes torque only from its
position error, sees a new command only every frame (50 Hz), once the pulse
has ended, loses torque to its back-EMF as it turns and to its gears'
friction, and must accelerate its rotor. The plan's torques then come late
and short, and at the planner's limits (peak servo use ~0.97 for the default
hop) the joints fall behind (docs/closed-loop.md). This module rewrites a
plan's ``phases`` (and its stand and hold postures) so that each commanded
angle is the law inverted (``servo.target_for``),

    c(t) = s + (tau + J s'' + b s' + F sign(s')) / kp + sign(.) deadband

at t + lead, with s the planned servo angle, tau = -Gamma the planned servo
torque on its joint (the paper's Gamma acts as B_s Gamma, so the servos' own
joint torques are -Gamma), and ``lead`` the delay the frame sampling and the
pulse measurement add (about half a frame plus a pulse). The torque comes
from the plan itself: in stance and launch from eq 3 with the foot pinned
(dynamics.stance_torques), in flight from the plan's samples. Near a phase
end the shifted time runs into the next phase (launch -> flight -> stance
-> flight). Each polynomial piece is refitted as a sextic by least squares,
so the packer and the firmware are unchanged.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from types import MappingProxyType
from typing import Any

import numpy as np

from hopbot.model import dynamics as dyn
from hopbot.model import joints
from hopbot.model.servo import Servo, target_for
from hopbot.planfile import PlanFile
from hopbot.poly import Piecewise

FIT_NODES = 80


@dataclass(frozen=True)
class Compensation:
    lead: float = 0.0            # s (0 did best for the default plan: docs/closed-loop.md)
    torque: bool = True          # add the torque feedforward (else only the lead)
    torque_scale: float = 1.0    # fraction of tau / kp added
    # optional per phase ("launch", "flight", "stance"): per-joint scale and lead (s)
    phase_scale: tuple[tuple[str, tuple[float, float, float]], ...] = ()
    phase_lead: tuple[tuple[str, float], ...] = ()

    def scale_of(self, phase: str) -> np.ndarray:
        extra = dict(self.phase_scale).get(phase, (1.0, 1.0, 1.0))
        return self.torque_scale * np.asarray(extra, float)

    def lead_of(self, phase: str) -> float:
        return self.lead + dict(self.phase_lead).get(phase, 0.0)


class Reference:
    """Planned servo angle and servo torque of every phase, continued across phase ends."""

    def __init__(self, plan: PlanFile) -> None:
        self.robot = plan.robot
        self.phases = {ph.name: ph.servo for ph in plan.phases}
        s = plan.samples
        fly = s.flight
        self.flight_t = s.t[fly] - s.t[fly][0]
        self.flight_tau = -s.torque[fly]

    def _pinned_torque(self, ph: Piecewise, tau: np.ndarray) -> np.ndarray:
        sv, sd, sdd = ph.states(np.clip(tau, 0.0, ph.end))
        th, thd, thdd = (v @ joints.THETA_FROM_SERVO.T for v in (sv, sd, sdd))
        return -dyn.stance_torques(self.robot, th, thd, thdd)

    def at(self, name: str, tau: np.ndarray) -> tuple[np.ndarray, ...]:
        """(servo angle, rate, acceleration, servo torque) at local times tau of phase
        ``name``, (n, 3) each."""
        tau = np.asarray(tau, float)
        out = tuple(np.zeros((len(tau), 3)) for _ in range(4))
        ph = self.phases[name]
        inside = tau <= ph.end
        if inside.any():
            for k, v in enumerate(ph.states(tau[inside])):
                out[k][inside] = v
            if name == "flight":
                for j in range(3):
                    out[3][inside, j] = np.interp(tau[inside], self.flight_t,
                                                  self.flight_tau[:, j])
            else:
                out[3][inside] = self._pinned_torque(ph, tau[inside])
        if (~inside).any():
            nxt = "stance" if name == "flight" else "flight"
            for k, v in enumerate(self.at(nxt, tau[~inside] - ph.end)):
                out[k][~inside] = v
        return out


def compensate(plan: PlanFile, servo: Servo | None = None,
               comp: Compensation = Compensation()) -> PlanFile:
    """The plan with servo commands that carry the lead and the torque feedforward.

    Only the commands change (phases, stand, hold); the reference figures stay
    the plan's, and ``extra["servo_compensation"]`` records what was added.
    """
    robot = plan.robot
    servo = servo or robot.servo
    ref = Reference(plan)

    def command(angle: np.ndarray, rate: np.ndarray, accel: np.ndarray, torque: np.ndarray,
                phase: str = "stance") -> np.ndarray:
        if not comp.torque:
            return angle
        ff = target_for(servo, angle, torque, rate, accel) - angle
        return angle + comp.scale_of(phase) * ff

    phases = []
    for ph in plan.phases:
        new = []
        for start, d in zip(ph.servo.starts, ph.servo.durations):
            x = 0.5 * float(d) * (1 - np.cos(np.linspace(0.0, np.pi, FIT_NODES)))
            c = command(*ref.at(ph.name, start + x + comp.lead_of(ph.name)), ph.name)
            v = x[:, None] ** np.arange(7)
            coef, *_ = np.linalg.lstsq(v, c, rcond=None)      # (7, 3)
            new.append(coef.T)
        phases.append(replace(ph, servo=Piecewise(np.array(new), ph.servo.durations)))
    static = -dyn.stance_torques(robot, np.asarray(plan.stand_theta), np.zeros(3), np.zeros(3))
    rest = np.zeros((1, 3))
    stand = command(np.asarray(plan.stand)[None], rest, rest, static[None], "launch")[0]
    hold_static = -dyn.stance_torques(robot, np.asarray(plan.hold_theta), np.zeros(3),
                                      np.zeros(3))
    hold = command(np.asarray(plan.hold)[None], rest, rest, hold_static[None])[0]
    record = {"lead": comp.lead, "torque": comp.torque, "torque_scale": comp.torque_scale,
              "kp": servo.kp, "deadband_us": servo.deadband_us, "damping": servo.damping,
              "friction": servo.friction, "rotor_inertia": servo.rotor_inertia,
              "phase_scale": dict(comp.phase_scale), "phase_lead": dict(comp.phase_lead)}
    return replace(plan, phases=tuple(phases), stand=_vec3(stand), hold=_vec3(hold),
                   extra=MappingProxyType({**plan.extra, "servo_compensation": record}))


def _vec3(v: np.ndarray) -> tuple[float, float, float]:
    a, b, c = (float(x) for x in v)
    return a, b, c


# --- tuning the compensation in the loop ----------------------------------------------

@dataclass(frozen=True)
class Tuning:
    """The compensation of the launch and flight tuned in the closed loop."""

    compensation: Compensation
    cost: float
    start_cost: float
    evaluations: int
    interrupted: bool = False    # Ctrl-C ended the search: the best compensation so far


def _first_hop_cost(plan: PlanFile, result: Any) -> float:
    """How far the loop's first flight is from the plan's (dimensionless).

    Angular momentum about the COG at lift-off (0.005 kg m^2/s), landing x
    (10 mm), foot angle at touchdown (0.02 rad), COG apex rise (5 mm) and a
    clearance below 4 mm (2 mm); a run without a flight of >= 80 ms costs 100,
    and extra short flights before it 5 each.
    """
    s = result.series
    big = [h for h in result.hops if h.flight_time > 0.08]
    if not big:
        return 100.0
    h = big[0]
    i = int(np.clip(np.searchsorted(s.t, h.liftoff_time), 3, len(s.t) - 4))
    j = min(int(np.searchsorted(s.t, h.touchdown_time)), len(s.t) - 1)
    rate = (s.theta[i + 3] - s.theta[i - 3]) / (s.t[i + 3] - s.t[i - 3])
    mu = float(dyn.angular_momentum_cog(result.robot, s.theta[i], rate))
    e = h.errors()
    mu_plan = _planned_momentum(plan)
    return float(((mu - mu_plan) / 0.005) ** 2 + (e["landing_x"] / 0.01) ** 2
                 + (s.foot_angle[j] / 0.02) ** 2 + (e["apex_rise"] / 0.005) ** 2
                 + (max(0.0, 0.004 - h.min_clearance) / 0.002) ** 2 + 5.0 * h.index)


def _planned_momentum(plan: PlanFile) -> float:
    """The flight's angular momentum about the COG: the method's value where it wrote
    one, else from the flight samples (it is constant over the flight, eq 19)."""
    if plan.flight is not None:
        return plan.flight.angular_momentum_cog
    s = plan.samples
    k = int(np.nonzero(s.flight)[0][0])
    return float(dyn.angular_momentum_cog(plan.robot, s.theta[k], s.theta_dot[k]))


def _tuned(x: np.ndarray) -> Compensation:
    return Compensation(phase_scale=(("launch", (float(x[0]), float(x[1]), float(x[2]))),
                                     ("flight", (float(x[4]), float(x[5]), float(x[6])))),
                        phase_lead=(("launch", float(x[3]) * 0.01),
                                    ("flight", float(x[7]) * 0.01)))


def tune_first_hop(plan: PlanFile, fw: Any, evaluations: int = 150,
                   servo: Servo | None = None,
                   on_evaluation: Callable[[float, float], None] | None = None) -> Tuning:
    """Per-joint feedforward scales and leads of launch and flight, by Nelder-Mead on the loop.

    Each evaluation runs the firmware in the loop for the launch and the
    first flight (sil.run_sil) and scores it with :func:`_first_hop_cost`;
    ``on_evaluation(cost, best cost so far)`` follows each (progress). Ctrl-C
    (KeyboardInterrupt) ends the search with the best compensation so far.
    """
    from scipy.optimize import minimize

    from hopbot.sim.sil import SilOptions, run_sil

    opts = SilOptions(hops=1, after=0.25, servo=servo)

    x0 = np.array([1.0, 1.0, 1.0, 0.0, 1.0, 1.0, 1.0, 0.0])
    seen: list[tuple[float, np.ndarray]] = []    # (cost, x) of every evaluation

    def cost(x: np.ndarray) -> float:
        c = _first_hop_cost(plan, run_sil(compensate(plan, servo, _tuned(x)), fw, opts))
        seen.append((c, np.array(x, float)))
        if on_evaluation is not None:
            on_evaluation(c, min(s[0] for s in seen))
        return c

    try:
        c0 = cost(x0)
        simplex = np.vstack([x0, x0 + 0.25 * np.eye(len(x0))])
        res = minimize(cost, x0, method="Nelder-Mead",
                       options={"maxfev": evaluations, "initial_simplex": simplex})
    except KeyboardInterrupt:
        if not seen:
            raise
        c_best, x_best = min(seen, key=lambda s: s[0])
        return Tuning(_tuned(x_best), c_best, seen[0][0], len(seen), interrupted=True)
    best = res.x if res.fun <= c0 else x0
    return Tuning(_tuned(best), float(min(res.fun, c0)), c0, int(res.nfev) + 1)
