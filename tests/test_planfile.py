"""The plan file contract (docs/plan-format.md): read once, typed, one error, every field."""

import copy
import json
import pickle

import numpy as np
import pytest

from hopbot import report
from hopbot.planfile import PlanFileError, plan_from_dict, read_plan, write_plan
from hopbot.sim.simulate import simulate_plan
from hopbot.table.pack import pack_plan

METHOD_SECTIONS = ("takeoff", "touchdown", "flight", "stance", "launch", "choices")


def _json(data):
    return json.loads(json.dumps(data))


@pytest.mark.parametrize("method", ["steady", "paper"])
def test_every_field_round_trips(plan_files, plan_dicts, method, tmp_path):
    """JSON object -> PlanFile -> JSON object is the identity, and so is the file."""
    data = _json(plan_dicts[method])
    plan = plan_from_dict(data)
    assert plan.to_dict() == data
    path = tmp_path / "plan.json"
    write_plan(plan, path)
    assert json.loads(path.read_text()) == data
    assert read_plan(path).to_dict() == data
    assert pickle.loads(pickle.dumps(plan)).to_dict() == data
    assert plan_files[method].to_dict() == data


def test_phases_join_consecutive_entries_into_one_piecewise(plan_files, plan_dicts):
    entries = plan_dicts["steady"]["phases"]
    plan = plan_files["steady"]
    assert [p.name for p in plan.phases] == ["launch", "flight", "stance"]
    for phase in plan.phases:
        mine = [e for e in entries if e["name"] == phase.name]
        assert phase.servo.pieces == len(mine)
        assert phase.duration == pytest.approx(sum(e["duration"] for e in mine), abs=1e-15)
        np.testing.assert_array_equal(phase.servo.coeffs, [e["servo_coeffs"] for e in mine])
        assert {e["ends_on"] for e in mine} == {phase.ends_on}


def test_reference_figures_are_the_planners_own(plan_files):
    """Computed once from the core (phases and samples), they equal the method's numbers."""
    for plan in plan_files.values():
        ref, fl = plan.reference, plan.flight
        assert ref.flight_time == fl.duration
        assert ref.stance_time == pytest.approx(plan.stance.duration, abs=1e-12)
        assert ref.launch_time == pytest.approx(plan.launch.duration, abs=1e-12)
        assert ref.landing_x == fl.landing_x and ref.foot_apex == fl.foot_apex
        assert ref.apex_rise == pytest.approx(fl.apex_rise, abs=1e-12)
        assert ref.min_clearance == min(ref.clearance.values())
        assert plan.stand_theta == plan.launch.stand_theta


def test_the_plan_is_read_only(plan_files):
    plan = plan_files["steady"]
    with pytest.raises(AttributeError):
        plan.method = "other"
    with pytest.raises(ValueError):
        plan.samples.theta[0, 0] = 1.0
    with pytest.raises(TypeError):
        plan.choices["x"] = 1


@pytest.mark.parametrize("change, key", [
    (lambda d: d.pop("robot"), "'robot' is missing"),
    (lambda d: d["obstacle"].pop("margin"), "'obstacle.margin' is missing"),
    (lambda d: d["phases"][1].update(ends_on="soon"), r"'phases\[1\].ends_on'"),
    (lambda d: d["phases"][0].update(servo_coeffs=[[0.0] * 7] * 2),
     r"'phases\[0\].servo_coeffs' must have shape 3 x 7"),
    (lambda d: d["phases"][0].update(duration=-1.0), r"'phases\[0\].duration' must be positive"),
    (lambda d: d.update(phases=[p for p in d["phases"] if p["name"] != "flight"]),
     "'phases' has no 'flight' phase"),
    (lambda d: d["samples"]["theta"].pop(), r"'samples.theta' must have shape \d+ x 3"),
    (lambda d: d["hold"].update(servo=[1.0, "x", 2.0]), "'hold.servo' must be numbers"),
    (lambda d: d["flight"].update(iterations=1.5), "'flight.iterations' must be a whole"),
    (lambda d: d["robot"]["segments"]["body"].update(mass=-1.0), "'robot' is not a valid"),
])
def test_a_bad_plan_fails_once_with_the_key_named(plan_dicts, change, key):
    data = _json(plan_dicts["paper"])
    change(data)
    with pytest.raises(PlanFileError, match=key):
        plan_from_dict(data)


def test_a_core_only_plan_runs_everywhere(plan_dicts, tmp_path):
    """A method that writes only the core keys (e.g. the coming "hoprest") is packed,
    simulated and reported: durations come from the phases, not the method's sections."""
    data = _json(plan_dicts["steady"])
    for key in METHOD_SECTIONS:
        data.pop(key)
    data["method"] = "hoprest"
    plan = plan_from_dict(data)
    assert plan.to_dict() == data
    assert plan.flight is None and plan.choices is None
    full = plan_from_dict(_json(plan_dicts["steady"]))
    assert plan.reference == full.reference
    np.testing.assert_allclose(plan.stand_theta, full.stand_theta, atol=1e-12)
    table, _ = pack_plan(plan)
    assert table == pack_plan(full)[0]
    sim = simulate_plan(plan, hops=1)
    assert sim.ok, sim.failure
    entries = report.write_report(plan, tmp_path / "figures")
    assert {e.paper_figure for e in entries} == {6, 9, 10, 11, 12}
    with pytest.raises(PlanFileError, match="takeoff, touchdown and flight"):
        report.flight_spec(plan)


def test_unknown_sections_are_kept(plan_dicts):
    data = _json(plan_dicts["paper"])
    data["notes"] = {"by": "someone", "list": [1, 2]}
    plan = plan_from_dict(data)
    assert plan.extra["notes"]["list"] == (1, 2)
    assert plan.to_dict() == data
    assert copy.deepcopy(plan.to_dict()) == data
