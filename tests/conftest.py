"""Strict mode for every test: float64 and rank promotion raises (STYLE.md, "Tests")."""
import jax

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_rank_promotion", "raise")

import os  # noqa: E402

# The command line's persistent compilation cache (graspjax.cli.compile_cache.enable_compile_cache) stays off
# in tests, so that no test writes into the user's ~/.cache or reads a stale entry from it;
# tests/test_cli.py turns it on in a temporary directory to test it.
os.environ.setdefault("GRASPJAX_COMPILE_CACHE", "off")

# One JAX compilation cache for this test run, shared by both pytest-xdist workers and the
# subprocesses they start, in a fresh temporary directory (so nothing stale is read and nothing
# is left behind): a program that tests in two processes compile (the default sweep's solver,
# the improvement step's KKT system, ...) compiles once. Bounded, so that JAX locks it between
# the processes. The pytest process that made the directory removes it at the end.
import tempfile  # noqa: E402

if "JAX_COMPILATION_CACHE_DIR" not in os.environ and os.environ.get("GRASPJAX_TEST_SHARED_CACHE", "1") != "0":
    os.environ["JAX_COMPILATION_CACHE_DIR"] = tempfile.mkdtemp(prefix="graspjax-tests-jax-cache-")
    os.environ["GRASPJAX_TEST_CACHE_OWNER"] = str(os.getpid())
    os.environ.setdefault("JAX_COMPILATION_CACHE_MAX_SIZE", str(4 << 30))
if os.environ.get("JAX_COMPILATION_CACHE_DIR"):
    jax.config.update("jax_compilation_cache_dir", os.environ["JAX_COMPILATION_CACHE_DIR"])
    jax.config.update("jax_compilation_cache_max_size", int(os.environ.get("JAX_COMPILATION_CACHE_MAX_SIZE", "-1")))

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


# Test files that run the same compiled sweep solver (the collision-free 4b problem on the ⌀4 cm
# cylinder, 6 restarts) share one pytest-xdist worker, so that graspjax's compiled-function cache
# compiles it once; every other file is its own group (pytest-xdist's "loadfile", which keeps the
# module-scoped fixtures in one process).
_SHARED_WORKER = {"test_readme.py": "test_grasp_optimization.py"}


def pytest_collection_modifyitems(config, items):
    for item in items:
        name = item.path.name
        item.add_marker(pytest.mark.xdist_group(_SHARED_WORKER.get(name, name)))


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    """On a failed test body, run it three times more and add the outcomes to the report (the
    test still fails): once with the same compiled programs, once after ``jax.clear_caches()``
    with the persistent compilation cache on (what the shared cache holds is reloaded, a miss
    recompiles), once after another ``jax.clear_caches()`` with that cache off. A flake of the
    ellipsoid tests (a wrong value from one jitted program, seen in about one full run in five,
    never alone) is then told apart: a one-off runtime fault (the first rerun passes), a bad
    executable in memory (the reload passes), a bad entry of the shared cache (only the fresh
    compile passes) or a deterministic failure (all fail). Function-scoped fixtures are reused, so a
    test drawing from ``rng`` reruns on new draws. Only for bodies under 30 s;
    GRASPJAX_TEST_RERUN_DIAGNOSIS=0 turns it off."""
    outcome = yield
    report = outcome.get_result()
    if call.when != "call" or not report.failed or os.environ.get("GRASPJAX_TEST_RERUN_DIAGNOSIS", "1") == "0":
        return
    if call.duration > 30.0:  # a slow test would stretch a failing CI run by twice its time
        return

    def rerun():
        try:
            item.runtest()
            return "passed"
        except Exception as exc:  # noqa: BLE001 - any failure is an outcome
            return f"failed ({type(exc).__name__})"

    same = rerun()
    cache_on = jax.config.jax_enable_compilation_cache
    jax.clear_caches()
    reloaded = rerun() if cache_on and jax.config.jax_compilation_cache_dir else "not run (no persistent cache)"
    try:
        jax.clear_caches()
        jax.config.update("jax_enable_compilation_cache", False)
        fresh = rerun()
    finally:
        jax.config.update("jax_enable_compilation_cache", cache_on)
    verdict = ("a one-off runtime fault" if same == "passed" else
               "a bad executable in memory" if reloaded == "passed" and fresh == "passed" else
               "a bad entry of the persistent cache" if fresh == "passed" and reloaded.startswith("failed") else
               "a bad executable (in memory or from the persistent cache)" if fresh == "passed" else
               "deterministic")
    text = (f"same programs: {same}; reloaded (persistent cache on, a miss recompiles): {reloaded}; "
            f"freshly compiled, no persistent cache: {fresh} -> {verdict}")
    report.sections.append(("rerun diagnosis", text))


def pytest_unconfigure(config):
    if os.environ.get("GRASPJAX_TEST_CACHE_OWNER") == str(os.getpid()):
        import shutil

        shutil.rmtree(os.environ["JAX_COMPILATION_CACHE_DIR"], ignore_errors=True)
