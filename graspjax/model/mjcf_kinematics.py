"""Jitted forward kinematics and tip Jacobians of an :class:`graspjax.model.mjcf_hand.MJCFHand`
(a hand read from one MJCF file).

They follow MuJoCo's ``mj_kinematics`` body by body (engine_core_smooth.c): a body's frame is its
parent's times (body_pos, body_quat), then each of its joints in order -- a slide translates along
its axis by qpos - qpos0, a hinge rotates about its axis through the joint anchor by qpos - qpos0.
The Jacobian is MuJoCo's ``mj_jac``: column ẑ × (p - anchor) for a hinge and ẑ for a slide (thesis
eq. 2.12 with the coupling folded in, as eq. 2.16 does for q3 = q2). All are pure, jittable and
batched over leading axes of q and wrist; the wrist pose is graspjax's (x, y, z, α, β, γ) of
:func:`graspjax.model.kinematics.wrist_transform` (thesis eq. 2.1). Conventions: docs/adding-a-hand.md.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from graspjax._validation import as_array, vectorize
from graspjax.model.rotations import _homogeneous, _mm, _mv, rotation_xyz_fixed
from graspjax.model.mjcf_hand import MJCFHand
from graspjax.solvers.linalg import full_precision

__all__ = ["body_frames", "geom_frames", "joint_positions", "tip_frames", "tip_jacobian", "tip_positions"]


def _axis_angle(axis: jax.Array, angle: jax.Array) -> jax.Array:
    """Rotations by ``angle`` (...,) about unit ``axis`` (..., 3) (Rodrigues): I + sin θ K + (1 - cos θ) K²."""
    x, y, z = axis[..., 0], axis[..., 1], axis[..., 2]
    zero = jnp.zeros_like(x)
    K = jnp.stack(
        [
            jnp.stack([zero, -z, y], -1),
            jnp.stack([z, zero, -x], -1),
            jnp.stack([-y, x, zero], -1),
        ],
        -2,
    )
    s, c = jnp.sin(angle)[..., None, None], jnp.cos(angle)[..., None, None]
    return jnp.broadcast_to(jnp.eye(3, dtype=axis.dtype), K.shape) + s * K + (1 - c) * _mm(K, K)


def _qpos_core(hand: MJCFHand, q: jax.Array) -> jax.Array:
    return hand.coupling_offset + _mv(hand.coupling_matrix, q)


def _levels(hand: MJCFHand):
    """The tree by depth (host-side, from the static metadata): per level the bodies (n,), their
    parents (n,) and joint slots (n, max joints per body) with -1 where a body has fewer joints."""
    nb = len(hand.body_names)
    depth = [0] * nb
    for b in range(1, nb):
        depth[b] = depth[hand.body_parent[b]] + 1
    per_body: list[list[int]] = [[] for _ in range(nb)]
    for j, b in enumerate(hand.joint_body):
        per_body[b].append(j)
    width = max(1, max(len(js) for js in per_body))
    levels = []
    for d in range(1, max(depth) + 1):
        bodies = [b for b in range(nb) if depth[b] == d]
        slots = np.full((len(bodies), width), -1)
        for r, b in enumerate(bodies):
            slots[r, : len(per_body[b])] = per_body[b]
        levels.append(
            (
                np.asarray(bodies),
                np.asarray([hand.body_parent[b] for b in bodies]),
                slots,
            )
        )
    return levels


def _tree_core(hand: MJCFHand, q: jax.Array, wrist: jax.Array):
    """Rotations (nb, 3, 3), origins (nb, 3) of the bodies in {N}, joint anchors and axes (nj, 3).

    MuJoCo's mj_kinematics, computed for all bodies of one depth at once (a body's joints in order).
    """
    qpos = _qpos_core(hand, q)
    nb, nj = len(hand.body_names), len(hand.joint_names)
    dt = hand.body_pos.dtype
    R_all = jnp.zeros((nb, 3, 3), dt).at[0].set(rotation_xyz_fixed(wrist[3:]))
    p_all = jnp.zeros((nb, 3), dt).at[0].set(wrist[:3])
    anchors, axes = jnp.zeros((nj, 3), dt), jnp.zeros((nj, 3), dt)
    is_hinge = np.asarray([t == "hinge" for t in hand.joint_types])
    for bodies, parents, slots in _levels(hand):
        R = _mm(R_all[parents], hand.body_R[bodies])
        p = p_all[parents] + _mv(R_all[parents], hand.body_pos[bodies])
        for k in range(slots.shape[1]):
            present = slots[:, k] >= 0
            if not present.any():
                continue
            j = np.where(present, slots[:, k], 0)
            axis_local, pos_local = hand.joint_axis[j], hand.joint_pos[j]
            disp = qpos[j] - hand.joint_qpos0[j]
            axis_world = _mv(R, axis_local)
            anchor = p + _mv(R, pos_local)
            R_hinge = _mm(R, _axis_angle(axis_local, disp))
            p_hinge = anchor - _mv(R_hinge, pos_local)
            p_slide = p + axis_world * disp[:, None]
            hinge = is_hinge[j]
            R_new = jnp.where((present & hinge)[:, None, None], R_hinge, R)
            p_new = jnp.where(
                (present & hinge)[:, None],
                p_hinge,
                jnp.where((present & ~hinge)[:, None], p_slide, p),
            )
            R, p = R_new, p_new
            anchors = anchors.at[slots[present, k]].set(anchor[present])
            axes = axes.at[slots[present, k]].set(axis_world[present])
        R_all = R_all.at[bodies].set(R)
        p_all = p_all.at[bodies].set(p)
    return R_all, p_all, anchors, axes


def _tip_core(hand: MJCFHand, q, wrist):
    Rs, ps, anchors, axes = _tree_core(hand, q, wrist)
    tb = jnp.asarray(hand.tip_body)
    R_tip = _mm(Rs[tb], hand.tip_R)
    p_tip = ps[tb] + _mv(Rs[tb], hand.tip_pos)
    return R_tip, p_tip, anchors, axes


def _check(hand: MJCFHand, q, wrist):
    if not isinstance(hand, MJCFHand):  # a wrong type, as scene_mjcf's TypeError for an unsupported object
        raise TypeError(
            f"hand: expected an MJCFHand (graspjax.model.mjcf_hand.hand_from_mjcf), got {type(hand).__name__}"
        )
    return as_array("q", q, (hand.n_q,)), as_array("wrist", wrist, (6,))


@full_precision
def joint_positions(hand: MJCFHand, q: jax.Array) -> jax.Array:
    """MuJoCo qpos of every hand joint from the actuated q, couplings applied: (..., nj)."""
    q = as_array("q", q, (hand.n_q,))
    return vectorize(lambda q_: _qpos_core(hand, q_), "(n)->(j)", q)


@full_precision
def body_frames(hand: MJCFHand, q: jax.Array, wrist: jax.Array) -> jax.Array:
    """T_world_body of every body of the hand (MuJoCo's xpos/xmat): (..., nb, 4, 4).

    Args:
      hand: the hand.
      q: (..., na) actuated joint positions [rad or m], the order of ``hand.actuated_joint_names``.
      wrist: (..., 6) wrist pose (x, y, z, α, β, γ), thesis eq. 2.1; row 0 is the wrist body, T_world_wrist.
    """
    q, wrist = _check(hand, q, wrist)
    return vectorize(
        lambda q_, w_: _homogeneous(*_tree_core(hand, q_, w_)[:2]),
        "(n),(6)->(b,4,4)",
        q,
        wrist,
    )


@full_precision
def tip_frames(hand: MJCFHand, q: jax.Array, wrist: jax.Array) -> jax.Array:
    """T_world_tip of each fingertip (the tip site's frame, MuJoCo's site_xpos/site_xmat): (..., nt, 4, 4)."""
    q, wrist = _check(hand, q, wrist)
    return vectorize(
        lambda q_, w_: _homogeneous(*_tip_core(hand, q_, w_)[:2]),
        "(n),(6)->(t,4,4)",
        q,
        wrist,
    )


@full_precision
def tip_positions(hand: MJCFHand, q: jax.Array, wrist: jax.Array) -> jax.Array:
    """Fingertip points p_world_tip (..., nt, 3) [m]: the tip sites, centres of the fingertip spheres.

    As for the built-in hand (graspjax.model.kinematics.fingertip_positions), the contact point on a
    surface with inward normal n̂ is p_tip + r n̂ with r = ``hand.fingertip_radius`` of that finger.
    """
    q, wrist = _check(hand, q, wrist)
    return vectorize(lambda q_, w_: _tip_core(hand, q_, w_)[1], "(n),(6)->(t,3)", q, wrist)


def _jacobian_core(hand: MJCFHand, q, wrist, p_world_point):
    _, p_tip, anchors, axes = _tip_core(hand, q, wrist)
    p = p_tip if p_world_point is None else p_world_point
    hinge = jnp.asarray([t == "hinge" for t in hand.joint_types])
    # the joints that move each tip: those on its body's chain below the wrist
    chain = np.zeros((hand.n_fingers, len(hand.joint_names)))
    for i, b in enumerate(hand.tip_body):
        on_path = set()
        while b > 0:
            on_path.add(b)
            b = hand.body_parent[b]
        chain[i] = [jb in on_path for jb in hand.joint_body]
    lever = p[:, None, :] - anchors[None, :, :]  # (nt, nj, 3)
    lin = jnp.where(hinge[None, :, None], jnp.cross(axes[None], lever), axes[None])  # mj_jac: ẑ × (p - anchor) | ẑ
    ang = jnp.where(hinge[None, :, None], axes[None], 0.0) * jnp.ones_like(lever)
    J = jnp.concatenate([lin, ang], axis=-1) * jnp.asarray(chain, dtype=lever.dtype)[:, :, None]  # (nt, nj, 6)
    J_act = jnp.sum(J[:, :, None, :] * hand.coupling_matrix[None, :, :, None], axis=1)  # chain rule through qpos(q)
    return jnp.swapaxes(J_act, -1, -2)  # (nt, 6, na)


@full_precision
def tip_jacobian(
    hand: MJCFHand,
    q: jax.Array,
    wrist: jax.Array,
    p_world_point: jax.Array | None = None,
) -> jax.Array:
    """Geometric Jacobian of each fingertip w.r.t. the actuated q, couplings folded in (eqs. 2.12, 2.16).

    Rows 0-2: velocity of a point fixed to the tip's body (default the tip site, MuJoCo's
    ``mj_jacSite``; else ``p_world_point``, e.g. a contact point p_tip + r n̂) in {N}; rows 3-5: the
    body's angular velocity in {N}. The wrist is fixed (its pose is not differentiated here). Finger i's
    rows are zero in the columns of joints that do not move it.

    Args:
      hand: the hand; q: (..., na); wrist: (..., 6).
      p_world_point: optional (..., nt, 3) points [m], one per tip.
    Returns:
      J: (..., nt, 6, na).
    """
    q, wrist = _check(hand, q, wrist)
    if p_world_point is None:
        return vectorize(
            lambda q_, w_: _jacobian_core(hand, q_, w_, None),
            "(n),(6)->(t,s,n)",
            q,
            wrist,
        )
    p = as_array("p_world_point", p_world_point, (hand.n_fingers, 3))
    return vectorize(
        lambda q_, w_, p_: _jacobian_core(hand, q_, w_, p_),
        "(n),(6),(t,3)->(t,s,n)",
        q,
        wrist,
        p,
    )


@full_precision
def geom_frames(hand: MJCFHand, q: jax.Array, wrist: jax.Array) -> jax.Array:
    """T_world_geom of every collision geom (MuJoCo's geom_xpos/geom_xmat): (..., ng, 4, 4).

    With ``hand.geom_size`` and ``hand.geom_types`` these are the hand's collision primitives (a
    capsule's segment runs ± size[1] along the frame's z axis).
    """
    q, wrist = _check(hand, q, wrist)

    def core(q_, w_):
        Rs, ps = _tree_core(hand, q_, w_)[:2]
        gb = jnp.asarray(hand.geom_body, dtype=jnp.int32)
        return _homogeneous(_mm(Rs[gb], hand.geom_R), ps[gb] + _mv(Rs[gb], hand.geom_pos))

    return vectorize(core, "(n),(6)->(g,4,4)", q, wrist)


def _contact_jacobian_core(hand: MJCFHand, q, wrist, R_world_contact, p_world_contact, contact):
    J6 = _jacobian_core(hand, q, wrist, p_world_contact)  # (nt, 6, na) in {N}
    v_c = jnp.einsum("tki,tkn->tin", R_world_contact, J6[:, :3, :])  # rows n̂ᵀv, t̂ᵀv, ôᵀv (eq. 2.15)
    if contact == "hard":
        blocks = v_c
    elif contact == "soft":
        w_n = jnp.einsum("tk,tkn->tn", R_world_contact[:, :, 0], J6[:, 3:, :])[:, None, :]
        blocks = jnp.concatenate([v_c, w_n], axis=1)
    else:  # frictionless
        blocks = v_c[:, :1, :]
    nt, m, na = blocks.shape
    return blocks.reshape(nt * m, na)


@full_precision
def contact_jacobian(
    hand: MJCFHand,
    q: jax.Array,
    wrist: jax.Array,
    R_world_contact: jax.Array,
    p_world_contact: jax.Array | None = None,
    contact: str = "hard",
) -> jax.Array:
    """The hand Jacobian J in contact frames (eqs. 2.12-2.20) of a hand read from a file.

    The counterpart of :func:`graspjax.model.kinematics.hand_jacobian` (same arguments, same row
    layout: per contact i the rows n̂ᵀv, t̂ᵀv, ôᵀv of the contact point's velocity, plus n̂ᵀω for
    "soft", only n̂ᵀv for "frictionless"), built from :func:`tip_jacobian`: the couplings are folded
    in, and the columns are all na actuated joints (a joint that moves two fingers fills both
    fingers' rows, so J need not be block diagonal).

    Args:
      hand: the hand; q: (..., na); wrist: (..., 6).
      R_world_contact: (..., nt, 3, 3) contact frames, columns [n̂ t̂ ô], n̂ into the object.
      p_world_contact: (..., nt, 3) contact points [m]; default p_tip + r n̂ (r the fingertip radius).
      contact: "hard", "soft" or "frictionless".
    Returns:
      J: (..., m nt, na), m = 3, 4 or 1.
    """
    q, wrist = _check(hand, q, wrist)
    R = as_array("R_world_contact", R_world_contact, (hand.n_fingers, 3, 3))
    if p_world_contact is None:

        def core(q_, w_, R_):
            p_ = _tip_core(hand, q_, w_)[1] + hand.fingertip_radius[:, None] * R_[:, :, 0]
            return _contact_jacobian_core(hand, q_, w_, R_, p_, contact)

        return vectorize(core, "(n),(6),(t,3,3)->(r,n)", q, wrist, R)
    p = as_array("p_world_contact", p_world_contact, (hand.n_fingers, 3))
    return vectorize(lambda q_, w_, R_, p_: _contact_jacobian_core(hand, q_, w_, R_, p_, contact),
                     "(n),(6),(t,3,3),(t,3)->(r,n)", q, wrist, R, p)


def palm_front(hand: MJCFHand) -> float:
    """[m] the front face (largest x, the palm normal of {W}) of the palm in the wrist frame
    (host-side): where the start sampler puts the object's surface in front of the palm. The palm is
    the largest box among the geoms that move with no finger (``geom_finger == -1``; the DLR/HIT II
    file's palm box, not its thumb mount, which reaches 4 cm further); without such a box, every
    such geom's extent along x; 0 if the hand has none."""
    q0 = jnp.asarray(0.5 * (np.asarray(hand.q_min) + np.asarray(hand.q_max)))
    T = np.asarray(geom_frames(hand, q0, jnp.zeros(6, q0.dtype)))
    size = np.asarray(hand.geom_size)
    palm = [k for k, f in enumerate(hand.geom_finger) if f == -1]
    boxes = [k for k in palm if hand.geom_types[k] == "box"]
    if boxes:
        k = max(boxes, key=lambda k: float(np.prod(size[k])))
        return float(T[k, 0, 3] + np.abs(T[k, 0, :3]) @ size[k])
    front = []
    for k in palm:
        R, p, kind = T[k, :3, :3], T[k, :3, 3], hand.geom_types[k]
        if kind == "sphere":
            front.append(p[0] + size[k, 0])
        else:  # capsule, cylinder: the axis' reach along x plus the radius
            front.append(p[0] + abs(R[0, 2]) * size[k, 1] + size[k, 0])
    return float(max(front)) if front else 0.0
