"""The batched random-restart sweep (the ``graspjax sweep`` job): chunks of restarts through the
compiled solver (:mod:`graspjax.optimize.solve`), spread over devices
(:mod:`graspjax.optimize.sharding`), checkpointed for resume (:mod:`graspjax.io.checkpoint`), and
gathered into one :class:`SweepResult`.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import sys
import time
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from graspjax.grasp.forces import GFOStatus
from graspjax.io.checkpoint import Abandoned, ChunkStore, build_id, call_stoppable
from graspjax.io.config import SweepConfig, config_to_dict
from graspjax.io.files import array_digest
from graspjax.model.objects import Mesh
from graspjax.optimize.checks import CHECK_TOL, GraspChecks
from graspjax.optimize.problem import COMPONENTS, MESH_CONTACT_TOL, build_problem
from graspjax.optimize.sharding import MODES, StepRunner, resolve_devices
from graspjax.optimize.solve import (
    KKTResidual,
    compiled_program,
    float64,
    packed_program,
    settings_from_config,
)
from graspjax.optimize.starts import initial_guesses
from graspjax.solvers.al_types import ALStatus
from graspjax.status import Status


class GraspStatus(Status):
    """One status per restart of a sweep; the classes partition the restarts.

    ``GraspStatus.ok`` (CONVERGED or FEASIBLE_AT_BUDGET) is the sweep's ``feasible``. "Feasible"
    means: the solver's violation within its ``tol``, every independent check
    (:func:`graspjax.check_grasps`) within ``CHECK_TOL`` with the reported forces, and the GFO at
    the contacts solved. "Converged" means feasible *and* the KKT test passed: the relative
    projected-gradient stationarity and the complementarity of the solver's point at most
    ``[solver] kkt_tol`` (:class:`graspjax.optimize.solve.KKTResidual`).
    """

    CONVERGED = 0, "feasible and the KKT test passed"
    FEASIBLE_AT_BUDGET = 1, "feasible, but the KKT test failed: the iteration bound stopped it first"
    INFEASIBLE = 2, "the solver's violation > tol, an independent check failed, or the GFO at its contacts"
    COLLISION = 3, "feasible analytically, but the MJX contact check found a collision"
    NAN = 4, "the objective or a constraint became non-finite"

    OK = enum.nonmember((0, 1))


def grasp_status(al_status, checks_feasible, gfo_status, kkt_stationarity, kkt_complementarity, kkt_tol: float):
    """The :class:`GraspStatus` of each restart (NumPy) from the solver, the checks, the GFO and the KKT test."""
    al_status = np.asarray(al_status)
    feasible = ALStatus.ok(al_status) & np.asarray(checks_feasible) & GFOStatus.ok(np.asarray(gfo_status))
    kkt_ok = (np.asarray(kkt_stationarity) <= kkt_tol) & (np.asarray(kkt_complementarity) <= kkt_tol)
    out = np.where(feasible, np.where(kkt_ok, GraspStatus.CONVERGED, GraspStatus.FEASIBLE_AT_BUDGET),
                   GraspStatus.INFEASIBLE)
    return np.where(al_status == ALStatus.NAN, GraspStatus.NAN, out).astype(np.int32)


def exact_mesh_contacts(obj: Mesh, p_world_contact, checks: GraspChecks) -> GraspChecks:
    """The surface check of grasps on a mesh with the contacts' exact distance to the triangles
    (:func:`graspjax.model.meshes.contact_distances`, trimesh; NumPy, host side): ``surface`` becomes
    max(surface, max_i d_i - MESH_CONTACT_TOL), and a grasp with a contact farther than
    MESH_CONTACT_TOL from the mesh is not feasible. The solver works on the sampled signed distance;
    where a fingertip sphere sits in a concave corner (touching two faces) the spline's normal
    averages theirs and the contact point E + r n̂ lies in the air between them (docs/meshes.md).
    Only the grasps that passed the other checks are measured."""
    from graspjax.model.meshes import contact_distances

    feasible = np.asarray(checks.feasible, bool)
    surface = np.array(checks.surface, np.float64)
    if feasible.any():
        d = contact_distances(obj, np.asarray(p_world_contact)[feasible]).max(axis=-1)
        surface[feasible] = np.maximum(surface[feasible], d - MESH_CONTACT_TOL)
    return checks._replace(surface=surface, feasible=feasible & (surface <= CHECK_TOL))


def solve_view(prob, hull_count: int | None = None):
    """The problem as the compiled solver sees it: for a mesh, without its :class:`MeshSource`
    (static metadata that only the host-side writers read; it would make every file its own
    program) and, with ``hull_count``, its hull vertices padded to that many rows with repeats of
    the first (the support points, argmax over the hull, are unchanged). Other objects as they are."""
    obj = prob.obj
    if not isinstance(obj, Mesh):
        return prob
    hull = obj.hull_vertices
    if hull_count is not None:
        if hull_count < hull.shape[0]:
            raise ValueError(f"hull_count: {hull_count} is below the mesh's {hull.shape[0]} hull vertices")
        hull = jnp.concatenate([hull, jnp.broadcast_to(hull[:1], (hull_count - hull.shape[0], 3))])
    return dataclasses.replace(prob, obj=dataclasses.replace(obj, hull_vertices=hull, source=None))


def rank_grasps(feasible, objective, unresisted, held=None) -> np.ndarray:
    """The feasible restarts, best first: those whose contacts resist all six physics-test pushes
    (``unresisted == 0``) by objective, then the others by objective (NumPy indices; stable).
    With ``held`` (B,) bool (the physics test's verdicts, ``graspjax sweep --validate``), the
    grasps that held in the simulation come first, ranked in the same way among themselves.

    A grasp that no forces in the cones can hold against some push fails the physics test whatever
    its objective (docs/checks-and-physics.md), so it never ranks above one that can.
    """
    feasible = np.asarray(feasible, bool)
    idx = np.flatnonzero(feasible)
    keys = [np.asarray(objective)[idx], np.asarray(unresisted)[idx] > 0]
    if held is not None:
        keys.append(~np.asarray(held, bool)[idx])
    return idx[np.lexsort(keys)]


class SweepResult(NamedTuple):
    """Every restart of a sweep (NumPy arrays, leading axis = restart) and its summary.

    Attributes:
      config: the :class:`graspjax.io.config.SweepConfig`.
      x, x0: (B, n_x) final and initial decision vectors.
      q, wrist, q0, wrist0: final and initial postures.
      p_world_contact (B, nc, 3), R_world_contact (B, nc, 3, 3), f (B, nc, 3) contact-frame
        forces: the exact-cone GFO optimum at the contacts (:func:`graspjax.optimize.solve.optimal_forces`;
        the solver's own for the synergistic hand), f_world (B, nc, 3) the same in the world frame.
      objective (B,), components (B, 4) (F, M_ref/M, C, F_push: see COMPONENTS) with F and F_push
        from those forces; violation (B,) solver constraint violation (scaled units), status (B,)
        the solver's own :class:`ALStatus`, outer/inner iteration counts.
      f_al (B, nc, 3), objective_al (B,), components_al (B, 4): the solver's forces and objective.
      gfo_status (B,) :class:`graspjax.GFOStatus` of the re-solve; forces_resolved: bool.
      kkt_stationarity, kkt_complementarity (B,): the KKT test of the solver's point; kkt_tol.
      grasp_status (B,) :class:`GraspStatus`, one class per restart (they partition the restarts).
      checks: :class:`GraspChecks` (with the reported forces); feasible (B,) = ``GraspStatus.ok``.
      best: index of the best feasible restart (-1 if none): the lowest objective among those whose
        contacts resist all six physics-test pushes, else among all feasible (:func:`rank_grasps`).
      unresisted (B,) int: how many of the physics test's six pushes no forces in the cones at the
        contacts resist; F_worst_push (B,) [N] the largest optimal F over them (inf if one is
        unresisted) (:func:`graspjax.optimize.solve.push_resistance`).
      history: dict of (B, T) arrays (objective, violation, F, inv_M, C, F_push) or None.
      timings: dict of seconds: setup_s (the problem's arrays and the random starts, host side),
        compile_s (the solver program), solve_s (the chunks), total_s.
      contact_check: None, or after :func:`apply_contact_check` a dict with the MJX
        :class:`graspjax.verify.mjx_check.ContactReport` (NumPy), ``collision`` (B,) bool (lanes that
        fail it: status "collision"), ``feasible_analytic`` (B,) (``feasible`` before the check),
        ``analytic_pairs`` and ``timings``.
      complete: False when the sweep was stopped (``sweep(stop=...)``): the arrays then hold
        the first restarts only, ``config.sweep.restarts`` the number asked for.
      devices: the devices the chunks ran on (names); sharding: "replicas" or "spmd".
      physics: None, or after :func:`graspjax.verify.physics_check.apply_physics_check` a dict with
        the physics test's ``outcome`` (B,) per restart, ``displacement``/``rotation`` (B, 6), the
        :class:`PhysicsReport` of the simulated restarts, engine, protocol and timings; ``best``
        is then chosen among the grasps that held.
    """

    config: SweepConfig
    x: np.ndarray
    x0: np.ndarray
    q: np.ndarray
    wrist: np.ndarray
    q0: np.ndarray
    wrist0: np.ndarray
    p_world_contact: np.ndarray
    R_world_contact: np.ndarray
    f: np.ndarray
    f_world: np.ndarray
    objective: np.ndarray
    components: np.ndarray
    violation: np.ndarray
    status: np.ndarray
    outer_iterations: np.ndarray
    inner_iterations: np.ndarray
    checks: GraspChecks
    feasible: np.ndarray
    best: int
    history: dict | None
    history_length: np.ndarray | None
    timings: dict
    f_al: np.ndarray = None
    objective_al: np.ndarray = None
    components_al: np.ndarray = None
    gfo_status: np.ndarray = None
    forces_resolved: bool = True
    kkt_stationarity: np.ndarray = None
    kkt_complementarity: np.ndarray = None
    kkt_tol: float = 0.0
    grasp_status: np.ndarray = None
    unresisted: np.ndarray = None
    F_worst_push: np.ndarray = None
    contact_check: dict | None = None
    complete: bool = True
    devices: tuple = ()
    sharding: str = "replicas"
    physics: dict | None = None

    @property
    def reproduction_only(self) -> bool:
        """True when non-penetration was off: thesis constraints only (docs/model.md §5)."""
        return not self.config.problem.non_penetration


def _print_progress(done: int, total: int, feasible: int, best: float) -> None:
    print(f"graspjax sweep: {done}/{total} restarts, {feasible} feasible, best z {best:.6g}", file=sys.stderr, flush=True)


def _empty_chunk(prob, x0, q0, n_history: int | None) -> dict[str, np.ndarray]:
    """The chunk-file arrays of zero restarts (a sweep stopped before its first chunk finished)."""
    nc, f64, i32 = int(np.asarray(prob.hand.n_fingers)), np.float64, np.int32
    k = len(COMPONENTS)
    shapes = {"x": (x0.shape[1],), "objective": (), "components": (k,), "violation": (), "status": ((), i32),
              "outer_iterations": ((), i32), "inner_iterations": ((), i32), "ev_q": (q0.shape[1],), "ev_wrist": (6,),
              "ev_p_world_contact": (nc, 3), "ev_R_world_contact": (nc, 3, 3), "ev_f": (nc, 3), "gfo_f": (nc, 3),
              "gfo_F": (), "gfo_F_push": (), "gfo_status": ((), i32), "gfo_unresisted": ((), i32),
              "gfo_F_worst_push": ()}
    shapes.update({f"check_{name}": ((), bool) if name == "feasible" else () for name in GraspChecks._fields})
    shapes.update({f"kkt_{name}": () for name in KKTResidual._fields})
    if n_history is not None:
        shapes.update({"history_objective": (n_history,), "history_violation": (n_history,),
                       "history_components": (n_history, k), "history_length": ((), i32)})
    out = {}
    for key, spec in shapes.items():
        shape, dtype = spec if len(spec) == 2 and isinstance(spec[1], type) else (spec, f64)
        out[key] = np.zeros((0, *shape), dtype)
    return out


def _chunk_arrays(out) -> dict[str, np.ndarray]:
    """One chunk's solver, grasp and check outputs as flat NumPy arrays (the chunk-file format)."""
    res, ev, chk, forces, kkt = out
    arrays = {k: np.asarray(getattr(res, k)) for k in (
        "x", "objective", "components", "violation", "status", "outer_iterations", "inner_iterations")}
    arrays.update({f"ev_{k}": np.asarray(getattr(ev, k)) for k in ("q", "wrist", "p_world_contact", "R_world_contact", "f")})
    arrays.update({f"check_{k}": np.asarray(v) for k, v in chk._asdict().items()})
    arrays.update({f"gfo_{k}": np.asarray(getattr(forces, k)) for k in ("f", "F", "F_push", "status", "unresisted",
                                                                         "F_worst_push")})
    arrays.update({f"kkt_{k}": np.asarray(v) for k, v in kkt._asdict().items()})
    if res.history is not None:
        arrays.update({f"history_{k}": np.asarray(v) for k, v in res.history._asdict().items()})
    return arrays


@float64
def sweep(config: SweepConfig | None = None, *, restarts: int | None = None, seed: int | None = None,
          history: bool = True, chunk: int | None = None, progress: Callable | bool | None = None,
          synergies=None, checkpoint=None, stop: Callable[[], bool] | None = None, devices=None,
          sharding: str = "replicas", hull_count: int | None = None) -> SweepResult:
    """Run a batched random-restart grasp optimization (the ``graspjax sweep`` job).

    Args:
      config: a :class:`SweepConfig` (default: the built-in default sweep).
      restarts, seed: override ``config.sweep``.
      history: keep the per-iteration history (objective, components, violation).
      chunk: restarts per compiled batch and device (default min(restarts, 256)); the last
        chunk is padded so that every chunk reuses one compilation.
      progress: optional callback ``progress(done, total, feasible, best_objective)`` after
        each chunk; ``True`` prints one line per chunk to stderr, ``False``/``None`` nothing.
      synergies: optional (W, q_mean) for the "synergy" formulation.
      checkpoint: optional directory (:class:`graspjax.io.checkpoint.ChunkStore`): every finished
        chunk is written there atomically, and chunks already recorded there by the same sweep
        (same configuration, restarts, chunk size, history switch and starts) are loaded, after
        their checksums are verified, instead of recomputed -- an interrupted sweep resumes.
      stop: optional callable polled after each step (e.g.
        :class:`graspjax.io.checkpoint.StopOnSignals`); when it returns True the sweep returns the
        restarts finished so far with ``complete=False`` (zero restarts when none had finished).
        A callable with a true attribute ``immediate`` (``StopOnSignals``) is also polled every
        50 ms while a step compiles or runs (:func:`graspjax.io.checkpoint.call_stoppable`): the
        step in flight is then abandoned, not finished, and its chunks are recomputed on resume.
      devices: None (one device), "all", a device count N or a list of :class:`jax.Device`: the
        chunks are spread over a 1-D mesh of these devices, D chunks per step
        (:mod:`graspjax.optimize.sharding`; several hosts after :func:`graspjax.optimize.sharding.initialize_distributed`).
        Never more devices than there are chunks to run (each device compiles its own program
        in "replicas" mode): with one chunk the sweep is a one-device sweep.
      sharding: "replicas" (default: the one-device program on every device -- bit-identical
        results whatever the device count) or "spmd" (one ``shard_map`` program; identical for
        every device count >= 2, not bitwise equal to a one-device run).
      hull_count: for a mesh, run the solver on its convex-hull vertices padded to this many rows
        with repeats of a real vertex (support points unchanged): sweeps of meshes with equal
        grids, chunks and hull_count share one compiled program (:func:`solve_view`; the sweep
        over several meshes, :mod:`graspjax.optimize.objects_sweep`, passes the largest count).
    Returns:
      :class:`SweepResult` (NumPy arrays). The sweep always runs in float64 (``jax.enable_x64``
        inside the call), whatever the caller's setting. The starts depend only on (config,
        restarts, seed) and are drawn all at once; with the same device and versions the result is
        bit-identical run to run, and with or without an interruption and resume.
    """
    cfg = SweepConfig() if config is None else config
    if not isinstance(cfg, SweepConfig):
        raise ValueError(f"config: expected a SweepConfig (graspjax.load_config), got {type(cfg).__name__}")
    if cfg.object.files:
        raise ValueError("object.files: a sweep over several meshes gives one result per mesh: run it with "
                         "graspjax.optimize.objects_sweep.sweep_objects (or graspjax sweep)")
    if progress is True:
        progress = _print_progress
    elif progress is False:
        progress = None
    elif progress is not None and not callable(progress):
        raise ValueError(f"progress: expected a callable, True, False or None, got {type(progress).__name__}")
    if stop is not None and not callable(stop):
        raise ValueError(f"stop: expected a callable or None, got {type(stop).__name__}")
    if not isinstance(history, (bool, np.bool_)):
        raise ValueError(f"history: expected True or False, got {type(history).__name__}")
    for name, v in (("restarts", restarts), ("seed", seed), ("chunk", chunk)):
        if v is not None and (isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer))):
            raise ValueError(f"{name}: expected an integer, got {type(v).__name__}")
    if chunk is not None and chunk < 1:
        raise ValueError(f"chunk: must be >= 1, got {chunk}")

    if sharding not in MODES:
        raise ValueError(f"sharding: expected one of {', '.join(MODES)}, got {sharding!r}")
    devs = resolve_devices(devices)
    if restarts is not None or seed is not None:
        cfg = cfg.replace(sweep={"restarts": cfg.sweep.restarts if restarts is None else int(restarts),
                                 "seed": cfg.sweep.seed if seed is None else int(seed)})
    t_start = time.perf_counter()
    prob = build_problem(cfg, synergies=synergies)
    n = cfg.sweep.restarts
    x0, q0, wrist0 = initial_guesses(prob, cfg, n, cfg.sweep.seed)
    t_setup = time.perf_counter() - t_start  # the problem's arrays and the random starts (host side)
    settings = settings_from_config(cfg, history)
    chunk = min(n, 256) if chunk is None else min(int(chunk), n)
    n_chunks = math.ceil(n / chunk)
    pad = n_chunks * chunk - n
    x0_padded = np.concatenate([x0, np.repeat(x0[-1:], pad, axis=0)]) if pad else x0
    one_process = jax.process_count() == 1  # several hosts: every process keeps its devices in the mesh
    if sharding == "spmd" and one_process:  # the mesh's size is part of an SPMD program: fixed by the chunks
        devs = devs[:n_chunks]
    store, loaded = None, {}
    if checkpoint is not None:
        fingerprint = {"config": config_to_dict(cfg), "restarts": n, "chunk": chunk, "history": bool(history),
                       "problem_sha256": array_digest(*jax.tree.leaves(prob)),
                       "x0_sha256": array_digest(x0, q0, wrist0), "build": build_id()}
        if hull_count is not None:  # a padded hull is another program
            fingerprint["hull_count"] = int(hull_count)
        if sharding == "spmd" and len(devs) > 1:  # its chunks differ from one-device chunks
            fingerprint["spmd"] = True
        store = ChunkStore(checkpoint, fingerprint, n_chunks)
        loaded = store.load()
        if jax.process_index() == 0:
            store.begin()
    results = dict(loaded)
    solve_prob = solve_view(prob, hull_count)  # what the compiled program sees
    runner, t_compile = None, 0.0
    feasible_so_far, best_so_far = 0, math.inf

    def tally(k, arrays):
        nonlocal feasible_so_far, best_so_far
        valid = slice(0, chunk - (pad if k == n_chunks - 1 else 0))
        ok = arrays["check_feasible"][valid] & ALStatus.ok(arrays["status"][valid]) \
            & GFOStatus.ok(arrays["gfo_status"][valid])
        feasible_so_far += int(ok.sum())
        if ok.any():
            best_so_far = min(best_so_far, float(np.min(arrays["objective"][valid][ok])))

    for k in sorted(loaded):
        tally(k, loaded[k])
    pending = [k for k in range(n_chunks) if k not in loaded]
    if sharding == "replicas" and one_process:  # one compiled program per device: none for an idle one
        devs = devs[:max(len(pending), 1)]
    mode = sharding if len(devs) > 1 else "replicas"  # one device: the one-device program
    D = len(devs)
    urgent = stop if getattr(stop, "immediate", False) else None  # polled while a step is in flight

    def run_step(runner, x_step):
        t_c = 0.0
        if runner is None:
            t0 = time.perf_counter()
            static, numbers = settings.split(prob.mu.dtype)
            runner = StepRunner(packed_program(static), lambda p, x: compiled_program(p, static, x), devs, mode)
            runner.compile((solve_prob, numbers), jnp.asarray(x_step[:chunk]))
            t_c = time.perf_counter() - t0
        return runner, t_c, runner(x_step)

    for s in range(0, len(pending), D):
        ks = pending[s:s + D]
        slots = ks + [ks[-1]] * (D - len(ks))  # a short last step repeats its last chunk (discarded)
        x_step = np.concatenate([x0_padded[k * chunk:(k + 1) * chunk] for k in slots]).astype(prob.mu.dtype)
        try:
            runner, t_c, step_out = call_stoppable(lambda r=runner, xs=x_step: run_step(r, xs), urgent)
        except Abandoned:  # a signal: the chunks in flight are dropped, recomputed on resume
            break
        t_compile += t_c
        for k, out in zip(ks, step_out):
            arrays = _chunk_arrays(out)
            if store is not None and jax.process_index() == 0:  # several hosts: process 0 writes
                store.save(k, arrays)
            results[k] = arrays
            tally(k, arrays)
        if progress is not None:
            progress(min(len(results) * chunk, n), n, feasible_so_far, best_so_far)
        if stop is not None and s + D < len(pending) and stop():
            break
    outputs = []
    for k in range(n_chunks):  # the finished chunks from the first on
        if k not in results:
            break
        outputs.append(results[k])
    if not outputs:  # stopped before the first chunk finished
        outputs = [_empty_chunk(prob, x0, q0, cfg.solver.outer_iterations * cfg.solver.inner_iterations if history else None)]
    t_total = time.perf_counter() - t_start
    n_done = min(len(outputs) * chunk, n) if outputs[0]["x"].shape[0] else 0

    def cat(key):
        return np.concatenate([o[key] for o in outputs])[:n_done]

    res_status = cat("status")
    checks = GraspChecks(*(cat(f"check_{k}") for k in GraspChecks._fields))
    if isinstance(prob.obj, Mesh):
        checks = exact_mesh_contacts(prob.obj, cat("ev_p_world_contact"), checks)
    kkt_s, kkt_c, gfo_status = cat("kkt_stationarity"), cat("kkt_complementarity"), cat("gfo_status")
    status = grasp_status(res_status, checks.feasible, gfo_status, kkt_s, kkt_c, cfg.solver.kkt_tol)
    feasible = GraspStatus.ok(status)
    objective_al, components_al = cat("objective"), cat("components")
    resolved = prob.formulation != "synergy"
    components = components_al.copy()
    if resolved:  # F and the worst push's F from the reported (GFO) forces; M and C depend on geometry only
        components[:, 0] = cat("gfo_F")
        components[:, 3] = np.where(prob.n_disturbances > 0, cat("gfo_F_push"), components_al[:, 3])
    objective = components @ np.asarray(prob.weights, np.float64)
    unresisted = cat("gfo_unresisted")
    order = rank_grasps(feasible, objective, unresisted)
    best = int(order[0]) if order.size else -1
    R_c = cat("ev_R_world_contact")
    f = cat("gfo_f")
    hist, hist_len = None, None
    if history:
        comps = cat("history_components")
        hist = {"objective": cat("history_objective"), "violation": cat("history_violation")}
        hist.update({name: comps[..., i] for i, name in enumerate(COMPONENTS)})
        hist_len = cat("history_length")
    return SweepResult(
        config=cfg, x=cat("x"), x0=x0[:n_done], q=cat("ev_q"), wrist=cat("ev_wrist"), q0=q0[:n_done],
        wrist0=wrist0[:n_done], p_world_contact=cat("ev_p_world_contact"), R_world_contact=R_c, f=f,
        f_world=np.einsum("bcij,bcj->bci", R_c, f), objective=objective, components=components,
        violation=cat("violation"), status=res_status, outer_iterations=cat("outer_iterations"),
        inner_iterations=cat("inner_iterations"), checks=checks, feasible=feasible, best=best, history=hist,
        history_length=hist_len, f_al=cat("ev_f"), objective_al=objective_al, components_al=components_al,
        gfo_status=gfo_status, forces_resolved=resolved, kkt_stationarity=kkt_s, kkt_complementarity=kkt_c,
        kkt_tol=float(cfg.solver.kkt_tol), grasp_status=status, unresisted=unresisted,
        F_worst_push=cat("gfo_F_worst_push"),
        timings={"setup_s": t_setup, "compile_s": t_compile, "solve_s": t_total - t_setup - t_compile, "total_s": t_total},
        complete=n_done == n, devices=tuple(str(d) for d in devs), sharding=mode,
    )
