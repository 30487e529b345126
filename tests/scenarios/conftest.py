import functools

import pytest

import scenarios
from hrc_localizer.scenario_bridge import paper_cell_spec


@functools.lru_cache(maxsize=None)
def _run(name: str, seed: int):
    return scenarios.simulate(name, seed, paper_cell_spec())


@pytest.fixture(scope="session")
def run():
    """run(name, seed) -> SimulatedRun, cached for the session (simulation is deterministic)."""
    return _run
