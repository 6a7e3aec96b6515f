"""Benchmarks for `make bench`: planning (hop-to-rest and paper) and the forward simulation.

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
from hopbot.planner import hoprest as hr
from hopbot.planner.hoprest_plan import CycleOptions, plan_cycle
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
    # The hop-to-rest cycle of the default robot (the S777 at 50 Hz): from the stored
    # seed (what `hopbot plan` does), a neighbouring obstacle from the same seed, and
    # every stage from scratch (`--cold`, minutes: once); then the margin objective.
    cases = [("hop-to-rest plan, warm from the stored seed, 10 x 10 mm",
              hr.Obstacle(), CycleOptions(), max(1, args.repeat // 3)),
             ("hop-to-rest plan, warm from the stored seed, 12 x 10 mm",
              hr.Obstacle(0.012, 0.01), CycleOptions(), max(1, args.repeat // 3)),
             ("hop-to-rest plan, cold (every stage), 10 x 10 mm",
              hr.Obstacle(), CycleOptions(cold=True), 1),
             # the most-margin plan of a servo that hops, from its own stored seed
             ("most-margin plan, 2 x S777 at 330 Hz, warm from its stored seed",
              hr.Obstacle(), CycleOptions(servo_scale=2.0, frame_rate=330.0,
                                          objective="margin"), 1)]
    for name, obstacle, opts, repeat in cases:
        rows.append(_row(name, _times(lambda: plan_cycle(robot, obstacle, opts), repeat)))
    rows.append(_row("plan (paper), 0.01 x 0.01 m",
                     _times(lambda: plan_hop(robot, 0.01, 0.01, PlanOptions()), args.repeat)))
    plan = planfile.plan_file(plan_hop(robot, 0.01, 0.01, PlanOptions()))
    rows.append(_row("simulate 3 hops (paper plan)",
                     _times(lambda: simulate_plan(plan, hops=3), args.repeat)))
    print(f"Python {platform.python_version()}, {platform.machine()}, "
          f"{platform.processor() or 'cpu'}\n")
    print("| benchmark | runs | median (ms) | min - max (ms) |\n| --- | --- | --- | --- |")
    print("\n".join(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
