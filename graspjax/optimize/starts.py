"""Random restarts of the whole-grasp optimization: wrist poses that put the object between the
fingers, joint angles uniform within the limits (self-collision-free by rejection when
non-penetration is on), λ = 0 and δσ = 0; reproducible from the seed (host side, NumPy).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from graspjax.grasp.clearance import _link_palm_margin_core, _self_pair_margin_core
from graspjax.grasp.contacts import grasp_matrix
from graspjax.grasp.forces import GFOStatus, solve_gfo
from graspjax.io.config import SweepConfig
from graspjax.model.kinematics import (
    fingertip_positions,
)
from graspjax.model.mjcf_hand import MJCFHand
from graspjax.model.mjcf_kinematics import palm_front
from graspjax.model.objects import Cylinder
from graspjax.model.surfaces import closest_surface_point, surface_coordinates, surface_frame
from graspjax.optimize.formulations import _split_coords
from graspjax.optimize.problem import RIM_MARGIN, GraspProblem
from graspjax.solvers.linalg import full_precision


def _angles_from_rotation(R):
    """X-Y-Z fixed angles (α, β, γ) with R = Rz(γ) Ry(β) Rx(α) (docs/model.md §2)."""
    beta = -np.arcsin(np.clip(R[..., 2, 0], -1.0, 1.0))
    alpha = np.arctan2(R[..., 2, 1], R[..., 2, 2])
    gamma = np.arctan2(R[..., 1, 0], R[..., 0, 0])
    return np.stack([alpha, beta, gamma], axis=-1)


def _random_wrists(prob: GraspProblem, cfg: SweepConfig, rng: np.random.Generator, n: int) -> np.ndarray:
    """Wrist poses that put the object in front of the palm, between the fingers.

    The palm normal (+x of {W}, where the fingers flex) points at the object centre from a
    random direction (perpendicular to the axis for a cylinder); the hand's spread axis (y of
    {W}) is the cylinder axis tilted by up to ``tilt`` (either way up), or uniform about the
    approach for other shapes; the object surface sits ``standoff`` in front of the palm and its
    centre ``reach`` along the fingers (z of {W}).
    """
    obj = prob.obj
    R_obj = np.asarray(obj.rotation, np.float64)
    centre = np.asarray(obj.position, np.float64)
    s = cfg.sweep
    if isinstance(obj, Cylinder):
        axis = R_obj[:, 1]
        e1, e2 = R_obj[:, 0], R_obj[:, 2]
        phi = rng.uniform(-np.pi, np.pi, n)
        radial = np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2  # from the centre towards the palm
        x_w = -radial
        flip = np.where(rng.random(n) < 0.5, 1.0, -1.0)
        tilt = rng.uniform(-s.tilt, s.tilt, n)
        z_dir = np.cross(x_w, axis)
        y_w = flip[:, None] * (np.cos(tilt)[:, None] * axis + np.sin(tilt)[:, None] * z_dir)
        size = float(obj.radius)
    else:
        v = rng.normal(size=(n, 3))
        x_w = v / np.linalg.norm(v, axis=1, keepdims=True)
        u = rng.normal(size=(n, 3))
        u -= np.sum(u * x_w, axis=1, keepdims=True) * x_w
        y_w = u / np.linalg.norm(u, axis=1, keepdims=True)
        size = float(np.max(np.asarray(getattr(obj, "radius", None) if hasattr(obj, "radius") else
                                       getattr(obj, "semi_axes", getattr(obj, "half_extents", 0.02)))))
    z_w = np.cross(x_w, y_w)
    R = np.stack([x_w, y_w, z_w], axis=-1)  # columns: the wrist axes in the world
    palm_front = _palm_front(prob.hand)
    standoff = rng.uniform(*s.standoff, n)
    reach = rng.uniform(*s.reach, n)
    spread = rng.uniform(-0.01, 0.01, n)
    p_wrist_centre = np.stack([palm_front + size + standoff, spread, reach], axis=-1)  # the centre in {W}
    p_world_wrist = centre - np.einsum("nij,nj->ni", R, p_wrist_centre)
    return np.concatenate([p_world_wrist, _angles_from_rotation(R)], axis=-1)


def _palm_front(hand) -> float:
    """[m] x of the palm's front face in {W}: the built-in hand's palm box, or a file hand's palm geoms."""
    if isinstance(hand, MJCFHand):
        return palm_front(hand)
    return float(hand.palm_center[0] + hand.palm_half_extents[0])


def initial_guesses(prob: GraspProblem, cfg: SweepConfig, n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Random restarts: (x0 (n, n_x), q0 (n, nq), wrist0 (n, 6)), reproducible from ``seed``.

    See :func:`_initial_guesses`. For "bilevel", whose objective (the exact GFO optimum F*) is
    undefined where no contact forces can balance the weight, candidates are drawn in rounds of
    4 n and the first n whose initial GFO is solvable are kept (the rest of the batch, if too
    few are found in 8 rounds, starts from unsolvable grasps and ends with status NAN).
    """
    if prob.formulation != "bilevel":
        return _initial_guesses(prob, cfg, n, seed)
    keep = [[], [], []]
    found = 0
    for k in range(8):
        x0, q0, w0 = _initial_guesses(prob, cfg, 4 * n, seed + 7919 * k)
        ok = np.asarray(_gfo_solvable(prob, jnp.asarray(x0, prob.mu.dtype)))
        for lst, arr in zip(keep, (x0, q0, w0)):
            lst.append(arr[ok])
        found += int(ok.sum())
        if found >= n:
            break
    if found < n:
        for lst, arr in zip(keep, (x0, q0, w0)):
            lst.append(arr[~ok])
    return tuple(np.concatenate(lst)[:n] for lst in keep)


@jax.jit
def _gfo_solvable(prob: GraspProblem, x0):
    def one(x):
        nc = prob.hand.n_fingers
        p_c, R_c = surface_frame(prob.obj, _split_coords(x, nc))
        G = grasp_matrix(p_c, None, prob.obj.position, frames=R_c)
        return solve_gfo(G, prob.w_ext, prob.mu).status

    return GFOStatus.ok(jax.vmap(one)(x0))


def _initial_guesses(prob: GraspProblem, cfg: SweepConfig, n: int, seed: int):
    """Random restarts: (x0 (n, n_x), q0 (n, nq), wrist0 (n, 6)), reproducible from ``seed``.

    Joint angles uniform within the limits (shrunk by 5 %), the wrist from
    :func:`_random_wrists`, λ = 0 and δσ = 0 (also per disturbance); for "surface"/"bilevel" the contact coordinates
    are those of the surface points closest to the initial fingertips; for "synergy" σ is the
    projection of the random posture onto the synergies.
    """
    hand = prob.hand
    rng = np.random.default_rng(seed)
    lo, hi = np.asarray(hand.q_min, np.float64), np.asarray(hand.q_max, np.float64)
    pad = 0.05 * (hi - lo)
    dtype = prob.mu.dtype
    if prob.non_penetration and prob.formulation != "synergy":
        q0 = _self_clear_postures(prob, rng, n, lo + pad, hi - pad)
    else:
        q0 = rng.uniform(lo + pad, hi - pad, size=(n, hand.n_q))
    wrist0 = _random_wrists(prob, cfg, rng, n)
    nc = hand.n_fingers
    if prob.formulation == "synergy":
        W = np.asarray(prob.W, np.float64)
        q_mean = np.asarray(prob.q_mean, np.float64)
        if prob.non_penetration:  # start from (projected) postures of the set the synergies came from
            spread = np.std((q0 - q_mean) @ W.T, axis=0)
            sigma = rng.normal(size=(n, W.shape[0])) * 0.5 * spread
        else:
            sigma = (q0 - q_mean) @ W.T
        q0 = q_mean + sigma @ W
        x0 = np.concatenate([np.zeros((n, W.shape[0])), sigma, wrist0], axis=1)
    elif prob.formulation == "joint":
        x0 = np.concatenate([np.zeros((n, 3 * nc)), q0, wrist0], axis=1)
    else:
        tips = np.asarray(_tips_batched(hand, jnp.asarray(q0, dtype), jnp.asarray(wrist0, dtype)))
        coords = np.array(_coords_batched(prob.obj, jnp.asarray(tips, dtype)))
        if isinstance(prob.obj, Cylinder):
            half = 0.5 * float(prob.obj.height) - float(hand.fingertip_radius) - RIM_MARGIN
            coords[..., 0] = np.clip(coords[..., 0], -half, half)
        flat = np.concatenate([coords[..., 0], coords[..., 1]], axis=1)
        lam = np.zeros((n, 3 * nc)) if prob.formulation == "surface" else np.zeros((n, 0))
        x0 = np.concatenate([lam, flat, wrist0], axis=1)
    k = prob.n_disturbances
    if k:  # λ_k = 0 (δσ_k = 0), t = the push's magnitude |m a| (a lower bound of every F(f_k))
        t0 = float(np.linalg.norm(np.asarray(prob.disturbances[0, :3], np.float64)))
        x0 = np.concatenate([x0, np.zeros((n, k * prob.n_force_params)), np.full((n, 1), t0)], axis=1)
    return x0, q0, wrist0


def _self_clear_postures(prob: GraspProblem, rng, n: int, lo, hi, margin: float = 1e-3) -> np.ndarray:
    """n joint vectors uniform in [lo, hi] whose fingers are clear of each other, of the palm and
    of the mounts by ``margin`` (rejection sampling; only ~2 % of uniform postures are). Falls
    back to the least-overlapping candidates if too few are found in 16 rounds.

    Each round draws max(64, 8 n) candidates and tests them in two stages: the closed-form capsule
    pairs (finger-finger and link-mount, which reject ~98 %), then the palm-box search for the
    survivors only, each in blocks of a power-of-two size (a few compilations serve every n). The
    accepted postures are those of testing every candidate at once with :func:`clearances` (the
    object is not involved; the wrist is at the origin).
    """
    dtype = prob.mu.dtype
    hand = prob.hand
    keep, rejected = [], []
    found = 0
    for _ in range(16):
        cand = rng.uniform(lo, hi, size=(max(64, 8 * n), hand.n_q))
        m = _padded_call(_self_pair_margin, hand, cand, _sample_block(cand.shape[0]), dtype)
        survivors = np.flatnonzero(m >= margin)
        if survivors.size:
            m[survivors] = np.minimum(m[survivors], _padded_call(
                _link_palm_margin, hand, cand[survivors], _sample_block(survivors.size), dtype))
        ok = m >= margin
        keep.append(cand[ok])
        rejected.append(cand[~ok])
        found += int(ok.sum())
        if found >= n:
            break
    q = np.concatenate(keep)
    if q.shape[0] < n:  # rare: rank the rejected candidates by their full self-clearance
        rest = np.concatenate(rejected)
        block = _sample_block(rest.shape[0])
        m_rest = np.minimum(_padded_call(_self_pair_margin, hand, rest, block, dtype),
                            _padded_call(_link_palm_margin, hand, rest, block, dtype))
        order = np.argsort(-m_rest, kind="stable")
        q = np.concatenate([q, rest[order[: n - q.shape[0]]]])
    return q[:n]


def _sample_block(k: int) -> int:
    """The block size of the start sampler's clearance tests: a power of two from 256 to 16 384, so
    that a few compiled shapes serve every restart count."""
    return int(min(16384, max(256, 1 << max(0, k - 1).bit_length())))


def _padded_call(fn, hand, q: np.ndarray, block: int, dtype) -> np.ndarray:
    """fn(hand, q) over q in blocks of ``block`` rows (the last padded by repeating its last row)."""
    out = []
    for start in range(0, q.shape[0], block):
        c = q[start:start + block]
        pad = block - c.shape[0]
        if pad:
            c = np.concatenate([c, np.repeat(c[-1:], pad, axis=0)])
        out.append(np.asarray(fn(hand, jnp.asarray(c, dtype)))[: block - pad])
    return np.concatenate(out) if out else np.zeros((0,))


@jax.jit
@full_precision


def _self_pair_margin(hand, q):
    return jax.vmap(lambda q_: _self_pair_margin_core(hand, q_))(q)


@jax.jit
@full_precision


def _link_palm_margin(hand, q):
    return jax.vmap(lambda q_: _link_palm_margin_core(hand, q_))(q)


@jax.jit
def _tips_batched(hand, q, wrist):
    return fingertip_positions(hand, q, wrist)


@jax.jit
def _coords_batched(obj, tips):
    return surface_coordinates(obj, closest_surface_point(obj, tips))
