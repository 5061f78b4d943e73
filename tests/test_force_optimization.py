"""solve_gfo against the conic reference (Clarabel through cvxpy), statuses, lane isolation."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import graspjax
from graspjax import GFOStatus

from helpers import clarabel_gfo as reference

solve = jax.jit(graspjax.solve_gfo)
OBJ = graspjax.cylinder(0.02, 0.15, mass=0.2)
W_EXT = np.asarray(graspjax.weight_wrench(OBJ))

# tolerances, float64 unless named [N, N m]
_RTOL_F_CLARABEL = 1e-8  # F* against Clarabel's optimum (tolerances 1e-13)
_RTOL_F_FORCES = 2e-5  # f* against Clarabel's forces, relative to their largest (Clarabel's f is ~1e-6 accurate)
_ATOL_CHECK_N = 1e-9  # equilibrium and cones of f* against the Clarabel reference
_ATOL_PRIMAL_N = 1e-12  # the KKT check: equilibrium and cones
_ATOL_DUAL = 1e-10  # ... dual feasibility, and the duality gap relative to F
_RTOL_SAME = 1e-12  # F = ‖fn‖, and batched, looped and vmapped solves
_RTOL_F32 = 1e-5  # float32 F* against float64


def cylinder_grasp(rng, nc):
    coords = np.stack([rng.uniform(-0.06, 0.06, nc), rng.uniform(-np.pi, np.pi, nc)], -1)
    p, R = graspjax.surface_frame(OBJ, coords)
    return np.asarray(graspjax.grasp_matrix(p, None, OBJ.position, frames=R))


@pytest.fixture(scope="module")
def grasps():
    rng = np.random.default_rng(7)
    return {nc: [cylinder_grasp(rng, nc) for _ in range(6)] for nc in (3, 5, 6)}


def test_optimum_matches_clarabel_or_both_say_infeasible(grasps):
    n_optimal = n_infeasible = 0
    for nc, Gs in grasps.items():
        res = solve(np.stack(Gs), W_EXT, 0.8)
        for k, G in enumerate(Gs):
            status, F_ref, f_ref = reference(G, W_EXT, 0.8)
            if status.startswith("optimal"):
                n_optimal += 1
                assert int(res.status[k]) == GFOStatus.CONVERGED
                # f*: Clarabel's own forces are accurate to ~1e-6 here; exactness is certified below
                np.testing.assert_allclose(np.asarray(res.f[k]), f_ref, rtol=0, atol=_RTOL_F_FORCES * np.abs(f_ref).max())
                assert abs(float(res.F[k]) - F_ref) <= _RTOL_F_CLARABEL * F_ref
                f = np.asarray(res.f[k])
                np.testing.assert_allclose(G @ f, -W_EXT, atol=_ATOL_CHECK_N)  # equilibrium, eq. 2.27
                fb = f.reshape(nc, 3)
                assert np.all(np.hypot(fb[:, 1], fb[:, 2]) <= 0.8 * fb[:, 0] + _ATOL_CHECK_N)  # cones, eq. 2.25
                np.testing.assert_allclose(float(res.F[k]), np.linalg.norm(fb[:, 0]), rtol=_RTOL_SAME)
            else:
                assert status == "infeasible"
                n_infeasible += 1
                assert int(res.status[k]) == GFOStatus.INFEASIBLE
                assert bool(jnp.all(jnp.isnan(res.f[k])))  # never a plausible force
    assert n_optimal >= 5 and n_infeasible >= 1  # both branches exercised


def test_returned_forces_and_multipliers_certify_optimality(grasps):
    """Primal feasibility, dual feasibility of (y, z) and a zero duality gap, checked in numpy.

    Dual of min t: z_0 = (1, v) ∈ Q^{nc+1} with v_i = (G_iᵀy)_n - μ z_i0, friction duals
    z_i = ((G_iᵀy)_n ... ) ∈ Q³ with z_i1 = (G_iᵀy)_t, z_i2 = (G_iᵀy)_o; dual value w_extᵀy.
    """
    mu = 0.8
    for nc, Gs in grasps.items():
        res = solve(np.stack(Gs), W_EXT, mu)
        for k, G in enumerate(Gs):
            if not GFOStatus.ok(int(res.status[k])):
                continue
            f = np.asarray(res.f[k]).reshape(nc, 3)
            y = np.asarray(res.eq_multipliers[k])
            z = np.asarray(res.cone_duals[k])
            Gty = (G.T @ y).reshape(nc, 3)
            np.testing.assert_allclose(G @ f.reshape(-1), -W_EXT, atol=_ATOL_PRIMAL_N)
            assert np.all(np.hypot(f[:, 1], f[:, 2]) <= mu * f[:, 0] + _ATOL_PRIMAL_N)
            np.testing.assert_allclose(z[:, 1:], Gty[:, 1:], atol=_ATOL_DUAL)
            assert np.all(z[:, 0] >= np.hypot(z[:, 1], z[:, 2]) - _ATOL_DUAL)
            v = Gty[:, 0] - mu * z[:, 0]
            assert np.linalg.norm(v) <= 1.0 + _ATOL_DUAL
            F = np.linalg.norm(f[:, 0])
            assert abs(F - W_EXT @ y) <= _ATOL_DUAL * F  # zero gap: f is optimal, y = ∂F*/∂w_ext


def test_float32_matches_the_reference(grasps):
    G = np.stack(grasps[6])
    res64 = solve(G, W_EXT, 0.8)
    res32 = solve(jnp.asarray(G, jnp.float32), jnp.asarray(W_EXT, jnp.float32), jnp.float32(0.8))
    ok = np.asarray(res64.status) == GFOStatus.CONVERGED
    assert ok.any()
    assert res32.f.dtype == jnp.float32
    # DEGENERATE in float32 = regular in float64 but ill-conditioned at float32 precision
    assert np.all(GFOStatus.ok(np.asarray(res32.status))[ok])
    np.testing.assert_allclose(np.asarray(res32.F)[ok], np.asarray(res64.F)[ok], rtol=_RTOL_F32)


def test_one_sided_grasp_is_infeasible_and_a_nan_lane_leaves_the_others_bit_identical(grasps):
    # all normals in a half-space (contacts within ±0.5 rad on one side) and little friction
    rng = np.random.default_rng(3)
    one_sided = []
    for _ in range(4):
        coords = np.stack([rng.uniform(-0.06, 0.06, 5), rng.uniform(-0.5, 0.5, 5)], -1)
        p, R = graspjax.surface_frame(OBJ, coords)
        one_sided.append(np.asarray(graspjax.grasp_matrix(p, None, OBJ.position, frames=R)))
    res = solve(np.stack(one_sided), W_EXT, 0.1)
    for k, Gk in enumerate(one_sided):
        assert reference(Gk, W_EXT, 0.1)[0] == "infeasible"
        assert int(res.status[k]) == GFOStatus.INFEASIBLE and bool(jnp.all(jnp.isnan(res.f[k])))
    G = np.stack(grasps[5])
    clean = solve(G, W_EXT, 0.8)
    G_bad = G.copy()
    G_bad[2, 0, 0] = np.nan
    dirty = solve(G_bad, W_EXT, 0.8)
    assert int(dirty.status[2]) == GFOStatus.NUMERICAL_FAILURE
    keep = np.arange(len(G)) != 2
    for a, b in zip(clean, dirty):
        np.testing.assert_array_equal(np.asarray(a)[keep], np.asarray(b)[keep])


def test_jit_vmap_and_loop_agree(grasps):
    G = np.stack(grasps[5])  # the batch of the Clarabel test: its compiled program is reused
    batched = solve(G, W_EXT, 0.8)
    looped = [solve(G[k], W_EXT, 0.8) for k in range(len(G))]  # one jitted problem at a time
    vmapped = jax.vmap(solve, in_axes=(0, None, None))(G, W_EXT, 0.8)
    for k in range(len(G)):
        np.testing.assert_allclose(np.asarray(batched.F)[k], looped[k].F, rtol=_RTOL_SAME, equal_nan=True)
        np.testing.assert_allclose(np.asarray(vmapped.F)[k], looped[k].F, rtol=_RTOL_SAME, equal_nan=True)
        assert int(batched.status[k]) == int(looped[k].status)


def test_bad_input_names_the_field():
    G = np.zeros((6, 15))
    with pytest.raises(ValueError, match="^mu:"):
        graspjax.solve_gfo(G, W_EXT, 0.0)
    with pytest.raises(ValueError, match="^G:"):
        graspjax.solve_gfo(np.zeros((6, 14)), W_EXT, 0.8)
    with pytest.raises(ValueError, match="^w_ext:"):
        graspjax.solve_gfo(G, np.zeros(5), 0.8)
