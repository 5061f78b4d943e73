"""Implicit derivatives of solve_gfo against central finite differences of re-solves (float64).

Forward (jacfwd/jvp) and reverse (jacrev/vjp/grad) mode with respect to G -- through the contact
coordinates of cylinder and sphere grasps, and directly for a box grasp -- w_ext and μ; an
unloaded contact; a degenerate (rank-deficient) grasp; NaN lanes; batched == loop. Every grasp
has 5 contacts so that the compiled functions in ``helpers`` are shared.
"""
import jax
import jax.numpy as jnp
import numpy as np

import graspjax as gj
from graspjax import GFOStatus
from helpers import central_fd, gfo_jacfwd, gfo_jacrev, gfo_solve

CYL = gj.cylinder(0.02, 0.15, mass=0.2)
SPH = gj.sphere(0.025, mass=0.2)
BOX = gj.box((0.02, 0.03, 0.02), mass=0.2)
W_EXT = np.asarray(gj.weight_wrench(CYL))
MU = 0.8
RTOL = 1e-5  # derivatives against central differences of re-solves (relative to the largest entry)
_ZERO_N = 1e-12  # [N] a normal force this small is zero (an unloaded contact)
_ATOL_MULTIPLIER = 1e-10  # ∂F*/∂w_ext (reverse mode) against the equality multipliers
_RANK_TOL = 1e-9  # singular-value threshold of rank G
_MAX_DERIVATIVE = 1e3  # degenerate grasps: derivatives finite and bounded by this
_RTOL_SAME, _ATOL_SAME = 1e-10, 1e-12  # a batch with a NaN lane against the loop over clean lanes


@jax.jit
def _G_cyl(coords):
    p, R = gj.surface_frame(CYL, coords.reshape(-1, 2))
    return gj.grasp_matrix(p, None, CYL.position, frames=R)


@jax.jit
def _G_sph(coords):
    p, R = gj.surface_frame(SPH, coords.reshape(-1, 2))
    return gj.grasp_matrix(p, None, SPH.position, frames=R)


def flat(G, w=W_EXT, mu=MU):
    r = gfo_solve(G, w, mu)
    return np.concatenate([[float(r.F)], np.asarray(r.f)]), int(r.status)


def rel_err(a, b):
    return np.max(np.abs(np.asarray(a) - np.asarray(b))) / max(np.max(np.abs(np.asarray(b))), 1e-12)


CYL_COORDS = np.array([[-0.0481, 0.234], [0.0023, -0.054], [-0.0097, 1.145], [-0.0076, -2.453], [-0.0182, -3.056]]).reshape(-1)
_rng = np.random.default_rng(0)
SPH_COORDS = np.stack([_rng.uniform(0.3, np.pi - 0.3, 5), _rng.uniform(-np.pi, np.pi, 5)], -1).reshape(-1)


def check_coordinate_jacobians(G_of, coords):
    """jacfwd and jacrev of (F, f) in the contact coordinates (chain rule through dG/dc) vs FD."""
    G = G_of(coords)
    dG_dc = jax.jacfwd(G_of)(coords)  # (6, 15, 10)
    JG_fwd = gfo_jacfwd(G, W_EXT, MU)[0]  # (16, 6, 15)
    JG_rev = gfo_jacrev(G, W_EXT, MU)[0]
    fd = central_fd(lambda c: flat(G_of(c))[0], coords)
    assert rel_err(np.einsum("kij,ijc->kc", JG_fwd, dG_dc), fd) < RTOL
    assert rel_err(np.einsum("kij,ijc->kc", JG_rev, dG_dc), fd) < RTOL


def test_cylinder_coordinate_jacobians_match_central_differences():
    assert flat(_G_cyl(CYL_COORDS))[1] == GFOStatus.CONVERGED
    check_coordinate_jacobians(_G_cyl, CYL_COORDS)


def test_sphere_grasp_with_an_unloaded_contact():
    (F_f, status) = flat(_G_sph(SPH_COORDS))
    assert status == GFOStatus.CONVERGED  # fn = 0 at the apex, its dual strictly inside: regular
    assert np.min(F_f[1::3]) < _ZERO_N < np.max(F_f[1::3])
    check_coordinate_jacobians(_G_sph, SPH_COORDS)


def test_box_grasp_jacobians_in_G_w_and_mu_and_grad_F_wrt_w_is_the_multiplier():
    rng = np.random.default_rng(5)
    cp = gj.model.surfaces.closest_surface_point(BOX, rng.normal(size=(5, 3)) * 0.05)
    G = np.asarray(gj.grasp_matrix(cp, gj.model.surfaces.surface_normal(BOX, cp), BOX.position))
    assert flat(G)[1] == GFOStatus.CONVERGED
    dG, dw, dmu = rng.normal(size=G.shape) * 0.01, rng.normal(size=6) * 0.1, 0.05
    fd = central_fd(lambda t: flat(G + t[0] * dG, W_EXT + t[0] * dw, MU + t[0] * dmu)[0], np.zeros(1))[:, 0]
    for jac in (gfo_jacfwd, gfo_jacrev):
        JG, Jw, Jmu = jac(G, W_EXT, MU)
        directional = np.einsum("kij,ij->k", JG, dG) + Jw @ dw + Jmu * dmu
        assert rel_err(directional, fd) < RTOL
    # envelope theorem: ∂F*/∂w_ext = y, the equality multipliers
    np.testing.assert_allclose(gfo_jacrev(G, W_EXT, MU)[1][0], gfo_solve(G, W_EXT, MU).eq_multipliers, atol=_ATOL_MULTIPLIER)


def test_rank_deficient_grasp_is_degenerate_with_a_finite_gradient():
    # all five contacts on one line through the axis: G has rank 5, the multipliers are not unique
    coords = np.array([[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, np.pi], [0.0, np.pi]]).reshape(-1)
    G = np.asarray(_G_cyl(coords))
    assert np.linalg.matrix_rank(G, tol=_RANK_TOL) == 5
    r = gfo_solve(G, W_EXT, MU)
    assert int(r.status) == GFOStatus.DEGENERATE and np.isfinite(float(r.F))
    JG = gfo_jacrev(G, W_EXT, MU)[0]
    assert np.all(np.isfinite(JG)) and np.max(np.abs(JG)) < _MAX_DERIVATIVE


def test_nan_lane_leaves_other_gradients_bit_identical_batched_equals_loop():
    c = CYL_COORDS[None, :] + np.random.default_rng(1).normal(size=(3, 10)) * 1e-3
    G = np.asarray(jax.vmap(_G_cyl)(c))

    @jax.jit
    @jax.grad
    def grad_loss(G_):
        r = gj.solve_gfo(G_, W_EXT, MU)
        return jnp.sum(jnp.where(GFOStatus.ok(r.status), r.F, 0.0))

    clean = np.asarray(grad_loss(G))
    G_bad = G.copy()
    G_bad[1, 2, 3] = np.nan
    dirty = np.asarray(grad_loss(G_bad))
    np.testing.assert_array_equal(dirty[[0, 2]], clean[[0, 2]])
    assert np.all(dirty[1] == 0.0)
    looped = np.stack([np.asarray(gfo_jacrev(G[k], W_EXT, MU)[0][0]) for k in range(3)])
    np.testing.assert_allclose(clean, looped, rtol=_RTOL_SAME, atol=_ATOL_SAME)
