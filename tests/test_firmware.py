"""The AVR firmware in simavr emits, frame by frame, exactly the pulses of the model.

The firmware (C, firmware/) and hopbot.table.expect (Python) are two
implementations of shared/trajectory_format/README.md; the harness records
what the hardware would latch into OCR1A/B/C each frame.
"""

import re

import firmware_sim as fs
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from plan_strategies import frame_rates, plans

from hopbot.planfile import plan_from_dict
from hopbot.table import expect as fm
from hopbot.table import layout as L
from hopbot.table.codec import decode, encode
from hopbot.table.pack import PackOptions, pack_plan

HOPS = 6          # five full stance + flight cycles after the launch
WORK_GOAL = 1000  # cycles per frame for all three joints


@pytest.fixture(scope="session")
def firmware(tmp_path_factory):
    try:
        return fs.build(tmp_path_factory.mktemp("firmware"))
    except fs.ToolchainMissing as exc:
        pytest.fail(str(exc))


def default_table_bytes() -> bytes:
    text = (fs.FIRMWARE / "default_table.h").read_text()
    body = text[text.index("{"):text.rindex("}")]
    return bytes(int(x, 16) for x in re.findall(r"0x[0-9a-f]{2}", body))


def check_against_model(fw, table, data, kind, seed, load=True):
    timeline = fs.make_timeline(table, kind, np.random.default_rng(seed))
    model = fm.simulate(table, timeline)
    sim = fs.run(fw, len(model.pulses), data if load else None, timeline)
    assert sim.returncode == 0, sim.stderr
    assert sim.pulses.shape == model.pulses.shape
    lo = np.array([j.min_tick for j in table.joints])
    hi = np.array([j.max_tick for j in table.joints])
    assert ((sim.pulses >= lo) & (sim.pulses <= hi)).all(), "pulse outside its clamp"
    bad = np.nonzero((sim.pulses != model.pulses).any(axis=1) | (sim.phase != model.phase))[0]
    assert bad.size == 0, (f"{kind}: first mismatch at frame {bad[0]}: firmware "
                           f"{sim.pulses[bad[0]]} phase {sim.phase[bad[0]]}, model "
                           f"{model.pulses[bad[0]]} phase {model.phase[bad[0]]}")
    return model, sim


def test_size_and_build(firmware):
    assert "Program:" in firmware.size_report and "Data:" in firmware.size_report
    data = int(re.search(r"Data:\s+(\d+) bytes", firmware.size_report).group(1))
    # 2040-byte RAM copy of an uploaded table + link buffers (docs/protocol.md);
    # at least 1 KiB of the 4 KiB stays free for the stack.
    assert data <= 4096 - 1024


@pytest.mark.parametrize("kind", fs.KINDS)
def test_default_table_bit_exact(firmware, kind):
    """The built-in table, not loaded by the harness: as flashed."""
    data = default_table_bytes()
    table = decode(data)
    model, sim = check_against_model(firmware, table, data, kind, seed=3, load=False)
    hops = 2 if kind == "missed" else table.hops
    assert len(model.touchdowns) == hops
    moving = sim.work[sim.phase < L.STATE_IDLE]
    assert moving.size and sim.work.max() <= WORK_GOAL


@settings(max_examples=20, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(plan=plans(), rate=frame_rates, debounce=st.sampled_from([1.0, 2.0, 3.0]),
       blank=st.sampled_from([0.3, 0.5, 0.6]))
def test_random_plans_bit_exact(firmware, plan, rate, debounce, blank):
    """Random valid plans, five contact timelines each, six hops: bit for bit."""
    table, _ = pack_plan(plan_from_dict(plan), PackOptions(
        frame_rate=rate, idle=0.2, hops=HOPS, debounce=debounce / 1000, blank=blank))
    data = encode(table)
    for n, kind in enumerate(fs.KINDS):
        model, _ = check_against_model(firmware, table, data, kind, seed=n)
        assert len(model.touchdowns) == (2 if kind == "missed" else HOPS)


@pytest.fixture(scope="module")
def paper_table(plan_files):
    table, _ = pack_plan(plan_files["paper"], PackOptions(idle=0.2, hops=HOPS))
    return table


def test_stance_starts_first_frame_after_debounce(firmware, paper_table):
    """From the firmware's own trace: stance begins at the first frame that starts
    at least the write guard after the switch is debounced."""
    table = paper_table
    F = table.frame_cycles
    db = table.debounce_ticks * L.PRESCALER
    guard = L.WRITE_GUARD_TICKS * L.PRESCALER
    tl = fs.make_timeline(table, "on_time", np.random.default_rng(7))
    model = fm.simulate(table, tl)
    sim = fs.run(firmware, len(model.pulses), encode(table), tl)
    assert sim.returncode == 0, sim.stderr
    starts = sim.frame_start - sim.frame_start[0]
    closes = [c for c, closed in tl.edges if closed]
    checked = 0
    for k in np.nonzero(np.diff(sim.phase) != 0)[0] + 1:
        if sim.phase[k] not in (L.KIND_STANCE, L.STATE_DONE):
            continue
        close = max(c for c in closes if c < starts[k])
        assert close + db + guard <= starts[k] < close + db + guard + F
        checked += 1
    assert checked == HOPS


def test_corrupt_table_halts_with_outputs_off(firmware, paper_table):
    data = bytearray(encode(paper_table))
    data[40] ^= 0x01
    sim = fs.run(firmware, 10, bytes(data), expect_halt=True)
    assert sim.returncode == 0, (sim.summary, sim.stderr)
    assert sim.summary["timer_started"] == "0"


def test_watchdog_reset_holds_landing_posture(firmware, paper_table):
    data = encode(paper_table)
    sim = fs.run(firmware, 40, data, fm.Timeline(True, ()), wdrf=True)
    assert sim.returncode == 0, sim.stderr
    model = fm.simulate(paper_table, fm.Timeline(True, ()), frames=40, fault=True)
    assert np.array_equal(sim.pulses, model.pulses)
    assert (sim.phase == L.STATE_FAULT).all()
    assert (sim.pulses == [j.hold_tick for j in paper_table.joints]).all()
