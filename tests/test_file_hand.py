"""A hand from an MJCF file through the optimizer (issue 38, docs/adding-a-hand.md): ``[hand] mjcf``,
the DLR/HIT II loaded from the file ``graspjax mjcf`` writes against the built-in model, the Allegro
through a sweep, and the configuration errors a file hand gets."""

import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import graspjax as gj
from graspjax.io.config import ConfigError, SweepConfig, load_config
from graspjax.optimize.formulations import evaluate_grasp
from graspjax.optimize.problem import build_problem, finger_columns, finger_succession
from graspjax.optimize.starts import initial_guesses
from graspjax.verify.mjcf import write_hand_mjcf

ROOT = pathlib.Path(__file__).resolve().parents[1]
ALLEGRO = ROOT / "graspjax" / "assets" / "allegro_right.xml"

SAME_TOL = 1e-12  # built-in vs file DLR/HIT II: the same rows up to FK round-off (FK agrees to ~1e-16 m;
# relative for M_ref/M, whose values reach hundreds at random starts)


@pytest.fixture(scope="module")
def dlr_file(tmp_path_factory):
    """The DLR/HIT II with 10 mm fingertip spheres as an MJCF file (what `graspjax mjcf` writes)."""
    return write_hand_mjcf(tmp_path_factory.mktemp("hand") / "dlr_hit2.xml", gj.dlr_hit2(0.01))


def _thesis(cfg: SweepConfig) -> SweepConfig:
    return cfg.replace(problem={"non_penetration": False})


_evaluate = jax.jit(jax.vmap(evaluate_grasp, in_axes=(None, 0)))


_POSTURES = ROOT / "graspjax" / "data" / "postures_generated.csv"  # the built-in posture set, as a file

_CASES = {
    "4b": {},
    # the hand Jacobian (manipulability term) and the disturbance objective's pushes
    "4b_M_push": {"objective": {"manipulability": 0.1, "disturbance": 1.0}},
    # ch. 5: a file hand takes its posture CSV (here the built-in set's file, so both hands get the same W)
    "synergy": {"problem": {"formulation": "synergy"}, "hand": {"synergies": str(_POSTURES)}},
}


@pytest.mark.parametrize("case", [c if c == "4b" else pytest.param(c, marks=pytest.mark.slow) for c in _CASES])
def test_the_dlr_from_its_file_gives_the_built_in_rows(dlr_file, case):
    """Objective terms, equality and inequality rows (thesis constraints) at random starts: the
    file hand's equal the built-in hand's, the finger succession included (its default row and
    thumb come from the finger names), for 4b, 4b with the manipulability and disturbance terms, and
    the synergy formulation."""
    over = _CASES[case]
    builtin = build_problem(_thesis(SweepConfig().replace(**over)))
    hand_over = {**over.get("hand", {}), "mjcf": str(dlr_file)}
    filed = build_problem(_thesis(SweepConfig().replace(**{**over, "hand": hand_over})))
    assert type(filed.hand).__name__ == "MJCFHand"
    assert (filed.neighbours, filed.thumb) == (builtin.neighbours, builtin.thumb) == (((1, 2), (2, 3), (3, 4)), 0)
    np.testing.assert_array_equal(np.asarray(filed.hand.q_min), np.asarray(builtin.hand.q_min))
    x0, _, _ = initial_guesses(builtin, SweepConfig(), 16, seed=3)
    a, b = _evaluate(builtin, jnp.asarray(x0)), _evaluate(filed, jnp.asarray(x0))
    for name in ("p_world_tip", "p_world_contact", "f", "components", "h", "g"):
        np.testing.assert_allclose(np.asarray(getattr(b, name)), np.asarray(getattr(a, name)), rtol=SAME_TOL,
                                   atol=SAME_TOL, err_msg=name)
    # the same random starts: the start sampler's palm front comes from the file's palm box
    x1, _, _ = initial_guesses(filed, SweepConfig(), 16, seed=3)
    np.testing.assert_allclose(x1, x0, rtol=0, atol=SAME_TOL)


def test_allegro_config_and_problem():
    cfg = load_config(ROOT / "configs" / "allegro_cylinder_4cm.toml")
    assert cfg.hand.mjcf == str(ALLEGRO)
    prob = build_problem(cfg)
    assert prob.hand.n_q == 16 and prob.hand.finger_names == ("ff", "mf", "rf", "th")
    assert (prob.neighbours, prob.thumb) == (((0, 1), (1, 2)), 3)
    assert [c for _, c in finger_columns(prob.hand)] == [list(range(4 * i, 4 * i + 4)) for i in range(4)]
    assert prob.n_x == 3 * 4 + 16 + 6
    # finger_order = false drops the rows, a given row and thumb are used as named
    assert finger_succession(cfg.replace(hand={"finger_order": False}), prob.hand) == ((), -1)
    assert finger_succession(cfg.replace(hand={"finger_row": ["rf", "mf"], "thumb": "ff"}), prob.hand) == (((2, 1),), 0)


@pytest.mark.slow
def test_allegro_collision_free_sweep(tmp_path):
    """A collision-free sweep (4b, non-penetration) of the Allegro on the ⌀4 cm cylinder: feasible
    grasps at or above the lateral-contact floor of four contacts, checked in C MuJoCo on the scene
    the sweep writes (best.xml at its keyframe 'grasp'): every fingertip sphere on the surface and no
    hand geom inside the object (independently of graspjax's FK and distances)."""
    import mujoco

    from graspjax.verify.mjcf import write_scene_mjcf

    cfg = load_config(ROOT / "configs" / "allegro_cylinder_4cm.toml")
    res = gj.sweep(cfg, restarts=8, seed=0, history=False)
    assert res.feasible.sum() >= 1
    best = int(res.best)
    # the weight |w| = 2 N over four lateral contacts: F >= |w| / (μ √4) (all normal forces equal)
    assert res.components[best, 0] >= 2.0 / (cfg.contact.mu * 2.0) - 1e-6
    prob = build_problem(cfg)
    path = write_scene_mjcf(tmp_path / "best.xml", prob.hand, prob.obj, res.q[best], res.wrist[best])
    model = mujoco.MjModel.from_xml_path(str(path))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("grasp").id)
    mujoco.mj_forward(model, data)
    for f in prob.hand.finger_names:  # the cylinder's axis is the world y axis, its centre the origin
        radial = np.hypot(data.site(f"{f}_tip").xpos[0], data.site(f"{f}_tip").xpos[2])
        assert abs(radial - 0.02 - 0.012) < 1e-5, (f, radial)
    obj = model.geom("object").id
    hand_geoms = {model.geom(n).id for n in prob.hand.geom_names}
    fromto = np.zeros(6)
    for g in hand_geoms:
        d = mujoco.mj_geomDistance(model, data, g, obj, 0.05, fromto)
        assert d > -1e-5, (model.geom(g).name, d)


@pytest.mark.parametrize(
    "hand, formulation, key",
    [({"mjcf": "nope.xml"}, "joint", "hand.mjcf"),
     ({"mjcf": str(ALLEGRO)}, "surface", "problem.formulation"),
     ({"mjcf": str(ALLEGRO)}, "synergy", "hand.synergies"),
     ({"mjcf": str(ALLEGRO), "finger_row": ["ff", "little"]}, "joint", "hand.finger_row"),
     ({"mjcf": str(ALLEGRO), "thumb": "ff", "finger_row": ["ff", "mf"]}, "joint", "hand.thumb"),
     ({"mjcf": str(ALLEGRO), "tip_sites": ["nope"]}, "joint", "hand.mjcf")],
)
def test_file_hand_config_errors_name_the_key(hand, formulation, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        SweepConfig().replace(hand=hand, problem={"formulation": formulation})


def test_a_broken_hand_file_names_the_file(tmp_path):
    bad = tmp_path / "bad.xml"
    bad.write_text('<mujoco><worldbody><body name="palm"><freejoint/><geom size="0.01"/>'
                   '<site name="a_tip"/></body></worldbody></mujoco>')
    with pytest.raises(ConfigError, match=r"hand\.mjcf.*free joint"):
        SweepConfig().replace(hand={"mjcf": str(bad)})


def test_the_cli_rejects_a_bad_hand_file_with_exit_2(tmp_path, capsys):
    from graspjax import cli

    hand = tmp_path / "hand.xml"
    hand.write_text('<mujoco><worldbody><body name="palm"><geom type="box" size="0.05 0.05 0.01"/>'
                    '<body name="f"><joint name="j1" type="hinge"/><geom type="capsule" fromto="0 0 0 0 0 0.05" '
                    'size="0.01"/><site name="f_tip" pos="0 0 0.05"/></body></body></worldbody></mujoco>')
    cfg = tmp_path / "c.toml"
    cfg.write_text('[hand]\nmjcf = "hand.xml"\n')  # relative to the configuration file
    assert cli.main(["sweep", str(cfg), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "hand.mjcf" in err[0] and "'j1' has no range" in err[0], err
    assert not (tmp_path / "out").exists()
