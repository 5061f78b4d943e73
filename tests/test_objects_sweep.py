"""One sweep over several meshes (``[object] files``, ``graspjax sweep --objects``; issue 37):
the glob and its validation, the restarts split into per-mesh blocks that equal single-mesh sweeps
(jit == separate runs), one compiled chunk program for all meshes, the per-object outputs and the
top-level summary whose counts add up, the command line's table, exit 2 and resume record."""

from __future__ import annotations

import json
import pathlib
import shutil

import jax.numpy as jnp
import numpy as np
import pytest

trimesh = pytest.importorskip("trimesh")

from graspjax import cli
from graspjax.io.config import ConfigError, config_from_dict, load_config
from graspjax.io.config_checks import mesh_files
from graspjax.io.files import CheckpointError, file_digest
from graspjax.io.results import load_sweep_outputs, write_objects_outputs
from graspjax.optimize import solve
from graspjax.optimize.objects_sweep import (
    object_configs,
    split_restarts,
    sweep_objects,
)
from graspjax.optimize.sweep import GraspStatus, solve_view, sweep

DATA = pathlib.Path(__file__).parent / "data" / "meshes"
NAMES = ("l_block.stl", "sphere_4cm.ply")  # sorted: the sweep's order
# coarse grids (tests/test_meshes.py) and a short, unusual solver budget: no other test compiles
# this chunk program, so the sweep over both meshes must trace it exactly once
SETTINGS = {"object": {"type": "mesh", "resolution": 48, "mass": 0.2}, "constraints": {"finger_gap": 0.008},
            "solver": {"outer_iterations": 2, "inner_iterations": 23}, "sweep": {"restarts": 8, "seed": 5}}
ARRAYS = ("x", "x0", "q", "wrist", "p_world_contact", "f", "objective", "components", "violation", "status",
          "grasp_status", "inner_iterations", "unresisted")


@pytest.fixture(scope="module")
def mesh_dir(tmp_path_factory, cache):
    d = tmp_path_factory.mktemp("meshes")
    for name in NAMES:
        shutil.copy(DATA / name, d / name)
    return d


def _config(**object_keys):
    user = json.loads(json.dumps(SETTINGS))
    user["object"].update(object_keys)
    return config_from_dict(user, "test")


def test_split_restarts_is_contiguous_and_exact():
    assert split_restarts(8, 2) == [4, 4]
    assert split_restarts(10, 3) == [4, 3, 3]
    assert sum(split_restarts(1001, 7)) == 1001
    with pytest.raises(ValueError, match="at least one per object"):
        split_restarts(2, 3)


def test_files_glob_is_relative_sorted_and_validated(mesh_dir, tmp_path):
    cfg_path = mesh_dir / "many.toml"
    cfg_path.write_text('[object]\ntype = "mesh"\nfiles = "*.[ps][lt]?"\nresolution = 48\n[sweep]\nrestarts = 5\n')
    cfg = load_config(cfg_path)
    assert pathlib.Path(cfg.object.files).is_absolute() and not cfg.object.file
    assert mesh_files(cfg.object) == [str(mesh_dir / n) for n in NAMES]
    per = object_configs(cfg)
    assert [c.object.file for c in per] == [str(mesh_dir / n) for n in NAMES]
    assert [c.sweep.restarts for c in per] == [3, 2] and all(not c.object.files for c in per)
    assert all(c.object.resolution == 48 and c.object.scale == cfg.object.scale for c in per)

    def error(text):
        cfg_path.write_text(text)
        with pytest.raises(ConfigError) as info:
            load_config(cfg_path)
        msg = str(info.value)
        assert "\n" not in msg
        return msg

    msg = error('[object]\ntype = "mesh"\nfiles = "nothing/*.obj"\n')
    assert "object.files" in msg and str(mesh_dir / "nothing" / "*.obj") in msg and "matches no file" in msg
    msg = error(f'[object]\ntype = "mesh"\nfiles = "*.stl"\nfile = "{DATA / "l_block.stl"}"\n')
    assert "object.files" in msg and "not both" in msg
    msg = error('[object]\ntype = "cylinder"\nfiles = "*.stl"\n')
    assert "object.files" in msg and 'type = "mesh"' in msg
    msg = error('[object]\ntype = "mesh"\nfiles = "*.[ps][lt]?"\n[sweep]\nrestarts = 1\n')
    assert "sweep.restarts" in msg and "at least one per mesh" in msg
    # one bad file among good ones: the existing mesh validation, under object.files, naming the file
    bad = tmp_path / "bad"
    bad.mkdir()
    shutil.copy(DATA / "l_block.stl", bad / "a_good.stl")
    box = trimesh.creation.box(extents=[0.04, 0.06, 0.08])
    trimesh.Trimesh(box.vertices, box.faces[:-1], process=False).export(bad / "b_open.stl")
    cfg_path.write_text(f'[object]\ntype = "mesh"\nfiles = "{bad}/*.stl"\n')
    with pytest.raises(ConfigError, match=r"object\.files: .*b_open\.stl: mesh is not watertight"):
        load_config(cfg_path)


def test_cli_glob_errors_exit_2_with_one_line(mesh_dir, tmp_path, capsys, monkeypatch):
    cfg_path = tmp_path / "none.toml"
    cfg_path.write_text('[object]\ntype = "mesh"\nfiles = "no_such_dir/*.obj"\n')
    assert cli.main(["sweep", str(cfg_path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "object.files" in err[0] and "no_such_dir" in err[0] and "matches no file" in err[0]
    monkeypatch.chdir(tmp_path)
    assert cli.main(["sweep", "--objects", "nowhere/*.stl", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--objects nowhere/*.stl" in err[0] and "object.files" in err[0]
    assert not (tmp_path / "o").exists()  # nothing written for a rejected input
    bad = tmp_path / "bad"  # one mesh among the matches fails the existing mesh validation
    bad.mkdir()
    shutil.copy(DATA / "l_block.stl", bad / "a_good.stl")
    box = trimesh.creation.box(extents=[0.04, 0.06, 0.08])
    trimesh.Trimesh(box.vertices, box.faces[:-1], process=False).export(bad / "b_open.stl")
    assert cli.main(["sweep", "--objects", "bad/*.stl", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "object.files" in err[0] and "b_open.stl" in err[0] and "not watertight" in err[0], err
    assert not (tmp_path / "o").exists()


@pytest.fixture(scope="module")
def both(mesh_dir):
    """The sweep over both meshes, and how many times it traced the chunk program."""
    return sweep_objects(_config(files=str(mesh_dir / "*.[ps][lt]?")))


def test_one_compiled_program_for_all_meshes(both):
    assert both.files == tuple(str(p) for p in sorted(pathlib.Path(both.files[0]).parent.glob("*.[ps][lt]?")))
    assert both.traces == 1  # the first mesh compiled it; the second found it in the cache
    assert both.results[0].timings["compile_s"] > 0 and both.results[1].timings["compile_s"] < 1.0
    # the padded hull: the L-block's few vertices repeated up to the sphere's count
    assert both.hull_count == max(len(trimesh.load(f).convex_hull.vertices) for f in both.files)


def test_each_mesh_equals_its_single_mesh_sweep(both):
    assert both.complete and [len(r.objective) for r in both.results] == [4, 4]
    assert both.first_restart == (0, 4)
    for f, r in zip(both.files, both.results):
        # the single-mesh sweep through the same (padded) program: no compilation of its own; that the
        # padding changes no support point is test_padding_keeps_the_support_points
        single = sweep(_config(file=f).replace(sweep={"restarts": 4}), hull_count=both.hull_count)
        assert r.config == single.config  # the per-object configuration is the single-mesh one
        for key in ARRAYS:
            np.testing.assert_array_equal(np.asarray(getattr(r, key)), np.asarray(getattr(single, key)), err_msg=key)
        assert r.best == single.best
    assert both.restarts == 8 and both.feasible == sum(int(r.feasible.sum()) for r in both.results)


def test_padding_keeps_the_support_points(both):
    from graspjax.optimize.problem import build_problem

    cfg = both.results[0].config  # the L-block
    prob = build_problem(cfg)
    padded = solve_view(prob, both.hull_count).obj
    assert padded.source is None and padded.hull_vertices.shape[0] == both.hull_count
    np.testing.assert_array_equal(np.unique(np.asarray(padded.hull_vertices), axis=0),
                                  np.unique(np.asarray(prob.obj.hull_vertices), axis=0))
    # the support point along any direction is the same vertex with and without the padding
    from graspjax.model.meshes import support_points

    v = np.random.default_rng(0).normal(size=(3, 500))
    v[:, :6] = np.concatenate([np.eye(3), -np.eye(3)], axis=1)  # the axes, where ties are likeliest
    np.testing.assert_array_equal(np.asarray(support_points(padded, jnp.asarray(v))),
                                  np.asarray(support_points(prob.obj, jnp.asarray(v))))
    with pytest.raises(ValueError, match="hull_count"):
        solve_view(prob, 2)


def test_outputs_per_object_and_a_summary_that_adds_up(both, tmp_path):
    paths = write_objects_outputs(tmp_path, both, plots=False)
    top = json.loads(paths["summary"].read_text())
    rows = top["objects"]
    assert [row["file"] for row in rows] == list(both.files) and len(rows) == 2
    assert sum(row["restarts"] for row in rows) == top["restarts"] == 8
    assert sum(row["feasible"] for row in rows) == top["feasible"] == both.feasible
    for name in GraspStatus.names():
        assert sum(row["status_counts"][name] for row in rows) == top["status_counts"][name]
    assert sum(top["status_counts"].values()) == 8
    assert top["compilation"]["chunk_program_traces"] == 1 and top["complete"] is True
    for row, r in zip(rows, both.results):
        d = tmp_path / row["dir"]
        assert row["sha256"] == file_digest(row["file"])["sha256"]
        assert row["files"]["summary.json"] == file_digest(d / "summary.json")
        summary, grasps = load_sweep_outputs(d)  # a single-mesh sweep's output directory, verified
        assert summary["config"]["object"]["file"] == row["file"] and summary["restarts"] == row["restarts"]
        assert summary["feasible"] == row["feasible"]
        np.testing.assert_array_equal(grasps["q"], r.q)
        assert (d / "best.xml").exists() == (r.best >= 0)
        if r.best >= 0:
            assert row["best_F_N"] == float(r.components[r.best, 0])
            assert "object_mesh" in (d / "best.xml").read_text()  # this mesh's own scene
    with pytest.raises(CheckpointError, match="a sweep over 2 meshes"):
        load_sweep_outputs(tmp_path)


def test_cli_sweep_over_meshes_checks_each_with_its_own_model(both, mesh_dir, tmp_path, capsys, monkeypatch):
    cfg_path = tmp_path / "many.toml"
    user = json.loads(json.dumps(SETTINGS))
    del user["object"]["type"]  # a valid configuration of its own (the default cylinder): --objects makes it meshes
    lines = []
    for table, values in user.items():
        lines.append(f"[{table}]")
        lines += [f"{k} = {json.dumps(v)}" for k, v in values.items()]
    cfg_path.write_text("\n".join(lines) + "\n")
    monkeypatch.chdir(mesh_dir)
    out = tmp_path / "out"
    traces = solve.trace_count()
    assert cli.main(["sweep", str(cfg_path), "--objects", "*.[ps][lt]?", "--out", str(out), "--no-plots"]) == 0
    assert solve.trace_count() == traces  # the program of the fixture's sweep, from the cache
    printed = capsys.readouterr().out
    for name in NAMES:
        assert any(line.split()[1:2] == [name] for line in printed.splitlines() if line.strip()[:1].isdigit()), printed
    assert "total" in printed and "MJX collisions" in printed
    top = json.loads((out / "summary.json").read_text())
    assert not (out / "checkpoint").exists()
    assert sum(row["restarts"] for row in top["objects"]) == 8
    for row, r in zip(top["objects"], both.results):
        summary, grasps = load_sweep_outputs(out / row["dir"])
        cc = summary["contact_check"]  # each mesh's own MJX check model
        assert cc["feasible_analytic"] == int(r.feasible.sum())
        assert row["mjx_collisions"] == summary["status_counts"]["collision"]
        assert row["feasible"] == summary["feasible"] == int(grasps["feasible"].sum())
        np.testing.assert_array_equal(grasps["x"], r.x)  # the same restarts as the API's sweep


def test_a_stopped_sweep_resumes_from_the_command_line(both, mesh_dir, tmp_path, capsys):
    out = tmp_path / "out"
    cfg = _config(files=str(mesh_dir / "*.[ps][lt]?"))
    calls = []

    def stop():  # polled after the first mesh's only chunk: the sweep stops before the second mesh
        calls.append(1)
        return True

    part = sweep_objects(cfg, checkpoint=out / "checkpoint", stop=stop)
    assert not part.complete and len(part.results) == 1 and calls
    record = json.loads((out / "checkpoint" / "objects.json").read_text())
    assert record["files"] == list(both.files) and record["chunk"] == 4
    assert (out / "checkpoint" / "object_000" / "manifest.json").is_file()
    assert cli.main(["sweep", "--resume", str(out), "--no-plots", "--no-contact-check"]) == 0
    assert "total" in capsys.readouterr().out
    assert not (out / "checkpoint").exists()
    top = json.loads((out / "summary.json").read_text())
    assert top["complete"] is True and top["restarts"] == 8
    for row, r in zip(top["objects"], both.results):
        _, grasps = load_sweep_outputs(out / row["dir"])
        np.testing.assert_array_equal(grasps["x"], r.x)
        np.testing.assert_array_equal(grasps["grasp_status"], r.grasp_status)
