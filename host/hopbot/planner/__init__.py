"""The planner: robot and obstacle in, a checked hop cycle (:class:`Plan`) out.

``plan_hop`` (planner.py) picks a method (paper.py, optimal.py); both build
on posture, flight and stance, and plan.py checks the result (checks.py).
limits.py searches the highest obstacle. Re-exported here: what callers use.
"""

from hopbot.planner.planner import (PAPER_TOUCHDOWN, Plan, PlanError, PlanOptions,
                                    evaluate_checks, plan_hop, stand_posture)

__all__ = ["PAPER_TOUCHDOWN", "Plan", "PlanError", "PlanOptions", "evaluate_checks",
           "plan_hop", "stand_posture"]
