"""Sweep configurations: every shipped file validates; bad files fail with file, key and reason."""
import pathlib
import subprocess
import sys

import pytest

from graspjax.io.config import SweepConfig, config_from_dict, config_to_dict, load_config
from graspjax.io.config_checks import ConfigError

CONFIGS = pathlib.Path(__file__).parents[1] / "configs"


def test_every_shipped_config_validates():
    files = sorted(CONFIGS.glob("*.toml"))
    assert len(files) >= 7
    for f in files:
        cfg = load_config(f)
        assert isinstance(cfg, SweepConfig)


def test_default_file_is_the_builtin_default():
    assert load_config(CONFIGS / "default.toml") == SweepConfig() == load_config(None)


def test_auto_penalty_by_problem_class():
    """[solver] penalty = "auto" (the default): 3 for 4a, 4b and bilevel without pushes, 10 with pushes
    or synergies; a number is used as it is and reaches the solver's settings."""
    from graspjax.io.config import initial_penalty
    from graspjax.optimize.solve import settings_from_config

    assert SweepConfig().solver.penalty == "auto"
    assert initial_penalty(SweepConfig()) == 3.0
    for name in ("ch4a_surface_cylinder_4cm", "ch4b_joint_cylinder_6cm", "ch6_task_cylinder_4cm", "bilevel_cylinder_4cm"):
        assert initial_penalty(load_config(CONFIGS / f"{name}.toml")) == 3.0, name
    for name in ("sphere_4cm_push", "ch5_synergy_cylinder_6cm", "ch6_task_synergy_cylinder_4cm"):
        assert initial_penalty(load_config(CONFIGS / f"{name}.toml")) == 10.0, name
    assert initial_penalty(SweepConfig().replace(objective={"disturbance": 0.5})) == 10.0
    cfg = SweepConfig().replace(solver={"penalty": 7})
    assert cfg.solver.penalty == 7.0 and initial_penalty(cfg) == 7.0
    assert settings_from_config(cfg).penalty == 7.0
    assert settings_from_config(SweepConfig()).penalty == 3.0


def test_round_trip():
    cfg = load_config(CONFIGS / "ch6_task_cylinder_4cm.toml")
    assert config_from_dict(config_to_dict(cfg)) == cfg
    assert cfg.task.force_directions == ((0.0, 0.0, 0.0, 0.0, 1.0, 0.0),)


@pytest.mark.parametrize(
    "text, match",
    [
        ("[problem]\nformulation = 'magic'\n", r"bad\.toml: problem\.formulation: must be one of"),
        ("[problem]\nspeed = 3\n", r"bad\.toml: unknown key problem\.speed"),
        ("[oops]\nx = 1\n", r"bad\.toml: unknown table \[oops\]"),
        ("[object]\nradius = 'big'\n", r"bad\.toml: object\.radius: expected a number, got str"),
        ("[object]\nradius = -0.01\n", r"bad\.toml: object\.radius: must be > 0"),
        ("[object]\nposition = [0, 0]\n", r"bad\.toml: object\.position: expected 3 numbers, got 2"),
        ("[sweep]\nrestarts = 2.5\n", r"bad\.toml: sweep\.restarts: expected an integer, got float"),
        ("[problem]\nnon_penetration = 1\n", r"bad\.toml: problem\.non_penetration: expected true or false"),
        ("[hand]\nfingertip_radius = 0.0\n", r"bad\.toml: hand\.fingertip_radius: non-penetration needs a fingertip sphere"),
        ("[objective]\ntask = 1.0\n", r"bad\.toml: objective\.task: is positive but \[task\] has no directions"),
        ("[task]\nforce_directions = [[0, 0, 0, 0, 1]]\nforce_weights = [1]\nforce_signs = [1]\n",
         r"bad\.toml: task\.force_directions\[0\]: expected a list of 6 numbers"),
        ("[task]\nforce_directions = [[0, 0, 0, 0, 1, 0]]\nforce_weights = [1]\nforce_signs = [2]\n",
         r"bad\.toml: task\.force_signs: entries must be \+1 or -1"),
        ("[problem]\nformulation = 'surface'\n[object]\ntype = 'box'\n", r"bad\.toml: object\.type: formulation 'surface' needs"),
        ("not toml ==", r"bad\.toml: not valid TOML"),
        ("[problem]\nclearance = 'exact'\n", r"bad\.toml: problem\.clearance: must be one of analytic, mjx"),
        ("[problem]\nclearance = 'mjx'\nnon_penetration = false\n[hand]\nfingertip_radius = 0.0\n",
         r"bad\.toml: problem\.clearance: 'mjx' is a non-penetration model"),
        ("[solver]\nlanes = -4\n", r"bad\.toml: solver\.lanes: must be between 0"),
        ("[solver]\npenalty = 'fast'\n", r"bad\.toml: solver\.penalty: expected \"auto\" or a number, got the string 'fast'"),
        ("[solver]\npenalty = 0.0\n", r"bad\.toml: solver\.penalty: must be \"auto\" or a number > 0"),
        ("[solver]\npenalty = true\n", r"bad\.toml: solver\.penalty: expected a number, got bool"),
        ("[solver]\nstall_window = -1\n", r"bad\.toml: solver\.stall_window: must be >= 0"),
        ("[solver]\nstall_rtol = -1e-7\n", r"bad\.toml: solver\.stall_rtol: must be a finite number >= 0"),
        ("[objective]\ndisturbance = -1.0\n", r"bad\.toml: objective\.disturbance: weights must be >= 0"),
        ("[objective]\ndisturbance = 1.0\ndisturbance_accel = 0.0\n", r"bad\.toml: objective\.disturbance_accel: must be > 0"),
        ("[problem]\nformulation = 'bilevel'\nnon_penetration = false\n[objective]\ndisturbance = 1.0\n"
         "[hand]\nfingertip_radius = 0.0\n", r"bad\.toml: objective\.disturbance: is not available for the bilevel"),
        # 3 x 16 mm of finger succession do not fit on a 40 mm sphere (no grasp exists), 30 mm would
        ("[object]\ntype = 'sphere'\nradius = 0.02\n", r"bad\.toml: constraints\.finger_gap: the finger succession"),
    ],
)
def test_bad_values_name_file_key_and_reason(tmp_path, text, match):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=match):
        load_config(path)


def test_missing_file():
    with pytest.raises(ConfigError, match="no such file"):
        load_config("/nonexistent/sweep.toml")


def test_cli_config_error_exits_2_with_one_line(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("[solver]\nouter_iterations = 0\n")
    out = subprocess.run([sys.executable, "-m", "graspjax", "sweep", str(path), "--out", str(tmp_path / "o")],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "solver.outer_iterations: must be >= 1" in lines[0], out.stderr
    assert not (tmp_path / "o").exists()
    out = subprocess.run([sys.executable, "-m", "graspjax", "sweep", "--restarts", "0"], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 2 and "--restarts must be >= 1" in out.stderr and len(out.stderr.strip().splitlines()) == 1
    from graspjax import cli

    assert cli.main(["sweep", "--lanes", "-1", "--out", str(tmp_path / "o")]) == 2
    assert not (tmp_path / "o").exists()


def test_a_binary_or_unreadable_file_is_a_config_error_naming_it(tmp_path):
    """Issue 40: a non-UTF-8 file raised UnicodeDecodeError ("'utf-8' codec can't decode byte ...")
    with no file name; /proc/self/mem is a file whose read fails (EIO)."""
    path = tmp_path / "binary.toml"
    path.write_bytes(b"\xff\xfe\x00\x81[problem]\n")
    with pytest.raises(ConfigError, match=r"binary\.toml: not a text file \(byte 0 is not UTF-8"):
        load_config(path)
    with pytest.raises(ConfigError, match=r"^/proc/self/mem: unreadable"):
        load_config("/proc/self/mem")


@pytest.mark.parametrize("position", [[5.0, 0.0, 0.0], [0.0, 0.0, 150.0], [-1.5, 1.5, 0.5]])
def test_an_object_far_from_the_hand_is_rejected_by_the_sweep_as_by_grasp(tmp_path, capsys, position):
    """Issue 40: `graspjax grasp` rejected an object 5 m away, `graspjax sweep` ran it (its free
    wrist follows the object); both name object.position now."""
    path = tmp_path / "far.toml"
    path.write_text(f"[object]\nposition = {position}\n")
    with pytest.raises(ConfigError, match=r"far\.toml: object\.position: out of the hand's reach: the object is .* m "
                                          r"from the world origin"):
        load_config(path)
    from graspjax import cli

    assert cli.main(["sweep", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "object.position: out of the hand's reach" in err and not (tmp_path / "o").exists()
    near = tmp_path / "near.toml"
    near.write_text("[object]\nposition = [0.3, -0.2, 0.5]\n")  # anywhere near the origin is fine
    assert load_config(near).object.position == (0.3, -0.2, 0.5)
