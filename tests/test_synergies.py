"""Synergy force model (thesis ch. 5) and postural synergies."""
import numpy as np
import pytest

import graspjax as gj
from graspjax.cli.grasp import DEFAULT_GRASP

HAND = gj.dlr_hit2()
CYL = gj.cylinder(0.02, 0.15, mass=0.2)


def grasp():
    q, wrist = np.array(DEFAULT_GRASP["grasp"]["q"]), np.array(DEFAULT_GRASP["grasp"]["wrist"])
    p, R = gj.surface_frame(CYL, gj.model.objects.surface_coordinates(CYL, gj.fingertip_positions(HAND, q, wrist)))
    G = np.asarray(gj.grasp_matrix(p, None, CYL.position, frames=R))
    J = np.asarray(gj.hand_jacobian(HAND, q, wrist, R, p))
    return G, J


def test_synergy_forces_balance_the_weight_for_any_displacement(rng):
    G, J = grasp()
    W = np.linalg.qr(rng.normal(size=(15, 5)))[0].T  # any 5 x 15 synergy matrix
    w = np.asarray(gj.weight_wrench(CYL))
    Fs = np.asarray(gj.model.synergies.synergy_force_basis(G, J, W, 1e5))
    assert Fs.shape == (15, 5)
    np.testing.assert_allclose(G @ Fs, 0.0, atol=1e-9 * np.abs(Fs).max())  # internal forces only
    for dsigma in rng.normal(size=(3, 5)) * 1e-3:
        f = np.asarray(gj.model.synergies.synergy_forces(G, J, W, w, dsigma, 1e5))
        np.testing.assert_allclose(G @ f, -w, atol=1e-10)
    # batched over δσ
    f_b = np.asarray(gj.model.synergies.synergy_forces(G, J, W, w, rng.normal(size=(4, 5)), 1e5))
    assert f_b.shape == (4, 15)


def test_k_weighted_pinv_is_the_least_energy_solution(rng):
    G, _ = grasp()
    k = rng.uniform(1e4, 1e5, 15)
    GR = np.asarray(gj.model.synergies.k_weighted_pinv(G, k))
    np.testing.assert_allclose(G @ GR, np.eye(6), atol=1e-9)
    w = rng.normal(size=6)
    f = GR @ (-w)
    # min fᵀK⁻¹f s.t. Gf = -w, by an independent route: f = K^½ (G K^½)⁺ (-w)
    Kh = np.diag(np.sqrt(k))
    np.testing.assert_allclose(f, Kh @ np.linalg.pinv(G @ Kh) @ (-w), rtol=1e-8, atol=1e-12)
    # K = k I gives the Moore-Penrose pseudo-inverse
    np.testing.assert_allclose(np.asarray(gj.model.synergies.k_weighted_pinv(G, 1e5)), np.linalg.pinv(G), rtol=1e-8, atol=1e-12)
    with pytest.raises(ValueError, match="^K:"):
        gj.model.synergies.k_weighted_pinv(G, -1.0)


def test_postural_synergies_recover_a_planted_subspace(rng):
    basis = np.linalg.qr(rng.normal(size=(15, 3)))[0].T  # 3 true synergies
    postures = 0.3 + (rng.normal(size=(400, 3)) * [1.0, 0.5, 0.2]) @ basis + 1e-4 * rng.normal(size=(400, 15))
    syn = gj.model.synergies.postural_synergies(postures, ns=3)
    W = np.asarray(syn.W)
    np.testing.assert_allclose(W @ W.T, np.eye(3), atol=1e-10)
    # same subspace: projections agree
    np.testing.assert_allclose(W.T @ W, basis.T @ basis, atol=1e-3)
    assert float(syn.cumulative_variance[2]) > 0.999 and syn.cumulative_variance.shape == (15,)
    with pytest.raises(ValueError, match="^ns:"):
        gj.model.synergies.postural_synergies(postures, ns=0)
