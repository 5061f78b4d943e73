"""Physics validation of grasps on MuJoCo's JAX engine (MJX): the six-push protocol, batched.

The same protocol, scene and report as the C validator :func:`graspjax.verify.physics.validate_grasps`
(its module docstring and docs/checks-and-physics.md, "The physics test" and "Engines: C MuJoCo
and MJX"): palm welded, gravity off, the object a free body; the squeeze (servo targets of
:mod:`graspjax.verify.squeeze`, computed host-side as in C); then six trials of 2 s, each an
external force m × ``force_accel`` on the object's centre along ±x, ±y, ±z of the world frame;
a grasp holds when in all six the object's centre moves < ``max_displacement`` and the object
turns < ``max_rotation``; "unstable" = a non-finite state, a speed above
:func:`graspjax.verify.physics.speed_bound` or a jump of the object between two steps.

All grasps × six pushes are separate MJX worlds (``jax.vmap`` over ``mjx.Data``) and every
phase is one jitted ``lax.fori_loop`` over ``mjx.step``; the squeeze is simulated once per grasp
and its final state (qpos, qvel, solver warm start) copied into the six push worlds. Worlds are
run ``batch`` at a time (the last chunk padded), with one compilation per batch size shared by
the squeeze and the pushes (the step count is a traced loop bound).

The MJX model (:func:`mjx_physics_xml`) is the MJCF of :func:`graspjax.verify.physics.physics_model_xml`
(same geoms, masses, servos, options) with its collision pairs pruned by contype/conaffinity bits
to those that can touch in a grasp:

* every hand geom against the object (fingertips, links, mounts; the palm, see below);
* the medial and distal links and fingertips against the palm box (C: the same);
* finger against finger for neighbouring fingers (index-middle, middle-ring, ring-pinky) and
  the thumb against every finger; dropped: non-neighbouring fingers (index-ring, ...), a
  finger's own proximal link against its distal link and tip, and the fingers against the
  mount capsules (C keeps all of them);
* the palm against a cylinder or an ellipsoid, which MJX 3.17 has no collision function for,
  through a *proxy*: a convex mesh of the object (a 16-gon prism circumscribing the cylinder, a
  polyhedron inscribed in the ellipsoid) in the object's body, massless, that collides with the
  palm only (box-mesh: MJX's convex collider). Spheres and boxes collide with the palm natively.

Contact features: both engines get elliptic cones (condim 4, μ = 0.8), impratio
(``params.impratio``), the implicitfast integrator and MuJoCo's default 100 solver iterations at
tolerance 1e-8. The solver differs: C uses Newton, MJX conjugate gradients (``_SOLVER``): MJX
3.17's Newton with elliptic cones assembles a dense nefc × nefc cone matrix each iteration (nefc ≈
740 rows here) and took 60-90 ms per single-world step on the 2-core CPU against 8 ms for CG
(both minimize the same convex problem; the verdicts are compared in tests). MJX has no no-slip
solver (``mjx.Option`` has no ``noslip_iterations``: ignored here, impratio alone holds the grip,
docs/checks-and-physics.md), no geom margins (none in the physics model) and no contact reset of
C's ``mj_checkAcc`` (a diverging MJX world turns non-finite, which counts as unstable).

Precision follows ``jax_enable_x64`` (float64 with it, float32 without, full-precision matrix
products on GPUs). SI units, radians; frames in names (``R_world_wrist``, ``p_wrist_object``).
"""

from __future__ import annotations

import functools
import time
import xml.etree.ElementTree as ET

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from graspjax.model.hand import HandModel
from graspjax.model.mjcf_hand import MJCFHand
from graspjax.model.objects import Cylinder, Ellipsoid
from graspjax.solvers.linalg import full_precision
from graspjax.verify.mjcf import OBJECT_VISUAL_GEOM, finger_joint_names, is_object_geom, object_collision_geoms
from graspjax.verify.mjx_model import _import_mjx
from graspjax.io.config import MJX_PAIR_SETS, PhysicsConfig
from graspjax.verify.physics_model import (
    PhysicsReport,
    _deepest_penetration,
    _quat,
    _R_world_geom,
    _R_world_wrist,
    _rotation_angle,
    check_postures,
    empty_report,
    physics_model_xml,
    protocol_friction,
    protocol_mass,
    speed_bound,
    world_steps,
)
from graspjax.verify.squeeze import _DIRECTION_VECTORS, internal_squeeze, simulation_friction, squeeze_targets

__all__ = ["validate_grasps_mjx", "mjx_physics_xml", "DEFAULT_BATCH"]

DEFAULT_BATCH = 1536  # worlds per chunk (256 grasps x 6 pushes)
_PROXY_SIDES = 16  # sides of the cylinder's proxy prism (MJX warns of slow collisions above 20 per face)
_SOLVER = "CG"  # MJX's Newton solver with elliptic cones builds a dense nefc x nefc cone Hessian (module docstring)

# contype/conaffinity bits: finger i = bit i, then palm, mounts, object, proxy
_PALM, _MOUNT, _OBJECT, _PROXY = 1 << 5, 1 << 6, 1 << 7, 1 << 8


def _neighbours(i: int, j: int) -> bool:
    """Fingers that can touch each other: adjacent in the hand's order, or one the thumb (index 0)."""
    return i != j and (abs(i - j) == 1 or 0 in (i, j))


def _proxy_vertices(obj) -> np.ndarray | None:
    """(V, 3) vertices [m] in the object geom's frame of the convex proxy for the palm pair, or None
    where MJX collides the palm with the primitive (sphere, box)."""
    if isinstance(obj, Cylinder):
        n = _PROXY_SIDES
        r = float(obj.radius) / np.cos(np.pi / n)  # circumscribing: the proxy contains the cylinder
        a = 2.0 * np.pi * np.arange(n) / n
        h = 0.5 * float(obj.height)
        ring = np.stack([r * np.cos(a), r * np.sin(a)], axis=1)
        return np.concatenate([np.c_[ring, np.full(n, -h)], np.c_[ring, np.full(n, h)]])
    if isinstance(obj, Ellipsoid):
        u = np.linspace(0.0, np.pi, 9)[1:-1]
        v = 2.0 * np.pi * np.arange(16) / 16
        uu, vv = np.meshgrid(u, v, indexing="ij")
        unit = np.stack([np.sin(uu) * np.cos(vv), np.sin(uu) * np.sin(vv), np.cos(uu)], axis=-1).reshape(-1, 3)
        unit = np.concatenate([unit, [[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]]])
        return unit * np.asarray(obj.semi_axes, np.float64)
    return None


def mjx_physics_xml(hand: HandModel, obj, mass: float, params: PhysicsConfig = PhysicsConfig(), *,
                    pairs: str | None = None) -> str:
    """MJCF of the MJX validation scene: :func:`graspjax.verify.physics.physics_model_xml` with the
    collision pairs pruned (contype/conaffinity bits, module docstring) and, for cylinders and
    ellipsoids, the palm's convex proxy of the object (geom ``object_proxy``, massless).

    ``pairs`` (default ``params.mjx_pairs``): "grasp" (the module docstring's set: hand–object,
    links–palm, neighbouring fingers) or "object" (hand–object pairs only: no finger meets the palm
    or another finger). The solver is CG with ``params.mjx_iterations`` and ``params.mjx_tolerance``.

    Raises:
      ValueError for a hand read from an MJCF file (not yet supported: the pruning reads the
      built-in hand's geom names).
    """
    _refuse_file_hand(hand)
    pairs = params.mjx_pairs if pairs is None else pairs
    if pairs not in MJX_PAIR_SETS:
        raise ValueError(f"pairs: expected one of {MJX_PAIR_SETS}, got {pairs!r}")
    xml = physics_model_xml(hand, obj, mass, timestep=params.timestep, kp=params.kp, impratio=params.impratio,
                            noslip_iterations=0, friction=protocol_friction(params))
    root = ET.fromstring(xml)
    option = root.find("option")
    option.set("solver", _SOLVER)
    option.set("iterations", str(int(params.mjx_iterations)))
    option.set("tolerance", repr(float(params.mjx_tolerance)))
    option.set("ls_iterations", str(max(1, int(params.mjx_iterations) // 2)))  # as benchmarks/mjx_step_settings
    proxy = _proxy_vertices(obj)
    fingers = list(hand.finger_names)
    for geom in root.find("worldbody").iter("geom"):
        name = geom.get("name")
        if name in ("floor", OBJECT_VISUAL_GEOM):
            continue
        if name == "palm":
            bits = (_PALM, _PROXY if proxy is not None else _OBJECT)
        elif is_object_geom(name):  # "object", or a decomposed mesh's parts
            bits = (_OBJECT, 0)
        else:
            finger, part = name.split("_", 1)
            i = fingers.index(finger)
            if part == "mount":
                bits = (_MOUNT, _OBJECT)
            elif pairs == "object":
                affinity = _OBJECT
            else:
                affinity = _OBJECT | sum(1 << j for j in range(len(fingers)) if _neighbours(i, j))
                if part in ("medial", "distal", "tip"):
                    affinity |= _PALM
                bits = (1 << i, affinity)
        geom.set("contype", str(bits[0]))
        geom.set("conaffinity", str(bits[1]))
    if proxy is not None:
        asset = root.find("asset")
        ET.SubElement(asset, "mesh", name="object_proxy", vertex=" ".join(repr(float(x)) for x in proxy.ravel()))
        body = root.find(".//body[@name='object']")
        ET.SubElement(body, "geom", name="object_proxy", type="mesh", mesh="object_proxy", mass="0",
                      contype=str(_PROXY), conaffinity="0", group="3", rgba="0.35 0.55 0.85 0.2")
    ET.indent(root)
    return ET.tostring(root, encoding="unicode") + "\n"


# --- the jitted batch ---------------------------------------------------------------------------


def _simulate_world(m, d0, tables, qpos, qvel, warm, ctrl, xfrc, nsteps):
    """One world: ``nsteps`` MJX steps from (qpos, qvel, warm start) under constant controls.
    Returns (qpos, qvel, warm start, max object speed, max object jump per step, finite,
    fingertip normal forces (nf,), max friction use, deepest penetration) at the end."""
    mjx = _import_mjx()
    free, dof = tables["free_adr"], tables["free_dof"]
    d = d0.replace(qpos=qpos, qvel=qvel, qacc_warmstart=warm, ctrl=ctrl, xfrc_applied=xfrc)
    zero = jnp.zeros((), qpos.dtype)

    def step(_, carry):
        d, vmax, jump, finite = carry
        p_before = d.qpos[free:free + 3]
        d = mjx.step(m, d)
        v = jnp.linalg.norm(d.qvel[dof:dof + 3])
        dp = jnp.linalg.norm(d.qpos[free:free + 3] - p_before)
        vmax = jnp.fmax(vmax, jnp.where(jnp.isfinite(v), v, jnp.inf))
        jump = jnp.fmax(jump, jnp.where(jnp.isfinite(dp), dp, jnp.inf))
        finite = finite & jnp.all(jnp.isfinite(d.qpos)) & jnp.all(jnp.isfinite(d.qvel))
        return d, vmax, jump, finite

    d, vmax, jump, finite = jax.lax.fori_loop(0, nsteps, step, (d, zero, zero, jnp.array(True)))
    contact, force = d._impl.contact, d._impl.efc_force
    g1, g2 = contact.geom[:, 0], contact.geom[:, 1]
    obj = jnp.asarray(tables["obj_geoms"])  # the object's collision geoms (a decomposed mesh: its parts)
    on1, on2 = jnp.any(g1[:, None] == obj, axis=1), jnp.any(g2[:, None] == obj, axis=1)
    other = jnp.where(on1, g2, g1)
    touching = (on1 | on2) & (contact.dist < 0) & (contact.efc_address >= 0)
    adr = jnp.maximum(contact.efc_address, 0)
    fn = jnp.where(touching, force[adr], 0.0)
    ft = jnp.linalg.norm(jnp.stack([force[adr + 1], force[adr + 2]], axis=-1), axis=-1)
    is_tip = other[:, None] == jnp.asarray(tables["tip_geoms"])[None, :]  # (ncon, nf)
    tip_fn = jnp.sum(jnp.where(is_tip, fn[:, None], 0.0), axis=0)
    pressed = touching & jnp.any(is_tip, axis=1) & (fn > 1e-9)
    use = jnp.max(jnp.where(pressed, ft / (tables["mu"] * jnp.where(pressed, fn, 1.0)), 0.0), initial=0.0)
    depth = jnp.max(jnp.where(contact.dist < 0, -contact.dist, 0.0), initial=0.0)
    return d.qpos, d.qvel, d.qacc_warmstart, vmax, jump, finite, tip_fn, use, depth


@functools.partial(jax.jit, static_argnames=("tables_key",))
@full_precision
def _simulate_batch(m, d0, qpos, qvel, warm, ctrl, xfrc, nsteps, *, tables_key):
    tables = dict(tables_key)
    with jax.numpy_rank_promotion("allow"):  # MJX's own code relies on rank promotion
        return jax.vmap(lambda *a: _simulate_world(m, d0, tables, *a, nsteps))(qpos, qvel, warm, ctrl, xfrc)


# --- host side ----------------------------------------------------------------------------------


def _refuse_file_hand(hand) -> None:
    if isinstance(hand, MJCFHand):
        raise ValueError("engine='mjx' does not yet support a hand from an MJCF file; use engine='c'")


def _check_inputs(hand, q, wrist, batch):
    q, wrist = check_postures(hand, q, wrist)
    if batch is not None and not (isinstance(batch, (int, np.integer)) and batch >= 1):
        raise ValueError(f"batch: must be an integer >= 1 (worlds per chunk), got {batch!r}")
    return q, wrist


def _empty_report(hand, params):
    return empty_report(hand, params, {"setup_s": 0.0, "simulate_s": 0.0, "total_s": 0.0, "steps": 0, "engine": "mjx",
                                       "batch": 0, "compile_s": 0.0, "dtype": str(jnp.zeros(()).dtype)})


def validate_grasps_mjx(hand: HandModel, obj, mass: float, q, wrist, params: PhysicsConfig = PhysicsConfig(), *,
                        p_world_contact=None, R_world_contact=None, batch: int | None = None,
                        progress=None) -> PhysicsReport:
    """Simulate every grasp in MJX with the six-push protocol (module docstring;
    docs/checks-and-physics.md): the MJX counterpart of :func:`graspjax.verify.physics.validate_grasps`.

    Args:
      hand, obj, mass, q, wrist, params, p_world_contact, R_world_contact, progress: as for
        :func:`graspjax.verify.physics.validate_grasps` (``params.noslip_iterations`` and
        ``params.threads`` have no effect: MJX has no no-slip solver, and runs on JAX's device).
      batch: worlds simulated at a time (one world = the squeeze of one grasp or one push of
        one grasp; default ``min(6 B, DEFAULT_BATCH)``); bounds the device memory.
    Returns:
      :class:`graspjax.verify.physics.PhysicsReport` with the same fields and meanings, except:
      ``initial_penetration`` is C MuJoCo's on the full model (as in C); ``squeeze_penetration``,
      ``squeeze_force`` and ``squeeze_friction_use`` are MJX's, over the pruned pairs, after the
      squeeze's last step; ``timings`` has ``engine`` "mjx", ``batch`` and ``compile_s`` (the
      first chunk's call, compilation included, when the batch shape is new) instead of ``threads``.
    Raises:
      ValueError naming the argument for wrong shapes, NaN/inf or a bad ``batch``, and for a hand
      read from an MJCF file (:class:`MJCFHand`; not yet supported, use the C engine).
    """
    _refuse_file_hand(hand)
    mjx = _import_mjx()
    t0 = time.perf_counter()
    params.validate("params")
    q, wrist = _check_inputs(hand, q, wrist, batch)
    n = q.shape[0]
    if n == 0:
        return _empty_report(hand, params)
    # C model: initial state, μ and the initial penetration exactly as the C validator has them
    mass = protocol_mass(params, mass)
    model_c = mujoco.MjModel.from_xml_string(physics_model_xml(hand, obj, mass, timestep=params.timestep, kp=params.kp,
                                                               impratio=params.impratio,
                                                               noslip_iterations=params.noslip_iterations,
                                                               friction=protocol_friction(params)))
    model = mujoco.MjModel.from_xml_string(mjx_physics_xml(hand, obj, mass, params))
    data_c = mujoco.MjData(model_c)
    assert model.nq == model_c.nq and model.nu == model_c.nu == hand.n_q
    free_adr = int(model.joint("object_free").qposadr[0])
    free_dof = int(model.jnt_dofadr[model.joint("object_free").id])
    body = model.body("object").id
    finger_adr = np.array([model.joint(name).qposadr[0] for f in hand.finger_names for name in finger_joint_names(f)])
    finger_src = np.array([3 * i + min(j, 2) for i in range(hand.n_fingers) for j in range(4)])
    actuator_src = np.array([3 * i + j for i in range(hand.n_fingers) for j in range(3)])

    R_world_wrist = _R_world_wrist(wrist)
    p_world_object = np.asarray(obj.position, np.float64)
    p_wrist_object = np.einsum("bji,bj->bi", R_world_wrist, p_world_object[None] - wrist[:, :3])
    R_wrist_geom = np.einsum("bji,jk->bik", R_world_wrist, _R_world_geom(obj))
    qpos0 = np.repeat(model.qpos0[None], n, axis=0)
    qpos0[:, finger_adr] = q[:, finger_src]
    qpos0[:, free_adr:free_adr + 3] = p_wrist_object
    qpos0[:, free_adr + 3:free_adr + 7] = np.stack([_quat(R) for R in R_wrist_geom])
    initial_penetration = np.zeros(n)
    for b in range(n):
        mujoco.mj_resetData(model_c, data_c)
        data_c.qpos[:] = qpos0[b]
        initial_penetration[b] = _deepest_penetration(model_c, data_c)
    mu = simulation_friction(model_c)
    if params.squeeze_mode == "internal":
        sq = internal_squeeze(hand, obj, mass, q, wrist, mu=mu, kp=params.kp, force_accel=params.force_accel,
                              factor=params.squeeze_factor, p_world_contact=p_world_contact,
                              R_world_contact=R_world_contact)
        q_squeeze, internal_force, unresisted, clipped = sq.targets, sq.f_int, sq.unresisted, sq.clipped
    else:
        q_squeeze = squeeze_targets(hand, obj, q, wrist, params.squeeze)
        internal_force = unresisted = clipped = None
    targets = q_squeeze[:, actuator_src]
    tip_geoms = tuple(int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"{f}_tip"))  # -1: no sphere
                      for f in hand.finger_names)
    tables_key = (("free_adr", free_adr), ("free_dof", free_dof), ("obj_geoms", object_collision_geoms(model)),
                  ("tip_geoms", tip_geoms), ("mu", mu))

    mjx_model = mjx.put_model(model)
    d0 = mjx.make_data(mjx_model)
    dtype = d0.qpos.dtype
    world_batch = int(batch) if batch is not None else min(6 * n, DEFAULT_BATCH)
    timings = {"compile_s": 0.0}
    sim_steps = world_steps(params, n)
    done_steps = [0]

    def simulate(qpos, qvel, warm, ctrl, force_wrist, duration):
        """Run all worlds (rows) for ``duration`` in chunks of ``world_batch``; NumPy outputs."""
        steps = int(round(duration / params.timestep))
        rows = qpos.shape[0]
        xfrc = np.zeros((rows, model.nbody, 6))
        xfrc[:, body, :3] = force_wrist
        outs = []
        for start in range(0, rows, world_batch):
            idx = np.minimum(np.arange(start, start + world_batch), rows - 1)  # pad with the last row
            args = [jnp.asarray(a[idx], dtype) for a in (qpos, qvel, warm, ctrl, xfrc)]
            t = time.perf_counter()
            out = _simulate_batch(mjx_model, d0, *args, jnp.asarray(steps, jnp.int32), tables_key=tables_key)
            out = jax.tree.map(np.asarray, out)
            if not timings["compile_s"]:
                timings["compile_s"] = time.perf_counter() - t
            outs.append([o[: min(world_batch, rows - start)] for o in out])
            done_steps[0] += steps * min(world_batch, rows - start)
            if progress is not None:
                progress(done_steps[0], sim_steps)
        return [np.concatenate(parts).astype(np.float64) if parts[0].dtype != bool else np.concatenate(parts)
                for parts in zip(*outs)]

    v_bound = speed_bound(params)
    jump_bound = 2.0 * v_bound * params.timestep
    zeros_v = np.zeros((n, model.nv))
    t_setup = time.perf_counter() - t0
    qpos_s, qvel_s, warm_s, v_sq, jump_sq, finite_sq, tip_fn, use, depth = simulate(
        qpos0, zeros_v, zeros_v, targets, np.zeros((n, 3)), params.squeeze_time)
    unstable_sq = ~finite_sq | (v_sq > v_bound) | ~(jump_sq <= jump_bound)

    force_world = float(mass) * params.force_accel * _DIRECTION_VECTORS  # (6, 3) in {N}
    force_wrist = np.einsum("bji,dj->bdi", R_world_wrist, force_world).reshape(-1, 3)
    rep = functools.partial(np.repeat, repeats=6, axis=0)
    qpos_f, _, _, v_push, jump_push, finite_push, *_ = simulate(rep(qpos_s), rep(qvel_s), rep(warm_s), rep(targets),
                                                                force_wrist, params.force_time)
    unstable_push = ~finite_push | (v_push > v_bound) | ~(jump_push <= jump_bound)
    max_speed = np.maximum(v_push.reshape(n, 6), v_sq[:, None])
    unstable = unstable_sq | unstable_push.reshape(n, 6).any(axis=1)
    p0, quat0 = qpos0[:, free_adr:free_adr + 3], qpos0[:, free_adr + 3:free_adr + 7]
    p1, quat1 = qpos_f[:, free_adr:free_adr + 3], qpos_f[:, free_adr + 3:free_adr + 7]
    quat1 = quat1 / np.linalg.norm(quat1, axis=-1, keepdims=True)
    displacement = np.linalg.norm(p1 - rep(p0), axis=-1).reshape(n, 6)
    rotation = _rotation_angle(quat1, rep(quat0)).reshape(n, 6)
    finite = np.isfinite(displacement) & np.isfinite(rotation)
    ok = finite & (displacement < params.max_displacement) & (rotation < params.max_rotation) & ~unstable[:, None]
    t_total = time.perf_counter() - t0
    timings.update({"setup_s": t_setup, "simulate_s": t_total - t_setup, "total_s": t_total, "steps": sim_steps,
                    "engine": "mjx", "batch": world_batch, "dtype": str(dtype)})
    return PhysicsReport(displacement, rotation, ok, ok.all(axis=1),
                         np.linalg.norm(qpos_s[:, free_adr:free_adr + 3] - p0, axis=-1), initial_penetration, depth,
                         timings, max_speed, unstable, tip_fn, use, internal_force, unresisted, clipped)
