"""Physics validation (graspjax.verify.physics): the six-push protocol in C MuJoCo.

A real optimized grasp (tests/data, from a sweep) holds; the same hand posture around a
cylinder 1 cm thinner -- every fingertip 1 cm off the surface -- lets the object go. The
simulation is C MuJoCo itself (no mock); 2 grasps x 6 pushes of 2 s take ~2 s here.
"""

import json
import pathlib

import numpy as np
import pytest

import graspjax as gj
from graspjax.verify import physics, squeeze
from graspjax.io.config import config_from_dict
from graspjax.io.config_checks import ConfigError

_DATA = pathlib.Path(__file__).parent / "data" / "grasp_cylinder_4cm_collision_free.json"

# tolerances, float64 [m, N, N m] unless named
_SURFACE_TOL_M = 1e-6  # [m] the stored grasp's fingertips on the surface (the optimizer's check tolerance)
_FREE_FLIGHT = (0.9, 1.01)  # a dropped object's top speed, as fractions of the push's a t (free flight)
_TOL_SAME = 1e-12  # the same formulas computed here: contact points and frames, τ = Jᵀ f_int
_NET_FORCE_N = 1e-9  # [N] the internal squeeze's net force on the object, and its wrench residual
_NET_MOMENT_N_M = 1e-10  # [N m] its net moment about the centre of mass
_PUSH_TOL = 1e-8  # the push forces f_k* and the c = 1 grips: G f = -w_k and the cones
_TOL_TARGETS_N_M = 1e-9  # [N m] the servo targets: kp (q_target - q) against the commanded torques
_TOL_SOLVE_N = 1e-8  # [N] J⁻ᵀ τ against f_int (a linear solve with the hand Jacobian)
_TOL_LINEAR_N = 1e-8  # [N] f_int at factor 2 against twice f_int at factor 1 (the given contacts)
_SQUEEZE_DISPLACEMENT_M = 0.5e-3  # [m] the internal squeeze moves the object well under a millimetre
_RTOL_SQUEEZE_FORCE = 0.2  # MuJoCo's summed fingertip forces against the commanded ones (soft contacts)


@pytest.fixture(scope="module")
def grasp():
    d = json.loads(_DATA.read_text())
    return gj.dlr_hit2(d["fingertip_radius"]), d["object"], np.array(d["q"]), np.array(d["wrist"])


def test_good_grasp_holds_and_missed_grasp_fails(grasp):
    hand, o, q, wrist = grasp
    params = physics.PhysicsConfig()
    good = physics.validate_grasps(hand, gj.cylinder(o["radius"], o["height"]), o["mass"], q, wrist, params)
    assert good.success.tolist() == [True], (good.displacement, good.rotation)
    assert np.all(good.displacement < params.max_displacement)
    assert good.initial_penetration[0] < _SURFACE_TOL_M  # the optimizer's grasp touches, no overlap

    # the fingertips 1 cm from the surface: ⌀2 cm instead of ⌀4 cm, same posture
    thin = gj.cylinder(o["radius"] - 0.01, o["height"])
    tips = np.asarray(gj.fingertip_positions(hand, q, wrist))
    assert np.allclose(np.asarray(gj.signed_distance(thin, tips)) - float(hand.fingertip_radius), 0.01, atol=_SURFACE_TOL_M)
    miss = physics.validate_grasps(hand, thin, o["mass"], q, wrist, params)
    assert miss.success.tolist() == [False]
    assert np.sum(~miss.direction_ok) >= 4  # nothing holds it: most pushes carry it away
    assert np.max(miss.displacement) > 1.0


def test_physics_config_validated():
    with pytest.raises(ConfigError, match="physics.max_rotation"):
        config_from_dict({"physics": {"max_rotation": 4.0}})
    with pytest.raises(ConfigError, match="physics.kp"):
        config_from_dict({"physics": {"kp": -1.0}})
    with pytest.raises(ConfigError, match="contact_check.unsupported"):
        config_from_dict({"contact_check": {"unsupported": "zero"}})
    with pytest.raises(ConfigError, match="physics.squeez"):
        config_from_dict({"physics": {"squeez": 0.001}})


def test_bad_input_raises(grasp):
    hand, o, q, wrist = grasp
    obj = gj.cylinder(o["radius"], o["height"])
    with pytest.raises(ValueError, match="wrist"):
        physics.validate_grasps(hand, obj, o["mass"], q[None], np.zeros((1, 5)))
    with pytest.raises(ValueError, match="mass"):
        physics.validate_grasps(hand, obj, 0.0, q, wrist)


def test_no_grasps_gives_an_empty_report(grasp):
    """Zero grasps (a sweep's feasible set can be empty) return an empty report: mujoco.rollout
    itself segfaults on zero rollouts, which took the whole process down before."""
    hand, o, q, wrist = grasp
    rep = physics.validate_grasps(hand, gj.cylinder(o["radius"], o["height"]), o["mass"], np.zeros((0, 15)),
                                  np.zeros((0, 6)))
    assert rep.displacement.shape == (0, 6) and rep.direction_ok.shape == (0, 6) and rep.success.shape == (0,)
    summary = physics.physics_summary(rep, physics.PhysicsConfig())
    assert summary["grasps"] == 0 and summary["success_rate"] is None


def test_a_diverging_simulation_is_unstable_not_a_drop(grasp):
    """Stiff servos on a coarse time step make MuJoCo diverge: the grasp is reported unstable (its
    speed beyond what the push and the servos can give it), never held; a grasp that lets go in a
    stable simulation is a drop: the object flies off at most at the push's own a t (20 m/s here)."""
    import dataclasses

    hand, o, q, wrist = grasp
    obj = gj.cylinder(o["radius"], o["height"])
    params = physics.PhysicsConfig()
    stiff = dataclasses.replace(params, timestep=0.05, kp=1e5)
    rep = physics.validate_grasps(hand, obj, o["mass"], q, wrist, stiff)
    assert rep.unstable.tolist() == [True] and rep.success.tolist() == [False]
    assert rep.max_speed.max() > physics.speed_bound(stiff)
    summary = physics.physics_summary(rep, stiff)
    assert summary["outcomes"] == {"held": 0, "dropped": 0, "unstable": 1}

    thin = gj.cylinder(o["radius"] - 0.01, o["height"])
    drop = physics.validate_grasps(hand, thin, o["mass"], q, wrist, params)
    assert drop.unstable.tolist() == [False] and drop.success.tolist() == [False]
    a_t = params.force_accel * params.force_time
    assert a_t * _FREE_FLIGHT[0] < drop.max_speed.max() <= a_t * _FREE_FLIGHT[1]  # free flight under the push
    assert physics.physics_summary(drop, params)["outcomes"] == {"held": 0, "dropped": 1, "unstable": 0}
    held = physics.validate_grasps(hand, obj, o["mass"], q, wrist, params)
    assert physics.physics_summary(held, params)["outcomes"] == {"held": 1, "dropped": 0, "unstable": 0}


# --- the internal squeeze (issue 33): balanced internal forces, commanded as joint torques ---------


def _contacts(hand, obj, q, wrist):
    """Contacts of the fingertip spheres, computed here without graspjax.verify: c_i = E_i + r n̂_i."""
    from graspjax.model.surfaces import surface_normal

    tips = np.asarray(gj.fingertip_positions(hand, q, wrist))
    n = np.asarray(surface_normal(obj, tips))
    p = tips + float(hand.fingertip_radius) * n
    R = np.asarray(gj.contact_frames(n))
    return p, R


def test_internal_squeeze_is_balanced_inside_the_cones_and_commanded_exactly(grasp):
    """f_int = c ½ Σ_k f_k*: no net force or moment on the object (summed directly, no grasp
    matrix), inside every friction cone, every f_k* resisting its push, and the commanded joint
    torques kp (q_target - q) = Jᵀ f_int give back f_int at the contacts (J⁻ᵀ τ)."""
    hand, o, q, wrist = grasp
    obj = gj.cylinder(o["radius"], o["height"], mass=o["mass"])
    mu, kp = 0.8, 20.0
    sq = squeeze.internal_squeeze(hand, obj, o["mass"], q, wrist, mu=mu, kp=kp, force_accel=10.0, factor=2.0)
    p, R = _contacts(hand, obj, q, wrist)
    assert np.allclose(sq.p_world_contact[0], p, atol=_TOL_SAME) and np.allclose(sq.R_world_contact[0], R, atol=_TOL_SAME)
    f = sq.f_int[0].reshape(-1, 3)
    f_world = np.einsum("cij,cj->ci", R, f)
    com = np.asarray(obj.position)
    assert np.abs(f_world.sum(0)).max() < _NET_FORCE_N  # net force [N]
    assert np.abs(np.cross(p - com, f_world).sum(0)).max() < _NET_MOMENT_N_M  # net moment [N m]
    assert sq.wrench_residual[0] < _NET_FORCE_N
    # inside the cones, with margin, and a real grip (every finger presses)
    assert np.all(mu * f[:, 0] - np.linalg.norm(f[:, 1:], axis=1) > 0.05)
    assert sq.cone_margin[0] > 0.05 and np.all(f[:, 0] > 0.5) and not sq.unresisted.any()
    # each f_k* resists push k: G f_k* = -w_k, and it is in the cones
    G = np.asarray(gj.grasp_matrix(p, None, com, frames=R))
    from graspjax.model.objects import push_wrenches

    W = np.asarray(push_wrenches(obj, 10.0))
    assert np.abs(np.einsum("ij,kj->ki", G, sq.push_forces[0]) + W).max() < _PUSH_TOL
    fk = sq.push_forces[0].reshape(6, -1, 3)
    assert np.all(mu * fk[..., 0] - np.linalg.norm(fk[..., 1:], axis=-1) > -_PUSH_TOL)
    # c = 1 is the least grip of this form: f_int/2 + (f_k* - f_kbar*)/2 resists push k inside the cones
    for k in range(6):
        kbar = k + 1 if k % 2 == 0 else k - 1
        g = 0.5 * sq.f_int[0] + 0.5 * (sq.push_forces[0, k] - sq.push_forces[0, kbar])
        assert np.abs(G @ g + W[k]).max() < _PUSH_TOL
        gc = g.reshape(-1, 3)
        assert np.all(mu * gc[:, 0] - np.linalg.norm(gc[:, 1:], axis=1) > -_PUSH_TOL)
    # the servo targets command exactly these torques, and the torques exactly these forces
    J = np.asarray(gj.hand_jacobian(hand, q, wrist, R, p))
    assert np.allclose(sq.torque[0], J.T @ sq.f_int[0], atol=_TOL_SAME)
    assert not sq.clipped[0]
    assert np.allclose(kp * (sq.targets[0] - q), sq.torque[0], atol=_TOL_TARGETS_N_M)
    assert np.allclose(np.linalg.solve(J.T, sq.torque[0]), sq.f_int[0], atol=_TOL_SOLVE_N)
    # the factor scales the grip linearly; given contacts are used as given
    sq1 = squeeze.internal_squeeze(hand, obj, o["mass"], q, wrist, mu=mu, kp=kp, factor=1.0,
                                   p_world_contact=p[None], R_world_contact=R[None])
    assert np.allclose(2.0 * sq1.f_int, sq.f_int, atol=_TOL_LINEAR_N)
    with pytest.raises(ValueError, match="R_world_contact"):
        squeeze.internal_squeeze(hand, obj, o["mass"], q, wrist, mu=mu, kp=kp, R_world_contact=R)


def test_internal_squeeze_barely_moves_the_object(grasp):
    """The optimizer's grasp of tests/data squeezed by its internal forces: the object moves well
    under a millimetre in the squeeze (the old normal squeeze shoves it ~2 mm), the fingertips press
    with about the commanded forces, and it holds all six pushes."""
    import dataclasses

    hand, o, q, wrist = grasp
    obj = gj.cylinder(o["radius"], o["height"])
    params = physics.PhysicsConfig()
    assert params.squeeze_mode == "internal"
    rep = physics.validate_grasps(hand, obj, o["mass"], q, wrist, params)
    assert rep.success.tolist() == [True] and rep.unstable.tolist() == [False]
    assert rep.squeeze_displacement[0] < _SQUEEZE_DISPLACEMENT_M, rep.squeeze_displacement
    commanded = rep.internal_force[0, 0::3]  # [N] 2.2, 1.1, 1.3, 2.6, 2.1 here; MuJoCo: 2.2, 1.0, 1.1, 1.6, 2.1
    assert np.all(rep.squeeze_force[0] > 0.5) and np.all(commanded > 0.5)  # every finger presses
    assert abs(rep.squeeze_force[0].sum() / commanded.sum() - 1.0) < _RTOL_SQUEEZE_FORCE, (rep.squeeze_force, commanded)
    assert rep.squeeze_friction_use[0] < 1.0 and not rep.unresisted.any() and not rep.squeeze_clipped.any()
    summary = physics.physics_summary(rep, params)
    assert summary["squeeze"]["mode"] == "internal" and "internal" in summary["protocol"]
    normal = physics.validate_grasps(hand, obj, o["mass"], q, wrist, dataclasses.replace(params, squeeze_mode="normal"))
    assert normal.internal_force is None and normal.squeeze_clipped is None
    assert normal.squeeze_displacement[0] > 3 * rep.squeeze_displacement[0], (normal.squeeze_displacement,
                                                                              rep.squeeze_displacement)


def test_squeeze_and_solver_options_validated():
    for key, value in (("squeeze_mode", "hard"), ("squeeze_factor", 0.0), ("squeeze_factor", float("inf")),
                       ("impratio", 0.5), ("noslip_iterations", -1), ("noslip_iterations", 10**6)):
        with pytest.raises(ConfigError, match=f"physics.{key}"):
            config_from_dict({"physics": {key: value}})
    cfg = config_from_dict({"physics": {"squeeze_mode": "normal", "squeeze_factor": 1.5, "impratio": 1.0,
                                        "noslip_iterations": 0}})
    assert (cfg.physics.squeeze_mode, cfg.physics.squeeze_factor, cfg.physics.impratio,
            cfg.physics.noslip_iterations) == ("normal", 1.5, 1.0, 0)


def test_named_protocols_and_engines():
    """[physics] protocol = "dexgraspbench" simulates 0.1 kg with μ 0.6 / 0.02 torsional on every geom
    (read back from the MuJoCo model); "graspjax" keeps the configured mass and the hand's 0.8 / 0.02;
    engine "auto" is C on a CPU; bad names are rejected with the field named."""
    import mujoco

    hand, obj = gj.dlr_hit2(0.01), gj.cylinder(0.02, 0.1)
    for name, mass, mu in (("graspjax", 0.2, 0.8), ("dexgraspbench", 0.1, 0.6)):
        params = config_from_dict({"physics": {"protocol": name}}).physics
        m = physics.protocol_mass(params, 0.2)
        model = mujoco.MjModel.from_xml_string(physics.physics_model_xml(hand, obj, m,
                                                                         friction=physics.protocol_friction(params)))
        assert m == mass and model.body_mass[model.body("object").id] == mass
        assert np.all(model.geom_friction[:, 0] == mu) and np.all(model.geom_friction[:, 1] == 0.02)
        assert squeeze.simulation_friction(model) == mu
        assert name in physics.physics_summary(physics.validate_grasps(hand, obj, 0.2, np.zeros((0, 15)),
                                                                       np.zeros((0, 6)), params), params)["protocol"]
    assert physics.resolve_engine("auto") == "c" and physics.resolve_engine("mjx") == "mjx"
    with pytest.raises(ValueError, match="engine"):
        physics.resolve_engine("warp")
    for key, value in (("protocol", "bodex"), ("engine", "warp")):
        with pytest.raises(ConfigError, match=f"physics.{key}"):
            config_from_dict({"physics": {key: value}})
