"""Trajectory table: layout agreement (TOML, C, Python), CRC, codec, packer guarantee."""

import binascii
import json
import shutil
import subprocess
from dataclasses import replace
from pathlib import Path

import firmware_sim as fs
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from plan_strategies import frame_rates, plans

from hopbot.cli import EXIT_INPUT, EXIT_OK, main
from hopbot.model import JOINTS
from hopbot.planfile import PlanFileError, plan_from_dict
from hopbot.table import expect as fm
from hopbot.table import layout as L
from hopbot.table import layoutgen
from hopbot.table.codec import TableError, crc16, decode, encode
from hopbot.table.pack import PackError, PackOptions, pack_plan

REPO = Path(__file__).resolve().parents[1]


def test_crc_check_value():
    """CRC-16/XMODEM check value, and the same CRC avr-libc computes (bitwise spec)."""
    assert crc16(b"123456789") == 0x31C3

    def bitwise(data: bytes) -> int:      # avr-libc's documented C equivalent
        crc = 0
        for byte in data:
            crc ^= byte << 8
            for _ in range(8):
                crc = ((crc << 1) ^ 0x1021 if crc & 0x8000 else crc << 1) & 0xFFFF
        return crc
    data = bytes(range(256)) * 3
    assert crc16(data) == bitwise(data) == binascii.crc_hqx(data, 0)


def test_generated_layout_files_are_current():
    """firmware/table_layout.h and host/hopbot/table/layout.py match layout.toml."""
    assert layoutgen.main(["--check", "--root", str(REPO)]) == 0


def test_layoutgen_outside_a_checkout_says_what_to_pass(tmp_path, capsys):
    assert layoutgen.main(["--check", "--root", str(tmp_path)]) == 2
    assert "--root DIR" in capsys.readouterr().err


@pytest.mark.skipif(shutil.which("cc") is None, reason="needs a host C compiler")
def test_c_header_agrees_with_python_layout(tmp_path):
    """Compile the C header and print every offset, size and constant it defines."""
    names = [f"HBT_{n.upper()}" for n, _ in layoutgen.parse((REPO / layoutgen.SOURCE).read_text())
             .constants]
    expect = {f"HBT_{n.upper()}": v for n, v in vars(L).items()
              if n.isupper() and isinstance(v, int)}
    for rec, fields in L.RECORDS.items():
        for name, _, _, off in fields:
            names.append(f"HBT_{rec.upper()}_{name.upper()}")
            expect[names[-1]] = off
        names.append(f"HBT_{rec.upper()}_SIZE")
        expect[names[-1]] = L.SIZES[rec]
    prog = ['#include <stdio.h>', f'#include "{REPO}/firmware/table_layout.h"',
            "int main(void) {"]
    prog += [f'    printf("{n} %lu\\n", (unsigned long)({n}));' for n in names]
    prog += ["    return 0;", "}"]
    (tmp_path / "t.c").write_text("\n".join(prog))
    subprocess.run(["cc", "-o", str(tmp_path / "t"), str(tmp_path / "t.c")], check=True)
    out = subprocess.run([str(tmp_path / "t")], check=True, capture_output=True, text=True)
    got = {k: int(v) for k, v in (line.split() for line in out.stdout.splitlines())}
    assert got == {n: expect[n] for n in names}
    # The sizes add up from the field types, independently of the generator.
    widths = {"u8": 1, "i8": 1, "u16": 2, "u32": 4, "i32": 4}
    for rec, fields in L.RECORDS.items():
        assert sum(widths[t] * c for _, t, c, _ in fields) == got[f"HBT_{rec.upper()}_SIZE"]


def _json(data):
    return json.loads(json.dumps(data, default=float))


@pytest.fixture(scope="module")
def paper_plan(plan_dicts):
    return _json(plan_dicts["paper"])


def test_round_trip_and_corruption(paper_plan):
    table, _ = pack_plan(plan_from_dict(paper_plan))
    data = encode(table)
    assert decode(data) == table
    assert int.from_bytes(data[-2:], "little") == crc16(data[:-2])
    for pos in (0, 5, 30, len(data) // 2, len(data) - 1):
        bad = bytearray(data)
        bad[pos] ^= 0x10
        with pytest.raises(TableError):
            decode(bytes(bad))


def test_encode_rejects_broken_rules(paper_plan):
    table, _ = pack_plan(plan_from_dict(paper_plan))
    ph = table.phases[1]
    short = replace(ph, segments=(ph.segments[0][:-1] or ph.segments[0],) + ph.segments[1:],
                    frames=ph.frames + 1)
    with pytest.raises(TableError, match="cover"):
        encode(replace(table, phases=(table.phases[0], short, table.phases[2])))
    with pytest.raises(TableError, match="clamp"):
        j = table.joints[0]
        encode(replace(table, joints=(replace(j, max_tick=table.frame_ticks),)
                       + table.joints[1:]))
    # A pin is high OCR1x + 1 ticks: no clamp may allow a 0-tick pulse.
    with pytest.raises(TableError, match="from 1 tick"):
        j = table.joints[1]
        encode(replace(table, joints=(table.joints[0], replace(j, min_tick=0, stand_tick=0,
                                                              hold_tick=0), table.joints[2])))


def test_other_format_version_refused_naming_it(paper_plan, tmp_path, capsys):
    """A table of another format version (1: no stop_frames) is refused by the
    decoder and by `hopbot expect`, which say to repack it (exit 2)."""
    table, _ = pack_plan(plan_from_dict(paper_plan))
    data = bytearray(encode(table))
    data[4:6] = (L.VERSION - 1).to_bytes(2, "little")
    data[-2:] = crc16(bytes(data[:-2])).to_bytes(2, "little")
    with pytest.raises(TableError, match=f"format version {L.VERSION - 1}, this hopbot "
                       f"reads {L.VERSION}: repack it"):
        decode(bytes(data))
    (tmp_path / "old.hbt").write_bytes(bytes(data))
    (tmp_path / "tl.txt").write_text("initial closed\n")
    assert main(["expect", str(tmp_path / "old.hbt"), "--contacts", str(tmp_path / "tl.txt"),
                 "-o", str(tmp_path / "o.csv")]) == EXIT_INPUT
    assert "repack it" in capsys.readouterr().err


def test_stop_frames_beyond_the_phase_refused(paper_plan):
    table, _ = pack_plan(plan_from_dict(paper_plan))
    ph = table.phases[2]
    for bad in (ph.frames + 1, -1):
        with pytest.raises(TableError, match=rf"phase 2: stop_frames {bad} outside "
                           rf"0\.\.{ph.frames}"):
            encode(replace(table, phases=table.phases[:2] + (replace(ph, stop_frames=bad),)))
    # Every frame of the phase is allowed: the run then holds its last frame.
    full = replace(table, phases=table.phases[:2] + (replace(ph, stop_frames=ph.frames),))
    assert decode(encode(full)) == full


def test_a_steady_cycle_ends_its_run_at_the_touchdown(paper_plan, default_plan):
    """No steady-cycle phase has a stop: its stance is the next push-off, so a run
    holds the landing posture from its last touchdown on, as in format 1."""
    for plan in (paper_plan, default_plan):
        table, report = pack_plan(plan_from_dict(plan))
        assert [p.stop_frames for p in table.phases] == [0, 0, 0]
        assert "the hold posture from touchdown 5 on (stop_frames 0)" in report.describe()


def test_a_hop_to_rest_run_ends_in_its_rest_posture(default_cycle):
    """The default plan (hop-to-rest, 50 Hz): its stance's stop_frames is one past the
    first frame of its rest, where the plan's targets reach the stand (within the
    landing), and the firmware then sends the stand (the idle posture) in every
    frame to the push-off: holding the last played frame is the plan's rest. `hops` 0
    hops on. Its targets are one per planned frame: another frame rate is refused."""
    from hopbot.planfile import plan_file
    cycle = default_cycle.plan
    plan = plan_file(cycle)
    start = fs.rest_start(cycle)
    assert start < cycle.solution.layout.n_land
    for rate in (None, 50.0):
        table, report = pack_plan(plan, PackOptions(frame_rate=rate))
        stop = table.phases[2].stop_frames
        assert [p.stop_frames for p in table.phases] == [0, 0, stop]
        assert stop == start + 1
        assert (f"the stance after touchdown 5 plays {stop} frames ({stop / 50:.3f} s) "
                "and holds the last") in report.describe()
        sent = fm.phase_pulses(table.phases[2])
        stand = [j.stand_tick for j in table.joints]
        push = table.phases[2].frames - table.phases[0].frames   # the push-off's start
        assert (sent[stop - 1:push] == stand).all() and (sent[stop - 2] != stand).any()
    with pytest.raises(PackError, match=r"planned at 50 Hz frames.*cannot be packed at "
                                        r"100 Hz.*hopbot plan --frame-rate 100"):
        pack_plan(plan, PackOptions(frame_rate=100.0))
    _, report = pack_plan(plan, PackOptions(hops=0))
    assert "end of a run: none" in report.describe()


@pytest.mark.parametrize("joint,key,value", [("knee", "min_us", 450.0),
                                             ("hip", "max_us", 2600.0)])
def test_pulse_range_checked_at_pack_time(paper_plan, joint, key, value):
    """A clamp outside the servo range 500..2500 us (docs/hardware.md) is refused when
    packing, naming the joint, not only by the board at upload."""
    plan = json.loads(json.dumps(paper_plan))
    plan["robot"]["calibration"][joint][key] = value
    with pytest.raises(PackError, match=rf"calibration\.{joint}\.{key} = {value} .*servo "
                       r"range 500\.\.2500 us"):
        pack_plan(plan_from_dict(plan))


def _exact_ticks(plan, phase, joint, t):
    """Pulse in ticks from the plan JSON by float64 (independent of the packer's Fractions).

    Consecutive plan entries of one name are pieces of one phase, each in
    its own local time."""
    groups = []
    for ph in plan["phases"]:
        if groups and groups[-1][0] == ph["name"]:
            groups[-1][1].append(ph)
        else:
            groups.append((ph["name"], [ph]))
    pieces = groups[phase][1]
    starts = np.cumsum([0.0] + [ph["duration"] for ph in pieces[:-1]])
    idx = np.searchsorted(starts[1:], t, side="right")
    angle = np.array([np.polynomial.polynomial.polyval(
        tt - starts[i], pieces[i]["servo_coeffs"][joint]) for tt, i in zip(t, idx)])
    cal = plan["robot"]["calibration"][JOINTS[joint]]
    us = cal["neutral_us"] + cal["direction"] * cal["us_per_rad"] * (angle - cal["zero_angle"])
    return us * L.TIMER_HZ / 1e6


def _check_guarantee(plan, table):
    T = table.frame_ticks / L.TIMER_HZ
    for p, ph in enumerate(table.phases):
        pulses = fm.phase_pulses(ph)
        t = np.arange(ph.frames) * T
        for j in range(3):
            exact = _exact_ticks(plan, p, j, t)
            err = np.abs(pulses[:, j] - exact)
            assert err.max() <= 0.5 + 1e-6, (p, j, int(err.argmax()), err.max())


@pytest.fixture(scope="module")
def default_plan(plan_dicts):
    """The stored steady cycle (segmented launch and stance)."""
    return _json(plan_dicts["steady"])


@pytest.mark.parametrize("which", ["paper", "default"])
def test_planner_plans_within_half_tick(paper_plan, default_plan, which):
    """Both steady-cycle plans (the stored one has a segmented launch and stance)."""
    plan = paper_plan if which == "paper" else default_plan
    for rate in (50.0, 330.0):
        table, report = pack_plan(plan_from_dict(plan), PackOptions(frame_rate=rate))
        _check_guarantee(plan, table)
        assert report.worst_pulse_error <= 0.5 + 2 ** -16
        assert report.worst_value_error <= 1 / 64


@settings(max_examples=25, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(plan=plans(), rate=frame_rates)
def test_random_plans_within_half_tick(plan, rate):
    """Every frame of every phase: firmware arithmetic within 0.5 tick of the polynomial."""
    table, _ = pack_plan(plan_from_dict(plan), PackOptions(frame_rate=rate))
    _check_guarantee(plan, table)


def test_unrepresentable_plan_names_phase_joint_frame(paper_plan):
    plan = json.loads(json.dumps(paper_plan))
    plan["phases"][2]["servo_coeffs"][1] = [0.8, 0, 0, 0, 0, 0, 1e9]
    with pytest.raises(PackError, match=r"phase 2 \(stance\), joint knee, frame \d+"):
        pack_plan(plan_from_dict(plan))


def test_bad_plan_inputs(paper_plan):
    plan = json.loads(json.dumps(paper_plan))
    plan["phases"][0]["ends_on"] = "whenever"
    with pytest.raises(PlanFileError, match=r"phases\[0\].ends_on"):
        plan_from_dict(plan)
    with pytest.raises(PackError, match="frame-rate"):
        pack_plan(plan_from_dict(paper_plan), PackOptions(frame_rate=1000.0))


def test_cli_pack_and_expect(paper_plan, tmp_path, capsys):
    src = tmp_path / "plan.json"
    src.write_text(json.dumps(paper_plan))
    hbt, hdr = tmp_path / "plan.hbt", tmp_path / "t.h"
    assert main(["pack", str(src), "-o", str(hbt), "--c-header", str(hdr)]) == EXIT_OK
    data = hbt.read_bytes()
    assert "worst fixed-point error" in capsys.readouterr().out
    text = hdr.read_text()
    body = text[text.index("{"):text.rindex("}")]
    assert bytes(int(x, 16) for x in body.replace("\\", " ").replace("{", " ")
                 .replace(",", " ").split()) == data
    tl = tmp_path / "contacts.txt"
    tl.write_text("initial closed\n1.5 open\n1.8 closed\n")
    csv = tmp_path / "out.csv"
    assert main(["expect", str(hbt), "--contacts", str(tl), "-o", str(csv)]) == EXIT_OK
    rows = csv.read_text().splitlines()
    assert rows[0] == "frame,time_s,ankle,knee,hip,phase"
    tl.write_text("initial closed\n0.5 closed\n")
    assert main(["expect", str(hbt), "--contacts", str(tl), "-o", str(csv)]) == EXIT_INPUT
    assert "already closed" in capsys.readouterr().err
    hbt.write_bytes(data[:-1] + bytes([data[-1] ^ 1]))
    tl.write_text("initial closed\n")
    assert main(["expect", str(hbt), "--contacts", str(tl), "-o", str(csv)]) == EXIT_INPUT
    assert "CRC" in capsys.readouterr().err


def test_timeline_parse_errors():
    with pytest.raises(fm.TimelineError, match="line 2"):
        fm.parse_timeline("0.5 open\n0.4 closed\n")
    with pytest.raises(fm.TimelineError, match="line 1"):
        fm.parse_timeline("soon open\n")
    tl = fm.parse_timeline("# x\ninitial open\n0.25 closed # landing\n")
    assert tl == fm.Timeline(False, ((4_000_000, True),))
    assert fm.parse_timeline(fm.format_timeline(tl)) == tl


TICKS_SLACK = 4    # 2 us, below a hobby servo's deadband


def test_default_table_is_current(default_cycle):
    """firmware/default_table.h is `hopbot pack` of today's default plan (the
    hop-to-rest cycle of the robot as specified, its best attempt).

    Compared by behaviour, not bytes: the plan's last float bits may differ
    between machines, and IPOPT's stopping point with them (tol 1e-6 moves a
    target by far less than a tick, but a rounding to whole ticks may flip).
    A stale table after a planner change differs by tens of ticks.
    """
    import re

    from hopbot.planfile import plan_file
    fresh, _ = pack_plan(plan_file(default_cycle.plan))
    text = (REPO / "firmware" / "default_table.h").read_text()
    body = text[text.index("{"):text.rindex("}")]
    built_in = decode(bytes(int(x, 16) for x in re.findall(r"0x[0-9a-f]{2}", body)))
    hint = "firmware/default_table.h is stale: run `make default-table`"
    assert replace(built_in, phases=(), joints=()) == replace(fresh, phases=(), joints=()), hint
    for old, new in zip(built_in.joints, fresh.joints):
        assert old.min_tick == new.min_tick and old.max_tick == new.max_tick, hint
        assert abs(old.stand_tick - new.stand_tick) <= TICKS_SLACK, hint
        assert abs(old.hold_tick - new.hold_tick) <= TICKS_SLACK, hint
    assert [p.frames for p in built_in.phases] == [p.frames for p in fresh.phases], hint
    assert [p.stop_frames for p in built_in.phases] == \
        [p.stop_frames for p in fresh.phases], hint
    for old, new in zip(built_in.phases, fresh.phases):
        assert np.abs(fm.phase_pulses(old) - fm.phase_pulses(new)).max() <= TICKS_SLACK, hint
