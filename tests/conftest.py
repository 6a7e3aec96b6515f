"""Shared fixtures: the embedded default robot and (once per session) planned hops."""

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
    """The default hop (0.01 x 0.01 m) by each method, as Plan objects."""
    return {m: plan_hop(robot, 0.01, 0.01, PlanOptions(method=m)) for m in ("optimal", "paper")}


@pytest.fixture(scope="session")
def paper_scenario(robot):
    """The paper's own take-off and touchdown through hopbot's paper method (0.5 s)."""
    from hopbot.planner.plan import PAPER_TAKEOFF

    return plan_hop(robot, 0.01, 0.01, PlanOptions(method="paper", takeoff=PAPER_TAKEOFF))


@pytest.fixture(scope="session")
def plan_dicts(planned):
    """The same plans as their JSON objects (docs/plan-format.md)."""
    return {m: planfile.plan_to_dict(p) for m, p in planned.items()}


@pytest.fixture(scope="session")
def plan_files(planned):
    """The same plans as the downstream side reads them (planfile.PlanFile)."""
    return {m: planfile.plan_file(p) for m, p in planned.items()}
