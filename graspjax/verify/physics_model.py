"""The physics test's scene, report and protocol settings, shared by both engines: the C validator
(:mod:`graspjax.verify.physics`) and the MJX one (:mod:`graspjax.verify.mjx_physics`).

The protocol is described in :mod:`graspjax.verify.physics` and docs/checks-and-physics.md. Named
protocols (``[physics] protocol``): "graspjax" (the configured object mass, the hand model's
friction μ 0.8 and 0.02 m torsional) and "dexgraspbench" (the DexGraspBench/BODex settings: object
mass 0.1 kg, μ 0.6 tangential and 0.02 torsional on every geom, elliptic cones, the same six pushes
and 5 cm / 15° thresholds); :func:`protocol_mass` and :func:`protocol_friction` read them.

SI units, radians; frames in names (``R_world_wrist``).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from typing import NamedTuple

import mujoco
import numpy as np

from graspjax.io.config import PHYSICS_PROTOCOLS, PhysicsConfig
from graspjax.model.hand import HandModel
from graspjax.model.mjcf_hand import MJCFHand
from graspjax.model.kinematics import rotation_xyz_fixed
from graspjax.verify.mjcf import add_object_assets, add_object_geoms, hand_mjcf, object_geom_attributes

__all__ = ["DIRECTIONS", "PhysicsReport", "speed_bound", "physics_model_xml", "protocol_mass", "protocol_friction",
           "resolve_engine", "check_postures", "empty_report", "world_steps"]

DIRECTIONS = ("+x", "-x", "+y", "-y", "+z", "-z")


def check_postures(hand: HandModel, q, wrist) -> tuple[np.ndarray, np.ndarray]:
    """(q (B, nq), wrist (B, 6)) as float64 arrays, one grasp promoted to a batch of one; ValueError
    naming the argument for a wrong shape or NaN/inf (host side, before anything is built)."""
    q = np.asarray(q, np.float64)
    wrist = np.asarray(wrist, np.float64)
    if q.ndim == 1:
        q, wrist = q[None], wrist[None]
    if q.ndim != 2 or q.shape[1] != hand.n_q:
        raise ValueError(f"q: expected shape (B, {hand.n_q}), got {q.shape}")
    if wrist.shape != (q.shape[0], 6):
        raise ValueError(f"wrist: expected shape ({q.shape[0]}, 6), got {wrist.shape}")
    for name, x in (("q", q), ("wrist", wrist)):
        if not np.all(np.isfinite(x)):
            raise ValueError(f"{name}: contains NaN or inf")
    return q, wrist


def empty_report(hand: HandModel, params: PhysicsConfig, timings: dict) -> "PhysicsReport":
    """The :class:`PhysicsReport` of zero grasps (empty arrays of the right shapes; nothing simulated)."""
    per_push, per_grasp = np.zeros((0, 6)), np.zeros((0,))
    internal = params.squeeze_mode == "internal"
    return PhysicsReport(per_push, per_push.copy(), per_push.astype(bool), per_grasp.astype(bool), per_grasp,
                         per_grasp.copy(), per_grasp.copy(), timings,
                         per_push.copy(), per_grasp.astype(bool), np.zeros((0, hand.n_fingers)), per_grasp.copy(),
                         np.zeros((0, 3 * hand.n_fingers)) if internal else None,
                         per_push.astype(bool) if internal else None, per_grasp.astype(bool) if internal else None)


def protocol_mass(params: PhysicsConfig, mass: float) -> float:
    """[kg] the object mass the protocol simulates: ``mass`` (the configuration's) or the named
    protocol's own (DexGraspBench: 0.1 kg)."""
    fixed = PHYSICS_PROTOCOLS[params.protocol][0]
    return float(mass if fixed is None else fixed)


def protocol_friction(params: PhysicsConfig) -> tuple[float, float, float] | None:
    """MuJoCo friction (tangential, torsional [m], rolling [m]) of every geom under the named
    protocol, or None for the hand model's own (graspjax: 0.8, 0.02, 0.0001)."""
    return PHYSICS_PROTOCOLS[params.protocol][1]


def resolve_engine(engine: str) -> str:
    """"c" or "mjx" for an ``engine`` setting. "auto" is the faster engine measured for the device:
    today "c" everywhere -- C MuJoCo's multi-threaded rollouts beat MJX on a CPU by far, and on the
    one GPU measured too (H100, 2026-12-24: the MJX validator below 3e3 world-steps/s, far slower
    than C on the host's 16 cores; docs/checks-and-physics.md, "Engines"); "mjx" must be asked for."""
    if engine == "auto":
        return "c"
    if engine not in ("c", "mjx"):
        raise ValueError(f"engine: must be 'c' (C MuJoCo), 'mjx' (MuJoCo's JAX engine) or 'auto', got {engine!r}")
    return engine


class PhysicsReport(NamedTuple):
    """Outcome of :func:`validate_grasps` (NumPy arrays, leading axis = grasp).

    Attributes:
      displacement: (B, 6) [m] movement of the object's centre at the end of each push
        (directions :data:`DIRECTIONS`), from its initial pose.
      rotation: (B, 6) [rad] rotation angle of the object at the end of each push.
      direction_ok: (B, 6) bool: displacement < max_displacement and rotation < max_rotation.
      success: (B,) bool: all six pushes held.
      squeeze_displacement: (B,) [m] movement of the object during the squeeze alone.
      initial_penetration: (B,) [m] deepest contact penetration in the initial posture (C
        MuJoCo ``mj_collision``, any pair, >= 0).
      squeeze_penetration: (B,) [m] deepest contact penetration at the end of the squeeze.
      max_speed: (B, 6) [m/s] the object's largest speed over the squeeze and each push.
      unstable: (B,) bool: the simulation diverged in the squeeze or a push -- a non-finite state,
        a speed above :func:`speed_bound` (more than the push and the servos can give it) or a
        jump of the object between two steps (MuJoCo's reset after a bad acceleration). Such a
        grasp is neither held nor dropped: its ``success`` is False and the summary counts it
        as "unstable".
      timings: dict of seconds.
      squeeze_force: (B, nf) [N] normal force of each fingertip on the object at the end of the
        squeeze, read from C MuJoCo (``mj_contactForce``; 0 for a fingertip not touching, and
        everywhere for a hand without fingertip spheres).
      squeeze_friction_use: (B,) max over the touching fingertips of |f_t| / (μ f_n) at the end of
        the squeeze (1: on the cone's edge, slipping).
      internal_force: (B, 3 nf) [N] the commanded f_int of the internal squeeze, contact frames
        (n, t, o) per finger; None for the normal squeeze.
      unresisted: (B, 6) bool: pushes for which the GFO finds no forces in the cones (internal
        squeeze; None for the normal one).
      squeeze_clipped: (B,) bool: a servo target of the internal squeeze was clipped at a joint
        limit (None for the normal squeeze).
    """

    displacement: np.ndarray
    rotation: np.ndarray
    direction_ok: np.ndarray
    success: np.ndarray
    squeeze_displacement: np.ndarray
    initial_penetration: np.ndarray
    squeeze_penetration: np.ndarray
    timings: dict
    max_speed: np.ndarray = None
    unstable: np.ndarray = None
    squeeze_force: np.ndarray = None
    squeeze_friction_use: np.ndarray = None
    internal_force: np.ndarray = None
    unresisted: np.ndarray = None
    squeeze_clipped: np.ndarray = None


def world_steps(params: PhysicsConfig, n: int) -> int:
    """World-steps of the protocol for ``n`` grasps: one squeeze and six pushes each."""
    return int(n * round(params.squeeze_time / params.timestep) + 6 * n * round(params.force_time / params.timestep))


def speed_bound(params: PhysicsConfig) -> float:
    """[m/s] the largest object speed a stable simulation can show: twice what the push alone gives
    a free object in a whole trial (force_accel x force_time), plus 1 m/s for the servos."""
    return 2.0 * params.force_accel * (params.force_time + params.squeeze_time) + 1.0


def physics_model_xml(hand: HandModel | MJCFHand, obj, mass: float, *, timestep: float = 0.002, kp: float | None = None,
                      impratio: float = 1.0, noslip_iterations: int = 0, friction=None) -> str:
    """MJCF of the validation scene (module docstring): the hand welded at the origin of the
    wrist frame, gravity off, elliptic friction cones (the optimizer's Coulomb cones, docs/model.md §4;
    MuJoCo's default pyramidal approximation lets grasps slip that the exact cone holds), the
    servo gain ``kp`` (default: the MJCF's), MuJoCo's ``impratio`` and ``noslip_iterations``
    (defaults: MuJoCo's, 1 and 0; :func:`validate_grasps` passes the ``[physics]`` table's), and a
    free body ``object`` with a geom ``object`` of the given mass. ``friction`` (tangential,
    torsional [m], rolling [m]; default None: the hand model's, 0.8 0.02 0.0001) sets every geom's,
    the object's included (:func:`protocol_friction`).

    The object's pose is set per grasp through its free joint ``object_free`` (qpos).

    A hand read from an MJCF file (:class:`MJCFHand`) gets its file (:func:`_file_physics_model_xml`):
    its own geoms, masses, joint damping and couplings, one position servo per actuated joint (the
    file's, else added; gain ``kp``, default the file's or the built-in MJCF's 2 N m/rad) and the
    same options and object.
    """
    if not (np.isfinite(mass) and mass > 0):
        raise ValueError(f"mass: must be finite and > 0, got {mass!r}")
    if isinstance(hand, MJCFHand):
        return _file_physics_model_xml(hand, obj, mass, timestep=timestep, kp=kp, impratio=impratio,
                                       noslip_iterations=noslip_iterations, friction=friction)
    root = ET.fromstring(hand_mjcf(hand, model_name="dlr_hit2_physics"))
    option = root.find("option")
    option.set("gravity", "0 0 0")
    option.set("timestep", repr(float(timestep)))
    option.set("cone", "elliptic")
    option.set("impratio", repr(float(impratio)))
    option.set("noslip_iterations", str(int(noslip_iterations)))
    if kp is not None:
        for servo in root.iter("position"):
            servo.set("kp", repr(float(kp)))
    wrist = root.find(".//body[@name='wrist']")
    for joint in list(wrist.findall("joint")):
        wrist.remove(joint)
    body, attrs = _free_object_body(root, obj)
    add_object_geoms(body, obj, dict(name="object", mass=repr(float(mass)), rgba="0.35 0.55 0.85 1", **attrs))
    return _finish(root, friction)


def _free_object_body(root, obj):
    """The object's free body at the world origin (its pose is the free joint's qpos) and the
    attributes of its geom (shape and size; the callers add mass, contact parameters)."""
    attrs = object_geom_attributes(obj)
    attrs.pop("pos"), attrs.pop("quat")
    add_object_assets(root, obj)
    body = ET.SubElement(root.find("worldbody"), "body", name="object", pos="0 0 0")
    ET.SubElement(body, "freejoint", name="object_free")
    return body, attrs


def _finish(root, friction) -> str:
    """The model's text, with ``friction`` (if given) on every geom: MuJoCo takes the larger
    friction of a pair's geoms, so all are set."""
    if friction is not None:
        value = " ".join(repr(float(v)) for v in friction)
        for geom in root.iter("geom"):
            geom.set("friction", value)
    ET.indent(root)
    return ET.tostring(root, encoding="unicode") + "\n"


# the protocol's solver settings, set explicitly for a file hand (the built-in MJCF has MuJoCo's defaults)
_FILE_OPTIONS = {"integrator": "implicitfast", "solver": "Newton", "iterations": "100", "tolerance": "1e-08"}


def _file_physics_model_xml(hand: MJCFHand, obj, mass: float, *, timestep, kp, impratio, noslip_iterations,
                            friction) -> str:
    """:func:`physics_model_xml` of a hand read from an MJCF file: the file itself
    (:func:`graspjax.verify.mjcf_file_models.physics_model_root`: the hand alone, its wrist fixed at the
    identity, one position servo per actuated joint with gain ``kp``, the couplings as the file's
    equalities), the protocol's options (those of the built-in scene, the integrator and solver
    included), and the object as for the built-in hand. So that the hand's contact parameters rule
    every hand–object contact as in the built-in scene (whose object shares its geoms' defaults),
    the object geom has a lower ``priority`` than every hand geom (MuJoCo then takes condim,
    friction, solref and solimp from the hand's geom), the least friction of the hand's collision
    geoms and contype = conaffinity = the union of their bits (it collides with every one of them)."""
    from graspjax.verify import mjcf_file_models
    from graspjax.verify.mjcf import _ACTUATOR_KP

    root, _ = mjcf_file_models.physics_model_root(hand, kp=kp, default_kp=_ACTUATOR_KP)
    root.set("model", "file_hand_physics")
    options = root.findall("option") or [ET.SubElement(root, "option")]
    for option in options:
        for attr, value in {**_FILE_OPTIONS, "gravity": "0 0 0", "timestep": repr(float(timestep)), "cone": "elliptic",
                            "impratio": repr(float(impratio)), "noslip_iterations": str(int(noslip_iterations))}.items():
            option.set(attr, value)
    original = mujoco.MjModel.from_xml_path(hand.source)
    ids = np.asarray(hand.geom_ids, dtype=int)
    bits = int(np.bitwise_or.reduce(original.geom_contype[ids] | original.geom_conaffinity[ids]))
    priority = int(np.min(original.geom_priority[ids])) - 1
    body, attrs = _free_object_body(root, obj)
    object_friction = (" ".join(repr(float(v)) for v in np.min(original.geom_friction[ids], axis=0)) if friction is None
                       else " ".join(repr(float(v)) for v in friction))
    add_object_geoms(body, obj, {"name": "object", "class": "main", "mass": repr(float(mass)), "rgba": "0.35 0.55 0.85 1",
                                 "contype": str(bits), "conaffinity": str(bits), "priority": str(priority),
                                 "friction": object_friction, "margin": "0", "gap": "0", **attrs})
    return _finish(root, friction)


def _R_world_wrist(wrist: np.ndarray) -> np.ndarray:
    import jax

    with jax.enable_x64(True):  # float64 whatever the caller's jax_enable_x64
        return np.asarray(rotation_xyz_fixed(np.asarray(wrist, np.float64)[..., 3:]), np.float64)


def _quat(R: np.ndarray) -> np.ndarray:
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(R, dtype=np.float64).reshape(9))
    return quat


def _R_world_geom(obj) -> np.ndarray:
    attrs = object_geom_attributes(obj)
    quat = np.array([float(v) for v in attrs["quat"].split()])
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, quat)
    return R.reshape(3, 3)


def _rotation_angle(quat_a: np.ndarray, quat_b: np.ndarray) -> np.ndarray:
    """Angle [rad] of the rotation between unit quaternions (..., 4)."""
    dot = np.abs(np.sum(quat_a * quat_b, axis=-1))
    return 2.0 * np.arccos(np.clip(dot, 0.0, 1.0))


def _deepest_penetration(model, data) -> float:
    mujoco.mj_forward(model, data)
    depths = [-c.dist for c in data.contact[: data.ncon]]
    return float(max([0.0] + depths))
