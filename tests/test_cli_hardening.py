"""Hardening, second pass (issue 40): what a new user tripped over and the faults that got through.

One test (or group) per item of the issue, each reproducing it first. In-process wherever no
solver is compiled; the subprocess tests (real signals, two processes on one output directory, a
fake device count) are marked slow and never finish compiling a solver: what they test happens
before or during the compilation.
"""
import json
import os
import pathlib
import shutil
import signal
import subprocess
import sys
import textwrap
import threading
import time

import numpy as np
import pytest

import graspjax.cli.grasp
import graspjax.cli.outputs  # noqa: F401 - cli.outputs below
import graspjax.cli.sweep  # noqa: F401 - cli.sweep below
from graspjax import cli
from graspjax.cli.outdir import LOCK_NAME, OWNER_NAME, OutputLock
from graspjax.io import checkpoint as ckpt
from graspjax.io.config import SweepConfig, config_to_dict
from graspjax.io.files import CheckpointError, file_digest, savez_atomic, write_json_atomic

ROOT = pathlib.Path(__file__).parents[1]
DATA = pathlib.Path(__file__).parent / "data"

# tolerances [m]
_SURFACE_TOL_M = 1e-9  # the stored collision-free grasp's fingertip spheres on the surface, as `grasp` reports
_MJ_PENETRATION_M = 1e-4  # MuJoCo's deepest link-object and hand-hand penetration of that grasp (0.1 mm)

SMALL_TOML = """\
[problem]
non_penetration = false
label = "issue 40 test"
[hand]
fingertip_radius = 0.0
[solver]
outer_iterations = 2
inner_iterations = 20
polish_steps = 0
[sweep]
restarts = 8
seed = 5
"""


@pytest.fixture
def small(tmp_path):
    path = tmp_path / "small.toml"
    path.write_text(SMALL_TOML)
    return path


def one_error_line(err: str) -> str:
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("graspjax: error: ") and "Traceback" not in err, err
    return lines[0]


def env_for_subprocess(**extra):
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    return dict(env, PYTHONUNBUFFERED="1", GRASPJAX_COMPILE_CACHE="off", JAX_PLATFORMS="cpu", **extra)


# --- 1. --devices: capped at the devices there are, never more than the chunks ----------------


def test_devices_are_capped_at_the_cores_and_at_the_devices_jax_sees(capsys):
    import jax

    from graspjax.optimize.sharding import request_cpu_devices, usable_cores

    n = len(jax.devices())  # the backends run: the requests below change nothing in this process
    assert request_cpu_devices(99, cap_at_cores=True) == usable_cores()
    assert request_cpu_devices(99) == 99  # the library's explicit request stands
    assert len(jax.devices()) == n
    args = type("Args", (), {"devices": "99"})()
    assert cli.sweep._devices_to_use(args, 2, None) == len(jax.devices())
    err = capsys.readouterr().err
    assert "warning: --devices 99" in err and f"using {len(jax.devices())}" in err
    assert "xla_force_host_platform_device_count=99" in err  # how to ask for more, explicitly


_DEVICES_DRIVER = textwrap.dedent("""
    import json, sys
    import graspjax as gj
    from graspjax import cli
    from graspjax.optimize import sweep as go

    seen = []

    class Recorder:  # stands in for the compiled step: records the mesh, compiles nothing
        def __init__(self, fn, compile_one, devices, mode):
            seen.append((len(devices), mode))
            raise SystemExit(0)

    go.StepRunner = Recorder
    out = {}
    if sys.argv[2] == "library":  # 4 fake CPU devices (XLA_FLAGS)
        cfg = gj.SweepConfig().replace(problem={"non_penetration": False}, hand={"fingertip_radius": 0.0})
        for kw in (dict(restarts=2, devices=4), dict(restarts=8, chunk=2, devices=4), dict(restarts=8, chunk=4, devices=4),
                   dict(restarts=6, chunk=2, devices=4, sharding="spmd"), dict(restarts=2, devices=4, sharding="spmd")):
            try:
                gj.sweep(cfg, history=False, **kw)
            except SystemExit:
                pass
    else:  # the command line: --devices 99 on this CPU, with restarts for 1 chunk or for many
        for restarts in ("2", "64"):
            try:
                cli.main(["sweep", "--thesis-constraints", "--restarts", restarts, "--chunk", "2", "--devices", "99",
                          "--no-plots", "--out", sys.argv[1] + restarts])
            except SystemExit:
                pass
    import jax
    out["steps"] = seen
    out["cpu_devices"] = len(jax.devices())
    print(json.dumps(out))
""")


@pytest.mark.slow
def test_no_more_devices_compile_than_there_are_chunks(tmp_path):
    """4 fake CPU devices: a sweep with 1, 2 or 4 chunks compiles for 1, 2 or 4 of them; an SPMD
    mesh has at most one device per chunk; --devices 99 on the 2-core CPU gets at most the cores
    (with a warning) and, for one chunk, runs on one device. Nothing here compiles the solver."""
    from graspjax.optimize.sharding import usable_cores

    script = tmp_path / "driver.py"
    script.write_text(_DEVICES_DRIVER)

    def run(mode, **env):
        proc = subprocess.run([sys.executable, str(script), str(tmp_path / "out"), mode], capture_output=True,
                              text=True, timeout=600, env=env_for_subprocess(**env))
        assert proc.returncode == 0, proc.stderr[-3000:]
        return json.loads(proc.stdout.strip().splitlines()[-1]), proc.stderr

    got, _ = run("library", XLA_FLAGS="--xla_force_host_platform_device_count=4")
    assert got["steps"] == [[1, "replicas"], [4, "replicas"], [2, "replicas"], [3, "spmd"], [1, "replicas"]]
    got, err = run("cli")
    cores = usable_cores()
    assert got["cpu_devices"] == cores  # not 99
    assert got["steps"] == [[1, "replicas"], [min(cores, 32), "replicas"]]  # 1 chunk: 1 device; 32: every core
    assert f"warning: --devices 99: this CPU has {cores} usable core(s)" in err and f"using {cores}" in err
    assert f"running on 1 of {cores} devices" in err or cores == 1


# --- 2. a deleted chunk file is recomputed; a corrupt one is an error naming the file and the fix


def _store(directory, n_chunks=3):
    return ckpt.ChunkStore(directory, {"config": {"a": 1}, "restarts": 6}, n_chunks)


def test_a_deleted_chunk_file_is_recomputed_with_a_note_and_a_corrupt_one_names_the_fix(tmp_path):
    store = _store(tmp_path / "checkpoint")
    for k in range(2):
        store.save(k, {"x": np.full((2, 3), float(k))})
    (tmp_path / "checkpoint" / "chunk_00001.npz").unlink()  # what troubleshooting.md tells a user to do
    again = _store(tmp_path / "checkpoint")
    with pytest.warns(ckpt.CheckpointNote, match=r"chunk_00001\.npz.*computing them again"):
        loaded = again.load()
    assert sorted(loaded) == [0]  # chunk 1 is pending again, chunk 0 verified and loaded
    assert list(again.chunks) == ["0"]
    again.save(1, {"x": np.ones((2, 3))})  # recomputed: recorded anew
    assert sorted(json.loads(again.manifest_path.read_text())["chunks"]) == ["0", "1"]
    path = tmp_path / "checkpoint" / "chunk_00000.npz"
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match=r"chunk_00000\.npz: chunk file is corrupt.*delete it to have that chunk "
                                              r"recomputed \(graspjax sweep --resume\)"):
        _store(tmp_path / "checkpoint").load()


# --- 3. a binary configuration: one line naming the file --------------------------------------


@pytest.mark.parametrize("cmd", ["sweep", "grasp"])
def test_a_binary_config_is_named_in_one_line(tmp_path, capsys, cmd):
    path = tmp_path / "binary.toml"
    path.write_bytes(b"\xff\xfe\x00\x81[problem]\x00" * 8)
    out = tmp_path / "out"
    argv = [cmd, str(path)] + (["--out", str(out)] if cmd == "sweep" else [])
    assert cli.main(argv) == 2
    line = one_error_line(capsys.readouterr().err)
    assert f"{path}: not a text file" in line and "codec can't decode" not in line
    assert not out.exists()


# --- 4. OS errors: one line naming the flag or file, exit 2, nothing half-written -------------


def test_os_errors_name_the_flag_or_the_file(tmp_path, small, capsys):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a directory")
    for out, needle in (("/proc/graspjax_x", "--out /proc/graspjax_x: cannot create the directory"),
                        (str(blocker / "sub"), f"--out {blocker / 'sub'}: {blocker} is a file, not a directory"),
                        ("", "--out '': expected a directory path")):
        assert cli.main(["sweep", str(small), "--out", out]) == 2
        err = capsys.readouterr().err
        assert needle in one_error_line(err), err
        assert "restarts of" not in err  # refused before the banner, before anything is computed
    assert not pathlib.Path("/proc/graspjax_x").exists() and blocker.read_text() == "not a directory"

    assert cli.main(["mjcf", "--out", "/proc/graspjax_hand.xml"]) == 2
    line = one_error_line(capsys.readouterr().err)
    assert line.startswith("graspjax: error: --out /proc/graspjax_hand.xml: cannot write it") and ".tmp" not in line

    assert cli.main(["grasp", str(tmp_path)]) == 2
    line = one_error_line(capsys.readouterr().err)
    assert f"{tmp_path}: is a directory, not a TOML file" in line and "Errno" not in line


def test_an_atomic_write_names_its_target_not_the_temporary(tmp_path):
    from graspjax.io.files import write_text_atomic

    with pytest.raises(OSError) as exc:
        write_text_atomic("/proc/graspjax_x.txt", "x")
    assert exc.value.filename == "/proc/graspjax_x.txt"
    (tmp_path / "d").mkdir()
    with pytest.raises(OSError) as exc:  # the target is a directory: os.replace fails
        write_text_atomic(tmp_path / "d", "x")
    assert exc.value.filename == str(tmp_path / "d")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d"]  # no temporary left


# --- 5. signals: the first stops within seconds, abandoning the step in flight ----------------


def test_call_stoppable_abandons_a_blocked_step_and_a_second_signal_interrupts_at_once():
    release = threading.Event()

    def blocked():  # stands in for a compilation or chunk that holds XLA for minutes
        release.wait(60)
        return "done"

    try:
        with ckpt.StopOnSignals() as stop:
            assert stop.immediate
            threading.Timer(0.3, os.kill, (os.getpid(), signal.SIGTERM)).start()
            t0 = time.perf_counter()
            with pytest.raises(ckpt.Abandoned):
                ckpt.call_stoppable(blocked, stop)
            assert time.perf_counter() - t0 < 3.0 and stop.exit_code == 143
            assert ckpt.work_in_flight()  # the abandoned step still runs: the CLI ends with os._exit
        with ckpt.StopOnSignals() as stop:  # a step that ignores the flag: the second signal ends the wait
            for delay in (0.2, 0.5):
                threading.Timer(delay, os.kill, (os.getpid(), signal.SIGINT)).start()
            t0 = time.perf_counter()
            with pytest.raises(KeyboardInterrupt):
                ckpt.call_stoppable(blocked, lambda: False)
            assert time.perf_counter() - t0 < 3.0
    finally:
        release.set()
    assert ckpt.call_stoppable(lambda: 7) == 7  # no stop: a plain call in this thread
    with pytest.raises(ZeroDivisionError):
        ckpt.call_stoppable(lambda: 1 / 0, lambda: False)


@pytest.mark.slow
def test_sigterm_during_compilation_stops_at_once_and_a_second_sweep_is_locked_out(tmp_path):
    """Items 5 and 6 with real processes: while one sweep compiles (the default problem: tens of
    seconds on any CPU), a second into the same --out exits 2 naming the first's process; a
    SIGTERM then stops the first within seconds (exit 143), with a resumable checkpoint and a
    summary of zero restarts."""
    out = tmp_path / "out"
    env = env_for_subprocess()
    cmd = [sys.executable, "-m", "graspjax", "sweep", "--restarts", "8", "--chunk", "4", "--no-plots", "--out", str(out)]
    first = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env)
    try:
        for line in first.stderr:
            if "restarts of" in line:
                break
        owner = json.loads((out / OWNER_NAME).read_text())
        assert owner["pid"] == first.pid and owner["command"] == "sweep"
        second = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
        assert second.returncode == 2, second.stderr
        line = one_error_line(second.stderr)
        assert f"in use by graspjax sweep (process {first.pid}" in line and f"kill {first.pid}" in line
        assert first.poll() is None, "the first sweep should still be compiling"
        t0 = time.perf_counter()
        first.send_signal(signal.SIGTERM)
        rest = first.stderr.read()
        first.wait(timeout=120)
        stopped_after = time.perf_counter() - t0
    finally:
        if first.poll() is None:
            first.kill()
    assert first.returncode == 143, rest
    assert stopped_after < 15.0, f"{stopped_after:.1f} s after SIGTERM"  # ~0.5 s on an idle 2-core CPU
    assert "stopped by SIGTERM before the first chunk finished" in rest and "Traceback" not in rest
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is False and summary["restarts"] == 0 and summary["restarts_requested"] == 8
    assert summary["resume"] == f"graspjax sweep --resume {out}"
    manifest = json.loads((out / "checkpoint" / "manifest.json").read_text())
    assert manifest["chunks"] == {} and manifest["n_chunks"] == 2
    assert not (out / OWNER_NAME).exists()  # released


# --- 6. the output directory's lock -----------------------------------------------------------


def test_a_locked_output_directory_is_refused_naming_the_holder(tmp_path, small, capsys):
    out = tmp_path / "out"
    out.mkdir()
    sweep_dir = tmp_path / "done"
    _fake_sweep_dir(sweep_dir)
    with OutputLock(out, "sweep"), OutputLock(sweep_dir, "sweep"):
        assert json.loads((out / OWNER_NAME).read_text())["pid"] == os.getpid()
        for argv in (["sweep", str(small), "--out", str(out)], ["sweep", "--resume", str(out)],
                     ["evaluate", str(sweep_dir)], ["improve", str(sweep_dir)]):
            code = cli.main(argv)
            err = capsys.readouterr().err
            if argv[1] == "--resume":  # no checkpoint there: nothing to resume, said before locking
                assert code == 2 and "no interrupted sweep" in err
                continue
            assert code == 2, argv
            assert f"in use by graspjax sweep (process {os.getpid()}" in one_error_line(err), argv
    assert not (out / OWNER_NAME).exists() and (out / LOCK_NAME).exists()
    (out / OWNER_NAME).write_text(json.dumps({"pid": 1, "command": "sweep"}))  # stale: its process is gone
    with OutputLock(out, "sweep"):
        assert json.loads((out / OWNER_NAME).read_text())["pid"] == os.getpid()


# --- 7. validation gaps -----------------------------------------------------------------------


def test_an_empty_config_says_it_runs_the_default(tmp_path, capsys):
    for text in ("", "# only comments\n\n"):
        path = tmp_path / "empty.toml"
        path.write_text(text)
        assert cli.main(["sweep", str(path), "--print-config"]) == 0
        err = capsys.readouterr().err
        assert f"note: {path} is empty (no tables): running the built-in default" in err


def test_a_missing_synergies_csv_names_the_config_before_the_banner(tmp_path, capsys):
    cfg = tmp_path / "syn.toml"
    cfg.write_text(f"[problem]\nformulation = 'synergy'\n[hand]\nsynergies = '{tmp_path / 'nope.csv'}'\n")
    out = tmp_path / "out"
    assert cli.main(["sweep", str(cfg), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    line = one_error_line(err)
    assert line.startswith(f"graspjax: error: {cfg}: hand.synergies: {tmp_path / 'nope.csv'}: no such file")
    assert "restarts of" not in err and not out.exists()


@pytest.mark.parametrize("argv, hint", [(["sweep", "--restart", "5"], "--restarts"),
                                        (["sweep", "--print-conf"], "--print-config"),
                                        (["--no-compile", "grasp"], "--no-compile-cache"),
                                        (["improve", "d", "--step", "3"], "--steps")])
def test_options_are_never_abbreviated(capsys, argv, hint):
    with pytest.raises(SystemExit) as exc:
        cli.main(argv)
    assert exc.value.code == 2
    line = one_error_line(capsys.readouterr().err)
    assert "unrecognized arguments" in line and f"did you mean {hint}?" in line


# --- 8. the bare command shows a grasp the hand can make --------------------------------------


def test_the_bare_command_shows_a_collision_free_grasp_and_the_reproduction_on_request(capsys):
    assert cli.main(["grasp", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    data = json.loads((DATA / "grasp_cylinder_4cm_collision_free.json").read_text())
    assert rep["builtin"] == "collision-free" and rep["fingertip_radius_m"] == data["fingertip_radius"] > 0
    assert [x for f in rep["fingers"] for x in f["q_rad"]] == data["q"]
    assert all(abs(f["surface_distance_m"]) < _SURFACE_TOL_M and f["within_limits"] for f in rep["fingers"])
    mj = rep["mujoco"]
    assert mj["deepest_link_object_penetration_m"] <= _MJ_PENETRATION_M and \
        mj["deepest_hand_hand_penetration_m"] <= _MJ_PENETRATION_M
    assert rep["metrics"]["force_closure"] and rep["metrics"]["rank_G"] == 6
    assert cli.main(["grasp", "--reproduction", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["builtin"] == "reproduction" and rep["fingertip_radius_m"] == 0.0
    assert rep["mujoco"]["deepest_link_object_penetration_m"] > 0.01  # the thesis-mode grasp: links inside
    assert cli.main([]) == 0
    table = capsys.readouterr().out
    assert "collision-free" in table and "links penetrate" not in table and "a grasp the hand can make" in table
    assert "-0.0 mm" not in table


# --- 9. improve says at once why the sign method cannot move ----------------------------------

# the best grasp of the default sweep (32 restarts, seed 0, 2-core CPU): its index q2 is 8.7 mrad
# from its limit, and the sign method of Alg. 2 stopped there at its first step after 30 s
NEAR_LIMIT_BEST = {
    "restart": 0,
    "p_world_contact_m": [[-0.01935334214925411, -0.016718569622316902, 0.005044615709239322],
                          [0.004987688297115518, -0.029076089887888394, -0.01936809142509444],
                          [0.012112750009555263, 0.008333706279841284, 0.01591481345181337],
                          [0.0127713614815828, 0.029485041501775992, 0.015391306829075406],
                          [-0.010485848241270202, 0.06253153725278685, -0.01703076588592101]],
    "wrist": [0.037796938466702686, 0.027106876862175666, -0.18155089217612386, -0.13319218400570537,
              -0.21453732488288155, -3.436373271406737],
}


def _fake_sweep_dir(d: pathlib.Path, best=None):
    """summary.json and grasps.npz as a complete default sweep writes them (one restart)."""
    d.mkdir(parents=True, exist_ok=True)
    path = savez_atomic(d / "grasps.npz", q=np.zeros((1, 15)), wrist=np.zeros((1, 6)), feasible=np.ones(1, bool),
                        objective=np.ones(1))
    write_json_atomic(d / "summary.json", {"config": config_to_dict(SweepConfig()), "complete": True,
                                           "best": NEAR_LIMIT_BEST if best is None else best,
                                           "files": {"grasps.npz": file_digest(path)}})


def test_improve_says_at_once_that_a_grasp_at_a_joint_limit_stops_the_sign_method(tmp_path, monkeypatch, capsys):
    d = tmp_path / "sweep_out"
    _fake_sweep_dir(d)
    calls = []

    def fake_improve(hand, obj, p0, *, method, **kw):  # the 30 s compilation is not what this tests
        calls.append((method, time.perf_counter()))
        return _stub(p0, method)

    monkeypatch.setattr(cli.outputs, "improve", fake_improve)
    t0 = time.perf_counter()
    assert cli.main(["improve", str(d)]) == 0
    err = capsys.readouterr().err
    assert calls[0][0] == "line_search" and calls[0][1] - t0 < 20.0
    assert "index q2 is 8.7 mrad from its limit" in err and "the sign method would stop at its first step" in err
    assert json.loads((d / "improve.json").read_text())["method"] == "line_search"
    assert cli.main(["improve", str(d), "--method", "sign"]) == 0  # asked for: run, with the warning
    assert calls[1][0] == "sign" and "the sign method may stop at its first step" in capsys.readouterr().err


def _stub(p0, method):
    from graspjax.optimize.improvement import SGIResult

    hist = {k: np.array([1.0]) for k in ("z", "F", "inv_M", "Q")}
    fields = SGIResult._fields
    kw = dict(method=method, p=p0, q=np.zeros(15), iterations=0, history=hist, log_m_ref=0.0)
    kw.update({"status": 5} if "status" in fields else {"stop_reason": "joint limit"})
    return SGIResult(**kw)


@pytest.mark.slow
def test_improve_moves_the_default_sweeps_best_grasp(tmp_path, capsys):
    """The real SGI from the grasp the sign method could not move: line search takes steps."""
    d = tmp_path / "sweep_out"
    _fake_sweep_dir(d)
    assert cli.main(["improve", str(d)]) == 0
    rep = json.loads((d / "improve.json").read_text())
    assert rep["method"] == "line_search" and rep["iterations"] >= 1, rep["stop_reason"]
    z = np.asarray(rep["history"]["z"])
    assert z[-1] < z[0]


# --- 10. the convergence plot shows what the result is ----------------------------------------


def test_the_convergence_plot_ends_at_the_result_and_shows_the_objective(tmp_path, monkeypatch):
    from graspjax.io import plots

    figures = []
    monkeypatch.setattr(plots, "savefig_atomic", lambda fig, path, **kw: figures.append(fig) or path)
    T = 50
    it = np.arange(T, dtype=float)
    F = np.stack([1.2 + 0.3 * np.exp(-it / 10), 1.3 + 0.2 * np.exp(-it / 8)])
    viol = np.stack([1e-1 * np.exp(-it / 20), 1e-1 * np.exp(-it / 25)])
    F[1, 40:] = viol[1, 40:] = np.nan  # restart 1 stopped at iteration 40
    hist = {"objective": F.copy(), "F": F, "violation": viol}  # z = F: only the force term weighted
    final = {"objective": np.array([1.118, 1.13]), "F": np.array([1.118, 1.13]), "violation": np.array([2e-15, 0.0])}
    plots.plot_convergence(tmp_path / "c.png", hist, components=("F",), best=0, feasibility_tol=1e-7, final=final)
    top, bottom = figures[-1].axes
    best_violation = [ln for ln in bottom.get_lines() if ln.get_linestyle() == "--"][0]
    x, y = best_violation.get_data()
    assert x[-1] == T and y[-1] == pytest.approx(2e-15)  # the polish's result, after the last iteration
    labels = [ln.get_label() for ln in top.get_lines()]
    assert "z (objective) = F" in labels
    z_line = [ln for ln in top.get_lines() if ln.get_label().startswith("z (objective)")][0]
    f_line = [ln for ln in top.get_lines() if ln.get_label() == "F [N]"][0]
    assert z_line.get_linewidth() > 2 * f_line.get_linewidth() and z_line.get_zorder() < f_line.get_zorder()
    # without the final values, the plotted history ends before the polish, as before
    plots.plot_convergence(tmp_path / "c.png", hist, components=("F",), best=0, feasibility_tol=1e-7)
    x, y = [ln for ln in figures[-1].axes[1].get_lines() if ln.get_linestyle() == "--"][0].get_data()
    assert np.nanmin(y) > 1e-3


# --- 11. the default output directory is ignored ----------------------------------------------


def test_the_default_output_directory_is_git_ignored():
    patterns = [ln.strip() for ln in (ROOT / ".gitignore").read_text().splitlines()]
    assert "sweep_out/" in patterns
    if shutil.which("git") and (ROOT / ".git").exists():
        proc = subprocess.run(["git", "check-ignore", "-q", "sweep_out/summary.json"], cwd=ROOT)
        assert proc.returncode == 0
