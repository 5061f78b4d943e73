"""Bad input at every entry point (issue 7): one clear message naming the source, the field and
the reason; the CLI exits 2 in one line without a traceback (``--debug`` shows it) and writes
nothing. Host-side only: nothing here compiles a solver."""
import numpy as np
import pytest

import graspjax as gj
import graspjax.cli.compile_cache
import graspjax.cli.grasp
import graspjax.cli.sweep
from graspjax import cli
from graspjax.io.config import load_config
from graspjax.io.config_checks import ConfigError

THESIS = dict(problem={"non_penetration": False}, hand={"fingertip_radius": 0.0})

# tolerances
_REACH_TOL_M = 1e-12  # [m] a contact's distance from its finger base against finger_reach, up to rounding


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: gj.sweep(gj.SweepConfig(), chunk=0), r"^chunk: must be >= 1"),
        (lambda: gj.sweep(gj.SweepConfig(), restarts=2.5), r"^restarts: expected an integer, got float"),
        (lambda: gj.sweep("configs/default.toml"), r"^config: expected a SweepConfig"),
        (lambda: gj.sweep(gj.SweepConfig(), history="yes"), r"^history: expected True or False"),
        (lambda: gj.sweep(gj.SweepConfig(), stop=3), r"^stop: expected a callable"),
        (lambda: gj.sweep(gj.SweepConfig(), restarts=0), r"replace\(\): sweep\.restarts: must be between 1 and"),
        (lambda: gj.solve_gfo(np.full((6, 15), np.nan), np.zeros(6), 0.8), r"^G: contains NaN or inf"),
        (lambda: gj.solve_gfo(np.ones((6, 15)), np.zeros(6), 0.0), r"^mu: must be > 0"),
        (lambda: gj.solve_gfo(np.ones((6, 14)), np.zeros(6), 0.5), r"^G: expected \(\.\.\., 6, 3 nc\)"),
        (lambda: gj.cylinder(-0.02, 0.15), r"^radius: must be > 0"),
        (lambda: gj.sphere(0.02, mass=0.0), r"^mass: must be > 0"),
        (lambda: gj.box([0.02, 0.0, 0.02]), r"^half_extents: must be > 0"),
        (lambda: gj.ellipsoid([0.02, np.inf, 0.02]), r"^semi_axes: contains NaN or inf"),
        (lambda: gj.cylinder(0.02, 0.15, position=[0.0, 0.0]), r"^position: expected shape \(3,\)"),
        (lambda: gj.dlr_hit2(0.5), r"^fingertip_radius: must be smaller than the fingers"),
        (lambda: gj.fingertip_positions(gj.dlr_hit2(), np.zeros(14), np.zeros(6)), r"^q: expected shape"),
        (lambda: gj.task_compatibility(np.eye(6, 15), np.zeros((1, 6)), [1.0], [1.0], np.zeros((0, 6)), [], []),
         r"force_directions"),
        (lambda: gj.task_compatibility(np.eye(6, 15), np.eye(1, 6), [-1.0], [1.0], np.zeros((0, 6)), [], []),
         r"^force_weights: must be >= 0"),
    ],
)
def test_library_rejects_bad_input_by_name(call, match):
    with pytest.raises(ValueError, match=match):
        call()


BAD_CONFIGS = [
    ("[object]\nradius = 5.0\n", "object.radius: the cylinder is out of the hand's reach"),
    ("[object]\ntype = 'box'\nhalf_extents = [0.5, 0.5, 0.5]\n", "object.half_extents: the box is out of the hand's reach"),
    ("[sweep]\nstandoff = [0.5, 0.6]\n", "sweep.standoff: every start puts the object's surface"),
    ("[sweep]\nreach = [0.6, 0.7]\n", "sweep.reach: every start puts the object's centre"),
    ("[objective]\nforce = -1.0\n", "objective.force: weights must be >= 0"),
    ("[task]\nforce_directions = [[0, 0, 0, 0, 0, 0]]\nforce_weights = [1]\nforce_signs = [1]\n",
     "task.force_directions: directions must be non-zero"),
    ("[task]\nforce_directions = [[0, 0, 0, 0, 1, 0]]\nforce_weights = [-1]\nforce_signs = [1]\n",
     "task.force_weights: must be >= 0"),
    ("[contact]\nmu = 0.0\n", "contact.mu: must be > 0"),
    ("[contact]\nmu = 1e9\n", "contact.mu: must be > 0 and <= 1000"),
    ("[object]\nmass = 0.0\n", "object.mass: must be > 0"),
    ("[object]\nmass = 1e300\n", "object.mass: the weight"),
    ("[object]\nheight = nan\n", "object.height: must be finite"),
    ("[hand]\nfingertip_radius = 10.0\n", "hand.fingertip_radius: must be smaller than the fingers"),
    ("[sweep]\nrestarts = 100000000\n", "sweep.restarts: must be between 1 and 10,000,000"),
    ("[sweep]\nseed = 99999999999999999999999999999999\n[object]\nradius = 1" + "0" * 400 + "\n",
     "object.radius: too large"),
    ("[solver]\nouter_iterations = 1000\ninner_iterations = 10000\n", "solver.inner_iterations: outer_iterations ×"),
    ("[solver]\npolish_steps = -1\n", "solver.polish_steps: must be between 0"),
    ("[solver]\nhandoff_violation = 1e-3\npolish_steps = 0\n", "solver.handoff_violation: needs polish_steps > 0"),
    ("[problem]\nformulation = 'joint'\nlabel = 3\n", "problem.label: expected a string, got int"),
    ("[sweep]\ncolour = 'red'\n", "unknown key sweep.colour"),
]


@pytest.mark.parametrize("text, needle", BAD_CONFIGS)
def test_bad_configs_exit_2_naming_file_and_field_and_write_nothing(tmp_path, capsys, text, needle):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match="^" + str(path).replace(".", r"\.") + ": "):
        load_config(path)
    out = tmp_path / "out"
    assert cli.main(["sweep", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"graspjax: error: {path}: ") and needle in err, err
    assert "Traceback" not in err and not out.exists()


def test_debug_shows_the_traceback(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("[contact]\nmu = -1.0\n")
    with pytest.raises(ConfigError, match="contact.mu"):
        cli.main(["--debug", "sweep", str(path)])


def test_shipped_configs_are_within_reach():
    import pathlib

    for f in sorted((pathlib.Path(__file__).parents[1] / "configs").glob("*.toml")):
        load_config(f)  # raises if the reach test rejected a real experiment


def test_reach_bound_is_conservative(rng):
    """No posture within the limits puts a contact farther from its base than finger_reach says,
    or the thumb's and another finger's contacts farther apart than largest_span."""
    hand = gj.dlr_hit2(0.01)
    p_base, reach = gj.model.hand.finger_reach(hand)
    q = rng.uniform(np.asarray(hand.q_min), np.asarray(hand.q_max), size=(2000, 15))
    import jax

    tips = np.asarray(jax.jit(gj.fingertip_positions)(hand, q, np.zeros(6)))  # wrist frame = world
    dist = np.linalg.norm(tips - p_base[None], axis=-1) + float(hand.fingertip_radius)
    assert np.all(dist <= reach[None] + _REACH_TOL_M)
    assert dist.max() > 0.9 * reach.max()  # and not vacuous
    span = np.linalg.norm(tips[:, 1:] - tips[:, :1], axis=-1).max() + 2 * float(hand.fingertip_radius)
    assert span <= gj.model.hand.largest_span(hand)


@pytest.mark.parametrize(
    "content, needle",
    [
        ("[object]\nposition = [1.0, 0.0, 0.0]\n", "object.position: out of the hand's reach: the thumb finger's base"),
        ("[contact]\nmu = inf\n", "contact.mu must be > 0 and <= 1000"),
        ("[hand]\nfingertip_radius = 20.0\n", "fingertip_radius: must be smaller than the fingers"),
    ],
)
def test_bad_grasp_files(tmp_path, capsys, content, needle):
    path = tmp_path / "g.toml"
    path.write_text(content)
    assert cli.main(["grasp", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(path) in err and needle in err, err


@pytest.mark.parametrize(
    "rows, needle",
    [
        (["0.1," * 14 + "0.2", "45," * 14 + "10"], ":2: joint angles must be radians"),
        (["0.1," * 14 + "0.2"] * 3, "every posture is the same"),
        (["0.1," * 13 + "0.2"], ":1: expected 15 finite joint angles, got 14"),
        (["0.1," * 14 + "nan", "0.2," * 14 + "0.1"], ":1: expected 15 finite joint angles"),
        (["0.1," * 14 + "0.2", "0.2," * 14 + "x"], ":2: not a number"),  # (a first row of names is a header)
    ],
)
def test_bad_posture_csv_is_named_by_line(tmp_path, rows, needle):
    path = tmp_path / "postures.csv"
    path.write_text("\n".join(rows) + "\n")
    with pytest.raises(ValueError, match="^hand.synergies: " + str(path).replace(".", r"\.")) as exc:
        gj.model.synergies.load_postures(path)
    assert needle in str(exc.value)


def test_posture_csv_that_is_not_a_file(tmp_path):
    with pytest.raises(ValueError, match="is a directory"):
        gj.model.synergies.load_postures(tmp_path)
    (tmp_path / "bin.csv").write_bytes(b"\xff\xfe\x00\x81" * 10)
    with pytest.raises(ValueError, match="not a text"):
        gj.model.synergies.load_postures(tmp_path / "bin.csv")


def test_cli_rejects_a_bad_posture_csv_before_compiling(tmp_path, capsys):
    (tmp_path / "p.csv").write_text("90," * 14 + "90\n" + "0.1," * 14 + "0.2\n")
    (tmp_path / "s.toml").write_text(f"[problem]\nformulation = 'synergy'\n[hand]\nsynergies = '{tmp_path / 'p.csv'}'\n")
    out = tmp_path / "out"
    assert cli.main(["sweep", str(tmp_path / "s.toml"), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    # one line naming the configuration, then the CSV and its line (issue 40), before the run's banner
    assert len(err) == 1 and err[-1].startswith(f"graspjax: error: {tmp_path / 's.toml'}: hand.synergies: ")
    assert "p.csv:1" in err[-1] and not out.exists()
