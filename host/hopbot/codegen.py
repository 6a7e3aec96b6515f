"""The command line shared by the generators of files checked into the repo.

`table.layoutgen` (the trajectory table) and `link.protogen` (the link
protocol) each turn one TOML under shared/ into a C header and a Python
module; both write them with --write and report stale copies with --check.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path


def generator_main(module: str, generated: Callable[[Path], dict[Path, str]],
                   error: type[Exception], argv: list[str] | None = None,
                   command: str | None = None) -> int:
    """--write the generated files or --check them; exit 1 when stale, 2 on bad input.

    ``command`` is what a stale file's message says to run (default: this --write).
    """
    parser = argparse.ArgumentParser(prog=f"python -m {module}")
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument("--write", action="store_true")
    group.add_argument("--check", action="store_true")
    parser.add_argument("--root", type=Path, default=Path("."), metavar="DIR",
                        help="the hopbot checkout (default: the current directory)")
    args = parser.parse_args(argv)
    name = module.rsplit(".", 1)[-1]
    try:
        files = generated(args.root)
    except error as exc:
        print(f"{name}: {exc}", file=sys.stderr)
        return 2
    stale = []
    for path, text in files.items():
        if args.write:
            path.write_text(text)
        elif not path.exists() or path.read_text() != text:
            stale.append(path)
    for path in stale:
        print(f"{path} is stale: run {command or f'python -m {module} --write'}",
              file=sys.stderr)
    return 1 if stale else 0
