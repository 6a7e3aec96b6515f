"""Build the firmware and the simavr harness, run tables through them, make timelines,
and a hop-to-rest plan's own pulses to hold them against.

Shared by tests/test_firmware.py and tests/bench_firmware.py (and the plan pulses by
tests/test_pack.py and tests/test_sil_hoprest.py).
"""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hopbot.table import expect as fm
from hopbot.table import layout as L
from hopbot.table.codec import Table
from hopbot.table.elf import symbol_address

REPO = Path(__file__).resolve().parents[1]
FIRMWARE = REPO / "firmware"
TOOLS = ("avr-gcc", "avr-objcopy", "avr-nm", "avr-size", "cc", "make")


class ToolchainMissing(RuntimeError):
    pass


@dataclass(frozen=True)
class Firmware:
    elf: Path
    harness: Path
    table_addr: int
    phase_addr: int
    size_report: str


@dataclass(frozen=True)
class SimRun:
    pulses: np.ndarray      # (frames, 3) OC1A/B/C pin high time, nearest tick
    high_cycles: np.ndarray  # (frames, 3) the same in CPU cycles, as measured
    phase: np.ndarray       # (frames,) ctl_phase_id at each frame start
    work: np.ndarray        # (frames,) cycles of the frame computation
    frame_start: np.ndarray  # (frames,) cycle of each frame start
    summary: dict[str, str]
    returncode: int
    stderr: str


def build(build_dir: Path) -> Firmware:
    missing = [t for t in TOOLS if shutil.which(t) is None]
    if missing or not Path("/usr/include/simavr/sim_avr.h").exists():
        raise ToolchainMissing(f"firmware tools missing ({', '.join(missing) or 'libsimavr-dev'}): "
                               "run `make firmware-deps`")
    res = subprocess.run(["make", "-s", "-C", str(FIRMWARE), f"BUILD={build_dir}", "all",
                          "sim"], capture_output=True, text=True)
    if res.returncode:
        raise RuntimeError(f"firmware build failed:\n{res.stdout}\n{res.stderr}")
    elf = build_dir / "hopbot.elf"
    return Firmware(elf=elf, harness=build_dir / "harness",
                    table_addr=symbol_address(elf, "hb_table"),
                    phase_addr=symbol_address(elf, "ctl_phase_id") - 0x800000,
                    size_report=res.stdout)


def run(fw: Firmware, frames: int, table: bytes | None = None,
        timeline: fm.Timeline | None = None, wdrf: bool = False,
        expect_halt: bool = False) -> SimRun:
    with tempfile.TemporaryDirectory() as tmp:
        args = [str(fw.harness), str(fw.elf), "--frames", str(frames),
                "--watch", hex(fw.phase_addr), "--out", os.path.join(tmp, "frames.csv")]
        if table is not None:
            Path(tmp, "table.hbt").write_bytes(table)
            args += ["--table", os.path.join(tmp, "table.hbt"), "--table-addr",
                     hex(fw.table_addr)]
        if timeline is not None:
            Path(tmp, "contacts.txt").write_text(fm.format_timeline(timeline))
            args += ["--contacts", os.path.join(tmp, "contacts.txt")]
        if wdrf:
            args.append("--wdrf")
        if expect_halt:
            args.append("--expect-halt")
        res = subprocess.run(args, capture_output=True, text=True, timeout=120)
        summary = dict(item.split("=", 1) for line in res.stdout.splitlines()
                       for item in line.split() if "=" in item)
        csv = Path(tmp, "frames.csv")
        if csv.exists():
            data = np.loadtxt(csv, delimiter=",", skiprows=1, dtype=np.int64, ndmin=2)
        else:
            data = np.zeros((0, 10), dtype=np.int64)
    return SimRun(pulses=data[:, 2:5], high_cycles=data[:, 5:8], phase=data[:, 8],
                  work=data[:, 9],
                  frame_start=data[:, 1], summary=summary, returncode=res.returncode,
                  stderr=res.stderr)


KINDS = ("on_time", "early", "late", "missed", "bounce")


def make_timeline(table: Table, kind: str, rng: np.random.Generator) -> fm.Timeline:
    """A plausible foot-switch timeline for ``table.hops`` hops, free of latency hazards.

    on_time: lands at the planned flight time; early: at 75 % of it, and on
    one hop inside the ignored start of the flight; late: at 135 % (the
    landing posture is held first); missed: the third landing never comes;
    bounce: each landing bounces twice before it stays closed.
    """
    for _ in range(200):
        tl = _timeline(table, kind, rng)
        if not fm.hazards(table, tl):
            return tl
    raise RuntimeError(f"no hazard-free {kind} timeline found")


def _timeline(table: Table, kind: str, rng: np.random.Generator) -> fm.Timeline:
    F = table.frame_ticks / L.TIMER_HZ
    db = table.debounce_ticks / L.TIMER_HZ
    guard = L.WRITE_GUARD_TICKS / L.TIMER_HZ
    launch = table.phases[table.start_phase]
    flight = table.phases[launch.next]
    stance = table.phases[flight.next]
    t = (table.idle_frames + launch.frames) * F          # planned lift-off
    edges: list[tuple[float, bool]] = []
    for hop in range(max(table.hops, 1)):
        t_off = t + rng.uniform(0.002, 0.008)
        edges.append((t_off, False))
        if kind == "missed" and hop == 2:
            break
        factor = {"on_time": 1.0, "early": 0.75, "late": 1.35, "bounce": 1.0,
                  "missed": 1.0}[kind]
        if kind == "early" and hop == 1:
            factor = 0.6 * flight.blank_frames / flight.frames
        t_close = t + factor * flight.frames * F + rng.uniform(-0.003, 0.003)
        t_close = max(t_close, t_off + 0.001)
        if kind == "bounce":
            a, b = rng.uniform(0.0004, 0.0008), rng.uniform(0.0004, 0.0007)
            edges += [(t_close, True), (t_close + a, False), (t_close + a + b, True),
                      (t_close + a + 2 * b, False)]
            t_close += a + 3 * b
        edges.append((t_close, True))
        td = max(t_close + db, t + flight.blank_frames * F)
        t = (math.floor((td + guard) / F) + 1 + stance.frames) * F
    cycles = [(fm.to_cycles(s), closed) for s, closed in edges]
    return fm.Timeline(True, tuple(cycles))


def plan_ticks(plan, angles) -> np.ndarray:
    """Servo angles (..., 3) of a hop-to-rest plan (planner/hoprest_plan.HopRestPlan)
    as pulse ticks by its own calibration, clamped to the servo range: its targets
    are whole ticks (made with pulse_step_us), so they are exact here."""
    angles = np.asarray(angles, float)
    out = np.zeros(angles.shape)
    for j, cal in enumerate(plan.robot.servo.calibration):
        us = cal.neutral_us + cal.direction * cal.us_per_rad * (angles[..., j] - cal.zero_angle)
        out[..., j] = np.clip(2 * us, np.ceil(2 * cal.min_us), np.floor(2 * cal.max_us))
    ticks = np.rint(out)
    assert np.abs(out - ticks).max() < 1e-6
    return ticks.astype(np.int64)


def rest_start(plan) -> int:
    """The stance frame where the plan's rest begins: the first of the longest run of
    stance targets at the stand (in ticks), from the plan's per-frame targets."""
    at = (plan_ticks(plan, plan.stance) == plan_ticks(plan, plan.stand)).all(axis=1)
    edges = np.flatnonzero(np.diff(np.r_[0, at.astype(int), 0]))
    starts, ends = edges[::2], edges[1::2]
    return int(starts[np.argmax(ends - starts)])
