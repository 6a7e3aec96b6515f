"""The exit codes of the hopbot commands, and their tables for --help and the README."""

from __future__ import annotations

import textwrap

EXIT_OK = 0
EXIT_VIOLATIONS = 1      # a plan was written but some limit is broken
EXIT_INPUT = 2           # bad arguments or robot file
EXIT_INFEASIBLE = 3      # no plan exists within the limits
# Serial link commands (upload, status, start, stop; link.py)
EXIT_PORT = 4            # no such serial port, or it cannot be opened
EXIT_NO_ANSWER = 5       # the board does not answer
EXIT_VERSION = 6         # firmware protocol / table format differs: reflash
EXIT_REFUSED = 7         # the board refused the table (reason printed)
EXIT_DEVICE = 8          # any other error the board reports (e.g. busy)
EXIT_INTERRUPTED = 130   # Ctrl-C (128 + SIGINT, as a shell reports it)


# The exit codes of each subcommand: the README's "Exit codes" table and each --help
# epilog are written from this one table (tests/test_cli.py compares the README).
_BAD_INPUT = (EXIT_INPUT, "bad input: an argument, robot file, plan, table or output path "
                          "(the message names it)")
_INTERRUPTED = (EXIT_INTERRUPTED, "interrupted (Ctrl-C): what was found so far is printed")
_LINK = ((EXIT_PORT, "no such serial port, or it cannot be opened"),
         (EXIT_NO_ANSWER, "no answer from the board (power, cable, port, baud rate)"),
         (EXIT_VERSION, "the firmware speaks another protocol or table format: reflash it "
                        "(`make -C firmware flash PROGRAMMER=avrisp2 PORT=usb`)"))
_DEVICE = (EXIT_DEVICE, "another error reported by the board (e.g. `start` while it moves)")
_LINK_INTERRUPTED = (EXIT_INTERRUPTED, "interrupted (Ctrl-C): the board keeps its table")
EXIT_CODES: dict[str, tuple[tuple[int, str], ...]] = {
    "plan": ((EXIT_OK, "a plan that passes every check (and, with --replay, every hop "
                       "counts in MuJoCo)"),
             (EXIT_VIOLATIONS, "plan written but some limit is broken (the paper method), or "
                               "a --replay hop fails"),
             _BAD_INPUT,
             (EXIT_INFEASIBLE, "no plan within the limits: the binding limit and by how much "
                               "are named; -o still writes the best attempt"),
             (EXIT_INTERRUPTED, "interrupted (Ctrl-C) in the optimizer: nothing written")),
    "limits": ((EXIT_OK, "the highest obstacle found, the limits binding above it named "
                         "(with --loop: the highest rung that passes the loop)"),
               (EXIT_VIOLATIONS, "with --loop: the 10 mm plan keeps its margins, but the "
                                 "loop does not make the N hops (why is named)"),
               _BAD_INPUT,
               (EXIT_INFEASIBLE, "no obstacle of that length within the margins (what binds "
                                 "is named)"),
               (EXIT_INTERRUPTED, "interrupted (Ctrl-C): nothing written (with --loop: the "
                                  "rungs climbed are printed)")),
    "report": ((EXIT_OK, "figures written"), _BAD_INPUT),
    "simulate": ((EXIT_OK, "every hop clears the obstacle and lands"),
                 (EXIT_VIOLATIONS, "a hop hits the obstacle or does not land"), _BAD_INPUT),
    "pack": ((EXIT_OK, "table written"), _BAD_INPUT),
    "expect": ((EXIT_OK, "pulses written"), _BAD_INPUT),
    "sil": ((EXIT_OK, "the requested hops clear and land in the loop (a hop-to-rest plan: "
                      "every hop counts by the hop-to-rest judgement)"),
            (EXIT_VIOLATIONS, "they do not"),
            (EXIT_INPUT, _BAD_INPUT[1] + ", or the firmware cannot be built"),
            (EXIT_INTERRUPTED, "interrupted (Ctrl-C) during --tune: the best compensation "
                               "so far is printed")),
    "replay": ((EXIT_OK, "the requested hops clear and land (a hop-to-rest plan: every hop "
                         "counts, through the servo model)"),
               (EXIT_VIOLATIONS, "they do not"), _BAD_INPUT),
    "robustness": ((EXIT_OK, "the share of trials that make every hop is at least --require"),
                   (EXIT_VIOLATIONS, "it is below --require (the share is printed)"),
                   (EXIT_INPUT, _BAD_INPUT[1] + ", or the firmware cannot be built"),
                   _INTERRUPTED),
    "upload": ((EXIT_OK, "table uploaded, verified and active"), _BAD_INPUT, *_LINK,
               (EXIT_REFUSED, "the board refused the table (the reason is printed)"),
               _DEVICE,
               (EXIT_INTERRUPTED, "interrupted (Ctrl-C): an unfinished upload is never "
                                  "activated, the board keeps its table")),
    "status": ((EXIT_OK, "done"), _BAD_INPUT, *_LINK, _DEVICE, _LINK_INTERRUPTED),
    "start": ((EXIT_OK, "started"), _BAD_INPUT, *_LINK, _DEVICE, _LINK_INTERRUPTED),
    "stop": ((EXIT_OK, "holding the landing posture"), _BAD_INPUT, *_LINK, _DEVICE,
             _LINK_INTERRUPTED),
}


def epilog(command: str) -> str:
    return "exit codes:\n" + "\n".join(
        textwrap.fill(meaning, 79, initial_indent=f"  {code:3d}  ", subsequent_indent=" " * 7)
        for code, meaning in EXIT_CODES[command])


def exit_code_table() -> str:
    """The README's "Exit codes" table (markdown), one row per subcommand."""
    rows = ["| command | exit codes |", "| --- | --- |"]
    rows += [f"| `{command}` | " + "; ".join(f"{code} {meaning}" for code, meaning in codes)
             + " |" for command, codes in EXIT_CODES.items()]
    return "\n".join(rows)
