"""Strict mode for every test: float64 and rank promotion raises (STYLE.md, "Tests")."""
import jax

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_rank_promotion", "raise")

import os  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from hypothesis import HealthCheck, settings  # noqa: E402

# Property tests (tests/test_properties.py): a fixed, derandomized profile with few examples so
# that CI time stays bounded and a failure reproduces; GRASPJAX_HYPOTHESIS=thorough for a long,
# randomized search.
settings.register_profile("ci", max_examples=12, derandomize=True, deadline=None, database=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("thorough", max_examples=400, derandomize=False, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.load_profile(os.environ.get("GRASPJAX_HYPOTHESIS", "ci"))

import graspjax  # noqa: E402


@pytest.fixture(scope="session")
def hand():
    """The DLR/HIT II model with the thesis' point fingertip (float64)."""
    return graspjax.dlr_hit2()


@pytest.fixture
def rng():
    return np.random.default_rng(20131)
