"""Shared fixtures: the embedded default robot and (once per session) planned hops."""

import pytest

from hopbot.model import load_robot


@pytest.fixture(scope="session")
def robot():
    return load_robot()
