"""The committed docs hold what the code computes now (issue: docs that cannot go stale).

docs/figures/ is written by `make docs` (the default plan's `hopbot
report`); its report.json (every number the figures show) and index.md
(captions and key numbers) must be what this code writes today. The PNGs
themselves are not compared byte for byte: their pixels depend on
matplotlib's rendering, not on hopbot.
"""

import json
from pathlib import Path

from hopbot.cli import EXIT_OK, main
from hopbot.planfile import plan_file

DOCS = Path(__file__).resolve().parents[1] / "docs" / "figures"


def test_docs_figures_numbers_are_current(planned, tmp_path):
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(plan_file(planned["optimal"]).to_dict()))
    out = tmp_path / "figures"
    assert main(["report", str(path), "-o", str(out)]) == EXIT_OK
    for name in ("report.json", "index.md"):
        fresh, committed = (out / name).read_text(), (DOCS / name).read_text()
        assert fresh == committed, f"docs/figures/{name} is stale: run make docs"
