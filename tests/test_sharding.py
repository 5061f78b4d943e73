"""Restarts over several devices (issue 8): 2 fake CPU devices in a subprocess (the device
count is fixed before JAX starts, tests/_sharding_driver.py, which says why two), against a
one-device run in the same process: replicas bit for bit, with the chunks split evenly and with
an idle slot; SPMD within ``_SPMD_RTOL`` of the one-device run, with the same statuses and
iteration counts, in both splits; interrupted on 2 devices and resumed on 1: the one-device result
bit for bit. These are the claims of docs/sweeps.md, "Several devices and hosts"; two processes
of two devices each are tested in ``test_two_hosts_on_localhost``."""

import json
import os
import pathlib
import subprocess
import sys

import pytest

import graspjax as gj

HERE = pathlib.Path(__file__).parent

# SPMD against the one-device program: XLA partitions and fuses it differently, so results round
# differently; with the driver's short solver budget (2 x 12 steps, every lane runs to it) the
# differences stay at rounding level (3.6e-11 observed, relative to max(1, |value|))
_SPMD_RTOL = 1e-8
_SPMD_FIELDS = ("x", "objective", "violation", "q", "wrist", "f")


@pytest.fixture(scope="module")
def driver():
    if os.environ.get("GRASPJAX_SHARDING_TESTS") != "1":
        # the full suite took 16.3, 18.4 and 21.1 min on the 2-core CPU on 2026-12-25 (CI's bound: 20);
        # the driver's three compilations are 1.5-3 min of one worker, for several devices (issue 8)
        pytest.skip("~1.5-3 min on the 2-core CPU (three compilations in a subprocess), over CI's budget; "
                    "set GRASPJAX_SHARDING_TESTS=1 to run it")
    env = dict(os.environ)
    env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=2").strip()
    proc = subprocess.run([sys.executable, str(HERE / "_sharding_driver.py")], env=env, capture_output=True,
                          text=True, timeout=1200)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout)


def test_fake_devices_seen(driver):
    assert driver["n_devices_seen"] == 2
    assert driver["devices_ref"] == ["cpu:0"]
    assert driver["ref_x_finite"] is True


def test_replicas_bit_identical_to_one_device(driver):
    # 15 restarts in 8 chunks of 2 (the last padded) over 2 devices, each device used
    assert driver["replicas_devices"] == {"2": 2}
    assert driver["replicas_equal"] == {"2": True}
    # 5 restarts in 3 chunks on 2 devices: the second step has an idle slot
    assert driver["restarts"] == 5
    assert driver["replicas_5_on_2_equal"] is True


def test_spmd_near_the_one_device_result_in_both_splits(driver):
    # 15 restarts in 8 chunks (4 steps) and 5 in 3 chunks (the last step with an idle slot)
    assert driver["spmd_devices"] == {"2": 2}
    assert driver["spmd_x_finite"] is True
    assert set(driver["spmd_vs_1"]) == {"8_chunks", "3_chunks"}
    for case, diff in driver["spmd_vs_1"].items():
        for k in ("status", "outer_iterations", "inner_iterations", "feasible", "best"):
            assert diff[k + "_equal"] is True, (case, k)
        for k in _SPMD_FIELDS:
            assert diff[k + "_nan_equal"] is True, (case, k)
            assert diff[k] <= _SPMD_RTOL, (case, k, diff[k])


def test_stop_and_resume_across_device_counts(driver):
    # 15 restarts in 8 chunks, stopped after the first step of 2 devices (2 chunks = 4 restarts),
    # resumed from the checkpoint on 1 device: the one-device result, bit for bit
    assert set(driver["stop_resume"]) == {"2->1"}
    run = driver["stop_resume"]["2->1"]
    assert run["stopped_complete"] is False
    assert run["stopped_restarts"] == 4
    assert run["stopped_prefix_equal"] is True
    assert run["resumed_complete"] is True
    assert run["resumed_equal"] is True


@pytest.mark.parametrize("bad", [0, -1, "x", 10**6, 2.5, [object()]])
def test_bad_devices_rejected(bad):
    with pytest.raises(ValueError, match="devices"):
        gj.optimize.sharding.resolve_devices(bad)


def test_resolve_devices_forms():
    import jax

    assert gj.optimize.sharding.resolve_devices(None) == [jax.devices()[0]]
    assert gj.optimize.sharding.resolve_devices("all") == list(jax.devices())
    assert gj.optimize.sharding.resolve_devices(1) == [jax.devices()[0]]
    assert gj.optimize.sharding.resolve_devices("1") == [jax.devices()[0]]
    with pytest.raises(ValueError, match="twice"):
        gj.optimize.sharding.resolve_devices([jax.devices()[0]] * 2)


@pytest.mark.parametrize("bad", [0, -1, "x", True, None, 2.5])
def test_bad_cpu_device_counts_rejected(bad):
    with pytest.raises(ValueError, match="devices"):
        gj.optimize.sharding.request_cpu_devices(bad)


def test_request_cpu_devices_respects_a_count_set_in_xla_flags():
    """The count is fixed when JAX starts, so each case is a fresh process: "all" is one device
    per usable core; a count in XLA_FLAGS stands against a request, unless overridden."""
    code = ("import sys, jax; from graspjax.optimize.sharding import request_cpu_devices, usable_cores; "
            "n, over = sys.argv[1], sys.argv[2] == '1'; "
            "request_cpu_devices(n if n == 'all' else int(n), override_xla_flags=over); "
            "print(len(jax.devices('cpu')), usable_cores())")
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    seen = {}
    for flags, n, over in (("", "all", "0"), ("--xla_force_host_platform_device_count=3", "1", "0"),
                           ("--xla_force_host_platform_device_count=3", "2", "1")):
        proc = subprocess.run([sys.executable, "-c", code, n, over], env={**env, "XLA_FLAGS": flags, "JAX_PLATFORMS": "cpu"},
                              capture_output=True, text=True, timeout=120)
        assert proc.returncode == 0, proc.stderr[-2000:]
        seen[(flags != "", n)] = tuple(int(v) for v in proc.stdout.split())
    devices, cores = seen[(False, "all")]
    assert devices == cores == len(os.sched_getaffinity(0))
    assert seen[(True, "1")][0] == 3  # the user's XLA_FLAGS count stands
    assert seen[(True, "2")][0] == 2  # unless overridden (the baseline's --cpu-devices N)


def test_sweep_rejects_bad_sharding_before_work():
    with pytest.raises(ValueError, match="sharding"):
        gj.sweep(restarts=1, sharding="mpi")


@pytest.mark.skipif(os.environ.get("GRASPJAX_MULTIHOST_TESTS") != "1",
                    reason="~1.5 min on the 2-core CPU (three processes compile), over CI's budget; set GRASPJAX_MULTIHOST_TESTS=1")
def test_two_hosts_on_localhost(tmp_path):
    """jax.distributed over two local processes of 2 CPU devices each (gloo): both processes
    get the one-process 4-device result, bit for bit."""
    import socket

    import numpy as np

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = str(sock.getsockname()[1])
    script = str(HERE / "_multihost_driver.py")
    outs = [tmp_path / f"p{i}.npz" for i in (0, 1)]
    procs = [subprocess.Popen([sys.executable, script, str(i), port, str(outs[i])], stderr=subprocess.PIPE, text=True)
             for i in (0, 1)]
    for proc in procs:
        _, err = proc.communicate(timeout=900)
        assert proc.returncode == 0, err[-3000:]
    ref_out = tmp_path / "ref.npz"
    subprocess.run([sys.executable, script, "-1", port, str(ref_out)], check=True, timeout=900, capture_output=True)
    ref = np.load(ref_out)
    for out in outs:
        got = np.load(out)
        assert int(got["n_devices"]) == 4
        for key in ("x", "objective", "status"):
            np.testing.assert_array_equal(got[key], ref[key])
