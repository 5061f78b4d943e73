"""The problems 4a/4b as SciPy sees them (for :mod:`benchmarks.scipy_baseline`).

:class:`ScipyProblem` hands SciPy's ``minimize`` **the same formulation** graspjax solves: the
objective and the constraint vectors h = 0, g <= 0 of :func:`graspjax.evaluate_grasp`, in the
scaled variables u = x / scale of :func:`graspjax.optimize.problem.variable_bounds_and_scale`
(the joint limits of 4b as simple bounds), with exact gradients and Jacobians (and, for
trust-constr, exact Hessians of the objective and of the constraint Lagrangian) from JAX, jitted
once on the CPU in float64 and reused for every restart.
"""
from __future__ import annotations

import time

import jax

jax.config.update("jax_enable_x64", True)  # the baselines run in float64

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import graspjax  # noqa: E402,F401  (sets the XLA flags before anything runs)
from graspjax.optimize.formulations import evaluate_grasp  # noqa: E402
from graspjax.optimize.problem import variable_bounds_and_scale  # noqa: E402

EQ_AS_INEQ_TOL = 1e-6  # see ScipyProblem.ineq


def cpu_device():
    """The CPU device the baselines' jitted functions run on (also on a GPU host)."""
    return jax.devices("cpu")[0]


class ScipyProblem:
    """Objective, constraints and their exact derivatives in the scaled variables u = x / scale,
    jitted once on the CPU (float64). Values and Jacobians are cached for the last u, so SLSQP's
    separate calls for objective, equalities and inequalities at one point cost one evaluation.
    """

    def __init__(self, prob, hessians: bool):
        cpu = cpu_device()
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
