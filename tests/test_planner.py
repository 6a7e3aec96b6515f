"""The default planner end to end: the hop-to-rest cycle from its stored seed,
what it says when the robot cannot keep the margins, and the command line;
the paper method's steady cycle where the two share machinery."""

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from hopbot import cli
from hopbot.planfile import read_plan
from hopbot.planner import hoprest as hr
from hopbot.planner import hoprest_seed as seeds
from hopbot.planner import hoprest_stages as hs
from hopbot.planner.hoprest_plan import CycleOptions, cycle_servo, plan_cycle
from hopbot.poly import evaluate


def test_the_stored_seed_is_the_default_problems_solution(robot, default_cycle):
    """Warm-started from the stored seed, IPOPT stays where the seed is: the seed is
    this robot's optimum (after a change of the model `make seeds` rewrites it)."""
    servo, layout = cycle_servo(robot, CycleOptions())
    seed = seeds.load_seed(servo, layout)
    assert seed is not None
    sol = default_cycle.solution
    assert default_cycle.stages[0].values["stage"].startswith("from the stored seed")
    assert len(default_cycle.stages) == 1 and sol.ok
    assert sol.peak_use == pytest.approx(seed.peak_use, abs=2e-3)
    assert sol.values["iterations"] <= 60
    # (the targets may slide along the optimum's flat directions; the cycle may not)
    assert sol.values["hop"] == pytest.approx(seed.values["hop"], abs=1e-3)


def test_the_s777_cannot_keep_the_drive_margin_and_the_planner_says_so(default_cycle):
    """The robot as specified: the least peak drive is far above 0.85 of the line
    (docs/hop-to-rest.md); the planner names the drive, the joint and the excess."""
    c = default_cycle
    assert c.solution.peak_use > 1.5
    assert c.binding.startswith("servo drive:")
    assert f"{c.solution.peak_use:.2f} of the DC line" in c.binding
    assert "0.85 allowed" in c.binding and c.peak.joint in c.binding
    # The plan is made all the same, and its own checks break where the solution does.
    failed = {ch.name for ch in c.plan.checks if not ch.ok}
    assert any(name.startswith("drive_") for name in failed)
    assert c.solution.values["active"], "the optimum's active limits are reported"


def test_a_seed_from_another_frame_grid_is_not_used(robot, tmp_path):
    servo, layout = cycle_servo(robot, CycleOptions(frame_rate=100.0))
    assert seeds.load_seed(servo, layout) is None
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    assert seeds.load_seed(*cycle_servo(robot, CycleOptions()), paths=[bad]) is None


def test_a_seed_of_the_servos_derivative_gain_is_preferred(robot, default_cycle, tmp_path):
    """Two seeds on the same frames: a damped servo starts from the damped one, the
    S777 from the undamped one, whichever comes first; a file without the key is an
    undamped servo's (files written before the derivative gain)."""
    servo, layout = default_cycle.servo, default_cycle.solution.layout
    d = seeds.solution_to_dict(default_cycle.solution, servo, hr.Obstacle())
    assert d["derivative_gain"] == 0.0
    damped = dataclasses.replace(servo, derivative_gain=0.5)
    paths = []
    for name, kd, hop in (("a.json", 0.5, 1.0), ("b.json", None, 2.0)):
        entry = {**d, "hop_length": hop}
        if kd is None:
            del entry["derivative_gain"]
        else:
            entry["derivative_gain"] = kd
        paths.append(tmp_path / name)
        paths[-1].write_text(json.dumps(entry))
    assert seeds.load_seed(damped, layout, paths=paths).values["hop"] == 1.0
    assert seeds.load_seed(servo, layout, paths=paths).values["hop"] == 2.0
    assert seeds.load_seed(damped, layout, paths=paths[1:]).values["hop"] == 2.0


@pytest.mark.slow
def test_the_stored_damped_seed_is_the_damped_servos_landing_optimum(robot):
    """The damped strong servo (docs/closed-loop.md, "A servo with damping") starts
    from its own seed and stays there, every check passing (after a change of the
    model `make seeds` rewrites it)."""
    options = CycleOptions(servo_scale=2.0, frame_rate=330.0, derivative_gain=0.5,
                           margins=hr.Margins(capture=0.01, clearance=0.008, normal=0.6))
    servo, layout = cycle_servo(robot, options)
    assert servo.derivative_gain == pytest.approx(1.0)
    seed = seeds.load_seed(servo, layout)
    assert seed is not None and seed.values["derivative_gain"] == pytest.approx(1.0)
    cycle = plan_cycle(robot, hr.Obstacle(), options, pulse_step_us=0.5)
    assert len(cycle.stages) == 1 and cycle.solution.ok and not cycle.binding
    assert cycle.solution.values["iterations"] <= 60
    assert cycle.solution.peak_use == pytest.approx(seed.peak_use, abs=2e-3)


def test_solution_files_round_trip_and_refuse_other_files(robot, default_cycle):
    d = seeds.solution_to_dict(default_cycle.solution, default_cycle.servo, hr.Obstacle())
    back = seeds.solution_from_dict(json.loads(json.dumps(d)))
    np.testing.assert_array_equal(back.targets, default_cycle.solution.targets)
    np.testing.assert_array_equal(back.lam_g, default_cycle.solution.lam_g)
    assert back.layout == default_cycle.solution.layout
    with pytest.raises(ValueError, match="not a hopbot-hoprest-solution version 2"):
        seeds.solution_from_dict({**d, "version": 1})
    del d["nodes"]
    with pytest.raises(ValueError, match="nodes"):
        seeds.solution_from_dict(d)


def test_cli_plan_exits_3_naming_the_drive_and_writes_the_best_attempt(
        robot, default_cycle, tmp_path, capsys, monkeypatch):
    """The command line on the default cycle (the session's, not solved again: the
    options it passes are checked instead)."""
    from hopbot.planner import hoprest_plan

    asked = []

    def plan_cycle(r, obstacle, options, pulse_step_us=None):
        asked.append((r == robot, obstacle, options, pulse_step_us))
        return default_cycle
    monkeypatch.setattr(hoprest_plan, "plan_cycle", plan_cycle)
    out, sol = tmp_path / "plan.json", tmp_path / "solution.json"
    code = cli.main(["plan", "-o", str(out), "--solution-out", str(sol)])
    assert asked == [(True, hr.Obstacle(), CycleOptions(), 0.5)]
    captured = capsys.readouterr()
    assert code == cli.EXIT_INFEASIBLE
    assert "no cycle within the margins: servo drive:" in captured.err
    assert "from the stored seed" in captured.out
    plan = read_plan(out)
    assert plan.method == "hoprest"
    assert seeds.solution_from_dict(json.loads(sol.read_text())).ok


@pytest.mark.parametrize("argv, flag", [
    (["plan", "--takeoff", "1,2,1.5"], "--takeoff"),
    (["plan", "--touchdown", "1.35,2.15,1.4", "--weight", "identity"], "--touchdown, --weight"),
    (["plan", "--method", "paper", "--drive", "0.9"], "--drive"),
    (["plan", "--method", "paper", "--cold"], "--cold"),
])
def test_an_option_of_the_other_method_is_refused(argv, flag, capsys):
    assert cli.main(argv) == cli.EXIT_INPUT
    err = capsys.readouterr().err
    assert flag in err and "not an option of the" in err


def test_paper_phases_join_smoothly(plan_dicts):
    """Consecutive polynomials meet in angle, rate and acceleration (steady cycle)."""
    phases = plan_dicts["paper"]["phases"]
    cycle = [p for p in phases if p["name"] != "launch"]
    order = cycle + cycle[:1]     # ... stance ends where the flight begins
    for a, b in zip(order[:-1], order[1:]):
        if a["ends_on"] == "touchdown":
            continue              # the impact changes the rates (eqs 30-34)
        for d in range(3):
            end = evaluate(np.array(a["servo_coeffs"]), np.array(a["duration"]), d)
            start = evaluate(np.array(b["servo_coeffs"]), np.array(0.0), d)
            np.testing.assert_allclose(end, start, atol=1e-6 * 10 ** d)


@pytest.mark.slow
def test_a_cold_solve_finds_the_stored_seed(robot, default_cycle):
    """Every stage from scratch reaches the seed's optimum (minutes)."""
    cold = plan_cycle(robot, hr.Obstacle(), CycleOptions(cold=True))
    assert cold.solution.ok
    assert cold.solution.peak_use == pytest.approx(default_cycle.solution.peak_use, abs=5e-3)


def test_the_height_objective_runs_after_the_seed_stage(robot, monkeypatch):
    """`hopbot limits` from a seed: the least-drive stage from the seed, then the
    height stage with the drive capped at the margin (IPOPT replaced by a stand-in
    that returns its start, at a drive within the cap: what is under test is the
    sequence of problems)."""
    servo, layout = cycle_servo(robot, CycleOptions())
    seed = seeds.load_seed(servo, layout)
    posed = []

    def solve(self, init=None, max_iter=3000, verbose=False, ipopt_options=None):
        posed.append((self.objective, self.use_cap, self.with_obstacle, init is seed))
        return dataclasses.replace(init, peak_use=0.8)
    monkeypatch.setattr(hr.HopToRest, "solve", solve)
    margins = hr.Margins()
    stages = hs.solve_staged(robot, hr.Obstacle(), servo, margins, layout,
                             objective="height", seed=seed)
    assert posed == [("use", 3.0, True, True), ("height", margins.use, True, False)]
    assert stages[0].values["stage"].startswith("from the stored seed")
    assert stages[1].values["stage"] == "highest obstacle within 0.85 of the line"


SEED_DIR = Path(__file__).resolve().parents[1] / "host" / "hopbot" / "data" / "seeds"


class _Started(Exception):
    """Raised by a stand-in of the optimizer with the start it was handed."""


def _started(robot, monkeypatch, options):
    """The start plan_cycle hands the optimizer (IPOPT replaced by a stand-in)."""
    from hopbot.planner import hoprest_plan

    def solve_staged(*args, seed=None, seed_name="", **kwargs):
        raise _Started(seed, seed_name)
    monkeypatch.setattr(hoprest_plan.hs, "solve_staged", solve_staged)
    with pytest.raises(_Started) as started:
        plan_cycle(robot, hr.Obstacle(), options)
    return started.value.args


def test_a_warm_start_not_the_stored_seed_starts_the_solve(robot, monkeypatch, tmp_path):
    """`--warm-start FILE`: that file's solution starts the stages, not the stored
    seed the frame grid would pick."""
    d = json.loads((SEED_DIR / "s777-50hz.json").read_text())
    stored = np.array(d["targets"])
    seed, name = _started(robot, monkeypatch, CycleOptions())
    np.testing.assert_array_equal(seed.targets, stored)
    assert name == "the stored seed"
    d["targets"] = (stored + 0.01).tolist()
    start = tmp_path / "start.json"
    start.write_text(json.dumps(d))
    warm, name = _started(robot, monkeypatch, CycleOptions(warm_start=str(start)))
    np.testing.assert_array_equal(warm.targets, stored + 0.01)
    assert name == f"the warm start {start}"     # the stages say where they started
    assert _started(robot, monkeypatch, CycleOptions(cold=True))[0] is None


@pytest.mark.parametrize("name, text, message", [
    (None, None, "solved on 330 Hz frames, this plan is on 50 Hz: give --frame-rate 330"),
    ("absent.json", None, "cannot read the start solution"),
    ("bad.json", "{oops", "not JSON"),
    ("plan.json", '{"format": "hopbot-plan"}', "not a hopbot-hoprest-solution version 2 file"),
])
def test_a_warm_start_that_does_not_fit_exits_2_before_the_optimizer(
        name, text, message, tmp_path, capsys, monkeypatch):
    """None: the stored 330 Hz seed given to the default (50 Hz) plan."""
    from hopbot.planner import hoprest_plan

    monkeypatch.setattr(hoprest_plan.hs, "solve_staged", None)   # never reached
    path = SEED_DIR / "x2-330hz.json" if name is None else tmp_path / name
    if text is not None:
        path.write_text(text)
    assert cli.main(["plan", "--warm-start", str(path)]) == cli.EXIT_INPUT
    err = capsys.readouterr().err
    assert message in err and str(path) in err


def test_cold_and_warm_start_together_are_refused(capsys):
    seed = str(SEED_DIR / "s777-50hz.json")
    assert cli.main(["plan", "--cold", "--warm-start", seed]) == cli.EXIT_INPUT
    assert "--cold and --warm-start" in capsys.readouterr().err
    assert cli.main(["plan", "--method", "paper", "--warm-start", seed]) == cli.EXIT_INPUT
    assert "--warm-start: not an option of the paper method" in capsys.readouterr().err
