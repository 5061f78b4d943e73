"""Synergy force model (thesis ch. 5) and postural synergies.

The force model F_s = (I - G_K^R G) K J Wᵀ, G_K^R = K Gᵀ (G K Gᵀ)⁻¹ and f = G_K^R(-w) + F_s δσ
(eqs. 5.3-5.5, docs/model.md §4) is checked against an independent NumPy transcription on random
grasps (random postures, wrists and contact normals; random stiffness: a scalar, a diagonal and a
full symmetric positive-definite K), for the library functions of graspjax.model.synergies and for
the sweep's force map of the "synergy" formulation (graspjax.optimize.formulations).
"""
import numpy as np
import pytest

import graspjax as gj
from graspjax.cli.grasp import DEFAULT_GRASP
from graspjax.io.config import SweepConfig
from graspjax.model import synergies as syn
from graspjax.optimize import formulations
from graspjax.optimize.problem import build_problem
from helpers import random_postures

HAND = gj.dlr_hit2()
CYL = gj.cylinder(0.02, 0.15, mass=0.2)

_RTOL_FORMULA = 1e-9  # float64 against the NumPy transcription, relative to the largest entry
_ATOL_BALANCE_N = 1e-9  # [N, N m] G f + w: the weight's wrench, about 2 N, balanced
_ATOL_IDENTITY = 1e-9  # G G_K^R = I
_RTOL_PINV = 1e-8  # pseudo-inverses by two routes
_ATOL_PINV = 1e-12
_ATOL_ORTHONORMAL = 1e-10  # W Wᵀ = I of the fitted synergies
_ATOL_SUBSPACE = 1e-3  # planted subspace recovered from noisy postures (noise 1e-4 rad)
_N_GRASPS = 4  # random grasps per test


def grasp():
    q, wrist = np.array(DEFAULT_GRASP["grasp"]["q"]), np.array(DEFAULT_GRASP["grasp"]["wrist"])
    p, R = gj.surface_frame(CYL, gj.model.surfaces.surface_coordinates(CYL, gj.fingertip_positions(HAND, q, wrist)))
    G = np.asarray(gj.grasp_matrix(p, None, CYL.position, frames=R))
    J = np.asarray(gj.hand_jacobian(HAND, q, wrist, R, p))
    return G, J


def random_grasps(rng, n):
    """n (G, J, w_ext) of random grasps: fingertips of random postures and wrists as contact points,
    random inward normals, the hand Jacobian at the same contacts, a random external wrench."""
    qs, wrists = random_postures(HAND, rng, n)
    out = []
    for q, wrist in zip(qs, wrists):
        p = np.asarray(gj.fingertip_positions(HAND, q, wrist))
        normals = rng.normal(size=(5, 3))
        R = gj.contact_frames(normals / np.linalg.norm(normals, axis=1, keepdims=True))
        com = p.mean(axis=0) + 0.01 * rng.normal(size=3)
        G = np.asarray(gj.grasp_matrix(p, None, com, frames=R))
        J = np.asarray(gj.hand_jacobian(HAND, q, wrist, R, p))
        out.append((G, J, rng.normal(size=6)))
    return out


def random_stiffnesses(rng):
    """K as the three accepted forms (scalar k, diagonal, full SPD matrix) and its (15, 15) matrix."""
    k = rng.uniform(1e4, 2e5)
    diag = rng.uniform(1e4, 2e5, 15)
    A = rng.normal(size=(15, 15))
    full = 1e4 * (A @ A.T / 15 + np.eye(15))
    return [(k, k * np.eye(15)), (diag, np.diag(diag)), (full, full)]


def reference_force_model(G, J, W, K):
    """NumPy transcription of eqs. 5.3-5.5 with a (3 nc, 3 nc) stiffness matrix K:
    (G_K^R, F_s) = (K Gᵀ (G K Gᵀ)⁻¹, (I - G_K^R G) K J Wᵀ)."""
    GR = K @ G.T @ np.linalg.inv(G @ K @ G.T)
    Fs = (np.eye(G.shape[1]) - GR @ G) @ K @ J @ W.T
    return GR, Fs


def assert_close(actual, expected, what):
    np.testing.assert_allclose(actual, expected, rtol=0, atol=_RTOL_FORMULA * np.abs(expected).max(), err_msg=what)


def test_synergy_force_model_matches_the_numpy_formula_on_random_grasps(rng):
    W = np.linalg.qr(rng.normal(size=(15, 5)))[0].T  # any 5 x 15 synergy matrix with orthonormal rows
    for G, J, w in random_grasps(rng, _N_GRASPS):
        for K, Km in random_stiffnesses(rng):
            GR_ref, Fs_ref = reference_force_model(G, J, W, Km)
            # the internal forces are not trivially small: F_s has the size of K J Wᵀ
            assert np.abs(Fs_ref).max() > 1e-3 * np.abs(Km @ J @ W.T).max()
            assert_close(np.asarray(syn.k_weighted_pinv(G, K)), GR_ref, "G_K^R")
            assert_close(np.asarray(syn.synergy_force_basis(G, J, W, K)), Fs_ref, "F_s")
            GR, Fs = (np.asarray(a) for a in syn.synergy_force_terms(G, J, W, K))
            assert_close(GR, GR_ref, "G_K^R of synergy_force_terms")
            assert_close(Fs, Fs_ref, "F_s of synergy_force_terms")
            dsigma = rng.normal(size=(3, 5)) * 1e-3
            f = np.asarray(syn.synergy_forces(G, J, W, w, dsigma, K))  # batched over δσ
            f_ref = (GR_ref @ -w)[None, :] + dsigma @ Fs_ref.T
            assert f.shape == (3, 15)
            assert_close(f, f_ref, "f")
            np.testing.assert_allclose(f @ G.T, np.broadcast_to(-w, (3, 6)), atol=_ATOL_BALANCE_N)


def test_the_sweeps_synergy_force_map_is_the_same_model(rng):
    """The "synergy" formulation's forces f(w, δσ) (formulations._synergy_force_map, what the sweep
    optimizes) against the NumPy formula with the problem's own W and stiffness k (K = k I)."""
    cfg = SweepConfig().replace(problem={"formulation": "synergy", "non_penetration": False},
                                hand={"fingertip_radius": 0.0, "stiffness": 3.7e4})
    prob = build_problem(cfg)
    W, k = np.asarray(prob.W), float(prob.stiffness)
    assert W.shape == (5, 15) and k == 3.7e4
    for G, J, w in random_grasps(rng, _N_GRASPS):
        GR_ref, Fs_ref = reference_force_model(G, J, W, k * np.eye(15))
        forces = formulations._synergy_force_map(prob, G, J)
        for dsigma in [np.zeros(5), *(rng.normal(size=(2, 5)) * 1e-3)]:
            f = np.asarray(forces(w, dsigma))
            assert_close(f, GR_ref @ -w + Fs_ref @ dsigma, "sweep f(w, δσ)")
        # δσ enters linearly through F_s: the difference of two displacements isolates F_s
        e = np.eye(5)
        Fs_sweep = np.stack([np.asarray(forces(w, e[i])) - np.asarray(forces(w, 0 * e[i])) for i in range(5)], axis=1)
        assert_close(Fs_sweep, Fs_ref, "sweep F_s")


def test_synergy_forces_balance_the_weight_for_any_displacement(rng):
    G, J = grasp()
    W = np.linalg.qr(rng.normal(size=(15, 5)))[0].T  # any 5 x 15 synergy matrix
    w = np.asarray(gj.weight_wrench(CYL))
    Fs = np.asarray(syn.synergy_force_basis(G, J, W, 1e5))
    assert Fs.shape == (15, 5)
    np.testing.assert_allclose(G @ Fs, 0.0, atol=_RTOL_FORMULA * np.abs(Fs).max())  # internal forces only
    assert_close(Fs, reference_force_model(G, J, W, 1e5 * np.eye(15))[1], "F_s at the built-in grasp")
    for dsigma in rng.normal(size=(3, 5)) * 1e-3:
        f = np.asarray(syn.synergy_forces(G, J, W, w, dsigma, 1e5))
        np.testing.assert_allclose(G @ f, -w, atol=_ATOL_BALANCE_N)
    # batched over δσ
    f_b = np.asarray(syn.synergy_forces(G, J, W, w, rng.normal(size=(4, 5)), 1e5))
    assert f_b.shape == (4, 15)


def test_k_weighted_pinv_is_the_least_energy_solution(rng):
    G, _ = grasp()
    k = rng.uniform(1e4, 1e5, 15)
    GR = np.asarray(syn.k_weighted_pinv(G, k))
    np.testing.assert_allclose(G @ GR, np.eye(6), atol=_ATOL_IDENTITY)
    w = rng.normal(size=6)
    f = GR @ (-w)
    # min fᵀK⁻¹f s.t. Gf = -w, by an independent route: f = K^½ (G K^½)⁺ (-w)
    Kh = np.diag(np.sqrt(k))
    np.testing.assert_allclose(f, Kh @ np.linalg.pinv(G @ Kh) @ (-w), rtol=_RTOL_PINV, atol=_ATOL_PINV)
    # K = k I gives the Moore-Penrose pseudo-inverse
    np.testing.assert_allclose(np.asarray(syn.k_weighted_pinv(G, 1e5)), np.linalg.pinv(G), rtol=_RTOL_PINV,
                               atol=_ATOL_PINV)
    with pytest.raises(ValueError, match="^K:"):
        syn.k_weighted_pinv(G, -1.0)


def test_postural_synergies_recover_a_planted_subspace(rng):
    basis = np.linalg.qr(rng.normal(size=(15, 3)))[0].T  # 3 true synergies
    postures = 0.3 + (rng.normal(size=(400, 3)) * [1.0, 0.5, 0.2]) @ basis + 1e-4 * rng.normal(size=(400, 15))
    res = syn.postural_synergies(postures, ns=3)
    W = np.asarray(res.W)
    np.testing.assert_allclose(W @ W.T, np.eye(3), atol=_ATOL_ORTHONORMAL)
    # same subspace: projections agree
    np.testing.assert_allclose(W.T @ W, basis.T @ basis, atol=_ATOL_SUBSPACE)
    assert float(res.cumulative_variance[2]) > 0.999 and res.cumulative_variance.shape == (15,)
    with pytest.raises(ValueError, match="^ns:"):
        syn.postural_synergies(postures, ns=0)
