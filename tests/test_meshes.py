"""Triangle-mesh objects (graspjax.model.meshes, docs/meshes.md): loading and validation, the
sampled signed distance against trimesh's exact queries and SciPy's B-spline, derivatives
against central differences, jit == vmap == loop, the segment search against brute force,
clearances against the analytic twin, the MJCF scene, configuration errors and the CLI's exit 2."""

from __future__ import annotations

import pathlib
import shutil
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

trimesh = pytest.importorskip("trimesh")

from graspjax.model import mesh_grid, meshes
from graspjax.model.objects import sphere
from graspjax.model.surfaces import signed_distance, surface_normal

DATA = pathlib.Path(__file__).parent / "data" / "meshes"
RESOLUTION = 48  # small grids keep the module fast (the default is 128: docs/meshes.md)
SDF_TOL = 1e-4  # [m] the goal of issue 37 within 5 mm of the surface
_FAR_NODE_TOL = 2e-5  # [m] node distances 8-20 mm out (5.7 um measured on the cylinder's long triangles)


@pytest.fixture(scope="module")
def sphere_mesh(cache):
    return meshes.mesh(DATA / "sphere_4cm.ply", resolution=RESOLUTION, mass=0.2)


@pytest.fixture(scope="module")
def l_mesh(cache):
    return meshes.mesh(DATA / "l_block.stl", resolution=RESOLUTION, mass=0.2)


def _near_surface_points(tm, n, seed, band=5e-3):
    pts, face = trimesh.sample.sample_surface(tm, n, seed=seed)
    off = np.random.default_rng(seed).uniform(-band, band, n)
    return pts + off[:, None] * tm.face_normals[face]


@pytest.mark.parametrize("name", ["sphere_4cm.ply", "l_block.stl"])
def test_sdf_matches_trimesh_exact(name, sphere_mesh, l_mesh):
    obj = sphere_mesh if name.startswith("sphere") else l_mesh
    tm = meshes.load_mesh(DATA / name)
    q = _near_surface_points(tm, 400, seed=3)
    ref = -trimesh.proximity.signed_distance(tm, q)  # trimesh: positive inside
    sd = np.asarray(signed_distance(obj, q - tm.center_mass))
    assert np.all(np.sign(sd[np.abs(ref) > 2e-4]) == np.sign(ref[np.abs(ref) > 2e-4]))
    if name.startswith("sphere"):  # smooth: the goal holds everywhere in the band
        assert np.max(np.abs(sd - ref)) <= SDF_TOL
    else:  # polyhedral: the B-spline rounds the distance's kinks at edges; on this 48-node grid
        # (h = 2.7 mm) measured max 0.40 mm, p90 0.13 mm (at the default 128: 0.12 mm, 0.02 mm)
        assert np.quantile(np.abs(sd - ref), 0.9) <= 2 * SDF_TOL
        assert np.max(np.abs(sd - ref)) <= 5 * SDF_TOL


def test_grid_nodes_exact_and_signed(cache):
    tm = meshes.load_mesh(DATA / "l_block.stl")
    values, origin, spacing = mesh_grid.sdf_grid(tm, 20, 0.01)
    rng = np.random.default_rng(0)
    idx = rng.integers(0, 20, size=(200, 3))
    p = origin + idx * spacing
    ref = -trimesh.proximity.signed_distance(tm, p)
    np.testing.assert_allclose(values[tuple(idx.T)], ref, atol=1e-12)
    np.testing.assert_array_equal(mesh_grid._inside(tm, p), tm.contains(p))


@pytest.mark.parametrize("name", ["cylinder_4cm.obj", "mug.obj"])
def test_node_distances_far_from_the_surface_match_trimesh(name):
    """8-20 mm outside the surface, where the centres of 10 mm fingertip spheres lie, beyond the
    6 h band of the dense samples at h = 1.5 mm (the default grid of these meshes): the
    construction's distance against trimesh's exact closest point. Until 2026-12-25 it was up to
    16 mm too large there on the cylinder's long side triangles (8 mm on the mug)."""
    tm = meshes.load_mesh(DATA / name)
    pts, face = trimesh.sample.sample_surface(tm, 300, seed=1)
    q = pts + np.random.default_rng(0).uniform(0.008, 0.02, 300)[:, None] * tm.face_normals[face]
    ref = trimesh.proximity.closest_point(tm, q)[1]
    d = mesh_grid._unsigned_distance(tm, q, 0.0015)
    assert np.max(np.abs(d - ref)) <= _FAR_NODE_TOL


def test_bspline_matches_scipy(sphere_mesh):
    from scipy import ndimage

    obj = sphere_mesh
    n = obj.coefficients.shape[0]
    u = np.random.default_rng(1).uniform(1.0, n - 2.0, size=(300, 3))
    p = np.asarray(obj.origin) + u * float(obj.spacing)
    ref = ndimage.map_coordinates(
        np.asarray(obj.coefficients), u.T, order=3, mode="mirror", prefilter=False
    )
    got = jax.vmap(lambda x: meshes.mesh_distance_and_gradient(obj, x)[0])(
        jnp.asarray(p)
    )
    np.testing.assert_allclose(np.asarray(got), ref, atol=1e-13)


def test_gradient_matches_central_differences(sphere_mesh):
    obj = sphere_mesh
    tm = meshes.load_mesh(DATA / "sphere_4cm.ply")
    pts = _near_surface_points(tm, 20, seed=5, band=8e-3) - tm.center_mass
    pts = np.concatenate(
        [pts, [[0.09, 0.0, 0.0], [0.0, -0.2, 0.05]]]
    )  # two outside the grid
    grad = np.asarray(
        jax.vmap(jax.grad(lambda p: signed_distance(obj, p)))(jnp.asarray(pts))
    )
    eps = 1e-6
    fd = np.stack(
        [
            (
                np.asarray(signed_distance(obj, pts + eps * e))
                - np.asarray(signed_distance(obj, pts - eps * e))
            )
            / (2 * eps)
            for e in np.eye(3)
        ],
        axis=-1,
    )
    np.testing.assert_allclose(grad, fd, atol=1e-7)
    # the normal is the unit -gradient; near the surface |∇sd| = 1 to the interpolation error
    n = np.asarray(surface_normal(obj, pts[:20]))
    np.testing.assert_allclose(np.linalg.norm(n, axis=-1), 1.0, atol=1e-12)
    np.testing.assert_allclose(
        n, -grad[:20] / np.linalg.norm(grad[:20], axis=-1, keepdims=True), atol=1e-12
    )
    assert np.max(np.abs(np.linalg.norm(grad[:20], axis=-1) - 1.0)) < 1e-2
    # the normal's derivative (the Hessian) too: one direction, central differences
    jac = np.asarray(jax.jacfwd(lambda p: surface_normal(obj, p))(jnp.asarray(pts[0])))
    fd_n = np.stack(
        [
            (
                np.asarray(surface_normal(obj, pts[0] + eps * e))
                - np.asarray(surface_normal(obj, pts[0] - eps * e))
            )
            / (2 * eps)
            for e in np.eye(3)
        ],
        axis=-1,
    )
    np.testing.assert_allclose(jac, fd_n, atol=1e-4 * max(1.0, np.abs(fd_n).max()))


def test_pose_and_outside_grid(sphere_mesh):
    import dataclasses

    from graspjax.model.kinematics import rotation_xyz_fixed

    R = np.asarray(rotation_xyz_fixed(jnp.asarray([0.3, -0.2, 0.5])))
    moved = dataclasses.replace(
        sphere_mesh, position=jnp.asarray([0.1, 0.0, -0.05]), rotation=jnp.asarray(R)
    )
    p_object = np.asarray([[0.021, 0.003, -0.001], [0.0, 0.0, 0.3]])
    p_world = np.asarray([0.1, 0.0, -0.05]) + p_object @ R.T
    np.testing.assert_allclose(
        np.asarray(signed_distance(moved, p_world)),
        np.asarray(signed_distance(sphere_mesh, p_object)),
        atol=1e-14,
    )
    # far outside the grid: finite, within the grid's error of the true distance (0.3 - r)
    far = float(signed_distance(sphere_mesh, jnp.asarray([0.0, 0.0, 0.3])))
    assert abs(far - (0.3 - 0.02)) < 1e-3


def test_jit_vmap_loop_agree(sphere_mesh):
    obj = sphere_mesh
    pts = np.random.default_rng(2).uniform(-0.03, 0.03, (6, 3))
    loop = np.array([float(signed_distance(obj, p)) for p in pts])
    vm = np.asarray(jax.vmap(lambda p: signed_distance(obj, p))(jnp.asarray(pts)))
    jt = np.asarray(jax.jit(signed_distance)(obj, jnp.asarray(pts)))
    np.testing.assert_allclose(vm, loop, atol=1e-15)
    np.testing.assert_allclose(jt, loop, atol=1e-15)


def test_segment_search_matches_brute_force(l_mesh):
    from graspjax.grasp.distances import segment_object_distance

    rng = np.random.default_rng(4)
    a = rng.uniform(-0.05, 0.05, (40, 3))
    b = a + rng.normal(size=(40, 3)) * 0.03
    got = np.asarray(segment_object_distance(l_mesh, a, b))
    t = np.linspace(0.0, 1.0, 2001)
    dense = np.asarray(
        signed_distance(l_mesh, a[:, None, :] + t[None, :, None] * (b - a)[:, None, :])
    )
    brute = dense.min(axis=1)
    # the dense samples overestimate the true minimum by up to |b - a| / 4000 (slope <= ~1)
    assert np.all(got >= brute - 2e-5)
    assert np.quantile(got - brute, 0.95) < 1e-6
    assert (
        np.max(got - brute) < 1e-3
    )  # a narrower local minimum next to a lower sample can be missed


@pytest.mark.slow
def test_clearances_match_the_analytic_sphere(sphere_mesh):
    """The link, mount and palm clearances of the mesh sphere agree with the exact sphere's to
    the faceting (16 µm) plus the grid's error, at random postures around it."""
    import graspjax as gj
    from graspjax.grasp.clearance import clearance_vector, clearances

    hand = gj.dlr_hit2(0.01)
    exact = sphere(0.02, mass=0.2)
    rng = np.random.default_rng(0)
    q = rng.uniform(np.asarray(hand.q_min), np.asarray(hand.q_max), (4, hand.n_q))
    wrist = np.concatenate(
        [
            rng.uniform(-0.12, -0.06, (4, 1)),
            rng.uniform(-0.02, 0.02, (4, 1)),
            rng.uniform(-0.12, -0.06, (4, 1)),
            np.zeros((4, 3)),
        ],
        axis=1,
    )
    fn = jax.jit(lambda o, q, w: clearance_vector(clearances(hand, o, q, w)))
    a = np.asarray(fn(exact, q, wrist))
    m = np.asarray(fn(sphere_mesh, q, wrist))
    near = np.abs(a) < 0.02
    assert near.sum() > 5
    np.testing.assert_allclose(m[near], a[near], atol=2e-4)
    g = jax.grad(
        lambda w: jnp.sum(
            clearances(hand, sphere_mesh, jnp.asarray(q[0]), w).link_object
        )
    )(jnp.asarray(wrist[0]))
    assert np.all(np.isfinite(np.asarray(g)))


@pytest.mark.slow
def test_mass_properties_and_scene(sphere_mesh, tmp_path):
    import mujoco

    import graspjax as gj
    from graspjax.verify.mjcf import scene_mjcf

    obj = sphere_mesh
    tm = meshes.load_mesh(DATA / "sphere_4cm.ply")
    np.testing.assert_allclose(float(obj.volume), tm.volume, rtol=1e-12)
    I_ref = 0.4 * 0.2 * 0.02**2  # solid sphere 2/5 m r², faceting 0.2 % low
    np.testing.assert_allclose(np.diag(np.asarray(obj.inertia)), I_ref, rtol=1e-2)
    hand = gj.dlr_hit2(0.01)
    model = mujoco.MjModel.from_xml_string(
        scene_mjcf(hand, obj, np.asarray(hand.q_mid), np.zeros(6))
    )
    assert model.nmesh == 1 and model.mesh_vertnum[0] == len(tm.vertices)
    dens = meshes.mesh(DATA / "sphere_4cm.ply", resolution=RESOLUTION, density=1000.0)
    np.testing.assert_allclose(float(dens.mass), 1000.0 * tm.volume, rtol=1e-12)


def _bad_meshes(tmp_path):
    box = trimesh.creation.box(extents=[0.04, 0.06, 0.08])
    open_box = trimesh.Trimesh(box.vertices, box.faces[:-1], process=False)
    inverted = trimesh.Trimesh(box.vertices, box.faces[:, ::-1], process=False)
    files = {
        "open.stl": open_box,
        "inverted.stl": inverted,
        "huge.stl": trimesh.creation.box(extents=[40, 60, 80]),
    }
    for name, m in files.items():
        m.export(tmp_path / name)
    (tmp_path / "empty.obj").write_text("# nothing\n")
    return {
        "open.stl": "not watertight",
        "inverted.stl": "inverted normals",
        "huge.stl": "far outside the hand's reach",
        "empty.obj": "empty mesh",
        "missing.obj": "no such mesh file",
    }


def test_bad_files_raise_naming_file_and_problem(tmp_path):
    for name, problem in _bad_meshes(tmp_path).items():
        with pytest.raises(ValueError, match=problem) as info:
            meshes.load_mesh(tmp_path / name)
        assert name in str(info.value) and "\n" not in str(info.value)


def test_config_errors(tmp_path):
    from graspjax.io.config import ConfigError, load_config

    _bad_meshes(tmp_path)
    cfg_path = tmp_path / "bad.toml"
    cfg_path.write_text('[object]\ntype = "mesh"\nfile = "open.stl"\n')
    with pytest.raises(
        ConfigError, match="object.file: .*open.stl: mesh is not watertight"
    ):
        load_config(cfg_path)
    cfg_path.write_text(
        f'[problem]\nformulation = "surface"\n[object]\ntype = "mesh"\nfile = "{DATA / "l_block.stl"}"\n'
    )
    with pytest.raises(
        ConfigError, match="problem.formulation: 'surface' needs surface coordinates"
    ):
        load_config(cfg_path)
    cfg_path.write_text('[object]\ntype = "mesh"\n')
    with pytest.raises(ConfigError, match="object.file"):
        load_config(cfg_path)
    cfg = load_config(pathlib.Path(__file__).parents[1] / "configs" / "mesh_mug.toml")
    assert pathlib.Path(
        cfg.object.file
    ).is_file()  # resolved relative to the configuration file


@pytest.mark.slow
def test_cli_exit_2_one_line(tmp_path):
    _bad_meshes(tmp_path)
    cfg_path = tmp_path / "bad.toml"
    cfg_path.write_text('[object]\ntype = "mesh"\nfile = "inverted.stl"\n')
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "graspjax",
            "sweep",
            str(cfg_path),
            "--out",
            str(tmp_path / "o"),
        ],
        check=False,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 2, run.stderr
    lines = run.stderr.strip().splitlines()
    assert (
        len(lines) == 1
        and "inverted.stl" in lines[0]
        and "inverted normals" in lines[0]
    )


def test_grasp_picture_draws_the_mesh(sphere_mesh, tmp_path, monkeypatch):
    """plot_grasp_3d (the sweep's grasp_3d.png) takes a mesh object: it draws all of the file's
    triangles, in the object's pose, in every view (matplotlib's plot_trisurf, spied on, not replaced)."""
    import matplotlib.image
    from mpl_toolkits.mplot3d import Axes3D

    import graspjax as gj
    from graspjax.io import plots

    hand = gj.dlr_hit2(0.01)
    offset = np.asarray([0.01, 0.0, -0.02])
    obj = meshes.mesh(DATA / "sphere_4cm.ply", resolution=RESOLUTION, mass=0.2, position=tuple(offset))
    v_object, faces_ref = meshes.mesh_geometry(obj.source)
    drawn = []
    original = Axes3D.plot_trisurf

    def spy(self, *args, **kw):
        drawn.append((np.stack(args[:3], axis=-1), np.asarray(kw["triangles"])))
        return original(self, *args, **kw)

    monkeypatch.setattr(Axes3D, "plot_trisurf", spy)
    q, wrist = np.asarray(hand.q_mid), np.asarray([0.0, 0.0, -0.12, 0.0, 0.0, 0.0])
    path = plots.plot_grasp_3d(tmp_path / "mesh.png", hand, obj, q, wrist, views=((18.0, -50.0), (18.0, 40.0)))
    assert len(drawn) == 2  # one per view
    for v_world, faces in drawn:
        np.testing.assert_allclose(v_world, v_object + offset, atol=1e-15)
        np.testing.assert_array_equal(faces, faces_ref)
    assert matplotlib.image.imread(path).shape[:2] == (672, 1344)


def test_exact_contact_check_rejects_contacts_off_the_mesh(l_mesh):
    """graspjax.optimize.sweep.exact_mesh_contacts: a grasp whose contact lies farther than
    MESH_CONTACT_TOL from the triangles is not feasible, its surface check grows by the distance
    (reference: the L-block's face plane y = -0.01 m of make_meshes.py, closed form); contacts on the
    face, or within the tolerance of it, pass unchanged."""
    from graspjax.optimize.checks import GraspChecks
    from graspjax.optimize.problem import MESH_CONTACT_TOL
    from graspjax.optimize.sweep import exact_mesh_contacts

    tm = meshes.load_mesh(DATA / "l_block.stl")
    com = np.asarray(tm.center_mass)
    # five contacts on the top face of the long arm (file frame), far from its edges
    on_face = np.stack([np.linspace(0.004, 0.026, 5), np.full(5, -0.01), np.linspace(-0.015, 0.015, 5)], axis=-1)
    lifts = (0.0, 0.5 * MESH_CONTACT_TOL, 0.002)  # the third contact of each grasp above the face by this
    p_file = np.stack([on_face + np.outer(np.arange(5) == 2, [0.0, lift, 0.0]) for lift in lifts])
    p_world = p_file - com + np.asarray(l_mesh.position)
    B = len(lifts)
    zeros = np.zeros(B)
    checks = GraspChecks(zeros, np.full(B, 1e-9), zeros, zeros, zeros, zeros, np.full(B, -np.inf), np.ones(B, bool))
    out = exact_mesh_contacts(l_mesh, p_world, checks)
    np.testing.assert_array_equal(out.feasible, [True, True, False])
    np.testing.assert_allclose(out.surface[:2], 1e-9)  # unchanged
    np.testing.assert_allclose(out.surface[2], 0.002 - MESH_CONTACT_TOL, atol=1e-9)  # STL: float32 vertices
    # a grasp the other checks rejected is not measured (nor made feasible)
    out = exact_mesh_contacts(l_mesh, p_world, checks._replace(feasible=np.asarray([False, True, True])))
    np.testing.assert_array_equal(out.feasible, [False, True, False])


def test_grasp_command_evaluates_a_mesh_as_its_analytic_twin(cache, tmp_path, capsys):
    """``graspjax grasp FILE`` with ``[object] type = "mesh"`` (the file relative to the grasp file):
    the built-in collision-free grasp on the 256-sided ⌀4 cm cylinder mesh against the same grasp on
    the analytic cylinder: the fingertips' distances (the 256-gon lies 1.5 µm inside the circle at
    its vertices), the minimum-norm force and the Ferrari-Canny ε, and MuJoCo's link penetration on
    the mesh's collision model; a missing file and a scale on a primitive exit 2 with one line."""
    import json as json_

    from graspjax import cli
    from graspjax.cli.grasp import COLLISION_FREE_GRASP as C

    (tmp_path / "objects").mkdir()
    shutil.copy(DATA / "cylinder_4cm.obj", tmp_path / "objects" / "cyl.obj")
    grasp = (f"[hand]\nfingertip_radius = 0.01\n[grasp]\nq = {json_.dumps(C['grasp']['q'])}\n"
             f"wrist = {json_.dumps(C['grasp']['wrist'])}\n")
    mass = C["object"]["mass"]
    # 64 grid nodes (h = 3.1 mm): a quarter of the default 128's build time
    files = {"mesh": f"[object]\ntype = 'mesh'\nfile = 'objects/cyl.obj'\nresolution = 64\nmass = {mass}\n",
             "cylinder": f"[object]\ntype = 'cylinder'\nradius = 0.02\nheight = 0.15\nmass = {mass}\n"}
    reports = {}
    for name, obj in files.items():
        path = tmp_path / f"{name}.toml"
        path.write_text(grasp + obj)
        assert cli.main(["grasp", str(path), "--json"]) == 0
        reports[name] = json_.loads(capsys.readouterr().out)
    m, a = reports["mesh"], reports["cylinder"]
    for fm, fa in zip(m["fingers"], a["fingers"]):
        assert abs(fm["surface_distance_m"] - fa["surface_distance_m"]) <= 2e-5, (fm, fa)
    assert m["metrics"]["F_min_norm_force_N"] == pytest.approx(a["metrics"]["F_min_norm_force_N"], rel=1e-2)
    assert m["metrics"]["ferrari_canny_epsilon"] == pytest.approx(a["metrics"]["ferrari_canny_epsilon"], rel=1e-2)
    assert m["mujoco"]["deepest_link_object_penetration_m"] <= 5e-4
    assert m["object"]["file"].endswith("cyl.obj")
    for bad, needle in (("[object]\ntype = 'mesh'\nfile = 'nope.obj'\n", "object.file"),
                        ("[object]\nscale = 2.0\n", "object.scale")):
        path = tmp_path / "bad.toml"
        path.write_text(bad)
        assert cli.main(["grasp", str(path)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and needle in err[0], err
