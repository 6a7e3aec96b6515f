"""The board over the serial link: `upload`, `status`, `start` and `stop`."""

from __future__ import annotations

import argparse
import sys

from hopbot.cli.exits import (
    EXIT_DEVICE,
    EXIT_INTERRUPTED,
    EXIT_NO_ANSWER,
    EXIT_OK,
    EXIT_PORT,
    EXIT_REFUSED,
    EXIT_VERSION,
)
from hopbot.cli.table import table_bytes


def _link_errors(fn):
    """Serial link errors -> a message on stderr and a distinct exit code."""
    def run(args: argparse.Namespace) -> int:
        from hopbot import link

        codes = ((link.PortError, EXIT_PORT), (link.NoAnswer, EXIT_NO_ANSWER),
                 (link.VersionMismatch, EXIT_VERSION), (link.Refused, EXIT_REFUSED))
        try:
            return fn(args)
        except link.LinkError as exc:
            print(f"hopbot: {exc}", file=sys.stderr)
            return next((code for kind, code in codes if isinstance(exc, kind)), EXIT_DEVICE)
        except KeyboardInterrupt:
            print("hopbot: interrupted; an unfinished upload is never activated, the "
                  "board keeps its table", file=sys.stderr)
            return EXIT_INTERRUPTED
    run.__doc__ = fn.__doc__
    return run


def _connect(args: argparse.Namespace):
    """Open the port and check protocol version and table format."""
    from hopbot import link

    client = link.Client(link.SerialTransport(args.port, args.baud), timeout=args.timeout)
    return client, client.handshake()


def _upload_progress(done: int, total: int) -> None:
    width = 30
    fill = width * done // total
    print(f"\rupload [{'#' * fill}{'.' * (width - fill)}] {done}/{total} bytes",
          end="\n" if done == total else "", file=sys.stderr, flush=True)


def _run_text(hops: int | None) -> str:
    """What a started run does, for `start` and `upload --start`."""
    if hops is None:
        return "the table's hops"
    if hops == 0:
        return "hopping on until `hopbot stop` (hops 0)"
    return f"a run of {hops} hop{'s' if hops != 1 else ''}"


@_link_errors
def cmd_upload(args: argparse.Namespace) -> int:
    """Upload a table (or plan JSON), verify it by read-back, optionally start."""
    import time

    from hopbot.planfile import PlanFileError

    data = table_bytes(args.table)
    client, ident = _connect(args)
    if len(data) > ident.capacity:
        raise PlanFileError(f"{args.table}: the table needs {len(data)} bytes, the board "
                            f"takes {ident.capacity} over the link: pack it with a lower "
                            "--frame-rate, or build it in (hopbot pack --c-header)")
    t0 = time.perf_counter()
    client.upload(data, ident.capacity, progress=_upload_progress)
    took = time.perf_counter() - t0
    if client.read_table(len(data)) != data:
        from hopbot.link.client import LinkError
        raise LinkError("read-back differs from the uploaded table")
    st = client.status()
    print(f"table uploaded, verified and active: {len(data)} bytes in {took * 1000:.0f} ms, "
          f"id {st.table_id}, CRC {st.table_crc:#06x}; robot stopped (holding)")
    if args.start is not None:
        client.start(args.start)
        print(f"started: {_run_text(args.start)}")
    return EXIT_OK


@_link_errors
def cmd_status(args: argparse.Namespace) -> int:
    """Print the board's state, active table and link statistics."""
    client, ident = _connect(args)
    print(f"board: protocol {ident.proto_version}, table format {ident.format_version} "
          f"(hash {ident.format_hash:#010x}), upload capacity {ident.capacity} bytes")
    print(client.status().describe())
    return EXIT_OK


@_link_errors
def cmd_start(args: argparse.Namespace) -> int:
    """Start a run from stop, done or fault: the table's hops, or --hops N (0 = hop on)."""
    client, _ = _connect(args)
    client.start(args.hops)
    print(f"started: {_run_text(args.hops)}")
    return EXIT_OK


@_link_errors
def cmd_stop(args: argparse.Namespace) -> int:
    """Hold the landing posture now, whatever the robot is doing."""
    client, _ = _connect(args)
    client.stop()
    print("stopped: holding the landing posture")
    return EXIT_OK
