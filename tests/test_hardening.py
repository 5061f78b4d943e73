"""Hardening of the sweep (issues 7 and 40): no lost work, resumable, deterministic, fault-isolated.

One small problem throughout -- the 4b joint formulation with the thesis' constraints (point
fingertips, non-penetration off), 2 x 20 solver iterations, no history, chunks of 4 restarts
-- so that every in-process sweep here shares one compilation. The interrupted sweep is a real
``python -m graspjax sweep`` in a subprocess that gets a real SIGINT while it sets up (it abandons
the step in flight and exits within seconds); a SIGTERM after the first chunk (in-process) stops
after that chunk. Deleted, corrupt and truncated chunk files are tried on copies of the latter.
"""
import json
import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import graspjax
import graspjax.cli.compile_cache
import graspjax.cli.grasp
import graspjax.cli.sweep
from graspjax import cli
from graspjax.optimize import sweep as go
from graspjax.solvers.al_types import ALStatus
from graspjax.io.config import load_config
from graspjax.io.results import load_sweep_outputs, sweep_summary, write_sweep_outputs

SMALL_TOML = """\
[problem]
non_penetration = false
label = "hardening test"
[hand]
fingertip_radius = 0.0
[solver]
outer_iterations = 2
inner_iterations = 20
polish_steps = 0  # a quicker compile: these tests are about files, stops and lanes
[sweep]
restarts = 8
seed = 5
"""
FLAGS = ["--chunk", "4", "--no-history", "--no-plots"]

# tolerances
_RTOL_SCALING = 3e-16  # a lane frozen at its start: x = (x0 / scale) * scale, one rounding of each


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    d = tmp_path_factory.mktemp("harden")
    (d / "small.toml").write_text(SMALL_TOML)
    return d


@pytest.fixture(scope="module")
def small_cfg(workdir):
    return load_config(workdir / "small.toml")


@pytest.fixture(scope="module")
def reference(workdir):
    """The sweep uninterrupted, in-process. Its compilation goes into a persistent JAX cache
    (only for this run) that the interrupted subprocess then loads instead of compiling again:
    same machine, same executable -- the situation the bit-identity promise is about."""
    import jax
    from jax.experimental.compilation_cache import compilation_cache

    out = workdir / "reference"
    min_time = jax.config.jax_persistent_cache_min_compile_time_secs
    saved_dir = jax.config.jax_compilation_cache_dir  # the test run's shared cache (conftest.py)
    compilation_cache.reset_cache()
    jax.config.update("jax_compilation_cache_dir", str(workdir / "jax_cache"))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    try:
        assert cli.main(["sweep", str(workdir / "small.toml"), *FLAGS, "--out", str(out)]) == 0
    finally:
        jax.config.update("jax_compilation_cache_dir", saved_dir)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", min_time)
        compilation_cache.reset_cache()
    return out


@pytest.fixture(scope="module")
def interrupted(workdir, reference):
    """``python -m graspjax sweep`` in a subprocess, sent a real SIGINT as soon as it announces
    the sweep (while it sets up and compiles: before its first chunk is done). Returns (exit code,
    stderr, output dir, seconds from the signal to the exit)."""
    out = workdir / "interrupted"
    env = dict(os.environ, PYTHONUNBUFFERED="1", JAX_COMPILATION_CACHE_DIR=str(workdir / "jax_cache"))
    proc = subprocess.Popen([sys.executable, "-m", "graspjax", "sweep", str(workdir / "small.toml"), *FLAGS,
                             "--out", str(out)], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env)
    lines, sent = [], None
    try:
        for line in proc.stderr:
            lines.append(line)
            if "restarts of" in line and proc.poll() is None:
                proc.send_signal(signal.SIGINT)
                sent = time.perf_counter()
        proc.wait(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
    return proc.returncode, "".join(lines), out, time.perf_counter() - sent


def test_interrupted_sweep_resumes_to_bit_identical_results(interrupted, reference, capsys):
    code, err, out, seconds = interrupted
    assert code == 130, err  # 128 + SIGINT
    assert "Traceback" not in err and "stopped by SIGINT before the first chunk finished" in err, err
    # the first step was abandoned, not finished (issue 40: a chunk can take minutes): the process
    # ended within seconds, the checkpoint is resumable, the summary says that nothing is done
    assert seconds < 15.0, f"{seconds:.1f} s from SIGINT to the exit"
    manifest = json.loads((out / "checkpoint" / "manifest.json").read_text())
    assert manifest["chunks"] == {} and manifest["n_chunks"] == 2
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is False and summary["restarts"] == 0 and summary["restarts_requested"] == 8
    assert not (out / "grasps.npz").exists()
    capsys.readouterr()
    assert cli.main(["evaluate", str(out)]) == 2  # an interrupted sweep is not read as a result
    assert "interrupted" in capsys.readouterr().err

    # a checkpoint of another graspjax build (its source digest differs) is refused, not finished
    other = out.parent / "other_build"
    shutil.copytree(out, other)
    manifest_path = other / "checkpoint" / "manifest.json"
    m = json.loads(manifest_path.read_text())
    assert m["fingerprint"]["build"]["graspjax"] == graspjax.__version__
    m["fingerprint"]["build"]["source_sha256"] = "0" * 64
    manifest_path.write_text(json.dumps(m))
    assert cli.main(["sweep", "--resume", str(other)]) == 2
    msg = capsys.readouterr().err.strip().splitlines()[-1]
    assert "another build" in msg and "manifest.json" in msg, msg
    assert not (other / "grasps.npz").exists()

    assert cli.main(["sweep", "--resume", str(out), "--no-plots"]) == 0
    assert (out / "grasps.npz").read_bytes() == (reference / "grasps.npz").read_bytes()
    assert not (out / "checkpoint").exists()
    assert json.loads((out / "summary.json").read_text())["complete"] is True
    assert cli.main(["sweep", "--resume", str(out)]) == 2
    assert "nothing to resume" in capsys.readouterr().err


def test_sigterm_stops_after_the_chunk_and_restores_the_handlers(workdir, reference, monkeypatch, capsys):
    """A real SIGTERM (raised in this process after the first chunk): exit 143, resumable."""
    out = workdir / "sigterm"
    before = signal.getsignal(signal.SIGTERM)

    class TermAfterFirstChunk(cli.sweep._Progress):
        def __call__(self, done, total, feasible, best):
            super().__call__(done, total, feasible, best)
            if done < total:
                signal.raise_signal(signal.SIGTERM)

    monkeypatch.setattr(cli.sweep, "_Progress", TermAfterFirstChunk)
    assert cli.main(["sweep", str(workdir / "small.toml"), *FLAGS, "--out", str(out)]) == 143
    assert "stopped by SIGTERM after 4 of 8" in capsys.readouterr().err
    assert signal.getsignal(signal.SIGTERM) is before
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is False and summary["restarts"] == 4 and sum(summary["status_counts"].values()) == 4
    # a fresh sweep into the interrupted directory would discard work: refused
    assert cli.main(["sweep", str(workdir / "small.toml"), "--out", str(out)]) == 2
    assert "--resume" in capsys.readouterr().err
    assert cli.main(["sweep", "--resume", str(out), "--seed", "1"]) == 2
    assert "drop --seed" in capsys.readouterr().err
    monkeypatch.undo()

    # a corrupt chunk file is detected on resume, with the file and the fix named (on a copy)
    broken = out.parent / "broken"
    shutil.copytree(out, broken)
    chunk = broken / "checkpoint" / "chunk_00000.npz"
    data = bytearray(chunk.read_bytes())
    data[len(data) // 2] ^= 0xFF
    chunk.write_bytes(bytes(data))
    assert cli.main(["sweep", "--resume", str(broken)]) == 2
    msg = capsys.readouterr().err.strip().splitlines()[-1]
    assert msg.startswith("graspjax: error: ") and "chunk_00000.npz" in msg and "corrupt" in msg
    assert "delete it to have that chunk recomputed" in msg
    chunk.write_bytes(bytes(data[: len(data) // 3]))
    assert cli.main(["sweep", "--resume", str(broken)]) == 2
    assert "truncated" in capsys.readouterr().err
    # ... and the documented fix works (issue 40): the deleted chunk is recomputed, with a note
    chunk.unlink()
    assert cli.main(["sweep", "--resume", str(broken), "--no-plots"]) == 0
    err = capsys.readouterr().err
    assert "graspjax: note: " in err and "chunk_00000.npz" in err and "computing them again" in err
    assert (broken / "grasps.npz").read_bytes() == (reference / "grasps.npz").read_bytes()

    assert cli.main(["sweep", "--resume", str(out), "--no-plots"]) == 0
    assert (out / "grasps.npz").read_bytes() == (reference / "grasps.npz").read_bytes()


def test_same_config_and_seed_give_bit_identical_files(small_cfg, tmp_path):
    """Two runs in one process (the compiled solver is reused) write byte-identical grasps.npz;
    another seed gives other grasps."""
    cfg = small_cfg.replace(sweep={"restarts": 4})
    files = []
    for k, seed in enumerate((5, 5, 6)):
        res = go.sweep(cfg, seed=seed, history=False)
        write_sweep_outputs(tmp_path / str(k), res, plots=False)
        files.append((tmp_path / str(k) / "grasps.npz").read_bytes())
    assert files[0] == files[1]
    assert files[0] != files[2]


def test_a_sweep_stopped_before_its_first_chunk_returns_zero_restarts_of_the_right_shapes(small_cfg):
    """A stop flag that abandons steps in flight (StopOnSignals' ``immediate``), set from the start:
    nothing is compiled or run, and the result holds zero restarts with every array shaped and
    typed as a real sweep's (so summaries and resumes need no special case)."""

    class AlreadyStopped:
        immediate = True

        def __call__(self):
            return True

    cfg = small_cfg.replace(sweep={"restarts": 4})
    full = go.sweep(cfg, history=False)
    empty = go.sweep(cfg, history=False, stop=AlreadyStopped())
    assert not empty.complete and empty.best == -1 and empty.timings["compile_s"] == 0.0
    for name, a in full._asdict().items():
        if isinstance(a, np.ndarray):
            b = getattr(empty, name)
            assert b.shape == (0, *a.shape[1:]) and b.dtype == a.dtype, name
    for name in full.checks._fields:
        a, b = getattr(full.checks, name), getattr(empty.checks, name)
        assert b.shape == (0, *a.shape[1:]) and b.dtype == a.dtype, name
    with_history = go.sweep(cfg, history=True, stop=AlreadyStopped())
    T = cfg.solver.outer_iterations * cfg.solver.inner_iterations
    assert {k: v.shape for k, v in with_history.history.items()} == {k: (0, T) for k in with_history.history}
    assert with_history.history_length.shape == (0,)


def test_a_bad_lane_is_frozen_and_the_others_are_bit_identical(small_cfg, monkeypatch):
    """Lanes 1 (NaN start), 2 (inf start) and 3 (finite start whose objective overflows) end with
    status NAN at their start; lane 0 is bit-identical to a run with good starts in those lanes
    (same batch size), and the summary counts lanes by status."""
    cfg = small_cfg.replace(sweep={"restarts": 4})
    good = go.sweep(cfg, history=False)
    real = go.initial_guesses

    def poisoned(prob, cfg_, n, seed):
        x0, q0, w0 = (a.copy() for a in real(prob, cfg_, n, seed))
        x0[1, 20] = np.nan
        x0[2, -1] = np.inf
        x0[3, -4] = 1e300  # the wrist 1e300 m away: fingertip positions overflow
        return x0, q0, w0

    monkeypatch.setattr(go, "initial_guesses", poisoned)
    bad = go.sweep(cfg, history=False)
    assert list(bad.status[1:]) == [ALStatus.NAN] * 3
    assert not bad.feasible[1:].any()
    # frozen where they started (x = (x0 / scale) * scale: the solver's variable scaling, to rounding)
    np.testing.assert_allclose(bad.x[1:], bad.x0[1:], rtol=_RTOL_SCALING, atol=0)
    assert np.all(bad.inner_iterations[1:] == 0)
    for name in ("x", "q", "wrist", "f", "objective", "components", "violation", "status", "inner_iterations"):
        a, b = getattr(good, name)[0], getattr(bad, name)[0]
        assert a.tobytes() == b.tobytes(), name
    summary = sweep_summary(bad)
    counts = summary["status_counts"]
    assert counts["nan"] == 3 and sum(counts.values()) == 4
    assert summary["solver_status_counts"] == {name: int(np.sum(bad.status == code))
                                               for code, name in enumerate(ALStatus.names())}


def test_corrupt_or_truncated_results_are_detected_on_load(reference, tmp_path, capsys):
    d = tmp_path / "copy"
    shutil.copytree(reference, d)
    summary, grasps = load_sweep_outputs(d)
    assert summary["files"]["grasps.npz"]["bytes"] == (d / "grasps.npz").stat().st_size
    data = (d / "grasps.npz").read_bytes()
    (d / "grasps.npz").write_bytes(data[:-100])
    with pytest.raises(ValueError, match="grasps.npz.*truncated"):
        load_sweep_outputs(d)
    flipped = bytearray(data)
    flipped[200] ^= 1
    (d / "grasps.npz").write_bytes(bytes(flipped))
    with pytest.raises(ValueError, match="grasps.npz.*corrupt"):
        load_sweep_outputs(d)
    assert cli.main(["evaluate", str(d)]) == 2
    err = capsys.readouterr().err
    assert "grasps.npz" in err and "corrupt" in err and "Traceback" not in err
    (d / "grasps.npz").write_bytes(data)
    text = (d / "summary.json").read_text()
    (d / "summary.json").write_text(text[: len(text) // 2])
    with pytest.raises(ValueError, match="summary.json: corrupt or truncated"):
        load_sweep_outputs(d)
