"""The steady-cycle planner: robot and obstacle in, a checked hop cycle out.

``paper`` follows the paper literally: the COG rises H_o + margin (eq 15),
the landing is the nearest one past the obstacle, the take-off posture is
the eq 13 optimum at the resulting jumping angle, the flight uses the
quintic plus the foot-lift correction of eqs 25-28, and the stance time
comes from eq 36 (or, without a root, the time that comes closest to it).
Violated limits are reported, not repaired. The steady cycle needs attitude
feedback the robot lacks (docs/hop-to-rest.md); the default method is the
hop-to-rest cycle through the servo model (hoprest.py, hoprest_plan.py).
"""

from __future__ import annotations

from hopbot.model.robot import Robot
from hopbot.planner.paper import plan_paper
from hopbot.planner.plan import (
    PAPER_TOUCHDOWN,
    Plan,
    PlanError,
    PlanOptions,
    evaluate_checks,
    stand_posture,
)

__all__ = ["PAPER_TOUCHDOWN", "Plan", "PlanError", "PlanOptions", "evaluate_checks",
           "plan_hop", "stand_posture"]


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
    return plan_paper(robot, height, length, options)
