"""The verification stage for a hand read from an MJCF file (graspjax.verify with an MJCFHand):
the grasp scene, the MJX contact check and the C physics test.

Hands: the DLR/HIT II written as a file by graspjax itself (``write_hand_mjcf``, 10 mm fingertip
spheres), which must give what the built-in HandModel gives; the Allegro of graspjax/assets; and
a small two-finger hand written here with what real files have and the other two lack (degrees,
a ``<frame>``, unnamed elements, a visual mesh in a sub-directory, a coupling with an offset, a wrist
slide, a motor, an unrelated body and a floor, a fingertip that is a capsule's end).

The MJX compilations (~15-20 s each on the 2-core CPU) and the internal squeeze's batched GFO
(~15-20 s per hand type) dominate: the quick tests compile MJX once (the Allegro) and run the
physics with the normal squeeze on a short protocol; the full comparisons are marked slow.
"""

import json
import os
import pathlib

import jax
import mujoco
import numpy as np
import pytest

import graspjax as gj
from graspjax.model import mjcf_kinematics as mk
from graspjax.model.kinematics import rotation_xyz_fixed
from graspjax.model.mjcf_hand import hand_from_mjcf
from graspjax.verify import (
    mjcf,
    mjcf_file,
    mjcf_file_models,
    mjx_check,
    mjx_model,
    physics,
)

_DATA = pathlib.Path(__file__).parent / "data" / "grasp_cylinder_4cm_collision_free.json"
_ALLEGRO = pathlib.Path(gj.__file__).parent / "assets" / "allegro_right.xml"

_TIP_TOL = 1e-9  # [m] the scene's C MuJoCo tip sites against mjcf_kinematics.tip_positions
_SAME = 1e-12  # [m] the DLR/HIT II file and the built-in model: the same compiled numbers
_MJX_SAME = 1e-6  # [m] their MJX check distances (measured: 0, the same model)
_DISPLACEMENT_SAME = 1e-6  # [m] their physics displacements (measured: 0, the same scene)
_TOUCHING = 1e-12  # [m] the Allegro grasp's fingertips on its sphere (constructed so)
_DROP = 0.1  # [m] a free object pushed for 0.2 s at 10 m/s^2 moves 0.2 m
_SHORT = {"squeeze_time": 0.1, "force_time": 0.2}  # a shortened protocol for the quick tests
# a posture of the Allegro whose four fingertips lie on one sphere of radius ~3.7 cm that no link enters
_Q_ALLEGRO = np.array([-0.2604, 0.6602, 0.4427, 0.2887, 0.0783, 0.2895, 0.7136, 0.8503, -0.0063, 0.6514,
                       0.7213, 0.7183, 1.3533, 0.4428, 0.7482, 0.872])
_W_ALLEGRO = np.array([0.01, -0.02, 0.03, 0.2, -0.1, 0.3])
_ALLEGRO_PALM_CENTRE = np.array([-0.0093, 0.0, 0.0475])  # [m] in {W}: the palm box (allegro_right.xml)

# a small hand with what the two others lack (module docstring); angles in degrees
_TINY = """<mujoco model="tiny">
  <compiler angle="degree" meshdir="parts" autolimits="true"/>
  <option timestep="0.005"/>
  <default>
    <default class="hand"><joint damping="0.1" axis="1 0 0" range="-10 80"/>
      <geom condim="4" friction="0.9 0.02 0.0001"/></default>
  </default>
  <asset><mesh name="shell" file="shell.obj"/></asset>
  <worldbody>
    <geom name="floor" type="plane" size="1 1 0.1" pos="0 0 -1"/>
    <body name="table" pos="0 0 -0.5"><joint type="slide" axis="0 0 1"/><geom type="box" size="0.3 0.3 0.01"/></body>
    <frame pos="0.1 0.2 0.3" euler="10 20 30">
      <body name="base" childclass="hand" pos="0.05 0 0" euler="0 90 0">
        <joint name="rail" type="slide" axis="1 0 0" range="-1 1"/>
        <geom type="box" size="0.02 0.04 0.01" mass="0.2"/>
        <geom type="mesh" mesh="shell" contype="0" conaffinity="0" mass="0.01"/>
        <body name="a1" pos="0 0.02 0.01">
          <joint name="a1j"/>
          <geom type="capsule" fromto="0 0 0 0 0 0.04" size="0.008"/>
          <body pos="0 0 0.04" euler="5 0 0">
            <joint/>
            <geom type="capsule" fromto="0 0 0 0 0 0.03" size="0.008"/>
            <site name="a_tip" pos="0 0 0.03"/>
          </body>
        </body>
        <body name="b1" pos="0 -0.02 0.01" euler="0 0 180">
          <joint name="b1j"/>
          <geom name="b_prox" type="capsule" fromto="0 0 0 0 0 0.04" size="0.008"/>
          <body name="b2" pos="0 0 0.04">
            <joint name="b2j"/>
            <geom type="capsule" fromto="0 0 0 0 0 0.021" size="0.008"/>
            <geom name="b_tip" type="sphere" pos="0 0 0.03" size="0.009"/>
            <site name="b_tip" pos="0 0 0.03"/>
          </body>
        </body>
      </body>
    </frame>
  </worldbody>
  <equality><joint joint1="b2j" joint2="b1j" polycoef="0.1 0.8 0 0 0"/></equality>
  <actuator><motor joint="a1j" gear="2"/><position joint="rail" kp="5"/></actuator>
  <sensor><jointpos joint="rail"/><jointpos joint="a1j"/></sensor>
  <keyframe><key qpos="0 0 0 0 0 0"/></keyframe>
</mujoco>
"""
_TETRAHEDRON = "v 0 0 0\nv 0.03 0 0\nv 0 0.03 0\nv 0 0 0.01\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n"


# the two full DLR/HIT II file-vs-built-in comparisons (MJX check, physics protocol): ~1-1.5 min each
# of compilation on the 2-core CPU, outside CI's 20-minute budget since 2026-12-25 (the suite ran
# 17 min 55 s with them); they passed there, and in every run that sets the variable
_FULL = pytest.mark.skipif(
    not os.environ.get("GRASPJAX_FILE_HAND_FULL_TESTS"),
    reason="~1-1.5 min each of compilation on the 2-core CPU, over CI's 20-minute budget; "
    "set GRASPJAX_FILE_HAND_FULL_TESTS=1 to run them")


@pytest.fixture(scope="module")
def stored():
    d = json.loads(_DATA.read_text())
    o = d["object"]
    obj = gj.cylinder(o["radius"], o["height"], position=o["position"], orientation=o["orientation"], mass=o["mass"])
    return gj.dlr_hit2(d["fingertip_radius"]), obj, o["mass"], np.array(d["q"]), np.array(d["wrist"])


@pytest.fixture(scope="module")
def dlr_file(stored, tmp_path_factory):
    """The DLR/HIT II as an MJCFHand, from the file graspjax writes."""
    path = mjcf.write_hand_mjcf(tmp_path_factory.mktemp("dlr") / "dlr_hit2.xml", stored[0])
    return hand_from_mjcf(path)


@pytest.fixture(scope="module")
def allegro():
    return hand_from_mjcf(_ALLEGRO)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    d = tmp_path_factory.mktemp("tiny")
    (d / "parts").mkdir()
    (d / "parts" / "shell.obj").write_text(_TETRAHEDRON)
    (d / "tiny.xml").write_text(_TINY)
    return hand_from_mjcf(d / "tiny.xml")


@pytest.fixture(scope="module")
def tiny_on_arm(tiny):
    """The tiny hand on an arm: its wrist body inside a body with a joint, inheriting its childclass."""
    text = _TINY.replace('<frame pos="0.1 0.2 0.3" euler="10 20 30">', '<body name="arm" childclass="hand" pos="0 0 0.2">'
                         '<joint name="shoulder" axis="0 1 0" range="-90 90"/><geom type="capsule" fromto="0 0 0 0 0 -0.2" '
                         'size="0.01"/><frame pos="0.1 0.2 0.3" euler="10 20 30">')
    text = text.replace("</frame>", "</frame></body>").replace('<body name="base" childclass="hand"', '<body name="base"')
    path = pathlib.Path(tiny.source).with_name("tiny_arm.xml")
    path.write_text(text)
    return hand_from_mjcf(path, wrist_body="base")


def _dlr_postures(hand, obj, q, wrist):
    """The stored grasp, index and middle abducted into each other, the palm at the object's centre,
    the wrist 1 cm back, the wrist 20 cm back (tests/test_mjx_check.py's, plus one far away)."""
    R_world_wrist = np.asarray(rotation_xyz_fixed(wrist[3:]))
    q_cross = q.copy()
    q_cross[3], q_cross[6] = 0.26, -0.26
    q_cross[4], q_cross[5] = q[7], q[8]
    w_palm, w_back, w_far = wrist.copy(), wrist.copy(), wrist.copy()
    w_palm[:3] = np.asarray(obj.position) - R_world_wrist @ np.asarray(hand.palm_center)
    w_back[:3] -= 0.01 * R_world_wrist[:, 0]
    w_far[:3] -= 0.2 * R_world_wrist[:, 0]
    return np.stack([q, q_cross, q, q, q]), np.stack([wrist, wrist, w_palm, w_back, w_far])


def _allegro_grasp(hand):
    """(sphere, q (3, 16), wrist (3, 6)): the sphere through the four fingertip centres of _Q_ALLEGRO
    (radius less the tip radius: they touch it), and the postures touching, with the palm box
    centred in the sphere, and 30 cm back along the fingers."""
    P = np.asarray(mk.tip_positions(hand, _Q_ALLEGRO, _W_ALLEGRO))
    centre = np.linalg.solve(2 * (P[1:] - P[0]), np.sum(P[1:] ** 2 - P[0] ** 2, axis=1))
    r_tip = float(np.asarray(hand.fingertip_radius)[0])
    sphere = gj.sphere(float(np.linalg.norm(P[0] - centre)) - r_tip, position=centre)
    R_world_wrist = np.asarray(rotation_xyz_fixed(_W_ALLEGRO[3:]))
    w_in, w_far = _W_ALLEGRO.copy(), _W_ALLEGRO.copy()
    w_in[:3] = centre - R_world_wrist @ _ALLEGRO_PALM_CENTRE
    w_far[:3] -= 0.3 * R_world_wrist[:, 2]
    return sphere, np.stack([_Q_ALLEGRO] * 3), np.stack([_W_ALLEGRO, w_in, w_far])


def _tips_at_key(path, hand, key):
    model = mujoco.MjModel.from_xml_path(str(path))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key(key).id)
    mujoco.mj_forward(model, data)
    tips = []
    for name, kind, body in zip(hand.tip_names, hand.tip_kinds, hand.tip_body):
        tips.append(data.site_xpos[model.site(name).id] if kind == "site"
                    else data.xpos[model.body(mjcf_file.model_name(hand.body_names[body])).id])
    return model, data, np.array(tips)


# --- the scene ----------------------------------------------------------------------------------


def test_scene_of_a_file_hand_opens_in_the_grasp(stored, dlr_file, allegro, tiny, tiny_on_arm, tmp_path):
    """best.xml of a file hand: written in another directory than the hand file, it opens with
    from_xml_path; at each keyframe the C MuJoCo tip sites are the JAX tips to 1e-9 m, the
    couplings hold and the position servos' targets are the joints' positions."""
    _, obj, _, q, wrist = stored
    rng = np.random.default_rng(7)
    for hand in (dlr_file, allegro, tiny_on_arm, tiny):
        lo, hi = np.asarray(hand.q_min), np.asarray(hand.q_max)
        q_h = q if hand is dlr_file else lo + (hi - lo) * rng.uniform(0.1, 0.9, hand.n_q)
        q0 = lo + (hi - lo) * rng.uniform(0.1, 0.9, hand.n_q)
        w0 = wrist + rng.normal(0.0, 0.05, 6)
        out = tmp_path / pathlib.Path(hand.source).stem / "best.xml"
        out.parent.mkdir()
        mjcf.write_scene_mjcf(out, hand, obj, q_h, wrist, q_initial=q0, wrist_initial=w0,
                              contacts=np.zeros((hand.n_fingers, 3)))
        for key, q_k, w_k in (("grasp", q_h, wrist), ("initial", q0, w0)):
            model, data, tips = _tips_at_key(out, hand, key)
            np.testing.assert_allclose(tips, np.asarray(mk.tip_positions(hand, q_k, w_k)), rtol=0, atol=_TIP_TOL)
            joint_rows = [r for r in range(data.nefc) if data.efc_type[r] == mujoco.mjtConstraint.mjCNSTR_EQUALITY
                          and model.eq_type[data.efc_id[r]] == mujoco.mjtEq.mjEQ_JOINT]
            assert np.all(np.abs(data.efc_pos[joint_rows]) < _TIP_TOL)  # the couplings hold in the keyframe
        for a in mjcf_file_models.servo_joints(model):  # ctrl of the last keyframe read: the joints' positions
            adr = model.jnt_qposadr[model.actuator_trnid[a, 0]]
            assert data.ctrl[a] == pytest.approx(model.actuator_gear[a, 0] * data.qpos[adr], abs=1e-12)
        assert model.geom("object").id >= 0 and model.equality("wrist_hold").id >= 0
        original = mujoco.MjModel.from_xml_path(hand.source)  # the joints keep their classes' ranges and damping
        for name in hand.joint_names:
            j, j0 = model.joint(mjcf_file.model_name(name)), original.joint(name) if "<" not in name else None
            if j0 is not None:
                np.testing.assert_array_equal(j.range, j0.range)
                np.testing.assert_array_equal(model.dof_damping[j.dofadr], original.dof_damping[j0.dofadr])
        if hand is tiny_on_arm:  # the arm and its shoulder are gone, the hand's class stays
            assert "arm" not in {model.body(b).name for b in range(model.nbody)} and model.njnt == 6 + 4
    # the tiny hand: its floor, table, wrist slide, keyframe and what refers to them are gone;
    # its motor and its visual mesh (an absolute meshdir now) stay
    names = {model.body(b).name for b in range(model.nbody)}
    assert "table" not in names and "floor" not in {model.geom(g).name for g in range(model.ngeom)}
    assert model.nsensor == 1 and model.nu == 1 and model.nmesh == 1 and model.nkey == 2


def test_file_scene_refuses_bad_input(tiny, stored):
    _, obj, _, _, wrist = stored
    with pytest.raises(ValueError, match="q: expected shape"):
        mjcf.scene_mjcf(tiny, obj, np.zeros(5), wrist)


# --- the MJX check ------------------------------------------------------------------------------


def _c_distances(hm, hand, q, wrist):
    """{(geom, geom): least distance} from C MuJoCo's mj_collision on the check model."""
    model = hm.model
    data = mujoco.MjData(model)
    if isinstance(hand, gj.HandModel):
        data.qpos[:] = mjcf.qpos_from_q(model, hand, q, wrist)
    else:
        t = hm._tables
        data.qpos[t["wrist_adr"]] = wrist[t["wrist_src"]]
        data.qpos[t["joint_adr"]] = mjcf_file.hand_qpos(hand, q)
    mujoco.mj_kinematics(model, data)
    mujoco.mj_collision(model, data)
    out = {}
    for c in data.contact[: data.ncon]:
        key = tuple(sorted((model.geom(c.geom1).name, model.geom(c.geom2).name)))
        out[key] = min(out.get(key, np.inf), float(c.dist))
    return out


def test_dlr_file_check_model_is_the_builtin_one(stored, dlr_file):
    """The DLR/HIT II from its file gets the built-in check model: the same pairs, classes, analytic
    palm pair, and C MuJoCo's distances at the five postures (no MJX compilation here)."""
    hand, obj, _, q, wrist = stored
    built = mjx_model.make_hand_mjx(hand, obj, unsupported="analytic")
    fromfile = mjx_model.make_hand_mjx(dlr_file, obj, unsupported="analytic")
    assert dict(zip(built.pair_names, built.pair_class)) == dict(zip(fromfile.pair_names, fromfile.pair_class))
    assert dict(zip(built.pair_names, built.pair_kind)) == dict(zip(fromfile.pair_names, fromfile.pair_kind))
    assert built.body_geom_names == fromfile.body_geom_names
    assert built.analytic_pairs == fromfile.analytic_pairs == (("palm", "object"),)
    qs, ws = _dlr_postures(hand, obj, q, wrist)
    for q_k, w_k in zip(qs, ws):
        a, b = _c_distances(built, hand, q_k, w_k), _c_distances(fromfile, dlr_file, q_k, w_k)
        assert a.keys() == b.keys() and len(a) > 10
        np.testing.assert_allclose([b[k] for k in a], list(a.values()), rtol=0, atol=_SAME)


def test_allegro_contact_check(allegro):
    """The Allegro in the MJX check: fingertips on a sphere passes, the palm inside it is flagged,
    30 cm away nothing overlaps (only the fingertips' gap is flagged); one compiled batch."""
    sphere, qs, ws = _allegro_grasp(allegro)
    hm = mjx_model.make_hand_mjx(allegro, sphere, fast_compile=True)
    assert hm.analytic_pairs == () and not hm.probes  # the boxes meet a sphere natively
    rep = jax.device_get(mjx_check.check_contacts(hm, sphere, qs, ws))
    touching, inside, far = (int(s) for s in rep.status)
    assert touching == 0, mjx_check.ContactStatus.describe(touching)
    np.testing.assert_allclose(rep.tip_distance[0], 0.0, atol=_TOUCHING)
    assert inside & mjx_check.ContactStatus.HAND_OBJECT
    assert rep.object_penetration[1, list(hm.body_geom_names).index("palm")] > 0.02  # the palm box deep inside
    assert far == mjx_check.ContactStatus.TIP_GAP and np.all(rep.tip_distance[2] > 0.1)
    assert np.all(rep.object_penetration[2] == 0) and rep.finger_finger_penetration[2] == 0
    # problem.clearance = "mjx" builds on the same model
    clr = mjx_check.mjx_clearance(allegro, sphere)
    t = clr.hand_mjx._tables
    assert clr.n_rows == np.count_nonzero(t["finger_finger"] | t["finger_palm"]) + len(hm.body_geom_names)


def test_file_check_models_classes_and_errors(allegro, tiny, stored):
    """Boxes of the hand against a cylinder are measured analytically (or refused); the tiny hand's
    check model has its collision geoms only, named, with the wrist joints and its coupling."""
    _, cylinder, _, _, _ = stored
    with pytest.raises(ValueError, match="no collision function.*ff_base.*unsupported='analytic'"):
        mjx_model.make_hand_mjx(allegro, cylinder)
    hm = mjx_model.make_hand_mjx(allegro, cylinder, unsupported="analytic")
    assert {a for a, _ in hm.analytic_pairs} == {"palm", "ff_base", "mf_base", "rf_base", "th_base"}
    assert len(hm._tables["analytic_geoms"]) == 5
    box = gj.box([0.02, 0.03, 0.04], position=[0.2, 0, 0])
    hm = mjx_model.make_hand_mjx(tiny, box)
    model = hm.model
    assert hm.probes and {c for c in hm.pair_class} >= {"probe", "body_object", "finger_finger", "finger_palm"}
    assert model.nmesh == 1 and all(model.geom_type[g] != mujoco.mjtGeom.mjGEOM_MESH for g in range(model.ngeom))
    assert model.nu == model.neq == model.nsensor == 0 and model.joint(mujoco.mj_id2name(
        model, mujoco.mjtObj.mjOBJ_JOINT, 0)).name == "wrist_x"
    assert [t and t[1] for t in mjcf_file.tip_geoms(tiny)] == ["capsule", "sphere"]
    expected = ({mjcf_file.model_name(n) for n in tiny.geom_names} | {f"{f}_probe" for f in tiny.finger_names}
                | {"object", "gj_a_tip"})  # a sphere of the fingertip radius in the capsule's end
    assert {model.geom(g).name for g in range(model.ngeom)} == expected
    with pytest.raises(ValueError, match="fingertip spheres"):
        mjx_model.make_hand_mjx(hand_from_mjcf(mjcf.write_hand_mjcf(
            pathlib.Path(tiny.source).parent / "dlr_point.xml", gj.dlr_hit2())), box)


@_FULL
@pytest.mark.slow
def test_dlr_file_contact_check_matches_builtin(stored, dlr_file):
    """The full MJX check of the DLR/HIT II from its file: the built-in verdicts and distances on
    the five postures (to 1e-6 m; measured identical), and the clearance rows of problem.clearance
    = "mjx" are the report's (the palm against the cylinder analytic, through the file's geom frames)."""
    hand, obj, _, q, wrist = stored
    qs, ws = _dlr_postures(hand, obj, q, wrist)
    reports = {}
    for name, h in (("built-in", hand), ("file", dlr_file)):
        hm = mjx_model.make_hand_mjx(h, obj, unsupported="analytic", fast_compile=True)
        reports[name] = (hm, jax.device_get(mjx_check.check_contacts(hm, obj, qs, ws)))
    (ha, a), (hb, b) = reports["built-in"], reports["file"]
    assert a.status.tolist() == b.status.tolist() and a.status[0] == 0 and not any(a.passed[1:])
    np.testing.assert_allclose(b.tip_distance, a.tip_distance, rtol=0, atol=_MJX_SAME)
    np.testing.assert_allclose(b.object_penetration, a.object_penetration, rtol=0, atol=_MJX_SAME)
    np.testing.assert_allclose(b.finger_finger_penetration, a.finger_finger_penetration, rtol=0, atol=_MJX_SAME)
    np.testing.assert_allclose(b.finger_palm_penetration, a.finger_palm_penetration, rtol=0, atol=_MJX_SAME)
    order = [list(ha.pair_names).index(n) for n in hb.pair_names]
    np.testing.assert_allclose(b.pair_distance, a.pair_distance[:, order], rtol=0, atol=_MJX_SAME)
    clr = mjx_check.MJXClearance(hb, mjx_check._import_mjx().make_data(hb.mjx_model))
    rows = np.asarray(jax.jit(lambda q_, w_: mjx_check.clearance_distances(clr, obj, q_, w_))(qs[2], ws[2]))
    t = hb._tables
    pairs = np.flatnonzero(t["finger_finger"] | t["finger_palm"])
    expected = np.where(np.isinf(b.pair_distance[2, pairs]), hb.report_range, b.pair_distance[2, pairs])
    np.testing.assert_allclose(rows[:pairs.size], expected, rtol=0, atol=_SAME)
    np.testing.assert_allclose(np.maximum(-rows[pairs.size:], 0.0), b.object_penetration[2], rtol=0, atol=_SAME)


# --- the physics test ---------------------------------------------------------------------------


def test_file_physics_models(dlr_file, allegro, tiny, stored):
    """The push model from the file: one servo per actuated joint in q's order with the protocol's
    kp (the file's kept, missing ones added), the couplings kept, the protocol's options; the
    DLR/HIT II's is the built-in model's."""
    hand, obj, mass, _, _ = stored
    params = physics.PhysicsConfig()
    kw = {"timestep": params.timestep, "kp": params.kp, "impratio": params.impratio,
          "noslip_iterations": params.noslip_iterations}
    built = mujoco.MjModel.from_xml_string(physics.physics_model_xml(hand, obj, mass, **kw))
    fromfile = mujoco.MjModel.from_xml_string(physics.physics_model_xml(dlr_file, obj, mass, **kw))
    for field in ("body_mass", "body_pos", "body_quat", "body_inertia", "geom_size", "geom_friction", "dof_damping",
                  "dof_armature", "actuator_gainprm", "actuator_biasprm", "actuator_ctrlrange", "eq_data",
                  "jnt_range", "qpos0"):
        a, b = getattr(built, field), getattr(fromfile, field)
        if field.startswith("geom"):  # the built-in model has a floor geom first
            a = a[1:]
        np.testing.assert_array_equal(a, b, err_msg=field)
    for field in ("timestep", "impratio", "noslip_iterations", "cone", "integrator", "solver", "iterations",
                  "tolerance", "gravity"):
        np.testing.assert_array_equal(getattr(built.opt, field), getattr(fromfile.opt, field), err_msg=field)
    # the Allegro keeps its 16 servos with the protocol's kp; the tiny hand's motor goes, three servos come
    for h, servos in ((allegro, ["ffa0", "ffa1"]), (tiny, ["gj_servo_a1j", "gj_servo_gj_joint3", "gj_servo_b1j"])):
        model = mujoco.MjModel.from_xml_string(physics.physics_model_xml(h, obj, mass, **kw))
        assert model.nu == h.n_q and mjcf_file_models.servo_joints(model) == list(range(model.nu))
        assert [model.actuator(a).name for a in range(len(servos))] == servos
        np.testing.assert_array_equal(model.actuator_gainprm[:, 0], params.kp)
        assert model.geom("object").priority[0] < np.min(np.delete(model.geom_priority, model.geom("object").id))
    assert model.neq == 1 and model.nsensor == 0 and model.nkey == 0 and model.njnt == tiny.n_q + 1 + 1  # + free


def test_file_hand_physics_short_protocol(stored, dlr_file, allegro):
    """A shortened protocol with the normal squeeze: the DLR/HIT II from its file does what the
    built-in hand does (the same displacements), and Allegro postures run and give a report of the
    right shape: one far from the object drops it."""
    hand, obj, mass, q, wrist = stored
    params = physics.PhysicsConfig(squeeze_mode="normal", **_SHORT)
    built = physics.validate_grasps(hand, obj, mass, q, wrist, params)
    fromfile = physics.validate_grasps(dlr_file, obj, mass, q, wrist, params)
    assert built.success.tolist() == fromfile.success.tolist() == [True]
    np.testing.assert_allclose(fromfile.displacement, built.displacement, rtol=0, atol=_DISPLACEMENT_SAME)
    np.testing.assert_allclose(fromfile.squeeze_force, built.squeeze_force, rtol=0, atol=1e-6)
    sphere, qs, ws = _allegro_grasp(allegro)
    rep = physics.validate_grasps(allegro, sphere, 0.1, qs[[0, 2]], ws[[0, 2]], params)
    assert rep.displacement.shape == rep.rotation.shape == (2, 6) and rep.squeeze_force.shape == (2, 4)
    assert not rep.success[1] and not rep.unstable[1] and np.all(rep.displacement[1] > _DROP)
    assert rep.initial_penetration[0] < 1e-9  # touching, not overlapping
    with pytest.raises(ValueError, match="engine='mjx' does not yet support a hand from an MJCF file; use engine='c'"):
        physics.validate_grasps(allegro, sphere, 0.1, qs[:1], ws[:1], params, engine="mjx")


@_FULL
@pytest.mark.slow
def test_dlr_file_physics_matches_builtin(stored, dlr_file, allegro):
    """The full protocol (internal squeeze): the DLR/HIT II from its file holds the stored grasp as
    the built-in hand does, with the same displacements and squeeze forces; a random Allegro posture
    far from the object drops it."""
    hand, obj, mass, q, wrist = stored
    params = physics.PhysicsConfig()
    built = physics.validate_grasps(hand, obj, mass, q, wrist, params)
    fromfile = physics.validate_grasps(dlr_file, obj, mass, q, wrist, params)
    assert built.success.tolist() == fromfile.success.tolist() == [True]
    np.testing.assert_allclose(fromfile.displacement, built.displacement, rtol=0, atol=_DISPLACEMENT_SAME)
    np.testing.assert_allclose(fromfile.internal_force, built.internal_force, rtol=0, atol=1e-9)
    np.testing.assert_allclose(fromfile.squeeze_force, built.squeeze_force, rtol=0, atol=1e-6)
    rng = np.random.default_rng(3)
    lo, hi = np.asarray(allegro.q_min), np.asarray(allegro.q_max)
    q_random = lo + (hi - lo) * rng.uniform(size=(1, allegro.n_q))
    far = gj.sphere(0.03, position=[0.5, 0.0, 0.0])
    rep = physics.validate_grasps(allegro, far, 0.1, q_random, np.zeros((1, 6)), params)
    assert rep.success.tolist() == [False] and not rep.unstable[0] and rep.internal_force.shape == (1, 12)
    assert np.all(rep.unresisted) and np.all(rep.displacement > params.max_displacement)
