"""MJX contact check (graspjax.verify.mjx_check) against C MuJoCo and the optimizer's clearances.

One MJX model (the stored grasp's ⌀4 cm cylinder, palm–cylinder measured analytically since
MJX 3.17 has no box–cylinder function) and one compiled check of a batch of four postures
are shared by every test (module fixtures; an MJX compilation costs ~20 s here):

  0. an optimized, collision-free grasp from a real sweep (tests/data, see its provenance);
  1. the same grasp with index and middle finger abducted into each other;
  2. the same hand orientation with the palm centre at the object's centre;
  3. the grasp with the wrist pulled back 1 cm along the palm normal (fingertips off).

References: C MuJoCo's ``mj_collision`` on the same check model (geom margins make it report
every pair within ``report_range``) and ``mj_geomDistance``, and graspjax.grasp.clearance.
"""

import json
import pathlib

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

import graspjax as gj
from graspjax.verify import mjcf
from graspjax.verify import mjx_check as mc
from helpers import dot_precisions

_DATA = pathlib.Path(__file__).parent / "data" / "grasp_cylinder_4cm_collision_free.json"
# MJX's closed-form colliders regularize the closest-point parameters (1e-6 added to |ab|^2 and
# to 1 - cos^2): a second-order error, observed <= 6.9e-8 m on the hand's capsules (the stored grasp
# and its three variants below, against C and against the analytic distances). The documented
# agreement (docs/checks-and-physics.md) is < 1e-7 m.
_MJ_TOL = 1e-7  # [m] MJX vs C MuJoCo, closed-form pairs (sphere/capsule pairs)
_ANALYTIC_TOL = 1e-7  # [m] MJX vs graspjax.grasp.clearance, closed-form pairs
_CROSSED_DEPTH = 5e-3  # [m] index and middle abducted into each other overlap at least this much
_PALM_DEPTH_TOL = 1e-9  # [m] the analytic palm box holds the 2 cm cylinder radius deep at least
_MOUNT_DEPTH = 1e-3  # [m] MJX sees the mounts inside the object when the palm is at its centre
_TIP_GAP = 5e-3  # [m] fingertips 1 cm back along the palm normal are at least this far off
_REPORT_RANGE_SLACK = 1e-4  # [m] pairs MJX puts this far inside report_range C reports as well
_ROWS_TOL = 1e-12  # [m] the clearance rows are the report's distances
_FD_STEP = 1e-6  # [rad] central differences of the rows
_FD_TOL = 1e-6  # [m/rad] JVP of the rows against central differences
_MIN_MOTION = 1e-2  # [m/rad] the FD direction moves some pair this fast at least
_VIOLATED_ROW = 1e-3  # [m] the palm at the object's centre violates a row by at least this


def _stored_grasp():
    d = json.loads(_DATA.read_text())
    o = d["object"]
    obj = gj.cylinder(o["radius"], o["height"], position=o["position"], orientation=o["orientation"], mass=o["mass"])
    return gj.dlr_hit2(d["fingertip_radius"]), obj, np.array(d["q"]), np.array(d["wrist"])


@pytest.fixture(scope="module")
def setup():
    hand, obj, q, wrist = _stored_grasp()
    hm = mc.make_hand_mjx(hand, obj, unsupported="analytic", fast_compile=True)
    R_world_wrist = np.asarray(gj.model.kinematics.rotation_xyz_fixed(wrist[3:]))
    # 1: index (q0 index 3) and middle (q0 index 6) abducted towards each other (index at +y)
    q_cross = q.copy()
    q_cross[3], q_cross[6] = 0.26, -0.26
    q_cross[4], q_cross[5] = q[7], q[8]  # the middle finger's flexion, so that they meet
    # 2: palm centre at the object's centre
    wrist_palm = wrist.copy()
    wrist_palm[:3] = np.asarray(obj.position) - R_world_wrist @ np.asarray(hand.palm_center)
    # 3: 1 cm back along the palm normal (+x of {W} points from the palm to the fingers' flexion side)
    wrist_back = wrist.copy()
    wrist_back[:3] -= 0.01 * R_world_wrist[:, 0]
    qs = np.stack([q, q_cross, q, q])
    wrists = np.stack([wrist, wrist, wrist_palm, wrist_back])
    report = jax.device_get(mc.check_contacts(hm, obj, qs, wrists))
    return hand, obj, hm, qs, wrists, report


def _c_contacts(hm, qpos):
    """{(geom name, geom name): least dist} from C MuJoCo's mj_collision on the check model."""
    model = hm.model
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model, data)
    mujoco.mj_collision(model, data)
    out = {}
    for c in data.contact[: data.ncon]:
        key = tuple(sorted((model.geom(c.geom1).name, model.geom(c.geom2).name)))
        out[key] = min(out.get(key, np.inf), float(c.dist))
    return out


def test_optimized_grasp_passes(setup):
    _, _, hm, _, _, rep = setup
    assert bool(rep.passed[0]), mc.ContactStatus.describe(rep.status[0])
    assert rep.finger_finger_penetration[0] <= hm.penetration_tol
    assert np.all(np.abs(rep.tip_distance[0]) <= hm.tip_gap_tol)


def test_fingers_through_each_other_flagged(setup):
    hand, obj, hm, qs, wrists, rep = setup
    # independent evidence: C MuJoCo finds index and middle overlapping
    c = _c_contacts(hm, mjcf.qpos_from_q(hm.model, hand, qs[1], wrists[1]))

    def finger(name):
        f, _, part = name.partition("_")
        return f if f in hand.finger_names and part != "mount" else None

    between = {k: v for k, v in c.items() if finger(k[0]) and finger(k[1]) and finger(k[0]) != finger(k[1])}
    depth_index_middle = -min(v for k, v in between.items() if {finger(k[0]), finger(k[1])} == {"index", "middle"})
    assert depth_index_middle > _CROSSED_DEPTH
    assert rep.status[1] & mc.ContactStatus.FINGER_FINGER
    assert not rep.passed[1]
    np.testing.assert_allclose(rep.finger_finger_penetration[1], -min(between.values()), atol=_MJ_TOL)


def test_palm_inside_object_flagged(setup):
    _, _, hm, _, _, rep = setup
    assert rep.status[2] & mc.ContactStatus.HAND_OBJECT
    assert not rep.passed[2]
    names = list(hm.body_geom_names)
    assert hm.analytic_pairs == (("palm", "object"),)
    # the palm box (analytic, MJX lacks box-cylinder) holds the 2 cm cylinder radius deep at least
    assert rep.object_penetration[2, names.index("palm")] >= 0.02 - _PALM_DEPTH_TOL
    # and MJX itself sees the mounts and proximal links inside the object
    assert max(rep.object_penetration[2, names.index(n)] for n in names if n.endswith("_mount")) > _MOUNT_DEPTH


def test_fingertips_off_the_surface_flagged(setup):
    _, _, _, _, _, rep = setup
    assert rep.status[3] & mc.ContactStatus.TIP_GAP
    assert np.max(rep.tip_distance[3]) > _TIP_GAP


def test_mjx_distances_agree_with_c_mujoco(setup):
    """Every closed-form pair C's mj_collision reports (within the margins) has MJX's distance to
    1e-7 m, and every closed-form pair MJX puts within the margin range C reports as well; the
    pairs far apart agree with mj_geomDistance."""
    hand, _, hm, qs, wrists, rep = setup
    kinds = np.array(hm.pair_kind)
    closed = np.flatnonzero(kinds == "closed_form")
    assert closed.size > 150
    worst = 0.0
    for b in range(qs.shape[0]):
        qpos = mjcf.qpos_from_q(hm.model, hand, qs[b], wrists[b])
        c = _c_contacts(hm, qpos)
        data = mujoco.MjData(hm.model)
        data.qpos[:] = qpos
        mujoco.mj_kinematics(hm.model, data)
        for k in closed:
            key = tuple(sorted(hm.pair_names[k]))
            d_mjx = float(rep.pair_distance[b, k])
            if d_mjx < hm.report_range - _REPORT_RANGE_SLACK:
                assert key in c, (b, key, d_mjx)
            if key in c:
                worst = max(worst, abs(d_mjx - c[key]))
                assert abs(d_mjx - c[key]) <= _MJ_TOL, (b, key, d_mjx, c[key])
            else:
                d_c = mujoco.mj_geomDistance(hm.model, data, *map(int, hm.pair_geoms[k]), 0.2, None)
                assert abs(d_mjx - d_c) <= _MJ_TOL, (b, key, d_mjx, d_c)
    assert worst > 0.0 or closed.size == 0  # some pair was actually compared


def test_mjx_agrees_with_analytic_clearances(setup):
    """Finger-finger capsule/sphere pairs: MJX = the optimizer's exact distances to 1e-7 m.

    The optimizer's ``clearances(...).finger_finger`` is segment_segment_distance of the
    hand_capsules minus the radii (graspjax.grasp.clearance); those two are evaluated here directly
    (the full clearances would cost a further ~30 s of compilation in this suite)."""
    hand, obj, hm, qs, wrists, rep = setup
    caps = jax.device_get(jax.jit(gj.grasp.clearance.hand_capsules)(hand, qs, wrists))
    idx = gj.grasp.clearance.FINGER_PAIR_INDEX
    seg = caps.segments  # (B, nf, 4, 2, 3)
    A, B_ = seg[:, idx[:, 0], idx[:, 2]], seg[:, idx[:, 1], idx[:, 3]]  # (B, P, 2, 3)
    d = np.asarray(jax.jit(gj.grasp.distances.segment_segment_distance)(A[..., 0, :], A[..., 1, :], B_[..., 0, :], B_[..., 1, :]))
    finger_finger = d - caps.radii[:, idx[:, 0], idx[:, 2]] - caps.radii[:, idx[:, 1], idx[:, 3]]
    index = {}
    for r, (i, j, k, l) in enumerate(idx):
        a = f"{hand.finger_names[i]}_{gj.grasp.clearance.CAPSULE_NAMES[k]}"
        b = f"{hand.finger_names[j]}_{gj.grasp.clearance.CAPSULE_NAMES[l]}"
        index[tuple(sorted((a, b)))] = r
    compared = 0
    for p, names in enumerate(hm.pair_names):
        key = tuple(sorted(names))
        if hm.pair_class[p] == "finger_finger" and key in index:
            np.testing.assert_allclose(rep.pair_distance[:, p], finger_finger[:, index[key]], atol=_ANALYTIC_TOL,
                                       err_msg=str(key))
            compared += 1
    assert compared == len(idx)


def test_mjx_clearance_rows_are_the_checks_distances_and_differentiable(setup):
    """problem.clearance = "mjx": the constraint rows are the check's own pair distances
    (finger-finger, finger-palm, non-fingertip hand geoms against the object; the palm-cylinder
    pair analytic), and their JVP along a joint-angle direction matches central differences."""
    hand, obj, hm, qs, wrists, rep = setup
    clr = mc.MJXClearance(hm, mc._import_mjx().make_data(hm.mjx_model))
    # one compiled program gives rows and JVPs, (rows, d rows along dq) per posture, compiled
    # like the fixture's check (fast_compile: XLA's CPU optimizations off; MJX compiles slowly)
    dq = np.linspace(-1.0, 1.0, qs.shape[1])
    dqs = np.broadcast_to(dq, qs.shape)
    rows_and_jvp = jax.jit(jax.vmap(lambda q, w, dq: jax.jvp(
        lambda q_: mc.clearance_distances(clr, obj, q_, w), (q,), (dq,)))).lower(qs, wrists, dqs).compile(
        compiler_options=mc.FAST_COMPILE_OPTIONS)
    rows, tangents = rows_and_jvp(qs, wrists, dqs)
    t = hm._tables
    pairs = np.flatnonzero(t["finger_finger"] | t["finger_palm"])
    assert rows.shape == (qs.shape[0], clr.n_rows)
    # the report marks separated convex pairs +inf (not measured); the rows read report_range there
    expected = np.where(np.isinf(rep.pair_distance[:, pairs]), hm.report_range, rep.pair_distance[:, pairs])
    np.testing.assert_allclose(rows[:, :pairs.size], expected, atol=_ROWS_TOL)
    body = np.asarray(rows[:, pairs.size:])
    np.testing.assert_allclose(np.maximum(-body, 0.0), rep.object_penetration, atol=_ROWS_TOL)
    assert np.any(body[2] < -_VIOLATED_ROW)  # the palm inside the object (posture 2) is a violated row
    # central differences at posture 1 through the same program (same shapes: no new compile)
    eps = _FD_STEP
    q_fd = np.array(qs)
    q_fd[0], q_fd[1] = qs[1] + eps * dq, qs[1] - eps * dq
    w_fd = np.array(wrists)
    w_fd[:2] = wrists[1]
    plus_minus = np.asarray(rows_and_jvp(q_fd, w_fd, dqs)[0])
    fd = (plus_minus[0] - plus_minus[1]) / (2 * eps)
    closed = np.array([hm.pair_kind[k] == "closed_form" for k in pairs])
    assert np.abs(fd[:pairs.size][closed]).max() > _MIN_MOTION  # the direction moves the fingers
    np.testing.assert_allclose(np.asarray(tangents[1])[:pairs.size][closed], fd[:pairs.size][closed], atol=_FD_TOL)


def test_missing_mjx_pair_raises_at_setup():
    hand, obj, _, _ = _stored_grasp()
    with pytest.raises(ValueError, match=r"palm \(box\).*object \(cylinder\)|object \(cylinder\).*palm \(box\)"):
        mc.make_hand_mjx(hand, obj)
    with pytest.raises(ValueError, match="ellipsoid"):
        mc.make_hand_mjx(hand, gj.ellipsoid((0.02, 0.03, 0.04)))


def test_bad_input_raises_before_tracing(setup):
    hand, obj, hm, qs, wrists, _ = setup
    with pytest.raises(ValueError, match="q"):
        mc.check_contacts(hm, obj, qs[:, :14], wrists)
    bad = wrists.copy()
    bad[0, 0] = np.nan
    with pytest.raises(ValueError, match="wrist"):
        mc.check_contacts(hm, obj, qs, bad)
    with pytest.raises(ValueError, match="obj.radius"):
        mc.check_contacts(hm, gj.cylinder(0.021, 0.15), qs, wrists)
    with pytest.raises(ValueError, match="fingertip_radius"):
        mc.make_hand_mjx(gj.dlr_hit2(), obj, unsupported="analytic")


def test_the_check_traces_full_precision_products(setup):
    """float32 on a GPU: every dot_general of the traced check asks for HIGHEST (not TF32)."""
    from mujoco import mjx

    _, obj, hm, qs, wrists, _ = setup
    args = (hm.mjx_model, mjx.make_data(hm.mjx_model), obj, np.asarray(qs, np.float32), np.asarray(wrists, np.float32))
    with jax.numpy_rank_promotion("allow"):
        jpr = jax.make_jaxpr(lambda *a: mc._check_batch(hm, *a))(*args)
    precisions = dot_precisions(jpr.jaxpr)
    assert precisions and all(p == (jax.lax.Precision.HIGHEST,) * 2 for p in precisions), set(precisions)


def test_the_trace_cache_gives_the_same_report_without_tracing_again(setup, tmp_path, monkeypatch):
    """The CLI keeps the check's traced program on disk (graspjax.io.trace_cache); a new model of the
    same scene must load it, not trace MJX again, and report exactly what the traced check does."""
    from graspjax.io import trace_cache as _trace_cache

    hand, obj, _, qs, wrists, report = setup
    monkeypatch.setattr(_trace_cache, "_directory", tmp_path)  # restored after the test
    hm = mc.make_hand_mjx(hand, obj, unsupported="analytic", fast_compile=True)  # a fresh model
    first = jax.device_get(mc.check_contacts(hm, obj, qs, wrists))  # traced, exported, then compiled
    files = list(tmp_path.glob("mjx_check-*.jaxexport"))
    assert len(files) == 1
    for name, ref in zip(mc.ContactReport._fields, report):
        np.testing.assert_array_equal(getattr(first, name), ref, err_msg=name)
    # a fresh model of the same scene finds the entry and does not trace (its compilation, of the
    # same program as above, is left out: about 20 s here)
    from mujoco import mjx

    monkeypatch.setattr(jax.export, "export", lambda *a, **k: pytest.fail("the check was traced again"))
    hm2 = mc.make_hand_mjx(hand, obj, unsupported="analytic", fast_compile=True)
    exp, leaves = mc._exported_check(hm2, mjx.make_data(hm2.mjx_model), obj, jnp.asarray(qs), jnp.asarray(wrists))
    assert exp.serialize() == files[0].read_bytes()
    assert [a.shape for a in exp.in_avals[: len(leaves)]] == [np.shape(x) for x in leaves]
