"""Independent checks of returned grasps in SI units (:func:`check_grasps`): forward kinematics,
the object's exact distance field, a direct sum of forces and moments (no grasp matrix), the
cones, the joint limits, the finger succession and the non-penetration clearances.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from graspjax.grasp.clearance import clearance_vector, clearances
from graspjax.model.kinematics import (
    fingertip_positions,
    rotation_xyz_fixed,
)
from graspjax.model.objects import Box
from graspjax.model.surfaces import signed_distance, surface_normal
from graspjax.optimize.formulations import _others, _safe_norm, tip_radius
from graspjax.optimize.problem import GraspProblem
from graspjax.solvers.linalg import full_precision

CHECK_TOL = 1e-6  # [m], [N], [rad]: tolerance of the independent checks


class GraspChecks(NamedTuple):
    """Independent checks of returned grasps, in SI units (batched like the grasps).

    Every field is a violation with one sign convention: the worst over the grasp, satisfied at
    <= 0 (margins: joint limits, finger order, clearance) or = 0 (errors: surface, cone,
    equilibrium), each within ``CHECK_TOL`` in its unit. ``clearance`` is minus the smallest
    clearance of links, palm and fingers (-inf when non-penetration is not checked).
    """

    joint_limits: jax.Array  # [rad] max(q_min - q, q - q_max)
    # [m] max |sd(E_i) - r|: fingertip spheres touching ∂O; for a mesh the sweep adds the contact points'
    # exact distance to the triangles beyond MESH_CONTACT_TOL (graspjax.optimize.sweep.exact_mesh_contacts)
    surface: jax.Array
    cone: jax.Array  # [N] max(|f_t| - μ f_n)
    equilibrium: jax.Array  # [N, N m] max |Σ f_i + m g|, |Σ (c_i - c_m) × f_i|
    finger_order: jax.Array  # [m] max(gap - (c_i - c_j)·y_W), gap - |c_thumb - c_k|
    clearance: jax.Array  # [m] -(min clearance of links, palm, fingers): > 0 = a penetration
    face: jax.Array  # [m] box contacts inside a face: max_i (2nd largest of |u_j| - h_j) + margin (-inf: no box)
    feasible: jax.Array  # bool: all within CHECK_TOL


def _check_one(prob: GraspProblem, q, wrist, R_world_contact, f, check_clearance: bool):
    hand, obj = prob.hand, prob.obj
    r = tip_radius(hand)
    tips = fingertip_positions(hand, q, wrist)
    lim = jnp.max(jnp.maximum(hand.q_min - q, q - hand.q_max))
    surf = jnp.max(jnp.abs(signed_distance(obj, tips) - r[:, 0]))
    n = surface_normal(obj, tips)
    c = tips + r * n
    f_world = jnp.einsum("cij,cj->ci", R_world_contact, f)
    fn = jnp.sum(f_world * n, axis=-1)
    ft = _safe_norm(f_world - fn[:, None] * n)
    cone = jnp.max(ft - prob.mu * fn)
    force = jnp.sum(f_world, axis=0) + prob.w_ext[:3]
    moment = jnp.sum(jnp.cross(c - obj.position[None, :], f_world), axis=0) + prob.w_ext[3:]
    eq = jnp.maximum(jnp.max(jnp.abs(force)), jnp.max(jnp.abs(moment)))
    y_w = rotation_xyz_fixed(wrist[3:])[:, 1]
    rows = [jnp.reshape(prob.finger_gap - (c[i] - c[j]) @ y_w, (1,)) for i, j in prob.neighbours]
    if prob.thumb >= 0:
        rows.append(prob.finger_gap - _safe_norm(_others(c, prob.thumb) - c[prob.thumb][None, :]))
    order = jnp.max(jnp.concatenate(rows)) if rows else jnp.asarray(-jnp.inf, q.dtype)
    if check_clearance:
        clear = -jnp.min(clearance_vector(clearances(hand, obj, q, wrist)))
    else:
        clear = jnp.asarray(-jnp.inf, q.dtype)
    if isinstance(obj, Box) and prob.face_contacts:
        u = (tips - obj.position[None, :]) @ obj.rotation
        e = jnp.abs(u) - obj.half_extents[None, :]
        face = jnp.max(jnp.sum(e, axis=-1) - jnp.max(e, axis=-1) - jnp.min(e, axis=-1)) + prob.face_margin
    else:
        face = jnp.asarray(-jnp.inf, q.dtype)
    feasible = (lim <= CHECK_TOL) & (surf <= CHECK_TOL) & (cone <= CHECK_TOL) & (eq <= CHECK_TOL) \
        & (order <= CHECK_TOL) & (clear <= CHECK_TOL) & (face <= CHECK_TOL)
    feasible &= jnp.all(jnp.isfinite(f)) & jnp.all(jnp.isfinite(q)) & jnp.all(jnp.isfinite(wrist))
    return GraspChecks(lim, surf, cone, eq, order, clear, face, feasible)


@full_precision
def check_grasps(prob: GraspProblem, q, wrist, R_world_contact, f, *, check_clearance: bool | None = None) -> GraspChecks:
    """Re-check grasps from (q, wrist, contact frames, contact forces) alone, in SI units.

    Independent of the formulation's constraint functions: the fingertips come from forward
    kinematics, contacts and normals from the object's exact distance field, the balance of
    forces and moments is summed directly (no grasp matrix). Batched over the leading axis.
    """
    check_clearance = prob.non_penetration if check_clearance is None else check_clearance
    return jax.vmap(lambda a, b, c, d: _check_one(prob, a, b, c, d, check_clearance))(q, wrist, R_world_contact, f)


# the units of the checks, for tables and summary.json (every check: a violation, <= 0 or = 0 satisfied)
CHECK_UNITS = {"joint_limits": "rad", "surface": "m", "cone": "N", "equilibrium": "N, N m", "finger_order": "m",
               "clearance": "m", "face": "m"}
