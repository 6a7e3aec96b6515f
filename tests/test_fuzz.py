"""libFuzzer on the firmware's frame parser, commands, EEPROM store and table
validator (firmware/fuzz/fuzz_link.c, clang -fsanitize=fuzzer,address,undefined),
bounded in time; every input kept in firmware/fuzz/regressions/ is replayed.

`make -C firmware fuzz FUZZ_SECONDS=3600` runs it longer; put any crash input
it finds (firmware/fuzz/crashes/) into firmware/fuzz/regressions/.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess

import link_host as lh
import pytest

FUZZ_SECONDS = int(os.environ.get("HOPBOT_FUZZ_SECONDS", "20"))
CORPUS = lh.FIRMWARE / "fuzz" / "corpus"
REGRESSIONS = lh.FIRMWARE / "fuzz" / "regressions"


@pytest.fixture(scope="module")
def fuzzer(tmp_path_factory):
    if shutil.which("clang") is None:
        pytest.fail("clang is missing: run `make firmware-deps`")
    return lh.build(tmp_path_factory.mktemp("fuzz"), "fuzzer")


def test_regression_inputs_pass(fuzzer):
    inputs = sorted(REGRESSIONS.glob("*")) + sorted(CORPUS.glob("*"))
    assert len(inputs) >= 4
    res = subprocess.run([str(fuzzer), *map(str, inputs)], capture_output=True, text=True,
                         timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]


def test_fuzz_bounded(fuzzer, tmp_path):
    work = tmp_path / "corpus"
    work.mkdir()
    res = subprocess.run([str(fuzzer), f"-max_total_time={FUZZ_SECONDS}", "-timeout=10",
                          "-print_final_stats=1", f"-artifact_prefix={tmp_path}/",
                          str(work), str(CORPUS)],
                         capture_output=True, text=True, timeout=FUZZ_SECONDS + 120)
    crashes = [p.name for p in tmp_path.glob("crash-*")] + \
        [p.name for p in tmp_path.glob("leak-*")] + [p.name for p in tmp_path.glob("timeout-*")]
    assert res.returncode == 0 and not crashes, (crashes, res.stderr[-3000:])
    runs = int(re.search(r"stat::number_of_executed_units:\s+(\d+)", res.stderr).group(1))
    assert runs > 1000
    print(f"fuzzing: {runs} inputs in {FUZZ_SECONDS} s, no crash")
