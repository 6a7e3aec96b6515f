"""Benchmarks for `make bench`: a full plan and the forward simulation.

Run ``python -m hopbot.bench [--repeat N]``; it prints a markdown table of
median and spread (min-max) of wall time over repeated runs in one process,
for docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time
from typing import Callable

from hopbot import planfile
from hopbot.model.robot import load_robot
from hopbot.planner.planner import PlanOptions, plan_hop
from hopbot.sim.simulate import simulate_plan


def _times(fn: Callable[[], object], repeat: int) -> list[float]:
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def _row(name: str, times: list[float]) -> str:
    return (f"| {name} | {len(times)} | {statistics.median(times) * 1000:.1f} | "
            f"{min(times) * 1000:.1f} - {max(times) * 1000:.1f} |")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeat", type=int, default=9)
    args = parser.parse_args(argv)
    robot = load_robot()
    rows = []
    cases = [("plan (optimal, warm start from the stored nominal cycle)", PlanOptions(),
              args.repeat),
             ("plan (optimal, cold start from the rule-based seed)",
              PlanOptions(warm_start=False), max(1, args.repeat // 3)),
             ("plan (paper)", PlanOptions(method="paper"), args.repeat)]
    for name, opts, repeat in cases:
        rows.append(_row(f"{name}, 0.01 x 0.01 m",
                         _times(lambda: plan_hop(robot, 0.01, 0.01, opts), repeat)))
    plan = planfile.plan_file(plan_hop(robot, 0.01, 0.01, PlanOptions()))
    rows.append(_row("simulate 3 hops (optimal plan)",
                     _times(lambda: simulate_plan(plan, hops=3), args.repeat)))
    print(f"Python {platform.python_version()}, {platform.machine()}, "
          f"{platform.processor() or 'cpu'}\n")
    print("| benchmark | runs | median (ms) | min - max (ms) |\n| --- | --- | --- | --- |")
    print("\n".join(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
