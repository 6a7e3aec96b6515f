"""A steady-cycle plan and its options (the paper method).

``PlanOptions`` holds a user's choices, ``Plan`` the result (postures,
phases, checks), ``PlanError`` a failure that names the binding limit. The
rest are the pieces both methods build a plan from: the standing posture,
the states at the phase boundaries, the obstacle's placement and the
evaluation of every limit of docs/design.md.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from hopbot.model import kinematics as kin
from hopbot.model.robot import Robot
from hopbot.planner import checks as chk
from hopbot.planner.flight import Flight
from hopbot.planner.posture import Interpretation, Posture
from hopbot.planner.stance import Stance

PAPER_TOUCHDOWN = (1.35, 2.15, 1.40)
# The paper's take-off posture (its Fig 7 optimum), for the paper's own scenario.
PAPER_TAKEOFF = (1.01, 1.74, float(np.pi / 2))


class PlanError(ValueError):
    """No plan within the limits; the message names the binding limit.

    ``plan`` holds the best plan found, when there is one, so a caller can
    still write it out for inspection.
    """

    def __init__(self, message: str, plan: "Plan | None" = None) -> None:
        super().__init__(message)
        self.plan = plan


@dataclass(frozen=True)
class PlanOptions:
    """The paper method's choices (the hop-to-rest cycle has its own: hoprest_plan)."""

    method: str = "paper"
    touchdown: tuple[float, float, float] = PAPER_TOUCHDOWN
    # a given take-off posture (absolute angles, rad) instead of eq 13's; its jumping
    # angle then fixes the landing (the paper's own scenario, docs/reproduction.md)
    takeoff: tuple[float, float, float] | None = None
    takeoff_band: float = 0.10     # eq 13: theta3 within this of pi/2
    k: tuple[float, float, float, float] = (0.0, 0.2, 0.0, 0.0)
    margin: float = 0.005
    interpretation: Interpretation = Interpretation()
    obstacle_distance: float | None = None

    def __post_init__(self) -> None:
        if self.method != "paper":
            raise ValueError(f"method must be 'paper' (the steady cycle; the hop-to-rest "
                             f"cycle is planned by hoprest_plan.plan_cycle), got {self.method!r}")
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


def stand_posture(robot: Robot, touchdown: np.ndarray) -> np.ndarray:
    """The touchdown shape rotated about the ankle until the COG is over it (rest)."""
    return np.asarray(touchdown) + (np.pi / 2 - kin.jumping_angle(robot, np.asarray(touchdown)))


def takeoff_state(robot: Robot, flight: Flight):
    th = np.asarray(flight.spec.takeoff)
    return th, flight.theta_dot[0], flight.theta_ddot[0]


def rest_state(theta: np.ndarray):
    return np.asarray(theta, float), np.zeros(3), np.zeros(3)


def centred_obstacle(robot: Robot, height: float, length: float, landing_x: float,
                      opts: PlanOptions) -> chk.Obstacle:
    """The given obstacle, or (auto) one centred between take-off toe and landing heel."""
    if opts.obstacle_distance is not None:
        return chk.Obstacle(height, length, opts.obstacle_distance)
    mid = 0.5 * (robot.toe + landing_x - robot.heel)
    return chk.Obstacle(height, length, mid - 0.5 * length)


def evaluate_checks(robot: Robot, obstacle: chk.Obstacle, flight: Flight, stance: Stance,
                    launch: Stance, margin: float) -> tuple[chk.Check, ...]:
    """All limits of a plan: stance, launch and flight servo use, contact, clearance;
    for a servo whose limit is the line also its torque-speed line (checks.line_checks)."""
    line = robot.servo.limit == "line"
    out: list[chk.Check] = []
    t_s = stance.t
    t_f = stance.duration + flight.t
    for name, ph, t in (("", stance, t_s), ("launch_", launch, launch.t)):
        for c in chk.servo_checks(robot, t, ph.servo, ph.servo_dot, ph.torque):
            out.append(replace(c, name=f"{name}stance_{c.name}"))
        if line:
            for c in chk.line_checks(robot, t, ph.servo_dot, ph.torque):
                out.append(replace(c, name=f"{name}stance_{c.name}"))
        out.extend(chk.contact_checks(robot, t[:-1], ph.grf[:-1], ph.torque[:-1, 0],
                                      prefix=f"{name}stance_"))
    for c in chk.servo_checks(robot, t_f, flight.servo, flight.servo_dot, flight.torque):
        out.append(replace(c, name=f"flight_{c.name}"))
    if line:
        for c in chk.line_checks(robot, t_f, flight.servo_dot, flight.torque):
            out.append(replace(c, name=f"flight_{c.name}"))
    out.extend(chk.clearance_checks(robot, t_f, flight.theta, flight.foot, flight.foot_angle,
                                    obstacle, margin))
    out.extend(chk.footing_checks(robot, obstacle, flight.landing_x, margin))
    out.append(chk.Check("flight_attitude", bool(abs(flight.theta3_error) < 1e-8),
                         abs(flight.theta3_error), 1e-8, float(t_f[-1])))
    return tuple(out)
