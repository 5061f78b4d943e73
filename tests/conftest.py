"""Strict mode for every test: float64 and rank promotion raises (STYLE.md, "Tests"); the shared
compilation cache, the hypothesis profiles, the xdist groups and the `slow` marker.

No hook reruns failed tests: an in-place rerun reuses the test's fixture values (its ``tmp_path``,
``monkeypatch`` and ``rng`` as the failed run left them), so it could not tell a one-off fault from
an input- or state-dependent bug, and a skip or fail raised in a rerun escaped pytest's handling.
To see whether a failure recurs, run the test again in a fresh process
(``python -m pytest tests/FILE.py::TEST``)."""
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


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    """A fresh graspjax cache directory (GRASPJAX_CACHE: mesh grids, convex parts) per test module."""
    mp = pytest.MonkeyPatch()
    mp.setenv("GRASPJAX_CACHE", str(tmp_path_factory.mktemp("gjcache")))
    yield
    mp.undo()


@pytest.fixture(scope="session")
def hand():
    """The DLR/HIT II model with the thesis' point fingertip (float64)."""
    return graspjax.dlr_hit2()


@pytest.fixture
def rng():
    return np.random.default_rng(20131)


# Test files that run the same compiled sweep solver (the collision-free 4b problem on the ⌀4 cm
# cylinder, 6 restarts, seed 3) share one pytest-xdist worker, so that graspjax's compiled-function
# cache compiles it once; every other file is its own group (pytest-xdist's "loadfile", which keeps
# the module-scoped fixtures in one process).
_SHARED_WORKER = {"test_readme.py": "test_grasp_optimization.py", "test_evaluate.py": "test_grasp_optimization.py",
                  "test_report.py": "test_grasp_optimization.py"}

# The `slow` marker (pyproject.toml): whole sweeps, subprocesses, multi-device runs and the heaviest
# compilations, deselected by `python -m pytest -m "not slow"` (the quick loop, meant to stay under
# 5 minutes on the 2-core CPU); CI runs everything. The quick loop keeps the float64 checks of every
# stage against its references; the compilations it leaves out are the MJX check, the GFO layer's
# batched solves and derivatives (the property tests keep the GFO in it), the KKT sensitivities, float32
# variants and jit/vmap-against-loop checks. One list here rather than decorators spread over files.
# Whole files, except the named quick tests in them:
_SLOW_FILES = {
    "test_grasp_optimization.py": {"test_grasp_status_classes", "test_face_excess_is_the_projects_into_a_face_predicate",
                                   "test_rank_grasps_puts_holding_grasps_first"},
    "test_hardening.py": set(),  # interrupted and resumed sweeps, a real SIGINT to a subprocess
    "test_evaluate.py": {"test_a_bug_exits_1_with_one_line", "test_bad_input_exits_2_not_1",
                         "test_sweep_validate_bad_engine_exits_2"},
    # the KKT sensitivities and SGI: one compilation of ~20-70 s that every SGI test needs
    "test_grasp_improvement.py": {"test_sgi_status_follows_the_status_convention"},
    # 3 fake CPU devices in a subprocess, CPU-device counts in subprocesses
    "test_sharding.py": {"test_bad_devices_rejected", "test_resolve_devices_forms", "test_bad_cpu_device_counts_rejected",
                         "test_sweep_rejects_bad_sharding_before_work"},
    # one MJX model and check compiled for the whole file (~40 s), more for the clearance rows
    "test_mjx_check.py": {"test_missing_mjx_pair_raises_at_setup"},
    # batched GFO solves of several shapes, in float64 and float32, and their Jacobians
    "test_force_optimization.py": set(),
    "test_gfo_derivatives.py": set(),
}
# Single tests:
_SLOW_TESTS = {
    "test_linalg.py": {"test_sweep_program_has_no_lapack_calls",  # the whole sweep program, lowered twice
                       "test_float32_programs_use_full_precision_products",  # the sweep program traced in float32
                       "test_derivatives_match_central_differences"},
    "test_config.py": {"test_cli_config_error_exits_2_with_one_line"},  # subprocesses
    "test_cli.py": {"test_the_installed_entry_point_runs_and_rejects_bad_input"},  # subprocesses
    "test_benchmarks.py": {"test_scipy_baseline_child_runs_on_one_core", "test_scipy_baseline_one_restart"},  # subprocesses
    "test_xla_flags.py": {"test_jitted_linear_algebra_does_not_deadlock", "test_importing_after_backend_start_warns",
                          "test_large_vmapped_batches_are_exact", "test_a_user_choice_is_kept"},  # subprocesses
    # heavy compilations of their own (10-25 s each on the 2-core CPU)
    "test_clearance.py": {"test_self_clearance_is_the_self_part_of_clearances", "test_float32_runs_without_nan",
                          "test_clearance_gradients_match_finite_differences"},
    "test_augmented_lagrangian.py": {"test_float32_solve_matches_slsqp", "test_float32_restoration_polish_reaches_rounding_level",
                                     "test_float32_start_with_float64_outputs_of_fun"},
    "test_kinematics.py": {"test_jit_vmap_and_loop_agree", "test_float32_ik_at_the_limits"},
    "test_objects.py": {"test_jit_vmap_loop_agree", "test_float32_objects"},
    "test_hand_model.py": {"test_model_is_an_immutable_pytree_with_static_names"},
    # a sweep over two meshes (~50 s of compilation), a single-mesh sweep's own program, two MJX check models
    "test_objects_sweep.py": {"test_one_compiled_program_for_all_meshes", "test_each_mesh_equals_its_single_mesh_sweep",
                              "test_padding_keeps_the_support_points", "test_outputs_per_object_and_a_summary_that_adds_up",
                              "test_cli_sweep_over_meshes_checks_each_with_its_own_model",
                              "test_a_stopped_sweep_resumes_from_the_command_line"},
    # the physics test's squeeze (~25 s of JAX compilation) and the MJX check (~40 s) on a decomposed mesh
    "test_decomposition.py": {"test_physics_test_runs_on_a_decomposed_mesh", "test_mjx_check_measures_the_parts"},
}


def _is_slow(item) -> bool:
    name, test = item.path.name, getattr(item, "originalname", item.name)
    if name in _SLOW_FILES:
        return test not in _SLOW_FILES[name]
    return test in _SLOW_TESTS.get(name, ())


def pytest_collection_modifyitems(config, items):
    checked = set()
    for item in items:
        name = item.path.name
        item.add_marker(pytest.mark.xdist_group(_SHARED_WORKER.get(name, name)))
        if _is_slow(item):
            item.add_marker(pytest.mark.slow)
        module = getattr(item, "module", None)
        if module is not None and name not in checked:  # a renamed test must not drop out of the lists
            checked.add(name)
            stale = {t for t in (_SLOW_FILES.get(name, set()) | _SLOW_TESTS.get(name, set())) if not hasattr(module, t)}
            if stale:
                raise pytest.UsageError(f"tests/conftest.py names tests that {name} does not define: {sorted(stale)}")


def pytest_unconfigure(config):
    if os.environ.get("GRASPJAX_TEST_CACHE_OWNER") == str(os.getpid()):
        import shutil

        shutil.rmtree(os.environ["JAX_COMPILATION_CACHE_DIR"], ignore_errors=True)
