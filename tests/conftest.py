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
