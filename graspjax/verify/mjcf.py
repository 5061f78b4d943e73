"""MuJoCo MJCF model of the hand, generated from the same :class:`HandModel` as the JAX code.

The model (docs/model.md §3): a ``wrist`` body with a 6-DOF wrist (slides x, y, z, then hinges about
z, y, x, so that R = Rz(γ) Ry(β) Rx(α) as in :func:`graspjax.model.kinematics.rotation_xyz_fixed`) carrying the
palm box; per finger four bodies ``{finger}_knuckle`` (joint 0, abduction), ``_proximal``
(joint 1), ``_medial`` (joint 2) and ``_distal`` (joint 3), each placed by its modified-DH row
and rotating about its body z axis; the 1:1 coupling q3 = q2 as a joint equality; capsule
collision geoms with the model's link radii; a site ``{finger}_tip`` at E; position actuators
on the 15 actuated joints. Finger bases outside the palm box are joined to it by mount
capsules (:meth:`HandModel.mount_segments`), part of the ``wrist`` body.

Geometry conventions: the proximal and medial capsules run between consecutive joint origins;
the distal capsule runs from joint 3 towards E and stops one distal radius short of it, so that
its rounded end reaches exactly E (the thesis' point fingertip is the outermost point of the
finger). With ``hand.fingertip_radius > 0`` a sphere ``{finger}_tip`` of that radius centred at
E is added (the contact point on a surface with inward normal n̂ is then E + r n̂).

:func:`scene_mjcf` builds a viewable scene of one grasp: the hand with a posture baked into its
reference configuration qpos0, the object and the contact points (see there).

Open the shipped file in the viewer with ``python -m mujoco.viewer --mjcf=<path>``; the path is
``graspjax.verify.mjcf.DEFAULT_MJCF_PATH``. Regenerate it with ``graspjax mjcf --out graspjax/assets/dlr_hit2.xml``.
"""

from __future__ import annotations

import pathlib
import xml.etree.ElementTree as ET

import mujoco
import numpy as np

from graspjax.io.files import write_text_atomic
from graspjax.model.hand import HandModel, dlr_hit2
from graspjax.model.mjcf_hand import MJCFHand
from graspjax.model.objects import Box, Cylinder, Ellipsoid, Mesh, Sphere
from graspjax.verify.mjcf_object import (  # noqa: F401 - the object's assets and geoms, re-exported
    OBJECT_MESH_ASSET,
    OBJECT_PART,
    OBJECT_VISUAL_GEOM,
    add_object_assets,
    add_object_geoms,
    is_object_geom,
    object_collision_geoms,
    object_parts,
)
from graspjax.verify.wrist import WRIST_JOINTS, _wrist_joint_frames

__all__ = [
    "hand_mjcf",
    "write_hand_mjcf",
    "DEFAULT_MJCF_PATH",
    "WRIST_JOINTS",
    "finger_joint_names",
    "qpos_from_q",
    "LINK_BODIES",
    "scene_mjcf",
    "write_scene_mjcf",
    "object_geom_attributes",
    "add_object_geoms",
    "object_parts",
    "object_collision_geoms",
    "is_object_geom",
]

DEFAULT_MJCF_PATH = pathlib.Path(__file__).parents[1] / "assets" / "dlr_hit2.xml"
LINK_BODIES = ("knuckle", "proximal", "medial", "distal")
# Knuckle bodies carry no geometry (joints 0 and 1 intersect); a small mass keeps MuJoCo happy.
_KNUCKLE_MASS = 0.005
_ACTUATOR_KP = 2.0  # N m / rad: fingertip forces of a few N on a 0.1 m lever


def _fmt(x) -> str:
    return " ".join(repr(float(v)) for v in np.atleast_1d(np.asarray(x, dtype=np.float64)))


def _quat(R: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=np.float64).reshape(9))
    return q


def _dh_fixed(alpha: float, a: float, theta: float, d: float) -> tuple[np.ndarray, np.ndarray]:
    """Position and rotation of RotX(α) TransX(a) RotZ(θ) TransZ(d) (modified DH at q = 0)."""
    ca, sa, ct, st = np.cos(alpha), np.sin(alpha), np.cos(theta), np.sin(theta)
    R = np.array([[ct, -st, 0.0], [st * ca, ct * ca, -sa], [st * sa, ct * sa, ca]])
    p = np.array([a, -sa * d, ca * d])
    return p, R


def _capsule_inertia(mass: float, radius: float, length: float) -> np.ndarray:
    """Diagonal inertia of a solid cylinder of the capsule's size, axis along local x."""
    ix = 0.5 * mass * radius**2
    iyz = mass * (3 * radius**2 + length**2) / 12.0
    return np.array([ix, iyz, iyz])


def finger_joint_names(finger: str) -> tuple[str, str, str, str]:
    """MJCF joint names of one finger: q0, q1, q2 (actuated) and q3 (coupled to q2)."""
    return tuple(f"{finger}_q{j}" for j in range(4))  # type: ignore[return-value]


def hand_mjcf(hand: HandModel | None = None, *, model_name: str = "dlr_hit2") -> str:
    """MJCF XML of the hand, generated from ``hand`` (default :func:`graspjax.dlr_hit2`).

    Returns:
      The XML text; load it with ``mujoco.MjModel.from_xml_string`` or write it with
      :func:`write_hand_mjcf` and use ``mujoco.MjModel.from_xml_path``.
    """
    hand = dlr_hit2() if hand is None else hand
    root = _hand_root(hand, model_name)
    ET.indent(root)
    return ET.tostring(root, encoding="unicode") + "\n"


def _hand_root(hand: HandModel, model_name: str, q_pose=None, wrist_pose=None) -> ET.Element:
    """The ``<mujoco>`` element of :func:`hand_mjcf`; with ``q_pose``, ``wrist_pose`` that posture is baked in.

    Without a posture the bodies sit at q = 0, w = 0 (the joint values of qpos0 are 0). With a
    posture every hinge/slide joint gets ``ref`` = its value in the posture and the joint's
    rotation/translation is folded into its body frame, so that at qpos0 the bodies are in the
    posture *and* qpos0 holds the true joint values (MuJoCo applies qpos - qpos0 to hinge and
    slide joints; MJCF reference, joint/ref). Joint ranges, actuator targets and the coupling
    equality (y - y0 = x - x0 with y0 = x0 = q2) keep their meaning.
    """
    posed = q_pose is not None
    if posed:
        qf = np.asarray(q_pose, dtype=np.float64).reshape(hand.n_fingers, 3)
        wrist_pose = np.asarray(wrist_pose, dtype=np.float64)
        p_world_wrist, R_world_wrist, wrist_axes = _wrist_joint_frames(wrist_pose)
        wrist_refs = wrist_pose[[0, 1, 2, 5, 4, 3]]  # (x, y, z, γ, β, α): the order of WRIST_JOINTS
    T_wb = np.asarray(hand.T_wrist_base, dtype=np.float64)
    alpha, a_, d_, theta = (np.asarray(x, dtype=np.float64) for x in (hand.dh_alpha, hand.dh_a, hand.dh_d, hand.dh_theta))
    q_min = np.asarray(hand.q_min, dtype=np.float64).reshape(-1, 3)
    q_max = np.asarray(hand.q_max, dtype=np.float64).reshape(-1, 3)
    radii = np.asarray(hand.link_radii, dtype=np.float64)
    masses = np.asarray(hand.link_masses, dtype=np.float64)
    r_tip = float(hand.fingertip_radius)
    palm_mass = float(hand.hand_mass) - hand.n_fingers * (float(masses.sum()) + _KNUCKLE_MASS)
    if palm_mass <= 0:
        raise ValueError("hand_mass: smaller than the sum of the link masses")

    root = ET.Element("mujoco", model=model_name)
    ET.SubElement(root, "compiler", angle="radian", autolimits="true")
    ET.SubElement(root, "option", timestep="0.002", integrator="implicitfast", gravity="0 0 -9.81")
    default = ET.SubElement(root, "default")
    ET.SubElement(default, "geom", condim="4", friction="0.8 0.02 0.0001", solref="0.004 1", rgba="0.75 0.75 0.78 1")
    ET.SubElement(default, "joint", damping="0.05", armature="0.001")
    ET.SubElement(default, "site", rgba="1 0.2 0.2 1", size="0.002")
    asset = ET.SubElement(root, "asset")
    ET.SubElement(asset, "texture", name="grid", type="2d", builtin="checker", width="256", height="256", rgb1="0.2 0.3 0.4", rgb2="0.1 0.15 0.2")
    ET.SubElement(asset, "material", name="grid", texture="grid", texrepeat="8 8", reflectance="0.1")

    world = ET.SubElement(root, "worldbody")
    ET.SubElement(world, "light", pos="0 0 1.5", dir="0 0 -1", directional="true")
    ET.SubElement(world, "geom", name="floor", type="plane", size="1 1 0.05", pos="0 0 -0.3", material="grid", contype="0", conaffinity="0")
    if posed:
        wrist = ET.SubElement(world, "body", name="wrist", pos=_fmt(p_world_wrist), quat=_fmt(_quat(R_world_wrist)))
    else:
        wrist = ET.SubElement(world, "body", name="wrist", pos="0 0 0")
    palm_inertia = palm_mass / 3.0 * np.array(
        [
            np.asarray(hand.palm_half_extents)[1] ** 2 + np.asarray(hand.palm_half_extents)[2] ** 2,
            np.asarray(hand.palm_half_extents)[0] ** 2 + np.asarray(hand.palm_half_extents)[2] ** 2,
            np.asarray(hand.palm_half_extents)[0] ** 2 + np.asarray(hand.palm_half_extents)[1] ** 2,
        ]
    )
    ET.SubElement(wrist, "inertial", pos=_fmt(hand.palm_center), mass=_fmt(palm_mass), diaginertia=_fmt(palm_inertia))
    axes = wrist_axes if posed else np.concatenate([np.eye(3), np.eye(3)[::-1]])
    for k, (name, axis) in enumerate(zip(WRIST_JOINTS, axes)):
        joint = ET.SubElement(wrist, "joint", name=name, type="slide" if k < 3 else "hinge", axis=_fmt(axis), damping="0")
        if posed:
            joint.set("ref", _fmt(wrist_refs[k]))
    ET.SubElement(wrist, "geom", name="palm", type="box", pos=_fmt(hand.palm_center), size=_fmt(hand.palm_half_extents))
    ET.SubElement(wrist, "site", name="wrist", pos="0 0 0", size="0.004")
    mounts = np.asarray(hand.mount_segments(), dtype=np.float64)
    for finger, seg in zip(hand.finger_names, mounts):
        if np.linalg.norm(seg[1] - seg[0]) > 1e-9:
            ET.SubElement(wrist, "geom", name=f"{finger}_mount", type="capsule", size=_fmt(radii[0]), fromto=_fmt(seg.reshape(6)))

    contact = ET.Element("contact")
    equality = ET.Element("equality")
    actuator = ET.Element("actuator")
    for i, finger in enumerate(hand.finger_names):
        names = finger_joint_names(finger)
        parent = wrist
        for j, link in enumerate(LINK_BODIES):
            jq = min(j, 2)  # q3 shares the value and the limits of q2
            # the joint rotates its body about the body's z axis: RotZ(q) folds into θ
            theta_ij = theta[i, j] + qf[i, jq] if posed else theta[i, j]
            p, R = _dh_fixed(alpha[i, j], a_[i, j], theta_ij, d_[i, j])
            if j == 0:  # the knuckle body also carries the base transform W_T_bi
                p = T_wb[i, :3, :3] @ p + T_wb[i, :3, 3]
                R = T_wb[i, :3, :3] @ R
            body = ET.SubElement(parent, "body", name=f"{finger}_{link}", pos=_fmt(p), quat=_fmt(_quat(R)))
            joint = ET.SubElement(body, "joint", name=names[j], type="hinge", axis="0 0 1", range=_fmt([q_min[i, jq], q_max[i, jq]]))
            if posed:
                joint.set("ref", _fmt(qf[i, jq]))
            if j == 0:
                ET.SubElement(body, "inertial", pos="0 0 0", mass=_fmt(_KNUCKLE_MASS), diaginertia="1e-7 1e-7 1e-7")
            else:
                # the link of body j runs from its origin to the origin of the next frame:
                # (a_{j+1}, 0, 0) for the proximal and medial links, and (0, d_E, 0) rotated by
                # the tip row for the distal one (E in frame 3, see kinematics).
                if j < 3:
                    end = np.array([a_[i, j + 1], 0.0, 0.0])
                else:
                    end, R_tip = _dh_fixed(alpha[i, 4], a_[i, 4], theta[i, 4], d_[i, 4])
                length = float(np.linalg.norm(end))
                u = end / length
                radius = radii[j - 1]
                cap_end = end - radius * u if j == 3 else end
                ET.SubElement(body, "inertial", pos=_fmt(0.5 * end), mass=_fmt(masses[j - 1]),
                              diaginertia=_fmt(_capsule_inertia(masses[j - 1], radius, length)),
                              quat=_fmt(_quat(np.stack([u, *_perp(u)], axis=1))))
                ET.SubElement(body, "geom", name=f"{finger}_{link}", type="capsule", size=_fmt(radius),
                              fromto=_fmt(np.concatenate([np.zeros(3), cap_end])))
                if j == 3:
                    ET.SubElement(body, "site", name=f"{finger}_tip", pos=_fmt(end), quat=_fmt(_quat(R_tip)))
                    if r_tip > 0:
                        ET.SubElement(body, "geom", name=f"{finger}_tip", type="sphere", size=_fmt(r_tip), pos=_fmt(end),
                                      rgba="0.35 0.35 0.4 1")
            parent = body
        # the proximal link is mounted on the palm: no palm-proximal contacts
        ET.SubElement(contact, "exclude", body1="wrist", body2=f"{finger}_proximal")
        ET.SubElement(equality, "joint", name=f"{finger}_coupling", joint1=names[3], joint2=names[2], polycoef="0 1 0 0 0")
        for j in range(3):
            ET.SubElement(actuator, "position", name=f"{names[j]}_servo", joint=names[j], kp=_fmt(_ACTUATOR_KP),
                          ctrlrange=_fmt([q_min[i, j], q_max[i, j]]))
    root.extend([contact, equality, actuator])
    return root


def _perp(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ref = np.array([0.0, 0.0, 1.0]) if abs(u[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    v = np.cross(ref, u)
    v /= np.linalg.norm(v)
    return v, np.cross(u, v)


def write_hand_mjcf(path, hand: HandModel | None = None, **kw) -> pathlib.Path:
    """Write :func:`hand_mjcf` to ``path`` atomically (write-then-rename) and return the path."""
    path = pathlib.Path(path)
    text = hand_mjcf(hand, **kw)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)
    return path


def qpos_from_q(model: mujoco.MjModel, hand: HandModel, q, wrist) -> np.ndarray:
    """MuJoCo ``qpos`` of a hand posture: wrist (x, y, z, γ, β, α order of the wrist joints)
    and the four joints per finger with q3 = q2.

    Args:
      model: a compiled model containing the hand's joints (names as generated here).
      hand: the hand model.
      q: (..., nq) joint angles [rad]; wrist: (..., 6) = (x, y, z, α, β, γ).
    Returns:
      (..., model.nq) float64; joints not belonging to the hand stay at ``model.qpos0``.
    """
    q = np.asarray(q, dtype=np.float64)
    wrist = np.asarray(wrist, dtype=np.float64)
    batch = np.broadcast_shapes(q.shape[:-1], wrist.shape[:-1])
    qpos = np.broadcast_to(model.qpos0, batch + (model.nq,)).copy()
    wrist_vals = [wrist[..., 0], wrist[..., 1], wrist[..., 2], wrist[..., 5], wrist[..., 4], wrist[..., 3]]
    for name, val in zip(WRIST_JOINTS, wrist_vals):
        qpos[..., model.joint(name).qposadr[0]] = val
    qf = q.reshape(q.shape[:-1] + (hand.n_fingers, 3))
    for i, finger in enumerate(hand.finger_names):
        for j, name in enumerate(finger_joint_names(finger)):
            qpos[..., model.joint(name).qposadr[0]] = qf[..., i, min(j, 2)]
    return qpos



# --- grasp scenes -------------------------------------------------------------------------------

# MuJoCo's cylinder axis is the geom's local z, graspjax's the object's local y:
# R_object_geom = RotX(-90°) maps geom z to object y.
_R_OBJECT_CYLINDER_GEOM = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
_OBJECT_RGBA = "0.35 0.55 0.85 0.55"
_CONTACT_RGBA = "0.9 0.1 0.1 1"
_CONTACT_MARKER_RADIUS = 0.003  # m
_CAMERA_EXTENT = 0.25  # m: the viewer's free camera frames about this much around the object


def _finite_vector(name: str, value, shape: tuple[int | None, ...]) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: expected a real array of shape {shape}, got {value!r}") from exc
    if arr.ndim != len(shape) or any(n is not None and n != m for n, m in zip(shape, arr.shape)):
        raise ValueError(f"{name}: expected shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: contains NaN or inf")
    return arr


def object_geom_attributes(obj) -> dict[str, str]:
    """MJCF attributes (type, size, pos, quat) of the MuJoCo primitive equal to ``obj``.

    Cylinder: type "cylinder", size (radius, height/2), its axis (MuJoCo: local z) turned onto
    the object's local y; Sphere: size radius; Box: size = half extents; Ellipsoid: size =
    semi-axes. Pose from ``obj.position`` (p_world_object) and ``obj.rotation``
    (R_world_object).
    """
    if not isinstance(obj, (Cylinder, Sphere, Box, Ellipsoid, Mesh)):
        raise TypeError(f"obj: expected a Cylinder, Sphere, Box, Ellipsoid or Mesh, got {type(obj).__name__}")
    R_world_object = np.asarray(obj.rotation, dtype=np.float64)
    p_world_object = np.asarray(obj.position, dtype=np.float64)
    if isinstance(obj, Mesh):  # the asset of add_object_assets; MuJoCo collides with its convex hull
        return dict(type="mesh", mesh=OBJECT_MESH_ASSET, pos=_fmt(p_world_object), quat=_fmt(_quat(R_world_object)))
    if isinstance(obj, Cylinder):
        kind, size = "cylinder", [float(obj.radius), 0.5 * float(obj.height)]
        R_world_geom = R_world_object @ _R_OBJECT_CYLINDER_GEOM
    elif isinstance(obj, Sphere):
        kind, size, R_world_geom = "sphere", [float(obj.radius)], R_world_object
    elif isinstance(obj, Box):
        kind, size, R_world_geom = "box", np.asarray(obj.half_extents, dtype=np.float64), R_world_object
    else:
        kind, size, R_world_geom = "ellipsoid", np.asarray(obj.semi_axes, dtype=np.float64), R_world_object
    return dict(type=kind, size=_fmt(size), pos=_fmt(p_world_object), quat=_fmt(_quat(R_world_geom)))


def scene_mjcf(
    hand: HandModel | MJCFHand,
    obj,
    q,
    wrist,
    *,
    name: str = "grasp",
    q_initial=None,
    wrist_initial=None,
    contacts=None,
) -> str:
    """MJCF scene of one grasp that opens in the MuJoCo viewer *in the grasp posture*.

    ``python -m mujoco.viewer --mjcf=best.xml`` starts at the reference configuration qpos0, not
    at a keyframe. So the posture is baked into the model: every hinge/slide joint of the hand
    gets ``ref`` = its value in the posture and the joint's rotation (translation) is folded
    into its body frame. MuJoCo applies the displacement qpos - qpos0 to hinge and slide joints
    (MJCF reference, joint/ref: "the amount of spatial transformation that the joint applies at
    runtime equals the current joint value stored in mjData.qpos minus this reference value
    stored in mjModel.qpos0"), so at qpos0 the bodies sit in the posture, ``data.qpos`` reads the
    true joint angles (:func:`qpos_from_q` of the posture), and any other qpos still gives the
    forward kinematics of graspjax. Joint ranges, the position servos (their length is qpos) and
    the 1:1 coupling equality (relative to qpos0 on both joints) keep their meaning.

    Contents besides the hand of :func:`hand_mjcf` (same parameters, same names):
      * body/geom ``object``: the object as a static MuJoCo primitive (collides with the hand),
        translucent;
      * with ``contacts``: visual-only spheres (contype = conaffinity = 0) ``{finger}_contact``
        (``contact_{k}`` when their number differs from the number of fingers);
      * equality ``wrist_hold``: a weld of the wrist to the world in its qpos0 pose, standing in
        for the arm (the wrist joints are unactuated; without it the hand falls as soon as the
        viewer runs). Switch it off with ``data.eq_active[model.equality("wrist_hold").id] = 0``;
      * keyframe ``grasp``: qpos = qpos0 and ctrl = q (the servo targets hold the posture), and
        with ``q_initial``/``wrist_initial`` a keyframe ``initial`` likewise;
      * ``<statistic center=...>`` so that the viewer's camera looks at the object.

    The viewer starts simulating with ctrl = 0, which drives the finger servos towards their
    lower limits: press Space to pause, or load a keyframe (it sets ctrl as well).

    A hand read from an MJCF file (:class:`graspjax.model.mjcf_hand.MJCFHand`) gets its file
    itself (:func:`graspjax.verify.mjcf_file_models.scene_root`: asset paths made absolute, the hand alone,
    its wrist joints replaced by six posed ones as above, its actuators and couplings kept), the
    same object, markers, weld and keyframes; its finger joints keep the file's ``ref``s (a joint
    equality's meaning depends on them), so the viewer opens with the wrist in the grasp pose and
    the fingers at the file's qpos0: load keyframe ``grasp`` (qpos from the couplings, ctrl = the
    position servos' joint targets).

    Args:
      hand: the hand model (a :class:`HandModel` or an :class:`MJCFHand`).
      obj: a Cylinder, Sphere, Box or Ellipsoid (its pose and size as in graspjax).
      q: (nq,) joint angles of the grasp [rad]; wrist: (6,) its wrist pose (x, y, z, α, β, γ).
      name: the MJCF model name.
      q_initial, wrist_initial: optional initial posture of the optimization (both or neither).
      contacts: optional (k, 3) contact points p_world_contact [m].
    Returns:
      The XML text (load with ``mujoco.MjModel.from_xml_string``; write with
      :func:`write_scene_mjcf`).
    Raises:
      ValueError naming the argument (shape, NaN/inf, only one of q_initial/wrist_initial);
      TypeError for an unsupported object.
    """
    q = _finite_vector("q", q, (hand.n_q,))
    wrist = _finite_vector("wrist", wrist, (6,))
    if (q_initial is None) != (wrist_initial is None):
        raise ValueError("q_initial, wrist_initial: give both or neither")
    if q_initial is not None:
        q_initial = _finite_vector("q_initial", q_initial, (hand.n_q,))
        wrist_initial = _finite_vector("wrist_initial", wrist_initial, (6,))
    if contacts is not None:
        contacts = _finite_vector("contacts", contacts, (None, 3))
    geom = object_geom_attributes(obj)

    keys = f"Keyframes: grasp{', initial' if q_initial is not None else ''}. "
    file_hand = isinstance(hand, MJCFHand)
    if file_hand:  # the user's file itself, the wrist posed by six joints (graspjax.verify.mjcf_file_models)
        from graspjax.verify import mjcf_file_models as file_models

        root, wrist_body = file_models.scene_root(hand, wrist)
        root.set("model", name)
        root.insert(0, ET.Comment(
            f" graspjax grasp scene of the hand in {hand.source}: the wrist body has six joints with ref = the grasp's "
            "wrist pose, the fingers open at the file's reference configuration (qpos0); load keyframe grasp for the "
            f"grasp. {keys}View: python -m mujoco.viewer --mjcf=<this file> (Space pauses). "))
    else:
        root, wrist_body = _hand_root(hand, name, q, wrist), "wrist"
        root.insert(0, ET.Comment(
            f" graspjax grasp scene: the hand's joints have ref = the grasp posture, so the model opens in it (qpos0). "
            f"{keys}View: python -m mujoco.viewer --mjcf=<this file> (Space pauses; the servos' ctrl starts at 0). "))
    add_object_assets(root, obj)
    ET.SubElement(root, "statistic", center=geom["pos"], extent=_fmt(_CAMERA_EXTENT))
    world = root.find("worldbody")
    body = ET.SubElement(world, "body", name="object", pos=geom.pop("pos"), quat=geom.pop("quat"))
    add_object_geoms(body, obj, dict(name="object", rgba=_OBJECT_RGBA, **geom))
    if contacts is not None:
        names = ([f"{f}_contact" for f in hand.finger_names] if len(contacts) == hand.n_fingers
                 else [f"contact_{k}" for k in range(len(contacts))])
        for contact_name, p_world_contact in zip(names, contacts):
            ET.SubElement(world, "geom", name=contact_name, type="sphere", size=_fmt(_CONTACT_MARKER_RADIUS),
                          pos=_fmt(p_world_contact), rgba=_CONTACT_RGBA, contype="0", conaffinity="0", group="0")
    # stiffer than the default solref 0.02 (the sag under gravity goes with its square); >= 2 timesteps
    equality = root.find("equality")
    equality = ET.SubElement(root, "equality") if equality is None else equality
    ET.SubElement(equality, "weld", name="wrist_hold", body1=wrist_body, solref="0.005 1")

    # qpos of the keyframes through the compiled model, so they follow its joint order
    xml = ET.tostring(root, encoding="unicode")
    model = file_models.compile_checked(hand, xml, "grasp scene") if file_hand else mujoco.MjModel.from_xml_string(xml)
    keyframe = ET.SubElement(root, "keyframe")
    postures = [("grasp", q, wrist)] + ([("initial", q_initial, wrist_initial)] if q_initial is not None else [])
    for key_name, q_key, wrist_key in postures:
        if file_hand:
            qpos, ctrl = file_models.scene_key(model, hand, q_key, wrist_key)
            key = ET.SubElement(keyframe, "key", name=key_name, qpos=_fmt(qpos))
            if model.nu:
                key.set("ctrl", _fmt(ctrl))
        else:
            ET.SubElement(keyframe, "key", name=key_name, qpos=_fmt(qpos_from_q(model, hand, q_key, wrist_key)), ctrl=_fmt(q_key))
    ET.indent(root)
    return ET.tostring(root, encoding="unicode") + "\n"


def write_scene_mjcf(path, hand: HandModel | MJCFHand, obj, q, wrist, **kw) -> pathlib.Path:
    """Write :func:`scene_mjcf` to ``path`` atomically (:func:`graspjax.io.files.write_text_atomic`).

    Keywords as for :func:`scene_mjcf`. Returns the path.
    """

    return write_text_atomic(path, scene_mjcf(hand, obj, q, wrist, **kw))
