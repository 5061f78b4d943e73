"""MuJoCo MJCF model of the hand, generated from the same :class:`HandModel` as the JAX code.

The model (SPEC §3): a ``wrist`` body with a 6-DOF wrist (slides x, y, z, then hinges about
z, y, x, so that R = Rz(γ) Ry(β) Rx(α) as in :func:`graspjax.rotation_xyz_fixed`) carrying the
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

Open the shipped file in the viewer with ``python -m mujoco.viewer --mjcf=<path>``; the path is
``graspjax.mjcf.DEFAULT_MJCF_PATH``. Regenerate it with ``graspjax mjcf --out graspjax/assets/dlr_hit2.xml``.
"""

from __future__ import annotations

import pathlib
import xml.etree.ElementTree as ET

import mujoco
import numpy as np

from graspjax.hand_model import HandModel, dlr_hit2

__all__ = [
    "hand_mjcf",
    "write_hand_mjcf",
    "DEFAULT_MJCF_PATH",
    "WRIST_JOINTS",
    "finger_joint_names",
    "qpos_from_q",
    "LINK_BODIES",
]

DEFAULT_MJCF_PATH = pathlib.Path(__file__).parent / "assets" / "dlr_hit2.xml"
WRIST_JOINTS = ("wrist_x", "wrist_y", "wrist_z", "wrist_rz", "wrist_ry", "wrist_rx")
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
    wrist = ET.SubElement(world, "body", name="wrist", pos="0 0 0")
    palm_inertia = palm_mass / 3.0 * np.array(
        [
            np.asarray(hand.palm_half_extents)[1] ** 2 + np.asarray(hand.palm_half_extents)[2] ** 2,
            np.asarray(hand.palm_half_extents)[0] ** 2 + np.asarray(hand.palm_half_extents)[2] ** 2,
            np.asarray(hand.palm_half_extents)[0] ** 2 + np.asarray(hand.palm_half_extents)[1] ** 2,
        ]
    )
    ET.SubElement(wrist, "inertial", pos=_fmt(hand.palm_center), mass=_fmt(palm_mass), diaginertia=_fmt(palm_inertia))
    for name, axis in zip(WRIST_JOINTS[:3], np.eye(3)):
        ET.SubElement(wrist, "joint", name=name, type="slide", axis=_fmt(axis), damping="0")
    for name, axis in zip(WRIST_JOINTS[3:], np.eye(3)[::-1]):
        ET.SubElement(wrist, "joint", name=name, type="hinge", axis=_fmt(axis), damping="0")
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
            p, R = _dh_fixed(alpha[i, j], a_[i, j], theta[i, j], d_[i, j])
            if j == 0:  # the knuckle body also carries the base transform W_T_bi
                p = T_wb[i, :3, :3] @ p + T_wb[i, :3, 3]
                R = T_wb[i, :3, :3] @ R
            body = ET.SubElement(parent, "body", name=f"{finger}_{link}", pos=_fmt(p), quat=_fmt(_quat(R)))
            jq = min(j, 2)  # q3 shares the limits of q2
            ET.SubElement(body, "joint", name=names[j], type="hinge", axis="0 0 1", range=_fmt([q_min[i, jq], q_max[i, jq]]))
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
    ET.indent(root)
    return ET.tostring(root, encoding="unicode") + "\n"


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

