"""Host Python is linted: ruff with host/pyproject.toml's rules over host/ and tests/."""

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def test_ruff_finds_nothing():
    pytest.importorskip("ruff", reason="ruff is not installed (pip install ruff)")
    res = subprocess.run([sys.executable, "-m", "ruff", "check", "--no-cache",
                          "--config", str(REPO / "host" / "pyproject.toml"),
                          str(REPO / "host"), str(REPO / "tests")],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stdout + res.stderr
