"""``graspjax evaluate DIR``: the physics test of a sweep's grasps (six pushes in C MuJoCo) on the
success path, checked against the arrays it writes and the sweep's own files; and the command
line's contract for a bug: exit 1 with one line on stderr (``--debug`` shows the traceback).

The sweep is the CLI's default one with 6 restarts, seed 0: the batch shape of
tests/test_grasp_optimization.py's sweep (6 restarts, seed 3), so both files, which share one
pytest-xdist group (tests/conftest.py), run one compiled program. Seed 0 gives 6 analytically
feasible grasps of 6 on the 2-core CPU (2026-12-24; seed 3 gave 3, too few for the constructed
population below, which needs 4).
"""
import contextlib
import io
import json
import shutil
import sys

import numpy as np
import pytest

import graspjax.cli.app
from graspjax import cli
from graspjax.io.config import config_from_dict
from graspjax.optimize.problem import build_problem
from graspjax.verify import physics

_SWEEP = ["sweep", "--restarts", "6", "--seed", "0"]  # 6 of 6 feasible on the 2-core CPU (module docstring)
_PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
_RTOL_JSON = 1e-12  # rates and statistics in summary.json against the same ones from physics.npz
_NPZ_FIELDS = {"restarts": (), "displacement": (6,), "rotation": (6,), "direction_ok": (6,), "success": (),
               "squeeze_displacement": (), "initial_penetration": (), "squeeze_penetration": (), "max_speed": (6,),
               "unstable": ()}  # per grasp: the trailing shape


def _evaluate_module():
    """The module that holds ``graspjax evaluate`` (its names are patched there)."""
    return sys.modules[graspjax.cli.app._cmd_evaluate.__module__]


@pytest.fixture(scope="module")
def sweep_dir(tmp_path_factory):
    """The default sweep's output directory, as the sweep left it (copied before each evaluate)."""
    d = tmp_path_factory.mktemp("sweep") / "out"
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        assert cli.main([*_SWEEP, "--out", str(d)]) == 0
    return d


def _constructed_outcomes(d, monkeypatch):
    """A mixed population of known outcomes (the default sweep's grasps all hold and all pass the
    MJX check): the real simulation's report with every grasp held except the best-ranked one,
    made unstable, and the second best, dropped in the -y push only; the third best failing the
    MJX check, the others passing it; best_k = 2 in the summary's configuration. Returns the
    contact_passed array and what the physics section must then say."""
    summary = json.loads((d / "summary.json").read_text())
    summary["config"]["physics"]["best_k"] = 2
    (d / "summary.json").write_text(json.dumps(summary))
    g = dict(np.load(d / "grasps.npz"))
    selected = np.flatnonzero(np.asarray(g.get("feasible_analytic", g["feasible"]), bool))
    assert selected.size >= 4, "the default sweep's 6 restarts have fewer than 4 analytically feasible grasps"
    order = np.argsort(g["objective"][selected], kind="stable")
    unstable, dropped, mjx_fail = order[:3]
    passed = np.asarray(g["contact_passed"], bool).copy()
    passed[selected] = True
    passed[selected[mjx_fail]] = False
    module = _evaluate_module()
    load, simulate = module.load_sweep_outputs, physics.validate_grasps

    def load_with_an_mjx_failure(path):
        summary_, grasps_ = load(path)
        return summary_, {**grasps_, "contact_passed": passed}

    def simulate_mixed(*args, **kwargs):
        rep = simulate(*args, **kwargs)
        ok, un = np.ones_like(rep.direction_ok), np.zeros_like(rep.unstable)
        ok[unstable], un[unstable] = False, True
        ok[dropped, physics.DIRECTIONS.index("-y")] = False
        return rep._replace(direction_ok=ok, success=ok.all(axis=1), unstable=un)

    monkeypatch.setattr(module, "load_sweep_outputs", load_with_an_mjx_failure)
    monkeypatch.setattr(physics, "validate_grasps", simulate_mixed)
    n = selected.size
    return passed, {"grasps": n, "success": n - 2, "outcomes": {"held": n - 2, "dropped": 1, "unstable": 1},
                    "failures_per_direction": {d_: 2 if d_ == "-y" else 1 for d_ in physics.DIRECTIONS},
                    "best_k": {"k": 2, "success": 0, "success_rate": 0.0, "mjx_and_physics_success": 0,
                               "mjx_and_physics_rate": 0.0},
                    "mjx_pass": n - 1, "mjx_and_physics_pass": n - 3}


@pytest.fixture(scope="module", params=["simulated", "constructed"])
def evaluated(request, sweep_dir, tmp_path_factory):
    """``graspjax evaluate`` of a copy of the default sweep (its exit code, stdout, stderr) and
    what it wrote: as simulated, and with constructed mixed outcomes (:func:`_constructed_outcomes`)."""
    d = tmp_path_factory.mktemp(request.param) / "out"
    shutil.copytree(sweep_dir, d)
    # evaluate renders the MuJoCo scene where the sweep left no render: remove it to take that path
    (d / "best_mujoco.png").unlink(missing_ok=True)
    out, err = io.StringIO(), io.StringIO()
    with pytest.MonkeyPatch.context() as mp:
        expected = None
        if request.param == "constructed":
            passed, expected = _constructed_outcomes(d, mp)
        before = json.loads((d / "summary.json").read_text())
        grasps = dict(np.load(d / "grasps.npz"))
        if expected is not None:
            grasps["contact_passed"] = passed
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = cli.main(["evaluate", str(d)])
    return {"case": request.param, "dir": d, "code": code, "out": out.getvalue(), "err": err.getvalue(),
            "before": before, "grasps": grasps, "expected": expected,
            "after": json.loads((d / "summary.json").read_text()), "npz": dict(np.load(d / "physics.npz"))}


def test_evaluate_exits_0_and_adds_only_the_physics_section(evaluated):
    assert evaluated["code"] == 0, evaluated["err"]
    before, after = evaluated["before"], evaluated["after"]
    assert "physics" not in before and "physics" in after
    assert {k: v for k, v in after.items() if k != "physics"} == before  # the sweep's fields untouched


def test_physics_npz_holds_every_simulated_grasp(evaluated):
    g, npz = evaluated["grasps"], evaluated["npz"]
    feasible = np.asarray(g.get("feasible_analytic", g["feasible"]), bool)
    selected = np.flatnonzero(feasible)
    assert selected.size >= 1, "no analytically feasible grasp in the default sweep's 6 restarts"
    assert set(npz) == set(_NPZ_FIELDS) | {"directions"}
    n = selected.size
    for name, trailing in _NPZ_FIELDS.items():
        assert npz[name].shape == (n, *trailing), name
    np.testing.assert_array_equal(npz["restarts"], selected)  # the analytically feasible restarts, in order
    assert tuple(npz["directions"]) == physics.DIRECTIONS
    for name in ("direction_ok", "success", "unstable"):
        assert npz[name].dtype == bool, name
    np.testing.assert_array_equal(npz["success"], npz["direction_ok"].all(axis=1))  # held in all six pushes
    assert not np.any(npz["success"] & npz["unstable"])
    if evaluated["case"] == "simulated":
        # the success rule, recomputed from the recorded motions and the configuration's thresholds
        params = config_from_dict(evaluated["before"]["config"]).physics
        ok = (npz["displacement"] < params.max_displacement) & (npz["rotation"] < params.max_rotation) \
            & ~npz["unstable"][:, None]
        np.testing.assert_array_equal(npz["direction_ok"], ok)
    for name in ("displacement", "rotation", "squeeze_displacement", "initial_penetration", "squeeze_penetration",
                 "max_speed"):
        assert np.all(npz[name][~npz["unstable"]] >= 0), name


def test_the_physics_section_counts_add_up(evaluated):
    g, npz, phys = evaluated["grasps"], evaluated["npz"], evaluated["after"]["physics"]
    n = npz["success"].size
    success, unstable = npz["success"], npz["unstable"]
    assert phys["grasps"] == n
    assert phys["restarts"] == npz["restarts"].tolist()
    assert phys["selection"] == "analytically feasible restarts"
    assert phys["success"] == int(success.sum())
    out = phys["outcomes"]
    assert out == {"held": int(success.sum()), "dropped": int((~success & ~unstable).sum()),
                   "unstable": int(unstable.sum())}
    assert out["held"] + out["dropped"] + out["unstable"] == n  # each grasp in exactly one outcome
    assert phys["success_rate"] == pytest.approx(success.mean(), rel=_RTOL_JSON)
    assert phys["failures_per_direction"] == {d: int((~npz["direction_ok"][:, k]).sum())
                                              for k, d in enumerate(physics.DIRECTIONS)}
    assert phys["displacement_m"]["max"] == pytest.approx(float(npz["displacement"].max()), rel=_RTOL_JSON)
    assert phys["penetration_m"]["initial_max"] == pytest.approx(float(npz["initial_penetration"].max()), rel=_RTOL_JSON)
    # the k best grasps by objective (ties in restart order)
    params = config_from_dict(evaluated["before"]["config"]).physics
    k = min(params.best_k, n)
    best = np.argsort(g["objective"][npz["restarts"]], kind="stable")[:k]
    assert phys["best_k"]["k"] == k
    assert phys["best_k"]["success"] == int(success[best].sum())
    assert phys["best_k"]["success_rate"] == pytest.approx(success[best].mean(), rel=_RTOL_JSON)
    # the MJX contact check of the sweep, joined with the physics test per grasp
    mjx_ok = np.asarray(g["contact_passed"], bool)[npz["restarts"]]
    assert phys["mjx_pass"] == int(mjx_ok.sum())
    assert phys["mjx_and_physics_pass"] == int((mjx_ok & success).sum())
    assert phys["mjx_and_physics_rate"] == pytest.approx((mjx_ok & success).mean(), rel=_RTOL_JSON)
    assert phys["best_k"]["mjx_and_physics_success"] == int((mjx_ok & success)[best].sum())


def test_mixed_outcomes_are_counted_as_constructed(evaluated):
    """With one unstable, one dropped and one MJX-failing grasp among the three best (best_k = 2),
    the section says exactly that."""
    if evaluated["case"] != "constructed":
        pytest.skip("the simulated population: every grasp held (checked for consistency above)")
    phys = evaluated["after"]["physics"]
    for key, value in evaluated["expected"].items():
        assert phys[key] == value, key


def test_evaluate_reports_what_it_wrote(evaluated):
    """The printed summary has the file's numbers; the render is there or its absence is said."""
    phys, out, d = evaluated["after"]["physics"], evaluated["out"], evaluated["dir"]
    assert (f"physics validation: {phys['success']} of {phys['grasps']} grasps hold in all six pushes" in out)
    assert f"{phys['outcomes']['dropped']} dropped, {phys['outcomes']['unstable']} unstable" in out
    assert f"wrote {d / 'summary.json'}, {d / 'physics.npz'}" in out
    png = d / "best_mujoco.png"
    if png.exists():
        assert "rendered with MUJOCO_GL=" in out
        assert png.read_bytes()[:8] == _PNG_MAGIC
    else:  # no GL backend here: the render is skipped with a line that says so, never an error
        assert "MuJoCo off-screen rendering skipped (no GL backend available" in out
    assert f"simulating {phys['grasps']} grasps x 6 pushes in C MuJoCo" in evaluated["err"]


@pytest.mark.parametrize("exc", [RuntimeError("simulated bug\nsecond line of its message"), KeyError("best")])
def test_a_bug_exits_1_with_one_line(tmp_path, capsys, monkeypatch, exc):
    """An exception that is not bad input (a bug) gives exit status 1 and one line naming it on
    stderr, no traceback; with --debug it propagates."""
    def broken(*args, **kwargs):
        raise exc

    monkeypatch.setattr(_evaluate_module(), "load_sweep_outputs", broken)
    assert cli.main(["evaluate", str(tmp_path)]) == 1
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    first = str(exc).splitlines()[0]
    assert lines[0] == (f"graspjax: internal error: {type(exc).__name__}: {first} "
                        "(please report it; --debug shows the traceback)")
    assert "Traceback" not in captured.err and captured.out == ""
    with pytest.raises(type(exc)):
        cli.main(["--debug", "evaluate", str(tmp_path)])


def test_bad_input_exits_2_not_1(tmp_path, capsys):
    """The other side of the line: a directory that holds no sweep is bad input (2)."""
    assert cli.main(["evaluate", str(tmp_path)]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("graspjax: error: ")


@pytest.fixture(scope="module")
def validated(sweep_dir, tmp_path_factory):
    """``graspjax sweep --validate`` with the same arguments as ``sweep_dir``: (dir, stdout, stderr)."""
    d = tmp_path_factory.mktemp("validated") / "out"
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        assert cli.main([*_SWEEP, "--out", str(d), "--validate", "--engine", "c", "--no-plots"]) == 0, err.getvalue()
    return d, out.getvalue(), err.getvalue()


def test_sweep_validate_simulates_every_feasible_grasp_as_evaluate_does(sweep_dir, validated):
    """The sweep's arrays are those of the same sweep without --validate; the physics test ran on
    exactly the feasible (MJX-clean) restarts, and its per-restart outcome and motions are those of
    the C validator called directly on the same postures; the best grasp is the best-ranked among
    those that held."""
    d, out, err = validated
    plain, g = dict(np.load(sweep_dir / "grasps.npz")), dict(np.load(d / "grasps.npz"))
    added = {"physics_outcome", "physics_outcome_names", "physics_outcome_codes", "physics_displacement",
             "physics_rotation"}
    assert set(g) == set(plain) | added
    for k in plain:  # the same sweep (the solve is deterministic): every array equal, NaN padding included
        np.testing.assert_array_equal(g[k], plain[k], err_msg=k)
    feasible = np.asarray(g["feasible"], bool)
    assert feasible.sum() >= 1
    oc = g["physics_outcome"]
    names = dict(zip(g["physics_outcome_codes"].tolist(), g["physics_outcome_names"].tolist()))
    assert names == {-1: "not_simulated", 0: "dropped", 1: "held", 2: "unstable"}
    np.testing.assert_array_equal(oc == -1, ~feasible)  # simulated = feasible, nothing else
    assert np.all(np.isnan(g["physics_displacement"][~feasible])) and np.all(np.isfinite(g["physics_displacement"][feasible]))
    summary = json.loads((d / "summary.json").read_text())
    cfg = config_from_dict(summary["config"])
    prob = build_problem(cfg)
    idx = np.flatnonzero(feasible)
    rep = physics.validate_grasps(prob.hand, prob.obj, cfg.object.mass, g["q"][idx], g["wrist"][idx], cfg.physics,
                                  p_world_contact=g["p_world_contact"][idx], R_world_contact=g["R_world_contact"][idx])
    np.testing.assert_array_equal(oc[idx] == 1, rep.success)
    np.testing.assert_array_equal(oc[idx] == 2, rep.unstable)
    np.testing.assert_allclose(g["physics_displacement"][idx], rep.displacement, rtol=0, atol=1e-12)
    np.testing.assert_allclose(g["physics_rotation"][idx], rep.rotation, rtol=0, atol=1e-12)
    # best: lowest objective among held and resisting, then held, then resisting, then the rest
    key = [(oc[i] != 1, g["unresisted"][i] > 0, g["objective"][i], i) for i in idx]
    best = min(key)[3]
    assert summary["best"]["restart"] == best and summary["best"]["physics_outcome"] == names[int(oc[best])]
    phys = summary["physics"]
    held = int(np.sum(oc == 1))
    assert phys["grasps"] == idx.size == phys["validated_grasps_per_s"]["grasps"]
    assert sum(phys["outcomes"].values()) == idx.size and phys["outcomes"]["held"] == held
    assert phys["engine"] == "c" and phys["holding_grasps_per_s_end_to_end"]["held"] == held
    assert phys["validated_grasps_per_s"]["value"] == pytest.approx(idx.size / phys["validated_grasps_per_s"]["wall_s"])
    assert summary["timings_s"]["physics_s"] == pytest.approx(phys["validated_grasps_per_s"]["wall_s"])
    assert f"{held} of {idx.size} simulated hold" in out and "validated grasps/s (physics step)" in out
    assert "physics test (c): 100 % of" in err  # the progress bar's last line


def test_sweep_validate_bad_engine_exits_2(capsys):
    with pytest.raises(SystemExit) as exc:  # argparse's one-line error, before anything runs
        cli.main(["sweep", "--validate", "--engine", "gpu"])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--engine" in err[0] and "'gpu'" in err[0]
