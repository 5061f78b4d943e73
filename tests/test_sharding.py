"""Restarts over several devices (issue 8): 4 fake CPU devices in a subprocess (the device
count is fixed before JAX starts), results compared bit for bit with a one-device run."""

import json
import os
import pathlib
import subprocess
import sys

import pytest

import graspjax as gj

HERE = pathlib.Path(__file__).parent


@pytest.fixture(scope="module")
def driver():
    env = dict(os.environ)
    env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=4").strip()
    proc = subprocess.run([sys.executable, str(HERE / "_sharding_driver.py")], env=env, capture_output=True,
                          text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout)


def test_fake_devices_seen(driver):
    assert driver["n_devices_seen"] == 4
    assert driver["devices_ref"] == ["cpu:0"]


def test_replicas_bit_identical_to_one_device(driver):
    # 5 restarts in chunks of 2: 3 chunks, the last padded; 2 devices leave an idle slot
    assert driver["restarts"] == 5
    assert driver["replicas_2_devices"] == 2
    assert driver["replicas_2_equal"] is True


def test_spmd_same_for_every_device_count(driver):
    assert driver["spmd_finite"] is True
    assert driver["spmd_2_vs_4_equal"] is True


def test_stop_and_resume_across_device_counts(driver):
    # 15 restarts in 8 chunks, stopped after the first step of 2 devices (2 chunks = 4 restarts),
    # resumed from the checkpoint on 1 device: the one-device result, bit for bit
    assert driver["stopped_complete"] is False
    assert driver["stopped_restarts"] == 4
    assert driver["stopped_prefix_equal"] is True
    assert driver["resumed_equal"] is True


@pytest.mark.parametrize("bad", [0, -1, "x", 10**6, 2.5, [object()]])
def test_bad_devices_rejected(bad):
    with pytest.raises(ValueError, match="devices"):
        gj.resolve_devices(bad)


def test_resolve_devices_forms():
    import jax

    assert gj.resolve_devices(None) == [jax.devices()[0]]
    assert gj.resolve_devices("all") == list(jax.devices())
    assert gj.resolve_devices(1) == [jax.devices()[0]]
    assert gj.resolve_devices("1") == [jax.devices()[0]]
    with pytest.raises(ValueError, match="twice"):
        gj.resolve_devices([jax.devices()[0]] * 2)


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
