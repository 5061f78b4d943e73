"""Run in a subprocess by tests/test_sharding.py: JAX must see 2 fake CPU devices, which is
fixed before JAX starts (XLA_FLAGS=--xla_force_host_platform_device_count=2). Two: replicas
compile the solver once per device and SPMD once per device count, so every device and device
count in the driver is a compilation (~1 min each on the 2-core CPU; three devices took five
compilations and 3 min of CI). Two devices cover the even split (8 chunks in 4 steps of 2) and
the uneven one (3 chunks in 2 steps, an idle slot), for replicas and for SPMD.

Prints one JSON object of facts (what ran, what agreed bit for bit, the largest SPMD-vs-one-device
differences); the test file states what they must be."""

import json
import sys
import tempfile

import numpy as np

import graspjax as gj
import jax

FIELDS = ("x", "objective", "status", "violation", "q", "wrist", "f", "outer_iterations", "inner_iterations")
FLOAT_FIELDS = ("x", "objective", "violation", "q", "wrist", "f")


def same(a, b):
    return all(np.array_equal(getattr(a, k), getattr(b, k), equal_nan=True) for k in FIELDS) and \
        np.array_equal(a.feasible, b.feasible) and a.best == b.best


def differences(a, b):
    """{field: largest |a - b| / max(1, |b|) over the entries finite in both} for the float fields,
    whether their NaNs sit at the same places, and whether the integer fields (status, iteration
    counts, feasibility) and the best restart are equal."""
    out = {}
    for k in FLOAT_FIELDS:
        x, y = np.asarray(getattr(a, k), np.float64), np.asarray(getattr(b, k), np.float64)
        both = np.isfinite(x) & np.isfinite(y)
        out[k] = float(np.max(np.abs(x - y)[both] / np.maximum(1.0, np.abs(y[both])))) if both.any() else 0.0
        out[k + "_nan_equal"] = bool(np.array_equal(np.isnan(x), np.isnan(y)))
    for k in ("status", "outer_iterations", "inner_iterations", "feasible"):
        out[k + "_equal"] = bool(np.array_equal(getattr(a, k), getattr(b, k)))
    out["best_equal"] = a.best == b.best
    return out


def main():
    out = {"n_devices_seen": jax.device_count()}
    # the default problem under the thesis' constraints; no clearance terms and no restoration
    # polish, for quicker compiles (the plain LU/QR of several CPU devices still run: the grasp
    # matrix's pseudo-inverse and the metrics use them)
    cfg = gj.SweepConfig().replace(solver={"outer_iterations": 2, "inner_iterations": 12, "polish_steps": 0},
                                   problem={"non_penetration": False}, hand={"fingertip_radius": 0.0})
    kw = {"restarts": 5, "seed": 3, "chunk": 2, "history": False}
    ref = gj.sweep(cfg, **kw)  # one device: 3 chunks, the last padded
    out["restarts"] = int(ref.x.shape[0])
    out["devices_ref"] = list(ref.devices)
    out["ref_x_finite"] = bool(np.all(np.isfinite(ref.x)))
    kw8 = {"restarts": 15, "seed": 3, "chunk": 2, "history": False}  # 8 chunks of 2, the last padded
    ref8 = gj.sweep(cfg, **kw8)
    # replicas compile the solver once per device (JAX's CPU cache key holds the device
    # assignment): the 8 chunks run in 4 steps of 2; the 5 restarts (3 chunks) leave an idle slot
    # in the second step
    r = gj.sweep(cfg, devices=2, **kw8)
    out["replicas_equal"], out["replicas_devices"] = {"2": same(ref8, r)}, {"2": len(r.devices)}
    out["replicas_5_on_2_equal"] = same(ref, gj.sweep(cfg, devices=2, **kw))
    # the SPMD mesh on 2 devices (one compilation for both restart counts: the chunk shape is the
    # same): 8 chunks in 4 steps, 3 chunks in 2 (an idle slot); against the one-device results the
    # largest differences
    spmd8, spmd5 = (gj.sweep(cfg, devices=2, sharding="spmd", **k) for k in (kw8, kw))
    out["spmd_devices"] = {"2": len(spmd8.devices)}
    out["spmd_x_finite"] = bool(np.all(np.isfinite(spmd8.x)) and np.all(np.isfinite(spmd5.x)))
    out["spmd_vs_1"] = {"8_chunks": differences(spmd8, ref8), "3_chunks": differences(spmd5, ref)}
    # interrupted after the first step (stop is polled only between steps: 2 chunks = 4
    # restarts), resumed from the checkpoint on one device: identical to the one-device run
    out["stop_resume"] = {}
    with tempfile.TemporaryDirectory() as tmp:
        part = gj.sweep(cfg, devices=2, checkpoint=tmp, stop=lambda: True, **kw8)
        full = gj.sweep(cfg, devices=1, checkpoint=tmp, **kw8)
    out["stop_resume"]["2->1"] = {
        "stopped_complete": bool(part.complete), "stopped_restarts": int(part.x.shape[0]),
        "stopped_prefix_equal": bool(np.array_equal(part.x, ref8.x[: part.x.shape[0]])),
        "resumed_equal": same(ref8, full), "resumed_complete": bool(full.complete)}
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main()
