"""Progress of the long commands (``limits``, ``robustness``, ``sil --tune``) on stderr.

On a terminal a tqdm bar: the step count, the last step's result and, when
the number of steps is known, the time left. When the stream is not a
terminal (piped, a log file, CI) one line per finished step instead, so a
log shows each step when it ends and no carriage-return noise.
"""

from __future__ import annotations

import sys
from types import TracebackType
from typing import Any, TextIO


class Progress:
    """The steps of one long command, shown on ``stream`` (default: stderr)."""

    def __init__(self, desc: str, total: int | None = None, unit: str = "step",
                 stream: TextIO | None = None) -> None:
        self.desc = desc
        self.total = total
        self.unit = unit
        self.stream: TextIO = sys.stderr if stream is None else stream
        self.done = 0
        self._bar: Any = None
        if self.stream.isatty():
            from tqdm import tqdm

            self._bar = tqdm(total=total, desc=desc, unit=unit, file=self.stream,
                             dynamic_ncols=True)

    def step(self, text: str = "") -> None:
        """One step done; ``text`` says what it found."""
        self.done += 1
        if self._bar is not None:
            self._bar.set_postfix_str(text, refresh=False)
            self._bar.update(1)
            return
        of = f"/{self.total}" if self.total else ""
        print(f"{self.desc}: {self.unit} {self.done}{of}" + (f": {text}" if text else ""),
              file=self.stream, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()
