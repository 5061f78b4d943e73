"""One sweep over several meshes (``[object] files = "meshes/*.obj"``, ``graspjax sweep --objects
GLOB``; issue 37): the restarts split into contiguous blocks, one per mesh, each block the
single-mesh sweep of that mesh (:func:`graspjax.optimize.sweep.sweep`), all of them through one
compiled program.

Design (docs/sweeps.md "Several meshes in one sweep"): per-object chunks that reuse one compiled
program, not a stacked batch. Meshes sampled at the same ``resolution`` have signed-distance grids
of one shape; the other shapes of a mesh problem are equal too once every mesh's convex-hull
vertices are padded to the largest count with repeats of a real vertex (support points
unchanged) and the static :class:`~graspjax.model.objects.MeshSource` is left out of what the
solver sees (:func:`graspjax.optimize.sweep.solve_view`). So the first mesh compiles the chunk
program and every later mesh finds it in the compiled-program cache
(:func:`graspjax.optimize.solve.compiled_program`): no trace, no compilation. Each chunk holds
the restarts of one mesh and carries that mesh's grid once (no per-lane copy).

Restarts: N restarts over K meshes (sorted by path) give mesh j the n_j = N // K (+1 for the
first N mod K meshes) restarts N_0 + ... + N_{j-1} .. of the whole sweep, and those are exactly
the restarts of a single-mesh sweep of that mesh with n_j restarts and the same seed (its starts
are drawn from ``numpy.random.default_rng(seed)`` as that sweep draws them): reproducible, and a
mesh's results do not depend on the other meshes.
"""

from __future__ import annotations

import math
import pathlib
import time
from collections.abc import Callable
from typing import NamedTuple

from graspjax.io.config import SweepConfig, config_to_dict, mesh_files
from graspjax.io.files import write_json_atomic
from graspjax.model.meshes import file_sha256, load_mesh
from graspjax.optimize.solve import float64, trace_count
from graspjax.optimize.sweep import SweepResult, sweep

__all__ = ["OBJECTS_RECORD", "ObjectsSweepResult", "object_configs", "split_restarts", "sweep_objects"]

OBJECTS_RECORD = "objects.json"  # in the checkpoint directory: what graspjax sweep --resume needs


class ObjectsSweepResult(NamedTuple):
    """A sweep over several meshes.

    Attributes:
      config: the whole configuration (``[object] files``).
      files: the meshes' absolute paths, sorted; sha256: their SHA-256.
      first_restart: per mesh, the index of its first restart in the whole sweep.
      results: per mesh, its :class:`SweepResult` (``config`` is that mesh's single-file
        configuration: ``file`` set, ``files`` empty, ``restarts`` its share).
      hull_count: the hull vertices every mesh was padded to.
      timings: seconds summed over the meshes (setup_s, compile_s, solve_s) and total_s.
      complete: False when the sweep was stopped; ``results`` then holds the meshes begun.
      traces: how many times the chunk program was traced during the call (1 when every mesh
        shared the first mesh's program; 0 when it was already compiled in this process).
    """

    config: SweepConfig
    files: tuple
    sha256: tuple
    first_restart: tuple
    results: tuple
    hull_count: int
    timings: dict
    complete: bool
    traces: int

    @property
    def restarts(self) -> int:
        return sum(len(r.objective) for r in self.results)

    @property
    def feasible(self) -> int:
        return sum(int(r.feasible.sum()) for r in self.results)


def split_restarts(n: int, k: int) -> list[int]:
    """n restarts over k objects in contiguous blocks: n // k each, one more for the first n % k."""
    if not 1 <= k <= n:
        raise ValueError(f"restarts: {n} restart(s) for {k} objects: at least one per object")
    return [n // k + (j < n % k) for j in range(k)]


def object_configs(cfg: SweepConfig) -> list[SweepConfig]:
    """Per mesh of ``[object] files``, its single-mesh configuration: ``file`` that mesh, ``files``
    empty, ``sweep.restarts`` its block (:func:`split_restarts`); every other key as given."""
    files = mesh_files(cfg.object)
    if not cfg.object.files or not files:
        raise ValueError("object.files: expected a configuration with a glob of mesh files ([object] files)")
    counts = split_restarts(cfg.sweep.restarts, len(files))
    return [cfg.replace(object={"file": f, "files": ""}, sweep={"restarts": c}) for f, c in zip(files, counts)]


@float64
def sweep_objects(config: SweepConfig, *, restarts: int | None = None, seed: int | None = None, history: bool = True,
                  chunk: int | None = None, progress: Callable | None = None, checkpoint=None,
                  stop: Callable[[], bool] | None = None, devices=None,
                  sharding: str = "replicas") -> ObjectsSweepResult:
    """Run one sweep over the meshes of ``[object] files`` (see the module).

    Args: as :func:`graspjax.sweep`, and
      chunk: restarts per compiled batch (default min(smallest block, 256), so that every mesh's
        chunks have one shape: one compiled program).
      progress: ``progress(done, total, feasible, best_objective)`` over the whole sweep.
      checkpoint: a directory; mesh j's chunks go to ``checkpoint/object_{j:03d}`` (resumed as a
        single-mesh sweep resumes), and ``checkpoint/objects.json`` records the configuration.
    Returns:
      :class:`ObjectsSweepResult`.
    """
    if not isinstance(config, SweepConfig):
        raise ValueError(f"config: expected a SweepConfig (graspjax.load_config), got {type(config).__name__}")
    cfg = config
    if restarts is not None or seed is not None:
        cfg = cfg.replace(sweep={"restarts": cfg.sweep.restarts if restarts is None else int(restarts),
                                 "seed": cfg.sweep.seed if seed is None else int(seed)})
    t_start = time.perf_counter()
    traces0 = trace_count()
    cfgs = object_configs(cfg)
    files = tuple(c.object.file for c in cfgs)
    counts = [c.sweep.restarts for c in cfgs]
    hull_count = max(len(load_mesh(f, cfg.object.scale).convex_hull.vertices) for f in files)
    chunk = min(min(counts), 256) if chunk is None else max(1, min(int(chunk), min(counts)))
    if checkpoint is not None:
        checkpoint = pathlib.Path(checkpoint)
        checkpoint.mkdir(parents=True, exist_ok=True)
        write_json_atomic(checkpoint / OBJECTS_RECORD, {"config": config_to_dict(cfg), "chunk": chunk,
                                                        "history": bool(history), "files": list(files)})
    total = sum(counts)
    first = [sum(counts[:j]) for j in range(len(counts))]
    results: list[SweepResult] = []
    feasible_before, best_before = 0, math.inf
    for j, c in enumerate(cfgs):
        if j and stop is not None and stop():
            break

        def local_progress(done, _n, feasible, best, j=j):
            if progress is not None:
                progress(first[j] + done, total, feasible_before + feasible, min(best_before, best))

        r = sweep(c, history=history, chunk=chunk, progress=local_progress, stop=stop, devices=devices,
                  sharding=sharding, hull_count=hull_count,
                  checkpoint=None if checkpoint is None else checkpoint / f"object_{j:03d}")
        results.append(r)
        if not r.complete:
            break
        feasible_before += int(r.feasible.sum())
        if r.feasible.any():
            best_before = min(best_before, float(r.objective[r.feasible].min()))
    timings = {k: sum(r.timings[k] for r in results) for k in ("setup_s", "compile_s", "solve_s")}
    timings["total_s"] = time.perf_counter() - t_start
    complete = len(results) == len(cfgs) and all(r.complete for r in results)
    return ObjectsSweepResult(config=cfg, files=files, sha256=tuple(file_sha256(f) for f in files),
                              first_restart=tuple(first), results=tuple(results), hull_count=hull_count,
                              timings=timings, complete=complete, traces=trace_count() - traces0)
