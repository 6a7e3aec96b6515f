"""The committed docs hold what the code computes now (issue: docs that cannot go stale).

docs/figures/ is written by `make docs` (the default hop-to-rest plan's
`hopbot report`); its report.json (every number the figures show) and index.md
(captions and key numbers) must be what this code writes today. The PNGs
themselves are not compared byte for byte: their pixels depend on
matplotlib's rendering, not on hopbot.

The numbers of README.md and docs/*.md that the code computes are written
between markers by host/hopbot/docsgen.py: the cheap ones by `make docs`
(checked here, from the session's plans, seconds), the minutes-long runs
by `make docs-all` (checked by the slow test, `make test-all`).
"""

import json
from pathlib import Path

import pytest

from hopbot import docsgen
from hopbot.cli import EXIT_OK, main
from hopbot.planfile import plan_file

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs" / "figures"


def test_docs_figures_numbers_are_current(default_cycle, tmp_path):
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(plan_file(default_cycle.plan).to_dict()))
    out = tmp_path / "figures"
    assert main(["report", str(path), "-o", str(out)]) == EXIT_OK
    for name in ("report.json", "index.md"):
        fresh, committed = (out / name).read_text(), (DOCS / name).read_text()
        assert fresh == committed, f"docs/figures/{name} is stale: run make docs"


@pytest.fixture(scope="module")
def cheap(robot, planned, paper_scenario, default_cycle):
    plans = docsgen.Plans(default_cycle, planned["paper"], paper_scenario)
    return docsgen.cheap_values(robot, plans)


def _assert_current(values: dict[str, str], skip: frozenset[str], command: str) -> None:
    for path, fresh in docsgen.generated(ROOT, values, skip).items():
        committed = path.read_text()
        assert fresh == committed, (f"{path.relative_to(ROOT)}: "
                                    f"{', '.join(docsgen.stale(committed, values))} "
                                    f"stale: run {command}")


def test_docs_numbers_are_current(cheap):
    _assert_current(cheap, docsgen.SLOW_NAMES, "make docs")


def test_every_generated_number_is_in_a_doc(cheap):
    """No value computed for nothing: each one has its marker in a doc."""
    used = set().union(*(docsgen.names_in((ROOT / d).read_text()) for d in docsgen.DOCS))
    names = set(cheap) | docsgen.SLOW_NAMES
    assert names <= used, names - used


@pytest.mark.slow
def test_docs_slow_numbers_are_current(robot, cheap):
    slow = docsgen.slow_values(ROOT, robot)
    assert set(slow) == docsgen.SLOW_NAMES
    _assert_current(cheap | slow, frozenset(), "make docs-all")


def test_the_slow_tier_is_named_by_slow():
    assert docsgen.parse_tier(["--write"]) == (None, ["--write"])
    assert docsgen.parse_tier(["--write", "--slow"]) == ("all", ["--write"])


DOC = """a <!--v:x-->1.0<!--/v--> b <!--v:y-->7<!--/v-->
<!-- generated: t -->
| old |
<!-- end: t -->
"""


def test_fill_rewrites_values_and_blocks_and_keeps_skipped_ones():
    out = docsgen.fill(DOC, {"x": "2.5", "t": "| new |\n"}, skip=frozenset({"y"}))
    assert out == DOC.replace("1.0", "2.5").replace("| old |", "| new |")
    assert docsgen.stale(DOC, {"x": "2.5", "y": "7", "t": "| old |\n"}) == ["x"]
    assert docsgen.stale(DOC, {"x": "1.0", "y": "7", "t": "| new |\n"}) == ["t"]


@pytest.mark.parametrize("doc, problem", [
    ("<!--v:nobody-->1<!--/v-->", "nobody"),
    ("<!-- generated: t -->\n| x |\n<!-- end: u -->\n", "without its"),
])
def test_fill_refuses_markers_it_cannot_write(doc, problem):
    with pytest.raises(docsgen.DocsError, match=problem):
        docsgen.fill(doc, {"t": "", "u": ""})


def test_the_documented_landing_command_asks_for_the_plan_the_docs_measure():
    """docs/closed-loop.md prints LANDING_COMMAND beside the numbers of the plan
    docsgen makes from STRONG and LANDING: the CLI, given that command, must ask
    for the same cycle (servo and every margin)."""
    from dataclasses import replace

    from hopbot.cli import build_parser
    from hopbot.cli.args import cycle_options
    from hopbot.planner import hoprest as hr
    from hopbot.planner.hoprest_plan import CycleOptions

    argv = docsgen.LANDING_COMMAND.split()[1:]
    assert argv[0] == "plan"
    got = cycle_options(build_parser().parse_args(argv))
    want = CycleOptions(**docsgen.STRONG, margins=replace(hr.Margins(), **docsgen.LANDING))
    assert got == want


def test_the_centred_command_asks_for_the_centred_cycle():
    """The command docs/closed-loop.md gives for the centred plan asks the CLI for
    the cycle docsgen.centred_values plans: the damped servo, the landing margins
    and the rest 20 mm inside the sole."""
    from dataclasses import replace

    from hopbot.cli import build_parser
    from hopbot.cli.args import cycle_options
    from hopbot.planner import hoprest as hr
    from hopbot.planner.hoprest_plan import CycleOptions

    argv = docsgen.CENTRED_COMMAND.split()[1:]
    got = cycle_options(build_parser().parse_args(argv))
    want = CycleOptions(**docsgen.STRONG, **docsgen.DAMPED, margins=replace(
        hr.Margins(), **docsgen.LANDING, **docsgen.CENTRED))
    assert got == want and got.margins.stand_cog == 0.02


@pytest.mark.parametrize("shares, want", [
    ({0.25: 0.92, 0.35: 0.84, 0.5: 0.70, 1.0: 0.16}, (0.35, 0.84)),
    ({0.25: 0.92, 0.35: 0.78, 0.5: 0.81, 1.0: 0.16}, (0.25, 0.92)),   # not past a miss
    ({0.25: 0.79, 0.5: 0.90}, None),
    ({0.5: 0.80, 1.0: 0.95}, (1.0, 0.95)),
])
def test_the_widest_spread_that_meets_the_acceptance(shares, want):
    assert docsgen.widest_met(shares, 0.80) == want
