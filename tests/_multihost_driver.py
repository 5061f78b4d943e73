"""Run by tests/test_sharding.py::test_two_hosts_on_localhost (opt-in): one process of a
2-process JAX cluster on localhost (argv: process id, port, output .npz), 2 CPU devices each;
process id -1 is the one-process reference with 4 CPU devices."""

import os
import sys

import numpy as np

pid, port, out = int(sys.argv[1]), sys.argv[2], sys.argv[3]
import jax  # noqa: E402

jax.config.update("jax_num_cpu_devices", 2 if pid >= 0 else 4)
import graspjax as gj  # noqa: E402

if pid >= 0:
    os.environ.update(JAX_COORDINATOR_ADDRESS=f"127.0.0.1:{port}", JAX_NUM_PROCESSES="2", JAX_PROCESS_ID=str(pid))
    gj.optimize.sharding.initialize_distributed()
    assert jax.device_count() == 4 and len(jax.local_devices()) == 2
cfg = gj.SweepConfig().replace(solver={"outer_iterations": 2, "inner_iterations": 12, "polish_steps": 0},
                               problem={"non_penetration": False}, hand={"fingertip_radius": 0.0})
r = gj.sweep(cfg, restarts=7, seed=3, chunk=2, history=False, devices="all" if pid >= 0 else None)
np.savez(out, x=r.x, objective=r.objective, status=r.status, n_devices=len(r.devices))
