"""The `graspjax` command: the built-in grasp evaluates, bad input exits 2 with one line."""
import json
import pathlib
import subprocess
import sys
import warnings

import jax
import numpy as np
import pytest

import graspjax
import graspjax.cli.compile_cache
import graspjax.cli.grasp
import graspjax.cli.sweep
from graspjax import cli

_ATOL_M = 1e-12  # [m] positions and distances recomputed in NumPy
_ON_SURFACE_M = 1e-9  # [m] the built-in grasp's fingertips on the cylinder
_ATOL_N = 1e-12  # [N, N m] equilibrium of the minimum-norm forces
_RTOL = 1e-10  # closed-form quantities recomputed in NumPy
_FD_STEP = 1e-6  # [rad] central differences of the forward kinematics
_RTOL_FD = 1e-7  # quantities from the finite-difference Jacobian
_IK_ROUND_TRIP_RAD = 1e-9


def run_cli(*args, cwd=None):
    """The installed console script when there is one (pip install), else ``python -m graspjax``."""
    script = pathlib.Path(sys.executable).with_name("graspjax")
    cmd = [str(script)] if script.exists() else [sys.executable, "-m", "graspjax"]
    return subprocess.run([*cmd, *args], capture_output=True, text=True, cwd=cwd, timeout=300)


@pytest.fixture(scope="module")
def default_report():
    return cli.grasp.evaluate(cli.grasp._load(None), source="built-in grasp")


def _skew(r):
    return np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])


def test_default_grasp_report_is_consistent(default_report, hand):
    """The report's numbers against independent NumPy computations from the posture alone: the
    cylinder's lateral distance and normals, the world-frame grasp matrix [I; [p - c]×] per contact,
    the hand Jacobian by central differences of the forward kinematics."""
    rep = default_report
    g = cli.grasp.DEFAULT_GRASP
    q, wrist = np.array(g["grasp"]["q"]), np.array(g["grasp"]["wrist"])
    radius, mass, mu = g["object"]["radius"], g["object"]["mass"], g["contact"]["mu"]
    com, gravity = np.array(g["object"]["position"]), np.array(g["contact"]["gravity"])
    assert g["object"]["type"] == "cylinder" and g["object"]["orientation"] == [0.0, 0.0, 0.0]  # axis along y
    assert g["hand"]["fingertip_radius"] == 0.0  # point contacts: the contact points are the fingertips
    tips = np.array([f["tip_world_m"] for f in rep["fingers"]])
    np.testing.assert_allclose(tips, graspjax.fingertip_positions(hand, q, wrist), atol=_ATOL_M)
    # distances to the lateral surface and inward normals of the y-axis cylinder
    radial = (tips - com) * [1.0, 0.0, 1.0]
    rho = np.linalg.norm(radial, axis=1)
    assert np.all(np.abs(tips[:, 1] - com[1]) < g["object"]["height"] / 2)  # beside the lateral surface
    np.testing.assert_allclose([f["surface_distance_m"] for f in rep["fingers"]], rho - radius, atol=_ATOL_M)
    assert np.max(np.abs(rho - radius)) < _ON_SURFACE_M  # the built-in grasp puts every fingertip on it
    normals = -radial / rho[:, None]
    # within the joint limits, finger by finger
    lo, hi = np.asarray(hand.q_min), np.asarray(hand.q_max)
    assert [f["within_limits"] for f in rep["fingers"]] == list(((q >= lo) & (q <= hi)).reshape(5, 3).all(axis=1))
    assert all(f["within_limits"] for f in rep["fingers"])
    m = rep["metrics"]
    # grasp matrix in world frames (the contact frames rotate its blocks: the same rank, the same
    # minimum-norm forces expressed in other coordinates)
    Gw = np.hstack([np.vstack([np.eye(3), _skew(p - com)]) for p in tips])
    w_ext = np.concatenate([mass * gravity, np.zeros(3)])
    f0 = (np.linalg.pinv(Gw) @ -w_ext).reshape(5, 3)  # eq. 4.1 with λ = 0
    np.testing.assert_allclose(Gw @ f0.reshape(-1), -w_ext, atol=_ATOL_N)
    fn = np.sum(f0 * normals, axis=1)
    ft = np.linalg.norm(f0 - fn[:, None] * normals, axis=1)
    assert m["rank_G"] == np.linalg.matrix_rank(Gw) == 6
    assert m["F_min_norm_force_N"] == pytest.approx(np.linalg.norm(fn), rel=_RTOL)
    assert m["min_norm_force_in_cones"] == bool(np.all(ft <= mu * fn))
    # M = sqrt(det J Jᵀ) = |det J| for the square 15 x 15 Jacobian; the contact frames are rotations,
    # so |det| is that of the world-frame d(tips)/dq, here by central differences
    fk = jax.jit(lambda q_: graspjax.fingertip_positions(hand, q_, wrist).reshape(-1))
    Jw = np.stack([(np.asarray(fk(q + e)) - np.asarray(fk(q - e))) / (2 * _FD_STEP)
                   for e in _FD_STEP * np.eye(15)], axis=1)
    assert m["M"] == pytest.approx(abs(np.linalg.det(Jw)), rel=_RTOL_FD)
    assert m["Q"] == pytest.approx(np.sum(((q - (lo + hi) / 2) / (hi - lo)) ** 2), rel=_RTOL)
    # H = (G†)ᵀ J (eqs. 2.39-2.40) is the same in world and contact frames
    H = np.linalg.pinv(Gw).T @ Jw
    assert m["H_force_ratio_min"] == pytest.approx(1.0 / np.sqrt(np.linalg.eigvalsh(H @ H.T).max()), rel=_RTOL_FD)
    assert m["force_closure"] and m["ferrari_canny_epsilon"] > 0  # its value: tests/test_metrics.py
    assert m["ik_round_trip_rad"] < _IK_ROUND_TRIP_RAD


def test_table_and_json_output(capsys):
    assert cli.main([]) == 0
    table = capsys.readouterr().out
    for needle in ("thumb", "pinky", "eq. 2.29", "eq. 2.35", "eq. 2.36", "Ferrari-Canny", "MuJoCo"):
        assert needle in table
    assert cli.main(["grasp", "--json"]) == 0
    assert len(json.loads(capsys.readouterr().out)["fingers"]) == 5


@pytest.mark.parametrize(
    "content, needle",
    [
        ("[object]\nradius = -0.02\n", "radius"),
        ("[object]\ncolour = 'red'\n", "unknown key object.colour"),
        ("[wrist]\nx = 1\n", "unknown table [wrist]"),
        ("[contact]\nmu = 0.0\n", "contact.mu"),
        ("[grasp]\nq = [0.1, 0.2]\n", "q"),
        ("[object]\ntype = 'torus'\n", "object.type"),
        ("[object]\nmass = 'heavy'\n", "object.mass"),
        ("[object\n", "not valid TOML"),
        ("[hand]\nfingertip_radius = -1.0\n", "fingertip_radius"),
        ("[object]\norientation = [0.0, 0.0]\n", "orientation"),
        ("[contact]\ncone_edges = 2\n", "contact.cone_edges"),
    ],
)
def test_bad_grasp_files_exit_2_with_one_line(tmp_path, capsys, content, needle):
    path = tmp_path / "g.toml"
    path.write_text(content)
    code = cli.main(["grasp", str(path)])
    err = capsys.readouterr().err
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and needle in err and str(path) in err


def test_the_installed_entry_point_runs_and_rejects_bad_input(tmp_path):
    """One real subprocess each way: exit 0 with a table, exit 2 with one line and no traceback."""
    ok = run_cli("grasp", "--mu", "0.5")
    assert ok.returncode == 0, ok.stderr
    assert "mu 0.5" in ok.stdout
    path = tmp_path / "g.toml"
    path.write_text("[object]\nradius = -0.02\n")
    bad = run_cli("grasp", str(path))
    assert bad.returncode == 2
    lines = bad.stderr.strip().splitlines()
    assert len(lines) == 1 and "radius" in lines[0] and "Traceback" not in bad.stderr


def test_missing_file_and_bad_flags(tmp_path, capsys):
    assert cli.main(["grasp", str(tmp_path / "nope.toml")]) == 2
    assert "no such file" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        cli.main(["grasp", "--mu", "abc"])
    assert exc.value.code == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    assert cli.main(["grasp", "--mu", "-1"]) == 2
    assert "contact.mu" in capsys.readouterr().err


def test_mjcf_command_writes_a_loadable_model(tmp_path, capsys):
    import mujoco

    assert cli.main(["mjcf", "--out", str(tmp_path / "h.xml"), "--fingertip-radius", "0.01"]) == 0
    m = mujoco.MjModel.from_xml_path(str(tmp_path / "h.xml"))
    assert m.geom("thumb_tip").size[0] == pytest.approx(0.01)
    assert cli.main(["mjcf", "--out", str(tmp_path / "h2.xml"), "--fingertip-radius", "-1"]) == 2
    assert not (tmp_path / "h2.xml").exists()
    # the command writes exactly the model the library generates (full float64 precision)
    assert cli.main(["mjcf", "--out", str(tmp_path / "h3.xml")]) == 0
    assert (tmp_path / "h3.xml").read_text() == graspjax.verify.mjcf.hand_mjcf(graspjax.dlr_hit2())


def test_example_configs_place_their_fingertips_on_the_surface():
    import pathlib

    files = sorted((pathlib.Path(__file__).parents[1] / "configs" / "grasps").glob("*.toml"))
    assert files
    for path in files:
        rep = cli.grasp.evaluate(cli.grasp._load(str(path)), source=str(path))
        assert max(abs(f["surface_distance_m"]) for f in rep["fingers"]) < _ON_SURFACE_M, path
        assert all(f["within_limits"] for f in rep["fingers"]), path
        assert rep["metrics"]["rank_G"] == 6


@pytest.fixture
def no_jax_cache():
    """Leave JAX's persistent-cache configuration as this test found it (it is process-wide)."""
    import jax
    from jax.experimental.compilation_cache import compilation_cache

    from graspjax.io import trace_cache as _trace_cache

    saved = (jax.config.jax_compilation_cache_dir, jax.config.jax_persistent_cache_min_compile_time_secs,
             _trace_cache.directory(), jax.config.jax_compilation_cache_max_size)
    jax.config.update("jax_compilation_cache_dir", None)
    jax.config.update("jax_compilation_cache_max_size", -1)  # JAX's defaults, not the test run's cache
    compilation_cache.reset_cache()
    yield
    jax.config.update("jax_compilation_cache_dir", saved[0])
    jax.config.update("jax_persistent_cache_min_compile_time_secs", saved[1])
    _trace_cache.set_directory(saved[2])
    jax.config.update("jax_compilation_cache_max_size", saved[3])
    compilation_cache.reset_cache()


def test_compile_cache_directory_follows_the_environment(monkeypatch, tmp_path):
    monkeypatch.delenv("GRASPJAX_COMPILE_CACHE", raising=False)
    monkeypatch.delenv("GRASPJAX_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cli.compile_cache.compile_cache_dir() == tmp_path / "xdg" / "graspjax" / "jax"
    monkeypatch.setenv("GRASPJAX_CACHE_DIR", str(tmp_path / "mine"))
    assert cli.compile_cache.compile_cache_dir() == tmp_path / "mine"
    for off in ("off", "0", "False", " no "):
        monkeypatch.setenv("GRASPJAX_COMPILE_CACHE", off)
        assert cli.compile_cache.compile_cache_dir() is None


def test_the_command_line_caches_compiled_programs(monkeypatch, tmp_path, capsys, no_jax_cache):
    import jax
    import jax.numpy as jnp

    monkeypatch.delenv("GRASPJAX_COMPILE_CACHE", raising=False)
    monkeypatch.delenv("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", raising=False)
    monkeypatch.delenv("JAX_COMPILATION_CACHE_MAX_SIZE", raising=False)
    monkeypatch.setenv("GRASPJAX_CACHE_DIR", str(tmp_path / "cache"))
    # --no-compile-cache (before or after the command) leaves JAX's configuration alone
    assert cli.main(["grasp", "--no-compile-cache"]) == 0
    assert cli.main(["--no-compile-cache", "grasp"]) == 0
    assert jax.config.jax_compilation_cache_dir is None and not (tmp_path / "cache").exists()
    assert cli.main(["grasp"]) == 0
    capsys.readouterr()
    assert jax.config.jax_compilation_cache_dir == str(tmp_path / "cache")
    # programs of >= 0.1 s are kept (JAX's own threshold, 1 s, misses most of a sweep's pieces)
    assert jax.config.jax_persistent_cache_min_compile_time_secs == 0.1
    # bounded, so that JAX locks it (concurrent runs never read a half-written entry)
    assert jax.config.jax_compilation_cache_max_size == cli.compile_cache.COMPILE_CACHE_MAX_BYTES
    # the cache is live: a compiled program lands in it (any compile time counts here), written
    # through JAX's locked LRU path (its lock file and the entry's access time)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    before = set((tmp_path / "cache").iterdir())
    x = jnp.arange(7.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a failed cache write is only a warning in JAX
        assert float(jax.jit(lambda v: jnp.sum(jnp.sin(v) * 3.25))(x)) == pytest.approx(3.25 * float(np.sum(np.sin(np.arange(7.0)))))
    new = {p.name for p in set((tmp_path / "cache").iterdir()) - before}
    assert any(n.endswith("-cache") for n in new) and any(n.endswith("-atime") for n in new)
    assert (tmp_path / "cache" / ".lockfile").exists()
    # a directory the user configured for JAX is kept, whatever graspjax's variables say
    monkeypatch.setenv("GRASPJAX_CACHE_DIR", str(tmp_path / "other"))
    assert cli.compile_cache.enable_compile_cache() == str(tmp_path / "cache") and not (tmp_path / "other").exists()


def test_a_threshold_the_user_set_for_jax_is_kept(monkeypatch, tmp_path, no_jax_cache):
    import jax

    monkeypatch.delenv("GRASPJAX_COMPILE_CACHE", raising=False)
    monkeypatch.setenv("GRASPJAX_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setenv("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "2.5")
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 2.5)  # as JAX read it at start-up
    assert cli.compile_cache.enable_compile_cache() == str(tmp_path / "cache")
    assert jax.config.jax_persistent_cache_min_compile_time_secs == 2.5


def test_a_cache_bound_the_user_set_for_jax_is_kept(monkeypatch, tmp_path, no_jax_cache):
    import jax

    monkeypatch.delenv("GRASPJAX_COMPILE_CACHE", raising=False)
    monkeypatch.setenv("GRASPJAX_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setenv("JAX_COMPILATION_CACHE_MAX_SIZE", "-1")
    jax.config.update("jax_compilation_cache_max_size", -1)  # as JAX read it at start-up
    assert cli.compile_cache.enable_compile_cache() == str(tmp_path / "cache")
    assert jax.config.jax_compilation_cache_max_size == -1
    monkeypatch.delenv("JAX_COMPILATION_CACHE_MAX_SIZE")
    jax.config.update("jax_compilation_cache_dir", None)
    jax.config.update("jax_compilation_cache_max_size", 12345)  # set in code, not the environment
    (tmp_path / "cache" / "oldkey-cache").write_bytes(b"x")
    assert cli.compile_cache.enable_compile_cache() == str(tmp_path / "cache")
    assert jax.config.jax_compilation_cache_max_size == 12345
    assert (tmp_path / "cache" / "oldkey-atime").exists()  # a bounded cache of theirs is stamped too


def test_no_bound_where_jax_could_not_lock(monkeypatch, tmp_path, no_jax_cache):
    """A directory this process cannot write (a lock and access times are writes), or no filelock:
    JAX's unbounded default, which still reads a read-only cache."""
    import importlib.util

    import jax

    monkeypatch.delenv("GRASPJAX_COMPILE_CACHE", raising=False)
    monkeypatch.delenv("JAX_COMPILATION_CACHE_MAX_SIZE", raising=False)
    monkeypatch.setenv("GRASPJAX_CACHE_DIR", str(tmp_path / "cache"))
    jax.config.update("jax_compilation_cache_max_size", -1)
    with monkeypatch.context() as m:
        m.setattr(cli.compile_cache.os, "access", lambda path, mode: False)
        assert cli.compile_cache.enable_compile_cache() == str(tmp_path / "cache")
    assert jax.config.jax_compilation_cache_max_size == -1
    jax.config.update("jax_compilation_cache_dir", None)
    find_spec = importlib.util.find_spec
    with monkeypatch.context() as m:
        m.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "filelock" else find_spec(name, *a))
        assert cli.compile_cache.enable_compile_cache() == str(tmp_path / "cache")
    assert jax.config.jax_compilation_cache_max_size == -1
    jax.config.update("jax_compilation_cache_dir", None)
    assert cli.compile_cache.enable_compile_cache() == str(tmp_path / "cache")
    assert jax.config.jax_compilation_cache_max_size == cli.compile_cache.COMPILE_CACHE_MAX_BYTES


def test_entries_of_an_unbounded_cache_get_their_access_time(monkeypatch, tmp_path, no_jax_cache):
    """A cache written before the bound (no <key>-atime files) stays writable: JAX's eviction reads
    every entry's access time on each write."""
    import jax
    import jax.numpy as jnp

    cache = tmp_path / "cache"
    cache.mkdir()
    (cache / "oldkey-cache").write_bytes(b"x")
    monkeypatch.delenv("GRASPJAX_COMPILE_CACHE", raising=False)
    monkeypatch.delenv("JAX_COMPILATION_CACHE_MAX_SIZE", raising=False)
    monkeypatch.setenv("GRASPJAX_CACHE_DIR", str(cache))
    assert cli.compile_cache.enable_compile_cache() == str(cache)
    assert (cache / "oldkey-atime").stat().st_size == 8
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert float(jax.jit(lambda v: jnp.sum(jnp.cos(v) * 1.75))(jnp.arange(5.0))) == pytest.approx(
            1.75 * float(np.sum(np.cos(np.arange(5.0)))))
    assert any(p.name.startswith("jit__lambda") for p in cache.glob("*-cache"))  # written, no warning


def test_an_unwritable_cache_directory_leaves_the_cache_off(monkeypatch, tmp_path, capsys, no_jax_cache):
    import jax

    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    monkeypatch.delenv("GRASPJAX_COMPILE_CACHE", raising=False)
    monkeypatch.setenv("GRASPJAX_CACHE_DIR", str(blocker / "jax"))
    assert cli.main(["grasp"]) == 0  # the run goes on
    assert jax.config.jax_compilation_cache_dir is None
    err = capsys.readouterr().err
    assert "compilation cache off" in err and str(blocker / "jax") in err
