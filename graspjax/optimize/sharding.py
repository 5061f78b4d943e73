"""Restarts over several devices and hosts (the sweep's "devices" stage).

A sweep's restarts are cut into chunks of ``chunk`` restarts; with D devices, one step runs D
chunks at once, one per device, laid out as one global array with a
:class:`jax.sharding.NamedSharding` over the 1-D mesh ``("restarts",)``. Two ways to run a step:

* ``"replicas"`` (default): the one-device program of a chunk, compiled for every device of
  the mesh (in parallel threads), runs on each shard of the global array. Every chunk then sees
  exactly the program of a one-device sweep, so **the same seed gives bit-identical grasps
  whatever the number of devices** (1, 2, 4, ... and across hosts). Costs one XLA compilation
  per local device.
* ``"spmd"``: one SPMD program, :func:`jax.shard_map` over the restart axis of the mesh
  (in_specs ``P()`` for the problem, ``P("restarts")`` for the starts). XLA partitions and
  optimizes this program differently from the unpartitioned one-device program; the results
  agree bitwise for every device count >= 2 but not with a one-device run (restarts that stop
  at the iteration cap are chaotic, so a last-bit difference grows into another local minimum).

Several hosts: call :func:`initialize_distributed` (``graspjax sweep --distributed``) on every
host before anything else touches JAX; the mesh then spans all hosts' devices, each host runs
the shards of its own devices, and the chunk results are gathered to every host
(:func:`jax.experimental.multihost_utils.process_allgather`); only process 0 writes outputs.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

AXIS = "restarts"
MODES = ("replicas", "spmd")


def usable_cores() -> int:
    """The CPU cores this process may run on (its affinity mask, as ``taskset`` sets it; else
    ``os.cpu_count()``)."""
    if hasattr(os, "sched_getaffinity"):
        return max(len(os.sched_getaffinity(0)), 1)
    return os.cpu_count() or 1


def request_cpu_devices(count, *, override_xla_flags: bool = False, cap_at_cores: bool = False) -> int:
    """Ask for ``count`` CPU devices (``"all"``: one per usable core) before JAX starts its
    backends (it starts none itself). A CPU host has one JAX device unless
    told otherwise, and one device runs a batch on XLA's thread pool; D devices run D chunks at
    once (``graspjax sweep --devices``, the baseline's ``--cpu-devices``). Only the CPU backend
    reads this: an accelerator host's devices are unaffected.

    ``cap_at_cores`` (the command line) asks for at most one device per usable core: CPU
    devices beyond the cores run nothing faster, and every one of them compiles and holds its
    own copy of the program (99 devices on 2 cores grew past 9 GB). A device count the user set
    in ``XLA_FLAGS`` (``--xla_force_host_platform_device_count``) is an explicit request: it
    stands, uncapped, unless ``override_xla_flags`` (``jax_num_cpu_devices`` would silently win
    over it). Once the backends have started (JAX was used already in this process) the count
    can no longer change and stays as it is. Returns the number of CPU devices asked for."""
    if count == "all":
        n = usable_cores()
    else:
        try:
            if isinstance(count, (bool, np.bool_)) or not isinstance(count, (int, np.integer, str)):
                raise ValueError
            n = int(count)
        except ValueError:
            raise ValueError(f"devices: expected 'all' or a positive integer, got {count!r}") from None
        if n < 1:
            raise ValueError(f"devices: must be >= 1, got {count!r}")
    if cap_at_cores:
        n = min(n, usable_cores())
    flag_set = "xla_force_host_platform_device_count" in os.environ.get("XLA_FLAGS", "")
    if override_xla_flags or not flag_set:
        try:
            jax.config.update("jax_num_cpu_devices", n)
        except RuntimeError:  # the backends have started
            pass
    return n


def resolve_devices(devices) -> list:
    """The devices of a sweep: None -> the first default device; "all" -> every device of the
    default backend (all hosts); an int N -> the first N; or a sequence of :class:`jax.Device`."""
    available = jax.devices()
    if devices is None:
        return [available[0]]
    if isinstance(devices, str):
        if devices != "all":
            try:
                devices = int(devices)
            except ValueError:
                raise ValueError(f"devices: expected 'all', a positive integer or a list of devices, got {devices!r}") from None
        else:
            return list(available)
    if isinstance(devices, (int, np.integer)) and not isinstance(devices, (bool, np.bool_)):
        if devices < 1:
            raise ValueError(f"devices: must be >= 1, got {devices}")
        if devices > len(available):
            raise ValueError(f"devices: asked for {devices}, but JAX sees {len(available)} {available[0].platform} "
                             f"device(s) (on a CPU, set XLA_FLAGS=--xla_force_host_platform_device_count=N or "
                             f"jax_num_cpu_devices before JAX starts)")
        return list(available[:devices])
    try:
        devs = list(devices)
    except TypeError:
        raise ValueError(f"devices: expected 'all', a positive integer or a list of devices, got {type(devices).__name__}") from None
    if not devs or not all(isinstance(d, jax.Device) for d in devs):
        raise ValueError("devices: a list of devices must hold jax.Device objects (jax.devices())")
    if len({d.id for d in devs}) != len(devs):
        raise ValueError("devices: a device is listed twice")
    return devs


def initialize_distributed(coordinator: str | None = None, num_processes: int | None = None,
                           process_id: int | None = None) -> None:
    """``jax.distributed.initialize`` from arguments or the environment variables
    ``JAX_COORDINATOR_ADDRESS`` (host:port of process 0), ``JAX_NUM_PROCESSES`` and
    ``JAX_PROCESS_ID`` (or a cluster JAX detects itself: SLURM, Open MPI, ...). Call it before
    any other JAX work, once per process; on CPU hosts the gloo collectives are used."""
    coordinator = coordinator or os.environ.get("JAX_COORDINATOR_ADDRESS")
    if num_processes is None and os.environ.get("JAX_NUM_PROCESSES"):
        num_processes = int(os.environ["JAX_NUM_PROCESSES"])
    if process_id is None and os.environ.get("JAX_PROCESS_ID"):
        process_id = int(os.environ["JAX_PROCESS_ID"])
    if jax.config.jax_cpu_collectives_implementation is None:
        jax.config.update("jax_cpu_collectives_implementation", "gloo")
    jax.distributed.initialize(coordinator_address=coordinator, num_processes=num_processes, process_id=process_id)


class StepRunner:
    """Runs one step (D chunks, one per device) of a sweep and returns the D chunk outputs as
    NumPy pytrees, in chunk order, on every process.

    Args:
      fn: ``fn(problem, x_chunk) -> pytree`` batched over the chunk (pure, jittable).
      compile_one: ``compile_one(problem, x_chunk) -> jax.stages.Compiled`` of ``fn`` for the
        first device (the sweep's cache), used by the "replicas" mode.
      devices: the mesh's devices (:func:`resolve_devices`).
      mode: "replicas" or "spmd".
    """

    def __init__(self, fn: Callable, compile_one: Callable, devices: Sequence, mode: str = "replicas"):
        if mode not in MODES:
            raise ValueError(f"sharding: expected one of {', '.join(MODES)}, got {mode!r}")
        self.fn, self.compile_one, self.devices, self.mode = fn, compile_one, list(devices), mode
        self.mesh = Mesh(np.array(self.devices), (AXIS,))
        self.sharding = NamedSharding(self.mesh, PartitionSpec(AXIS))
        self.local = [i for i, d in enumerate(self.devices) if d.process_index == jax.process_index()]
        self._exes = None
        self._spmd = None
        self._problems = None

    @property
    def n_devices(self) -> int:
        return len(self.devices)

    def compile(self, problem, x_chunk) -> None:
        """Compile (or load) the step's program(s) for chunks shaped like ``x_chunk``."""
        if self.mode == "replicas":
            from concurrent.futures import ThreadPoolExecutor

            self._problems = {i: jax.device_put(problem, self.devices[i]) for i in self.local}
            xs = {i: jax.device_put(x_chunk, self.devices[i]) for i in self.local}
            # the same program compiled for each device (XLA compiles release the GIL: in parallel);
            # the worker threads must trace under the caller's x64 setting, which is thread-local
            x64 = bool(jax.config.jax_enable_x64)

            def compile_on(i):
                with jax.enable_x64(x64):
                    return self.compile_one(self._problems[i], xs[i])

            with ThreadPoolExecutor(max_workers=len(self.local)) as pool:
                futures = {i: pool.submit(compile_on, i) for i in self.local}
                self._exes = {i: f.result() for i, f in futures.items()}
        else:
            smap = jax.shard_map(self.fn, mesh=self.mesh, in_specs=(PartitionSpec(), PartitionSpec(AXIS)),
                                 out_specs=PartitionSpec(AXIS), check_vma=False)
            x_global = self._global(np.concatenate([np.asarray(x_chunk)] * self.n_devices))
            self._spmd = jax.jit(smap).lower(problem, x_global).compile()
            self._problems = problem

    def _global(self, x_step: np.ndarray):
        """The step's starts (D * chunk rows) as one array sharded over the mesh."""
        return jax.make_array_from_callback(x_step.shape, self.sharding, lambda idx: x_step[idx])

    def __call__(self, x_step: np.ndarray) -> list:
        """Run D chunks: ``x_step`` is (D * chunk, n) with chunk d in rows [d*chunk, (d+1)*chunk)."""
        D = self.n_devices
        chunk = x_step.shape[0] // D
        if self.mode == "replicas":
            outs = {i: self._exes[i](self._problems[i], jax.device_put(x_step[i * chunk:(i + 1) * chunk], self.devices[i]))
                    for i in self.local}  # dispatched asynchronously: the devices run at once
            local = [jax.device_get(outs[i]) for i in self.local]
            if jax.process_count() == 1:
                return local
            from jax.experimental import multihost_utils

            stacked = jax.tree.map(lambda *a: np.stack(a), *local)
            gathered = multihost_utils.process_allgather(stacked, tiled=True)  # (D, chunk, ...) in process order
            order = [i for p in range(jax.process_count()) for i, d in enumerate(self.devices) if d.process_index == p]
            by_device = {dev: jax.tree.map(lambda a, k=k: np.asarray(a[k]), gathered) for k, dev in enumerate(order)}
            return [by_device[i] for i in range(D)]
        out = self._spmd(self._problems, self._global(x_step))
        if jax.process_count() > 1:
            from jax.experimental import multihost_utils

            out = multihost_utils.process_allgather(out, tiled=True)
        out = jax.device_get(out)
        return [jax.tree.map(lambda a, d=d: np.asarray(a[d * chunk:(d + 1) * chunk]), out) for d in range(D)]


__all__ = ["AXIS", "MODES", "StepRunner", "initialize_distributed", "resolve_devices"]
