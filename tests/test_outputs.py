"""Output files of a grasp sweep: the MJCF grasp scene against graspjax's FK and objects (MuJoCo C
is the reference: sites to 1e-9 m, object surfaces by MuJoCo's own ray-geom intersection), the
atomic writers (complete files, nothing left behind, old file kept on failure) and the PNG plots."""
import json
import os
import pathlib
import stat
from typing import NamedTuple

import jax
import matplotlib.image
import mujoco
import numpy as np
import pytest

import graspjax
from graspjax.io import files, plots
from graspjax.verify import mjcf
from helpers import random_postures

_TOLERANCE = 1e-9  # m, MuJoCo's FK against graspjax's (docs/model.md §3)
_TOL_SAME = 1e-15  # values written into the model and read back (qpos, ctrl, sizes, positions)
_CONSTRAINT_TOL = 1e-12  # [m] the equality constraints of the scene hold at the keyframe
_NORMAL_TOL = 1e-9  # MuJoCo's outward normal against graspjax's
_POINTS_TOL = 1e-12  # [m] the 3D plot's points against the kinematics
_DRIFT_WRIST_M = 2e-4  # [m] the simulated scene holds still: wrist position drift in 0.4 s
_DRIFT_WRIST_RAD = 5e-3  # [rad] ... wrist rotation drift
_DRIFT_FINGERS_RAD = 0.03  # [rad] ... fingers (the servos sag a little under gravity)
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"

tips_fn = jax.jit(graspjax.fingertip_positions)
frames_fn = jax.jit(graspjax.model.kinematics.link_frames)


def _objects():
    return {
        "cylinder": graspjax.cylinder(0.02, 0.15, position=(0.05, -0.01, 0.17), orientation=(0.4, -0.3, 1.1)),
        "sphere": graspjax.sphere(0.03, position=(0.04, 0.0, 0.16)),
        "box": graspjax.box((0.02, 0.03, 0.05), position=(0.05, 0.01, 0.15), orientation=(-0.2, 0.5, 0.3)),
        "ellipsoid": graspjax.ellipsoid((0.02, 0.045, 0.03), position=(0.05, 0.0, 0.16), orientation=(0.7, 0.1, -0.4)),
    }


OBJECTS = _objects()


def _site_tips(model, data, hand):
    return np.stack([data.site(f"{f}_tip").xpos for f in hand.finger_names])


def _no_temporaries(directory: pathlib.Path, expected: set[str]):
    assert {p.name for p in directory.iterdir()} == expected


# --- the MJCF grasp scene ---------------------------------------------------------------------


@pytest.mark.parametrize("kind", sorted(OBJECTS))
def test_scene_opens_in_the_grasp_posture(hand, rng, kind):
    obj = OBJECTS[kind]
    q, wrist = random_postures(hand, rng, 6)
    q_init, wrist_init = random_postures(hand, rng, 6)
    for k in range(3):
        tips = np.asarray(tips_fn(hand, q[k], wrist[k]))
        xml = graspjax.verify.mjcf.scene_mjcf(hand, obj, q[k], wrist[k], q_initial=q_init[k], wrist_initial=wrist_init[k], contacts=tips)
        model = mujoco.MjModel.from_xml_string(xml)
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)  # at qpos0: what the viewer shows on load
        qpos = mjcf.qpos_from_q(model, hand, q[k], wrist[k])
        np.testing.assert_allclose(data.qpos, qpos, rtol=0, atol=_TOL_SAME)  # qpos0 holds the true joint values
        np.testing.assert_allclose(_site_tips(model, data, hand), tips, rtol=0, atol=_TOLERANCE)
        T = np.asarray(frames_fn(hand, q[k], wrist[k]))
        for i, f in enumerate(hand.finger_names):
            for j, link in enumerate(mjcf.LINK_BODIES):
                body = data.body(f"{f}_{link}")
                np.testing.assert_allclose(body.xpos, T[i, 1 + j, :3, 3], rtol=0, atol=_TOLERANCE)
                np.testing.assert_allclose(body.xmat.reshape(3, 3), T[i, 1 + j, :3, :3], rtol=0, atol=_TOLERANCE)
        # coupling (q3 = q2) and the wrist weld are satisfied at qpos0
        assert data.ne == 5 + 6 and np.abs(data.efc_pos[: data.ne]).max() < _CONSTRAINT_TOL
        # keyframe "grasp" is the same posture, with the servo targets at q
        mujoco.mj_resetDataKeyframe(model, data, model.key("grasp").id)
        mujoco.mj_forward(model, data)
        np.testing.assert_allclose(data.qpos, qpos, rtol=0, atol=_TOL_SAME)
        np.testing.assert_allclose(data.ctrl, q[k], rtol=0, atol=_TOL_SAME)
        np.testing.assert_allclose(_site_tips(model, data, hand), tips, rtol=0, atol=_TOLERANCE)
        # keyframe "initial": another qpos, so this checks that joints apply qpos - qpos0
        mujoco.mj_resetDataKeyframe(model, data, model.key("initial").id)
        mujoco.mj_forward(model, data)
        np.testing.assert_allclose(data.qpos, mjcf.qpos_from_q(model, hand, q_init[k], wrist_init[k]), rtol=0, atol=_TOL_SAME)
        np.testing.assert_allclose(_site_tips(model, data, hand), tips_fn(hand, q_init[k], wrist_init[k]),
                                   rtol=0, atol=_TOLERANCE)
        # the contact markers are visual only
        for i, f in enumerate(hand.finger_names):
            g = model.geom(f"{f}_contact")
            assert g.contype[0] == 0 and g.conaffinity[0] == 0
            np.testing.assert_allclose(data.geom(f"{f}_contact").xpos, tips[i], rtol=0, atol=_TOL_SAME)


def _exterior_points(obj, rng, n=24):
    """Points outside obj (object frame) whose closest surface point is on a smooth patch."""
    if isinstance(obj, graspjax.Cylinder):
        r, h = float(obj.radius), float(obj.height)
        phi = rng.uniform(-np.pi, np.pi, n)
        lateral = np.stack([(r + 0.01) * np.cos(phi), rng.uniform(-0.4, 0.4, n) * h, -(r + 0.01) * np.sin(phi)], -1)
        rho, psi = rng.uniform(0, 0.8 * r, n), rng.uniform(-np.pi, np.pi, n)
        caps = np.stack([rho * np.cos(psi), np.sign(rng.uniform(-1, 1, n)) * (h / 2 + 0.01), rho * np.sin(psi)], -1)
        return np.concatenate([lateral, caps])
    if isinstance(obj, graspjax.Box):
        a = np.asarray(obj.half_extents)
        P = rng.uniform(-0.8, 0.8, (n, 3)) * a
        axis = rng.integers(0, 3, n)
        P[np.arange(n), axis] = np.sign(rng.uniform(-1, 1, n)) * (a[axis] + 0.01)
        return P
    u = rng.normal(size=(n, 3))
    return 0.08 * u / np.linalg.norm(u, axis=1, keepdims=True)


@pytest.mark.parametrize("kind", sorted(OBJECTS))
def test_scene_object_is_the_graspjax_object(hand, rng, kind):
    obj = OBJECTS[kind]
    q, wrist = random_postures(hand, rng, 1)
    model = mujoco.MjModel.from_xml_string(graspjax.verify.mjcf.scene_mjcf(hand, obj, q[0], wrist[0]))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    g = model.geom("object")
    assert g.type[0] == getattr(mujoco.mjtGeom, f"mjGEOM_{kind.upper()}")
    if kind == "cylinder":  # MuJoCo: (radius, half-height)
        expected_size = [float(obj.radius), float(obj.height) / 2, 0.0]
    elif kind == "sphere":
        expected_size = [float(obj.radius), 0.0, 0.0]
    else:  # half extents, semi-axes
        expected_size = np.asarray(obj.half_extents if kind == "box" else obj.semi_axes)
    np.testing.assert_allclose(g.size, expected_size, rtol=0, atol=_TOL_SAME)
    np.testing.assert_allclose(data.geom("object").xpos, obj.position, rtol=0, atol=_TOL_SAME)
    assert model.body("object").jntnum[0] == 0  # static
    # graspjax surface points lie on the MuJoCo geom: a ray from delta outside along the inward
    # direction hits the geom after exactly delta (MuJoCo's own ray-primitive intersection)
    p_world_out = np.asarray(obj.position) + _exterior_points(obj, rng) @ np.asarray(obj.rotation).T
    p_world_surface = np.asarray(graspjax.model.surfaces.closest_surface_point(obj, p_world_out))
    xpos, xmat = data.geom("object").xpos.copy(), data.geom("object").xmat.copy()
    delta = 2e-3
    for p_out, p_surf in zip(p_world_out, p_world_surface):
        n_out = (p_out - p_surf) / np.linalg.norm(p_out - p_surf)
        start = p_surf + delta * n_out
        n_mujoco = np.zeros(3)
        dist = mujoco.mju_rayGeom(xpos, xmat, g.size, start, -n_out, g.type[0], n_mujoco)
        assert dist == pytest.approx(delta, abs=_TOLERANCE)
        np.testing.assert_allclose(n_mujoco, n_out, atol=_NORMAL_TOL)  # same outward normal there


def test_scene_options_and_errors(hand, rng, tmp_path):
    obj = OBJECTS["cylinder"]
    q, wrist = random_postures(hand, rng, 1)
    model = mujoco.MjModel.from_xml_string(graspjax.verify.mjcf.scene_mjcf(hand, obj, q[0], wrist[0], name="best"))
    assert model.nkey == 1 and model.key("grasp").id == 0
    with pytest.raises(KeyError):
        model.geom("thumb_contact")
    assert model.nu == hand.n_q and model.nq == 6 + 4 * hand.n_fingers
    # a number of contacts other than one per finger: contact_k
    m3 = mujoco.MjModel.from_xml_string(graspjax.verify.mjcf.scene_mjcf(hand, obj, q[0], wrist[0], contacts=np.zeros((3, 3))))
    assert m3.geom("contact_2").id >= 0
    with pytest.raises(ValueError, match="q_initial, wrist_initial"):
        graspjax.verify.mjcf.scene_mjcf(hand, obj, q[0], wrist[0], q_initial=q[0])
    with pytest.raises(ValueError, match="q:"):
        graspjax.verify.mjcf.scene_mjcf(hand, obj, q[0][:-1], wrist[0])
    with pytest.raises(ValueError, match="wrist:"):
        graspjax.verify.mjcf.scene_mjcf(hand, obj, q[0], np.full(6, np.nan))
    with pytest.raises(ValueError, match="contacts:"):
        graspjax.verify.mjcf.scene_mjcf(hand, obj, q[0], wrist[0], contacts=np.zeros((5, 2)))
    with pytest.raises(TypeError, match="obj:"):
        graspjax.verify.mjcf.scene_mjcf(hand, "cylinder", q[0], wrist[0])
    # the file round trip, with a fingertip-sphere hand
    h = graspjax.dlr_hit2(fingertip_radius=0.01)
    path = graspjax.write_scene_mjcf(tmp_path / "best.xml", h, obj, q[0], wrist[0])
    m = mujoco.MjModel.from_xml_path(str(path))
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(d.geom("index_tip").xpos, tips_fn(h, q[0], wrist[0])[1], rtol=0, atol=_TOLERANCE)
    _no_temporaries(tmp_path, {"best.xml"})


def test_scene_holds_still_when_simulated(hand):
    """From keyframe "grasp" the weld holds the wrist and the servos the fingers (an open,
    collision-free hand; the object out of reach)."""
    obj = graspjax.sphere(0.02, position=(0.5, 0.5, 0.5))
    q = np.asarray(hand.q_min) + 0.1
    wrist = np.array([0.01, -0.02, 0.03, 0.3, -0.2, 0.5])
    model = mujoco.MjModel.from_xml_string(graspjax.verify.mjcf.scene_mjcf(hand, obj, q, wrist))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("grasp").id)
    mujoco.mj_forward(model, data)
    assert data.ncon == 0
    mujoco.mj_step(model, data, nstep=200)  # 0.4 s under gravity
    drift = np.abs(data.qpos - model.qpos0)
    assert drift[:3].max() < _DRIFT_WRIST_M
    assert drift[3:6].max() < _DRIFT_WRIST_RAD
    assert drift[6:].max() < _DRIFT_FINGERS_RAD


# --- atomic writers ---------------------------------------------------------------------------


def _umask_mode():
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


class _Result(NamedTuple):
    F: float
    status: int


def test_write_json_atomic_converts_and_leaves_nothing_behind(tmp_path):
    path = tmp_path / "summary.json"
    obj = {
        "F": np.float32(1.5),
        "n": np.int64(3),
        "ok": np.bool_(True),
        "q": np.array([0.1, np.nan, np.inf]),
        "tips": jax.numpy.ones((2, 3)),
        "nested": [(-np.inf, 2.0), {"path": pathlib.Path("a/b.png")}],
        "result": _Result(F=float("nan"), status=np.int32(1)),
        7: "int key",
    }
    assert files.write_json_atomic(path, obj) == path
    loaded = json.loads(path.read_text())  # strict JSON: no NaN/Infinity tokens
    assert loaded == {
        "F": 1.5, "n": 3, "ok": True, "q": [0.1, None, None], "tips": [[1.0] * 3] * 2,
        "nested": [[None, 2.0], {"path": "a/b.png"}], "result": {"F": None, "status": 1}, "7": "int key",
    }
    assert "NaN" not in path.read_text() and "Infinity" not in path.read_text()
    assert stat.S_IMODE(path.stat().st_mode) == _umask_mode()
    _no_temporaries(tmp_path, {"summary.json"})


def test_failed_writes_keep_the_previous_file(tmp_path, monkeypatch):
    path = tmp_path / "summary.json"
    files.write_json_atomic(path, {"F": 1.0})
    before = path.read_bytes()
    with pytest.raises(TypeError, match=r"obj\['runs'\]\[1\]"):  # names where the bad value sits
        files.write_json_atomic(path, {"runs": [1.0, object()]})
    with pytest.raises(TypeError, match="complex"):
        files.write_json_atomic(path, {"z": np.array([1j])})
    assert path.read_bytes() == before
    _no_temporaries(tmp_path, {"summary.json"})

    # a writer that fails half-way through its output
    npz = tmp_path / "runs.npz"
    files.savez_atomic(npz, q=np.zeros(3))
    npz_before = npz.read_bytes()

    def half_then_fail(f, arrays):
        f.write(b"PK\x03\x04 partial")
        raise OSError("disk full")

    monkeypatch.setattr(files, "_write_npz", half_then_fail)
    with pytest.raises(OSError, match="disk full"):
        files.savez_atomic(npz, q=np.ones(3))
    monkeypatch.undo()
    assert npz.read_bytes() == npz_before
    np.testing.assert_array_equal(np.load(npz)["q"], np.zeros(3))

    from matplotlib.figure import Figure

    png = tmp_path / "plot.png"
    png.write_bytes(b"old")
    fig = Figure()
    monkeypatch.setattr(fig, "savefig", lambda f, **kw: (f.write(b"\x89PNG half"), 1 / 0))
    with pytest.raises(ZeroDivisionError):
        files.savefig_atomic(fig, png)
    assert png.read_bytes() == b"old"
    _no_temporaries(tmp_path, {"summary.json", "runs.npz", "plot.png"})


def test_savez_and_text_writers(tmp_path):
    path = tmp_path / "runs"  # written exactly there: no ".npz" appended
    files.savez_atomic(path, q=jax.numpy.arange(4.0), F=np.array([1.0, np.nan]))
    with np.load(path) as z:
        np.testing.assert_array_equal(z["q"], np.arange(4.0))
        assert np.isnan(z["F"][1])
    with pytest.raises(ValueError, match="bad"):
        files.savez_atomic(tmp_path / "x.npz", bad=np.array([{}, 1], dtype=object))
    text = tmp_path / "best.xml"
    text.write_text("old")
    text.chmod(0o640)
    files.write_text_atomic(text, "<mujoco/>\n")
    assert text.read_text() == "<mujoco/>\n"
    assert stat.S_IMODE(text.stat().st_mode) == 0o640  # an existing file keeps its permissions
    _no_temporaries(tmp_path, {"runs", "best.xml"})


# --- plots ------------------------------------------------------------------------------------


def _check_png(path: pathlib.Path):
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE and len(data) > 1000
    image = matplotlib.image.imread(path)
    assert image.ndim == 3 and image.shape[0] > 100 and image.shape[1] > 100
    assert image[..., :3].std() > 0.01  # not a blank canvas


def _history(rng, shape):
    it = np.arange(shape[-1])
    F = 1.6 + 2.0 * np.exp(-it / 15.0) + 0.01 * rng.standard_normal(shape)
    inv_M = 0.5 + 0.5 * np.exp(-it / 25.0) + np.zeros(shape)
    violation = 10.0 ** (-1 - it / 8.0) + np.zeros(shape)
    violation[..., 40:] = 0.0
    return {"objective": F + inv_M, "F": F, "inv_M": inv_M, "C": np.zeros(shape), "violation": violation}


def test_plot_convergence_one_run_and_restarts(tmp_path, rng):
    one = plots.plot_convergence(tmp_path / "one.png", _history(rng, (60,)), title="one run")
    _check_png(one)
    many = _history(rng, (8, 60))
    many["F"][2, 45:] = np.nan  # a restart that stopped early, NaN-padded
    many["objective"][2, 45:] = np.nan
    _check_png(plots.plot_convergence(tmp_path / "many.png", many, title="8 restarts"))
    _check_png(plots.plot_convergence(tmp_path / "v.png", {"violation": many["violation"], "F": None}))
    _no_temporaries(tmp_path, {"one.png", "many.png", "v.png"})
    with pytest.raises(ValueError, match="nothing to draw"):
        plots.plot_convergence(tmp_path / "x.png", {"C": np.zeros(5)})
    with pytest.raises(ValueError, match="restarts"):
        plots.plot_convergence(tmp_path / "x.png", {"F": np.ones((3, 5)), "violation": np.ones((4, 5))})
    with pytest.raises(ValueError, match=r"history\['F'\]"):
        plots.plot_convergence(tmp_path / "x.png", {"F": np.ones((2, 3, 4))})


def test_best_restart_prefers_feasible_runs():
    z = np.array([[3.0, 1.0], [3.0, 0.5], [3.0, 2.0]])
    v = np.array([[1.0, 0.0], [1.0, 1e-2], [1.0, np.nan]])  # #1 is lowest but infeasible
    assert plots._best_restart(z, v, 1e-6) == 0
    assert plots._best_restart(z, np.ones_like(v) * [[1], [0.1], [1]], 1e-6) == 1  # none feasible: least violated
    assert plots._best_restart(z, None, 1e-6) == 1


def test_hand_points_follow_the_kinematics(hand, rng):
    q, wrist = random_postures(hand, rng, 1)
    pts = plots._hand_points(hand, q[0], wrist[0])
    T = np.asarray(frames_fn(hand, q[0], wrist[0]))
    assert pts["chain"].shape == (hand.n_fingers, 4, 3)
    np.testing.assert_allclose(pts["chain"][:, 0], T[:, 0, :3, 3], atol=_POINTS_TOL)  # base
    np.testing.assert_allclose(pts["chain"][:, 1], T[:, 3, :3, 3], atol=_POINTS_TOL)  # joint 2
    np.testing.assert_allclose(pts["chain"][:, 3], tips_fn(hand, q[0], wrist[0]), atol=_POINTS_TOL)
    np.testing.assert_allclose(pts["mounts"][:, 1], T[:, 0, :3, 3], atol=_POINTS_TOL)


@pytest.mark.parametrize("kind", ["cylinder", "sphere"])
def test_plot_grasp_3d(tmp_path, hand, rng, kind):
    obj = OBJECTS[kind]
    q, wrist = random_postures(hand, rng, 2)
    tips = np.asarray(tips_fn(hand, q[0], wrist[0]))
    forces = np.asarray(graspjax.model.surfaces.surface_normal(obj, tips)) * rng.uniform(0.5, 2.0, (5, 1))
    path = plots.plot_grasp_3d(tmp_path / f"{kind}.png", hand, obj, q[0], wrist[0], q_initial=q[1], wrist_initial=wrist[1],
                                 contacts=tips, forces=forces, title=kind)
    _check_png(path)
    _no_temporaries(tmp_path, {f"{kind}.png"})
    with pytest.raises(ValueError, match="forces"):
        plots.plot_grasp_3d(tmp_path / "x.png", hand, obj, q[0], wrist[0], forces=forces)


def test_plot_grasp_3d_box_and_ellipsoid_single_view(tmp_path, hand, rng):
    q, wrist = random_postures(hand, rng, 1)
    for kind in ("box", "ellipsoid"):
        _check_png(plots.plot_grasp_3d(tmp_path / f"{kind}.png", hand, OBJECTS[kind], q[0], wrist[0], views=((30.0, -60.0),)))
