"""Rotations and rigid transforms shared by the hands' kinematics (docs/model.md §2): the X-Y-Z
fixed-angle rotation R = Rz(γ) Ry(β) Rx(α) of the wrist pose (thesis eq. 2.1), homogeneous
transforms, and batched matrix products at full precision on GPUs. Pure and jittable.

Both :mod:`graspjax.model.kinematics` (the built-in DLR/HIT II) and :mod:`graspjax.model.mjcf_kinematics`
(a hand from an MJCF file) build on them; the former re-exports the public names.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from graspjax._validation import as_array

__all__ = ["rotation_xyz_fixed", "wrist_transform"]


def _rot_x(a: jax.Array) -> jax.Array:
    c, s = jnp.cos(a), jnp.sin(a)
    o, z = jnp.ones_like(a), jnp.zeros_like(a)
    return jnp.stack([jnp.stack([o, z, z], -1), jnp.stack([z, c, -s], -1), jnp.stack([z, s, c], -1)], -2)


def _rot_y(a: jax.Array) -> jax.Array:
    c, s = jnp.cos(a), jnp.sin(a)
    o, z = jnp.ones_like(a), jnp.zeros_like(a)
    return jnp.stack([jnp.stack([c, z, s], -1), jnp.stack([z, o, z], -1), jnp.stack([-s, z, c], -1)], -2)


def _rot_z(a: jax.Array) -> jax.Array:
    c, s = jnp.cos(a), jnp.sin(a)
    o, z = jnp.ones_like(a), jnp.zeros_like(a)
    return jnp.stack([jnp.stack([c, -s, z], -1), jnp.stack([s, c, z], -1), jnp.stack([z, z, o], -1)], -2)


def rotation_xyz_fixed(angles: jax.Array) -> jax.Array:
    """R = Rz(γ) Ry(β) Rx(α) for X-Y-Z fixed angles (α, β, γ) (thesis §2.1.1, docs/model.md §2).

    Args:
      angles: (..., 3) [rad].
    Returns:
      (..., 3, 3) rotation matrices.
    """
    angles = as_array("angles", angles, (3,))
    return _mm(_mm(_rot_z(angles[..., 2]), _rot_y(angles[..., 1])), _rot_x(angles[..., 0]))


def _rotation_xyz_fixed_host(angles: np.ndarray) -> np.ndarray:
    """:func:`rotation_xyz_fixed` of concrete (3,) angles in NumPy float64: for host-side set-up,
    where the same few jnp operations run op by op would each compile on first use (about 0.9 s
    for a process's first object on a 2-core CPU)."""
    a, b, g = (float(v) for v in np.asarray(angles, np.float64))
    ca, sa, cb, sb, cg, sg = np.cos(a), np.sin(a), np.cos(b), np.sin(b), np.cos(g), np.sin(g)
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, ca, -sa], [0.0, sa, ca]])
    Ry = np.array([[cb, 0.0, sb], [0.0, 1.0, 0.0], [-sb, 0.0, cb]])
    Rz = np.array([[cg, -sg, 0.0], [sg, cg, 0.0], [0.0, 0.0, 1.0]])
    return Rz @ Ry @ Rx


def _homogeneous(R: jax.Array, p: jax.Array) -> jax.Array:
    top = jnp.concatenate([R, p[..., :, None]], axis=-1)
    bottom = jnp.broadcast_to(jnp.array([0.0, 0.0, 0.0, 1.0], dtype=R.dtype), top.shape[:-2] + (1, 4))
    return jnp.concatenate([top, bottom], axis=-2)


def wrist_transform(wrist: jax.Array) -> jax.Array:
    """T_world_wrist from the wrist pose w = (x, y, z, α, β, γ) (thesis eq. 2.1, N_T_W).

    Args:
      wrist: (..., 6), position [m] and X-Y-Z fixed angles [rad].
    Returns:
      (..., 4, 4) homogeneous transform of {W} in {N}.
    """
    wrist = as_array("wrist", wrist, (6,))
    return _homogeneous(rotation_xyz_fixed(wrist[..., 3:]), wrist[..., :3])


def _mm(A: jax.Array, B: jax.Array) -> jax.Array:
    """Matrix product of small stacked matrices as fused multiply-adds (XLA:CPU runs tiny
    batched ``dot_general``s slowly; this is about 2x faster there and the same on GPU)."""
    return jnp.sum(A[..., :, :, None] * B[..., None, :, :], axis=-2)


def _mv(A: jax.Array, x: jax.Array) -> jax.Array:
    return jnp.sum(A * x[..., None, :], axis=-1)
