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
from graspjax.verify import physics
from graspjax.io.config import ConfigError, config_from_dict

_DATA = pathlib.Path(__file__).parent / "data" / "grasp_cylinder_4cm_collision_free.json"


@pytest.fixture(scope="module")
def grasp():
    d = json.loads(_DATA.read_text())
    return gj.dlr_hit2(d["fingertip_radius"]), d["object"], np.array(d["q"]), np.array(d["wrist"])


def test_good_grasp_holds_and_missed_grasp_fails(grasp):
    hand, o, q, wrist = grasp
    params = physics.PhysicsParams()
    good = physics.validate_grasps(hand, gj.cylinder(o["radius"], o["height"]), o["mass"], q, wrist, params)
    assert good.success.tolist() == [True], (good.displacement, good.rotation)
    assert np.all(good.displacement < params.max_displacement)
    assert good.initial_penetration[0] < 1e-6  # the optimizer's grasp touches, no overlap

    # the fingertips 1 cm from the surface: ⌀2 cm instead of ⌀4 cm, same posture
    thin = gj.cylinder(o["radius"] - 0.01, o["height"])
    tips = np.asarray(gj.fingertip_positions(hand, q, wrist))
    assert np.allclose(np.asarray(gj.signed_distance(thin, tips)) - float(hand.fingertip_radius), 0.01, atol=1e-6)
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
    summary = physics.physics_summary(rep, physics.PhysicsParams())
    assert summary["grasps"] == 0 and summary["success_rate"] is None


def test_a_diverging_simulation_is_unstable_not_a_drop(grasp):
    """Stiff servos on a coarse time step make MuJoCo diverge: the grasp is reported unstable (its
    speed beyond what the push and the servos can give it), never held; a grasp that lets go in a
    stable simulation is a drop: the object flies off at most at the push's own a t (20 m/s here)."""
    import dataclasses

    hand, o, q, wrist = grasp
    obj = gj.cylinder(o["radius"], o["height"])
    params = physics.PhysicsParams()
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
    assert a_t * 0.9 < drop.max_speed.max() <= a_t * 1.01  # free flight under the push
    assert physics.physics_summary(drop, params)["outcomes"] == {"held": 0, "dropped": 1, "unstable": 0}
    held = physics.validate_grasps(hand, obj, o["mass"], q, wrist, params)
    assert physics.physics_summary(held, params)["outcomes"] == {"held": 1, "dropped": 0, "unstable": 0}
