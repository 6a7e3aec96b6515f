"""Trajectory tables: `pack` a plan into one, `expect` its pulses, read one from a file."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from hopbot.cli.args import output_file
from hopbot.cli.exits import EXIT_OK

if TYPE_CHECKING:
    from hopbot.table.codec import Table


def cmd_pack(args: argparse.Namespace) -> int:
    """Pack a plan JSON into a firmware trajectory table (pack.py)."""
    from hopbot.planfile import read_plan
    from hopbot.table.codec import encode
    from hopbot.table.pack import PackOptions, c_header, pack_plan

    options = PackOptions(frame_rate=args.frame_rate, idle=args.idle, hops=args.hops,
                          debounce=args.debounce_ms / 1000.0, blank=args.blank)
    table, report = pack_plan(read_plan(args.plan), options)
    data = encode(table)
    output_file(args.output).write_bytes(data)
    if args.c_header:
        output_file(args.c_header).write_text(
            c_header(data, f"hopbot pack {args.plan}", report))
    print(report.describe())
    from hopbot.link.client import UPLOAD_CAPACITY
    if len(data) > UPLOAD_CAPACITY:
        print(f"hopbot: warning: {len(data)} bytes exceed the {UPLOAD_CAPACITY} bytes "
              "`hopbot upload` can send; it fits the built-in flash table (--c-header)",
              file=sys.stderr)
    print(f"table written to {args.output}"
          + (f", C header to {args.c_header}" if args.c_header else ""))
    return EXIT_OK


def cmd_expect(args: argparse.Namespace) -> int:
    """Pulses the firmware emits for a table and a contact timeline (table/expect.py)."""
    from hopbot.table import expect as fm

    table = _decode_file(args.table)
    timeline = fm.read_timeline(args.contacts)
    for hazard in fm.hazards(table, timeline):
        print(f"hopbot: warning: {hazard}: the firmware may differ by a frame there",
              file=sys.stderr)
    run = fm.simulate(table, timeline, frames=args.frames, fault=args.fault)
    output_file(args.output).write_text(fm.to_csv(table, run))
    print(f"{len(run.pulses)} frames, {len(run.touchdowns)} touchdowns"
          + (f", done at frame {run.done_frame}" if run.done_frame is not None else "")
          + f"; written to {args.output}")
    return EXIT_OK


def table_bytes(path: str) -> bytes:
    """A .hbt file as is, or a plan JSON packed with the default options."""
    from hopbot.planfile import read_plan
    from hopbot.table import layout as L
    from hopbot.table.codec import encode
    from hopbot.table.pack import pack_plan

    data = _read_bytes(path, "table or plan")
    if data[:4] == L.MAGIC.to_bytes(4, "little"):
        _decode_file(path, data)   # refuse a broken file before the board does
        return data
    table, report = pack_plan(read_plan(path))
    print(f"packed {path}: {report.table_bytes} bytes, {report.segments} segments",
          file=sys.stderr)
    return encode(table)


def _read_bytes(path: str, what: str) -> bytes:
    from hopbot.planfile import PlanFileError

    try:
        return Path(path).read_bytes()
    except OSError as exc:
        raise PlanFileError(f"cannot read {what} {path}: {exc.strerror}") from exc


def _decode_file(path: str, data: bytes | None = None) -> Table:
    """The table in the file ``path`` (or its bytes ``data``), decoded; a TableError
    names the file."""
    from hopbot.table.codec import TableError, decode

    try:
        return decode(_read_bytes(path, "table") if data is None else data)
    except TableError as exc:
        raise TableError(f"{path}: {exc}") from exc
