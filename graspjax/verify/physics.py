"""Physics validation of grasps in C MuJoCo: does the object stay put when pushed?

Stage "checks" of the data flow, after :mod:`graspjax.verify.mjx_check`. The protocol is the one
peers use (DexGraspBench of BODex): the hand holds the grasp under position control, a short
squeeze, then gravity off and an external force of m × ``force_accel`` (10 m/s², about the
object's weight) on the object's centre along +x, -x, +y, -y, +z, -z of the world frame {N},
each in its own trial of ``force_time`` (2 s); the grasp succeeds when in all six trials the
object's centre moves less than ``max_displacement`` (5 cm) and the object turns less than
``max_rotation`` (15°) from its initial pose.

Model (:func:`physics_model_xml`): the MJCF of :func:`graspjax.hand_mjcf` with the wrist body
*welded* -- its six wrist joints removed, so the palm is fixed at the origin of the simulation
frame, which is the wrist frame {W} of the grasp (gravity is off, so only relative poses
matter) --; the object a free body (the MJCF primitive of :func:`graspjax.verify.mjcf.object_geom_attributes`)
with the configured mass, placed at T_W_O = (T_N_W)⁻¹ T_N_O; the fingers' 15 position servos
(gain ``kp`` of the parameters, the coupling q3 = q2 as a joint equality). The disturbance directions of {N}
are rotated into {W}. No geom margins (contacts act only on touch).

Squeeze (``squeeze_mode``): how the servos are made to press before the pushes.

* ``"internal"`` (the default, :func:`internal_squeeze`): the servos are commanded the joint
  torques of a *balanced internal force* of the grasp. At the contacts c_i (fingertip centre E_i
  plus r n̂_i, n̂_i the inward surface normal at E_i; or the sweep's contacts) with frames
  R_i = [n̂ t̂ ô], grasp matrix G (6 × 3nf, :func:`graspjax.grasp_matrix`, moments about the
  centre of mass) and hand Jacobian J (3nf × nq, contact-frame rows, coupling folded in,
  :func:`graspjax.hand_jacobian`), let w_k = (m a u_k, 0), k = 1..6, be the six push wrenches
  (a = ``force_accel``, u_k = ±x, ±y, ±z of {N}: :func:`graspjax.model.objects.push_wrenches`) and

      f_k* = argmin_f ‖(f_n,1 … f_n,nf)‖  s.t.  G f = -w_k,  ‖f_t,i‖ <= μ f_n,i     (:func:`graspjax.solve_gfo`)

  the least forces in the exact Coulomb cones that resist push k (μ: the simulation's friction
  coefficient, :func:`simulation_friction`). The squeeze force and the servo targets are

      f_int = c · ½ Σ_{k=1}^{6} f_k*,         c = ``squeeze_factor`` (default 1),
      q_target = q + Jᵀ f_int / kp            (clipped to the joint limits),

  so that the position servos exert kp (q_target - q) = Jᵀ f_int: the torques that, with one
  invertible 3 × 3 block of J per finger, press every contact with exactly f_int. The rule:

  - f_int is *internal*, G f_int = 0: the pushes come in opposite pairs (w_{+x} = -w_{-x}, …),
    so G f_int = -c/2 Σ_k w_k = 0. The squeeze puts no net force or moment on the object, which
    therefore stays where the optimizer put it (the normal squeeze below does not: it shoves the
    synergistic hand's thumb-against-four-fingers grasps 4-9 mm);
  - f_int is *inside the friction cones*: each f_k* is, and a sum of members of a convex cone is
    one;
  - f_int is a *grip that resists every push*, and c = 1 is the least of this form: for push k
    and its opposite k̄, the forces f_int + ½ (f_k* - f_k̄*) satisfy
    G(·) = 0 - ½ w_k + ½ w_k̄ = -w_k, and at c = 1 they equal f_k* + ½ Σ_{j ∉ {k, k̄}} f_j*, in
    the cones. It needs the grasp's contacts only, not the optimizer's force model, so the same
    rule serves the fully actuated and the synergistic hand.

  A push whose GFO has no solution (no forces in the cones resist it) is left out together with
  its opposite, so that the sum stays internal; the report counts such pushes (``unresisted``),
  and targets clipped at a joint limit (``squeeze_clipped``, where the torques are not Jᵀ f_int).
* ``"normal"`` (the protocol before issue 33, :func:`squeeze_targets`): the servo targets are the
  grasp posture moved so that every fingertip centre E goes ``squeeze`` (m) further along the
  inward surface normal n̂ (one damped least-squares step with the fingertip Jacobian of
  :func:`graspjax.fingertip_positions`, clipped to the joint limits) -- "commanded slightly
  inside the object", so that the servos press. Its net wrench on the object is not zero.

Friction (``impratio``, ``noslip_iterations``): MuJoCo's friction is a soft constraint, and
under a steady tangential load a "sticking" contact slides slowly; with its defaults (impratio 1,
no no-slip iterations) a held grasp creeps -- a synergistic grasp of the ⌀4 cm cylinder turns
3-5°/s under the internal squeeze alone -- until it lets go. The protocol uses DexGraspBench's
settings, impratio = 10 (friction ten times stiffer than the normal force) and 2 no-slip
iterations.

Simulation: ``mujoco.rollout`` (available in MuJoCo 3.17) runs all trials of all grasps
multi-threaded in C, one ``MjData`` per thread; the controls (servo targets and the
external force ``xfrc_applied``) are constant per phase, so each phase is one rollout call
over short segments of steps (memory stays bounded). The squeeze phase is simulated once per
grasp and its final state starts the six force trials.

A hand read from an MJCF file (:class:`graspjax.model.mjcf_hand.MJCFHand`) is simulated in a model
of its file (:func:`graspjax.verify.physics_model.physics_model_xml`): its own geoms, masses, joint
damping and coupling equalities, one position servo per actuated joint with gain ``kp`` (the file's
servos kept, missing ones added), its wrist fixed; q sets every hand joint through the couplings,
the squeeze commands the actuated joints (engine "c" only: "mjx" raises ``ValueError``).

SI units, radians; frames in names (``T_world_wrist``, ``p_wrist_object``).

The squeeze's targets and internal forces are in :mod:`graspjax.verify.squeeze`.
"""

from __future__ import annotations

import os

import mujoco
import numpy as np

from graspjax.io.config import PhysicsConfig
from graspjax.model.hand import HandModel
from graspjax.model.mjcf_hand import MJCFHand
from graspjax.verify.mjcf import finger_joint_names, object_collision_geoms
from graspjax.verify.mjx_physics import validate_grasps_mjx
from graspjax.verify.physics_model import (
    DIRECTIONS,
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
    resolve_engine,
    speed_bound,
    world_steps,
)
from graspjax.verify.squeeze import (
    _DIRECTION_VECTORS,
    internal_squeeze,
    simulation_friction,
    squeeze_targets,
)

__all__ = ["PhysicsReport", "DIRECTIONS", "physics_model_xml", "validate_grasps", "physics_summary", "resolve_engine",
           "protocol_mass", "protocol_friction",
           "speed_bound"]

_SEGMENT_STEPS = 250  # steps per rollout call (bounds the state buffer)














def _fingertip_forces(model, data, tip_geoms: np.ndarray, obj_geoms: tuple[int, ...], mu: float):
    """(normal force per fingertip (nf,), max |f_t| / (μ f_n)) of the contacts in ``data`` (after
    mj_forward) between a fingertip and any of the object's collision geoms ``obj_geoms``."""
    fn = np.zeros(len(tip_geoms))
    use = 0.0
    force = np.zeros(6)
    for i, c in enumerate(data.contact[: data.ncon]):
        g1, g2 = int(c.geom1), int(c.geom2)
        if g1 not in obj_geoms and g2 not in obj_geoms:
            continue
        other = g2 if g1 in obj_geoms else g1
        hit = np.flatnonzero(tip_geoms == other)
        if hit.size == 0:
            continue
        mujoco.mj_contactForce(model, data, i, force)
        fn[hit[0]] += force[0]
        if force[0] > 1e-9:
            use = max(use, float(np.linalg.norm(force[1:3]) / (mu * force[0])))
    return fn, use






def _file_hand_layout(model, hand: MJCFHand):
    """(qpos addresses of a file hand's joints in ``model``, q (nq,) -> their qpos (couplings applied))."""
    from graspjax.verify import mjcf_file

    adr = np.array([model.joint(mjcf_file.model_name(n)).qposadr[0] for n in hand.joint_names])
    return adr, lambda q_: mjcf_file.hand_qpos(hand, q_)


def _file_actuator_src(model, hand: MJCFHand) -> np.ndarray:
    """(nu,) the index into q of each actuator's joint (every actuator is a servo on an actuated joint)."""
    from graspjax.verify import mjcf_file

    actuated = [model.joint(mjcf_file.model_name(n)).id for n in hand.actuated_joint_names]
    src = np.array([actuated.index(int(model.actuator_trnid[a, 0])) for a in range(model.nu)])
    if sorted(src.tolist()) != list(range(hand.n_q)):
        raise AssertionError("one servo per actuated joint")  # pragma: no cover (physics_model_root)
    return src


def _tip_geom_ids(model, hand) -> np.ndarray:
    """(nf,) geom id of each fingertip (the sphere ``<finger>_tip``; for a file hand its fingertip geom,
    :func:`graspjax.verify.mjcf_file.tip_geoms`), -1 where there is none."""
    if not isinstance(hand, MJCFHand):
        return np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"{f}_tip") for f in hand.finger_names])
    from graspjax.verify import mjcf_file

    return np.array([-1 if t is None else mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM,
                                                             mjcf_file.model_name(hand.geom_names[t[0]]))
                     for t in mjcf_file.tip_geoms(hand)])


def validate_grasps(hand: HandModel | MJCFHand, obj, mass: float, q, wrist, params: PhysicsConfig = PhysicsConfig(), *,
                    p_world_contact=None, R_world_contact=None, engine: str = "c",
                    batch: int | None = None, progress=None) -> PhysicsReport:
    """Simulate every grasp in C MuJoCo with the six-push protocol (module docstring).

    Args:
      hand: the hand model (fingertip spheres as in the sweep).
      obj: the object (its pose p_world_object, R_world_object and size); mass: [kg].
      q: (B, 15) grasp joint angles [rad]; wrist: (B, 6) wrist poses (x, y, z, α, β, γ).
      params: :class:`PhysicsConfig`.
      p_world_contact, R_world_contact: optional (B, nf, 3) contact points [m] and (B, nf, 3, 3)
        contact frames of the grasps (a sweep's ``grasps.npz``) for the internal squeeze; by
        default they come from the fingertips and the surface normals (:func:`internal_squeeze`).
      engine: "c" (default: C MuJoCo, ``mujoco.rollout``), "mjx" (MuJoCo's JAX engine, batched
        on JAX's device: :func:`graspjax.verify.mjx_physics.validate_grasps_mjx`; docs/checks-and-physics.md,
        "Engines: C MuJoCo and MJX") or "auto" ("mjx" when JAX's default backend is a GPU, else "c").
      batch: ["mjx" only] worlds simulated at a time (memory bound); ignored by the C engine.
      progress: optional callable ``progress(done, total)`` with the world-steps simulated so
        far and in all (``timings["steps"]``), called after every rollout segment (C) or chunk
        (MJX) -- for a progress bar (:class:`graspjax.cli.outputs` uses it).
    Returns:
      :class:`PhysicsReport`; with B = 0 grasps, one of empty arrays (nothing is simulated).
    Raises:
      ValueError naming the argument for wrong shapes or NaN/inf, or an unknown ``engine``.
    """
    import time

    from mujoco import rollout

    if resolve_engine(engine) == "mjx":  # "auto" (the [physics] table's default): C today (resolve_engine)
        return validate_grasps_mjx(hand, obj, mass, q, wrist, params, p_world_contact=p_world_contact,
                                   R_world_contact=R_world_contact, batch=batch, progress=progress)

    params.validate("params")
    q, wrist = check_postures(hand, q, wrist)
    t0 = time.perf_counter()
    n = q.shape[0]
    threads = params.threads or os.cpu_count() or 1
    if n == 0:  # e.g. res.q[res.feasible] of a sweep with none feasible: mujoco.rollout segfaults on 0 rollouts
        return empty_report(hand, params, {"setup_s": 0.0, "simulate_s": 0.0, "total_s": 0.0, "steps": 0,
                                           "threads": threads})
    mass = protocol_mass(params, mass)
    model = mujoco.MjModel.from_xml_string(physics_model_xml(hand, obj, mass, timestep=params.timestep, kp=params.kp,
                                                             impratio=params.impratio,
                                                             noslip_iterations=params.noslip_iterations,
                                                             friction=protocol_friction(params)))
    datas = [mujoco.MjData(model) for _ in range(threads)]
    data = datas[0]
    body = model.body("object").id
    free_adr = model.joint("object_free").qposadr[0]
    if isinstance(hand, MJCFHand):  # every hand joint from q through the couplings; one servo per actuated joint
        finger_adr, hand_qpos = _file_hand_layout(model, hand)
        actuator_src = _file_actuator_src(model, hand)
    else:
        finger_adr = np.array([model.joint(name).qposadr[0] for f in hand.finger_names for name in finger_joint_names(f)])
        finger_src = np.array([3 * i + min(j, 2) for i in range(hand.n_fingers) for j in range(4)])
        actuator_src = np.array([3 * i + j for i in range(hand.n_fingers) for j in range(3)])  # actuator order = q order

        def hand_qpos(q_):
            return q_[finger_src]
    assert model.nu == hand.n_q

    # object pose in the wrist frame: T_W_O = (T_N_W)^-1 T_N_O (of the geom frame, see physics_model_xml)
    R_world_wrist = _R_world_wrist(wrist)  # (B, 3, 3)
    p_world_object = np.asarray(obj.position, np.float64)
    R_world_geom = _R_world_geom(obj)
    p_wrist_object = np.einsum("bji,bj->bi", R_world_wrist, p_world_object[None] - wrist[:, :3])
    R_wrist_geom = np.einsum("bji,jk->bik", R_world_wrist, R_world_geom)

    nstate = mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    init = np.zeros((n, nstate))
    initial_penetration = np.zeros(n)
    for b in range(n):
        mujoco.mj_resetData(model, data)
        data.qpos[finger_adr] = hand_qpos(q[b])
        data.qpos[free_adr:free_adr + 3] = p_wrist_object[b]
        data.qpos[free_adr + 3:free_adr + 7] = _quat(R_wrist_geom[b])
        initial_penetration[b] = _deepest_penetration(model, data)
        mujoco.mj_getState(model, data, init[b], mujoco.mjtState.mjSTATE_FULLPHYSICS)
    mu = simulation_friction(model)
    if params.squeeze_mode == "internal":
        sq = internal_squeeze(hand, obj, mass, q, wrist, mu=mu, kp=params.kp, force_accel=params.force_accel,
                              factor=params.squeeze_factor, p_world_contact=p_world_contact,
                              R_world_contact=R_world_contact)
        q_squeeze, internal_force, unresisted, clipped = sq.targets, sq.f_int, sq.unresisted, sq.clipped
    else:
        q_squeeze = squeeze_targets(hand, obj, q, wrist, params.squeeze)
        internal_force = unresisted = clipped = None
    targets = q_squeeze[:, actuator_src]
    obj_geoms = object_collision_geoms(model)
    tip_geoms = _tip_geom_ids(model, hand)

    spec = int(mujoco.mjtState.mjSTATE_CTRL) | int(mujoco.mjtState.mjSTATE_XFRC_APPLIED)
    nctrl = model.nu + 6 * model.nbody

    def control(ctrl, force_wrist):
        """(m, 1, nctrl): servo targets and the force on the object's centre (constant per phase)."""
        c = np.zeros((ctrl.shape[0], 1, nctrl))
        c[:, 0, : model.nu] = ctrl
        c[:, 0, model.nu + 6 * body: model.nu + 6 * body + 3] = force_wrist
        return c

    qvel_adr = 1 + model.nq + model.jnt_dofadr[model.joint("object_free").id]
    total_steps = world_steps(params, n)
    done_steps = [0]
    v_bound = speed_bound(params)
    jump_bound = 2.0 * v_bound * params.timestep  # [m] per step: more is a reset, not motion

    def simulate(state, ctrl, force_wrist, duration):
        """(final state, max object speed, diverged) of rollouts from ``state``."""
        steps = int(round(duration / params.timestep))
        c = control(ctrl, force_wrist)
        vmax = np.zeros(state.shape[0])
        diverged = ~np.all(np.isfinite(state), axis=1)
        while steps > 0:
            k = min(steps, _SEGMENT_STEPS)
            out, _ = rollout.rollout(model, datas, state, c, control_spec=spec, nstep=k)
            finite = np.all(np.isfinite(out), axis=(1, 2))
            speed = np.linalg.norm(out[:, :, qvel_adr:qvel_adr + 3], axis=-1)
            pos = np.concatenate([state[:, None, 1 + free_adr:1 + free_adr + 3], out[:, :, 1 + free_adr:1 + free_adr + 3]], 1)
            jump = np.max(np.linalg.norm(np.diff(pos, axis=1), axis=-1), axis=1)
            vmax = np.fmax(vmax, np.max(np.where(np.isfinite(speed), speed, np.inf), axis=1))
            diverged |= ~finite | (vmax > v_bound) | ~(jump <= jump_bound)
            state = out[:, -1, :].copy()
            steps -= k
            done_steps[0] += k * state.shape[0]
            if progress is not None:
                progress(done_steps[0], total_steps)
        return state, vmax, diverged

    def object_pose(state):
        qpos = state[:, 1:1 + model.nq]
        return qpos[:, free_adr:free_adr + 3], qpos[:, free_adr + 3:free_adr + 7]

    t_setup = time.perf_counter() - t0
    squeezed, v_squeeze, unstable_squeeze = simulate(init, targets, np.zeros((n, 3)), params.squeeze_time)
    p0, quat0 = object_pose(init)
    p_sq, _ = object_pose(squeezed)
    squeeze_penetration = np.zeros(n)
    squeeze_force = np.zeros((n, hand.n_fingers))
    squeeze_use = np.zeros(n)
    for b in range(n):
        mujoco.mj_setState(model, data, squeezed[b], mujoco.mjtState.mjSTATE_FULLPHYSICS)
        data.ctrl[:] = targets[b]  # the squeeze's controls (rollout leaves another grasp's in data)
        data.xfrc_applied[:] = 0.0
        squeeze_penetration[b] = _deepest_penetration(model, data)
        squeeze_force[b], squeeze_use[b] = _fingertip_forces(model, data, tip_geoms, obj_geoms, mu)

    # the six pushes of every grasp in one batch: force m a u, u in {N}, as seen in {W}
    force_world = float(mass) * params.force_accel * _DIRECTION_VECTORS  # (6, 3)
    force_wrist = np.einsum("bji,dj->bdi", R_world_wrist, force_world).reshape(-1, 3)
    final, v_push, unstable_push = simulate(np.repeat(squeezed, 6, axis=0), np.repeat(targets, 6, axis=0), force_wrist,
                                            params.force_time)
    max_speed = np.maximum(v_push.reshape(n, 6), v_squeeze[:, None])
    unstable = unstable_squeeze | unstable_push.reshape(n, 6).any(axis=1)
    p1, quat1 = object_pose(final)
    displacement = np.linalg.norm(p1 - np.repeat(p0, 6, axis=0), axis=-1).reshape(n, 6)
    rotation = _rotation_angle(quat1, np.repeat(quat0, 6, axis=0)).reshape(n, 6)
    finite = np.isfinite(displacement) & np.isfinite(rotation)
    ok = finite & (displacement < params.max_displacement) & (rotation < params.max_rotation) & ~unstable[:, None]
    t_total = time.perf_counter() - t0
    return PhysicsReport(displacement, rotation, ok, ok.all(axis=1), np.linalg.norm(p_sq - p0, axis=-1),
                         initial_penetration, squeeze_penetration,
                         {"setup_s": t_setup, "simulate_s": t_total - t_setup, "total_s": t_total,
                          "steps": total_steps, "threads": threads}, max_speed, unstable,
                         squeeze_force, squeeze_use, internal_force, unresisted, clipped)


def physics_summary(report: PhysicsReport, params: PhysicsConfig, order=None) -> dict:
    """JSON-ready summary: success rate, failures per direction, penetration statistics.

    Args:
      order: optional indices of the grasps by rank (best first) for the best-k pass rate.
    """
    n = int(report.success.shape[0])
    if params.squeeze_mode == "internal":
        squeeze = (f"internal: servo torques Jᵀ f_int, f_int = {params.squeeze_factor:g} x ½ Σ_k f_k* of the six "
                   "pushes' exact-cone GFO, G f_int = 0")
    else:
        squeeze = f"normal: fingertips {params.squeeze} m along the inward normal"
    mjx = report.timings.get("engine") == "mjx"
    noslip = "no no-slip solver (MJX has none)" if mjx else f"{params.noslip_iterations} no-slip iterations"
    friction = protocol_friction(params)
    out = {
        "protocol_name": params.protocol,
        "protocol": (f"{params.protocol}: gravity off; force m x {params.force_accel} m/s² along ±x, ±y, ±z of the "
                     f"world frame, {params.force_time} s each after a {params.squeeze_time} s squeeze ({squeeze}; "
                     f"servo kp {params.kp} N m/rad, elliptic cones, impratio {params.impratio:g}, {noslip}; friction "
                     + ("the hand model's, 0.8 tangential, 0.02 torsional" if friction is None else
                        f"{friction[0]:g} tangential, {friction[1]:g} torsional on every geom")
                     + (", object mass the configuration's" if protocol_mass(params, 1.0) == 1.0 else
                        f", object mass {protocol_mass(params, 1.0):g} kg") + "); success: "
                     f"object moves < {params.max_displacement} m and turns < {np.rad2deg(params.max_rotation):.1f}° "
                     "in all six (DexGraspBench/BODex)"),
        "simulator": (f"MJX (mujoco-mjx {mujoco.__version__}, JAX), {report.timings.get('batch')} worlds a batch, "
                      f"{report.timings.get('dtype')}" if mjx else
                      f"C MuJoCo {mujoco.__version__}, mujoco.rollout ({report.timings['threads']} threads)"),
        "grasps": n,
        "success": int(report.success.sum()),
        # each grasp in exactly one: held (all six pushes), dropped (a push moved or turned it too
        # far in a stable simulation) or unstable (the simulation diverged: neither held nor dropped)
        "outcomes": {"held": int(report.success.sum()), "dropped": int((~report.success & ~report.unstable).sum()),
                     "unstable": int(report.unstable.sum())},
        "speed_bound_m_per_s": speed_bound(params),
        "max_speed_m_per_s": float(np.max(report.max_speed)) if n else None,
        "success_rate": float(report.success.mean()) if n else None,
        "failures_per_direction": {d: int((~report.direction_ok[:, k]).sum()) for k, d in enumerate(DIRECTIONS)},
        "displacement_m": {"median": float(np.median(report.displacement)) if n else None,
                           "max": float(np.max(report.displacement)) if n else None},
        "rotation_rad": {"median": float(np.median(report.rotation)) if n else None,
                         "max": float(np.max(report.rotation)) if n else None},
        "squeeze_displacement_m_max": float(np.max(report.squeeze_displacement)) if n else None,
        "squeeze": _squeeze_summary(report, params),
        "penetration_m": {
            "initial_max": float(np.max(report.initial_penetration)) if n else None,
            "initial_median": float(np.median(report.initial_penetration)) if n else None,
            "after_squeeze_max": float(np.max(report.squeeze_penetration)) if n else None,
            "after_squeeze_median": float(np.median(report.squeeze_penetration)) if n else None,
        },
        "timings_s": report.timings,
    }
    if order is not None:
        k = min(params.best_k, len(order))
        top = np.asarray(order[:k], dtype=int)
        out["best_k"] = {"k": k, "success": int(report.success[top].sum()),
                         "success_rate": float(report.success[top].mean()) if k else None}
    return out


def _squeeze_summary(report: PhysicsReport, params: PhysicsConfig) -> dict:
    """The squeeze block of :func:`physics_summary`: mode, the object's movement in the squeeze,
    the fingertip forces it produced in MuJoCo and, for the internal squeeze, the commanded ones."""
    n = int(report.success.shape[0])

    def stats(x):
        x = np.asarray(x, np.float64)
        return {"median": float(np.median(x)), "max": float(np.max(x))} if x.size else {"median": None, "max": None}

    out = {"mode": params.squeeze_mode,
           "factor": params.squeeze_factor if params.squeeze_mode == "internal" else None,
           "depth_m": params.squeeze if params.squeeze_mode == "normal" else None,
           "displacement_m": stats(report.squeeze_displacement)}
    if report.squeeze_force is not None:
        out["fingertip_normal_force_N"] = stats(report.squeeze_force)
        out["grasp_total_normal_force_N"] = stats(np.sum(report.squeeze_force, axis=1)) if n else stats([])
        out["friction_use_max"] = float(np.max(report.squeeze_friction_use)) if n else None
    if report.internal_force is not None:
        fn = np.asarray(report.internal_force)[:, 0::3]
        out["commanded_normal_force_N"] = stats(fn)
        out["grasps_with_unresisted_push"] = int(np.any(report.unresisted, axis=1).sum())
        out["unresisted_per_direction"] = {d: int(report.unresisted[:, k].sum()) for k, d in enumerate(DIRECTIONS)}
    if report.squeeze_clipped is not None:
        out["clipped_at_joint_limit"] = int(np.sum(report.squeeze_clipped))
    return out
