"""Firmware figures for docs/benchmarks.md, measured in simavr (cycle-exact).

    .venv/bin/python tests/bench_firmware.py     (or: make bench)

Builds the firmware into a temporary directory, runs the built-in default
table and the packed default plan at 50 and 330 Hz under the test
timelines, and prints cycles per frame, flash/RAM use, touchdown latency
and the packer's fixed-point error.
"""

from __future__ import annotations

import re
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import firmware_sim as fs  # noqa: E402

from hopbot.model import load_robot  # noqa: E402
from hopbot.planfile import plan_file  # noqa: E402
from hopbot.planner import PlanOptions, plan_hop  # noqa: E402
from hopbot.table import expect as fm  # noqa: E402
from hopbot.table import layout as L  # noqa: E402
from hopbot.table.codec import decode, encode  # noqa: E402
from hopbot.table.pack import PackOptions, pack_plan  # noqa: E402


def main() -> int:
    with tempfile.TemporaryDirectory() as tmp:
        fw = fs.build(Path(tmp))
        size = fs.subprocess.run(["avr-size", "-A", str(fw.elf)], capture_output=True,
                                 text=True, check=True).stdout
        sections = {m.group(1): int(m.group(2))
                    for m in re.finditer(r"^\.(\w+)\s+(\d+)", size, re.M)}
        print("# Firmware figures (simavr 1.6, ATmega128 @ 16 MHz, avr-gcc -Os)\n")
        text, data, bss = sections.get("text", 0), sections.get("data", 0), \
            sections.get("bss", 0) + sections.get("noinit", 0)
        print(f"flash: {text + data} bytes ({text + data - L.CAPACITY} code + "
              f"{L.CAPACITY} table area) of 131072; RAM: {data + bss} bytes static of 4096")
        plan = plan_file(plan_hop(load_robot(), 0.01, 0.01, PlanOptions()))
        text_h = (fs.FIRMWARE / "default_table.h").read_text()
        body = text_h[text_h.index("{"):text_h.rindex("}")]
        builtin = bytes(int(x, 16) for x in re.findall(r"0x[0-9a-f]{2}", body))
        cases = [("built-in default table, 50 Hz", decode(builtin), None)]
        for rate in (50.0, 330.0):
            table, report = pack_plan(plan, PackOptions(frame_rate=rate))
            cases.append((f"default plan packed at {rate:g} Hz", table, encode(table)))
            print(f"fixed-point error at {rate:g} Hz: {report.describe().splitlines()[1]}")
        print()
        for name, table, data_bytes in cases:
            works, maxes, lat_frames, lat_edge, lat_db, td = [], [], [], [], [], []
            for n, kind in enumerate(fs.KINDS):
                tl = fs.make_timeline(table, kind, np.random.default_rng(n))
                model = fm.simulate(table, tl)
                sim = fs.run(fw, len(model.pulses), data_bytes, tl)
                if sim.returncode or not np.array_equal(sim.pulses, model.pulses):
                    print(f"{name} {kind}: FIRMWARE DIFFERS FROM MODEL\n{sim.stderr}")
                    return 1
                moving = sim.phase < L.STATE_IDLE
                works.append(sim.work[moving])
                td.append(int(sim.summary["touchdown_work_max"]))
                maxes.append(int(sim.work.max()))
                F = table.frame_cycles
                db = table.debounce_ticks * L.PRESCALER
                closes = [c for c, closed in tl.edges if closed]
                starts = sim.frame_start - sim.frame_start[0]
                for k in np.nonzero(np.diff(sim.phase) != 0)[0] + 1:
                    if sim.phase[k] not in (L.KIND_STANCE, L.STATE_DONE):
                        continue
                    close = max(c for c in closes if c < starts[k])
                    if kind in ("on_time", "late", "bounce"):
                        lat_edge.append((starts[k] - close) / 16.0)
                        lat_db.append((starts[k] - close - db) / 16.0)
                        frames_after = int(np.sum((starts > close + db) & (starts <= starts[k])))
                        lat_frames.append(frames_after)
            w = np.concatenate(works)
            print(f"{name}: frame computation (3 joints + phase logic) mean {w.mean():.0f}, "
                  f"max {max(maxes)} cycles over {w.size} moving frames "
                  f"({max(maxes) / 16:.1f} us); touchdown applied mid-frame (PC1) max "
                  f"{max(td)} cycles")
            print(f"  touchdown -> first stance pulse: {min(lat_frames)}..{max(lat_frames)} "
                  f"frame(s) after the debounce; {np.mean(lat_db):.0f} us mean "
                  f"({min(lat_db):.0f}..{max(lat_db):.0f}) after the debounce ends, "
                  f"{np.mean(lat_edge):.0f} us mean from the switch edge "
                  f"(debounce {table.debounce_ticks / 2000:.1f} ms, frame {F / 16000:.2f} ms)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
