"""Shared test utilities: central finite differences in float64."""
import numpy as np

FD_STEP = 1e-6  # default step of central differences (float64, arguments of size ~1)
CLARABEL_TOL = 1e-13  # Clarabel's gap and feasibility tolerances for the reference GFO


def central_fd(f, x, eps=FD_STEP):
    """Jacobian of f at x by central differences; f maps an (n,) array to any shape.

    Returns an array of shape f(x).shape + (n,).
    """
    x = np.asarray(x, dtype=np.float64)
    cols = []
    for i in range(x.size):
        dx = np.zeros_like(x)
        dx.reshape(-1)[i] = eps
        cols.append((np.asarray(f(x + dx)) - np.asarray(f(x - dx))) / (2 * eps))
    return np.stack(cols, axis=-1)


def random_postures(hand, rng, n, margin=0.0):
    """n joint vectors uniform in the joint box (optionally shrunk by margin rad) and wrists."""
    lo = np.asarray(hand.q_min) + margin
    hi = np.asarray(hand.q_max) - margin
    q = rng.uniform(lo, hi, size=(n, hand.n_q))
    wrist = np.concatenate([rng.uniform(-0.2, 0.2, (n, 3)), rng.uniform(-np.pi, np.pi, (n, 3))], axis=1)
    return q, wrist


# --- shared compiled GFO functions (one compilation per shape for the whole test session) ------
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

import graspjax  # noqa: E402


def _gfo_flat(G, w, mu):
    """(F, f) of solve_gfo as one vector, for Jacobians."""
    r = graspjax.solve_gfo(G, w, mu)
    return jnp.concatenate([r.F[..., None], r.f], axis=-1)


gfo_solve = jax.jit(graspjax.solve_gfo)
gfo_jacfwd = jax.jit(jax.jacfwd(_gfo_flat, argnums=(0, 1, 2)))
gfo_jacrev = jax.jit(jax.jacrev(_gfo_flat, argnums=(0, 1, 2)))


def clarabel_gfo(G, w, mu):
    """(status, F*, f*) of min ||fn|| s.t. G f = -w, ||(ft, fo)|| <= mu fn, by Clarabel (the reference)."""
    import cvxpy as cp

    nc = G.shape[1] // 3
    f = cp.Variable(3 * nc)
    cons = [G @ f == -w] + [cp.SOC(mu * f[3 * i], f[3 * i + 1 : 3 * i + 3]) for i in range(nc)]
    prob = cp.Problem(cp.Minimize(cp.norm(f[0::3])), cons)
    prob.solve(solver=cp.CLARABEL, tol_gap_abs=CLARABEL_TOL, tol_gap_rel=CLARABEL_TOL, tol_feas=CLARABEL_TOL, max_iter=400)
    return prob.status, prob.value, f.value


def jaxpr_equations(jaxpr):
    """Every equation of a jaxpr, sub-jaxprs (loops, conds, custom rules, nested jits) included."""
    for eqn in jaxpr.eqns:
        yield eqn
        for v in eqn.params.values():
            for sub in v if isinstance(v, (tuple, list)) else (v,):
                inner = getattr(sub, "jaxpr", sub)  # a ClosedJaxpr holds its Jaxpr in .jaxpr
                if hasattr(inner, "eqns"):
                    yield from jaxpr_equations(inner)


def dot_precisions(jaxpr):
    """The precision of every dot_general in a jaxpr, sub-jaxprs included."""
    return [eqn.params["precision"] for eqn in jaxpr_equations(jaxpr) if eqn.primitive.name == "dot_general"]
