"""Shared fixtures: the embedded default robot, (once per session) planned hops and the
firmware built for the closed loop."""

import json
from pathlib import Path

import pytest

from hopbot import planfile
from hopbot.model import load_robot
from hopbot.planner import PlanOptions, plan_hop


def pytest_configure(config):
    config.addinivalue_line(
        "markers", "slow: minutes-long searches and sweeps; `make test` skips them, "
        "`make test-all` runs them")


@pytest.fixture(scope="session")
def robot():
    return load_robot()


@pytest.fixture(scope="session")
def planned(robot):
    """The 0.01 x 0.01 m hop by the steady-cycle (paper) method, as Plan objects."""
    return {m: plan_hop(robot, 0.01, 0.01, PlanOptions(method=m)) for m in ("paper",)}


@pytest.fixture(scope="session")
def paper_scenario(robot):
    """The paper's own take-off and touchdown through hopbot's paper method (0.5 s)."""
    from hopbot.planner.plan import PAPER_TAKEOFF

    return plan_hop(robot, 0.01, 0.01, PlanOptions(method="paper", takeoff=PAPER_TAKEOFF))


# A clean steady cycle for the steady-cycle machinery (pack, firmware, link, the
# simulations): it keeps every limit of its planner, which the paper method's
# does not. Written by the SLSQP method retired in issue 12, at commit cbf5db0
# (`hopbot plan -o tests/data/steady-cycle.json`); test input, not an expected value.
STEADY = Path(__file__).parent / "data" / "steady-cycle.json"


@pytest.fixture(scope="session")
def plan_dicts(planned):
    """The paper plan's JSON object and the stored steady cycle (docs/plan-format.md)."""
    out = {m: planfile.plan_to_dict(p) for m, p in planned.items()}
    out["steady"] = json.loads(STEADY.read_text())
    return out


@pytest.fixture(scope="session")
def plan_files(plan_dicts):
    """The same plans as the downstream side reads them (planfile.PlanFile)."""
    return {m: planfile.plan_from_dict(d) for m, d in plan_dicts.items()}


@pytest.fixture(scope="session")
def seeded(robot):
    """The default robot's servo, frame layout and stored least-drive seed."""
    from hopbot.planner import hoprest_plan as hp
    from hopbot.planner import hoprest_seed as seeds
    servo, layout = hp.cycle_servo(robot, hp.CycleOptions())
    seed = seeds.load_seed(servo, layout)
    assert seed is not None
    return servo, layout, seed


@pytest.fixture(scope="session")
def default_cycle(robot):
    """The default plan: the hop-to-rest cycle of the default robot over 10 x 10 mm,
    from the stored seed (seconds)."""
    from hopbot.planner import hoprest as hr
    from hopbot.planner.hoprest_plan import plan_cycle
    from hopbot.table import layout
    return plan_cycle(robot, hr.Obstacle(), pulse_step_us=1e6 / layout.TIMER_HZ)


@pytest.fixture(scope="session")
def shuffle(robot):
    """The hop-to-rest optimizer's first stage: no obstacle, no deadband or friction
    (about a minute of IPOPT, once per session)."""
    import dataclasses

    from hopbot.planner import hoprest as hr
    sv = dataclasses.replace(hr.Servo.of(robot), deadband_us=0.0, friction=0.0)
    nlp = hr.HopToRest(robot, hr.Obstacle(), sv, hr.Margins(), hr.Layout(), use_cap=3.0,
                       with_obstacle=False)
    return nlp.solve(), sv


@pytest.fixture(scope="session")
def shuffle_plan(robot, shuffle):
    """That stage's solution as a plan, its targets moved to whole ticks."""
    import dataclasses

    from hopbot.planner import hoprest as hr
    from hopbot.planner import hoprest_plan as hp
    from hopbot.table import layout
    sol, sv = shuffle
    plan = hp.make_plan(dataclasses.replace(robot, servo=sv), sv, sol, hr.Obstacle(),
                        rest=0.3, pulse_step_us=1e6 / layout.TIMER_HZ)
    return plan, sol, sv


@pytest.fixture(scope="session")
def loop_fw(tmp_path_factory):
    """The firmware ELF and the lockstep library (sim/sil.py), built once per session."""
    from hopbot.sim import sil
    try:
        return sil.build_firmware(tmp_path_factory.mktemp("lockstep"),
                                  Path(__file__).resolve().parents[1] / "firmware")
    except sil.SilError as exc:
        pytest.fail(str(exc))
