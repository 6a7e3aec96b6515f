"""The planner: robot and obstacle in, a checked hop cycle (:class:`Plan`) out.

``plan_hop`` (planner.py) picks a method (paper.py, optimal.py); both build
on posture, flight and stance, and plan.py checks the result (checks.py).
limits.py searches the highest obstacle. The names callers use are
re-exported here, loaded on first use: the table and sim packages import
checks.py alone and should not pay for the optimizer's scipy imports.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from hopbot.planner.planner import (
        PAPER_TOUCHDOWN,
        Plan,
        PlanError,
        PlanOptions,
        evaluate_checks,
        plan_hop,
        stand_posture,
    )

__all__ = ["PAPER_TOUCHDOWN", "Plan", "PlanError", "PlanOptions", "evaluate_checks",
           "plan_hop", "stand_posture"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        return getattr(importlib.import_module("hopbot.planner.planner"), name)
    raise AttributeError(f"module 'hopbot.planner' has no attribute {name!r}")
