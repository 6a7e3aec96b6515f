"""The hopbot CLI: plan JSON contents, exit codes and error messages."""

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from hopbot.cli import EXIT_INFEASIBLE, EXIT_INPUT, EXIT_VIOLATIONS, main
from hopbot.model import default_robot_text, load_robot
from hopbot.model import dynamics as dyn


@pytest.fixture(scope="module")
def paper_plan(tmp_path_factory, planned):
    """`hopbot plan --method paper -o` on the session's paper plan (the planner is
    what the other files test; here the command's output)."""
    from hopbot.planner import planner

    out = tmp_path_factory.mktemp("plan") / "plan.json"
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(planner, "plan_hop", lambda *args: planned["paper"])
        code = main(["plan", "--method", "paper", "-o", str(out)])
    return code, json.loads(out.read_text())


def test_paper_plan_reports_servo_violations(paper_plan):
    """--method paper plans literally and reports the hip overspeed the notes predict."""
    code, data = paper_plan
    assert code == EXIT_VIOLATIONS
    failed = {c["name"] for c in data["checks"] if not c["ok"]}
    assert "flight_speed_hip" in failed


def test_paper_plan_fails_no_check_on_a_rounding_tie(paper_plan):
    """Paper mode puts the obstacle exactly on its 5 mm margins: those checks pass
    (checks.MARGIN_TOL), so no failed check has its value within 1e-9 of its limit."""
    _, data = paper_plan
    ties = [c["name"] for c in data["checks"] if not c["ok"] and c["limit"] is not None
            and abs(c["value"] - c["limit"]) < 1e-9]
    assert ties == []
    assert {c["name"]: c["ok"] for c in data["checks"]}["takeoff_before_obstacle"]


def test_plan_json_has_documented_fields(paper_plan):
    """docs/plan-format.md fields exist with the documented shapes."""
    _, data = paper_plan
    for key in ("robot", "obstacle", "takeoff", "touchdown", "flight", "stance", "samples",
                "checks", "phases"):
        assert key in data
    assert {"height", "length", "near_edge_x"} <= set(data["obstacle"])
    s = data["samples"]
    n = len(s["t"])
    assert np.diff(s["t"]).max() <= 1e-3
    for key, width in (("theta", 3), ("theta_dot", 3), ("theta_ddot", 3), ("torque", 3),
                       ("foot", 2), ("cog", 2), ("grf", 2)):
        assert np.shape(s[key]) == (n, width)
    assert set(s["phase"]) == {"stance", "flight"}


def test_stance_samples_obey_equation_3(paper_plan):
    """D_s theta'' + H_s theta' + G_s = B_s Gamma_s on every stance sample."""
    _, data = paper_plan
    robot = load_robot()
    s = data["samples"]
    st = np.array(s["phase"]) == "stance"
    th, thd, thdd = (np.array(s[k])[st] for k in ("theta", "theta_dot", "theta_ddot"))
    lhs = (np.einsum("nij,nj->ni", dyn.stance_mass(robot, th), thdd)
           + np.einsum("nij,nj->ni", dyn.stance_coriolis(robot, th, thd), thd)
           + dyn.stance_gravity(robot, th))
    rhs = np.array(s["torque"])[st] @ dyn.B_S.T
    np.testing.assert_allclose(lhs, rhs, atol=1e-9)


def test_bad_robot_file_exits_with_key(tmp_path, capsys):
    """A negative mass exits 2 and the message names the key."""
    path = tmp_path / "robot.toml"
    path.write_text(default_robot_text().replace("mass = 0.851", "mass = -1"))
    assert main(["plan", "--robot", str(path)]) == EXIT_INPUT
    assert "segments.body.mass" in capsys.readouterr().err


def test_bad_argument_exits_2(capsys):
    """A non-positive obstacle height is refused by the argument parser."""
    with pytest.raises(SystemExit) as exc:
        main(["plan", "--obstacle-height", "-0.01"])
    assert exc.value.code == 2
    assert "must be positive" in capsys.readouterr().err


def _subcommands():
    from hopbot.cli import build_parser

    sub = next(a for a in build_parser()._actions if a.dest == "command")
    return sub.choices


def test_every_subcommand_has_a_description_and_every_option_help():
    for name, parser in _subcommands().items():
        assert parser.description and "\n" not in parser.description, name
        for action in parser._actions:
            assert action.help and action.help != "==SUPPRESS==", (name, action.dest)


def test_exit_codes_in_help_and_readme():
    """Each --help ends with its codes; the README's table lists the same, for every command."""
    from hopbot.cli import EXIT_CODES, exit_code_table

    commands = _subcommands()
    assert set(EXIT_CODES) == set(commands)
    for name, parser in commands.items():
        text = parser.format_help()
        assert "exit codes:" in text
        for code, _ in EXIT_CODES[name]:
            assert f"  {code:3d}  " in text, (name, code)
        assert 2 in dict(EXIT_CODES[name]), name
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    section = readme[readme.index("## Exit codes"):]
    assert exit_code_table() in section


class _FakeResult:
    interrupted = False

    def __init__(self, ok_trials, trials, hops):
        self.hops = hops
        self.trials = tuple(
            {"index": i, "servo_gain": 1.0, "deadband_us": 4.0, "servo_speed": 1.0,
             "rotor_inertia": 1e-2, "friction": 0.2, "switch_delay": 0.0,
             "contact_time": 0.005, "requested": hops,
             "ok_hops": hops if i < ok_trials else 0, "fell": i >= ok_trials,
             "why": [""] * hops if i < ok_trials else ["does not land"] + [""] * (hops - 1)}
            for i in range(trials))
        self.share = ok_trials / trials
        self.all_ok_share = ok_trials / trials
        self.failure_modes = {"does not land": trials - ok_trials} if ok_trials < trials else {}


@pytest.mark.parametrize("ok, trials, require, code", [
    (3, 3, None, 0), (2, 3, None, 1), (0, 3, None, 1), (9, 10, "0.9", 0), (8, 10, "0.9", 1),
    (0, 2, "0", 0),
])
def test_robustness_exits_1_below_the_required_share(ok, trials, require, code, tmp_path,
                                                     monkeypatch, capsys, paper_plan):
    """The loop is replaced by a fixed outcome: only the CLI's verdict is under test."""
    from hopbot.sim import robustness, sil

    monkeypatch.setattr(sil, "build_firmware", lambda *a, **k: None)
    monkeypatch.setattr(robustness, "monte_carlo",
                        lambda *a, **k: _FakeResult(ok, trials, 3))
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(paper_plan[1]))
    argv = ["robustness", str(path), "--trials", str(trials)]
    assert main(argv + (["--require", require] if require else [])) == code
    out = capsys.readouterr().out
    assert f"{100 * ok / trials:.1f} % of trials do all 3" in out
    assert ("failure modes (trials, by their first hop that fails): does not land: "
            f"{trials - ok}" in out) == (ok < trials)
    assert "contact 5.0 ms" in out


def test_robustness_ends_runs_the_end_trials_by_name(tmp_path, monkeypatch, capsys,
                                                    paper_plan):
    """`--ends` hands the loop the one-at-a-time trials (robustness.end_trials of the
    plan's servo) instead of random ones, and names each in the summary."""
    from hopbot.planfile import read_plan
    from hopbot.sim import robustness, sil

    seen = {}

    def fake(*args, drawn=None, **kwargs):
        seen["drawn"] = drawn
        return _FakeResult(len(drawn) - 1, len(drawn), 3)
    monkeypatch.setattr(sil, "build_firmware", lambda *a, **k: None)
    monkeypatch.setattr(robustness, "monte_carlo", fake)
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(paper_plan[1]))
    assert main(["robustness", str(path), "--ends"]) == 1
    ends = robustness.end_trials(read_plan(path).robot.servo,
                                 contact_time=sil.SilOptions().model.solref[0])
    assert seen["drawn"] == [t for _, t in ends]
    out = capsys.readouterr().out
    for label, _ in ends:
        assert f"  {label}: " in out
    assert f"  {ends[-1][0]}: 0/3 hops clear and land (fell); first failure: does not land" in out


def test_robustness_scan_runs_one_parameter_across_its_range(tmp_path, monkeypatch, capsys,
                                                             paper_plan):
    """`--scan NAME --points N` hands the loop robustness.scan_trials of the plan's
    servo instead of random trials, and prints each run by its value with its first
    hop's touchdown tilt, clearance and landing."""
    from hopbot.planfile import read_plan
    from hopbot.sim import robustness, sil

    seen = {}

    def fake(*args, drawn=None, **kwargs):
        seen["drawn"] = drawn
        res = _FakeResult(len(drawn), len(drawn), 3)
        res.trials = tuple(dict(t, touchdown_tilt=[0.001 * t["index"]] * 3,
                                min_clearance=[0.004] * 3, landing_x=[0.15] * 3)
                           for t in res.trials)
        return res
    monkeypatch.setattr(sil, "build_firmware", lambda *a, **k: None)
    monkeypatch.setattr(robustness, "monte_carlo", fake)
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(paper_plan[1]))
    assert main(["robustness", str(path), "--scan", "body-inertia", "--points", "3"]) == 0
    steps = robustness.scan_trials("body inertia", read_plan(path).robot.servo, points=3,
                                   contact_time=sil.SilOptions().model.solref[0])
    assert seen["drawn"] == [t for _, t in steps]
    out = capsys.readouterr().out
    assert ("  body inertia x1.100: 3/3 hops clear and land; first hop: touchdown tilt "
            "+2.0 mrad, clearance 4.0 mm, landing 150.0 mm") in out


@pytest.mark.parametrize("extra, message", [
    (["--scan", "body-inertia", "--ends"], "leave out --ends"),
    (["--scan", "body-inertia", "--spread", "0.5", "--measured", "body-mass"],
     "leave out --measured"),
    (["--scan", "masses"], "one parameter, not 'masses'"),
    (["--scan", "knee"], "--scan: no parameter 'knee'"),
    (["--points", "3"], "give --scan NAME too"),
])
def test_robustness_scan_refuses_what_it_cannot_run(extra, message, tmp_path, capsys,
                                                    paper_plan):
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(paper_plan[1]))
    assert main(["robustness", str(path)] + extra) == 2
    assert message in capsys.readouterr().err


def test_robustness_spread_narrows_the_draws_and_the_ends(tmp_path, monkeypatch, capsys,
                                                        paper_plan):
    """`--spread F` hands the Monte Carlo Spread().narrowed(F) about the plan's servo
    and the loop's contact, and `--ends` moves each parameter to that narrowed
    spread's ends; without it the whole spread."""
    from hopbot.model.spread import Spread
    from hopbot.planfile import read_plan
    from hopbot.sim import robustness, sil

    seen = []

    def fake(*args, drawn=None, spread=None, **kwargs):
        seen.append((spread, drawn))
        return _FakeResult(1, 1 if drawn is None else len(drawn), 3)
    monkeypatch.setattr(sil, "build_firmware", lambda *a, **k: None)
    monkeypatch.setattr(robustness, "monte_carlo", fake)
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(paper_plan[1]))
    servo, contact = read_plan(path).robot.servo, sil.SilOptions().model.solref[0]
    assert main(["robustness", str(path), "--trials", "1", "--spread", "0.25"]) == 0
    assert "the spread narrowed to 0.25 of its width" in capsys.readouterr().out
    assert main(["robustness", str(path), "--trials", "1"]) == 0
    assert "narrowed" not in capsys.readouterr().out
    assert main(["robustness", str(path), "--ends", "--spread", "0.5"]) == 1
    quarter = Spread().narrowed(0.25, servo, contact)
    assert seen[0] == (quarter, None) and quarter.gain == pytest.approx(0.075)
    assert seen[1][0] is not None and seen[1][0] == Spread()
    half = Spread().narrowed(0.5, servo, contact)
    assert seen[2][1] == [t for _, t in robustness.end_trials(servo, half, contact)]
    assert dict(robustness.end_trials(servo, half, contact))["gain low"].servo_gain == 0.85


def test_robustness_measured_narrows_only_the_named_parameters(tmp_path, monkeypatch,
                                                             capsys, paper_plan):
    """`--spread F --measured NAMES` hands the loop the whole spread's draws of the seed
    with only those parameters pulled to F of their distance from the nominal robot,
    and says so; the ends likewise."""
    from hopbot.planfile import read_plan
    from hopbot.sim import robustness, sil

    seen = []

    def fake(*args, drawn=None, spread=None, **kwargs):
        seen.append(drawn)
        return _FakeResult(1, len(drawn), 3)
    monkeypatch.setattr(sil, "build_firmware", lambda *a, **k: None)
    monkeypatch.setattr(robustness, "monte_carlo", fake)
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(paper_plan[1]))
    servo, contact = read_plan(path).robot.servo, sil.SilOptions().model.solref[0]
    argv = ["robustness", str(path), "--trials", "4", "--seed", "3", "--spread", "0.25",
            "--measured", "body-inertia,lower_leg_mass"]
    assert main(argv) == 1
    assert ("body inertia, lower leg mass narrowed to 0.25 of their spread, the rest whole"
            in capsys.readouterr().out)
    whole = robustness.draw_trials(4, seed=3)
    for got, t in zip(seen[0], whole):
        assert got.mass_scale[0] == pytest.approx(1 + 0.25 * (t.mass_scale[0] - 1))
        assert got.inertia_scale[2] == pytest.approx(1 + 0.25 * (t.inertia_scale[2] - 1))
        assert got.mass_scale[1:] == t.mass_scale[1:]
        assert got.inertia_scale[:2] == t.inertia_scale[:2]
        assert dataclasses.replace(got, mass_scale=t.mass_scale,
                                   inertia_scale=t.inertia_scale) == t
    assert main(["robustness", str(path), "--ends", "--spread", "0.5", "--measured",
                 "servo"]) == 1
    ends = dict(zip([label for label, _ in robustness.end_trials(servo, contact_time=contact)],
                    seen[1]))
    assert ends["gain low"].servo_gain == pytest.approx(0.85)
    assert ends["mass low"].mass_scale == (0.9,) * 3


@pytest.mark.parametrize("extra, message", [
    (["--measured", "masses"], "give --spread below 1"),
    (["--spread", "0.25", "--measured", "masses,ankle-mass"],
     "no parameter 'ankle-mass'; name them from lower-leg-mass"),
])
def test_robustness_measured_bad_input_exits_2_before_the_build(extra, message, tmp_path,
                                                                monkeypatch, capsys,
                                                                paper_plan):
    from hopbot.sim import sil

    def build(*a, **k):
        raise AssertionError("the firmware was built for bad input")
    monkeypatch.setattr(sil, "build_firmware", build)
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(paper_plan[1]))
    out = tmp_path / "out"
    assert main(["robustness", str(path), "-o", str(out)] + extra) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_the_margin_flags_reach_the_cycles_margins():
    """Each margin flag of `hopbot plan` sets its field of Margins, the others keep
    their defaults."""
    from hopbot.cli import build_parser
    from hopbot.cli.args import cycle_options
    from hopbot.planner import hoprest as hr

    d = hr.Margins()
    for flag, field, value in (("--stand-margin", "stand_cog", 0.02),
                               ("--capture-margin", "capture", 0.01),
                               ("--normal-force", "normal", 0.6)):
        got = cycle_options(build_parser().parse_args(["plan", flag, str(value)])).margins
        assert got == dataclasses.replace(d, **{field: value}), flag


HEAVY = ("scipy", "matplotlib", "mujoco", "casadi")


def test_link_commands_start_without_the_heavy_libraries(tmp_path, paper_plan):
    """Importing the CLI, building its parser and running the link commands (here to a port
    that does not exist, and upload of a plan JSON, which packs it) loads none of HEAVY."""
    import subprocess
    import sys

    plan = tmp_path / "plan.json"
    plan.write_text(json.dumps(paper_plan[1]))
    port = str(tmp_path / "ttyNONE")
    script = f"""
import sys
import hopbot.cli as cli
cli.build_parser()
for argv in (["status", "--port", {port!r}], ["start", "--port", {port!r}],
             ["stop", "--port", {port!r}], ["upload", {str(plan)!r}, "--port", {port!r}]):
    assert cli.main(argv) == cli.EXIT_PORT, argv
print(" ".join(sorted({{m.split(".")[0] for m in sys.modules}})))
"""
    res = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0, res.stderr
    loaded = set(res.stdout.split())
    assert "hopbot" in loaded and not loaded & set(HEAVY), loaded & set(HEAVY)


@pytest.fixture(scope="module")
def solves():
    """The optimizer's solves of this module's runs, by their problem and start."""
    return {}


@pytest.mark.parametrize("argv", [["limits"], ["plan", "--objective", "margin"],
                                  ["plan", "--objective", "tilt"]])
def test_the_s777_objectives_name_the_drive(argv, capsys, monkeypatch, solves):
    """The S777 needs 2.08 of its line at its least drive: the highest obstacle
    and the most margin are refused after the least-drive stage alone (seconds),
    naming the drive, not after minutes of an infeasible objective stage.

    The three runs pose the same least-drive problem from the same seed, so its
    solve is shared (14 s each); a solve of any other problem or start, such as an
    objective's stage, is done for real (and would fail the test)."""
    import hashlib

    from hopbot.planner import hoprest as hr
    solve = hr.HopToRest.solve

    def shared(nlp, start=None, **kwargs):
        key = (nlp.objective, repr((nlp.use_cap, nlp.saturate, nlp.with_obstacle, nlp.sv,
                                    nlp.ob, nlp.mg, nlp.scenarios, kwargs))
               + ("" if start is None else hashlib.sha256(start.targets.tobytes()).hexdigest()))
        if key not in solves:
            solves[key] = solve(nlp, start, **kwargs)
        return solves[key]
    monkeypatch.setattr(hr.HopToRest, "solve", shared)
    assert main(argv) == EXIT_INFEASIBLE
    out, err = capsys.readouterr()
    assert "servo drive: 2.08 of the DC line" in err and "0.85 allowed" in err
    assert "most margin within" not in out and "highest obstacle within" not in out
    assert "least tilt spread within" not in out
    assert {objective for objective, _ in solves} == {"use"}      # least drive only
