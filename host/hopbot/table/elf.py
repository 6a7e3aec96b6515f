"""Symbol addresses of the firmware ELF (avr-nm), for the simulation tools."""

from __future__ import annotations

import subprocess
from pathlib import Path


class ElfSymbolError(ValueError):
    """The ELF has no such symbol: the firmware and the tool disagree."""


def symbol_address(elf: Path, name: str) -> int:
    """The address avr-nm gives for ``name`` in ``elf``."""
    out = subprocess.run(["avr-nm", str(elf)], check=True, capture_output=True,
                         text=True).stdout
    for line in out.splitlines():
        parts = line.split()
        if len(parts) == 3 and parts[2] == name:
            return int(parts[0], 16)
    raise ElfSymbolError(f"symbol {name} not in {elf}: rebuild the firmware")
