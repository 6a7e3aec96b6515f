"""The serial link end to end: the AVR firmware in simavr behind a real
pseudo-terminal (firmware/sim/link_sim.c) and the same `hopbot` CLI a user
runs; damaged uploads and power cuts during EEPROM saves in simavr.
"""

from __future__ import annotations

import binascii
import os
import pty
import re
import struct
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from pathlib import Path

import firmware_sim as fs
import link_host as lh
import numpy as np
import pytest
from test_link_host import _mutate, upload_stream

from hopbot import link
from hopbot.table import layout as L
from hopbot.table.codec import encode

SIM_CORRUPT = 40
STEADY_BYTES = 684          # the uploads' size (fixture `tables`)
SIM_POWER_CUTS = 200
FILLER = b"\xff" * 254


@pytest.fixture(scope="module")
def fw(tmp_path_factory):
    d = tmp_path_factory.mktemp("linkfw")
    try:
        firmware = fs.build(d)
    except fs.ToolchainMissing as exc:
        pytest.fail(str(exc))
    return firmware.elf, lh.build(d, "linksim")


@pytest.fixture(scope="module")
def tables(plan_dicts):
    """The built-in table, then three uploads: the stored steady cycle packed (684
    bytes, STEADY_BYTES, the size these timings and scripts are written for) with
    other idle times and hop counts."""
    from hopbot.planfile import plan_from_dict
    from hopbot.table.pack import pack_plan

    t, _ = pack_plan(plan_from_dict(plan_dicts["steady"]))
    out = [lh.default_table_bytes()] + [encode(replace(t, idle_frames=i, hops=h))
                                        for i, h in ((25, 3), (60, 0), (10, 7))]
    assert {len(d) for d in out[1:]} == {STEADY_BYTES}
    return out


class PtyBoard:
    def __init__(self, elf: Path, sim: Path, log: Path, *options: str):
        self.log = log
        self.err = open(log.with_suffix(".err"), "w+")
        self.proc = subprocess.Popen([str(sim), str(elf), "--pty", "--log", str(log),
                                      *options],
                                     stdout=subprocess.PIPE, stderr=self.err, text=True)
        m = None
        for _ in range(20):          # simavr's own "Loaded ..." lines come first
            line = self.proc.stdout.readline()
            m = re.match(r"pty=(\S+)", line)
            if m or not line:
                break
        assert m, "link_sim did not open a pty"
        self.port = m.group(1)

    def close(self) -> str:
        self.proc.terminate()
        out, _ = self.proc.communicate(timeout=10)
        self.err.seek(0)
        return out + self.err.read()


@pytest.fixture()
def board(fw, tmp_path):
    b = PtyBoard(*fw, tmp_path / "uart.log")
    yield b
    text = b.close()
    assert "crash" not in text.lower()


def hopbot(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "hopbot.cli", *args], capture_output=True,
                          text=True, timeout=120)


def test_cli_end_to_end(board, tables, tmp_path, plan_dicts):
    """upload (with read-back), status, start, stop through the real CLI and pty."""
    import json
    import time

    r = hopbot("status", "--port", board.port)
    assert r.returncode == 0, r.stderr
    assert "built-in flash table" in r.stdout
    # The built-in table idles 25 frames (0.5 s) and then hops: on a loaded
    # machine this first status may already come after the launch.
    assert re.search(r"state: (idle|launch|flight|stance|done)", r.stdout), r.stdout
    path = tmp_path / "t.hbt"
    path.write_bytes(tables[1])
    r = hopbot("upload", "--port", board.port, str(path), "--start", "2")
    assert r.returncode == 0, r.stderr
    assert "verified and active" in r.stdout and "started: a run of 2 hops" in r.stdout
    assert f"{STEADY_BYTES}/{STEADY_BYTES} bytes" in r.stderr
    # Upload + commit in simulated time against the raw line time (10 bits
    # per byte): docs/benchmarks.md quotes `make bench-link` (1.4x); this
    # bound is loose because host stalls on a loaded CI machine count too.
    from bench_link import upload_cycles
    (cycles,) = upload_cycles(board.log)
    assert cycles / 16e6 < 3.0 * STEADY_BYTES * 10 / 250_000, cycles
    r = hopbot("status", "--port", board.port)
    crc = struct.unpack_from("<H", tables[1], len(tables[1]) - 2)[0]
    assert f"EEPROM slot 0, id 1, {STEADY_BYTES} bytes, CRC {crc:#06x}" in r.stdout, r.stdout
    assert "state: stopped" not in r.stdout          # started
    r = hopbot("stop", "--port", board.port)
    assert r.returncode == 0, r.stderr
    r = hopbot("status", "--port", board.port)
    assert "state: stopped (holding)" in r.stdout
    r = hopbot("start", "--port", board.port, "--hops", "1")
    assert r.returncode == 0
    for _ in range(40):                               # 25 idle frames, then launch
        time.sleep(0.25)
        r = hopbot("status", "--port", board.port)
        if "state: idle" not in r.stdout:
            break
    assert re.search(r"state: (launch|flight|stance|done)", r.stdout), r.stdout
    # A plan JSON is packed on the way; it goes to the other slot.
    plan = tmp_path / "plan.json"
    plan.write_text(json.dumps(plan_dicts["steady"], default=float))
    r = hopbot("upload", "--port", board.port, str(plan))
    assert r.returncode == 0, r.stderr
    assert "packed" in r.stderr
    r = hopbot("status", "--port", board.port)
    assert "EEPROM slot 1, id 2" in r.stdout and "state: stopped" in r.stdout
    # Stop works in every state, twice in a row too.
    for _ in range(2):
        assert hopbot("stop", "--port", board.port).returncode == 0


def test_start_runs_to_the_rest_posture_and_starts_again(fw, tmp_path):
    """`hopbot start --hops 1` on the built-in table (the default hop-to-rest plan),
    the foot switch held closed: after the touchdown the board is still in its
    stance with the hop landed, and refuses another start (moving); then the run
    is done (its pulses: tests/test_firmware.py), and a start from there begins a
    new run from idle."""
    import time

    from hopbot.table.codec import decode

    table = decode(lh.default_table_bytes())
    assert table.phases[2].stop_frames > 0       # a run that ends after its landing
    board = PtyBoard(*fw, tmp_path / "uart.log")
    try:
        assert hopbot("stop", "--port", board.port).returncode == 0
        r = hopbot("start", "--port", board.port, "--hops", "1")
        assert r.returncode == 0, r.stderr
        assert "started: a run of 1 hop" in r.stdout
        t = link.SerialTransport(board.port)
        c = link.Client(t)
        c.handshake()
        seen = []
        busy = None
        t0 = time.monotonic()
        while time.monotonic() - t0 < 60:
            st = c.status()
            seen.append((st.state, st.hops_landed))
            if (st.state, st.hops_landed) == (L.KIND_STANCE, 1) and busy is None:
                with pytest.raises(link.DeviceError) as exc:
                    c.start(1)
                busy = exc.value.status
            if st.state == L.STATE_DONE:
                break
            time.sleep(0.05)
        assert (L.KIND_STANCE, 1) in seen and seen[-1] == (L.STATE_DONE, 1), seen
        assert busy == link.E_BUSY
        c.start(1)
        assert c.status().state in (L.STATE_IDLE, L.KIND_LAUNCH), seen
        t.close()
    finally:
        text = board.close()
    assert "crash" not in text.lower()


def test_cli_refused_table_and_errors(board, tables, tmp_path):
    data = bytearray(tables[2])
    struct.pack_into("<H", data, 22, 900)             # ankle min_tick 450 us
    struct.pack_into("<H", data, len(data) - 2, binascii.crc_hqx(bytes(data[:-2]), 0))
    path = tmp_path / "bad.hbt"
    path.write_bytes(bytes(data))
    r = hopbot("upload", "--port", board.port, str(path))
    assert r.returncode == 7, (r.stdout, r.stderr)
    assert "servo range" in r.stderr and "previous table stays active" in r.stderr
    r = hopbot("status", "--port", board.port)
    assert "built-in flash table" in r.stdout and "last refused table: a joint clamp" in r.stdout
    assert hopbot("stop", "--port", board.port).returncode == 0
    assert hopbot("start", "--port", board.port, "--hops", "0").returncode == 0
    r = hopbot("start", "--port", board.port)               # hops continuously
    assert r.returncode == 8 and "moving" in r.stderr
    assert hopbot("status", "--port", "/dev/does-not-exist").returncode == 4
    master, slave = pty.openpty()
    try:
        r = hopbot("status", "--port", os.ttyname(slave), "--timeout", "0.02")
        assert r.returncode == 5 and "no answer" in r.stderr
    finally:
        os.close(master)
        os.close(slave)


def _sim(fw, *args: str) -> dict[str, str]:
    elf, sim = fw
    res = subprocess.run([str(sim), str(elf), *args], capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0, res.stderr
    return dict(kv.split("=", 1) for line in res.stdout.splitlines() for kv in line.split()
                if "=" in kv)


def _requests(seq: int, length: int) -> bytes:
    out = link.encode_frame(seq, link.CMD_STATUS)
    for i, off in enumerate(range(0, length, 200)):
        out += link.encode_frame(seq + 1 + i, link.CMD_READ,
                                 struct.pack("<HB", off, min(200, length - off)))
    return out


def _answers(data: bytes, seq: int, length: int) -> tuple[link.Status | None, bytes]:
    frames = [f for f in link.FrameParser().feed(data) if f is not None]
    st = None
    table = bytearray()
    for f in frames:
        if f.cmd == link.CMD_STATUS | link.REPLY and f.seq == seq and f.payload[0] == 0:
            st = link.Status.unpack(f.payload)
        if f.cmd == link.CMD_READ | link.REPLY and seq < f.seq <= seq + 4 and \
                f.payload[0] == 0:
            table += f.payload[1:]
    return st, bytes(table)


def _image(fw, tmp: Path, table: bytes | None) -> Path:
    """EEPROM image after uploading table in simavr (None: blank)."""
    out = tmp / f"ee-{len(list(tmp.iterdir()))}.bin"
    if table is None:
        out.write_bytes(b"\xff" * 4096)
        return out
    (tmp / "s.bin").write_bytes(b"".join(upload_stream(table, 0)))
    _sim(fw, "--script", str(tmp / "s.bin"), "--cycles", "3000000", "--eeprom-out", str(out))
    return out


def test_sim_damaged_uploads(fw, tables, tmp_path):
    """Damaged upload sessions in simavr: the board keeps the old table or
    takes the new one whole; a clean upload right after always goes through.
    The old table is an EEPROM slot's (the scripts read its bytes back); with
    only the built-in table to keep, the host build's 1200 damaged uploads
    cover it (tests/test_link_host.py)."""
    rng = np.random.default_rng(5)
    images = {1: _image(fw, tmp_path, tables[1]), 3: _image(fw, tmp_path, tables[3])}

    def case(n: int) -> tuple[int, str]:
        with tempfile.TemporaryDirectory() as d:
            d = Path(d)
            old = 3 if n % 2 else 1
            new = 2
            stream, kinds = _mutate(upload_stream(tables[new], int(rng.integers(200))), rng)
            script = stream + FILLER + _requests(200, STEADY_BYTES) + FILLER + \
                b"".join(upload_stream(tables[3], 210)) + _requests(230, STEADY_BYTES)
            (d / "in.bin").write_bytes(script)
            _sim(fw, "--eeprom-in", str(images[old]), "--script",
                 str(d / "in.bin"), "--cycles", "6000000", "--tx-out", str(d / "out.bin"))
            out = (d / "out.bin").read_bytes()
            st, mid = _answers(out, 200, STEADY_BYTES)
            st2, end = _answers(out, 230, STEADY_BYTES)
            assert st is not None and st2 is not None, (n, kinds)
            assert mid in (tables[old], tables[new]), (n, kinds)
            assert (st.table_len, st.table_crc) == \
                (STEADY_BYTES, struct.unpack_from("<H", mid, STEADY_BYTES - 2)[0])
            assert end == tables[3], (n, kinds)
            return (mid == tables[new]), str(kinds)

    with ThreadPoolExecutor(max_workers=os.cpu_count() or 2) as pool:
        results = list(pool.map(case, range(SIM_CORRUPT)))
    kept = sum(1 for took, _ in results if not took)
    assert kept > SIM_CORRUPT // 3
    print(f"simavr damaged sessions {SIM_CORRUPT}: old kept {kept}")


def test_sim_power_cuts_during_eeprom_saves(fw, tables, tmp_path):
    """avr_reset() at random cycles while an upload is saved to EEPROM in the
    background, each byte write taking the ATmega128's 8.5 ms (half uniformly
    over the save, half right at an EEPROM byte write): every boot plays a
    complete valid table, the old or the new, never a mix; a cut before the
    save's last write (the slot header's CRC byte) boots the old one. The old
    table is an EEPROM slot's, in the other slot or in the slot being written
    (the host build's 1000 power cuts cover the built-in one,
    tests/test_link_host.py)."""
    rng = np.random.default_rng(11)
    img_a = _image(fw, tmp_path, tables[1])
    images = {1: img_a, 3: _image(fw, tmp_path, tables[3])}
    (tmp_path / "up.bin").write_bytes(b"".join(upload_stream(tables[2], 0)))
    (tmp_path / "after.bin").write_bytes(_requests(100, STEADY_BYTES))
    ee = ("--ee-write-cycles", str(lh.EE_WRITE_CYCLES))
    # Dry run: the cycles of the EEPROM writes of this upload.
    kv = _sim(fw, "--eeprom-in", str(img_a), "--script", str(tmp_path / "up.bin"), "--cycles",
              str(3_000_000 + (STEADY_BYTES + 30) * lh.EE_WRITE_CYCLES), "--log",
              str(tmp_path / "dry.log"), *ee)
    assert kv["ee_early"] == "0"       # the writer waits for each write to end
    writes = [int(line.split()[0]) for line in (tmp_path / "dry.log").read_text().splitlines()
              if " ee " in line]
    assert len(writes) >= 600          # bytes the slot already holds are skipped
    assert min(np.diff(writes)) >= lh.EE_WRITE_CYCLES
    # Uniform over the save and a tenth beyond its last write; or at a byte
    # write (during the 8.5 ms it takes), a third of those at one of the 8
    # header bytes written last.
    lo, hi = writes[0], writes[-1] + (writes[-1] - writes[0]) // 10
    plan = []
    for n in range(SIM_POWER_CUTS):
        if n % 2:
            at = int(rng.integers(lo, hi))
        else:
            pool = writes[-8:] if n % 3 == 0 else writes
            at = pool[int(rng.integers(len(pool)))] + int(rng.integers(0, lh.EE_WRITE_CYCLES))
        plan.append((n, at))

    def case(item: tuple[int, int]) -> str:
        n, at = item
        old = 1 if n % 4 else 3              # a quarter start from another table
        with tempfile.TemporaryDirectory() as d:
            out = Path(d) / "out.bin"
            _sim(fw, "--eeprom-in", str(images[old]), "--script",
                 str(tmp_path / "up.bin"), "--reset-at", str(at), "--after-reset",
                 str(tmp_path / "after.bin"), "--cycles", str(at + 2_500_000),
                 "--tx-out", str(out), *ee)
            st, table = _answers(out.read_bytes(), 100, STEADY_BYTES)
        assert st is not None, (n, at)
        assert table in (tables[old], tables[2]), (n, at)
        assert st.table_crc == struct.unpack_from("<H", table, STEADY_BYTES - 2)[0]
        if at < writes[-1]:
            assert table == tables[old], (n, at)
        return "new" if table == tables[2] else "old"

    with ThreadPoolExecutor(max_workers=os.cpu_count() or 2) as pool:
        results = list(pool.map(case, plan))
    assert results.count("old") > 20 and results.count("new") > 5, results.count("new")
    print(f"simavr power cuts {SIM_POWER_CUTS}: old {results.count('old')}, "
          f"new {results.count('new')}")


def test_table_plays_while_it_is_saved(fw, tables, tmp_path):
    """With 8.5 ms EEPROM writes: right after the commit the new table is active and
    the robot starts on it while the save runs; a second upload's begin is refused
    (saving) until the save is done, then goes through; a reset then boots it."""
    up = upload_stream(tables[1], 0)
    first = b"".join(up) + link.encode_frame(20, link.CMD_STATUS) + \
        link.encode_frame(21, link.CMD_START, struct.pack("<H", 0)) + \
        link.encode_frame(22, link.CMD_STATUS) + \
        link.encode_frame(23, link.CMD_BEGIN, struct.pack("<HH", STEADY_BYTES, 0))
    later = link.encode_frame(30, link.CMD_STATUS) + \
        b"".join(upload_stream(tables[2], 40)) + link.encode_frame(50, link.CMD_STATUS)
    (tmp_path / "a.bin").write_bytes(first)
    (tmp_path / "b.bin").write_bytes(later)
    save = (STEADY_BYTES + 30) * lh.EE_WRITE_CYCLES  # > table + 16 writes of 8.5 ms
    ee = tmp_path / "ee.bin"
    kv = _sim(fw, "--script", str(tmp_path / "a.bin"), "--later", str(tmp_path / "b.bin"),
              "--later-at", str(2_000_000 + save), "--cycles", str(4_000_000 + 2 * save),
              "--ee-write-cycles", str(lh.EE_WRITE_CYCLES), "--tx-out", str(tmp_path / "o"),
              "--eeprom-out", str(ee))
    assert kv["ee_early"] == "0"
    assert 0 < int(kv["work_max"]) <= 1000     # hopping while the EEPROM is written
    got = {(f.seq, f.cmd): f.payload for f in
           link.FrameParser().feed((tmp_path / "o").read_bytes()) if f}
    status = {seq: link.Status.unpack(got[seq, link.CMD_STATUS | link.REPLY])
              for seq in (20, 22, 30, 50)}
    commit = got[len(up) - 1, link.CMD_COMMIT | link.REPLY]
    assert commit == bytes([link.OK])
    # Active and playing at once, long before it is saved.
    assert status[20].source == link.SRC_SLOT0 and status[20].table_len == STEADY_BYTES
    assert status[20].save_left > 600 and status[22].save_left > 600
    assert got[21, link.CMD_START | link.REPLY] == bytes([link.OK])
    assert status[22].state != link.STATE_STOPPED
    assert got[23, link.CMD_BEGIN | link.REPLY] == bytes([link.E_SAVING])
    assert (status[30].save_left, status[30].save_failed) == (0, 0)
    assert status[50].source == link.SRC_SLOT1 and status[50].table_id == 2
    # Booted from the image after the second save: its table.
    (tmp_path / "r.bin").write_bytes(_requests(60, STEADY_BYTES))
    _sim(fw, "--eeprom-in", str(ee), "--script", str(tmp_path / "r.bin"), "--cycles",
         str(4_000_000 + save), "--tx-out", str(tmp_path / "r"))
    st, table = _answers((tmp_path / "r").read_bytes(), 60, STEADY_BYTES)
    assert st is not None and (st.source, st.table_id) == (link.SRC_SLOT1, 2)
    assert table == tables[2]


def test_client_waits_for_a_running_save(fw, tables, tmp_path):
    """Two uploads in a row through the pty, EEPROM writes of 8.5 ms: the second
    begin finds the first table still being saved (simulated time runs at wall
    time here); the client waits for the save and then uploads."""
    import time

    board = PtyBoard(*fw, tmp_path / "uart.log", "--ee-write-cycles", str(lh.EE_WRITE_CYCLES))
    try:
        t = link.SerialTransport(board.port)
        c = link.Client(t)
        c.handshake()
        c.upload(tables[1])
        assert c.status().save_left > 600
        t0 = time.monotonic()
        c.upload(tables[2])
        waited = time.monotonic() - t0
        st = c.status()
        t.close()
    finally:
        board.close()
    assert waited > 3.0                 # most of the first save's ~5.8 s
    assert (st.source, st.table_id, st.table_len) == (link.SRC_SLOT1, 2, STEADY_BYTES)
    sent = bytes(int(line.split()[2], 16) for line in
                 (tmp_path / "uart.log").read_text().splitlines() if " tx " in line)
    begins = [f.payload for f in link.FrameParser().feed(sent)
              if f and f.cmd == link.CMD_BEGIN | link.REPLY]
    assert begins == [bytes([link.OK]), bytes([link.E_SAVING]), bytes([link.OK])]


def test_frame_budget_with_an_eeprom_table(fw, tables, tmp_path):
    """Played from the RAM copy of an EEPROM slot, the frame computation stays
    within the 1000-cycle budget over 6 s of hops (foot switch held closed)."""
    img = _image(fw, tmp_path, tables[0])
    kv = _sim(fw, "--eeprom-in", str(img), "--cycles", str(16_000_000 * 6))
    assert int(kv["work_frames"]) >= 290
    assert 0 < int(kv["work_max"]) <= 1000, kv


def test_ring_overflow_is_counted_and_survived(fw, tables, tmp_path):
    """Requests keep coming while the board sends long replies (the script is
    not paused): bytes are lost in the full receive ring, counted as UART
    errors, and the board still answers afterwards."""
    reads = b"".join(link.encode_frame(i, link.CMD_READ, struct.pack("<HB", 0, 240))
                     for i in range(40))
    (tmp_path / "in.bin").write_bytes(reads)
    (tmp_path / "later.bin").write_bytes(FILLER + link.encode_frame(90, link.CMD_STATUS))
    # 40 replies take ~0.4 s of line time; the status request comes after.
    _sim(fw, "--script", str(tmp_path / "in.bin"), "--no-pace", "--later",
         str(tmp_path / "later.bin"), "--later-at", "12000000", "--cycles", "16000000",
         "--tx-out", str(tmp_path / "out.bin"))
    frames = [f for f in link.FrameParser().feed((tmp_path / "out.bin").read_bytes()) if f]
    reads_ok = [f for f in frames if f.cmd == link.CMD_READ | link.REPLY]
    status = [f for f in frames if f.cmd == link.CMD_STATUS | link.REPLY and f.seq == 90]
    assert 0 < len(reads_ok) < 40
    assert all(f.payload[1:] == tables[0][:240] for f in reads_ok)
    assert len(status) == 1
    st = link.Status.unpack(status[0].payload)
    assert st.rx_errors > 0
    assert st.fault == 0 and st.state == L.STATE_IDLE        # no watchdog reset


def test_baud_rate_is_a_build_option(tmp_path):
    """BAUD=500000 builds and talks; a rate 16 MHz cannot make exactly with U2X
    (115200) does not build."""
    res = subprocess.run(["make", "-s", "-C", str(lh.FIRMWARE), f"BUILD={tmp_path / 'b'}",
                          "BAUD=500000", "all", "linksim"], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    (tmp_path / "in.bin").write_bytes(link.encode_frame(7, link.CMD_IDENTIFY))
    kv = _sim((tmp_path / "b" / "hopbot.elf", tmp_path / "b" / "link_sim"), "--script",
              str(tmp_path / "in.bin"), "--cycles", "2000000", "--tx-out",
              str(tmp_path / "out.bin"))
    assert kv["state"]
    (reply,) = [f for f in link.FrameParser().feed((tmp_path / "out.bin").read_bytes()) if f]
    assert reply.seq == 7 and reply.payload[:2] == bytes([0, link.VERSION])
    res = subprocess.run(["make", "-s", "-C", str(lh.FIRMWARE), f"BUILD={tmp_path / 'c'}",
                          "BAUD=115200", "all"], capture_output=True, text=True)
    assert res.returncode != 0 and "baud_is_exact" in res.stderr
