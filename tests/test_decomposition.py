"""Convex decomposition of mesh objects (graspjax.model.decomposition, docs/meshes.md): CoACD's parts
keep the L-block's inner corner and the torus's hole open where the hull fills them (MuJoCo's own
distances), lie on the mesh and fill its volume, are cached on disk (CoACD is not run again), and
the MuJoCo models (scene, physics, MJX check) carry one collision geom per part and the visual mesh."""

from __future__ import annotations

import pathlib
import time

import numpy as np
import pytest

trimesh = pytest.importorskip("trimesh")
coacd = pytest.importorskip("coacd")
mujoco = pytest.importorskip("mujoco")

from graspjax.model import decomposition, meshes

DATA = pathlib.Path(__file__).parent / "data" / "meshes"
RESOLUTION = 32  # the SDF grid is not what these tests are about (test_meshes.py)


@pytest.fixture(scope="module")
def l_parts(cache):
    t = time.perf_counter()
    parts = decomposition.convex_parts(DATA / "l_block.stl")
    print(f"CoACD on the L-block: {time.perf_counter() - t:.2f} s, {len(parts)} parts")
    return parts


@pytest.fixture(scope="module")
def l_mesh(cache, l_parts):
    return meshes.mesh(DATA / "l_block.stl", resolution=RESOLUTION, mass=0.2)


def _sphere_against(parts, center, radius):
    """mj_geomDistance of a sphere geom (centre, radius in {B}) against every part, in one model."""
    assets = "".join(
        f'<mesh name="p{k}" vertex="{" ".join(map(repr, v.ravel().tolist()))}" face="{" ".join(map(str, f.ravel()))}"/>'
        for k, (v, f) in enumerate(parts))
    geoms = "".join(f'<geom name="p{k}" type="mesh" mesh="p{k}"/>' for k in range(len(parts)))
    xml = (f'<mujoco><asset>{assets}</asset><worldbody>{geoms}<body pos="{" ".join(map(repr, np.asarray(center, float).tolist()))}">'
           f'<freejoint/><geom name="s" type="sphere" size="{float(radius)!r}"/></body></worldbody></mujoco>')
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    s = model.geom("s").id
    return np.array([mujoco.mj_geomDistance(model, data, model.geom(f"p{k}").id, s, 0.1, None)
                     for k in range(len(parts))])


def test_l_block_corner_is_open(l_parts):
    """A 3 mm sphere in the L-block's inner corner, outside the mesh but inside its hull: apart from
    every CoACD part by MuJoCo's distance (7 mm: 10 mm from both inner faces), in the hull."""
    tm = meshes.load_mesh(DATA / "l_block.stl")
    com = np.asarray(tm.center_mass)
    corner = np.array([0.005, 0.0, 0.0])  # file frame: inner faces x = -0.005 and y = -0.01 (make_meshes.py)
    assert not tm.contains(corner[None])[0] and tm.convex_hull.contains(corner[None])[0]
    assert len(l_parts) >= 2 and not l_parts.convex and l_parts.method == "coacd"
    d = _sphere_against(l_parts, corner - com, 0.003)
    assert np.all(d > 0.0065), d
    hull = decomposition.convex_parts(DATA / "l_block.stl", collision="hull")
    assert len(hull) == 1 and hull.method == "hull"
    assert _sphere_against(hull, corner - com, 0.003)[0] < 0


def test_parts_lie_on_the_mesh_and_fill_it(l_parts, cache):
    """Every part's vertices lie on the mesh or inside it (within 0.1 mm: they are snapped to a 0.1 mm grid); the parts' total volume is
    within 5 % of the mesh's (measured: L-block +0.01 %, torus +3.5 %: the chords across the ring's inner side) -- the torus's hole stays open (a 10 mm sphere at its
    centre, 23 mm from the tube, is more than 10 mm from every part)."""
    for name, parts in (("l_block.stl", l_parts), ("torus.obj", None)):
        tm = meshes.load_mesh(DATA / name)
        if parts is None:
            t = time.perf_counter()
            parts = decomposition.convex_parts(DATA / name)
            print(f"CoACD on the torus: {time.perf_counter() - t:.2f} s, {len(parts)} parts")
        assert 1 <= len(parts) <= decomposition.MAX_CONVEX_HULLS
        com = np.asarray(tm.center_mass)
        v = np.concatenate([p[0] for p in parts]) + com
        _, dist, _ = trimesh.proximity.closest_point(tm, v)
        inside = tm.contains(v)
        assert np.all(inside | (dist < 1e-4)), float(np.max(dist[~inside]))
        volume = sum(trimesh.Trimesh(pv, pf).volume for pv, pf in parts)
        print(f"{name}: {len(parts)} parts, volume {volume / tm.volume:.4f} of the mesh, "
              f"vertices off the mesh at most {float(np.max(np.where(inside, 0.0, dist))):.2e} m")
        assert abs(volume / tm.volume - 1.0) < 0.05
        if name == "torus.obj":
            assert np.all(_sphere_against(parts, -com, 0.01) > 0.01)  # measured >= 10.7 mm (13 mm on the mesh)


def test_convex_mesh_is_one_part_without_coacd(cache, monkeypatch):
    calls = []
    monkeypatch.setattr(coacd, "run_coacd", lambda *a, **k: calls.append(1))
    parts = decomposition.convex_parts(DATA / "box_4x6x8cm.stl")
    assert len(parts) == 1 and parts.convex and not calls
    np.testing.assert_allclose(trimesh.Trimesh(*parts[0]).volume, 0.04 * 0.06 * 0.08, rtol=1e-6)


def test_cache_hits_and_misses(tmp_path, monkeypatch):
    """The second call reads the disk cache (CoACD not run: a counting wrapper of the real
    run_coacd) and returns identical arrays; another scale or threshold runs CoACD again."""
    monkeypatch.setenv("GRASPJAX_CACHE", str(tmp_path))
    real, calls = coacd.run_coacd, []

    def counting(*a, **k):
        calls.append(k)
        return real(*a, **k)

    monkeypatch.setattr(coacd, "run_coacd", counting)
    first = decomposition.convex_parts(DATA / "l_block.stl")
    assert len(calls) == 1 and calls[0]["seed"] == 0 and calls[0]["max_convex_hull"] == decomposition.MAX_CONVEX_HULLS
    files = list((tmp_path / "meshes").glob("*_coacd_*.npz"))
    assert len(files) == 1 and not list((tmp_path / "meshes").glob("*.tmp*"))
    again = decomposition.convex_parts(DATA / "l_block.stl")
    assert len(calls) == 1 and len(again) == len(first)
    for (v1, f1), (v2, f2) in zip(first, again):
        np.testing.assert_array_equal(v1, v2)
        np.testing.assert_array_equal(f1, f2)
    decomposition.convex_parts(DATA / "l_block.stl", scale=1.1)
    assert len(calls) == 2
    decomposition.convex_parts(DATA / "l_block.stl", threshold=0.1)
    assert len(calls) == 3 and calls[2]["threshold"] == 0.1
    decomposition.convex_parts(DATA / "l_block.stl", threshold=0.1)
    assert len(calls) == 3
    with pytest.raises(ValueError, match="unknown"):
        decomposition.convex_parts(DATA / "l_block.stl", thresh=0.1)


def test_models_have_one_geom_per_part_and_the_visual_mesh(l_mesh, l_parts):
    """The C physics model, the MJX check model and the scene (best.xml) of an L-block compile, with
    one collision geom per part (the object's bits), the full mesh visual only, and the physics
    body's mass and inertia those of the mesh (not the parts' sum)."""
    import graspjax as gj
    from graspjax.verify.mjcf import object_collision_geoms, scene_mjcf
    from graspjax.verify.mjx_model import check_model_xml
    from graspjax.verify.physics_model import physics_model_xml

    hand = gj.dlr_hit2(0.01)
    xmls = {"physics": physics_model_xml(hand, l_mesh, 0.3), "check": check_model_xml(hand, l_mesh, probes=True),
            "scene": scene_mjcf(hand, l_mesh, np.asarray(hand.q_mid), np.zeros(6))}
    for kind, xml in xmls.items():
        model = mujoco.MjModel.from_xml_string(xml)
        ids = object_collision_geoms(model)
        assert [model.geom(g).name for g in ids] == [f"object_part_{k}" for k in range(len(l_parts))], kind
        visual = model.geom("object_visual")
        assert visual.contype[0] == visual.conaffinity[0] == 0 and visual.group[0] == 2
        assert model.mesh_vertnum[visual.dataid[0]] == len(meshes.load_mesh(DATA / "l_block.stl").vertices)
        assert all(model.geom_contype[g] or model.geom_conaffinity[g] for g in ids)
        assert all(model.geom_bodyid[g] == model.body("object").id for g in (*ids, visual.id))
    model = mujoco.MjModel.from_xml_string(xmls["physics"])
    body = model.body("object")
    np.testing.assert_allclose(body.mass[0], 0.3)
    I_ref = np.linalg.eigvalsh(np.asarray(l_mesh.inertia, np.float64) * 0.3 / 0.2)
    np.testing.assert_allclose(np.sort(body.inertia), I_ref, rtol=1e-6)
    np.testing.assert_allclose(body.ipos, 0.0, atol=1e-12)  # {B} is at the centre of mass
    # hull: today's one geom "object" of the whole mesh
    hull = meshes.mesh(DATA / "l_block.stl", resolution=RESOLUTION, mass=0.2, collision="hull")
    model = mujoco.MjModel.from_xml_string(physics_model_xml(hand, hull, 0.3))
    assert [model.geom(g).name for g in object_collision_geoms(model)] == ["object"]
    np.testing.assert_allclose(model.body("object").mass[0], 0.3)


def test_mjx_check_pairs_the_parts_as_one_object(l_mesh, l_parts):
    """make_hand_mjx: every hand geom has one pair with "object" (the least distance over the parts)."""
    import graspjax as gj
    from graspjax.verify.mjx_model import make_hand_mjx

    hand = gj.dlr_hit2(0.01)
    hm = make_hand_mjx(hand, l_mesh, unsupported="analytic")
    names = [n for pair in hm.pair_names for n in pair]
    assert not any(n.startswith("object_part_") for n in names) and "object" in names
    assert len(set(hm.pair_names)) == len(hm.pair_names)
    slots = hm._tables["slot_pair"]
    objs = [k for k, (a, b) in enumerate(hm.pair_names) if "object" in (a, b)]
    # each hand–object pair gathers the contact slots of all its part pairs
    per_pair = np.bincount(slots, minlength=len(hm.pair_names))[objs]
    assert np.all(per_pair % len(l_parts) == 0) and np.all(per_pair >= len(l_parts))
    assert hm.analytic_pairs == (("palm", "object"),)


def test_config_collision_key(tmp_path):
    from graspjax.io.config import ConfigError, load_config
    from graspjax.optimize.problem import build_problem

    path = tmp_path / "c.toml"
    path.write_text(f'[object]\ntype = "mesh"\nfile = "{DATA / "l_block.stl"}"\ncollision = "voxels"\n')
    with pytest.raises(ConfigError, match=r"object\.collision: must be one of coacd, hull"):
        load_config(path)
    path.write_text(f'[object]\ntype = "mesh"\nfile = "{DATA / "l_block.stl"}"\nresolution = 16\ncollision = "hull"\n')
    cfg = load_config(path)
    assert cfg.object.collision == "hull"
    assert build_problem(cfg).obj.source.collision == "hull"
    assert load_config(tmp_path / "c.toml").replace(object={"collision": "coacd"}).object.collision == "coacd"


def _dipped_index_tip():
    """(hand, q, wrist, object position): the hand at q_mid, the L-block placed so that the index
    fingertip sphere (r = 10 mm) dips 1 mm into the face y = -0.01 m (file frame) of the long arm's
    top at (0.015, -0.001, 0), a point 12 mm inside the hull's slanted face."""
    import graspjax as gj
    from graspjax.model.kinematics import fingertip_positions

    hand = gj.dlr_hit2(0.01)
    q, wrist = np.asarray(hand.q_mid, np.float64), np.zeros(6)
    tip = np.asarray(fingertip_positions(hand, q, wrist))[0]
    com = np.asarray(meshes.load_mesh(DATA / "l_block.stl").center_mass)
    return hand, q, wrist, tip - (np.array([0.015, -0.001, 0.0]) - com)


def test_physics_test_runs_on_a_decomposed_mesh(cache, l_parts):
    """verify/physics.py validate_grasps (C MuJoCo, the six pushes) on an L-block scene with the
    convex parts and with the hull: it runs, and the initial penetration against the parts is at most
    that against the hull (the parts lie inside it). The posture: :func:`_dipped_index_tip` (measured: 19.9 mm deepest against the parts, 23.9 mm against the hull,
    other links than the fingertip included)."""
    from graspjax.io.config import PhysicsConfig
    from graspjax.verify.physics import validate_grasps

    hand, q, wrist, position = _dipped_index_tip()
    reports = {}
    for collision in ("coacd", "hull"):
        obj = meshes.mesh(DATA / "l_block.stl", resolution=16, mass=0.2, position=position, collision=collision)
        reports[collision] = rep = validate_grasps(hand, obj, 0.2, q[None], wrist[None], PhysicsConfig())
        assert rep.success.shape == (1,) and np.all(np.isfinite(rep.initial_penetration))
    assert 0 < reports["coacd"].initial_penetration[0] <= reports["hull"].initial_penetration[0] + 1e-6


def test_mjx_check_measures_the_parts(cache, l_parts):
    """check_contacts on a decomposed L-block: the index fingertip that dips 1 mm into the long arm's
    top face (:func:`_dipped_index_tip`) reads -1 mm (the probe against the parts); against the hull
    the same fingertip is 12 mm inside."""
    from graspjax.verify.mjx_check import check_contacts
    from graspjax.verify.mjx_model import make_hand_mjx

    hand, q, wrist, position = _dipped_index_tip()
    obj = meshes.mesh(DATA / "l_block.stl", resolution=16, mass=0.2, position=position)
    hm = make_hand_mjx(hand, obj, unsupported="analytic", fast_compile=True)
    rep = check_contacts(hm, obj, q[None], wrist[None])
    tip = np.asarray(rep.tip_distance)[0]
    assert abs(tip[0] + 1e-3) < 3e-4, tip
    assert np.all(np.isfinite(np.asarray(rep.object_penetration)))


def test_mjx_convex_form_of_the_parts_is_sound(cache):
    """mujoco-mjx's convex form of every part of the L-block and the torus (what its mesh colliders
    use) has every vertex behind every face, within 0.5 mm (the check's penetration tolerance):
    before the vertex snap, the torus's parts had faces with inward normals (45 mm)."""
    from mujoco.mjx._src import mesh as mjx_mesh

    from graspjax.verify.mjx_model import _import_mjx

    _import_mjx()
    for name in ("l_block.stl", "torus.obj"):
        for k, (v, f) in enumerate(decomposition.convex_parts(DATA / name)):
            xml = (f'<mujoco><asset><mesh name="p" vertex="{" ".join(map(repr, v.ravel().tolist()))}" '
                   f'face="{" ".join(map(str, f.ravel()))}"/></asset><worldbody><geom type="mesh" mesh="p"/></worldbody></mujoco>')
            c = mjx_mesh.convex(mujoco.MjModel.from_xml_string(xml), 0)
            vert, face, normal = (np.asarray(x) for x in (c.vert, c.face, c.face_normal))
            front = np.einsum("vk,fk->fv", vert, normal) - np.einsum("fk,fk->f", face[:, 0], normal)[:, None]
            assert float(np.max(front)) < 5e-4, (name, k, float(np.max(front)))
