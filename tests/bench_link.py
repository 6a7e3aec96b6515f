"""Serial link figures for docs/benchmarks.md (`make bench-link`).

1. Upload + commit of the default table at 250000 baud: hopbot.link.Client over
   the pty of firmware/sim/link_sim.c (simulated time held to wall time), timed
   in simulated cycles from the first byte of the upload-begin frame entering
   the UART to the last byte of the commit reply, against the raw line time of
   the table's bytes (10 bits per byte).
2. Frame computation (PC0 high) when the table is played from the RAM copy of
   an EEPROM slot, against the flash table, over 6 s of hopping with the foot
   switch closed.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import firmware_sim as fs  # noqa: E402
import link_host as lh  # noqa: E402
from test_link_host import upload_stream  # noqa: E402
from test_link_sim import PtyBoard  # noqa: E402

from hopbot import link  # noqa: E402

BAUD = 250_000
RUNS = 7


def upload_cycles(log: Path) -> list[int]:
    """Cycles from each upload-begin frame's first byte to its commit reply's end."""
    rows = [line.split() for line in log.read_text().splitlines()]
    rx = [(int(c), int(b, 16)) for c, d, b in rows if d == "rx"]
    tx = [(int(c), int(b, 16)) for c, d, b in rows if d == "tx"]
    starts = [rx[i][0] for i in range(len(rx) - 3)
              if rx[i][1] == link.SOF and rx[i + 1][1] == 4 and rx[i + 3][1] == link.CMD_BEGIN]
    ends = []
    for i in range(len(tx) - 4):
        if tx[i][1] == link.SOF and tx[i + 1][1] == 1 and \
                tx[i + 3][1] == link.CMD_COMMIT | link.REPLY:
            ends.append(tx[i + 6][0])       # SOF LEN SEQ CMD status CRC CRC
    return [e - s for s, e in zip(starts, ends)]


def main() -> int:
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        fw = fs.build(tmp)
        sim = lh.build(tmp, "linksim")
        data = lh.default_table_bytes()
        board = PtyBoard(fw.elf, sim, tmp / "uart.log")
        walls = []
        try:
            t = link.SerialTransport(board.port, BAUD)
            c = link.Client(t)
            ident = c.handshake()
            import time
            for _ in range(RUNS):
                t0 = time.perf_counter()
                c.upload(data, ident.capacity)
                walls.append(time.perf_counter() - t0)
                assert c.read_table(len(data)) == data
            t.close()
        finally:
            board.close()
        cyc = upload_cycles(tmp / "uart.log")
        assert len(cyc) == RUNS, cyc
        raw = len(data) * 10 / BAUD
        sims = [x / 16e6 for x in cyc]
        print(f"upload + commit of the default table ({len(data)} bytes) at {BAUD} baud, "
              f"{RUNS} runs: simulated {statistics.median(sims) * 1000:.1f} ms median "
              f"({min(sims) * 1000:.1f}..{max(sims) * 1000:.1f}), wall "
              f"{statistics.median(walls) * 1000:.1f} ms median; raw line time "
              f"{raw * 1000:.2f} ms; ratio {statistics.median(sims) / raw:.2f} median "
              f"({min(sims) / raw:.2f}..{max(sims) / raw:.2f}); goal <= 1.5")

        # Frame computation from RAM (EEPROM slot) and from flash.
        (tmp / "up.bin").write_bytes(b"".join(upload_stream(data, 0)))
        img = tmp / "ee.bin"
        subprocess.run([str(sim), str(fw.elf), "--script", str(tmp / "up.bin"), "--cycles",
                        "3000000", "--eeprom-out", str(img)], check=True, capture_output=True)
        blank = tmp / "blank.bin"
        blank.write_bytes(b"\xff" * 4096)
        for name, image in (("EEPROM slot (RAM copy)", img), ("flash", blank)):
            out = subprocess.run([str(sim), str(fw.elf), "--eeprom-in", str(image), "--cycles",
                                  str(16_000_000 * 6)], check=True, capture_output=True,
                                 text=True).stdout
            kv = dict(x.split("=") for line in out.splitlines() for x in line.split() if "=" in x)
            print(f"frame computation, table from {name}: mean {float(kv['work_mean']):.0f}, "
                  f"max {kv['work_max']} cycles over {kv['work_frames']} frames "
                  "(idle frames included; 6 s, switch closed)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
