"""A hop-to-rest plan in the closed loop: the firmware plays its table in simavr, the robot
hops in MuJoCo and every hop is judged by the one judgement (sim/judge.py).

The plan is the session's quick first-stage plan (conftest ``shuffle_plan``: 50 Hz,
push-off 16 frames, flight 8, landing 50, rest 0.3 s, no obstacle in the NLP).
It asks ~1.9 of the S777's line, so the loop runs it on a servo with three times
the stall torque (the gain and damping kept, as tests/test_hoprest.py replays it).
"""

import dataclasses
import json

import firmware_sim as fs
import numpy as np
import pytest

from hopbot.cli import EXIT_INPUT, EXIT_VIOLATIONS, main
from hopbot.planfile import plan_file, plan_from_dict, write_plan
from hopbot.sim import sil
from hopbot.table import layout as L
from hopbot.table.codec import decode, encode
from hopbot.table.pack import PackOptions

HOPS = 2


@pytest.fixture(scope="module")
def shuffle_file(shuffle_plan):
    return plan_file(shuffle_plan[0])


@pytest.fixture(scope="module")
def shuffle_loop(loop_fw, shuffle_plan, shuffle_file):
    _, _, sv = shuffle_plan
    strong = dataclasses.replace(sv, stall_torque=3 * sv.stall_torque)
    return sil.run_sil(shuffle_file, loop_fw, sil.SilOptions(hops=HOPS, servo=strong))


def _runs(phase: np.ndarray) -> tuple[list[int], list[int]]:
    """The firmware's phase ids frame by frame as (id, frames) runs."""
    edges = np.r_[0, np.nonzero(np.diff(phase))[0] + 1, len(phase)]
    return [int(phase[i]) for i in edges[:-1]], np.diff(edges).tolist()


def test_the_firmware_plays_launch_flight_stance_with_the_plans_rest(shuffle_loop,
                                                                      shuffle_plan,
                                                                      shuffle_file):
    """Idle, launch (the 16 push-off frames), flight, a whole stance (50 landing frames,
    0.3 s = 15 rest frames, 16 push-off frames: 81), flight, and the last stance: its
    landing up to where the targets reach the rest, then the firmware's end of the
    run (done), up to where its push-off would start (the loop stops there: 65 frames
    after its start)."""
    r = shuffle_loop
    kinds, lengths = _runs(r.series.phase)
    assert kinds == [L.STATE_IDLE, L.KIND_LAUNCH, L.KIND_FLIGHT, L.KIND_STANCE,
                     L.KIND_FLIGHT, L.KIND_STANCE, L.STATE_DONE]
    sec = shuffle_file.extra["hoprest"]
    n_push, n_land = sec["frames"]["push"], sec["frames"]["land"]
    n_rest = round(sec["rest"] * sec["frame_rate"])
    assert (n_push, n_land, n_rest) == (16, 50, 15)
    assert lengths[1] == n_push and lengths[3] == n_land + n_rest + n_push
    assert lengths[5] == fs.rest_start(shuffle_plan[0]) + 1 <= n_land
    period = float(np.diff(r.series.frame_t).mean())
    last_stance = float(r.series.frame_t[sum(lengths[:5])])
    assert r.series.t[-1] == pytest.approx(last_stance + (n_land + n_rest) * period, abs=1e-3)


def test_every_requested_hop_is_judged_from_its_push_off(shuffle_loop):
    """Two hops, the second pushing off where the first stance's rest ends; both fly
    as planned (lift-off within 5 ms, apex within 3 mm) and none counts: this plan
    ignores the obstacle (the sole passes through it) and rests 0.3 s, less than the
    0.5 s at rest the judgement asks."""
    r = shuffle_loop
    assert r.requested == HOPS and len(r.judged) == HOPS
    kinds, lengths = _runs(r.series.phase)
    period = float(np.diff(r.series.frame_t).mean())
    first_stance = float(r.series.frame_t[sum(lengths[:3])])
    assert r.judged[0].start == pytest.approx(float(r.series.frame_t[lengths[0]]))
    assert r.judged[1].start == pytest.approx(first_stance + 65 * period)
    for h in r.judged:
        e = h.errors(r.planned_figures)
        assert abs(e["liftoff"]) < 0.005 and abs(e["apex"]) < 0.003
        assert "clearance" in h.reasons and "not at rest" in h.reasons
        assert h.rest_time < 0.5
    assert r.consecutive_ok() == 0 and not r.ok
    text = sil.summary(r)
    assert "hop 1: lift-off" in text and "hop 2: lift-off" in text and "fails (clearance" in text
    data = sil.result_to_dict(r)
    assert [h["why"] for h in data["hoprest"]["hops"]] == [h.why for h in r.judged]
    assert set(data["hoprest"]["hops"][0]["errors"]) == {"liftoff", "touchdown", "apex",
                                                         "landing_x"}


def test_the_loop_packs_the_requested_hops(shuffle_plan, shuffle_file):
    """The table is packed for the hops asked (the firmware ends the run), unless
    the options give the packing."""
    assert sil.pack_options(sil.SilOptions(hops=4)).hops == 4
    assert sil.pack_options(sil.SilOptions(hops=4, pack=PackOptions(hops=0))).hops == 0
    table = decode(sil.table_for(shuffle_file, sil.SilOptions(hops=3)))
    assert table.hops == 3
    assert table.phases[2].stop_frames == fs.rest_start(shuffle_plan[0]) + 1


def test_the_firmware_ends_the_run_with_the_robot_at_rest(shuffle_loop, shuffle_plan,
                                                          shuffle_file, loop_fw):
    """The firmware's own end of the run: after the last touchdown the landing and
    settling frames play and the stand is held (done); the robot does not fall, its
    sole stays down after the touchdown (no contact lost for 10 ms) and it is at
    rest (|v_COG| < 1 cm/s, heel and toe down) when the run is judged. It is the run
    of a table that hops on, stopped by the loop (the loop before the firmware ended
    runs itself), frame for frame: the same pulses, the same motion, the same
    judgement."""
    plan, _, sv = shuffle_plan
    r = shuffle_loop
    s = r.series
    assert not r.fell
    kinds, lengths = _runs(s.phase)
    done = s.phase == L.STATE_DONE
    assert kinds[-1] == L.STATE_DONE and done.sum() == lengths[-1]
    assert lengths[-1] > round(plan.rest * sv.frame_rate)          # the rest, at least
    assert (s.pulses[done] == fs.plan_ticks(plan, plan.stand)).all()
    last = r.judged[-1]
    assert last.contact_gap < 0.010 and "contact lost" not in last.reasons
    assert last.rest_time > 0.0
    assert s.contact[-1]
    strong = dataclasses.replace(sv, stall_torque=3 * sv.stall_torque)
    on = sil.run_sil(shuffle_file, loop_fw, sil.SilOptions(hops=HOPS, servo=strong,
                                                           pack=PackOptions(hops=0)))
    assert L.STATE_DONE not in on.series.phase
    # The frame starting at the stop differs (the hop-on table's next push-off), but
    # its pulses end after the loop stopped: no servo ever takes them.
    assert np.array_equal(on.series.pulses[:-1], s.pulses[:-1])
    assert on.series.frame_t[-1] + s.pulses[-1].min() / L.TIMER_HZ > s.t[-1]
    assert np.array_equal(on.series.t, s.t) and np.array_equal(on.series.cog, s.cog)
    assert on.judged == r.judged


def test_a_run_ended_at_the_touchdown_makes_the_robot_fall(shuffle_plan, shuffle_file,
                                                           loop_fw):
    """Why the run ends after the landing: the same table with stop_frames 0 (format
    1's end, the hold posture from the last touchdown on, here the stand) skips the
    landing frames, and the robot bounces off its last landing and falls."""
    _, _, sv = shuffle_plan
    options = sil.SilOptions(hops=HOPS, servo=dataclasses.replace(
        sv, stall_torque=3 * sv.stall_torque))
    table = decode(sil.table_for(shuffle_file, options))
    abrupt = dataclasses.replace(table, phases=table.phases[:2] + (
        dataclasses.replace(table.phases[2], stop_frames=0),))
    r = sil.run_sil(shuffle_file, loop_fw, options, table=encode(abrupt))
    assert r.fell and "contact lost" in r.judged[-1].reasons
    assert "contact lost" not in r.judged[0].reasons


def _too_big(plan):
    """The plan with 700 one-frame stance pieces more: a segment each per joint (the
    table then outgrows the 16384-byte flash area)."""
    data = plan.to_dict()
    stand = np.array(plan.stand)
    for k in range(700):
        coeffs = np.zeros((3, 7))
        coeffs[:, 0] = stand + 0.01 * (k % 2)
        data["phases"].append({"name": "stance", "duration": 0.02, "ends_on": "time",
                               "servo_coeffs": coeffs.tolist()})
    return plan_from_dict(json.loads(json.dumps(data)))


def test_a_table_too_big_for_the_flash_area_is_refused_by_size(loop_fw, shuffle_file, tmp_path,
                                                               capsys):
    big = L.CAPACITY + 808
    with pytest.raises(sil.SilError, match=f"{big} bytes, .* holds {L.CAPACITY}"):
        sil.run_sil(shuffle_file, loop_fw, sil.SilOptions(hops=1), table=bytes(big))
    path = tmp_path / "big.json"
    write_plan(_too_big(shuffle_file), path)
    code = main(["sil", str(path), "--hops", "1", "--build-dir", str(loop_fw.elf.parent)])
    err = capsys.readouterr().err
    assert code == EXIT_INPUT
    assert "flash table area" in err and f"the firmware holds {L.CAPACITY}" in err
    assert "Traceback" not in err


def test_cli_sil_on_a_hop_to_rest_plan(loop_fw, shuffle_file, tmp_path, capsys):
    """`hopbot sil PLAN --hops 1`: the plan's figures, the hop judged with why it fails
    (the robot's own S777 cannot carry this plan), exit 1; -o writes the judged hops
    into sil.json; --compensate is refused (exit 2)."""
    path = tmp_path / "plan.json"
    write_plan(shuffle_file, path)
    build = ["--build-dir", str(loop_fw.elf.parent)]
    out = tmp_path / "out"
    code = main(["sil", str(path), "--hops", "1", *build, "-o", str(out), "--no-gif"])
    text = capsys.readouterr().out
    assert code == EXIT_VIOLATIONS
    assert "plan : lift-off" in text and "hop 1:" in text and "fails (" in text
    assert "0 of 1 requested hops count in a row" in text
    summary = json.loads((out / "sil.json").read_text())
    assert summary["consecutive_ok"] == 0 and len(summary["hoprest"]["hops"]) == 1
    assert summary["hoprest"]["hops"][0]["why"]
    assert main(["sil", str(path), "--hops", "1", "--compensate", *build]) == EXIT_INPUT
    assert "hop-to-rest plan" in capsys.readouterr().err
