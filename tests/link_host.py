"""The firmware's link, store and validator compiled for the host (liblinkhost.so),
driven through ctypes, with a transport the real hopbot.link.Client can use.

Shared by tests/test_link_host.py and tests/test_fuzz.py.
"""

from __future__ import annotations

import ctypes
import re
import shutil
import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
FIRMWARE = REPO / "firmware"
EE_SIZE = 4096
# One EEPROM byte write from the CPU on the ATmega128: 8448 cycles of the
# calibrated 1 MHz RC oscillator, 8.5 ms typical, whatever the CPU clock
# (datasheet 2467, section "EEPROM Data Memory", table "EEPROM Programming
# Time").
# simavr finishes a write at once; link_sim --ee-write-cycles restores it.
EE_WRITE_S = 0.0085
EE_WRITE_CYCLES = round(EE_WRITE_S * 16e6)       # 136000 at 16 MHz


def build(build_dir: Path, target: str = "hostlib") -> Path:
    if shutil.which("cc") is None:
        raise RuntimeError("needs a host C compiler: run `make firmware-deps`")
    res = subprocess.run(["make", "-s", "-C", str(FIRMWARE), f"BUILD={build_dir}", target],
                         capture_output=True, text=True)
    if res.returncode:
        raise RuntimeError(f"{target} build failed:\n{res.stdout}\n{res.stderr}")
    return build_dir / {"hostlib": "liblinkhost.so", "fuzzer": "fuzz_link",
                        "linksim": "link_sim"}[target]


def default_table_bytes() -> bytes:
    text = (FIRMWARE / "default_table.h").read_text()
    body = text[text.index("{"):text.rindex("}")]
    return bytes(int(x, 16) for x in re.findall(r"0x[0-9a-f]{2}", body))


class Board:
    """One simulated board: fake EEPROM (kept across power cycles), link state."""

    def __init__(self, lib_path: Path):
        lib = ctypes.CDLL(str(lib_path))
        lib.hl_eeprom.restype = ctypes.POINTER(ctypes.c_uint8 * EE_SIZE)
        lib.hl_feed.argtypes = [ctypes.c_char_p, ctypes.c_uint]
        lib.hl_take_tx.argtypes = [ctypes.c_char_p, ctypes.c_uint]
        lib.hl_take_tx.restype = ctypes.c_uint
        lib.hl_active.argtypes = [ctypes.c_char_p, ctypes.c_uint, ctypes.POINTER(ctypes.c_int)]
        lib.hl_active.restype = ctypes.c_uint
        lib.hl_fail_after.argtypes = [ctypes.c_long, ctypes.c_ulong]
        lib.hl_validate.argtypes = [ctypes.c_char_p, ctypes.c_uint, ctypes.c_int]
        lib.hl_writes.restype = ctypes.c_ulong
        lib._crc_xmodem_update.argtypes = [ctypes.c_uint16, ctypes.c_uint8]
        lib._crc_xmodem_update.restype = ctypes.c_uint16
        self.lib = lib
        self.buf = ctypes.create_string_buffer(1 << 16)

    def erase(self) -> None:
        ctypes.memset(self.lib.hl_eeprom(), 0xFF, EE_SIZE)

    @property
    def eeprom(self) -> bytes:
        return bytes(self.lib.hl_eeprom().contents)

    @eeprom.setter
    def eeprom(self, image: bytes) -> None:
        ctypes.memmove(self.lib.hl_eeprom(), image, EE_SIZE)

    def power_on(self) -> int:
        return self.lib.hl_power_on()

    def feed(self, data: bytes) -> None:
        self.lib.hl_feed(data, len(data))

    def take(self) -> bytes:
        n = self.lib.hl_take_tx(self.buf, len(self.buf))
        return self.buf.raw[:n]

    def active(self) -> tuple[bytes, int]:
        src = ctypes.c_int()
        n = self.lib.hl_active(self.buf, len(self.buf), ctypes.byref(src))
        return self.buf.raw[:n], src.value

    def tick(self, n: int) -> None:
        self.lib.hl_tick(n)

    def fail_after(self, writes: int, seed: int) -> None:
        self.lib.hl_fail_after(writes, seed)

    @property
    def writes(self) -> int:
        return self.lib.hl_writes()

    @property
    def dead(self) -> bool:
        return bool(self.lib.hl_dead())


class BoardTransport:
    """hopbot.link Transport to a Board, on a virtual clock; optional noise
    functions mutate each write (host -> board) and each reply (board -> host)."""

    def __init__(self, board: Board, to_board=None, to_host=None):
        self.board = board
        self.to_board = to_board
        self.to_host = to_host
        self.now = 0.0

    def clock(self) -> float:
        return self.now

    def write(self, data: bytes) -> None:
        self.board.feed(self.to_board(data) if self.to_board else data)

    def read_some(self, timeout: float) -> bytes:
        out = self.board.take()
        if self.to_host and out:
            out = self.to_host(out)
        if not out:
            self.now += timeout      # nothing comes: the timeout passes,
            self.board.tick(20)      # 20 frame periods of silence at 50 Hz
        return out
