"""The physics test on MJX (graspjax.verify.mjx_physics) against the C validator.

Same grasps, same protocol (shortened pushes so that the CPU runs it: 0.1 s squeeze, 0.2 s
pushes -- a dropped object moves a t²/2 = 0.2 m and turns far in that time), the verdicts of both
engines must be equal. MJX on the CPU is slow (tens of ms per world step on the 2-core CPU, and
a compilation of ~1.5 min), so every simulating test shares one batch shape (24 worlds) and
hence one compiled program, and is marked slow.
"""

import dataclasses
import json
import os
import pathlib

import numpy as np
import pytest

import graspjax as gj
from graspjax.verify import mjx_physics, physics

_DATA = pathlib.Path(__file__).parent / "data" / "grasp_cylinder_4cm_collision_free.json"
_BATCH = 24  # worlds per chunk in every test: one compilation for the file


# the tests that simulate (one shared batch and one compilation): slow, and outside CI's budget
_MJX_SIMULATION = pytest.mark.skipif(
    not os.environ.get("GRASPJAX_MJX_PHYSICS_TESTS"),
    reason="~4-6 min of MJX compilation and simulation on the 2-core CPU, over CI's 20-minute budget; "
    "set GRASPJAX_MJX_PHYSICS_TESTS=1 to run it")

@pytest.fixture(scope="module")
def scene():
    d = json.loads(_DATA.read_text())
    o = d["object"]
    return gj.dlr_hit2(d["fingertip_radius"]), gj.cylinder(o["radius"], o["height"]), o["mass"], np.array(d["q"]), \
        np.array(d["wrist"])


def _short(params=physics.PhysicsConfig()):
    return dataclasses.replace(params, squeeze_time=0.1, force_time=0.2)


def _grasps(q, wrist):
    """The optimizer's grasp (held), the same with the flexion joints opened by 0.15, 0.4 and 0.8 rad
    (fingertips off the surface; clipped at the joint limits)."""
    qs = [q]
    for dq in (0.15, 0.4, 0.8):
        qo = q.copy()
        qo[1::3] -= dq
        qo[2::3] -= dq
        qs.append(qo)
    qs = np.maximum(np.stack(qs), np.asarray(gj.dlr_hit2(0.01).q_min))
    return qs, np.repeat(wrist[None], len(qs), axis=0)


@pytest.fixture(scope="module")
def reports(scene):
    hand, obj, mass, q, wrist = scene
    qs, ws = _grasps(q, wrist)
    params = _short()
    rep_c = physics.validate_grasps(hand, obj, mass, qs, ws, params)
    rep_m = physics.validate_grasps(hand, obj, mass, qs, ws, params, engine="mjx", batch=_BATCH)
    return rep_c, rep_m


@_MJX_SIMULATION
@pytest.mark.slow
def test_mjx_verdicts_equal_c(reports):
    rep_c, rep_m = reports
    # in C: [held, dropped, held, dropped] (0.4 rad: the squeeze target is clipped at the joint
    # limit and the servos close the hand on the object again)
    assert rep_c.success[0] and rep_c.success.any() and not rep_c.success.all()  # both outcomes
    assert rep_m.success.tolist() == rep_c.success.tolist(), (rep_m.displacement, rep_m.rotation)
    assert rep_m.unstable.tolist() == rep_c.unstable.tolist() == [False] * 4
    assert np.array_equal(rep_m.direction_ok, rep_c.direction_ok)
    # the held grasp: the object stays within a millimetre in both engines
    assert rep_m.displacement[0].max() < 1e-3 and rep_c.displacement[0].max() < 1e-3
    assert rep_m.squeeze_displacement[0] < 0.5e-3
    # the squeeze grips: every fingertip presses in MJX too, with about the total force of C
    assert np.all(rep_m.squeeze_force[0] > 0.3)
    assert abs(rep_m.squeeze_force[0].sum() / rep_c.squeeze_force[0].sum() - 1.0) < 0.2
    # the same squeeze targets (host side) and the same initial penetration (C, full model)
    assert np.array_equal(rep_m.internal_force, rep_c.internal_force)
    assert np.array_equal(rep_m.initial_penetration, rep_c.initial_penetration)


@_MJX_SIMULATION
@pytest.mark.slow
def test_report_shapes_and_dtypes(reports):
    rep_c, rep_m = reports
    for name in ("displacement", "rotation", "direction_ok", "success", "squeeze_displacement", "initial_penetration",
                 "squeeze_penetration", "max_speed", "unstable", "squeeze_force", "squeeze_friction_use",
                 "internal_force", "unresisted", "squeeze_clipped"):
        a, b = getattr(rep_m, name), getattr(rep_c, name)
        assert isinstance(a, np.ndarray) and a.shape == b.shape and a.dtype == b.dtype, name
        if a.dtype.kind == "f":
            assert np.all(np.isfinite(a)), name
    assert rep_m.timings["engine"] == "mjx" and rep_m.timings["batch"] == _BATCH
    assert rep_m.timings["steps"] == rep_c.timings["steps"]
    summary = physics.physics_summary(rep_m, _short())
    assert summary["outcomes"]["held"] == int(rep_c.success.sum())
    assert summary["outcomes"]["dropped"] == int((~rep_c.success).sum())


@_MJX_SIMULATION
@pytest.mark.slow
def test_a_diverging_simulation_is_unstable_not_a_drop(scene):
    """Stiff servos on a coarse step (as in tests/test_physics.py) diverge in MJX too: reported
    unstable -- a non-finite state or a speed beyond the bound --, never held, not dropped."""
    hand, obj, mass, q, wrist = scene
    stiff = dataclasses.replace(physics.PhysicsConfig(), timestep=0.05, kp=1e5)
    rep = mjx_physics.validate_grasps_mjx(hand, obj, mass, q, wrist, stiff, batch=_BATCH)
    assert rep.unstable.tolist() == [True] and rep.success.tolist() == [False]
    assert not np.all(rep.max_speed <= physics.speed_bound(stiff))  # inf/NaN or above the bound
    summary = physics.physics_summary(rep, stiff)
    assert summary["outcomes"] == {"held": 0, "dropped": 0, "unstable": 1}


def test_model_prunes_pairs_and_adds_the_palm_proxy(scene):
    import mujoco
    from mujoco.mjx._src import collision_driver

    hand, obj, mass, _, _ = scene
    model_c = mujoco.MjModel.from_xml_string(physics.physics_model_xml(hand, obj, mass))
    model = mujoco.MjModel.from_xml_string(mjx_physics.mjx_physics_xml(hand, obj, mass))

    def pairs(m):
        return {tuple(sorted((m.geom(a).name, m.geom(b).name))) for a, b, _ in collision_driver.geom_pairs(m)}

    full, pruned = pairs(model_c), pairs(model)
    assert ("object", "palm") in full and ("object", "palm") not in pruned  # MJX has no box-cylinder
    assert ("object_proxy", "palm") in pruned
    assert pruned - {("object_proxy", "palm")} < full and len(pruned) < 0.6 * len(full)
    for a, b in pruned:  # every pair MJX keeps has a collision function
        ta, tb = model.geom_type[model.geom(a).id], model.geom_type[model.geom(b).id]
        assert collision_driver.has_collision_fn(*sorted((ta, tb)))
    kept = {p for p in full if "object" in p} - {("object", "palm")}
    assert kept <= pruned  # every hand geom against the object, fingertips included
    # same bodies and masses: the proxy is massless
    assert np.allclose(model.body_mass, model_c.body_mass) and np.allclose(model.body_inertia, model_c.body_inertia)
    assert model.opt.noslip_iterations == 0 and model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    assert model.opt.impratio == physics.PhysicsConfig().impratio == 10.0 and model.opt.solver == mujoco.mjtSolver.mjSOL_CG


def test_bad_input_raises(scene):
    hand, obj, mass, q, wrist = scene
    with pytest.raises(ValueError, match="wrist"):
        mjx_physics.validate_grasps_mjx(hand, obj, mass, q[None], np.zeros((1, 5)))
    with pytest.raises(ValueError, match="q"):
        mjx_physics.validate_grasps_mjx(hand, obj, mass, np.full(15, np.nan), wrist)
    with pytest.raises(ValueError, match="batch"):
        mjx_physics.validate_grasps_mjx(hand, obj, mass, q, wrist, batch=0)
    with pytest.raises(ValueError, match="engine"):
        physics.validate_grasps(hand, obj, mass, q, wrist, engine="warp")


def test_no_grasps_gives_an_empty_report(scene):
    hand, obj, mass, _, _ = scene
    rep = physics.validate_grasps(hand, obj, mass, np.zeros((0, 15)), np.zeros((0, 6)), engine="mjx")
    assert rep.displacement.shape == (0, 6) and rep.success.shape == (0,) and rep.unstable.shape == (0,)
    assert rep.internal_force.shape == (0, 15)
    summary = physics.physics_summary(rep, physics.PhysicsConfig())
    assert summary["grasps"] == 0 and summary["simulator"].startswith("MJX")


def test_pair_sets_and_solver_settings_reach_the_mjx_model(scene):
    """[physics] mjx_pairs / mjx_iterations / mjx_tolerance: "object" keeps exactly the grasp set's
    pairs that involve the object (or its palm proxy), and the solver options are the config's."""
    import mujoco
    from mujoco.mjx._src import collision_driver

    hand, obj, mass, _, _ = scene

    def pairs(m):
        return {tuple(sorted((m.geom(a).name, m.geom(b).name))) for a, b, _ in collision_driver.geom_pairs(m)}

    grasp = mujoco.MjModel.from_xml_string(mjx_physics.mjx_physics_xml(hand, obj, mass))
    params = dataclasses.replace(physics.PhysicsConfig(), mjx_pairs="object", mjx_iterations=20, mjx_tolerance=1e-6)
    only = mujoco.MjModel.from_xml_string(mjx_physics.mjx_physics_xml(hand, obj, mass, params))
    with_object = {p for p in pairs(grasp) if "object" in p or "object_proxy" in p}
    assert pairs(only) == with_object and len(with_object) < len(pairs(grasp))
    assert any("palm" in p and "object_proxy" in p for p in pairs(only))  # the palm still meets the cylinder
    assert only.opt.iterations == 20 and only.opt.ls_iterations == 10 and only.opt.tolerance == 1e-6
    assert grasp.opt.iterations == 100 and grasp.opt.tolerance == 1e-8  # the defaults: MuJoCo's
    assert only.opt.solver == mujoco.mjtSolver.mjSOL_CG
    for bad, match in (({"mjx_pairs": "all"}, "mjx_pairs"), ({"mjx_iterations": 0}, "mjx_iterations"),
                       ({"mjx_tolerance": 0.0}, "mjx_tolerance")):
        with pytest.raises(gj.io.config.ConfigError, match=match):
            dataclasses.replace(physics.PhysicsConfig(), **bad).validate()
