"""The most-margin objective of the hop-to-rest NLP (planner/hoprest.py).

Its variable, the extra distance e, must widen exactly the distance margins
(Margins.widened) and nothing else: checked row by row at the stored seed,
without solving. The staged solve must run it after the least-drive stage and
carry the margin it finds into the scenario stages and the plan's checks.
"""

import dataclasses

import numpy as np
import pytest

from hopbot.planner import hoprest as hr
from hopbot.planner import hoprest_plan as hp
from hopbot.planner import hoprest_seed as seeds
from hopbot.planner import hoprest_stages as hs

E = 0.002


@pytest.fixture(scope="module")
def rows(robot, seeded):
    """The margin NLP's rows at the seed with e = 0 and e = E, their bounds, names."""
    servo, layout, seed = seeded
    nlp = hr.HopToRest(robot, hr.Obstacle(), servo, hr.Margins(), layout, use_cap=3.0,
                       objective="margin")
    nlp.guess(seed)
    start = nlp.opti.initial()

    def g(e):
        return np.array(nlp.opti.value(nlp.opti.g, start + [nlp.extra == e])).ravel()
    lb = np.array(nlp.opti.value(nlp.opti.lbg, start)).ravel()
    ub = np.array(nlp.opti.value(nlp.opti.ubg, start)).ravel()
    return g(0.0), g(E), lb, ub, np.array(nlp.names)


def _slack(g, lb, ub):
    """Each row's distance to its bound (rows here have one finite bound)."""
    return np.where(np.isfinite(lb), g - lb, ub - g)


def test_without_extra_it_is_the_least_drive_nlp(robot, seeded, rows):
    servo, layout, seed = seeded
    use = hr.HopToRest(robot, hr.Obstacle(), servo, hr.Margins(), layout, use_cap=3.0)
    use.guess(seed)
    start = use.opti.initial()
    slack_use = _slack(*(np.array(use.opti.value(v, start)).ravel()
                         for v in (use.opti.g, use.opti.lbg, use.opti.ubg)))
    g0, _, lb, ub, names = rows
    # the margin NLP has its own bound row and splits the rest COG's two-sided row
    own = ~np.isin(names, ["extra margin in its bounds", "rest COG over the sole"])
    shared = ~np.isin(np.array(use.names), ["rest COG over the sole"])
    assert list(names[own]) == list(np.array(use.names)[shared])
    # (a row may be written the other way round, so compare distances to the bounds)
    np.testing.assert_allclose(_slack(g0, lb, ub)[own], slack_use[shared], atol=1e-12)


def test_the_extra_distance_tightens_exactly_the_distance_margins(robot, rows):
    g0, g1, lb, ub, names = rows
    change = _slack(g1, lb, ub) - _slack(g0, lb, ub)
    distance = ("clearance toe", "clearance heel", "clearance sole over the near edge",
                "clearance sole over the far edge", "landing heel past the far edge",
                "take-off toe before the near edge", "rest COG over the sole")
    moved = {str(n) for n in names[np.abs(change) > 1e-12]}
    assert moved == set(distance) | {"CoP toe", "CoP heel", "impact CoP toe",
                                     "impact CoP heel", "extra margin in its bounds"}
    # a distance in metres: every one of its rows loses E of slack (the smooth max
    # of the clearance rows shifts with all its pieces)
    dist = np.isin(names, distance)
    np.testing.assert_allclose(change[dist], -E, atol=1e-12)
    # a moment about the ankle: E times the load (0 where the foot lifts off), the
    # same at both ends of the sole
    weight = robot.total_mass * robot.gravity
    toe, heel = names == "CoP toe", names == "CoP heel"
    load = -change[toe] / E
    assert np.all(load > -1e-9) and np.all(load < 3 * weight)
    assert np.sum(load < 1e-9) <= 1       # the lift-off node
    np.testing.assert_allclose(change[heel], change[toe], atol=1e-12)
    impulse = g0[names == "impact pushes"][0]
    for end in ("impact CoP toe", "impact CoP heel"):
        np.testing.assert_allclose(change[names == end], -E * impulse, rtol=1e-9)


def test_widened_and_kept_extra():
    m = hr.Margins(capture=0.01)
    w = m.widened(0.003)
    assert (w.cop, w.clearance, w.stand_cog, w.capture) == pytest.approx(
        (0.011, 0.008, 0.013, 0.013))
    assert (w.use, w.friction, w.normal, w.range) == (m.use, m.friction, m.normal, m.range)
    assert hr.Margins().widened(0.003).capture is None
    sol = dataclasses.make_dataclass("S", ["values"])
    assert hs.kept_extra(sol({"extra": 0.0041239})) == pytest.approx(0.00412)
    assert hs.kept_extra(sol({"extra": -1e-9})) == 0.0


def test_the_margin_stage_follows_the_seed_and_its_margin_is_kept(robot, seeded, monkeypatch):
    """From a seed: the least-drive stage, then the margin stage with the drive capped
    at the margin, then the scenario stages keeping the widened margins (IPOPT
    replaced by a stand-in: what is under test is the sequence of problems)."""
    servo, layout, seed = seeded
    posed = []

    def solve(self, init=None, max_iter=3000, verbose=False, ipopt_options=None):
        posed.append((self.objective, self.use_cap, self.mg, bool(self.scenarios)))
        if self.objective == "margin":
            return dataclasses.replace(init, values={**init.values, "extra": 0.0031234})
        if self.scenarios:      # the first scenario stage fails: the sequence ends
            return dataclasses.replace(init, ok=False)
        return dataclasses.replace(init, peak_use=0.8)      # within the cap
    monkeypatch.setattr(hr.HopToRest, "solve", solve)
    margins = hr.Margins()
    weak = hp.cycle_scenarios(robot, servo, ("weak",))
    stages = hs.solve_staged(robot, hr.Obstacle(), servo, margins, layout,
                             objective="margin", seed=seed, scenarios=weak)
    assert [p[0] for p in posed] == ["use", "margin", "use"]
    assert posed[1][1] == margins.use and posed[1][2] == margins
    assert posed[2][2] == margins.widened(0.00312) and posed[2][3]
    assert stages[1].values["stage"] == "most margin within 0.85 of the line"


@pytest.fixture(scope="module")
def margin_cycle(robot):
    """plan_cycle of the margin objective for the servo that hops (2 x the S777 at
    330 Hz, whose least-drive plan keeps every margin), the optimizer replaced by
    its seed claiming ``extra`` m at its nodes."""
    options = hp.CycleOptions(objective="margin", servo_scale=2.0, frame_rate=330.0)
    seed = seeds.load_seed(*hp.cycle_servo(robot, options))
    assert seed is not None

    def plan(extra):
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(hs, "solve_staged", lambda *a, **k: [dataclasses.replace(
                seed, ok=True, values={**seed.values, "extra": extra})])
            return hp.plan_cycle(robot, hr.Obstacle(), options, pulse_step_us=0.5)
    return plan


def test_a_margin_plan_is_checked_against_its_widened_margins(robot, margin_cycle):
    cycle = margin_cycle(0.0005)
    assert not cycle.binding
    assert cycle.extra == pytest.approx(0.0005)
    assert cycle.plan.margins == hr.Margins().widened(0.0005)
    limit = {c.name: c.limit for c in cycle.plan.checks}
    assert limit["cop_toe"] == pytest.approx(robot.toe - 0.0085)
    assert limit["clearance_sole"] == pytest.approx(0.0055)


def test_the_plan_keeps_only_the_margin_that_holds_densely(robot, margin_cycle):
    """An extra the predicted motion does not keep is cut to what it keeps: every
    distance check then passes, the closest within 0.02 mm of its limit."""
    cycle = margin_cycle(0.02)
    assert 0.0 < cycle.extra < 0.02
    assert cycle.plan.margins == hr.Margins().widened(cycle.extra)
    dist = [c for c in cycle.plan.checks if c.name.startswith(hp.DISTANCE_CHECKS)]
    assert all(c.ok for c in dist)
    assert hp.distance_shortfall(cycle.plan.checks) == 0.0
    assert min(abs(c.value - c.limit) for c in dist) < 2e-5


@pytest.mark.slow
def test_the_margin_objective_widens_the_margins_of_a_real_solve(robot):
    """The S777 at 50 Hz with the drive allowed up to 2.3 of its line (its least
    drive is 2.08): IPOPT from the seed, then the margin stage (about a minute).
    The plan keeps millimetres more than the defaults, checked densely on its
    predicted motion, and its drive stays at the cap it was given."""
    options = hp.CycleOptions(objective="margin", margins=hr.Margins(use=2.3))
    cycle = hp.plan_cycle(robot, hr.Obstacle(), options, pulse_step_us=0.5)
    assert cycle.solution.ok and not cycle.binding
    assert cycle.extra > 0.003
    assert cycle.solution.peak_use == pytest.approx(2.3, abs=1e-3)
    assert cycle.plan.margins == hr.Margins(use=2.3).widened(cycle.extra)
    assert all(c.ok for c in cycle.plan.checks)


def test_a_margin_seed_keeps_its_objective_and_serves_only_its_own(seeded, tmp_path):
    """The solution file carries the objective and the extra distance; the margin
    objective takes a margin seed first and a least-drive one else, the least-drive
    objective never a margin seed (it would start far from its optimum)."""
    import json
    servo, layout, seed = seeded
    margin = dataclasses.replace(seed, values={**seed.values, "objective": "margin",
                                               "extra": 0.00606})
    use, wide = tmp_path / "a-use.json", tmp_path / "a-margin.json"
    use.write_text(json.dumps(seeds.solution_to_dict(seed, servo, hr.Obstacle())))
    wide.write_text(json.dumps(seeds.solution_to_dict(margin, servo, hr.Obstacle())))
    back = seeds.solution_from_dict(json.loads(wide.read_text()))
    assert (back.values["objective"], back.values["extra"]) == ("margin", 0.00606)
    both = [wide, use]
    assert seeds.load_seed(servo, layout, both, objective="margin").values["extra"] == 0.00606
    assert seeds.load_seed(servo, layout, both).values["objective"] == "use"
    assert seeds.load_seed(servo, layout, [use], objective="margin").values["objective"] == "use"
    assert seeds.load_seed(servo, layout, [wide]) is None
    for objective in ("use", "height"):
        assert seeds.load_seed(servo, layout, both, objective=objective
                               ).values["objective"] == "use"


def test_a_margin_seed_is_solved_at_once(robot, seeded, monkeypatch):
    servo, layout, seed = seeded
    margin = dataclasses.replace(seed, values={**seed.values, "objective": "margin"})
    posed = []

    def solve(self, init=None, max_iter=3000, verbose=False, ipopt_options=None):
        posed.append((self.objective, self.use_cap, init is margin))
        return init
    monkeypatch.setattr(hr.HopToRest, "solve", solve)
    stages = hs.solve_staged(robot, hr.Obstacle(), servo, hr.Margins(), layout,
                             objective="margin", seed=margin)
    assert posed == [("margin", 0.85, True)]
    assert stages[0].values["stage"] == "from the stored seed, most margin within 0.85 of the line"


@pytest.mark.slow
def test_the_stored_margin_seed_is_the_strong_servos_margin_optimum(robot):
    """From its stored seed the strong servo's margin problem stays where the seed
    is (after a change of the model `make seeds` rewrites it), every check passing."""
    options = hp.CycleOptions(objective="margin", servo_scale=2.0, frame_rate=330.0)
    seed = seeds.load_seed(*hp.cycle_servo(robot, options), objective="margin")
    assert seed is not None and seed.values["objective"] == "margin"
    cycle = hp.plan_cycle(robot, hr.Obstacle(), options, pulse_step_us=0.5)
    assert len(cycle.stages) == 1 and cycle.solution.ok and not cycle.binding
    assert cycle.solution.values["extra"] == pytest.approx(seed.values["extra"], abs=5e-5)
    assert cycle.extra == pytest.approx(hs.floor_extra(seed.values["extra"]), abs=1e-5)


@pytest.mark.parametrize("objective", ["margin", "height"])
def test_no_objective_stage_above_the_cap(robot, seeded, monkeypatch, objective):
    """When even the least drive is above the cap (the S777: 2.08 of its line) the
    objective's stage is not posed: it could only fail, after minutes of IPOPT."""
    servo, layout, seed = seeded
    posed = []

    def solve(self, init=None, max_iter=3000, verbose=False, ipopt_options=None):
        posed.append(self.objective)
        return dataclasses.replace(init, peak_use=2.08)
    monkeypatch.setattr(hr.HopToRest, "solve", solve)
    stages = hs.solve_staged(robot, hr.Obstacle(), servo, hr.Margins(), layout,
                             objective=objective, seed=seed)
    assert posed == ["use"] and len(stages) == 1
