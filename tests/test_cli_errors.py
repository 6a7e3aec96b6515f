"""No traceback from any subcommand on bad input: one line on stderr naming the problem, exit 2.

Every case is refused before any optimizer, simulation or firmware build
runs, so the module takes seconds: the plan-reading commands read the plan
first, and argument errors come from argparse.
"""

import json
import subprocess
import sys

import pytest

from hopbot import planfile
from hopbot.cli import EXIT_INPUT, build_parser, main

# Every subcommand and the arguments that make it read a plan at PLAN (the plan is
# read before anything slow runs, so a bad plan is refused at once).
PLAN_COMMANDS = {
    "report": ["report", "PLAN", "-o", "OUT"],
    "simulate": ["simulate", "PLAN"],
    "pack": ["pack", "PLAN", "-o", "OUT/t.hbt"],
    "sil": ["sil", "PLAN"],
    "replay": ["replay", "PLAN"],
    "robustness": ["robustness", "PLAN", "--trials", "1"],
    "upload": ["upload", "PLAN", "--port", "/dev/null-no-such-port"],
}


def _run(argv, capsys):
    """main(argv) -> (exit code, stderr); argparse's exit counts as a return."""
    try:
        code = main(argv)
    except SystemExit as exc:
        code = exc.code
    err = capsys.readouterr().err
    return code, err


def _assert_one_line_error(code, err, *names):
    assert code == EXIT_INPUT, err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    for name in names:
        assert name in lines[0], (name, err)


def _subst(argv, plan, out):
    return [a.replace("PLAN", str(plan)).replace("OUT", str(out)) for a in argv]


@pytest.fixture(scope="module")
def plan_dict(plan_dicts):
    """A steady-cycle plan that keeps its limits (the stored one)."""
    return plan_dicts["steady"]


def test_every_subcommand_is_covered():
    """The cases below name every subcommand `hopbot --help` lists."""
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    covered = set(PLAN_COMMANDS) | {"plan", "limits", "expect", "status", "start", "stop"}
    assert set(sub.choices) == covered


@pytest.mark.parametrize("command", sorted(PLAN_COMMANDS))
def test_missing_plan_file(command, tmp_path, capsys):
    missing = tmp_path / "nope.json"
    code, err = _run(_subst(PLAN_COMMANDS[command], missing, tmp_path / "out"), capsys)
    _assert_one_line_error(code, err, str(missing))


@pytest.mark.parametrize("command", sorted(PLAN_COMMANDS))
@pytest.mark.parametrize("content, problem", [
    ("{not json", "not JSON"),
    ("[1, 2]", "not a hopbot plan"),
    ("", "not JSON"),
])
def test_invalid_plan_file(command, content, problem, tmp_path, capsys):
    path = tmp_path / "bad.json"
    path.write_text(content)
    code, err = _run(_subst(PLAN_COMMANDS[command], path, tmp_path / "out"), capsys)
    _assert_one_line_error(code, err, str(path), problem)


def test_unreadable_plan_file(tmp_path, capsys):
    """A folder where the plan should be: the OS refuses to read it."""
    code, err = _run(["simulate", str(tmp_path)], capsys)
    _assert_one_line_error(code, err, "cannot read plan")


@pytest.mark.parametrize("command", sorted(PLAN_COMMANDS))
@pytest.mark.parametrize("key", planfile.CORE_KEYS)
def test_plan_without_a_required_key(command, key, plan_dict, tmp_path, capsys):
    path = tmp_path / "plan.json"
    path.write_text(json.dumps({k: v for k, v in plan_dict.items() if k != key}))
    code, err = _run(_subst(PLAN_COMMANDS[command], path, tmp_path / "out"), capsys)
    # format and version identify the file: without them it is "not a hopbot plan"
    # or of an unknown version; every other key is named.
    named = {"format": "not a hopbot plan", "version": "version"}.get(key, repr(key)[1:-1])
    _assert_one_line_error(code, err, str(path), named)


@pytest.mark.parametrize("command", sorted(PLAN_COMMANDS))
@pytest.mark.parametrize("key, value, named", [
    ("obstacle", "tall", "obstacle"),
    ("phases", 3, "phases"),
    ("samples", {"t": "soon"}, "samples"),
    ("checks", {"ok": True}, "checks"),
    ("hold", [1, 2, 3], "hold"),
    ("robot", {"segments": 1}, "robot"),
    ("method", 7, "method"),
])
def test_plan_with_a_wrong_type(command, key, value, named, plan_dict, tmp_path, capsys):
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(dict(plan_dict, **{key: value})))
    code, err = _run(_subst(PLAN_COMMANDS[command], path, tmp_path / "out"), capsys)
    _assert_one_line_error(code, err, named)


def test_plan_with_a_wrong_nested_type(plan_dict, tmp_path, capsys):
    path = tmp_path / "plan.json"
    phases = [dict(plan_dict["phases"][0], servo_coeffs="fast")] + plan_dict["phases"][1:]
    path.write_text(json.dumps(dict(plan_dict, phases=phases)))
    code, err = _run(["simulate", str(path)], capsys)
    _assert_one_line_error(code, err, "phases[0].servo_coeffs")


@pytest.fixture
def good_plan(plan_dict, tmp_path):
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(plan_dict))
    return path


@pytest.fixture
def blocker(tmp_path):
    """A regular file: anything 'under' it cannot be created."""
    path = tmp_path / "a-file"
    path.write_text("in the way\n")
    return path


@pytest.mark.parametrize("argv", [
    ["plan", "-o", "BLOCK/p.json"],
    ["simulate", "PLAN", "-o", "BLOCK/s.json"],
    ["pack", "PLAN", "-o", "BLOCK/t.hbt"],
    ["pack", "PLAN", "-o", "OK/t.hbt", "--c-header", "BLOCK/t.h"],
    ["report", "PLAN", "-o", "BLOCK/figs"],
    ["replay", "PLAN", "-o", "BLOCK/replay"],
    ["sil", "PLAN", "-o", "BLOCK/sil"],
    ["robustness", "PLAN", "-o", "BLOCK/mc"],
])
def test_unwritable_output(argv, good_plan, blocker, tmp_path, capsys):
    argv = [a.replace("PLAN", str(good_plan)).replace("BLOCK", str(blocker))
            .replace("OK", str(tmp_path / "ok")) for a in argv]
    code, err = _run(argv, capsys)
    _assert_one_line_error(code, err, str(blocker))


def test_expect_unwritable_output_and_truncated_table(good_plan, blocker, tmp_path, capsys):
    hbt, timeline = tmp_path / "t.hbt", tmp_path / "contacts.txt"
    assert main(["pack", str(good_plan), "-o", str(hbt)]) == 0
    timeline.write_text("initial closed\n")
    capsys.readouterr()
    code, err = _run(["expect", str(hbt), "--contacts", str(timeline), "-o",
                      str(blocker / "e.csv")], capsys)
    _assert_one_line_error(code, err, str(blocker))
    short = tmp_path / "short.hbt"
    short.write_bytes(hbt.read_bytes()[:40])
    code, err = _run(["expect", str(short), "--contacts", str(timeline), "-o",
                      str(tmp_path / "e.csv")], capsys)
    _assert_one_line_error(code, err, str(short))
    code, err = _run(["expect", str(tmp_path / "none.hbt"), "--contacts", str(timeline),
                      "-o", str(tmp_path / "e.csv")], capsys)
    _assert_one_line_error(code, err, "none.hbt")
    code, err = _run(["expect", str(hbt), "--contacts", str(tmp_path / "none.txt"),
                      "-o", str(tmp_path / "e.csv")], capsys)
    _assert_one_line_error(code, err, "none.txt")


def test_upload_names_a_truncated_table(good_plan, tmp_path, capsys):
    hbt = tmp_path / "t.hbt"
    assert main(["pack", str(good_plan), "-o", str(hbt)]) == 0
    short = tmp_path / "short.hbt"
    short.write_bytes(hbt.read_bytes()[:-7])
    capsys.readouterr()
    code, err = _run(["upload", str(short), "--port", "/dev/null-no-such-port"], capsys)
    _assert_one_line_error(code, err, str(short))


def test_output_folders_are_created(good_plan, planned, tmp_path, capsys, monkeypatch):
    """`plan -o missing/dir/p.json` creates the folder, as `report` does (the paper
    method's plan, the session's, breaks limits: exit 1, written all the same)."""
    from hopbot.planner import planner

    monkeypatch.setattr(planner, "plan_hop", lambda *args: planned["paper"])
    out = tmp_path / "missing" / "dir"
    assert main(["plan", "--method", "paper", "-o", str(out / "p.json")]) == 1
    assert main(["simulate", str(good_plan), "--hops", "1", "-o", str(out / "s.json")]) == 0
    assert main(["pack", str(good_plan), "-o", str(out / "t" / "t.hbt"),
                 "--c-header", str(out / "h" / "t.h")]) == 0
    for name in ("p.json", "s.json", "t/t.hbt", "h/t.h"):
        assert (out / name).stat().st_size > 0


def test_bad_robot_file(tmp_path, capsys):
    missing = tmp_path / "robot.toml"
    for command in (["plan"], ["limits"], ["plan", "--method", "paper"]):
        code, err = _run([*command, "--robot", str(missing)], capsys)
        _assert_one_line_error(code, err, str(missing))
    missing.write_text("[segments\n")
    code, err = _run(["plan", "--robot", str(missing)], capsys)
    _assert_one_line_error(code, err, "not valid TOML")


# Counts, sizes and choices the argument parser refuses (exit 2, one line).
BAD_ARGUMENTS = [
    (["plan", "--obstacle-height", "0"], "--obstacle-height"),
    (["plan", "--obstacle-length", "-1"], "--obstacle-length"),
    (["plan", "--clearance", "-0.001"], "--clearance"),
    (["plan", "--drive", "0"], "--drive"),
    (["plan", "--servo-scale", "-2"], "--servo-scale"),
    (["plan", "--rest", "0"], "--rest"),
    (["plan", "--replay", "0"], "--replay"),
    (["plan", "--touchdown", "1,2"], "--touchdown"),
    (["plan", "--method", "guess"], "--method"),
    (["plan", "--obstacle-height", "high"], "--obstacle-height"),
    (["limits", "--clearance", "x"], "--clearance"),
    (["limits", "--frame-rate", "0"], "--frame-rate"),
    (["simulate", "PLAN", "--hops", "0"], "--hops"),
    (["simulate", "PLAN", "--hops", "-1"], "--hops"),
    (["simulate", "PLAN", "--hops", "2.5"], "--hops"),
    (["pack", "PLAN", "-o", "x.hbt", "--frame-rate", "0"], "--frame-rate"),
    (["pack", "PLAN", "-o", "x.hbt", "--hops", "-1"], "--hops"),
    (["pack", "PLAN", "-o", "x.hbt", "--idle", "-1"], "--idle"),
    (["pack", "PLAN", "-o", "x.hbt", "--blank", "1.5"], "--blank"),
    (["pack", "PLAN", "-o", "x.hbt", "--debounce-ms", "0"], "--debounce-ms"),
    (["expect", "T", "--contacts", "C", "-o", "x.csv", "--frames", "-1"], "--frames"),
    (["sil", "PLAN", "--hops", "0"], "--hops"),
    (["sil", "PLAN", "--tune", "-1"], "--tune"),
    (["sil", "PLAN", "--lead-ms", "-1"], "--lead-ms"),
    (["replay", "PLAN", "--hops", "0"], "--hops"),
    (["replay", "PLAN", "--ankle", "spring"], "--ankle"),
    (["robustness", "PLAN", "--trials", "0"], "--trials"),
    (["robustness", "PLAN", "--trials", "-1"], "--trials"),
    (["robustness", "PLAN", "--hops", "0"], "--hops"),
    (["robustness", "PLAN", "--workers", "0"], "--workers"),
    (["robustness", "PLAN", "--require", "1.5"], "--require"),
    (["robustness", "PLAN", "--require", "-0.1"], "--require"),
    (["robustness", "PLAN", "--spread", "1.5"], "--spread"),
    (["robustness", "PLAN", "--spread", "-0.5"], "--spread"),
    (["plan", "--takeoff", "1.01,1.74,1.57"], "--takeoff"),
    (["plan", "--method", "paper", "--takeoff", "1.01,1.74"], "--takeoff"),
    (["plan", "--frame-rate", "-50"], "--frame-rate"),
    (["plan", "--replay", "-1"], "--replay"),
    (["plan", "--servo-scale", "none"], "--servo-scale"),
    (["plan", "--cop-margin", "-0.001"], "--cop-margin"),
    (["plan", "--capture-margin", "-0.01"], "--capture-margin"),
    (["plan", "--method", "paper", "--capture-margin", "0.01"], "--capture-margin"),
    (["plan", "--stand-margin", "-0.01"], "--stand-margin"),
    (["plan", "--method", "paper", "--stand-margin", "0.02"], "--stand-margin"),
    (["plan", "--method", "paper", "--objective", "margin"], "--objective"),
    (["plan", "--objective", "height"], "--objective"),
    (["plan", "--method", "paper", "--robust"], "--robust"),
    (["upload", "T", "--port", "P", "--baud", "0"], "--baud"),
    (["upload", "T", "--port", "P", "--baud", "-9600"], "--baud"),
    (["upload", "T", "--port", "P", "--start", "-1"], "--start"),
    (["upload", "T"], "--port"),
    (["status", "--port", "P", "--baud", "0"], "--baud"),
    (["status", "--port", "P", "--timeout", "0"], "--timeout"),
    (["start", "--port", "P", "--hops", "-1"], "--hops"),
    (["start", "--port", "P", "--hops", "65535"], "--hops"),
    (["upload", "T", "--port", "P", "--start", "65535"], "--start"),
    (["stop", "--port", "P", "--baud", "fast"], "--baud"),
    (["stop"], "--port"),
    (["fly"], "fly"),
    ([], "COMMAND"),
]


@pytest.mark.parametrize("argv, named", BAD_ARGUMENTS, ids=lambda v: " ".join(v)
                         if isinstance(v, list) else v)
def test_bad_argument(argv, named, capsys):
    code, err = _run(argv, capsys)
    _assert_one_line_error(code, err, named)


def test_link_command_without_a_port_exits_4(tmp_path, good_plan, capsys):
    """A port that does not exist: the link's own exit code, one line, no traceback."""
    code, err = _run(["status", "--port", str(tmp_path / "ttyNONE")], capsys)
    assert code == 4 and "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_subprocess_smoke(tmp_path):
    """The installed entry point as a user runs it: the same one line, no traceback."""
    for argv in (["plan", "--hops", "2"], ["simulate", str(tmp_path / "none.json")]):
        res = subprocess.run([sys.executable, "-m", "hopbot.cli", *argv],
                             capture_output=True, text=True, timeout=120)
        assert res.returncode == EXIT_INPUT
        assert "Traceback" not in res.stderr
        assert len(res.stderr.strip().splitlines()) == 1, res.stderr


@pytest.mark.parametrize("path, named", [
    (("obstacle", "height"), "obstacle.height"),
    (("obstacle", "near_edge_x"), "obstacle.near_edge_x"),
    (("samples", "t"), "samples.t"),
    (("samples", "grf"), "samples.grf"),
    (("stand", "servo"), "stand.servo"),
    (("hold", "servo"), "hold.servo"),
    (("phases", 0, "servo_coeffs"), "phases[0].servo_coeffs"),
    (("phases", 0, "duration"), "phases[0].duration"),
])
@pytest.mark.parametrize("command", ["simulate", "replay", "pack"])
def test_plan_without_a_nested_key(command, path, named, plan_dict, tmp_path, capsys):
    data = json.loads(json.dumps(plan_dict))
    parent = data
    for key in path[:-1]:
        parent = parent[key]
    del parent[path[-1]]
    plan = tmp_path / "plan.json"
    plan.write_text(json.dumps(data))
    code, err = _run(_subst(PLAN_COMMANDS[command], plan, tmp_path / "out"), capsys)
    _assert_one_line_error(code, err, named)


def test_a_plan_of_only_the_core_keys_runs(plan_dict, tmp_path, capsys):
    """The method sections are optional (docs/plan-format.md): without them simulate and
    replay run (no KeyError 'stance'); each exits 0 or 1 on its own verdict."""
    plan = tmp_path / "core.json"
    plan.write_text(json.dumps({k: plan_dict[k] for k in planfile.CORE_KEYS}))
    for argv in (["simulate", str(plan), "--hops", "1"], ["replay", str(plan), "--hops", "1"]):
        code, err = _run(argv, capsys)
        assert code in (0, 1) and err == "", (argv, err)
