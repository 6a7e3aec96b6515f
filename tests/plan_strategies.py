"""Hypothesis strategies: random valid plan JSON objects (phases within joint ranges)."""

from __future__ import annotations

from typing import Any

import numpy as np
from hypothesis import strategies as st

from hopbot.model import JOINTS, load_robot


def _poly(rng: np.random.Generator, duration: float, lo: float, hi: float) -> list[float]:
    """Degree-6 polynomial in t that stays in [lo, hi] over [0, duration].

    In normalized time u = t / duration the non-constant coefficients sum
    (in absolute value) to at most 0.8 of the half range, so the angle
    stays inside the range for u in [0, 1].
    """
    mid, half = (lo + hi) / 2, (hi - lo) / 2
    w = rng.normal(size=6)
    c = [mid + rng.uniform(-0.1, 0.1) * half]
    c += list(0.8 * half * rng.uniform(0.2, 1.0) * w / np.abs(w).sum())
    return [float(ci / duration ** i) for i, ci in enumerate(c)]


@st.composite
def plans(draw: st.DrawFn) -> dict[str, Any]:
    seed = draw(st.integers(0, 2 ** 32 - 1))
    rng = np.random.default_rng(seed)
    robot = load_robot().to_dict()
    ranges = [(robot["joints"][j]["min"], robot["joints"][j]["max"]) for j in JOINTS]
    cal = {}
    for j, (lo, hi) in zip(JOINTS, ranges):
        cal[j] = {"neutral_us": float(rng.uniform(1460, 1540)),
                  "us_per_rad": float(rng.uniform(300, 450)),
                  "direction": int(rng.choice([-1, 1])),
                  "zero_angle": float((lo + hi) / 2 + rng.uniform(-0.2, 0.2)),
                  # Often narrower than the motion, so the firmware's clamp acts.
                  "min_us": float(rng.uniform(1100, 1450)),
                  "max_us": float(rng.uniform(1550, 1900))}
    robot["calibration"] = cal
    phases = []
    for name, ends, (dlo, dhi) in (("launch", "time", (0.15, 0.4)),
                                   ("flight", "touchdown", (0.1, 0.35)),
                                   ("stance", "time", (0.1, 0.3))):
        d = float(rng.uniform(dlo, dhi))
        phases.append({"name": name, "duration": d, "ends_on": ends,
                       "servo_coeffs": [_poly(rng, d, lo, hi) for lo, hi in ranges]})
    posture = lambda: [float(rng.uniform(lo, hi)) for lo, hi in ranges]  # noqa: E731
    # The packer reads only the commands; the samples are a placeholder cycle.
    n = 4
    samples = {"t": [0.0, 0.1, 0.2, 0.3], "phase": ["stance"] * 2 + ["flight"] * 2,
               **{k: [[0.0] * m] * n for k, m in (("theta", 3), ("theta_dot", 3),
                                                  ("theta_ddot", 3), ("servo", 3),
                                                  ("foot", 2), ("cog", 2), ("torque", 3),
                                                  ("grf", 2))}}
    return {"format": "hopbot-plan", "version": 1, "method": "random", "robot": robot,
            "obstacle": {"height": 0.01, "length": 0.01, "near_edge_x": 0.1, "margin": 0.005},
            "phases": phases, "hold": {"servo": posture()}, "stand": {"servo": posture()},
            "samples": samples, "checks": []}


frame_rates = st.sampled_from([50.0, 60.0, 100.0, 200.0, 330.0])
