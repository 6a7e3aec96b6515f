"""The highest obstacle a robot can hop over within its limits.

A search over feasible plans of the default (``optimal``) planner: the
height doubles from a start value while plans exist, then bisects between
the highest feasible and the lowest infeasible height. Each plan starts the
optimizer from the previous feasible solution (continuation in height),
which is both faster and more reliable than a cold start. The limit that
binds is the worst failed check of the lowest infeasible height.

Ctrl-C (KeyboardInterrupt) ends the search early: the result then holds
what was found so far (``Limit.interrupted``).

The search takes feasibility as monotone in height and trusts a local
optimizer: the height it finds is a proven lower bound (a checked plan
exists there), not a proof that nothing higher is possible.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

from hopbot.model.robot import Robot
from hopbot.planner.planner import Plan, PlanError, PlanOptions, plan_hop

MAX_HEIGHT = 0.5


@dataclass(frozen=True)
class Attempt:
    height: float
    feasible: bool
    detail: str     # peak servo use, or why no plan exists


@dataclass(frozen=True)
class Limit:
    height: float | None        # highest height with a plan that passes every check
    upper: float | None         # lowest height tried without one
    binding: str                # the limit broken at ``upper``
    plan: Plan | None
    attempts: tuple[Attempt, ...]
    interrupted: bool = False   # Ctrl-C ended the search: the figures are those so far


def highest_obstacle(robot: Robot, length: float = 0.01,
                     options: PlanOptions = PlanOptions(), start: float = 0.01,
                     tolerance: float = 0.002,
                     on_attempt: Callable[[Attempt], None] | None = None) -> Limit:
    """Search the highest feasible obstacle of ``length`` (m) to ``tolerance`` (m).

    ``on_attempt`` is called after each plan (progress display).
    """
    if options.method != "optimal":
        raise ValueError("the limit search needs the optimal planner (--method optimal)")
    if not 0 < start <= MAX_HEIGHT or not tolerance > 0:
        raise ValueError(f"start must be in (0, {MAX_HEIGHT}] m and tolerance positive")
    attempts: list[Attempt] = []
    best: Plan | None = None
    fail: tuple[float, str] | None = None

    def attempt(height: float) -> bool:
        nonlocal best, fail
        opts = options if best is None else replace(
            options, seed=tuple(best.choices["solution"]))
        try:
            plan = plan_hop(robot, height, length, opts)
        except PlanError as exc:
            attempts.append(Attempt(height, False, str(exc)))
            if fail is None or height < fail[0]:
                fail = (height, str(exc))
        else:
            attempts.append(Attempt(height, True,
                                    f"peak servo use {plan.choices['peak_servo_use']:.3f}"))
            best = plan
        if on_attempt is not None:
            on_attempt(attempts[-1])
        return attempts[-1].feasible

    low, high = 0.0, None
    height = start
    interrupted = False
    try:
        while height <= MAX_HEIGHT:
            if not attempt(height):
                high = height
                break
            low, height = height, 2 * height
        if high is None:
            high = MAX_HEIGHT
        while high - low > tolerance:
            mid = 0.5 * (low + high)
            if attempt(mid):
                low = mid
            else:
                high = mid
    except KeyboardInterrupt:
        interrupted = True
    binding = fail[1] if fail else f"none found up to {MAX_HEIGHT} m"
    return Limit(height=low if best is not None else None,
                 upper=fail[0] if fail else None, binding=binding, plan=best,
                 attempts=tuple(attempts), interrupted=interrupted)
