"""The MJCF model against the JAX kinematics: MuJoCo's own FK (mj_kinematics) must equal
graspjax's link frames and fingertip positions to 1e-9 m for random postures and wrists."""
import xml.etree.ElementTree as ET

import jax
import mujoco
import numpy as np
import pytest

import graspjax
from graspjax.verify import mjcf
from helpers import random_postures

frames_fn = jax.jit(graspjax.model.kinematics.link_frames)


@pytest.fixture(scope="module")
def model():
    return mujoco.MjModel.from_xml_path(str(mjcf.DEFAULT_MJCF_PATH))


def _same_xml(a: ET.Element, b: ET.Element, path: str = "") -> None:
    """Same elements and attributes; numbers equal to 1e-12 (the last digit of a product of
    rotations differs between CPUs: NumPy's matmul kernels round differently)."""
    where = f"{path}/{a.tag}[{a.get('name', '')}]"
    assert a.tag == b.tag and sorted(a.attrib) == sorted(b.attrib), where
    for k, va in a.attrib.items():
        vb = b.attrib[k]
        try:
            xa, xb = np.array(va.split(), float), np.array(vb.split(), float)
        except ValueError:
            assert va == vb, f"{where} {k}"
            continue
        np.testing.assert_allclose(xa, xb, rtol=0, atol=1e-12, err_msg=f"{where} {k}")
    assert len(a) == len(b), where
    for ca, cb in zip(a, b):
        _same_xml(ca, cb, where)


def test_shipped_model_is_generated_from_the_hand_parameters(hand):
    stale = "graspjax/assets/dlr_hit2.xml is stale: regenerate with `graspjax mjcf --out graspjax/assets/dlr_hit2.xml`"
    shipped, generated = mjcf.DEFAULT_MJCF_PATH.read_text(), graspjax.verify.mjcf.hand_mjcf(hand)
    try:
        _same_xml(ET.fromstring(shipped), ET.fromstring(generated))
    except AssertionError as exc:
        raise AssertionError(f"{stale}: {exc}") from None
    # the test is not blind: a changed number or a missing element fails it
    for broken in (generated.replace('name="thumb_knuckle"', 'name="thumb_knuckle_"'),
                   generated.replace('fromto="0.015 ', 'fromto="0.0150001 ', 1),
                   generated.replace('<site name="wrist" pos="0 0 0" size="0.004" />', '')):
        assert broken != generated
        with pytest.raises(AssertionError):
            _same_xml(ET.fromstring(shipped), ET.fromstring(broken))


def test_structure(model, hand):
    assert model.nq == 6 + 20 and model.nu == 15 and model.neq == 5
    for f in hand.finger_names:
        for link in mjcf.LINK_BODIES:
            assert model.body(f"{f}_{link}").id > 0
        assert model.site(f"{f}_tip").id >= 0
        eq = model.equality(f"{f}_coupling")
        assert model.joint(int(eq.obj1id[0])).name == f"{f}_q3" and model.joint(int(eq.obj2id[0])).name == f"{f}_q2"
        np.testing.assert_allclose(eq.data[:5], [0, 1, 0, 0, 0])
    # joint ranges are the hand's limits (q3 shares q2's)
    lo, hi = np.asarray(hand.q_min).reshape(5, 3), np.asarray(hand.q_max).reshape(5, 3)
    for i, f in enumerate(hand.finger_names):
        for j in range(4):
            np.testing.assert_allclose(model.joint(f"{f}_q{j}").range, [lo[i, min(j, 2)], hi[i, min(j, 2)]])


def test_collision_geoms_are_sized_from_the_parameters(model, hand):
    radii = np.asarray(hand.link_radii)
    for f in hand.finger_names:
        for k, (link, length) in enumerate([("proximal", 0.055), ("medial", 0.025), ("distal", 0.025)]):
            g = model.geom(f"{f}_{link}")
            assert g.type[0] == mujoco.mjtGeom.mjGEOM_CAPSULE
            assert g.size[0] == pytest.approx(radii[k])
            half = length / 2 - (radii[k] / 2 if link == "distal" else 0.0)  # distal cap ends at E
            assert g.size[1] == pytest.approx(half, abs=1e-12)
    palm = model.geom("palm")
    np.testing.assert_allclose(palm.size, hand.palm_half_extents)
    assert model.geom("thumb_mount").size[0] == pytest.approx(radii[0])


def test_mujoco_kinematics_equals_jax_fk(model, hand, rng):
    data = mujoco.MjData(model)
    q, wrist = random_postures(hand, rng, 64)
    wrist[:, :3] *= 5  # up to 1 m from the origin
    T = np.asarray(frames_fn(hand, q, wrist))  # (64, 5, 6, 4, 4)
    qpos = mjcf.qpos_from_q(model, hand, q, wrist)
    worst = 0.0
    for k in range(len(q)):
        data.qpos[:] = qpos[k]
        mujoco.mj_kinematics(model, data)
        for i, f in enumerate(hand.finger_names):
            site = data.site(f"{f}_tip")
            worst = max(worst, np.abs(site.xpos - T[k, i, 5, :3, 3]).max())
            np.testing.assert_allclose(site.xmat.reshape(3, 3), T[k, i, 5, :3, :3], atol=1e-9)
            for j, link in enumerate(mjcf.LINK_BODIES):  # body of joint j = DH frame j
                body = data.body(f"{f}_{link}")
                np.testing.assert_allclose(body.xpos, T[k, i, 1 + j, :3, 3], atol=1e-9)
                np.testing.assert_allclose(body.xmat.reshape(3, 3), T[k, i, 1 + j, :3, :3], atol=1e-9)
    assert worst < 1e-9
    # and the public fingertip function is the same thing
    np.testing.assert_allclose(graspjax.fingertip_positions(hand, q, wrist), T[:, :, 5, :3, 3], atol=1e-15)


def test_fingertip_sphere_and_file_round_trip(tmp_path, hand):
    h = graspjax.dlr_hit2(fingertip_radius=0.01)
    path = graspjax.verify.mjcf.write_hand_mjcf(tmp_path / "hand.xml", h)
    m = mujoco.MjModel.from_xml_path(str(path))
    d = mujoco.MjData(m)
    tip = m.geom("index_tip")
    assert tip.type[0] == mujoco.mjtGeom.mjGEOM_SPHERE and tip.size[0] == pytest.approx(0.01)
    mujoco.mj_kinematics(m, d)
    np.testing.assert_allclose(d.geom("index_tip").xpos, d.site("index_tip").xpos, atol=1e-15)
    assert not list(tmp_path.glob("*.tmp"))  # written atomically, nothing left behind
    # the point-fingertip model has no tip spheres
    with pytest.raises(KeyError):
        mujoco.MjModel.from_xml_string(graspjax.verify.mjcf.hand_mjcf(hand)).geom("index_tip")
