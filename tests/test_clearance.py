"""Clearances (graspjax.grasp.clearance) against independent references.

* MuJoCo C: ``mj_geomDistance`` on the MJCF that ``graspjax.verify.mjcf.hand_mjcf`` generates, plus an
  object geom. mj_geomDistance (MuJoCo 3.17) runs the pair's collision function with
  ``distmax`` as the margin and returns the least contact distance; for the pairs that use the
  general convex collider (``mjc_Convex``: anything with an ellipsoid, capsule-cylinder,
  box-cylinder) and box-box it calls nativeccd instead: GJK for the distance, EPA for the
  penetration depth (default ``ccd_tolerance`` 1e-6, ``ccd_iterations`` 35). Every pair type
  here is supported. Separated pairs must agree to ``_MJ_TOL``. When two geoms overlap
  MuJoCo's closed-form colliders of spheres and capsules (sphere-sphere, -capsule, -box,
  -cylinder; capsule-capsule) report the same signed distance as graspjax; the others report a
  contact depth (EPA's penetration depth, or mjc_CapsuleBox's contact depth, up to 1 cm
  shallower than the deepest point of a link inside a box), a different measure of the
  overlap than graspjax's min over the segment of the signed distance, so there only the
  signs are compared.
* Dense brute-force sampling of the signed distance along segments (two levels of 2001
  points, the second around the first's minimum), closed-form point-segment distances with a
  golden-section search for segment pairs.
* Central finite differences in float64 for the gradients.
"""

import xml.etree.ElementTree as ET

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

import graspjax as gj
from graspjax.grasp import clearance as gc
from graspjax.verify import mjcf
from helpers import central_fd, jaxpr_equations

# Named tolerances [m].
_MJ_TOL = 1e-8  # separated pairs vs mj_geomDistance (observed: <= 4e-11 for GJK, 1e-16 closed form)
_EXACT_TOL = 1e-12  # closed-form distances, and the segment-object search vs its own brute force
_FD_STEP = 1e-6
_FD_TOL = 1e-7  # |jax.grad - central FD| for gradients of size ~1
_FD_TOL_CLEARANCES = 1e-6  # gradient of a weighted sum of all 271 clearances against central differences
_TOL_SAME = 1e-15  # the same arithmetic or stored values: radii, mounts, batching, symmetric arguments
_RATE_TOL = 1e-9  # d(distance)/d(offset) = 1 along the unit offset of two segments
_RIM_MARGIN_M = 1e-4  # cylinder points this far from a rim are on the lateral surface
_OVERLAP_M = 1e-4  # pairs overlapping this much count as overlaps
_F32_TOL = 1e-5  # float32 clearances vs float64 (world coordinates ~0.2 m)

_FINGERTIP_RADIUS = 0.01
_OBJECT_POSITION = np.array([0.07, 0.0, 0.14])  # in front of the palm, among the fingers
_OBJECTS = {
    "cylinder": gj.cylinder(0.02, 0.15, position=_OBJECT_POSITION, orientation=(0.3, -0.2, 0.4)),
    "sphere": gj.sphere(0.03, position=_OBJECT_POSITION),
    "box": gj.box((0.02, 0.03, 0.025), position=_OBJECT_POSITION, orientation=(0.3, -0.7, 1.1)),
    "ellipsoid": gj.ellipsoid((0.03, 0.015, 0.022), position=_OBJECT_POSITION, orientation=(0.3, -0.7, 1.1)),
}
_BATCH = 8

# Compile once per object type and shape for the whole module.
clearances_jit = jax.jit(gj.clearances)
capsules_jit = jax.jit(gj.grasp.clearance.hand_capsules)
seg_obj_jit = jax.jit(gj.grasp.distances.segment_object_distance)
seg_obj_grad_jit = jax.jit(jax.vmap(jax.grad(gj.grasp.distances.segment_object_distance, argnums=(1, 2)), in_axes=(None, 0, 0)))
seg_seg_jit = jax.jit(gj.grasp.distances.segment_segment_distance)
seg_seg_grad_jit = jax.jit(jax.vmap(jax.grad(gj.grasp.distances.segment_segment_distance, argnums=(0, 1, 2, 3))))
sd_jit = jax.jit(gj.signed_distance)
box_obj_jit = jax.jit(gj.grasp.distances.box_object_distance)


@pytest.fixture(scope="module")
def hand_r():
    """The DLR/HIT II hand with 10 mm fingertip spheres, so that the MJCF has tip geoms."""
    return gj.dlr_hit2(fingertip_radius=_FINGERTIP_RADIUS)


def _postures(hand, rng, n=_BATCH):
    q = rng.uniform(np.asarray(hand.q_min), np.asarray(hand.q_max), size=(n, hand.n_q))
    wrist = np.concatenate([rng.normal(0.0, 0.01, (n, 3)), rng.normal(0.0, 0.1, (n, 3))], axis=1)
    return q, wrist


def _quat(R):
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(R, dtype=np.float64).reshape(9))
    return quat


def _fmt(x):
    return " ".join(repr(float(v)) for v in np.ravel(x))


def _object_geom(parent, obj, name="object", pos=None, R=None):
    """Add ``obj`` as a MuJoCo geom (MuJoCo's cylinder axis is its local z, graspjax's local y)."""
    R = np.asarray(obj.rotation) if R is None else R
    pos = np.asarray(obj.position) if pos is None else pos
    if isinstance(obj, gj.Cylinder):
        kind, size = "cylinder", [obj.radius, obj.height / 2]
        R = R @ np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])  # z_mujoco = y_graspjax
    elif isinstance(obj, gj.Sphere):
        kind, size = "sphere", [obj.radius]
    elif isinstance(obj, gj.Box):
        kind, size = "box", obj.half_extents
    else:
        kind, size = "ellipsoid", obj.semi_axes
    ET.SubElement(parent, "geom", name=name, type=kind, size=_fmt(size), pos=_fmt(pos), quat=_fmt(_quat(R)))


def _scene(hand, obj):
    root = ET.fromstring(gj.verify.mjcf.hand_mjcf(hand))
    _object_geom(root.find("worldbody"), obj)
    return mujoco.MjModel.from_xml_string(ET.tostring(root, encoding="unicode"))


def _geom_id(model, name):
    try:
        return model.geom(name).id
    except KeyError:
        return None


# Pairs of geom types whose MuJoCo collider reports the signed distance also in penetration.
_G = mujoco.mjtGeom
_EXACT_IN_PENETRATION = {
    frozenset(int(t) for t in pair)
    for pair in [(_G.mjGEOM_SPHERE,), (_G.mjGEOM_SPHERE, _G.mjGEOM_CAPSULE), (_G.mjGEOM_CAPSULE,),
                 (_G.mjGEOM_SPHERE, _G.mjGEOM_BOX), (_G.mjGEOM_SPHERE, _G.mjGEOM_CYLINDER)]
}


def _mujoco_pairs(model, hand):
    """(field, index, geom1, geom2) of every clearance that has a pair of MJCF geoms."""
    names, obj, palm = hand.finger_names, model.geom("object").id, model.geom("palm").id
    caps = lambda i, k: model.geom(f"{names[i]}_{gc.CAPSULE_NAMES[k]}").id  # noqa: E731
    pairs = [("palm_object", (), palm, obj)]
    for i, f in enumerate(names):
        pairs += [("link_object", (i, k), caps(i, k), obj) for k in range(3)]
        pairs.append(("tip_object", (i,), caps(i, 3), obj))
        pairs += [("link_palm", (i, k - 1), caps(i, k), palm) for k in range(1, 4)]
        mount = _geom_id(model, f"{f}_mount")
        if mount is not None:
            pairs.append(("mount_object", (i,), mount, obj))
            pairs += [("link_mount", (j, i, k - 1), caps(j, k), mount) for j in range(len(names)) for k in range(1, 4)]
    pairs += [("finger_finger", (r,), caps(i, k), caps(j, m)) for r, (i, j, k, m) in enumerate(gc.FINGER_PAIR_INDEX)]
    return pairs


@pytest.mark.parametrize("kind", list(_OBJECTS))
def test_clearances_against_mujoco(hand_r, kind):
    obj = _OBJECTS[kind]
    model = _scene(hand_r, obj)
    data = mujoco.MjData(model)
    q, wrist = _postures(hand_r, np.random.default_rng(7))
    c = clearances_jit(hand_r, obj, q, wrist)
    qpos = mjcf.qpos_from_q(model, hand_r, q, wrist)
    pairs = _mujoco_pairs(model, hand_r)
    fromto = np.zeros(6)
    n_separated = n_overlap = n_exact_overlap = 0
    for b in range(_BATCH):
        data.qpos[:] = qpos[b]
        mujoco.mj_kinematics(model, data)
        for field, index, g1, g2 in pairs:
            ours = float(np.asarray(getattr(c, field))[(b,) + index])
            ref = mujoco.mj_geomDistance(model, data, g1, g2, 10.0, fromto)
            what = f"{field}{index} posture {b}: graspjax {ours:.12f}, MuJoCo {ref:.12f}"
            if field == "palm_object" and kind == "cylinder":
                # the capsule around the cylinder: conservative, exact where MuJoCo's closest
                # cylinder point is on the lateral surface
                y = (fromto[3:] - np.asarray(obj.position)) @ np.asarray(obj.rotation)[:, 1]
                assert ours <= ref + _MJ_TOL, what
                if abs(y) < float(obj.height) / 2 - _RIM_MARGIN_M:
                    assert ours == pytest.approx(ref, abs=_MJ_TOL), what
                continue
            types = frozenset([int(model.geom_type[g1]), int(model.geom_type[g2])])
            if ref > _MJ_TOL or types in _EXACT_IN_PENETRATION:
                assert ours == pytest.approx(ref, abs=_MJ_TOL), what
                n_exact_overlap += ref < -_OVERLAP_M
            else:
                assert ours < _MJ_TOL, what  # both report an overlap
            n_separated += ref > 0
            n_overlap += ref < -_OVERLAP_M
    # the postures exercise both regimes
    assert n_separated > 100 and n_overlap > 5 and n_exact_overlap > 0


def test_hand_capsules_are_the_mjcf_geoms(hand_r):
    model = mujoco.MjModel.from_xml_string(gj.verify.mjcf.hand_mjcf(hand_r))
    data = mujoco.MjData(model)
    q, wrist = _postures(hand_r, np.random.default_rng(3), n=4)
    wrist[:, :3] *= 20  # up to ~0.5 m from the origin
    caps = capsules_jit(hand_r, q, wrist)
    assert caps.segments.shape == (4, 5, 4, 2, 3) and caps.radii.shape == (4, 5, 4)
    assert caps.mount_segments.shape == (4, 5, 2, 3) and caps.mount_radius.shape == (4,)
    qpos = mjcf.qpos_from_q(model, hand_r, q, wrist)

    def assert_segment(ours, g, what):
        """A capsule geom's axis runs along its local z, in either direction."""
        half = model.geom_size[g, 1] if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE else 0.0
        axis = data.geom_xmat[g].reshape(3, 3)[:, 2]
        ends = np.stack([data.geom_xpos[g] - half * axis, data.geom_xpos[g] + half * axis])
        if np.linalg.norm(ours[0] - ends[0]) > np.linalg.norm(ours[0] - ends[1]):
            ends = ends[::-1]
        np.testing.assert_allclose(ours, ends, atol=_EXACT_TOL, err_msg=what)

    for b in range(4):
        data.qpos[:] = qpos[b]
        mujoco.mj_kinematics(model, data)
        for i, f in enumerate(hand_r.finger_names):
            for k, name in enumerate(gc.CAPSULE_NAMES):
                g = model.geom(f"{f}_{name}").id
                assert_segment(caps.segments[b, i, k], g, f"{f}_{name}")
                assert caps.radii[b, i, k] == pytest.approx(model.geom_size[g, 0], abs=_TOL_SAME)
            mount = _geom_id(model, f"{f}_mount")
            if mount is None:  # a base inside the palm box: zero-length mount at the base
                np.testing.assert_allclose(caps.mount_segments[b, i, 0], caps.mount_segments[b, i, 1], atol=_TOL_SAME)
                np.testing.assert_allclose(caps.mount_segments[b, i, 1], caps.segments[b, i, 0, 0], atol=_EXACT_TOL)
            else:
                assert_segment(caps.mount_segments[b, i], mount, f"{f}_mount")
                assert caps.mount_radius[b] == pytest.approx(model.geom_size[mount, 0], abs=_TOL_SAME)
    # the shipped hand: thumb, index, middle and ring bases lie outside the palm box
    assert [_geom_id(model, f"{f}_mount") is not None for f in hand_r.finger_names] == [True] * 4 + [False]


def test_mount_of_a_base_inside_the_palm_is_implied_by_the_proximal_link(hand_r):
    obj = _OBJECTS["sphere"]
    q, wrist = _postures(hand_r, np.random.default_rng(7))
    c = clearances_jit(hand_r, obj, q, wrist)  # the compilation of the MuJoCo test
    base = np.asarray(capsules_jit(hand_r, q, wrist).segments)[:, 4, 0, 0]
    r0 = float(hand_r.link_radii[0])
    np.testing.assert_allclose(c.mount_object[:, 4], np.linalg.norm(base - np.asarray(obj.position), axis=-1) - obj.radius - r0, atol=_EXACT_TOL)
    assert np.all(np.asarray(c.mount_object[:, 4]) >= np.asarray(c.link_object[:, 4, 0]) - _EXACT_TOL)


# --- segment versus object: dense sampling ----------------------------------------------------

_SEGMENT_OBJECTS = {
    "cylinder": gj.cylinder(0.02, 0.15, position=(0.01, -0.02, 0.03), orientation=(0.3, -0.7, 1.1)),
    "sphere": gj.sphere(0.02, position=(0.01, -0.02, 0.03)),
    "box": gj.box((0.01, 0.02, 0.03), position=(0.01, -0.02, 0.03), orientation=(0.3, -0.7, 1.1)),
    "ellipsoid": gj.ellipsoid((0.03, 0.012, 0.02), position=(0.01, -0.02, 0.03), orientation=(0.3, -0.7, 1.1)),
    "flat_ellipsoid": gj.ellipsoid((0.05, 0.001, 0.02), position=(0.01, -0.02, 0.03), orientation=(0.3, -0.7, 1.1)),
}


def _segments(rng, centre, n=24):
    """Random segments around ``centre``: many through the object, one of zero length."""
    a = centre + rng.normal(0.0, 0.03, (n, 3))
    b = a + rng.normal(0.0, 0.04, (n, 3))
    a[: n // 3] = centre + rng.normal(0.0, 0.004, (n // 3, 3))  # starting near the centre
    b[0] = a[0]
    return a, b


def _sampled_minimum(obj, a, b, n=2001):
    """min_t sd(a + t (b - a)) by two levels of dense sampling, and the resolution [m]."""
    t = np.linspace(0.0, 1.0, n)
    d = np.asarray(sd_jit(obj, a[:, None] + t[None, :, None] * (b - a)[:, None]))
    k = np.argmin(d, axis=1)
    lo, hi = t[np.maximum(k - 1, 0)], t[np.minimum(k + 1, n - 1)]  # holds a minimizer (convexity)
    t2 = lo[:, None] + np.linspace(0.0, 1.0, n)[None, :] * (hi - lo)[:, None]
    d2 = np.asarray(sd_jit(obj, a[:, None] + t2[:, :, None] * (b - a)[:, None]))
    resolution = 0.5 * (hi - lo) / (n - 1) * np.linalg.norm(b - a, axis=-1)
    return d2.min(axis=1), resolution


@pytest.mark.parametrize("kind", list(_SEGMENT_OBJECTS))
def test_segment_object_distance_matches_dense_sampling(kind):
    obj = _SEGMENT_OBJECTS[kind]
    a, b = _segments(np.random.default_rng(11), np.asarray(obj.position))
    ours = np.asarray(seg_obj_jit(obj, a, b))
    sampled, resolution = _sampled_minimum(obj, a, b)
    # sd is 1-Lipschitz: the sampled minimum is at most `resolution` above the true one
    assert np.all(ours <= sampled + _EXACT_TOL), ours - sampled
    assert np.all(ours >= sampled - resolution - _EXACT_TOL), ours - sampled
    assert np.sum(sampled < 0) >= 6 and np.sum(sampled > 0) >= 6  # penetrating and separated
    # a zero-length segment is a point
    assert ours[0] == pytest.approx(float(sd_jit(obj, a[0])), abs=_EXACT_TOL)
    # the box form of the search is the same function
    if kind == "box":
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = np.asarray(obj.rotation), np.asarray(obj.position)
        np.testing.assert_allclose(jax.jit(gj.grasp.distances.segment_box_distance)(T, obj.half_extents, a, b), ours, atol=_TOL_SAME)


@pytest.mark.parametrize("kind", ["cylinder", "box", "ellipsoid", "sphere"])
def test_segment_object_gradient_matches_finite_differences(kind):
    """Including penetrating segments whose deepest point lies on a ridge of the medial set."""
    obj = _SEGMENT_OBJECTS[kind]
    a, b = _segments(np.random.default_rng(5), np.asarray(obj.position), n=13)
    a, b = a[1:], b[1:]  # not the zero-length one (its distance is not differentiable at the centre)
    grads = np.concatenate([np.asarray(g) for g in seg_obj_grad_jit(obj, a, b)], axis=1)  # (12, 6)
    # central differences, evaluated 24 at a time (the compilation of the dense-sampling test)
    x = np.concatenate([a, b], axis=1)
    steps = _FD_STEP * np.eye(6)
    points = np.concatenate([x[:, None] + steps[None], x[:, None] - steps[None]], axis=1).reshape(-1, 24, 6)
    values = np.concatenate([np.asarray(seg_obj_jit(obj, p[:, :3], p[:, 3:])) for p in points]).reshape(len(x), 2, 6)
    fd = (values[:, 0] - values[:, 1]) / (2 * _FD_STEP)
    np.testing.assert_allclose(grads, fd, atol=_FD_TOL)


# --- segment versus segment --------------------------------------------------------------------


def _point_segment(p, a, b):
    d = b - a
    dd = d @ d
    t = 0.0 if dd == 0 else np.clip((p - a) @ d / dd, 0.0, 1.0)
    return np.linalg.norm(a + t * d - p)


def _segment_segment_reference(a0, a1, b0, b1):
    """min over s of the point-segment distance from a0 + s (a1 - a0) to b0-b1 (convex in s),
    by a golden-section search in NumPy, against the endpoints too."""
    g = lambda s: _point_segment(a0 + s * (a1 - a0), b0, b1)  # noqa: E731
    lo, hi, r = 0.0, 1.0, (np.sqrt(5.0) - 1.0) / 2.0
    for _ in range(120):
        m1, m2 = hi - r * (hi - lo), lo + r * (hi - lo)
        lo, hi = (lo, m2) if g(m1) < g(m2) else (m1, hi)
    return min(g(0.0), g(1.0), g(0.5 * (lo + hi)))


def _special_segment_pairs():
    e = np.eye(3)
    o = np.zeros(3)
    near = np.array([np.cos(1e-9), np.sin(1e-9), 0.0])
    return [
        (o, e[0], e[1], e[1] + e[0]),  # parallel, overlapping
        (o, e[0], e[1] + 2 * e[0], e[1] + 3 * e[0]),  # parallel, disjoint
        (o, e[0], 0.5 * e[0], 2 * e[0]),  # collinear, overlapping (distance 0)
        (o, e[0], 2 * e[0], 3 * e[0]),  # collinear, disjoint
        (o, e[0], 0.5 * e[0] - e[1], 0.5 * e[0] + e[1]),  # crossing (distance 0)
        (e[2], e[2], -e[1], e[1]),  # a point and a segment
        (e[0] + e[1], e[0] + e[1], e[2], e[2]),  # two points
        (o, e[0], e[2], e[2] + near),  # parallel to 1e-9 rad
        (o, e[0], e[2] + 0.5 * e[0], e[2] + 0.5 * e[0] + near),
    ]


def test_segment_segment_distance_against_reference():
    rng = np.random.default_rng(2)
    pairs = [tuple(rng.normal(0.0, 0.05, (4, 3))) for _ in range(24)] + _special_segment_pairs()
    a0, a1, b0, b1 = (np.array(x) for x in zip(*pairs))
    ours = np.asarray(seg_seg_jit(a0, a1, b0, b1))
    ref = np.array([_segment_segment_reference(*p) for p in pairs])
    np.testing.assert_allclose(ours, ref, atol=_EXACT_TOL, rtol=_EXACT_TOL)
    np.testing.assert_allclose(ours, np.asarray(seg_seg_jit(b0, b1, a0, a1)), atol=_TOL_SAME)  # symmetric
    grads = seg_seg_grad_jit(a0, a1, b0, b1)
    assert all(np.all(np.isfinite(g)) for g in grads)  # parallel, zero-length, crossing: no NaN
    # translating B along the unit offset between the segments moves their distance at rate 1,
    # well defined although the closest points of parallel segments are not unique
    e = np.eye(3)
    for j, offset in [(0, e[1]), (3, e[0]), (7, e[2]), (8, e[2])]:
        k = 24 + j
        rate = (np.asarray(grads[2][k]) + np.asarray(grads[3][k])) @ offset
        assert rate == pytest.approx(1.0, abs=_RATE_TOL), j


def test_segment_segment_gradient_matches_finite_differences():
    rng = np.random.default_rng(4)
    x = rng.normal(0.0, 0.05, (6, 12))
    # near-parallel (tilted towards each other), overlapping and not: closest points at an end,
    # strictly, so the distance is smooth there
    for angle in (1e-2, 1e-3):
        u = np.array([np.cos(angle), 0.0, -np.sin(angle)])
        x = np.vstack([x, np.concatenate([[0, 0, 0], [0.05, 0, 0], [0.01, 0.0, 0.02], 0.05 * u + [0.01, 0.0, 0.02]])])
        x = np.vstack([x, np.concatenate([[0, 0, 0], [0.05, 0, 0], [0.06, 0.0, 0.02], 0.05 * u + [0.06, 0.0, 0.02]])])
    grads = np.concatenate([np.asarray(g) for g in seg_seg_grad_jit(*(x[:, 3 * i : 3 * i + 3] for i in range(4)))], axis=1)
    for k in range(len(x)):
        fd = central_fd(lambda v: seg_seg_jit(v[:3], v[3:6], v[6:9], v[9:]), x[k], eps=_FD_STEP)
        np.testing.assert_allclose(grads[k], fd, atol=_FD_TOL, err_msg=f"pair {k}")


# --- palm box versus object ----------------------------------------------------------------------


@pytest.mark.parametrize("kind", ["cylinder", "box", "ellipsoid"])
def test_box_object_distance_against_mujoco(kind):
    """Random palm-sized box poses, placed (with MuJoCo's distance) within -2 mm ... 8 mm of the object."""
    obj = _SEGMENT_OBJECTS[kind]
    rng = np.random.default_rng(9)
    he = np.array([0.02, 0.05, 0.0525])
    root = ET.fromstring("<mujoco><worldbody/></mujoco>")
    body = ET.SubElement(root.find("worldbody"), "body", name="palm", mocap="true")  # world geoms are static
    ET.SubElement(body, "geom", name="palm", type="box", size=_fmt(he))
    _object_geom(root.find("worldbody"), obj)
    model = mujoco.MjModel.from_xml_string(ET.tostring(root, encoding="unicode"))
    data = mujoco.MjData(model)
    g_palm, g_obj = model.geom("palm").id, model.geom("object").id
    fromto = np.zeros(6)

    def mj_distance(R, p):
        data.mocap_pos[0], data.mocap_quat[0] = p, _quat(R)
        mujoco.mj_kinematics(model, data)
        return mujoco.mj_geomDistance(model, data, g_palm, g_obj, 10.0, fromto)

    n = 16
    R = np.asarray(gj.model.kinematics.rotation_xyz_fixed(rng.uniform(-np.pi, np.pi, (n, 3))))
    direction = rng.normal(size=(n, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    gap = rng.uniform(-0.002, 0.008, n)
    p = np.zeros((n, 3))
    for k in range(n):  # move the box along `direction` until MuJoCo's distance is `gap`
        lo, hi = 0.0, 0.2
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if mj_distance(R[k], np.asarray(obj.position) + mid * direction[k]) < gap[k] else (lo, mid)
        p[k] = np.asarray(obj.position) + hi * direction[k]
    ours = np.asarray(box_obj_jit((R, p), he, obj))  # the pose as a pair (R_world_box, p_world_box)
    n_exact = 0
    for k in range(n):
        ref = mj_distance(R[k], p[k])
        if ref <= _MJ_TOL:
            assert ours[k] < _MJ_TOL, k  # both overlap
        elif kind == "cylinder":
            assert ours[k] <= ref + _MJ_TOL, k  # conservative
            y = (fromto[3:] - np.asarray(obj.position)) @ np.asarray(obj.rotation)[:, 1]
            if abs(y) < float(obj.height) / 2 - _RIM_MARGIN_M:
                assert ours[k] == pytest.approx(ref, abs=_MJ_TOL), k
                n_exact += 1
        else:
            assert ours[k] == pytest.approx(ref, abs=_MJ_TOL), k  # exact when apart
            n_exact += 1
    assert n_exact >= 5


# --- gradients, batching, float32, validation -----------------------------------------------------


def test_clearance_gradients_match_finite_differences(hand_r):
    """d(w · clearance_vector)/d(q, wrist, object position), w random: every kind of entry."""
    obj = _OBJECTS["cylinder"]
    q, wrist = _postures(hand_r, np.random.default_rng(12), n=1)
    weights = np.random.default_rng(13).uniform(-1.0, 1.0, 271)

    def cylinder_at(pos):
        return gj.cylinder(obj.radius, obj.height, position=pos, rotation=obj.rotation)

    def scalar(q_, w_, pos):
        return jnp.dot(gj.grasp.clearance.clearance_vector(gj.clearances(hand_r, cylinder_at(pos), q_, w_)), weights)

    grads = jax.jit(jax.grad(scalar, argnums=(0, 1, 2)))(q[0], wrist[0], obj.position)

    def value(v):  # the single-posture compilation of test_jit_vmap_equals_python_loop
        return np.dot(gj.grasp.clearance.clearance_vector(clearances_jit(hand_r, cylinder_at(v[21:]), v[:15], v[15:21])), weights)

    x = np.concatenate([q[0], wrist[0], np.asarray(obj.position)])
    fd = central_fd(value, x, eps=_FD_STEP)
    np.testing.assert_allclose(np.concatenate([np.asarray(g) for g in grads]), fd, atol=_FD_TOL_CLEARANCES)


def test_jit_vmap_equals_python_loop(hand_r):
    obj = _OBJECTS["cylinder"]
    q, wrist = _postures(hand_r, np.random.default_rng(7))
    batched = clearances_jit(hand_r, obj, q, wrist)
    for b in range(3):
        one = clearances_jit(hand_r, obj, q[b], wrist[b])
        for field, x in zip(gj.Clearances._fields, one):
            np.testing.assert_allclose(getattr(batched, field)[b], x, atol=_TOL_SAME, err_msg=field)


def test_self_clearance_is_the_self_part_of_clearances(hand_r):
    # random postures (all in self-contact), one clear posture and a flexed thumb in the palm,
    # each with its own (non-zero) wrist pose: the self-clearance depends neither on the wrist nor
    # on the object. The batch shape is the module's, so clearances_jit is already compiled.
    q, wrist = _postures(hand_r, np.random.default_rng(11))
    lo, hi = np.asarray(hand_r.q_min), np.asarray(hand_r.q_max)
    q[-2] = lo + 0.05 * (hi - lo)
    q[-1] = [0.0, 0.85, 1.1] + [0.0, 0.25, 0.25] * 4
    c = clearances_jit(hand_r, _OBJECTS["box"], q, wrist)
    pairs_ref = np.minimum(np.min(c.finger_finger, axis=1), np.min(c.link_mount, axis=(1, 2, 3)))
    palm_ref = np.min(c.link_palm, axis=(1, 2))
    ref = np.minimum(pairs_ref, palm_ref)
    assert ref[-2] > 0 and (ref[:-2] < 0).all() and palm_ref[-1] < min(pairs_ref[-1], 0.0)
    ours = np.asarray(jax.jit(gj.grasp.clearance.self_clearance)(hand_r, q))
    np.testing.assert_allclose(ours, ref, atol=_EXACT_TOL)
    np.testing.assert_allclose(gj.grasp.clearance.self_clearance(hand_r, q[3]), ours[3], atol=_TOL_SAME)
    # its two stages (the start sampler calls them apart): the capsule pairs, the palm search
    pairs = jax.jit(jax.vmap(lambda q_: gc._self_pair_margin_core(hand_r, q_)))(q)
    palm = jax.jit(jax.vmap(lambda q_: gc._link_palm_margin_core(hand_r, q_)))(q)
    np.testing.assert_allclose(pairs, pairs_ref, atol=_EXACT_TOL)
    np.testing.assert_allclose(palm, palm_ref, atol=_EXACT_TOL)
    with pytest.raises(ValueError, match="^q:"):
        gj.grasp.clearance.self_clearance(hand_r, q[:, :14])
    with pytest.raises(TypeError, match="^hand:"):
        gj.grasp.clearance.self_clearance(_OBJECTS["box"], q)


def test_float32_runs_without_nan(hand_r):
    hand32 = gj.dlr_hit2(fingertip_radius=_FINGERTIP_RADIUS, dtype=jnp.float32)
    o = _OBJECTS["ellipsoid"]
    obj32 = gj.ellipsoid(o.semi_axes, position=o.position, rotation=o.rotation, dtype=jnp.float32)
    q, wrist = _postures(hand_r, np.random.default_rng(7))

    def least(q_, w_):
        c = gj.clearances(hand32, obj32, q_, w_)
        return jnp.sum(gj.grasp.clearance.min_clearance(c)), c

    (g_q, g_w), c32 = jax.jit(jax.grad(least, argnums=(0, 1), has_aux=True))(q.astype(np.float32), wrist.astype(np.float32))
    c64 = clearances_jit(hand_r, o, q, wrist)
    for field in gj.Clearances._fields:
        x32 = np.asarray(getattr(c32, field))
        assert x32.dtype == np.float32 and np.all(np.isfinite(x32)), field
        np.testing.assert_allclose(x32, getattr(c64, field), atol=_F32_TOL, err_msg=field)
    for g in (g_q, g_w):
        assert g.dtype == jnp.float32 and np.all(np.isfinite(g))


def test_layout_of_the_constraint_vector(hand_r):
    idx = gc.FINGER_PAIR_INDEX
    assert idx.shape == (160, 4) and not idx.flags.writeable
    assert np.all(idx[:, 0] < idx[:, 1]) and len({tuple(r) for r in idx}) == 160
    np.testing.assert_array_equal(idx[16 * 3 + 4 * 2 + 1], [0, 4, 2, 1])  # 4th pair (thumb, pinky), distal vs medial
    np.testing.assert_array_equal(gc.finger_pair_index(3).shape, (48, 4))
    obj = _OBJECTS["sphere"]
    q, wrist = _postures(hand_r, np.random.default_rng(7))
    c = clearances_jit(hand_r, obj, q, wrist)
    v = np.asarray(gj.grasp.clearance.clearance_vector(c))
    assert v.shape == (_BATCH, 271)
    parts = [c.link_object, c.mount_object, c.palm_object[:, None], c.finger_finger, c.link_palm, c.link_mount]
    np.testing.assert_array_equal(v, np.concatenate([np.asarray(x).reshape(_BATCH, -1) for x in parts], axis=1))
    np.testing.assert_array_equal(gj.grasp.clearance.min_clearance(c), v.min(axis=1))


@pytest.mark.parametrize("kind", list(_OBJECTS))
def test_clearance_gradient_has_no_scatter_add(hand_r, kind):
    """No scatter-add in the clearances' gradient (the transpose of a gather): on a GPU XLA adds
    a scatter's repeated indices with atomics, in no fixed order, and a sweep would not repeat
    bit for bit. Tracing only, no compilation."""
    q, wrist = _postures(hand_r, np.random.default_rng(3), n=1)

    def scalar(q_, w_):
        return jnp.sum(gj.grasp.clearance.clearance_vector(gj.clearances(hand_r, _OBJECTS[kind], q_, w_)))

    jaxpr = jax.make_jaxpr(jax.grad(scalar, argnums=(0, 1)))(q[0], wrist[0]).jaxpr
    names = {eqn.primitive.name for eqn in jaxpr_equations(jaxpr)}
    assert "sqrt" in names and "scan" in names  # the walk reaches the distances and the bisection loop
    assert "scatter-add" not in names and "gather" not in names, sorted(names)


@pytest.mark.parametrize("n_fingers", [1, 3])
def test_pair_rows_follow_finger_pair_index_for_any_finger_count(n_fingers):
    """``finger_finger`` of a hand with fewer fingers: row r is capsule k of finger i against
    capsule l of finger j for (i, j, k, l) = finger_pair_index(nf)[r] (none for one finger)."""
    from graspjax.model import hand as hm

    nf = n_fingers
    hand = hm.make_hand(T_wrist_base=hm.dlr_base_transforms()[:nf], dh_alpha=hm._DLR_DH_ALPHA, dh_a=hm._DLR_DH_A,
                        dh_d=hm._DLR_DH_D, dh_theta=hm._DLR_DH_THETA, q_min=hm._DLR_Q_MIN, q_max=hm._DLR_Q_MAX,
                        fingertip_radius=_FINGERTIP_RADIUS, finger_names=hm.FINGER_NAMES[:nf])
    q, wrist = _postures(hand, np.random.default_rng(5), n=1)
    c = clearances_jit(hand, _OBJECTS["sphere"], q[0], wrist[0])
    idx = gc.finger_pair_index(nf)
    assert c.finger_finger.shape == (len(idx),) == (16 * nf * (nf - 1) // 2,)
    assert gj.grasp.clearance.clearance_vector(c).shape == (7 * nf + 1 + len(idx) + 3 * nf * nf,)  # 271 for five fingers
    if nf > 1:
        caps = capsules_jit(hand, q[0], wrist[0])
        seg, rad = np.asarray(caps.segments), np.asarray(caps.radii)
        i, j, k, m = idx.T
        ref = seg_seg_jit(seg[i, k, 0], seg[i, k, 1], seg[j, m, 0], seg[j, m, 1]) - rad[i, k] - rad[j, m]
        np.testing.assert_allclose(c.finger_finger, ref, atol=_TOL_SAME)


def test_input_validation(hand_r):
    obj = _OBJECTS["sphere"]
    q, wrist = np.asarray(hand_r.q_mid), np.zeros(6)
    with pytest.raises(ValueError, match="^q:"):
        gj.clearances(hand_r, obj, q[:14], wrist)
    with pytest.raises(ValueError, match="^wrist:"):
        gj.grasp.clearance.hand_capsules(hand_r, q, np.zeros(5))
    with pytest.raises(ValueError, match="^wrist:"):
        gj.clearances(hand_r, obj, q, np.full(6, np.nan))
    with pytest.raises(TypeError, match="^obj:"):
        gj.clearances(hand_r, "cylinder", q, wrist)
    with pytest.raises(TypeError, match="^hand:"):
        gj.grasp.clearance.hand_capsules(obj, q, wrist)
    with pytest.raises(ValueError, match="^a:"):
        gj.grasp.distances.segment_object_distance(obj, np.zeros(2), np.zeros(3))
    with pytest.raises(ValueError, match="^b1:"):
        gj.grasp.distances.segment_segment_distance(np.zeros(3), np.zeros(3), np.zeros(3), np.zeros((2, 4)))
    with pytest.raises(ValueError, match="^T_world_box:"):
        gj.grasp.distances.box_object_distance(np.eye(3), np.ones(3), obj)
    with pytest.raises(ValueError, match="^half_extents:"):
        gj.grasp.distances.segment_box_distance(np.eye(4), np.ones(2), np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match="^half_extents:"):
        gj.grasp.distances.box_object_distance(np.eye(4), np.array([0.01, -0.01, 0.01]), obj)
    with pytest.raises(ValueError, match="^T_world_box:"):
        gj.grasp.distances.box_object_distance(np.diag([1.0, 1.0, -1.0, 1.0]), np.ones(3), obj)  # a reflection
    with pytest.raises(ValueError, match="^R_world_box:"):
        gj.grasp.distances.box_object_distance((2 * np.eye(3), np.zeros(3)), np.ones(3), obj)
