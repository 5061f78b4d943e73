"""Run in a subprocess by tests/test_sharding.py: JAX must see 3 fake CPU devices, which is
fixed before JAX starts (XLA_FLAGS=--xla_force_host_platform_device_count=3). Three, not four:
replicas compile the solver once per device and SPMD once per device count, so every device
count and device in the driver is a compilation (~1 min each on the 2-core CPU); 2 and 3 devices
cover the even split (4 steps of 2) and the uneven one (3 steps of 3, an idle slot).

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
    # assignment): the 8 chunks run in 4 steps of 2 or 3 steps of 3 (the last with an idle slot);
    # the 5 restarts (3 chunks) on 2 devices leave an idle slot in the second step
    out["replicas_equal"], out["replicas_devices"] = {}, {}
    for D in (2, 3):
        r = gj.sweep(cfg, devices=D, **kw8)
        out["replicas_equal"][str(D)] = same(ref8, r)
        out["replicas_devices"][str(D)] = len(r.devices)
    out["replicas_5_on_2_equal"] = same(ref, gj.sweep(cfg, devices=2, **kw))
    # the SPMD mesh on 2 and all 3 devices (the 8 chunks in 4 and 3 (an idle slot) steps):
    # bitwise the same for every device count, and against the one-device result the largest
    # differences
    spmd = {D: gj.sweep(cfg, devices=D, sharding="spmd", **kw8) for D in (2, 3)}
    out["spmd_devices"] = {str(D): len(r.devices) for D, r in spmd.items()}
    out["spmd_equal_to_2"] = {str(D): same(spmd[2], spmd[D]) for D in (3,)}
    out["spmd_x_finite"] = bool(np.all(np.isfinite(spmd[2].x)))
    out["spmd_vs_1"] = {str(D): differences(spmd[D], ref8) for D in (2, 3)}
    # interrupted after the first step (stop is polled only between steps), resumed from the
    # checkpoint on fewer devices: identical to the one-device run. 2 devices stop after 2 chunks
    # (4 restarts), 3 devices after 3 chunks (6 restarts)
    out["stop_resume"] = {}
    for stop_on, resume_on in ((2, 1), (3, 2)):
        with tempfile.TemporaryDirectory() as tmp:
            part = gj.sweep(cfg, devices=stop_on, checkpoint=tmp, stop=lambda: True, **kw8)
            full = gj.sweep(cfg, devices=resume_on, checkpoint=tmp, **kw8)
        out["stop_resume"][f"{stop_on}->{resume_on}"] = {
            "stopped_complete": bool(part.complete), "stopped_restarts": int(part.x.shape[0]),
            "stopped_prefix_equal": bool(np.array_equal(part.x, ref8.x[: part.x.shape[0]])),
            "resumed_equal": same(ref8, full), "resumed_complete": bool(full.complete)}
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main()
