"""The six wrist joints of graspjax's MuJoCo models: their names and the frames that bake a wrist
pose into a model's reference configuration.

The wrist pose is w = (x, y, z, α, β, γ) with R = Rz(γ) Ry(β) Rx(α)
(:func:`graspjax.model.kinematics.rotation_xyz_fixed`); the joints are slides along x, y, z, then
hinges about z, y, x, all in the wrist body (the built-in model, :mod:`graspjax.verify.mjcf`, and a
hand from a file, :mod:`graspjax.verify.mjcf_file`).
"""

from __future__ import annotations

import numpy as np

__all__ = ["WRIST_JOINTS"]

WRIST_JOINTS = ("wrist_x", "wrist_y", "wrist_z", "wrist_rz", "wrist_ry", "wrist_rx")


def _wrist_joint_frames(wrist: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Wrist body frame and joint axes that bake the wrist pose ``wrist`` into qpos0.

    All six wrist joints sit in one body; MuJoCo applies them in order, each about its axis in
    the body's *current* frame. With the body at (p0, R0 = Rz(γ0) Ry(β0) Rx(α0)) and
    displacements dx = qpos - ref, the frame must come out as Trans(p0 + dp) Rz(γ0 + dγ)
    Ry(β0 + dβ) Rx(α0 + dα). Since Rz(γ0 + dγ) Ry(β0) Rx(α0) = R0 Rot((Ry(β0) Rx(α0))ᵀ e_z, dγ)
    and so on, the local axes are R0ᵀ e_{x,y,z} for the slides (applied before any rotation)
    and (Ry(β0) Rx(α0))ᵀ e_z, Rx(α0)ᵀ e_y, e_x for the hinges rz, ry, rx.

    Returns:
      p_world_wrist (3,), R_world_wrist (3, 3), axes (6, 3) in the order of WRIST_JOINTS.
    """
    alpha, beta, gamma = wrist[3], wrist[4], wrist[5]
    Rx, Ry, Rz = _rot(0, alpha), _rot(1, beta), _rot(2, gamma)
    R_world_wrist = Rz @ Ry @ Rx
    e = np.eye(3)
    axes = np.stack([*(R_world_wrist.T @ e[k] for k in range(3)), (Ry @ Rx).T @ e[2], Rx.T @ e[1], e[0]])
    return np.asarray(wrist[:3], dtype=np.float64), R_world_wrist, axes


def _rot(axis: int, angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    R = np.eye(3)
    R[i, i], R[i, j], R[j, i], R[j, j] = c, -s, s, c
    return R
