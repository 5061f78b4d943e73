"""Clearance rows of a hand read from an MJCF file (graspjax/grasp/mjcf_clearance.py).

References: C MuJoCo's ``mj_geomDistance`` for every row (the geoms placed at graspjax's geom frames,
which tests/test_mjcf_hand.py checks against ``mj_kinematics``), MuJoCo's own collision-pair filter
(a contact-filter callback sees exactly the pairs that pass the weld, parent-child and exclude
filters), central finite differences (derivatives) and the built-in DLR/HIT II clearances
(graspjax/grasp/clearance.py) for the DLR/HIT II written to a file.
"""

import pathlib

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from helpers import central_fd
from scipy.spatial.transform import Rotation

import graspjax
from graspjax.grasp import clearance as gc
from graspjax.grasp import mjcf_clearance as mc
from graspjax.model import mjcf_hand as mh
from graspjax.model import mjcf_kinematics as mk
from graspjax.model import objects
from graspjax.verify.mjcf import object_geom_attributes, write_hand_mjcf

ALLEGRO = pathlib.Path(graspjax.__file__).parent / "assets" / "allegro_right.xml"

_TOL_MJ = 1e-9  # m: against mj_geomDistance where both are exact (measured <= 1.3e-11 m: MuJoCo's GJK at ccd_tolerance 1e-12)
_TOL_BUILTIN = 1e-12  # m: the file DLR/HIT II against the built-in one (measured ~3e-17 m)
_TOL_SAME = 1e-15  # jit / vmap / loop: the same arithmetic
_FD_STEP = 1e-6
_FD_TOL = 1e-7  # m/rad, m/m: central differences (truncation ~ step² ≈ 1e-12; rounding ~1e-17 / step = 1e-11)
_N_POSTURES = 3
_FINGERTIP_RADIUS = 0.01  # the DLR/HIT II file is written with tip spheres, as the Allegro has them

# In front of both palms (+x of {W}, the fingers along +z), placed so that some rows are negative.
_OBJECTS = {
    "cylinder": objects.cylinder(0.03, 0.15, position=(0.06, 0.0, 0.12), rotation=Rotation.from_rotvec([0.3, 0.2, 0.1]).as_matrix()),
    "sphere": objects.sphere(0.04, position=(0.06, 0.01, 0.13)),
    "box": objects.box((0.03, 0.05, 0.04), position=(0.06, 0.0, 0.12), rotation=Rotation.from_rotvec([0.3, -0.2, 0.4]).as_matrix()),
}

# One compiled program per hand, object type and batch shape, shared by the tests: the public
# graspjax.clearances (which dispatches a file hand to mjcf_clearance; a batch is jnp.vectorize, i.e.
# jax.vmap, of the one-posture core), and the file hand's geom frames (the placement of MuJoCo's geoms).
# (The DLR/HIT II file and a sphere is left out of the MuJoCo test: the Allegro covers that
# closed-form path, and every compilation costs ~3 s on the 2-core CPU.)
clearances_jit = jax.jit(gc.clearances)
geom_frames_jit = jax.jit(mk.geom_frames)
tip_positions_jit = jax.jit(mk.tip_positions)


@jax.jit
def self_margins_jit(hand, q):
    """The self margins of a batch: the start sampler's two stages (the cores it vmaps, dispatched by
    graspjax.grasp.clearance to mjcf_clearance's; its public self_pair_margin_mjcf and
    link_palm_margin_mjcf batch the same cores as self_clearance_mjcf does) and self_clearance."""
    return (
        jax.vmap(lambda q_: gc._self_pair_margin_core(hand, q_))(q),
        jax.vmap(lambda q_: gc._link_palm_margin_core(hand, q_))(q),
        gc.self_clearance(hand, q),
    )

# A two-finger hand with cylinders (treated as capsules: lower bounds), a box knuckle, a tip sphere on
# one finger and a bare tip site on the other (a point fingertip).
_CYLINDER_HAND = """
<mujoco model="cylinders">
  <compiler angle="radian" autolimits="true"/>
  <worldbody>
    <body name="wrist">
      <geom name="palm" type="box" size="0.015 0.04 0.04" pos="0 0 0.04"/>
      <geom name="palm_rod" type="cylinder" size="0.01 0.03" pos="0.02 0 0.05" euler="1.5707963 0 0"/>
      <body name="a_base" pos="0 0.02 0.085">
        <joint name="a0" axis="0 1 0" range="-0.6 1.2"/>
        <geom name="a_knuckle" type="box" size="0.008 0.008 0.006" pos="0 0 0.006"/>
        <geom name="a_link" type="cylinder" fromto="0 0 0.012 0 0 0.05" size="0.008"/>
        <body name="a_distal" pos="0 0 0.05">
          <joint name="a1" axis="0 1 0" range="0 1.4"/>
          <geom name="a_distal" type="capsule" fromto="0 0 0 0 0 0.025" size="0.007"/>
          <geom name="a_tip" type="sphere" size="0.009" pos="0 0 0.03"/>
          <site name="a_tip" pos="0 0 0.03"/>
        </body>
      </body>
      <body name="b_base" pos="0 -0.02 0.085">
        <joint name="b0" axis="0 1 0" range="-0.6 1.2"/>
        <geom name="b_link" type="cylinder" fromto="0 0 0.005 0 0 0.045" size="0.008"/>
        <body name="b_distal" pos="0 0 0.05">
          <joint name="b1" axis="1 0 0" range="-0.8 0.8"/>
          <geom name="b_distal" type="cylinder" fromto="0 0 0 0 0 0.03" size="0.007"/>
          <site name="b_tip" pos="0 0 0.03"/>
        </body>
      </body>
    </body>
  </worldbody>
  <contact><exclude body1="wrist" body2="b_distal"/></contact>
</mujoco>
"""


# --- fixtures and references ----------------------------------------------------------------------


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("hands")
    cyl = tmp / "cylinders.xml"
    cyl.write_text(_CYLINDER_HAND)
    return {
        "allegro": ALLEGRO,
        "dlr": write_hand_mjcf(tmp / "dlr_hit2.xml", graspjax.dlr_hit2(_FINGERTIP_RADIUS)),
        "cylinders": cyl,
    }


@pytest.fixture(scope="module")
def hands(files):
    return {name: mh.hand_from_mjcf(path) for name, path in files.items()}


def _postures(hand, rng, n=_N_POSTURES):
    """Joint positions uniform in the box; wrist poses near the origin (the object overlaps the hand)."""
    q = rng.uniform(np.asarray(hand.q_min), np.asarray(hand.q_max), (n, hand.n_q))
    wrist = np.concatenate([rng.normal(0.0, 0.01, (n, 3)), rng.normal(0.0, 0.1, (n, 3))], axis=1)
    return q, wrist


def _scene(hand, obj):
    """The hand's file with the object added (as a geom of a new last body, so the hand's geom ids stay)."""
    spec = mujoco.MjSpec.from_file(str(hand.source))
    a = object_geom_attributes(obj)
    size = np.zeros(3)
    values = np.array(a["size"].split(), float)
    size[: values.size] = values
    kind = {"cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER, "sphere": mujoco.mjtGeom.mjGEOM_SPHERE, "box": mujoco.mjtGeom.mjGEOM_BOX}
    spec.worldbody.add_body(name="gj_object").add_geom(
        name="gj_object", type=kind[a["type"]], size=size,
        pos=np.array(a["pos"].split(), float), quat=np.array(a["quat"].split(), float))
    model = spec.compile()
    model.opt.ccd_tolerance, model.opt.ccd_iterations = 1e-12, 500  # GJK/EPA (cylinders) to rounding
    return model


def _mujoco_rows(hand, model, q, wrist):
    """mj_geomDistance of every row's geom pair, with the hand's geoms at graspjax's geom frames."""
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    T_world_geom = np.asarray(geom_frames_jit(hand, q, wrist))
    for k, g in enumerate(hand.geom_ids):
        data.geom_xpos[g] = T_world_geom[k, :3, 3]
        data.geom_xmat[g] = T_world_geom[k, :3, :3].ravel()
    gid = lambda name: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)  # noqa: E731
    rows = mc.clearance_rows_mjcf(hand)
    pairs = {f: [(n, "gj_object") for n in getattr(rows, f)] for f in ("link_object", "tip_object", "palm_object")}
    pairs.update({f: list(getattr(rows, f)) for f in ("finger_finger", "link_palm")})
    return {f: (np.array([mujoco.mj_geomDistance(model, data, gid(a), gid(b), 1.0, None) for a, b in p]), p)
            for f, p in pairs.items()}


def _kinds(hand, obj, pair):
    types = dict(zip(hand.geom_names, hand.geom_types))
    types["gj_object"] = type(obj).__name__.lower()
    return {types[n] for n in pair}


# --- (a) every row against C MuJoCo ----------------------------------------------------------------


@pytest.mark.parametrize("hand_name,obj_name", [("allegro", "cylinder"), ("allegro", "sphere"), ("allegro", "box"),
                                               ("dlr", "cylinder"), ("dlr", "box")])
def test_rows_match_mujoco_geom_distance(hands, hand_name, obj_name):
    """Apart: equal to MuJoCo's distance (both exact), except a box geom and a cylinder object (graspjax's
    box_object_distance measures the capsule around the cylinder: a lower bound); overlapping: negative
    as MuJoCo's, and where no box is involved (MuJoCo's capsule, sphere and GJK/EPA distances) not below
    its penetration depth (the depth of the deepest axis point is at most the separating distance)."""
    hand, obj = hands[hand_name], _OBJECTS[obj_name]
    model = _scene(hand, obj)
    q, wrist = _postures(hand, np.random.default_rng(3))
    c = clearances_jit(hand, obj, q, wrist)
    signs = set()
    for b in range(_N_POSTURES):
        for field, (ref, pairs) in _mujoco_rows(hand, model, q[b], wrist[b]).items():
            ours = np.asarray(getattr(c, field)[b])
            assert ours.shape == ref.shape, field
            kinds = [_kinds(hand, obj, p) for p in pairs]
            apart, no_box = ref > 0, np.array(["box" not in k for k in kinds], dtype=bool)
            bound = np.array([k == {"box", "cylinder"} for k in kinds], dtype=bool)
            np.testing.assert_allclose(ours[apart & ~bound], ref[apart & ~bound], rtol=0, atol=_TOL_MJ, err_msg=field)
            assert (ours[bound] <= ref[bound] + _TOL_MJ).all(), field
            assert (ours[~apart] < 0).all(), field
            assert (ours[~apart & no_box] >= ref[~apart & no_box] - _TOL_MJ).all(), field
            signs |= set(np.sign(ref).tolist())
    assert signs == {-1.0, 1.0}


def test_cylinder_geoms_are_lower_bounds(hands):
    """Cylinders as capsules: never above MuJoCo's distance, negative wherever MuJoCo's is; rows without
    a cylinder exact; a finger without a tip sphere has a point fingertip."""
    hand, obj = hands["cylinders"], _OBJECTS["cylinder"]
    assert hand.tip_geom == (hand.geom_names.index("a_tip"), -1) and float(hand.fingertip_radius[1]) == 0.0
    rows = mc.clearance_rows_mjcf(hand)
    assert rows.tip_object == ("a_tip", "b_tip") and rows.palm_object == ("palm", "palm_rod")
    assert ("b_distal", "palm") not in rows.link_palm and ("a_distal", "palm") in rows.link_palm  # the exclude
    assert ("a_link", "palm") not in rows.link_palm  # parent and child bodies
    model = _scene(hand, obj)
    q, wrist = _postures(hand, np.random.default_rng(5))
    c = clearances_jit(hand, obj, q, wrist)
    p_world_tip = np.asarray(tip_positions_jit(hand, q, wrist))
    R_world_object, p_world_object = np.asarray(obj.rotation), np.asarray(obj.position)
    n_loose = 0
    for b in range(_N_POSTURES):
        for field, (ref, pairs) in _mujoco_rows(hand, model, q[b], wrist[b]).items():
            if field == "tip_object":
                continue  # b_tip is no geom: below
            ours = np.asarray(getattr(c, field)[b])
            cyl = np.array([any(n in ("palm_rod", "a_link", "b_link", "b_distal") for n in p) for p in pairs], dtype=bool)
            assert (ours[cyl] <= ref[cyl] + _TOL_MJ).all() and (ours[cyl & (ref < 0)] < 0).all(), field
            exact = ~cyl & (ref > 0)
            np.testing.assert_allclose(ours[exact], ref[exact], rtol=0, atol=_TOL_MJ, err_msg=field)
            n_loose += int(np.sum(ours[cyl] < ref[cyl] - 1e-6))
        # b_tip: a point fingertip, against the cylinder's signed distance
        p_object_tip = R_world_object.T @ (p_world_tip[b, 1] - p_world_object)
        gap = np.array([np.hypot(p_object_tip[0], p_object_tip[2]) - float(obj.radius), abs(p_object_tip[1]) - 0.5 * float(obj.height)])
        ref_tip = np.linalg.norm(np.maximum(gap, 0.0)) + min(gap.max(), 0.0)
        np.testing.assert_allclose(c.tip_object[b, 1], ref_tip, rtol=0, atol=1e-12)
    assert n_loose > 0  # the bound is not always tight (a cylinder's cap is not a capsule's)


def test_pairs_are_those_mujoco_collides(hands):
    """hand.geom_pairs equals the pairs MuJoCo's collision pipeline hands to its contact filter (the wrist
    body free); the rows are the different-finger and finger-palm ones among them."""
    for name in ("allegro", "dlr", "cylinders"):
        hand = hands[name]
        spec = mujoco.MjSpec.from_file(str(hand.source))
        wrist = spec.body(hand.wrist_body)
        if not hand.wrist_joints:
            wrist.add_freejoint()  # graspjax moves the wrist body: it is not welded to the world
        for g in spec.geoms:
            g.margin = 1.0  # every pair reaches the narrow phase
        model = spec.compile()
        assert all(model.geom_contype[g] & model.geom_conaffinity[h]
                   for g in hand.geom_ids for h in hand.geom_ids), name  # (the callback replaces this filter)
        seen = set()

        def record(m, d, g1, g2, seen=seen):
            seen.add(tuple(sorted((int(g1), int(g2)))))
            return 1  # reject: only the candidates are wanted

        mujoco.set_mjcb_contactfilter(record)
        try:
            mujoco.mj_forward(model, mujoco.MjData(model))
        finally:
            mujoco.set_mjcb_contactfilter(None)
        ids = hand.geom_ids
        assert {tuple(sorted((ids[k], ids[m]))) for k, m in hand.geom_pairs} == seen, name
        rows = mc.clearance_rows_mjcf(hand)
        finger = dict(zip(hand.geom_names, hand.geom_finger))
        expected = {frozenset((hand.geom_names[k], hand.geom_names[m])) for k, m in hand.geom_pairs
                    if finger[hand.geom_names[k]] != finger[hand.geom_names[m]]}
        got = [frozenset(p) for p in rows.finger_finger + rows.link_palm]
        assert len(got) == len(set(got)) and set(got) == expected, name
    allegro = mc.clearance_rows_mjcf(hands["allegro"])
    assert len(allegro.finger_finger) == 150 and len(allegro.link_palm) == 15 and len(allegro.link_object) == 16
    assert ("th_proximal", "palm") not in allegro.link_palm  # the file's exclude
    assert ("ff_proximal", "palm") in allegro.link_palm


# --- (b) derivatives -------------------------------------------------------------------------------


def test_gradients_match_central_differences(hands):
    """The Allegro and a box: every kind of row (capsule, sphere and box geoms; segment pairs, the box
    searches, the object search and the box-object queries)."""
    hand, obj = hands["allegro"], _OBJECTS["box"]
    q, wrist = _postures(hand, np.random.default_rng(7), 1)
    n = int(gc.clearance_vector(clearances_jit(hand, obj, q[0], wrist[0])).size) + hand.n_fingers
    weights = np.random.default_rng(13).uniform(-1.0, 1.0, n)

    def rows(c):
        return jnp.concatenate([gc.clearance_vector(c), c.tip_object], axis=-1)

    def scalar(q_, w_):
        return jnp.dot(rows(mc.clearances_mjcf(hand, obj, q_, w_)), weights)

    grads = jax.jit(jax.grad(scalar, argnums=(0, 1)))(q[0], wrist[0])

    def value(v):
        return np.dot(np.asarray(rows(clearances_jit(hand, obj, v[: hand.n_q], v[hand.n_q :]))), weights)

    fd = central_fd(value, np.concatenate([q[0], wrist[0]]), eps=_FD_STEP)
    np.testing.assert_allclose(np.concatenate([np.asarray(g) for g in grads]), fd, rtol=0, atol=_FD_TOL)


# --- (c) the DLR/HIT II from its file is the built-in hand -------------------------------------------


def test_dlr_file_rows_equal_the_builtin_clearances(hands):
    """Structural differences: the file's palm rows are the palm box and the four mounts (the built-in
    ``palm_object`` and ``mount_object[:4]``; the pinky's base lies in the palm box, so the built-in
    zero-length pinky mount has no geom); the file's link_palm is the built-in link_palm and the link_mount
    columns of the four mounts."""
    hand, obj = hands["dlr"], _OBJECTS["cylinder"]
    builtin = graspjax.dlr_hit2(_FINGERTIP_RADIUS)
    q, wrist = _postures(hand, np.random.default_rng(3))  # test_rows_match_mujoco_geom_distance's batch
    c, ref = clearances_jit(hand, obj, q, wrist), clearances_jit(builtin, obj, q, wrist)
    rows = mc.clearance_rows_mjcf(hand)
    close = lambda a, b: np.testing.assert_allclose(a, b, rtol=0, atol=_TOL_BUILTIN)  # noqa: E731
    close(c.link_object, np.asarray(ref.link_object).reshape(_N_POSTURES, -1))
    close(c.tip_object, ref.tip_object)
    assert rows.palm_object == ("palm", "thumb_mount", "index_mount", "middle_mount", "ring_mount")
    close(c.palm_object[:, 0], ref.palm_object)
    close(c.palm_object[:, 1:], ref.mount_object[:, :4])
    assert (np.asarray(ref.mount_object[:, 4]) >= np.asarray(ref.link_object[:, 4, 0])).all()
    close(c.finger_finger, ref.finger_finger)  # the same order: FINGER_PAIR_INDEX
    fingers = ("thumb", "index", "middle", "ring", "pinky")
    capsule = {f"{f}_{k}": (i, m) for i, f in enumerate(fingers) for m, k in enumerate(gc.CAPSULE_NAMES)}
    for r, (link, palm) in enumerate(rows.link_palm):
        i, k = capsule[link]
        assert k >= 1  # the proximal links are excluded, as in the built-in rows
        expected = ref.link_palm[:, i, k - 1] if palm == "palm" else ref.link_mount[:, i, fingers.index(palm[:-6]), k - 1]
        close(c.link_palm[:, r], expected)
    assert len(rows.link_palm) == 15 + 4 * 15
    assert c.mount_object.shape == c.link_mount.shape == (_N_POSTURES, 0)
    # the optimizer's vector: the 16 built-in entries of the pinky's mount are the difference
    assert gc.clearance_vector(c).shape == (_N_POSTURES, 271 - 16)


# --- (d) dispatch, batching, the self margins --------------------------------------------------------


def test_jit_vmap_loop_and_self_margins_agree(hands):
    hand, obj = hands["allegro"], _OBJECTS["box"]
    q, wrist = _postures(hand, np.random.default_rng(3))  # the batch compiled by the MuJoCo test
    batched = clearances_jit(hand, obj, q, wrist)  # jit of the vmapped core (the MuJoCo test's program)
    for b in range(_N_POSTURES):
        one = clearances_jit(hand, obj, q[b], wrist[b])  # the gradient test's compilation
        for field, x in zip(gc.Clearances._fields, one):
            np.testing.assert_allclose(getattr(batched, field)[b], x, rtol=0, atol=_TOL_SAME, err_msg=field)
    # the self margins: the self rows of clearances (they depend neither on the wrist nor on the object)
    pairs, palm = np.min(batched.finger_finger, axis=1), np.min(batched.link_palm, axis=1)
    for got, ref in zip(self_margins_jit(hand, q), (pairs, palm, np.minimum(pairs, palm))):
        np.testing.assert_allclose(got, ref, rtol=0, atol=_TOL_SAME)
    with pytest.raises(TypeError, match="^hand:"):
        mc.clearances_mjcf(graspjax.dlr_hit2(), obj, q, wrist)
    with pytest.raises(ValueError, match="^q:"):
        mc.clearances_mjcf(hand, obj, q[:, :3], wrist)
