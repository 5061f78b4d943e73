"""The SciPy baselines of :mod:`benchmarks.scipy_baseline`: SLSQP and trust-constr, one restart at
a time on the CPU, from the sweep's own random starts, each result re-checked in float64.

The baselines start λ from the convex GFO's optimal forces at the initial contacts (a feasible
start for equilibrium and cones; graspjax starts from λ = 0), except "SLSQP-lambda0", which
starts from exactly graspjax's x0. :func:`scipy_section_one_core` runs them in a child process
confined to one core from its start (issue 6: SLSQP on one CPU core); :func:`retime_scipy` times
a method again on the same starts (the same iterates: checked).
"""
from __future__ import annotations

import json
import os
import pathlib
import subprocess
import sys
import tempfile
import time
import warnings

import jax

jax.config.update("jax_enable_x64", True)  # the baselines run in float64

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from benchmarks._common import log as log_to_stderr  # noqa: E402
from benchmarks._common import problem_config, summarize  # noqa: E402
from benchmarks._scipy_problem import ScipyProblem, cpu_device  # noqa: E402
from graspjax.grasp.contacts import grasp_matrix  # noqa: E402
from graspjax.grasp.forces import GFOStatus, solve_gfo  # noqa: E402
from graspjax.io.files import write_json_atomic  # noqa: E402
from graspjax.optimize.checks import check_grasps  # noqa: E402
from graspjax.optimize.formulations import evaluate_grasp  # noqa: E402
from graspjax.optimize.problem import build_problem  # noqa: E402

# name: (scipy method, λ start); "SLSQP-lambda0" starts from exactly graspjax's x0 (λ = 0)
METHODS = {"SLSQP": ("SLSQP", "gfo"), "SLSQP-lambda0": ("SLSQP", "zero"), "trust-constr": ("trust-constr", "gfo")}


def gfo_lambda_start(prob, x0: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Replace λ in each start by the convex GFO's optimal contact forces f* at the initial
    contacts (f* = G†(-w) + (I - G†G) f* since G f* = -w: a λ meeting equilibrium and the cones
    exactly); where the initial grasp has no force closure keep λ = 0.

    Returns (x0 with λ replaced, solved mask, seconds per start).
    """
    nc = prob.hand.n_fingers
    cpu = cpu_device()
    prob_c = jax.device_put(prob, cpu)

    @jax.jit
    def one(x, prob):
        ev = evaluate_grasp(prob, x)
        G = grasp_matrix(ev.p_world_contact, None, prob.obj.position, frames=ev.R_world_contact)
        res = solve_gfo(G, prob.w_ext, prob.mu)
        return res.f.reshape(-1), GFOStatus.ok(res.status)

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


def scipy_method(sp, x0, method, maxiter, checker, compile_s, gfo_s_per_start) -> dict:
    """One SciPy method from every row of x0; gfo_s_per_start (the λ start's cost) is added to each
    restart's time."""
    rows = run_scipy(sp, x0, method, maxiter)
    x = np.stack([r["x"] for r in rows])
    F, z, feasible, chk = checker(x)
    wall = np.array([r["wall_s"] for r in rows]) + gfo_s_per_start
    total = float(wall.sum())
    threads = "BLAS limited to 1 (threadpoolctl)" if _has_threadpoolctl() else "default"
    out = {"method": method, "threads": threads, **summarize(feasible, F), "compile_s": compile_s,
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


def scipy_worker(directory: str) -> None:
    """The child of :func:`scipy_section_one_core` (``scipy_baseline --scipy-worker DIR``): read the
    job from DIR, run :func:`scipy_section`, write DIR/result.json."""
    d = pathlib.Path(directory)
    job = json.loads((d / "spec.json").read_text())
    out = scipy_section(job["spec"], np.load(d / "x0.npy"), retime_of=job["retime_of"],
                        log=log_to_stderr)
    write_json_atomic(d / "result.json", out)
