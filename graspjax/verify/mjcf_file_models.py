"""The three verification models of a hand read from an MJCF file, built on the file's edited XML
(:mod:`graspjax.verify.mjcf_file`): the grasp scene's hand (:func:`scene_root`, :func:`scene_key`),
the MJX check model's (:func:`check_model_root`, :func:`check_geom_classes`) and the physics test's
(:func:`physics_model_root`). The callers add the object: :func:`graspjax.verify.mjcf.scene_mjcf`,
:func:`graspjax.verify.mjx_model.check_model_xml`, :func:`graspjax.verify.physics_model.physics_model_xml`
(docs/adding-a-hand.md, "Verification for a file hand").
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import mujoco
import numpy as np

from graspjax.verify.mjcf_file import (
    _children,
    _find,
    _fmt,
    _hand_only,
    compile_checked,
    file_hand_tree,
    hand_qpos,
    model_name,
    place_wrist,
    remove_sections,
    section,
    tip_geoms,
)
from graspjax.verify.wrist import WRIST_JOINTS

__all__ = ["scene_root", "scene_key", "servo_joints", "check_geom_classes", "check_model_root", "physics_model_root",
           "compile_checked"]


def scene_root(hand, wrist_pose) -> tuple[ET.Element, str]:
    """(the ``<mujoco>`` element of the grasp scene's hand, the wrist body's name): the file's hand
    (actuators, couplings, visual geometry, defaults) with six wrist joints posed at ``wrist_pose``
    (module docstring); :func:`graspjax.verify.mjcf.scene_mjcf` adds the object and the keyframes."""
    tree = file_hand_tree(hand)
    root = tree.copy()
    wrist = _hand_only(tree, root)
    place_wrist(tree, wrist, "posed", wrist_pose)
    remove_sections(root, ("statistic",))
    return root, wrist.get("name")


def scene_key(model: mujoco.MjModel, hand, q, wrist) -> tuple[np.ndarray, np.ndarray]:
    """(qpos, ctrl) of a keyframe of the scene model: the wrist joints at ``wrist``, the hand's
    joints at :func:`hand_qpos` of ``q``, every position servo's target at its joint's position
    (gear × qpos; other actuators 0)."""
    qpos = model.qpos0.copy()
    wrist = np.asarray(wrist, np.float64)
    for name, value in zip(WRIST_JOINTS, wrist[[0, 1, 2, 5, 4, 3]]):
        qpos[model.joint(name).qposadr[0]] = value
    for name, value in zip(hand.joint_names, hand_qpos(hand, q)):
        qpos[model.joint(model_name(name)).qposadr[0]] = value
    ctrl = np.zeros(model.nu)
    for a in servo_joints(model):
        ctrl[a] = model.actuator_gear[a, 0] * qpos[model.jnt_qposadr[model.actuator_trnid[a, 0]]]
    return qpos, ctrl


def servo_joints(model: mujoco.MjModel) -> list[int]:
    """The actuators of ``model`` that are position servos on a joint (gain fixed kp > 0, bias affine
    -kp on the length, no activation dynamics)."""
    out = []
    for a in range(model.nu):
        if (model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT and model.actuator_dyntype[a] == mujoco.mjtDyn.mjDYN_NONE
                and model.actuator_gaintype[a] == mujoco.mjtGain.mjGAIN_FIXED
                and model.actuator_biastype[a] == mujoco.mjtBias.mjBIAS_AFFINE
                and model.actuator_gainprm[a, 0] > 0 and model.actuator_biasprm[a, 0] == 0
                and model.actuator_biasprm[a, 1] == -model.actuator_gainprm[a, 0]):
            out.append(a)
    return out


def check_geom_classes(hand) -> dict[str, tuple[str, int]]:
    """{geom name in the check model: (class, finger or -1)} of a file hand's collision geoms, the
    classes of the built-in check (:func:`graspjax.verify.mjx_model._geom_class`): "tip" (the
    fingertip geom of :func:`tip_geoms`: a sphere, or the added sphere ``gj_<finger>_tip`` where the
    fingertip is a capsule's end), "probe" (``<finger>_probe``), "link" (a geom moving with one
    finger, ``hand.geom_finger``), "palm" (every other: the palm, the wrist, bodies shared by
    fingers), "object"."""
    tips = tip_geoms(hand)
    sphere_tips = {k: i for i, t in enumerate(tips) if t is not None and t[1] == "sphere" for k in [t[0]]}
    out = {"object": ("object", -1)}
    for k, name in enumerate(hand.geom_names):
        finger = hand.geom_finger[k]
        if k in sphere_tips:
            out[model_name(name)] = ("tip", sphere_tips[k])
        else:
            out[model_name(name)] = ("link", finger) if finger >= 0 else ("palm", -1)
    for i, (finger, t) in enumerate(zip(hand.finger_names, tips)):
        if t is not None and t[1] == "capsule":
            out[f"gj_{finger}_tip"] = ("tip", i)
        out[f"{finger}_probe"] = ("probe", i)
    return out


def check_model_root(hand, *, bits, margin: str, probe_bits, r_probe=None) -> ET.Element:
    """The ``<mujoco>`` element of the MJX check model's hand (:func:`graspjax.verify.mjx_model.check_model_xml`):
    the hand alone with six wrist joints at the identity (as the built-in check model), its
    collision geoms with contype/conaffinity ``bits(name)`` and ``margin``, its visual geoms removed,
    no actuators, sensors, equalities, tendons, explicit pairs or options (kinematics and collision
    only; the file's ``<exclude>``s stay), a sphere ``gj_<finger>_tip`` of the fingertip radius at the
    tip where the fingertip is a capsule's end, and with ``r_probe`` (nt,) a probe sphere
    ``<finger>_probe`` per finger (bits ``probe_bits``). The caller adds the object."""
    tree = file_hand_tree(hand)
    root = tree.copy()
    wrist = _hand_only(tree, root)
    place_wrist(tree, wrist, "joints")
    remove_sections(root, ("actuator", "sensor", "equality", "tendon", "option", "keyframe"))
    for contact in root.findall("contact"):
        for pair in contact.findall("pair"):
            contact.remove(pair)
    # masses do not matter here; a body that kept no geom must still compile
    root.insert(0, ET.Element("compiler", boundmass="1e-6", boundinertia="1e-12"))
    parents = {c: p for p in root.iter() for c in p}
    collision = {model_name(n) for n in hand.geom_names}
    for body_name in hand.body_names:
        body = _find(root, "body", model_name(body_name))
        for geom in _children(body, ("geom",)):
            if geom.get("name") not in collision:
                parents[geom].remove(geom)
                continue
            contype, conaffinity = bits(geom.get("name"))
            geom.set("contype", str(contype))
            geom.set("conaffinity", str(conaffinity))
            geom.set("margin", margin)
            geom.set("gap", "0")
    tips = tip_geoms(hand)
    radius = np.asarray(hand.fingertip_radius, np.float64)
    for i, finger in enumerate(hand.finger_names):
        body = _find(root, "body", model_name(hand.body_names[hand.tip_body[i]]))
        pos = _fmt(np.asarray(hand.tip_pos, np.float64)[i])
        added = []
        if tips[i] is not None and tips[i][1] == "capsule":
            added.append((f"gj_{finger}_tip", radius[i], bits(f"gj_{finger}_tip")))
        if r_probe is not None:
            added.append((f"{finger}_probe", r_probe[i], probe_bits))
        for name, r, (contype, conaffinity) in added:
            ET.SubElement(body, "geom", {"name": name, "class": "main", "type": "sphere", "size": _fmt(r), "pos": pos,
                                         "quat": "1 0 0 0", "contype": str(contype), "conaffinity": str(conaffinity),
                                         "margin": margin, "gap": "0", "group": "3", "rgba": "1 0 0 0.1", "mass": "0"})
    return root


def physics_model_root(hand, *, kp: float | None, default_kp: float) -> tuple[ET.Element, str]:
    """(the ``<mujoco>`` element of the physics test's hand, the wrist body's name), for
    :func:`graspjax.verify.physics_model.physics_model_xml`: the hand alone, its wrist body fixed at
    the identity (the simulation frame is the wrist frame {W}), no keyframes and sensors, and one
    position servo per actuated joint:

      * a position servo of the file on that joint (gain fixed kp > 0, bias affine -kp, gear 1, no
        activation dynamics) is kept, with its kv, forcerange and ctrlrange as in the file and its kp
        set to ``kp`` (None: the file's);
      * an actuated joint without one gets ``<position>`` ``gj_servo_<joint>``: kp = ``kp`` (None:
        ``default_kp``), no kv, the joint's range as its ctrlrange;
      * every other actuator (motors, tendon actuators, servos on coupled joints, a second servo on
        a joint) is removed: the squeeze commands the actuated joints' targets only.
    """
    tree = file_hand_tree(hand)
    m = tree.model
    root = tree.copy()
    elements = [el for section in root.findall("actuator") for el in section]  # the compiled order
    if len(elements) != m.nu:
        raise tree._mapping_error()
    index = {id(el): a for a, el in enumerate(elements)}
    wrist = _hand_only(tree, root)
    place_wrist(tree, wrist, "fixed")
    remove_sections(root, ("sensor", "keyframe"))
    actuated = [model_name(n) for n in hand.actuated_joint_names]
    kept = {}
    for a in servo_joints(m):
        j = int(m.actuator_trnid[a, 0])
        joint = model_name(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) or f"<unnamed joint {j}>")
        if joint in actuated and joint not in kept.values() and m.actuator_gear[a, 0] == 1:
            kept[a] = joint
    for acts in root.findall("actuator"):
        for el in list(acts):
            a = index.get(id(el))
            if a not in kept:
                acts.remove(el)
            elif kp is not None:
                if el.tag == "position":
                    el.set("kp", _fmt(kp))
                else:  # a general actuator: the gain and the bias on the length (kv stays)
                    gain, bias = m.actuator_gainprm[a].copy(), m.actuator_biasprm[a].copy()
                    gain[0], bias[1] = kp, -kp
                    el.set("gainprm", _fmt(gain))
                    el.set("biasprm", _fmt(bias))
    servo_section = section(root, "actuator")
    for joint in actuated:
        if joint not in kept.values():
            ET.SubElement(servo_section, "position", {"name": f"gj_servo_{joint}", "class": "main", "joint": joint,
                                                      "kp": _fmt(default_kp if kp is None else kp), "kv": "0",
                                                      "gear": "1", "ctrllimited": "true", "inheritrange": "1",
                                                      "forcelimited": "false"})
    return root, wrist.get("name")
