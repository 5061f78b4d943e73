"""Feasible grasps per second: batched graspjax vs SciPy SLSQP / trust-constr, one restart at a time.

The thesis solved 4a and 4b with MATLAB fmincon (active set); the open equivalent is SciPy's
``minimize(method="SLSQP")`` (and the interior-point ``trust-constr``). Both baselines here solve
**the same formulation** as graspjax -- the objective and the constraint vectors h = 0, g <= 0 of
:func:`graspjax.grasp_optimization.evaluate_grasp`, with the smooth null-space projector
(I - G†G) λ for the forces (eq. 4.1), in the same scaled variables u = x / scale
(:func:`variable_bounds_and_scale`; the joint limits of 4b as simple bounds) -- with exact
gradients and Jacobians (and, for trust-constr, exact Hessians of the objective and of the
constraint Lagrangian) from JAX, jitted once on the CPU and reused for every restart. The
restarts are the same random starts graspjax uses (:func:`initial_guesses`, one array drawn for
the largest batch; SciPy gets its first rows), except that the baselines start λ from the convex
GFO's optimal forces at the initial contacts (a feasible start for equilibrium and cones;
graspjax starts from λ = 0). Every result, SciPy's and graspjax's, is re-checked by the same
independent :func:`check_grasps` in float64.

Figures per method: feasible fraction, best and median F (of feasible restarts), time per
restart (median, compile excluded and reported separately), feasible grasps per second
(feasible restarts / solve time). graspjax is timed per batch size and dtype with compile time
separately; feasible grasps/s of graspjax over those of SLSQP in the same run is the headline
ratio. The baselines are timed twice, before and after graspjax's runs (same starts, the same
iterates: checked), and the ratios use the faster of the two timings: this machine's speed drifts
by up to 2x within minutes, and a baseline timed only in a slow spell would flatter graspjax.
Memory: per graspjax row, XLA's own account of the row's compiled program
(``Compiled.memory_analysis()``: arguments, outputs, temporaries and their peak, per device; on
several devices each runs its share with the same program); beside it the device's
``memory_stats()`` peak where the backend has them (GPU) and the process' peak RSS (both
monotone over the run: read them as "up to this row").

Cores. Issue 6 compares graspjax on the whole machine with SLSQP on one CPU core. The SciPy
baselines therefore run in a child process confined to one core from its start
(:func:`scipy_section_one_core`; ``--scipy-cores all`` runs them in this process instead): on
the 2-core machine, unconfined, XLA spread each of their small jitted evaluations over both
cores and SLSQP took ~1.8x longer than on one core of its own. On a CPU host graspjax runs on
``--cpu-devices`` CPU devices (default: one per core; the sweep's ``--devices N``), each with
its share of the lanes: one CPU device kept ~1.2 of the 2 cores busy.

    python -m benchmarks.scipy_baseline                               # 4a, 4b, thesis constraints
    python -m benchmarks.scipy_baseline --batches 1,16,256,4096,65536 --float32   # on a GPU
    python -m benchmarks.scipy_baseline --problems 4b --scipy-restarts 4 --batches 1,16 --quick
    python -m benchmarks.scipy_baseline --mode physical               # with non-penetration
    python -m benchmarks.scipy_baseline --cpu-devices 1 --scipy-cores all   # as measured before 2026-12-18

Writes ``benchmarks/results/scipy_baseline_<backend>_<mode>.json`` and a PNG of feasible grasps
per second against batch size beside it.
"""
from __future__ import annotations

import argparse
import functools
import math
import os
import pathlib
import resource
import statistics
import sys
import time
import warnings

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import graspjax  # noqa: E402,F401  (sets the XLA flags before anything runs)
from benchmarks._common import RESULTS, machine_info  # noqa: E402
from graspjax.augmented_lagrangian import ALStatus  # noqa: E402
from graspjax.config import load_config  # noqa: E402
from graspjax.contacts import grasp_matrix  # noqa: E402
from graspjax.force_optimization import GFOStatus, solve_gfo  # noqa: E402
from graspjax.grasp_optimization import (  # noqa: E402
    _compiled_solver,
    build_problem,
    check_grasps,
    evaluate_grasp,
    initial_guesses,
    settings_from_config,
    variable_bounds_and_scale,
)
from graspjax.outputs import write_json_atomic  # noqa: E402
from graspjax.sharding import request_cpu_devices  # noqa: E402

CONFIGS = pathlib.Path(__file__).parents[1] / "configs"
PROBLEMS = {"4a": "ch4a_surface_cylinder_4cm.toml", "4b": "ch4b_joint_cylinder_4cm.toml"}
# name: (scipy method, λ start); "SLSQP-lambda0" starts from exactly graspjax's x0 (λ = 0)
METHODS = {"SLSQP": ("SLSQP", "gfo"), "SLSQP-lambda0": ("SLSQP", "zero"), "trust-constr": ("trust-constr", "gfo")}
EQ_AS_INEQ_TOL = 1e-6  # see ScipyProblem.ineq
FLOOR = 2.0 / (0.8 * math.sqrt(5.0))  # SPEC §5: F >= 1.118 N for five lateral contacts


def problem_config(name: str, mode: str):
    """The configuration of problem "4a"/"4b" in mode "thesis" (point tips, no non-penetration:
    the reproduction mode) or "physical" (the config as shipped: 10 mm tips, non-penetration)."""
    cfg = load_config(CONFIGS / PROBLEMS[name])
    if mode == "thesis":
        cfg = cfg.replace(problem={"non_penetration": False}, hand={"fingertip_radius": 0.0})
    elif mode != "physical":
        raise ValueError(f"mode: expected 'thesis' or 'physical', got {mode!r}")
    return cfg


def set_cpu_devices(n: int | None) -> int:
    """Ask for ``n`` CPU devices (default: one per core this process may use) before JAX starts
    its backends; returns the count JAX will see on a CPU-only host. One CPU device runs a batch on
    XLA's thread pool, which leaves a 2-core machine's second core mostly idle for the lane
    programs here (4a, 16 lanes: 1.2 cores busy, and as fast on one core); D devices run D
    batches at once, one thread each. An accelerator host ignores it (graspjax runs on the GPU).
    As in ``graspjax sweep --devices`` (the same :func:`graspjax.sharding.request_cpu_devices`), a
    device count the user set in ``XLA_FLAGS`` (``--xla_force_host_platform_device_count``) stands
    unless ``n`` is given."""
    if n is not None and n < 1:
        raise ValueError(f"cpu_devices: must be >= 1, got {n}")
    request_cpu_devices("all" if n is None else n, override_xla_flags=n is not None)
    return len(jax.devices("cpu"))


def _cpu():
    return jax.devices("cpu")[0]


def program_memory(prob, settings, x_like) -> dict:
    """XLA's memory account of the compiled solve + check program for starts shaped like
    ``x_like`` (the cached program of the row just run: no compilation), in MiB."""
    from graspjax.grasp_optimization import _compiled_program, _split_settings

    static, numbers = _split_settings(settings, x_like.dtype)
    try:
        m = _compiled_program((prob, numbers), static, x_like).memory_analysis()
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


def peak_memory() -> dict:
    """Peak device memory (GPU/TPU memory_stats) and the process' peak RSS, in MiB."""
    out = {"peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0}
    try:
        stats = jax.devices()[0].memory_stats()
    except Exception:  # noqa: BLE001 -- CPU backends may not implement it
        stats = None
    if stats:
        out["device_peak_mib"] = stats.get("peak_bytes_in_use", 0) / 2**20
        out["device_in_use_mib"] = stats.get("bytes_in_use", 0) / 2**20
    return out


def device_info() -> dict:
    devs = jax.devices()
    return {"devices": [str(d) for d in devs], "device_kind": getattr(devs[0], "device_kind", str(devs[0])),
            "platform": devs[0].platform, "device_count": len(devs)}


# --- the SciPy baselines --------------------------------------------------------------------------


class ScipyProblem:
    """Objective, constraints and their exact derivatives in the scaled variables u = x / scale,
    jitted once on the CPU (float64). Values and Jacobians are cached for the last u, so SLSQP's
    separate calls for objective, equalities and inequalities at one point cost one evaluation.
    """

    def __init__(self, prob, hessians: bool):
        cpu = _cpu()
        self.prob = jax.device_put(prob, cpu)
        lower, upper, scale = (np.asarray(a, np.float64) for a in variable_bounds_and_scale(prob))
        self.scale = scale
        self.lower_u, self.upper_u = lower / scale, upper / scale
        scale_j = jax.device_put(jnp.asarray(scale), cpu)

        def parts(u, prob):
            ev = evaluate_grasp(prob, u * scale_j)
            return ev.objective, ev.h, ev.g

        def values(u, prob):
            z, h, g = parts(u, prob)
            return jnp.concatenate([z[None], h, g])

        def jacobian(u, prob):
            # forward mode, column by column in a scan (lax.map over the unit vectors): the
            # n-wide jacfwd batch through IK/clearances costs much more XLA compile time
            lin = jax.linearize(lambda v: values(v, prob), u)[1]
            return jax.lax.map(lin, jnp.eye(u.shape[0], dtype=u.dtype)).T

        self._values = jax.jit(values)  # the problem data are committed to the CPU: jit runs there
        self._jacobian = jax.jit(jacobian)
        self.hessians = hessians
        if hessians:
            def hess_obj(u, prob):
                return jax.hessian(lambda v: parts(v, prob)[0])(u)

            def hess_con(u, v, prob):
                return jax.hessian(lambda w: v @ values(w, prob)[1:])(u)

            self._hess_obj = jax.jit(hess_obj)
            self._hess_con = jax.jit(hess_con)
        n = scale.shape[0]
        shapes = jax.eval_shape(lambda x: evaluate_grasp(prob, x), jax.ShapeDtypeStruct((n,), jnp.float64))
        self.m_eq, self.m_in = int(shapes.h.shape[0]), int(shapes.g.shape[0])
        self.eq_as_ineq = prob.formulation in ("surface", "bilevel")
        self._cache_v = (None, None)
        self._cache_j = (None, None)
        self.n_eval = self.n_jac = self.n_hess = 0

    def compile(self, u):
        """Trace and compile every jitted function once (returns seconds)."""
        t0 = time.perf_counter()
        jax.block_until_ready(self._values(u, self.prob))
        jax.block_until_ready(self._jacobian(u, self.prob))
        if self.hessians:
            jax.block_until_ready(self._hess_obj(u, self.prob))
            jax.block_until_ready(self._hess_con(u, np.ones(self.m_eq + self.m_in), self.prob))
        return time.perf_counter() - t0

    def _vals(self, u):
        key = u.tobytes()
        if self._cache_v[0] != key:
            self._cache_v = (key, np.asarray(self._values(u, self.prob)))
            self.n_eval += 1
        return self._cache_v[1]

    def _jac(self, u):
        key = u.tobytes()
        if self._cache_j[0] != key:
            self._cache_j = (key, np.asarray(self._jacobian(u, self.prob)))
            self.n_jac += 1
        return self._cache_j[1]

    # SciPy callbacks. SciPy's inequalities are c(u) >= 0, i.e. -g. With ``eq_as_ineq`` (the 4a
    # "surface" formulation) the equalities h = FK(IK(tips)) - tips, identically zero with a zero
    # Jacobian wherever the IK reaches, would make SLSQP's LSQ subproblem singular ("Singular
    # matrix C"): they become the two-sided |h| <= EQ_AS_INEQ_TOL (1e-6 in 1 cm units = 1e-8 m,
    # a hundredth of check_grasps' tolerance), the same feasible set within the checks.
    def fun(self, u):
        return float(self._vals(u)[0])

    def grad(self, u):
        return self._jac(u)[0]

    def eq(self, u):
        return self._vals(u)[1: 1 + self.m_eq]

    def eq_jac(self, u):
        return self._jac(u)[1: 1 + self.m_eq]

    def ineq(self, u):
        v = self._vals(u)
        parts = [-v[1 + self.m_eq:]]
        if self.eq_as_ineq:
            h = v[1: 1 + self.m_eq]
            parts += [EQ_AS_INEQ_TOL - h, EQ_AS_INEQ_TOL + h]
        return np.concatenate(parts)

    def ineq_jac(self, u):
        J = self._jac(u)
        parts = [-J[1 + self.m_eq:]]
        if self.eq_as_ineq:
            Jh = J[1: 1 + self.m_eq]
            parts += [-Jh, Jh]
        return np.concatenate(parts)

    def con(self, u):  # trust-constr: one constraint vector (h, g), see con_bounds
        return self._vals(u)[1:]

    def con_jac(self, u):
        return self._jac(u)[1:]

    def con_bounds(self):
        t = EQ_AS_INEQ_TOL if self.eq_as_ineq else 0.0
        lb = np.concatenate([np.full(self.m_eq, -t), np.full(self.m_in, -np.inf)])
        ub = np.concatenate([np.full(self.m_eq, t), np.zeros(self.m_in)])
        return lb, ub

    def hess(self, u):
        self.n_hess += 1
        return np.asarray(self._hess_obj(u, self.prob))

    def con_hess(self, u, v):
        self.n_hess += 1
        return np.asarray(self._hess_con(u, v, self.prob))

    def bounds(self):
        from scipy.optimize import Bounds

        finite = np.isfinite(self.lower_u) | np.isfinite(self.upper_u)
        return Bounds(self.lower_u, self.upper_u) if finite.any() else None


def gfo_lambda_start(prob, x0: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Replace λ in each start by the convex GFO's optimal contact forces f* at the initial
    contacts (f* = G†(-w) + (I - G†G) f* since G f* = -w: a λ meeting equilibrium and the cones
    exactly); where the initial grasp has no force closure keep λ = 0.

    Returns (x0 with λ replaced, solved mask, seconds per start).
    """
    nc = prob.hand.n_fingers
    cpu = _cpu()
    prob_c = jax.device_put(prob, cpu)

    @jax.jit
    def one(x, prob):
        ev = evaluate_grasp(prob, x)
        G = grasp_matrix(ev.p_world_contact, None, prob.obj.position, frames=ev.R_world_contact)
        res = solve_gfo(G, prob.w_ext, prob.mu)
        return res.f.reshape(-1), GFOStatus.solved(res.status)

    jax.block_until_ready(one(np.asarray(x0[0]), prob_c))  # compile
    out = x0.copy()
    solved = np.zeros(x0.shape[0], bool)
    t0 = time.perf_counter()
    for k in range(x0.shape[0]):
        f, ok = one(np.asarray(x0[k]), prob_c)
        if bool(ok):
            out[k, : 3 * nc] = np.asarray(f)
            solved[k] = True
    return out, solved, (time.perf_counter() - t0) / max(1, x0.shape[0])


def _one_thread():
    """BLAS/OpenMP pools limited to one thread (the baseline runs on one core), if threadpoolctl exists."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        import contextlib

        return contextlib.nullcontext()
    return threadpool_limits(1)


def run_scipy(sp: ScipyProblem, x0: np.ndarray, method: str, maxiter: int) -> list[dict]:
    """Solve from every row of x0 (unscaled), one at a time; per-restart results (host-side)."""
    with _one_thread():
        return _run_scipy(sp, x0, method, maxiter)


def _run_scipy(sp: ScipyProblem, x0: np.ndarray, method: str, maxiter: int) -> list[dict]:
    from scipy.optimize import NonlinearConstraint, minimize

    rows = []
    for k in range(x0.shape[0]):
        u0 = x0[k] / sp.scale
        sp.n_eval = sp.n_jac = sp.n_hess = 0
        t0, c0 = time.perf_counter(), time.process_time()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            if method == "SLSQP":
                cons = []
                if sp.m_eq and not sp.eq_as_ineq:
                    cons.append({"type": "eq", "fun": sp.eq, "jac": sp.eq_jac})
                cons.append({"type": "ineq", "fun": sp.ineq, "jac": sp.ineq_jac})
                res = minimize(sp.fun, u0, jac=sp.grad, method="SLSQP", bounds=sp.bounds(), constraints=cons,
                               options={"maxiter": maxiter, "ftol": 1e-10})
            else:
                lb, ub = sp.con_bounds()
                con = NonlinearConstraint(sp.con, lb, ub, jac=sp.con_jac, hess=sp.con_hess)
                res = minimize(sp.fun, u0, jac=sp.grad, hess=sp.hess, method="trust-constr", bounds=sp.bounds(),
                               constraints=[con],
                               options={"maxiter": maxiter, "gtol": 1e-8, "xtol": 1e-10, "barrier_tol": 1e-10})
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        rows.append({"x": np.asarray(res.x) * sp.scale, "success": bool(res.success), "status": int(res.status),
                     "message": str(res.message), "nit": int(getattr(res, "nit", -1)), "wall_s": wall, "cpu_s": cpu,
                     "n_eval": sp.n_eval, "n_jac": sp.n_jac, "n_hess": sp.n_hess})
    return rows


def _has_threadpoolctl() -> bool:
    try:
        import threadpoolctl  # noqa: F401
    except ImportError:
        return False
    return True


# --- checks shared by both solvers ----------------------------------------------------------------


def make_checker(prob64):
    """Jitted batched evaluate + check_grasps (float64) of final decision vectors."""

    @jax.jit
    def check(prob, x):
        ev = jax.vmap(lambda xi: evaluate_grasp(prob, xi))(x)
        return ev.components[:, 0], ev.objective, check_grasps(prob, ev.q, ev.wrist, ev.R_world_contact, ev.f)

    def run(x):
        F, z, chk = check(prob64, jnp.asarray(x, jnp.float64))
        return np.asarray(F), np.asarray(z), np.asarray(chk.feasible), {k: np.asarray(v) for k, v in chk._asdict().items()}

    return run


def recheck(prob64, q, wrist, R, f):
    """check_grasps in float64 of grasps from any dtype (float32 solutions are re-checked strictly)."""
    c = jax.jit(check_grasps)(prob64, *(jnp.asarray(np.asarray(a), jnp.float64) for a in (q, wrist, R, f)))
    return np.asarray(c.feasible)


def summarize(feasible: np.ndarray, F: np.ndarray) -> dict:
    n = int(feasible.shape[0])
    k = int(feasible.sum())
    Ff = F[feasible]
    return {"restarts": n, "feasible": k, "feasible_fraction": k / n if n else None,
            "best_F_N": float(Ff.min()) if k else None, "median_F_N": float(np.median(Ff)) if k else None,
            "at_floor_0.1pct": int(np.sum(Ff <= FLOOR * 1.001)) if k else 0}


def scipy_method(sp, x0, method, maxiter, checker, compile_s, gfo_s_per_start) -> dict:
    """One SciPy method from every row of x0; gfo_s_per_start (the λ start's cost) is added to each
    restart's time."""
    rows = run_scipy(sp, x0, method, maxiter)
    x = np.stack([r["x"] for r in rows])
    F, z, feasible, chk = checker(x)
    wall = np.array([r["wall_s"] for r in rows]) + gfo_s_per_start
    total = float(wall.sum())
    out = {"method": method, "threads": "BLAS limited to 1 (threadpoolctl)" if _has_threadpoolctl() else "default", **summarize(feasible, F), "compile_s": compile_s,
           "time_per_restart_median_s": float(np.median(wall)), "time_per_restart_mean_s": float(np.mean(wall)),
           "solve_s_total": total, "feasible_per_s": float(feasible.sum() / total),
           "restarts_per_s": float(len(rows) / total),
           "cpu_per_wall": float(sum(r["cpu_s"] for r in rows) / sum(r["wall_s"] for r in rows)),
           "scipy_success": int(sum(r["success"] for r in rows)),
           "median_nit": float(np.median([r["nit"] for r in rows])),
           "median_evaluations": float(np.median([r["n_eval"] for r in rows])),
           "median_jacobians": float(np.median([r["n_jac"] for r in rows])),
           "maxiter": maxiter, "lambda_start_gfo_s_per_restart": gfo_s_per_start,
           "per_restart": [{"x": [float(v) for v in x[k]], "F_N": float(F[k]), "objective": float(z[k]), "feasible": bool(feasible[k]),
                            "success": r["success"], "status": r["status"], "message": r["message"][:80],
                            "nit": r["nit"], "wall_s": r["wall_s"],
                            "worst": {key: float(v[k]) for key, v in chk.items() if key != "feasible"}}
                           for k, r in enumerate(rows)]}
    return out


def retime_scipy(sp, x0, method, maxiter, gfo_s_per_start, first: dict) -> dict:
    """Time a SciPy method again on the same starts (deterministic: the same iterates, checked);
    the feasible count is the first run's."""
    rows = run_scipy(sp, x0, method, maxiter)
    total = float(sum(r["wall_s"] for r in rows) + gfo_s_per_start * len(rows))
    same = all(np.array_equal(np.asarray(r["x"]), np.asarray(p["x"])) for r, p in zip(rows, first["per_restart"]))
    return {"solve_s_total": total, "feasible_per_s": float(first["feasible"] / total), "same_iterates": bool(same)}


def baseline_feasible_per_s(s: dict) -> float:
    """A baseline's throughput for the ratios: the faster of its timings before and after graspjax."""
    again = s.get("retimed_after_graspjax")
    return max(s["feasible_per_s"], again["feasible_per_s"]) if again else s["feasible_per_s"]


def scipy_section(spec: dict, x0: np.ndarray, log=None, retime_of: dict | None = None) -> dict:
    """Every SciPy variant of ``spec["methods"]`` from the rows of x0 (problem ``spec["problem"]``
    in ``spec["mode"]``), in this process: the GFO λ start, each method's restarts and their
    checks. With ``retime_of`` (a first run's ``"scipy"`` dict), time each method again on the same
    starts instead (the same iterates: checked) and return, per method, what
    :func:`retime_scipy` returns."""
    log = log or (lambda msg: None)
    name = spec["problem"]
    cfg = problem_config(name, spec["mode"]).replace(sweep={"seed": spec["seed"]})
    prob64 = build_problem(cfg, dtype=jnp.float64)
    checker = make_checker(prob64)
    out = {"scipy": {}, "process": process_info(), "gfo_lambda_start_solved": 0}
    todo = []
    for label in [m for m in spec["methods"].split(",") if m]:
        method, start = METHODS[label]
        n = spec["trust_constr_restarts"] if method == "trust-constr" else spec["scipy_restarts"]
        if n > 0 and (retime_of is None or label in retime_of):
            todo.append((label, method, start, n))
    if not todo:
        return out
    if retime_of is None:
        log(f"[{name}] λ start from the GFO ...")
    x0_gfo, solved, gfo_s = gfo_lambda_start(prob64, x0)
    out["gfo_lambda_start_solved"] = int(solved.sum())
    sps = {}
    for label, method, start, n in todo:
        if method not in sps:
            t0 = time.perf_counter()
            sps[method] = sp = ScipyProblem(prob64, hessians=(method == "trust-constr"))
            sp.compile_s = sp.compile(x0_gfo[0] / sp.scale) + (time.perf_counter() - t0)
        sp = sps[method]
        out.update(m_eq=sp.m_eq, m_in=sp.m_in)
        starts = x0_gfo[:n] if start == "gfo" else x0[:n]
        gfo_per_start = gfo_s if start == "gfo" else 0.0
        if retime_of is not None:
            out["scipy"][label] = retime_scipy(sp, starts, method, spec["maxiter"], gfo_per_start, retime_of[label])
            continue
        log(f"[{name}] {label}: compiled in {sp.compile_s:.1f} s; {n} restarts ...")
        r = scipy_method(sp, starts, method, spec["maxiter"], checker, sp.compile_s, gfo_per_start)
        r["lambda_start"] = "GFO optimum at the initial contacts" if start == "gfo" else "0 (graspjax's start)"
        r["variant"] = label
        out["scipy"][label] = r
        log(f"[{name}] {label}: feasible {r['feasible']}/{r['restarts']}, best F {r['best_F_N']}, "
            f"{r['time_per_restart_median_s']:.2f} s/restart (median), {r['feasible_per_s']:.3g} feasible/s")
    return out


def process_info() -> dict:
    """The cores this process may run on and the threads it has (for the baseline's record)."""
    info = {"pid": os.getpid()}
    if hasattr(os, "sched_getaffinity"):
        info["cores"] = sorted(os.sched_getaffinity(0))
    try:
        info["threads"] = len(os.listdir("/proc/self/task"))
    except OSError:
        pass
    return info


def scipy_section_one_core(spec: dict, x0: np.ndarray, log=None, retime_of: dict | None = None) -> dict:
    """:func:`scipy_section` in a child process confined to one core from its start (issue 6: SLSQP
    on one CPU core), with the CPU backend only. Pinning the threads of a running process instead
    made SLSQP 10-15x slower (XLA's pool, sized for every core, then fights over one), and letting
    it run unpinned on the 2-core machine ~1.8x slower than on one core of its own (4b, 10
    restarts: 0.57-0.85 s against 0.32 s): XLA spreads each small evaluation over both cores. The
    child reads its starts and writes its result through a temporary directory; its log lines
    pass through."""
    import json
    import subprocess
    import tempfile

    if not hasattr(os, "sched_setaffinity"):  # no affinity control: this process, as it is
        return scipy_section(spec, x0, log=log, retime_of=retime_of)
    core = min(os.sched_getaffinity(0))
    with tempfile.TemporaryDirectory(prefix="graspjax_scipy_") as tmp:
        d = pathlib.Path(tmp)
        np.save(d / "x0.npy", x0)
        (d / "spec.json").write_text(json.dumps({"spec": spec, "retime_of": retime_of}))
        env = dict(os.environ, JAX_PLATFORMS="cpu")
        root = str(pathlib.Path(__file__).resolve().parents[1])
        env["PYTHONPATH"] = os.pathsep.join([root] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
        # the child confines itself to the core before it imports anything (as `taskset -c core`
        # would), so XLA sizes its thread pool for one core
        boot = (f"import os, runpy, sys; os.sched_setaffinity(0, {{{core}}}); "
                "sys.argv[1:1] = ['--scipy-worker']; runpy.run_module('benchmarks.scipy_baseline', run_name='__main__')")
        subprocess.run([sys.executable, "-c", boot, str(d)], env=env, check=True)
        return json.loads((d / "result.json").read_text())


def _scipy_worker(directory: str) -> None:
    import json

    d = pathlib.Path(directory)
    job = json.loads((d / "spec.json").read_text())
    out = scipy_section(job["spec"], np.load(d / "x0.npy"), retime_of=job["retime_of"],
                        log=lambda msg: print(msg, file=sys.stderr, flush=True))
    write_json_atomic(d / "result.json", out)


# --- graspjax --------------------------------------------------------------------------------------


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
    import contextlib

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
    compiled = _compiled_solver(prob, settings, jnp.asarray(x0_all[:1], dtype))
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
    compiled = _compiled_solver(prob, settings, xs)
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
    :class:`graspjax.sharding.StepRunner` ("replicas": the one-device program on every device), so
    every start gets the arithmetic of a one-device run with batch/D lanes."""
    from graspjax.grasp_optimization import _compiled_program, _solve_packed, _split_settings
    from graspjax.sharding import StepRunner

    D = len(devices)
    if stream > 1:
        settings = settings._replace(lanes=batch // D)
    static, numbers = _split_settings(settings, xs.dtype)
    runner = StepRunner(functools.partial(_solve_packed, settings=static),
                        lambda p, x: _compiled_program(p, static, x), devices)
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
    res, ev, chk = out
    status = np.asarray(res.status)
    solver_ok = ALStatus.feasible(status)
    feasible_native = np.asarray(chk.feasible) & solver_ok
    checks64 = recheck(prob64, ev.q, ev.wrist, ev.R_world_contact, ev.f)
    feasible = checks64 & solver_ok
    F = np.asarray(ev.components[:, 0], np.float64)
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
            "status_counts": {n: int(np.sum(status == k)) for k, n in enumerate(ALStatus.names)},
            **peak_memory(), "_F": F, "_feasible": feasible}


def multi_object_program(cfg):
    """The jitted solve-and-check of a mixed-object batch (float64), for one problem structure.

    ``sweep``/``solve_grasps`` share one GraspProblem across the lanes; the solver underneath,
    ``al_solve(..., batched_data=True)``, takes one problem per lane (:func:`multi_object_inputs`
    stacks them: the same structure, only the radius differs) and each lane is checked against its
    own. The program's shapes depend on the batch alone, not on how many objects share it.
    """
    from graspjax.augmented_lagrangian import al_solve
    from graspjax.grasp_optimization import _al_fun

    lower, upper, scale = variable_bounds_and_scale(build_problem(cfg, dtype=jnp.float64))  # radius-independent
    settings = settings_from_config(cfg, history=False)

    def run(prob, x0):
        res = al_solve(_al_fun, x0, prob, lower=lower, upper=upper, scale=scale, settings=settings, batched_data=True)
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
    feasible = chk & ALStatus.feasible(status)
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


# --- plot ------------------------------------------------------------------------------------------


def plot_throughput(payload: dict, path) -> None:
    from matplotlib.figure import Figure

    from graspjax.outputs import savefig_atomic

    probs = payload["problems"]
    fig = Figure(figsize=(5.0 * len(probs), 4.0))
    axes = [fig.add_subplot(1, len(probs), i + 1) for i in range(len(probs))]
    dev = payload["device"]["device_kind"]
    styles = {"SLSQP": ("k", "--"), "SLSQP-lambda0": ("k", ":"), "trust-constr": ("tab:gray", "-.")}
    for ax, (name, p) in zip(axes, probs.items()):
        for dt, marker in (("float64", "o-"), ("float32", "s--")):
            rows = [r for r in p["graspjax"] if r["dtype"] == dt and r["feasible_per_s"] > 0 and not r.get("lanes")]
            if rows:
                ax.plot([r["batch"] for r in rows], [r["feasible_per_s"] for r in rows], marker,
                        label=f"graspjax {dt} ({dev}), batched")
            streamed = [r for r in p["graspjax"] if r["dtype"] == dt and r["feasible_per_s"] > 0 and r.get("lanes")]
            if streamed:
                ax.plot([r["lanes"] for r in streamed], [r["feasible_per_s"] for r in streamed], marker[0] + ":",
                        label=f"graspjax {dt} ({dev}), {streamed[0]['restarts'] // streamed[0]['lanes']}x starts "
                        "streamed through the lanes")
            zero = [r["batch"] for r in p["graspjax"] if r["dtype"] == dt and r["feasible_per_s"] == 0]
            if zero:
                ax.plot(zero, [ax.get_ylim()[0]] * len(zero) if rows else [1e-2] * len(zero), "rx",
                        label=f"graspjax {dt}: no feasible grasp")
        for m, s in p["scipy"].items():
            if s["feasible_per_s"] > 0:
                color, ls = styles.get(m, ("gray", "--"))
                ax.axhline(baseline_feasible_per_s(s), ls=ls, color=color, lw=1,
                           label=f"SciPy {m}, one restart at a time (CPU)")
        ax.set_xscale("log", base=2)
        ax.set_yscale("log")
        ax.set_xlabel("batch size / lanes (restarts solved at once)")
        ax.set_ylabel("feasible grasps / s")
        ax.set_title(f"{name} ({payload['mode']} constraints), {payload['machine']['cpu_count']}-core host")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    savefig_atomic(fig, path, dpi=110)


# --- main ------------------------------------------------------------------------------------------


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--problems", default="4a,4b")
    ap.add_argument("--mode", default="thesis", choices=("thesis", "physical"),
                    help="thesis = the thesis' constraints (reproduction); physical = with non-penetration")
    ap.add_argument("--scipy-restarts", type=int, default=10, help="SLSQP restarts per problem (both λ starts)")
    ap.add_argument("--trust-constr-restarts", type=int, default=4, help="0 skips trust-constr")
    ap.add_argument("--methods", default=",".join(METHODS), help="SciPy variants: " + ", ".join(METHODS))
    ap.add_argument("--maxiter", type=int, default=200, help="SciPy iteration limit per restart")
    ap.add_argument("--batches", default="1,4,16,64,256", help="graspjax batch sizes")
    ap.add_argument("--max-batch", type=int, default=None, help="drop batch sizes above this")
    ap.add_argument("--float32", action="store_true", help="also run graspjax in float32")
    ap.add_argument("--float32-batches", default=None, help="batch sizes for float32 (default: --batches)")
    ap.add_argument("--float32-tol", type=float, default=1e-5,
                    help="graspjax solver tolerance in float32 (1 cm units; the configs' 1e-7 is for float64)")
    ap.add_argument("--repeats", type=int, default=3, help="timed graspjax runs per batch (median) ...")
    ap.add_argument("--min-time", type=float, default=10.0, help="... while they take less than this [s]")
    ap.add_argument("--objects", default=None,
                    help="cylinder radii [m] for one mixed-object graspjax batch (float64), e.g. 0.02,0.025,0.03")
    ap.add_argument("--objects-batch", type=int, default=48, help="lanes of the mixed-object batch (all objects)")
    ap.add_argument("--stream", type=int, default=0,
                    help="also run every batch size B >= 2 as B lanes streaming STREAM x B starts ([solver] lanes)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--scipy-cores", default="one", choices=("one", "all"),
                    help="one (default): the SciPy baselines run in a child process confined to one core; "
                         "all: in this process, on every core")
    ap.add_argument("--scipy-worker", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--cpu-devices", type=int, default=None,
                    help="on a CPU host, graspjax runs on this many CPU devices at once (jax_num_cpu_devices; "
                         "default: one per core, so both of a 2-core machine's cores work), each with batch/N "
                         "lanes; 1 = one device (XLA's threads)")
    ap.add_argument("--quick", action="store_true", help="label the run as a quick check (stored as *_quick.json)")
    ap.add_argument("--out", default=None, help="JSON path (default benchmarks/results/scipy_baseline_<backend>_<mode>.json)")
    ap.add_argument("--no-plot", action="store_true")
    args = ap.parse_args(argv)
    if args.scipy_worker:
        _scipy_worker(args.scipy_worker)
        return {}
    set_cpu_devices(args.cpu_devices)

    batches = [int(b) for b in args.batches.split(",") if b]
    if args.max_batch:
        batches = [b for b in batches if b <= args.max_batch]
    b32 = [int(b) for b in (args.float32_batches or args.batches).split(",") if b] if args.float32 else []
    if args.max_batch:
        b32 = [b for b in b32 if b <= args.max_batch]
    n_all = max(batches + b32 + [args.scipy_restarts, args.trust_constr_restarts]
                + [b * args.stream for b in batches + b32 if b >= 2])
    backend = jax.default_backend()
    suffix = "_quick" if args.quick else ""
    out = pathlib.Path(args.out) if args.out else RESULTS / f"scipy_baseline_{backend}_{args.mode}{suffix}.json"
    payload = {"benchmark": "scipy_baseline", "mode": args.mode, "machine": machine_info(), "device": device_info(),
               "graspjax_devices": [str(d) for d in jax.devices()], "scipy_cores": args.scipy_cores,
               "args": vars(args), "floor_N": FLOOR, "problems": {}}

    def log(msg):
        print(msg, file=sys.stderr, flush=True)

    for name in [p for p in args.problems.split(",") if p]:
        cfg = problem_config(name, args.mode).replace(sweep={"seed": args.seed})
        prob64 = build_problem(cfg, dtype=jnp.float64)
        x0_all, _, _ = initial_guesses(prob64, cfg, n_all, args.seed)
        entry = {"config": PROBLEMS[name], "formulation": cfg.problem.formulation,
                 "non_penetration": cfg.problem.non_penetration, "n_x": int(x0_all.shape[1]),
                 "starts": "initial_guesses(prob, cfg, %d, seed=%d); SciPy: the first rows" % (n_all, args.seed),
                 "scipy": {}, "graspjax": []}
        # SciPy, one restart at a time, CPU, float64, on one core
        n_sp = max(args.scipy_restarts, args.trust_constr_restarts)
        spec = {"problem": name, "mode": args.mode, "seed": args.seed, "methods": args.methods,
                "scipy_restarts": args.scipy_restarts, "trust_constr_restarts": args.trust_constr_restarts,
                "maxiter": args.maxiter}
        run_section = scipy_section if args.scipy_cores == "all" else scipy_section_one_core
        if n_sp > 0:
            sec = run_section(spec, x0_all[:n_sp], log=log)
            entry["gfo_lambda_start_solved"] = sec["gfo_lambda_start_solved"]
            entry.update(m_eq=sec["m_eq"], m_in=sec["m_in"])
            entry["scipy"] = sec["scipy"]
            entry["scipy_process"] = sec["process"]
        # graspjax, all lanes at once
        runs = [(dtype, b, k) for dtype, bs in ((jnp.float64, batches), (jnp.float32, b32)) for b in bs
                for k in ((0, args.stream) if args.stream > 1 and b >= 2 else (0,))]
        for dtype, b, k in runs:
            log(f"[{name}] graspjax {jnp.dtype(dtype).name} batch {b}" + (f", {k * b} starts streamed" if k else "") + " ...")
            row = run_graspjax(prob64, cfg, x0_all, b, dtype, args.repeats, args.min_time, args.float32_tol,
                               sequential=max(1, args.scipy_restarts) if b == 1 else 1, stream=k)
            F, feas = row.pop("_F"), row.pop("_feasible")
            if row["restarts"] >= args.scipy_restarts > 0:  # quality on exactly the SciPy starts (first rows)
                row["on_scipy_starts"] = summarize(feas[:args.scipy_restarts], F[:args.scipy_restarts])
            entry["graspjax"].append(row)
            log(f"[{name}]   compile {row['compile_s']:.1f} s, solve {row['solve_s']:.2f} s, feasible "
                f"{row['feasible']}/{row['restarts']}, {row['feasible_per_s']:.3g} feasible/s, best F {row['best_F_N']}")
            payload["problems"][name] = entry
            write_json_atomic(out, payload)
        # the baselines once more, after graspjax: this machine's speed drifts by up to 2x within
        # minutes, so each baseline is timed on both sides of graspjax's runs and the ratios use
        # the faster of the two timings
        if n_sp > 0:
            again = run_section(spec, x0_all[:n_sp], log=log, retime_of=entry["scipy"])
            for label, r in again["scipy"].items():
                entry["scipy"][label]["retimed_after_graspjax"] = r
                log(f"[{name}] {label} again: {r['feasible_per_s']:.3g} feasible/s")
        if args.objects:
            radii = [float(r) for r in args.objects.split(",") if r]
            log(f"[{name}] graspjax, one batch over cylinders of radii {radii} ...")
            entry["multi_object"] = mo = run_multi_object(cfg, radii, args.objects_batch, args.seed)
            log(f"[{name}]   compile {mo['compile_s']:.1f} s, solve {mo['solve_s']:.2f} s, "
                f"{mo['feasible_per_s']:.3g} feasible/s; per object: "
                + ", ".join(f"{o['feasible']}/{o['restarts']} best F {o['best_F_N']}" for o in mo["per_object"]))
        entry["ratios"] = ratios(entry)
        payload["problems"][name] = entry
        write_json_atomic(out, payload)
    if not args.no_plot and payload["problems"]:
        plot_throughput(payload, out.with_suffix(".png"))
    print_table(payload)
    print(f"wrote {out}")
    return payload


def ratios(entry: dict) -> dict:
    """Feasible grasps/s of graspjax over each SciPy method, per batch and for the best batch per
    dtype; "best" counts only graspjax rows over at least as many restarts as the baseline's (a
    batch-1 row over one start says nothing about throughput)."""
    out = {}
    for method, s in entry["scipy"].items():
        base = baseline_feasible_per_s(s)
        for dt in sorted({r["dtype"] for r in entry["graspjax"]}):
            rows = [r for r in entry["graspjax"] if r["dtype"] == dt]
            eligible = [r for r in rows if r["restarts"] >= s["restarts"]] or rows
            best = max(eligible, key=lambda r: r["feasible_per_s"])
            key = f"graspjax_{dt}/{method}"
            out[key] = {"ratio": best["feasible_per_s"] / base if base > 0 else None, "batch": best["batch"],
                        "lanes": best.get("lanes"),
                        "graspjax_restarts": best["restarts"],
                        "graspjax_feasible_per_s": best["feasible_per_s"], "baseline_feasible_per_s": base,
                        "per_batch": {(f"{r['lanes']} lanes ({r['restarts']} restarts streamed)" if r.get("lanes") else f"{r['batch']} ({r['restarts']} restarts)"):
                                      (r["feasible_per_s"] / base if base > 0 else None) for r in rows},
                        "note": None if base > 0 else f"{method} found no feasible grasp: ratio unbounded"}
    return out


def print_table(payload: dict) -> None:
    m = payload["machine"]
    print(f"\nmachine: {m['cpu']} ({m['cpu_count']} cores), {payload['device']['device_kind']}, jax {m['jax']}, "
          f"{m['date']}; mode {payload['mode']}")
    for name, p in payload["problems"].items():
        print(f"\n{name} ({p['config']}, n_x = {p['n_x']}, m_eq = {p.get('m_eq')}, m_in = {p.get('m_in')})")
        print(f"  {'solver':24s} {'N':>5s} {'feas':>6s} {'best F':>8s} {'med F':>8s} {'s/restart':>9s} "
              f"{'compile':>7s} {'med it':>6s} {'feas/s':>9s}")
        for meth, s in p["scipy"].items():
            print(f"  {meth + ' (1 at a time)':24s} {s['restarts']:5d} {s['feasible_fraction']:6.2f} "
                  f"{_f(s['best_F_N'])} {_f(s['median_F_N'])} {s['time_per_restart_median_s']:9.3f} "
                  f"{s['compile_s']:7.1f} {s['median_nit']:6.0f} {s['feasible_per_s']:9.3g}"
                  + (f" (again after graspjax: {s['retimed_after_graspjax']['feasible_per_s']:.3g})"
                     if s.get("retimed_after_graspjax") else ""))
        for r in p["graspjax"]:
            lanes = f" L={r['lanes']}" if r.get("lanes") else f" B={r['batch']}"
            print(f"  {'graspjax ' + r['dtype'] + lanes:24s} {r['restarts']:5d} "
                  f"{r['feasible_fraction']:6.2f} {_f(r['best_F_N'])} {_f(r['median_F_N'])} "
                  f"{r['solve_s'] / r['restarts']:9.3f} {r['compile_s']:7.1f} {r['median_iterations']:6.0f} "
                  f"{r['feasible_per_s']:9.3g}")
        for k, v in p.get("ratios", {}).items():
            rv = "n/a" if v["ratio"] is None else f"{v['ratio']:.1f}x"
            how = f"{v['lanes']} lanes, {v['graspjax_restarts']} restarts streamed" if v.get("lanes") else f"batch {v['batch']}"
            print(f"  ratio {k}: {rv} (graspjax {how})")


def _f(v):
    return f"{v:8.4f}" if v is not None else f"{'-':>8s}"


if __name__ == "__main__":
    main()
