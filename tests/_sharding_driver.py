"""Run in a subprocess by tests/test_sharding.py: JAX must see 4 fake CPU devices, which is
fixed before JAX starts (XLA_FLAGS=--xla_force_host_platform_device_count=4)."""

import json
import sys
import tempfile

import numpy as np

import graspjax as gj
import jax

FIELDS = ("x", "objective", "status", "violation", "q", "wrist", "f", "outer_iterations", "inner_iterations")


def same(a, b):
    return all(np.array_equal(getattr(a, k), getattr(b, k), equal_nan=True) for k in FIELDS) and \
        np.array_equal(a.feasible, b.feasible) and a.best == b.best


def main():
    out = {"n_devices_seen": jax.device_count()}
    # the default problem under the thesis' constraints; no clearance terms and no restoration
    # polish, for quicker compiles (the plain LU/QR of several CPU devices still run: the grasp
    # matrix's pseudo-inverse and the metrics use them)
    cfg = gj.SweepConfig().replace(solver={"outer_iterations": 2, "inner_iterations": 12, "polish_steps": 0},
                                   problem={"non_penetration": False}, hand={"fingertip_radius": 0.0})
    kw = dict(restarts=5, seed=3, chunk=2, history=False)
    ref = gj.sweep(cfg, **kw)  # one device: 3 chunks, the last padded
    out["restarts"] = int(ref.x.shape[0])
    out["devices_ref"] = list(ref.devices)
    # replicas compile the solver once per device (JAX's CPU cache key holds the device
    # assignment): 2 devices, whose second step has an idle slot. The SPMD mesh runs on 2 and on
    # all 4 (one step, one idle slot)
    r = gj.sweep(cfg, devices=2, **kw)
    out["replicas_2_equal"] = same(ref, r)
    out["replicas_2_devices"] = len(r.devices)
    spmd = {D: gj.sweep(cfg, devices=D, sharding="spmd", **kw) for D in (2, 4)}
    out["spmd_2_vs_4_equal"] = same(spmd[2], spmd[4])
    out["spmd_finite"] = bool(np.all(np.isfinite(spmd[2].objective)))
    # interrupted on 2 devices after the first step (chunks 0-1 of 8; stop is polled only
    # between steps), resumed on 1 device: identical to the one-device run
    kw8 = dict(restarts=15, seed=3, chunk=2, history=False)
    ref8 = gj.sweep(cfg, **kw8)
    with tempfile.TemporaryDirectory() as tmp:
        part = gj.sweep(cfg, devices=2, checkpoint=tmp, stop=lambda: True, **kw8)
        out["stopped_complete"] = bool(part.complete)
        out["stopped_restarts"] = int(part.x.shape[0])
        out["stopped_prefix_equal"] = bool(np.array_equal(part.x, ref8.x[: part.x.shape[0]]))
        full = gj.sweep(cfg, devices=1, checkpoint=tmp, **kw8)
        out["resumed_equal"] = same(ref8, full)
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main()
