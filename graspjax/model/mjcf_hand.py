"""A hand from one MJCF file: the kinematic tree, couplings, limits and collision geometry, and its FK.

The jitted kinematics of the tree are in :mod:`graspjax.model.mjcf_kinematics`, the couplings'
reading in :mod:`graspjax.model.mjcf_couplings`.

Longer than 500 lines: the loader reads the tree, the tips, the geoms and MuJoCo's collision-pair
filter (``_collision_pairs``) from one compiled model, and the pytree documents every field.

:func:`hand_from_mjcf` reads the *compiled* model (``mujoco.MjModel.from_xml_path``), so defaults,
``childclass``, ``fromto``, Euler angles and ``autolimits`` are resolved by MuJoCo itself, and builds
an :class:`MJCFHand` pytree. The conventions it expects (docs/adding-a-hand.md):

  * the hand is the subtree of one *wrist body* (default: the top-level body holding every tip);
    its frame is graspjax's wrist frame {W}. Its pose in the file and its own joints (an arm's or
    the DLR/HIT II file's six wrist slides/hinges) are replaced by the wrist pose
    w = (x, y, z, α, β, γ) of :func:`graspjax.model.kinematics.wrist_transform` (thesis eq. 2.1);
  * every joint below the wrist body is a hinge or a slide with a range (free and ball joints are
    refused); the actuated coordinates q are the joints that no coupling determines, in file order;
  * couplings: an active joint equality ``joint1 = joint2`` (MuJoCo: y - y0 = a0 + a1 (x - x0), the
    linear part of ``polycoef``; higher terms are refused), or ``joint1`` alone (locked at y0 + a0; as in
    MuJoCo, the other coefficients are then unused),
    or an active tendon equality on a fixed tendon of two joints (c_a (q_a - q_a0) + c_b (q_b - q_b0)
    = a0, the second joint of the tendon being the dependent one). Each gives q_dep = c0 + c1 q_indep;
    chains are resolved, so qpos_hand = coupling_offset + coupling_matrix q;
  * one *tip* per finger: a site (default: the sites named ``<finger>_tip``) or a body; the fingertip
    radius is that of a collision sphere on the tip's body centred at the tip (or a capsule whose outer
    end-cap centre, the end farther from the body origin, is the tip), else 0 (a point fingertip);
  * collision geoms (contype or conaffinity non-zero) are spheres, capsules, boxes or cylinders; a
    mesh is refused unless ``approximate_meshes=True`` (then its bounding capsule, with a warning).

"""

from __future__ import annotations

import dataclasses
import pathlib
import warnings
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from graspjax._pytree import pytree_dataclass
from graspjax.model.mjcf_couplings import _name, read_couplings

__all__ = ["GEOM_TYPES", "MJCFHand", "hand_from_mjcf"]

GEOM_TYPES = ("sphere", "capsule", "cylinder", "box")
_GEOM_TYPE_NAMES = {
    int(mujoco.mjtGeom.mjGEOM_SPHERE): "sphere",
    int(mujoco.mjtGeom.mjGEOM_CAPSULE): "capsule",
    int(mujoco.mjtGeom.mjGEOM_CYLINDER): "cylinder",
    int(mujoco.mjtGeom.mjGEOM_BOX): "box",
}
_HINGE, _SLIDE = int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)
_JOINT_TYPE_NAMES = {
    int(mujoco.mjtJoint.mjJNT_FREE): "free",
    int(mujoco.mjtJoint.mjJNT_BALL): "ball",
}
_TIP_MATCH_TOL = 1e-9  # m: a tip geom's centre (or capsule end centre) must be the tip point to this


def _static(**kw):
    return dataclasses.field(metadata={"static": True}, **kw)


@pytree_dataclass
@dataclasses.dataclass(frozen=True)
class MJCFHand:
    """A hand's kinematic tree read from an MJCF file (build it with :func:`hand_from_mjcf`).

    Array fields are pytree leaves (traceable, differentiable); the tree's structure and every name
    is static. nb bodies (index 0 is the wrist body), nj joints below the wrist, na actuated joints,
    nt tips (one per finger), ng collision geoms:

    ====================== ============== ===================================================
    field                  shape          meaning
    ====================== ============== ===================================================
    body_pos               (nb, 3)        body origin in its parent's frame at qpos0 [m] (row 0 unused)
    body_R                 (nb, 3, 3)     body orientation in its parent's frame (row 0 unused)
    body_mass              (nb,)          body masses from the compiled model [kg]
    joint_axis             (nj, 3)        joint axis in its body's frame (unit)
    joint_pos              (nj, 3)        joint anchor in its body's frame [m]
    joint_qpos0            (nj,)          MuJoCo's qpos0 (the joint's ``ref``) [rad or m]
    joint_min, joint_max   (nj,)          every joint's range [rad or m]
    coupling_offset        (nj,)          qpos_hand = coupling_offset + coupling_matrix q
    coupling_matrix        (nj, na)       (identity columns for the actuated joints)
    q_min, q_max           (na,)          limits of the actuated joints
    tip_pos                (nt, 3)        tip point in its body's frame [m]
    tip_R                  (nt, 3, 3)     tip frame in its body's frame (the site's; identity for a body)
    fingertip_radius       (nt,)          radius of the tip sphere centred at the tip [m] (0: a point)
    geom_pos               (ng, 3)        collision geom centre in its body's frame [m]
    geom_R                 (ng, 3, 3)     collision geom orientation in its body's frame
    geom_size              (ng, 3)        MuJoCo sizes: sphere (r), capsule/cylinder (r, half length
                                          along local z), box (half extents); unused entries 0
    ====================== ============== ===================================================

    Static metadata: ``finger_names`` (nt), ``tip_names`` and ``tip_kinds`` ("site"/"body"),
    ``body_names``, ``body_ids`` (MuJoCo ids in the file), ``body_parent`` (index into the bodies, -1 for the wrist), ``joint_names``,
    ``joint_body``, ``joint_types`` ("hinge"/"slide"), ``actuated`` (indices into the joints of the
    na actuated ones), ``couplings`` ((dependent, independent or "", c0, c1) as read from the file),
    ``finger_joints`` (per finger, the joints between the wrist and its tip), ``tip_body``,
    ``geom_names``, ``geom_ids``, ``geom_body``, ``geom_types``, ``geom_finger`` (the finger a geom moves with, -1
    for the palm and shared bodies), ``approximated_geoms`` (meshes replaced by bounding capsules),
    ``wrist_body``, ``wrist_joints`` (ignored), ``source``, ``tip_geom`` (per finger the index of its tip
    sphere among the geoms, the sphere on the tip's body centred at the tip; -1 for none) and
    ``geom_pairs`` (the pairs (k, l), k < l, of geom indices that MuJoCo's collision pipeline would
    test, read from the file by :func:`_collision_pairs`; graspjax.grasp.mjcf_clearance uses them).
    """

    body_pos: jax.Array
    body_R: jax.Array
    body_mass: jax.Array
    joint_axis: jax.Array
    joint_pos: jax.Array
    joint_qpos0: jax.Array
    joint_min: jax.Array
    joint_max: jax.Array
    coupling_offset: jax.Array
    coupling_matrix: jax.Array
    q_min: jax.Array
    q_max: jax.Array
    tip_pos: jax.Array
    tip_R: jax.Array
    fingertip_radius: jax.Array
    geom_pos: jax.Array
    geom_R: jax.Array
    geom_size: jax.Array
    finger_names: tuple[str, ...] = _static()
    tip_names: tuple[str, ...] = _static()
    tip_kinds: tuple[str, ...] = _static()
    tip_body: tuple[int, ...] = _static()
    body_names: tuple[str, ...] = _static()
    body_ids: tuple[int, ...] = _static()
    body_parent: tuple[int, ...] = _static()
    joint_names: tuple[str, ...] = _static()
    joint_body: tuple[int, ...] = _static()
    joint_types: tuple[str, ...] = _static()
    actuated: tuple[int, ...] = _static()
    couplings: tuple[tuple[str, str, float, float], ...] = _static()
    finger_joints: tuple[tuple[str, ...], ...] = _static()
    geom_names: tuple[str, ...] = _static()
    geom_ids: tuple[int, ...] = _static()
    geom_body: tuple[int, ...] = _static()
    geom_types: tuple[str, ...] = _static()
    geom_finger: tuple[int, ...] = _static()
    approximated_geoms: tuple[str, ...] = _static()
    wrist_body: str = _static()
    wrist_joints: tuple[str, ...] = _static()
    source: str = _static()
    tip_geom: tuple[int, ...] = _static()
    geom_pairs: tuple[tuple[int, int], ...] = _static()

    @property
    def n_fingers(self) -> int:
        return len(self.finger_names)

    @property
    def n_q(self) -> int:
        """Number of actuated joints (the length of q)."""
        return len(self.actuated)

    @property
    def actuated_joint_names(self) -> tuple[str, ...]:
        """Names of the actuated joints in the order of q."""
        return tuple(self.joint_names[j] for j in self.actuated)

    @property
    def coupled_joint_names(self) -> tuple[str, ...]:
        """Names of the joints a coupling determines (not in q)."""
        act = set(self.actuated)
        return tuple(n for j, n in enumerate(self.joint_names) if j not in act)

    @property
    def hand_mass(self) -> float:
        """Total mass of the hand's bodies [kg] (host-side)."""
        return float(np.sum(np.asarray(self.body_mass)))


# --- host-side loading --------------------------------------------------------------------------


def _quat_to_R(quat) -> np.ndarray:
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, np.asarray(quat, dtype=np.float64))
    return R.reshape(3, 3)


def _bounding_capsule(
    vertices: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, float, float]:
    """A capsule containing every vertex: axis along the principal direction of largest spread.

    Returns (centre (3,), R (3, 3) with the axis as column 2, radius, half length) in the vertices'
    frame. The radius is the largest distance from the axis line; the segment is the shortest one
    along that line for which every vertex lies within the radius of it.
    """
    v = np.asarray(vertices, dtype=np.float64)
    c = v.mean(axis=0)
    _, _, Vt = np.linalg.svd(v - c, full_matrices=True)
    u = Vt[0]
    t = (v - c) @ u
    radial = np.linalg.norm((v - c) - t[:, None] * u, axis=1)
    r = float(radial.max()) * (1 + 1e-9) + 1e-12
    reach = np.sqrt(np.maximum(r * r - radial * radial, 0.0))
    hi, lo = float(np.max(t - reach)), float(np.min(t + reach))
    if hi < lo:  # the whole mesh fits in a sphere of radius r about a point of the axis
        hi = lo = 0.5 * (hi + lo)
    centre = c + 0.5 * (hi + lo) * u
    e1 = Vt[1] - (Vt[1] @ u) * u
    e1 /= np.linalg.norm(e1)
    R = np.stack([e1, np.cross(u, e1), u], axis=1)
    return centre, R, r, 0.5 * (hi - lo)


def _load_model(path) -> mujoco.MjModel:
    path = pathlib.Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such MJCF file")
    try:
        return mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:  # MuJoCo's compiler names the element and the line
        msg = " ".join(str(exc).split())
        raise ValueError(f"{path}: MuJoCo cannot compile it: {msg}") from None


def _resolve_tips(model, tip_sites, hand_root_candidates):
    """(kind, id, name) of each tip: sites (preferred) or bodies."""
    if tip_sites is None:
        tips = [("site", i, _name(model, mujoco.mjtObj.mjOBJ_SITE, i, "site")) for i in range(model.nsite)]
        tips = [t for t in tips if t[2].endswith("_tip") and len(t[2]) > 4]
        if not tips:
            raise ValueError(
                "tip_sites: no tip sites found (no site is named '<finger>_tip'); name one site per fingertip "
                "that way or pass tip_sites=(names of sites or bodies)"
            )
        return tips
    if isinstance(tip_sites, str) or len(tip_sites) == 0:
        raise ValueError(f"tip_sites: expected a non-empty sequence of site or body names, got {tip_sites!r}")
    tips = []
    for name in tip_sites:
        sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, str(name))
        bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, str(name))
        if sid >= 0:
            tips.append(("site", sid, str(name)))
        elif bid > 0:
            tips.append(("body", bid, str(name)))
        else:
            raise ValueError(f"tip_sites: no site or body named {name!r} in the file")
    if len({(k, i) for k, i, _ in tips}) != len(tips):
        raise ValueError(f"tip_sites: names a tip twice: {list(tip_sites)}")
    return tips


def _collision_pairs(model: mujoco.MjModel, wrist_id: int, bodies: Sequence[int],
                     geom_ids: Sequence[int]) -> tuple[tuple[int, int], ...]:
    """The pairs (k, l), k < l, of the hand's collision geoms (indices into ``geom_ids``) that MuJoCo's
    ``mj_collision`` would test when the wrist body moves (as graspjax moves it with the wrist pose,
    whatever joints or weld the file gives it).

    MuJoCo's filters (engine_collision_driver.c: ``filterBodyPair``, ``filterGeomPair`` and the
    ``<contact><exclude>`` signatures): contype/conaffinity compatible; not on the same weld body (a
    body without joints is welded to its parent; here the wrist body is the root of its own weld); not
    parent and child weld bodies (unless the file disables ``filterparent``); not an excluded body
    pair. Explicit ``<contact><pair>`` elements between two hand geoms are added.
    """
    weld: dict[int, int] = {}
    for b in bodies:  # parents first
        weld[b] = b if (b == wrist_id or model.body_jntnum[b] > 0) else weld[int(model.body_parentid[b])]
    weld_parent = {w: weld.get(int(model.body_parentid[w]), 0) for w in set(weld.values())}
    filter_parent = not (model.opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_FILTERPARENT))
    excluded = {int(s) for s in model.exclude_signature}
    index = {int(g): k for k, g in enumerate(geom_ids)}
    explicit = {
        tuple(sorted((index[int(g1)], index[int(g2)])))
        for g1, g2 in zip(model.pair_geom1, model.pair_geom2)
        if int(g1) in index and int(g2) in index
    }
    pairs = []
    for k in range(len(geom_ids)):
        for m in range(k + 1, len(geom_ids)):
            g1, g2 = int(geom_ids[k]), int(geom_ids[m])
            b1, b2 = int(model.geom_bodyid[g1]), int(model.geom_bodyid[g2])
            w1, w2 = weld[b1], weld[b2]
            compatible = (model.geom_contype[g1] & model.geom_conaffinity[g2]) or (
                model.geom_contype[g2] & model.geom_conaffinity[g1])
            collides = (
                compatible
                and w1 != w2
                and not (filter_parent and (w1 == weld_parent[w2] or w2 == weld_parent[w1]))
                and ((min(b1, b2) << 16) + max(b1, b2)) not in excluded
            )
            if collides or (k, m) in explicit:
                pairs.append((k, m))
    return tuple(pairs)


def hand_from_mjcf(
    path,
    *,
    tip_sites: Sequence[str] | None = None,
    finger_names: Sequence[str] | None = None,
    wrist_body: str | None = None,
    approximate_meshes: bool = False,
    dtype=None,
) -> MJCFHand:
    """Build an :class:`MJCFHand` from an MJCF file (host-side; conventions in the module docstring).

    Args:
      path: the MJCF file (it may hold more than the hand: other bodies are ignored).
      tip_sites: one site or body name per finger, in the order of the fingers; default every site
        named ``<finger>_tip``, in file order.
      finger_names: names of the fingers; default the tip names without a ``_tip`` suffix.
      wrist_body: the body whose frame is the wrist frame {W}; default the top-level body (child of
        the world) that holds every tip.
      approximate_meshes: replace mesh collision geoms by their bounding capsules (with a warning)
        instead of refusing the file.
      dtype: floating dtype of the arrays (default: JAX's default float).
    Returns:
      The hand.
    Raises:
      ValueError naming the file and the element: a file MuJoCo cannot compile (it names the
      element), no tip sites, an unknown tip or wrist body, a tip outside the wrist body, a free or
      ball joint in the hand, a joint without a range, a coupling to a joint outside the hand or of
      an unsupported form, a joint coupled twice or in a cycle, a mesh (or plane, ellipsoid, ...)
      collision geom.
    """
    model = _load_model(path)
    src = str(path)
    tips = _resolve_tips(model, tip_sites, None)
    tip_body_ids = [int(model.site_bodyid[i]) if k == "site" else int(i) for k, i, _ in tips]

    def ancestors(
        b: int,
    ) -> list[int]:  # b, its parent, ..., up to (not including) the world
        out = []
        while b > 0:
            out.append(int(b))
            b = int(model.body_parentid[b])
        return out

    # --- the wrist body and the hand's bodies ---
    if wrist_body is None:
        roots = {ancestors(b)[-1] if b > 0 else 0 for b in tip_body_ids}
        if 0 in roots or len(roots) != 1:
            names = [_name(model, mujoco.mjtObj.mjOBJ_BODY, r, "body") for r in sorted(roots) if r > 0]
            raise ValueError(
                f"{src}: the tips {[t[2] for t in tips]} are not all in one top-level body "
                f"(found {names or ['the world body']}); pass wrist_body="
            )
        wrist_id = roots.pop()
    else:
        wrist_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, str(wrist_body))
        if wrist_id <= 0:
            raise ValueError(f"wrist_body: no body named {wrist_body!r} in {src}")
        for (_, _, tname), b in zip(tips, tip_body_ids):
            if wrist_id not in ancestors(b):
                raise ValueError(f"tip_sites: tip {tname!r} is not inside the wrist body {wrist_body!r}")
    bodies = [b for b in range(model.nbody) if wrist_id in ancestors(b)]  # depth-first: parents first
    index = {b: k for k, b in enumerate(bodies)}
    body_names = tuple(_name(model, mujoco.mjtObj.mjOBJ_BODY, b, "body") for b in bodies)
    body_parent = tuple(-1 if b == wrist_id else index[int(model.body_parentid[b])] for b in bodies)

    # --- joints ---
    def joint_name(j):
        return _name(model, mujoco.mjtObj.mjOBJ_JOINT, j, "joint")

    wrist_joints, joints = [], []
    for b in bodies:
        for j in range(model.body_jntadr[b], model.body_jntadr[b] + model.body_jntnum[b]):
            jt = int(model.jnt_type[j])
            if jt not in (_HINGE, _SLIDE):
                raise ValueError(
                    f"{src}: joint {joint_name(j)!r} on body {body_names[index[b]]!r} is a {_JOINT_TYPE_NAMES[jt]} joint; "
                    "a hand may only have hinge and slide joints (graspjax places the wrist itself, with the wrist pose)"
                )
            (wrist_joints if b == wrist_id else joints).append(j)
    if not joints:
        raise ValueError(f"{src}: the hand (body {body_names[0]!r} and below) has no joints")
    for j in joints:
        if not model.jnt_limited[j]:
            raise ValueError(
                f'{src}: joint {joint_name(j)!r} has no range (limit it: range="lo hi", with '
                'compiler autolimits or limited="true")'
            )
    nj = len(joints)

    # --- couplings: q_dep = c0 + c1 q_indep (indep = None: a locked joint) ---
    couplings, actuated, C, c_off = read_couplings(model, src, joints, body_names[0])

    # --- tips and fingers ---
    names = [t[2] for t in tips]
    if finger_names is None:
        finger_names = [n[:-4] if n.endswith("_tip") and len(n) > 4 else n for n in names]
    finger_names = tuple(str(f) for f in finger_names)
    if len(finger_names) != len(tips) or len(set(finger_names)) != len(finger_names):
        raise ValueError(f"finger_names: need {len(tips)} distinct names (one per tip {names}), got {finger_names}")
    tip_pos, tip_R, finger_joints = [], [], []
    for (kind, i, tname), b in zip(tips, tip_body_ids):
        if wrist_id not in ancestors(b):
            raise ValueError(f"tip_sites: tip {tname!r} is not inside the wrist body {body_names[0]!r}")
        if kind == "site":
            tip_pos.append(np.asarray(model.site_pos[i], np.float64))
            tip_R.append(_quat_to_R(model.site_quat[i]))
        else:
            tip_pos.append(np.zeros(3))
            tip_R.append(np.eye(3))
        chain = [bb for bb in reversed(ancestors(b)) if bb != wrist_id and wrist_id in ancestors(bb)]
        finger_joints.append(
            tuple(
                joint_name(j)
                for bb in chain
                for j in range(model.body_jntadr[bb], model.body_jntadr[bb] + model.body_jntnum[bb])
            )
        )
        if not finger_joints[-1]:
            raise ValueError(f"tip_sites: tip {tname!r} does not move: no joint between the wrist body and it")

    # --- collision geoms ---
    (
        geom_names,
        geom_ids,
        geom_body,
        geom_types,
        geom_pos,
        geom_R,
        geom_size,
        approximated,
    ) = [], [], [], [], [], [], [], []
    for g in range(model.ngeom):
        b = int(model.geom_bodyid[g])
        if b not in index or (model.geom_contype[g] == 0 and model.geom_conaffinity[g] == 0):
            continue
        gname = _name(model, mujoco.mjtObj.mjOBJ_GEOM, g, "geom")
        gt = int(model.geom_type[g])
        pos, R = (
            np.asarray(model.geom_pos[g], np.float64),
            _quat_to_R(model.geom_quat[g]),
        )
        size = np.asarray(model.geom_size[g], np.float64).copy()
        if gt in _GEOM_TYPE_NAMES:
            kind = _GEOM_TYPE_NAMES[gt]
            size[{"sphere": 1, "capsule": 2, "cylinder": 2, "box": 3}[kind] :] = 0.0
        elif gt == int(mujoco.mjtGeom.mjGEOM_MESH) and approximate_meshes:
            mid = int(model.geom_dataid[g])
            verts = model.mesh_vert[model.mesh_vertadr[mid] : model.mesh_vertadr[mid] + model.mesh_vertnum[mid]]
            centre, R_mesh_cap, r, half = _bounding_capsule(verts)
            pos, R = pos + R @ centre, R @ R_mesh_cap
            kind, size = "capsule", np.array([r, half, 0.0])
            approximated.append(gname)
        else:
            tname = mujoco.mjtGeom(gt).name.removeprefix("mjGEOM_").lower()
            hint = " (or pass approximate_meshes=True for bounding capsules)" if tname == "mesh" else ""
            raise ValueError(
                f"{src}: collision geom {gname!r} on body {body_names[index[b]]!r} is of type {tname}; "
                f"graspjax's clearance needs {', '.join(GEOM_TYPES)}: add primitives and set contype=conaffinity=0 on "
                f"the {tname}{hint}"
            )
        geom_names.append(gname)
        geom_ids.append(g)
        geom_body.append(index[b])
        geom_types.append(kind)
        geom_pos.append(pos)
        geom_R.append(R)
        geom_size.append(size)
    if approximated:
        warnings.warn(
            f"{src}: mesh collision geoms {approximated} replaced by their bounding capsules (approximate_meshes=True)",
            UserWarning,
            stacklevel=2,
        )

    # the finger a body moves with: the single finger whose tip it carries, with a joint on the way
    def finger_of(k: int) -> int:
        moving = any(
            model.body_jntnum[bb] > 0 for bb in ancestors(bodies[k]) if bb != wrist_id and wrist_id in ancestors(bb)
        )
        owners = [i for i, b in enumerate(tip_body_ids) if bodies[k] in ancestors(b)]
        return owners[0] if moving and len(owners) == 1 else -1

    # the fingertip radius: a collision sphere centred at the tip, or a capsule ending at it
    radius = np.zeros(len(tips))
    tip_geom = [-1] * len(tips)  # the tip sphere's index into the geoms, -1 for none
    for i, b in enumerate(tip_body_ids):
        for g, (kind, k, pos, R, size) in enumerate(zip(geom_types, geom_body, geom_pos, geom_R, geom_size)):
            if bodies[k] != b:
                continue
            if kind == "sphere" and np.linalg.norm(pos - tip_pos[i]) < _TIP_MATCH_TOL:
                radius[i] = size[0]
                tip_geom[i] = g
                break
            ends = [pos + s * size[1] * R[:, 2] for s in (-1.0, 1.0)]  # the outer end: farther from the body origin
            outer = ends[int(np.linalg.norm(ends[1]) >= np.linalg.norm(ends[0]))]
            if kind == "capsule" and np.linalg.norm(outer - tip_pos[i]) < _TIP_MATCH_TOL:
                radius[i] = size[0]
                break

    dtype = jnp.zeros(()).dtype if dtype is None else jnp.dtype(dtype)
    cast = lambda x: jnp.asarray(np.asarray(x, dtype=np.float64), dtype=dtype)
    jrange = np.asarray(model.jnt_range[joints], np.float64).reshape(nj, 2)
    return MJCFHand(
        body_pos=cast(model.body_pos[bodies]),
        body_R=cast(np.stack([_quat_to_R(model.body_quat[b]) for b in bodies])),
        body_mass=cast(model.body_mass[bodies]),
        joint_axis=cast(model.jnt_axis[joints]),
        joint_pos=cast(model.jnt_pos[joints]),
        joint_qpos0=cast([model.qpos0[model.jnt_qposadr[j]] for j in joints]),
        joint_min=cast(jrange[:, 0]),
        joint_max=cast(jrange[:, 1]),
        coupling_offset=cast(c_off),
        coupling_matrix=cast(C),
        q_min=cast(jrange[actuated, 0]),
        q_max=cast(jrange[actuated, 1]),
        tip_pos=cast(np.stack(tip_pos)),
        tip_R=cast(np.stack(tip_R)),
        fingertip_radius=cast(radius),
        geom_pos=cast(np.reshape(geom_pos, (-1, 3))),
        geom_R=cast(np.reshape(geom_R, (-1, 3, 3))),
        geom_size=cast(np.reshape(geom_size, (-1, 3))),
        finger_names=finger_names,
        tip_names=tuple(names),
        tip_kinds=tuple(t[0] for t in tips),
        tip_body=tuple(index[b] for b in tip_body_ids),
        body_names=body_names,
        body_ids=tuple(bodies),
        body_parent=body_parent,
        joint_names=tuple(joint_name(j) for j in joints),
        joint_body=tuple(index[int(model.jnt_bodyid[j])] for j in joints),
        joint_types=tuple("hinge" if model.jnt_type[j] == _HINGE else "slide" for j in joints),
        actuated=tuple(actuated),
        couplings=tuple(couplings),
        finger_joints=tuple(finger_joints),
        geom_names=tuple(geom_names),
        geom_ids=tuple(geom_ids),
        geom_body=tuple(geom_body),
        geom_types=tuple(geom_types),
        geom_finger=tuple(finger_of(k) for k in geom_body),
        approximated_geoms=tuple(approximated),
        wrist_body=body_names[0],
        wrist_joints=tuple(joint_name(j) for j in wrist_joints),
        source=src,
        tip_geom=tuple(tip_geom),
        geom_pairs=_collision_pairs(model, wrist_id, bodies, geom_ids),
    )
