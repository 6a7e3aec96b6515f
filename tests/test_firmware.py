"""The AVR firmware in simavr emits, frame by frame, exactly the pulses of the model.

The firmware (C, firmware/) and hopbot.table.expect (Python) are two
implementations of shared/trajectory_format/README.md; the harness measures
how long each servo pin (OC1A/B/C) stays high in every frame, from its edges.
"""

import json
import re
from dataclasses import replace

import firmware_sim as fs
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from plan_strategies import frame_rates, plans

from hopbot.model.robot import robot_from_dict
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


def _exact_pulses(plan: dict, table, phase_ids: np.ndarray) -> np.ndarray:
    """The exact (real-valued) pulse of every frame of a run, clamped to the servo
    range, from the plan's own polynomials (docs/plan-format.md) and calibration:
    pulse = 2 * (neutral_us + direction * us_per_rad * (angle - zero_angle)) ticks,
    the phase's polynomial taken at local time n * frame period."""
    cals = robot_from_dict(plan["robot"]).servo.calibration
    groups: list[tuple[str, list[tuple[float, list]]]] = []
    for ph in plan["phases"]:
        rows = ph["servo_coeffs"]
        pieces = list(zip(ph["durations"], rows)) if isinstance(rows[0][0], list) \
            else [(ph["duration"], rows)]
        if groups and groups[-1][0] == ph["name"]:
            groups[-1][1].extend(pieces)
        else:
            groups.append((ph["name"], list(pieces)))
    kinds = {"launch": L.KIND_LAUNCH, "flight": L.KIND_FLIGHT, "stance": L.KIND_STANCE}
    by_kind = {kinds[name]: pieces for name, pieces in groups}
    assert len(by_kind) == len(groups) == len(table.phases)
    period = table.frame_ticks / L.TIMER_HZ

    def angles(pid: int, n: int) -> list[float]:
        if pid == L.STATE_IDLE:
            return plan["stand"]["servo"]
        if pid not in by_kind:                    # hold, done, fault
            return plan["hold"]["servo"]
        t, start = n * period, 0.0
        for dur, rows in by_kind[pid]:
            if t < start + dur or (dur, rows) == by_kind[pid][-1]:
                break
            start += dur
        return [float(np.polynomial.polynomial.polyval(t - start, r)) for r in rows]

    out = np.zeros((len(phase_ids), 3))
    n = 0
    for k, pid in enumerate(phase_ids):
        n = n + 1 if k and pid == phase_ids[k - 1] else 0
        if pid == L.STATE_HOLD:                   # an overdue flight keeps its clock
            n = n if phase_ids[k - 1] == L.STATE_HOLD else 0
        for j, (cal, a) in enumerate(zip(cals, angles(int(pid), n))):
            us = cal.neutral_us + cal.direction * cal.us_per_rad * (a - cal.zero_angle)
            lo, hi = np.ceil(2 * cal.min_us), np.floor(2 * cal.max_us)
            out[k, j] = min(max(2 * us, lo), hi)
    return out


@pytest.mark.parametrize("kind", fs.KINDS)
def test_pins_are_the_planned_pulses(firmware, plan_dicts, kind):
    """The pins in simavr, every frame of every phase, against the exact polynomial
    of the plan: within half a tick (the packer's rounding), and equal to hopbot
    expect bit for bit. Edges land on whole ticks (within simavr's 2 cycles)."""
    plan = json.loads(json.dumps(plan_dicts["steady"], default=float))
    table, _ = pack_plan(plan_from_dict(plan), PackOptions(idle=0.2, hops=HOPS))
    model, sim = check_against_model(firmware, table, encode(table), kind, seed=11)
    assert np.abs(sim.high_cycles - L.PRESCALER * sim.pulses).max() <= 2
    exact = _exact_pulses(plan, table, sim.phase)
    err = np.abs(sim.pulses - exact)
    assert err.max() <= 0.5 + 2.0 ** -16 + 1e-9, (np.unravel_index(err.argmax(), err.shape),
                                                  err.max())
    seen = set(sim.phase.tolist())
    assert {L.STATE_IDLE, L.KIND_LAUNCH, L.KIND_FLIGHT, L.KIND_STANCE} <= seen
    if kind == "late":
        assert L.STATE_HOLD in seen
    # The pulses are not one-tick or constant artefacts: they follow the plan.
    assert err.mean() < 0.3 and np.ptp(sim.pulses, axis=0).min() > 100


def _stance_frame(firmware, table, data, close: int, frames: int) -> tuple[int, int]:
    """First stance frame in simavr and in hopbot expect for a landing at `close`."""
    flight = table.idle_frames + table.phases[table.start_phase].frames
    tl = fm.Timeline(True, ((flight * table.frame_cycles + 2000, False), (close, True)))
    sim = fs.run(firmware, frames, data, tl)
    assert sim.returncode == 0, sim.stderr
    model = fm.simulate(table, tl, frames=frames)
    return (int(np.nonzero(sim.phase == L.KIND_STANCE)[0][0]),
            int(np.nonzero(model.phase == L.KIND_STANCE)[0][0]))


def test_touchdown_deadline_is_the_models(firmware, plan_dicts):
    """The latest landing that still starts stance at the next frame, found to the
    cycle by bisection in simavr and in hopbot expect, is the same cycle: for
    tables that boot through different paths (idle frames or none), debounce
    times and frame rates, at two frames each."""
    plan = json.loads(json.dumps(plan_dicts["steady"], default=float))
    base = decode(default_table_bytes())
    t330, _ = pack_plan(plan_from_dict(plan), PackOptions(frame_rate=330, idle=0.05,
                                                          debounce=0.003))
    cases = [replace(base, idle_frames=0), replace(base, idle_frames=7), t330]
    for table in cases:
        data = encode(table)
        F, db = table.frame_cycles, table.debounce_ticks * L.PRESCALER
        launch = table.phases[table.start_phase]
        first = table.idle_frames + launch.frames + table.phases[launch.next].blank_frames
        for k in (first + 2 + db // F, first + 5 + db // F):
            bounds = []
            for side in (0, 1):
                # close early enough for frame k + 1 and late enough for k + 2
                a, b = (k + 1) * F - db - 2000, (k + 1) * F - db
                assert _stance_frame(firmware, table, data, a, k + 4)[side] == k + 1
                assert _stance_frame(firmware, table, data, b, k + 4)[side] == k + 2
                while b - a > 1:
                    m = (a + b) // 2
                    if _stance_frame(firmware, table, data, m, k + 4)[side] == k + 1:
                        a = m
                    else:
                        b = m
                bounds.append(a)
            assert bounds[0] == bounds[1], (table.frame_ticks, table.idle_frames, k, bounds)
            # The deadline sits about the write guard before the frame end.
            guard = (k + 1) * F - db - bounds[0]
            assert L.WRITE_GUARD_TICKS * L.PRESCALER < guard < \
                L.WRITE_GUARD_TICKS * L.PRESCALER + 200


def test_lockstep_library_measures_the_pins(firmware, paper_table, tmp_path):
    """The lockstep library (hopbot sil) shares the harness's pin model: stepped over
    a contact timeline, the pins it measures from their edges equal hopbot expect in
    every frame, and so do the widths it reports at each frame start."""
    import ctypes
    import subprocess

    res = subprocess.run(["make", "-s", "-C", str(fs.FIRMWARE), f"BUILD={tmp_path}",
                          "lockstep"], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    lib = ctypes.CDLL(str(tmp_path / "liblockstep.so"))
    h_t, u16p = ctypes.c_void_p, ctypes.POINTER(ctypes.c_uint16)
    lib.ls_open.restype = h_t
    lib.ls_open.argtypes = [ctypes.c_char_p, ctypes.c_char_p, ctypes.c_uint32, ctypes.c_uint32]
    for name, res_t, args in (("ls_run_to", ctypes.c_int, [h_t, ctypes.c_uint64]),
                              ("ls_set_switch", None, [h_t, ctypes.c_int]),
                              ("ls_frame0", ctypes.c_uint64, [h_t]),
                              ("ls_period", ctypes.c_uint64, [h_t]),
                              ("ls_cycle", ctypes.c_uint64, [h_t]),
                              ("ls_latched", None, [h_t, u16p]), ("ls_pins", None, [h_t, u16p]),
                              ("ls_pins_frame", ctypes.c_int64, [h_t]),
                              ("ls_pin_mismatches", ctypes.c_uint64, [h_t]),
                              ("ls_close", None, [h_t])):
        getattr(lib, name).restype = res_t
        getattr(lib, name).argtypes = args
    table = paper_table
    data = encode(table)
    tl = fs.make_timeline(table, "bounce", np.random.default_rng(3))
    model = fm.simulate(table, tl)
    h = lib.ls_open(str(firmware.elf).encode(), data, len(data), firmware.table_addr)
    assert h
    buf = (ctypes.c_uint16 * 3)()
    try:
        lib.ls_set_switch(h, int(tl.initial_closed))
        while lib.ls_frame0(h) == 0:
            lib.ls_run_to(h, lib.ls_cycle(h) + 16000)
        f0, period = lib.ls_frame0(h), lib.ls_period(h)
        events = sorted([(f0 + c, 0, closed) for c, closed in tl.edges] +
                        [(f0 + k * period + 8, 1, k) for k in range(1, len(model.pulses))])
        for cycle, kind, value in events:
            lib.ls_run_to(h, cycle)
            if kind == 0:
                lib.ls_set_switch(h, int(value))
                continue
            lib.ls_latched(h, buf)
            assert list(buf) == model.pulses[value].tolist(), value
            assert lib.ls_pins_frame(h) == value - 1
            lib.ls_pins(h, buf)
            assert list(buf) == model.pulses[value - 1].tolist(), value - 1
        assert lib.ls_pin_mismatches(h) == 0
    finally:
        lib.ls_close(h)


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


def _hoprest_table(shuffle_plan, hops: int):
    from hopbot.planfile import plan_file
    plan, _, sv = shuffle_plan
    table, _ = pack_plan(plan_file(plan), PackOptions(frame_rate=sv.frame_rate, idle=0.2,
                                                      hops=hops))
    return table


def _check_end_of_run(shuffle_plan, table, model, sim) -> int:
    """The run ends as the format says (README, "Firmware behaviour", rule 5), checked
    on the firmware's own pins against the plan: after the last touchdown the stance
    plays the plan's landing frames up to the first of its rest (the rest starts
    within the landing), then holds the plan's rest posture as `done` to the end.
    Returns the first done frame."""
    plan = shuffle_plan[0]
    stop = fs.rest_start(plan) + 1
    assert stop <= plan.solution.layout.n_land
    f1 = model.touchdowns[-1].first_frame
    assert sim.phase[f1 - 1] != L.KIND_STANCE          # the stance starts at f1
    assert (sim.phase[f1:f1 + stop] == L.KIND_STANCE).all()
    assert np.array_equal(sim.pulses[f1:f1 + stop], fs.plan_ticks(plan, plan.stance[:stop]))
    done = sim.phase[f1 + stop:]
    assert done.size >= 10 and (done == L.STATE_DONE).all()
    assert (sim.pulses[f1 + stop:] == fs.plan_ticks(plan, plan.stand)).all()
    return f1 + stop


@pytest.mark.parametrize("kind", fs.KINDS)
def test_hop_to_rest_table_bit_exact(firmware, shuffle_plan, kind):
    """A hop-to-rest plan (launch, flight, stance = landing + rest + push-off) plays
    in the firmware as hopbot expect says, over every contact timeline, and a run of
    3 hops ends after the third landing in the rest posture (missed: the third
    landing never comes, the landing posture is held)."""
    table = _hoprest_table(shuffle_plan, 3)
    model, sim = check_against_model(firmware, table, encode(table), kind, seed=5)
    assert len(model.touchdowns) == (2 if kind == "missed" else 3)
    assert {L.KIND_LAUNCH, L.KIND_FLIGHT, L.KIND_STANCE} <= set(sim.phase.tolist())
    if kind == "missed":
        assert model.done_frame is None and sim.phase[-1] == L.STATE_HOLD
    else:
        assert _check_end_of_run(shuffle_plan, table, model, sim) == model.done_frame


@pytest.mark.parametrize("hops", [1, 2])
@pytest.mark.parametrize("kind", ["on_time", "early", "late", "bounce"])
def test_a_run_ends_at_rest_after_its_last_landing(firmware, shuffle_plan, hops, kind):
    """Runs of 1 and 2 hops whose last touchdown comes on time, early, late (after
    the landing posture was held) or bouncing: the last stance plays the landing
    and settling frames, then the run holds the rest posture (done), in simavr as
    in hopbot expect."""
    table = _hoprest_table(shuffle_plan, hops)
    model, sim = check_against_model(firmware, table, encode(table), kind, seed=20 + hops)
    assert len(model.touchdowns) == hops
    if kind == "late":
        assert L.STATE_HOLD in sim.phase[:model.touchdowns[-1].first_frame]
    _check_end_of_run(shuffle_plan, table, model, sim)


def test_switch_edges_after_the_last_touchdown_change_nothing(firmware, shuffle_plan):
    """The robot bouncing off and touching down again during its last landing, and
    lifted after it: no touchdown counts once a run has all its hops, and the run
    ends as it does with the foot kept down."""
    table = _hoprest_table(shuffle_plan, 2)
    calm = fs.make_timeline(table, "on_time", np.random.default_rng(4))
    td = calm.edges[-1][0] + table.debounce_ticks * L.PRESCALER
    F = table.frame_cycles
    extra = tuple((td + round(k * F + F / 3), closed) for k, closed in
                  ((3, False), (8, True), (9, False), (9.6, True), (70, False), (80, True)))
    bouncy = fm.Timeline(True, calm.edges + extra)
    assert not fm.hazards(table, bouncy)
    frames = td // F + 100                     # past the last edge
    model, sim = check_against_model(firmware, table, encode(table), "on_time", seed=4)
    sim2 = fs.run(firmware, frames, encode(table), bouncy)
    assert sim2.returncode == 0, sim2.stderr
    model2 = fm.simulate(table, bouncy, frames=frames)
    assert np.array_equal(sim2.pulses, model2.pulses)
    assert np.array_equal(sim2.phase, model2.phase)
    n = len(sim.pulses)
    assert np.array_equal(sim2.pulses[:n], sim.pulses) and np.array_equal(sim2.phase[:n],
                                                                          sim.phase)
    assert (sim2.phase[n:] == L.STATE_DONE).all()
    _check_end_of_run(shuffle_plan, table, model2, sim2)


def test_stop_frames_0_holds_the_landing_posture_at_the_last_touchdown(firmware,
                                                                        shuffle_plan):
    """A phase with stop_frames 0 ends the run as format 1 did: the hold posture from
    the frame the last touchdown starts that phase."""
    base = _hoprest_table(shuffle_plan, 2)
    stance = base.phases[2]
    assert stance.kind == L.KIND_STANCE and stance.stop_frames > 0
    table = replace(base, phases=base.phases[:2] + (replace(stance, stop_frames=0),),
                    joints=tuple(replace(j, hold_tick=j.hold_tick - 7 * (k + 1))
                                 for k, j in enumerate(base.joints)))
    for kind in ("on_time", "bounce"):
        model, sim = check_against_model(firmware, table, encode(table), kind, seed=8)
        f1 = model.touchdowns[-1].first_frame
        assert model.done_frame == f1
        assert sim.phase[f1 - 1] in (L.KIND_FLIGHT, L.STATE_HOLD)
        assert (sim.phase[f1:] == L.STATE_DONE).all()
        assert (sim.pulses[f1:] == [j.hold_tick for j in table.joints]).all()
