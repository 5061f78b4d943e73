"""graspjax's side of :mod:`benchmarks.scipy_baseline` (and of :mod:`benchmarks.objects_scaling`):
the compiled solve-and-check program timed per batch size and dtype, compile time separately.

A row runs through :func:`graspjax.compiled_solver` on one device, or through the sweep's own
:class:`graspjax.optimize.sharding.StepRunner` on several CPU devices (``--cpu-devices``); every
result is re-checked by :func:`graspjax.check_grasps` in float64. The mixed-object batch gives
each lane its own problem (``al_solve(..., batched_data=True)``). Memory per row: XLA's own
account of the row's compiled program (``Compiled.memory_analysis()``), the device's peak and
the process' peak RSS.
"""
from __future__ import annotations

import contextlib
import statistics
import time

import jax

jax.config.update("jax_enable_x64", True)  # float64 unless a row asks for float32

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import graspjax  # noqa: E402,F401  (sets the XLA flags before anything runs)
from benchmarks._common import peak_memory, summarize  # noqa: E402
from graspjax.grasp.forces import GFOStatus  # noqa: E402
from graspjax.optimize.checks import check_grasps  # noqa: E402
from graspjax.optimize.formulations import al_objective, evaluate_grasp  # noqa: E402
from graspjax.optimize.problem import build_problem, variable_bounds_and_scale  # noqa: E402
from graspjax.optimize.sharding import StepRunner  # noqa: E402
from graspjax.optimize.solve import (  # noqa: E402
    compiled_program,
    compiled_solver,
    packed_program,
    settings_from_config,
)
from graspjax.optimize.starts import initial_guesses  # noqa: E402
from graspjax.solvers.augmented_lagrangian import al_solve
from graspjax.solvers.al_types import ALStatus


def run_graspjax(prob64, cfg, x0_all: np.ndarray, batch: int, dtype, repeats: int, min_time: float,
                 float32_tol: float | None = None, sequential: int = 1, stream: int = 0) -> dict:
    """graspjax (AL, every lane at once) on the first ``batch`` starts; compile time separately.

    With ``stream`` = k > 1 the first k x ``batch`` starts stream through ``batch`` lanes
    (``[solver] lanes``): a lane that finishes takes the next start at once.

    With ``batch`` = 1 and ``sequential`` = n > 1 the compiled batch-1 solver runs the first n
    starts one after another (like the SciPy baselines): a throughput figure over n starts, not
    over one lucky or unlucky start.

    float32 runs with x64 disabled (as a float32 user would run it) and the solver tolerance ``float32_tol`` (the
    configs' 1e-7, in 1 cm units, is below float32's resolution: every lane would end
    "infeasible"); the results are re-checked in float64 with check_grasps' 1e-6."""
    f32 = jnp.dtype(dtype) == jnp.float32
    if f32 and float32_tol is not None:
        cfg = cfg.replace(solver={"tol": float32_tol})
    ctx = jax.enable_x64(False) if f32 else contextlib.nullcontext()
    with ctx:
        prob = prob64 if jnp.dtype(dtype) == jnp.float64 else build_problem(cfg, dtype=dtype)
        if batch == 1 and sequential > 1:
            out = _run_graspjax_sequential(prob, cfg, x0_all, sequential, dtype)
            rows_per_program = 1
        else:
            out = _run_graspjax(prob, cfg, x0_all, batch, dtype, repeats, min_time, stream)
            rows_per_program = batch * max(stream, 1) // len(_devices_for(batch))
        memory = program_memory(prob, out[3], jnp.asarray(np.asarray(x0_all[:rows_per_program]), dtype))
    row = {**_graspjax_row(prob64, *out), **memory}
    row["devices"] = 1 if batch == 1 and sequential > 1 else len(_devices_for(batch))
    if batch == 1 and sequential > 1:
        row["sequential_starts"] = sequential
    if stream > 1:
        row["lanes"] = batch
    return row


def _run_graspjax_sequential(prob, cfg, x0_all, n, dtype):
    settings = settings_from_config(cfg, history=False)
    t0 = time.perf_counter()
    compiled = compiled_solver(prob, settings, jnp.asarray(x0_all[:1], dtype))
    compile_s = time.perf_counter() - t0
    outs = []
    t0 = time.perf_counter()
    for k in range(n):
        outs.append(jax.device_get(jax.block_until_ready(compiled(prob, jnp.asarray(x0_all[k:k + 1], dtype)))))
    total = time.perf_counter() - t0
    out = jax.tree.map(lambda *a: np.concatenate(a), *outs)
    return out, 1, dtype, settings, compile_s, [total]


def _run_graspjax(prob, cfg, x0_all, batch, dtype, repeats, min_time, stream=0):
    settings = settings_from_config(cfg, history=False)
    xs = np.asarray(x0_all[:batch * max(stream, 1)], dtype)
    devices = _devices_for(batch)
    if len(devices) > 1:
        return _run_graspjax_devices(prob, settings, xs, batch, dtype, repeats, min_time, stream, devices)
    xs = jnp.asarray(xs)
    if stream > 1:
        settings = settings._replace(lanes=batch)
    t0 = time.perf_counter()
    compiled = compiled_solver(prob, settings, xs)
    compile_s = time.perf_counter() - t0
    samples, out = [], None
    t_start = time.perf_counter()
    while True:
        t0 = time.perf_counter()
        out = jax.block_until_ready(compiled(prob, xs))
        samples.append(time.perf_counter() - t0)
        if len(samples) >= repeats or time.perf_counter() - t_start + samples[-1] > min_time:
            break
    return jax.device_get(out), batch, dtype, settings, compile_s, samples


def _devices_for(batch: int) -> list:
    """The devices a graspjax row runs on: every device of the default backend where they can
    share the batch's lanes evenly, else the first one."""
    devices = jax.devices()
    return devices if len(devices) > 1 and batch % len(devices) == 0 else devices[:1]


def _run_graspjax_devices(prob, settings, xs, batch, dtype, repeats, min_time, stream, devices):
    """The same on D devices (``--cpu-devices``: D CPU devices, one thread each): device d runs
    rows [d N/D, (d+1) N/D) of the starts with batch/D lanes, through the sweep's own
    :class:`graspjax.optimize.sharding.StepRunner` ("replicas": the one-device program on every device), so
    every start gets the arithmetic of a one-device run with batch/D lanes."""
    D = len(devices)
    if stream > 1:
        settings = settings._replace(lanes=batch // D)
    static, numbers = settings.split(xs.dtype)
    runner = StepRunner(packed_program(static),
                        lambda p, x: compiled_program(p, static, x), devices)
    t0 = time.perf_counter()
    runner.compile((prob, numbers), jnp.asarray(xs[: xs.shape[0] // D]))
    compile_s = time.perf_counter() - t0
    samples, outs = [], None
    t_start = time.perf_counter()
    while True:
        t0 = time.perf_counter()
        outs = runner(xs)  # host arrays: every device has finished
        samples.append(time.perf_counter() - t0)
        if len(samples) >= repeats or time.perf_counter() - t_start + samples[-1] > min_time:
            break
    out = jax.tree.map(lambda *a: np.concatenate(a), *outs)
    return out, batch, dtype, settings, compile_s, samples


def _graspjax_row(prob64, out, batch, dtype, settings, compile_s, samples) -> dict:
    res, ev, chk, forces, _ = out
    status = np.asarray(res.status)
    # feasible: the solver within tol and the GFO at the contacts solved (the reported forces)
    solver_ok = ALStatus.ok(status) & GFOStatus.ok(np.asarray(forces.status))
    feasible_native = np.asarray(chk.feasible) & solver_ok
    checks64 = recheck(prob64, ev.q, ev.wrist, ev.R_world_contact, forces.f)
    feasible = checks64 & solver_ok
    F = np.asarray(forces.F, np.float64)
    solve_s = statistics.median(samples)
    it = np.asarray(res.inner_iterations)
    return {"batch": batch, "dtype": str(jnp.dtype(dtype)), **summarize(feasible, F),
            "time_per_restart_s": solve_s / len(F),
            "feasible_in_own_dtype_check": int(feasible_native.sum()),
            "passing_float64_checks_any_status": int(checks64.sum()), "solver_tol": float(settings.tol),
            "compile_s": compile_s, "solve_s": solve_s, "solve_samples_s": samples,
            "restarts_per_s": len(F) / solve_s, "feasible_per_s": float(feasible.sum()) / solve_s,
            "median_iterations": float(np.median(it)), "max_iterations": int(it.max()),
            "iteration_bound": settings.outer_iterations * settings.inner_iterations,
            "status_counts": {n: int(np.sum(status == k)) for k, n in enumerate(ALStatus.names())},
            **peak_memory(), "_F": F, "_feasible": feasible}


def multi_object_program(cfg):
    """The jitted solve-and-check of a mixed-object batch (float64), for one problem structure.

    ``sweep``/``solve_grasps`` share one GraspProblem across the lanes; the solver underneath,
    ``al_solve(..., batched_data=True)``, takes one problem per lane (:func:`multi_object_inputs`
    stacks them: the same structure, only the radius differs) and each lane is checked against its
    own. The program's shapes depend on the batch alone, not on how many objects share it.
    """
    lower, upper, scale = variable_bounds_and_scale(build_problem(cfg, dtype=jnp.float64))  # radius-independent
    settings = settings_from_config(cfg, history=False)

    def run(prob, x0):
        res = al_solve(al_objective, x0, prob, lower=lower, upper=upper, scale=scale, settings=settings, batched_data=True)
        ev = jax.vmap(evaluate_grasp)(prob, res.x)
        chk = jax.vmap(lambda p, q, w, R, f: check_grasps(p, q[None], w[None], R[None], f[None]).feasible[0])(
            prob, ev.q, ev.wrist, ev.R_world_contact, ev.f)
        return res.status, res.inner_iterations, ev.components[:, 0], chk

    return jax.jit(run)


def multi_object_inputs(cfg, radii: list[float], batch: int, seed: int):
    """(stacked problems, starts, lanes per object): ``batch // len(radii)`` lanes per cylinder,
    each with the sweep's own random starts for its radius."""
    per = batch // len(radii)
    cfgs = [cfg.replace(object={"radius": float(r)}) for r in radii]
    probs = [build_problem(c, dtype=jnp.float64) for c in cfgs]
    x0 = np.concatenate([initial_guesses(p, c, per, seed)[0] for p, c in zip(probs, cfgs)])
    stacked = jax.tree.map(lambda *leaves: jnp.concatenate([jnp.broadcast_to(a, (per,) + a.shape) for a in leaves]),
                           *probs)
    return stacked, jnp.asarray(x0), per


def multi_object_row(radii: list[float], per: int, outputs, samples: list[float]) -> dict:
    """The JSON row of a mixed-object batch from its program's outputs and timed solves."""
    status, it, F, chk = (np.asarray(a) for a in outputs)
    solve_s = statistics.median(samples)
    feasible = chk & ALStatus.ok(status)
    return {"radii_m": [float(r) for r in radii], "batch": per * len(radii), "restarts_per_object": per,
            "solve_s": solve_s, "solve_samples_s": list(samples),
            "feasible_per_s": float(feasible.sum()) / solve_s, "median_iterations": float(np.median(it)),
            "max_iterations": float(np.max(it)),  # the batch runs until its slowest lane stops
            "per_object": [summarize(feasible[k * per:(k + 1) * per], F[k * per:(k + 1) * per])
                           for k in range(len(radii))], **peak_memory()}


def run_multi_object(cfg, radii: list[float], batch: int, seed: int) -> dict:
    """One graspjax batch of ``batch`` lanes spread over cylinders of several radii (float64)."""
    stacked, xs, per = multi_object_inputs(cfg, radii, batch, seed)
    t0 = time.perf_counter()
    compiled = multi_object_program(cfg).lower(stacked, xs).compile()
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    out = jax.block_until_ready(compiled(stacked, xs))
    return {**multi_object_row(radii, per, out, [time.perf_counter() - t0]), "compile_s": compile_s}


def recheck(prob64, q, wrist, R, f):
    """check_grasps in float64 of grasps from any dtype (float32 solutions are re-checked strictly)."""
    c = jax.jit(check_grasps)(prob64, *(jnp.asarray(np.asarray(a), jnp.float64) for a in (q, wrist, R, f)))
    return np.asarray(c.feasible)


def program_memory(prob, settings, x_like) -> dict:
    """XLA's memory account of the compiled solve + check program for starts shaped like
    ``x_like`` (the cached program of the row just run: no compilation), in MiB."""
    static, numbers = settings.split(x_like.dtype)
    try:
        m = compiled_program((prob, numbers), static, x_like).memory_analysis()
    except Exception:  # noqa: BLE001 -- a backend without the analysis
        m = None
    if m is None:
        return {}
    mib = 2.0 ** -20
    out = {"program_argument_mib": m.argument_size_in_bytes * mib, "program_output_mib": m.output_size_in_bytes * mib,
           "program_temp_mib": m.temp_size_in_bytes * mib}
    peak = getattr(m, "peak_memory_in_bytes", None)
    if peak:  # XLA's own figure, kept as reported (on XLA:CPU it came out below the temporaries)
        out["program_peak_mib"] = peak * mib
    return out
