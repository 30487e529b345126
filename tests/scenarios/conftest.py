import functools

import pytest

import scenarios


@functools.lru_cache(maxsize=None)
def _run(name: str, seed: int):
    return scenarios.simulate(name, seed)


@pytest.fixture(scope="session")
def run():
    """run(name, seed) -> SimulatedRun, cached for the session (simulation is deterministic)."""
    return _run
