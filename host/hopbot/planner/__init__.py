"""The planner: robot and obstacle in, a checked plan out.

The default, the hop-to-rest cycle through the servo model: hoprest.py (the
NLP, CasADi + IPOPT) and hoprest_plan.py (its plan, prediction and checks,
``plan_cycle``). The paper's steady cycle: ``plan_hop`` (planner.py,
paper.py) built on posture, flight and stance, checked by plan.py and
checks.py. The steady-cycle names are re-exported here, loaded on first use:
the table and sim packages import checks.py alone and should not pay for
the planners' imports.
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
