"""Strict mode for every test: float64 and rank promotion raises (STYLE.md, "Tests")."""
import jax

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_rank_promotion", "raise")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

import graspjax  # noqa: E402


@pytest.fixture(scope="session")
def hand():
    """The DLR/HIT II model with the thesis' point fingertip (float64)."""
    return graspjax.dlr_hit2()


@pytest.fixture
def rng():
    return np.random.default_rng(20131)


# Test files that run the same compiled sweep solver (the collision-free 4b problem on the ⌀4 cm
# cylinder, 6 restarts) share one pytest-xdist worker, so that graspjax's compiled-function cache
# compiles it once; every other file is its own group (pytest-xdist's "loadfile", which keeps the
# module-scoped fixtures in one process).
_SHARED_WORKER = {"test_readme.py": "test_grasp_optimization.py"}


def pytest_collection_modifyitems(config, items):
    for item in items:
        name = item.path.name
        item.add_marker(pytest.mark.xdist_group(_SHARED_WORKER.get(name, name)))
