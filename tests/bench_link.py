"""Serial link figures for docs/benchmarks.md (`make bench-link`).

1. Upload of the default table at 250000 baud: hopbot.link.Client over the
   pty of firmware/sim/link_sim.c (simulated time held to wall time), each
   EEPROM byte write taking the ATmega128's 8.5 ms (--ee-write-cycles), a
   fresh board with a blank EEPROM per run. Timed in simulated cycles from the
   first byte of the upload-begin frame entering the UART to
   - playable: the last byte of the commit reply (the table is active), and
   - persisted: the end of the background save's last EEPROM write,
   against the raw line time of the table's bytes (10 bits per byte).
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
RUNS = 5


def upload_cycles(log: Path) -> list[int]:
    """Cycles from each upload-begin frame's first byte to its commit reply's end."""
    return [e - s for s, e in upload_spans(log)]


def upload_spans(log: Path) -> list[tuple[int, int]]:
    """(first byte of each upload-begin frame, last byte of its commit reply), cycles."""
    rows = [line.split() for line in log.read_text().splitlines()]
    rx = [(int(c), int(b, 16)) for c, d, b in rows if d == "rx"]
    tx = [(int(c), int(b, 16)) for c, d, b in rows if d == "tx"]
    starts = [rx[i][0] for i in range(len(rx) - 3)
              if rx[i][1] == link.SOF and rx[i + 1][1] == 4 and rx[i + 3][1] == link.CMD_BEGIN]
    ends = []
    for i in range(len(tx) - 4):
        if tx[i][1] == link.SOF and tx[i + 1][1] == 1 and \
                tx[i + 3][1] == link.CMD_COMMIT | link.REPLY and tx[i + 4][1] == link.OK:
            ends.append(tx[i + 6][0])       # SOF LEN SEQ CMD status CRC CRC
    return list(zip(starts, ends))


def ee_writes(log: Path) -> list[int]:
    """Cycles at which each EEPROM byte write started."""
    return [int(line.split()[0]) for line in log.read_text().splitlines() if " ee " in line]


def main() -> int:
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        fw = fs.build(tmp)
        sim = lh.build(tmp, "linksim")
        data = lh.default_table_bytes()
        playable, persisted, writes = [], [], []
        for run in range(RUNS):
            log = tmp / f"uart{run}.log"
            board = PtyBoard(fw.elf, sim, log, "--ee-write-cycles", str(lh.EE_WRITE_CYCLES))
            try:
                t = link.SerialTransport(board.port, BAUD)
                c = link.Client(t)
                ident = c.handshake()
                c.upload(data, ident.capacity)
                st = c.wait_saved()
                assert (st.table_len, st.save_left) == (len(data), 0)
                assert c.read_table(len(data)) == data
                t.close()
            finally:
                board.close()
            ((start, end),) = upload_spans(log)
            ee = ee_writes(log)
            assert ee[0] > end              # the save starts after the commit reply
            playable.append((end - start) / 16e6)
            persisted.append((ee[-1] + lh.EE_WRITE_CYCLES - start) / 16e6)
            writes.append(len(ee))
        raw = len(data) * 10 / BAUD
        med = statistics.median
        print(f"upload of the default table ({len(data)} bytes) at {BAUD} baud, {RUNS} runs, "
              f"blank EEPROM, EEPROM writes of {lh.EE_WRITE_S * 1000:g} ms: playable "
              f"{med(playable) * 1000:.1f} ms median ({min(playable) * 1000:.1f}.."
              f"{max(playable) * 1000:.1f}) = {med(playable) / raw:.2f} x the raw line time "
              f"{raw * 1000:.2f} ms ({min(playable) / raw:.2f}..{max(playable) / raw:.2f}; "
              f"goal <= 2); persisted {med(persisted):.2f} s median "
              f"({min(persisted):.2f}..{max(persisted):.2f}) after {med(writes):.0f} EEPROM "
              "writes in the background")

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
