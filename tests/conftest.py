"""Shared fixtures: the two scenario tables and a tiny experiment config."""

import pytest

from dronecoach.core import build_table, load_scenario
from dronecoach.experiment.config import parse_config


@pytest.fixture(scope="session")
def open_table():
    return build_table(load_scenario("open"))


@pytest.fixture(scope="session")
def pillars_table():
    return build_table(load_scenario("pillars"))


@pytest.fixture
def tiny_config():
    """2 scenarios x 4 paper conditions x 3 agents x 4 episodes."""
    return parse_config({"name": "tiny", "seed": 7, "agents": 3, "episodes": 4})
