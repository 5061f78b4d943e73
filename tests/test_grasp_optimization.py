"""Grasp optimization (thesis ch. 4-6): each formulation on a small batch, checked independently.

Every returned grasp that the sweep calls feasible is re-checked here from its joint angles,
wrist pose and world-frame forces alone, with NumPy formulas written for the cylinder (not the
library's distance functions): joint limits, fingertip spheres on the lateral surface to
1e-6 m, friction cones and the balance of forces and moments to 1e-6, the finger order along
the hand's spread axis. With non-penetration on, MuJoCo (C) measures the distance of every
hand geom from the object and between the fingers in the written scene.

The sweeps are small (4-6 restarts, reduced iteration budgets) and each formulation compiles
once per session (the CLI test runs in-process to reuse the default sweep's compilation).
"""
import json
import pathlib

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

import graspjax
import graspjax.cli.compile_cache
import graspjax.cli.grasp
import graspjax.cli.sweep
from graspjax import cli
from graspjax.solvers.al_types import ALStatus
from graspjax.grasp.forces import GFOStatus
from graspjax.io.config import config_from_dict, load_config
from graspjax.optimize.improvement import SGIStatus
from graspjax.optimize.problem import build_problem
from graspjax.optimize.formulations import evaluate_grasp
from graspjax.optimize.starts import initial_guesses
from graspjax.optimize.sweep import sweep

from helpers import central_fd
from helpers import clarabel_gfo as reference_gfo

CONFIGS = pathlib.Path(__file__).parents[1] / "configs"
FLOOR = 2.0 / (0.8 * np.sqrt(5.0))  # docs/model.md §5: F >= 2 N / (μ √5) for lateral contacts

# tolerances, float64 [m, N, N m] unless named
TOL = 1e-6  # a feasible grasp's constraints, rechecked here and by MuJoCo: graspjax's own CHECK_TOL
_JOINT_LIMIT_TOL_RAD = 1e-9  # [rad] joint limits of a returned posture, up to rounding
_ATOL_F_REPORTED_N = 1e-9  # F rechecked from the reported world forces against the summary's F
_FLOOR_SLACK_N = 1e-9  # a feasible grasp's F >= FLOOR (docs/model.md §5), up to rounding
_RTOL_F_CHECKED = 1e-6  # F rechecked from the sweep's world forces against the solver's F (checks to TOL)
_RTOL_FLOOR_REACHED = 1e-3  # the best 4a restart reaches the floor to 0.1 %
_RTOL_PUBLIC = 1e-9  # C and 1/M inside the formulation against the public functions (other jit, other order)
_RTOL_ROUNDING = 1e-12  # identities up to float64 rounding: z = F + terms, |pushes| = m g, F = ‖fn‖
_ATOL_BILEVEL_N = 1e-7  # the exact GFO's F at a 4a optimum: <= the 4a F and >= the floor (GFO accuracy)
_ATOL_SAME_IK_RAD = 1e-10  # [rad] the bilevel and the 4a evaluation of the same contacts: the same IK
_ATOL_SYNERGY_RAD = 1e-12  # [rad] a synergy posture against its projection onto the synergies' span
_ATOL_PUSH_N = 1e-6  # the epigraph t below the worst push's Clarabel optimum (the feasibility tolerance)
_RTOL_PUSH = 1e-3  # the epigraph t above the worst push's Clarabel optimum: the worst λ_k is optimal to 0.1 %
_FD_STEP = 1e-7  # central differences of the penalty merit (not helpers.FD_STEP)
_FD_TOL = 1e-5  # |∇ merit - central FD|, relative to the FD gradient (and its largest entry + 1)
_ATOL_JSON = 1e-12  # improve.json's p_initial, p_final against its own history of p
_RTOL_CLARABEL = 1e-6  # the reported F against Clarabel's optimum at the same contacts (docstring: "to 1e-6")
_RTOL_SUMMARY = 1e-15  # summary.json's best F against grasps.npz (the same number, through JSON)
_ATOL_FACE_EXCESS_M = 1e-15  # [m] face_excess against the brute-force second largest excess


def _rotation_xyz(a):
    ca, sa, cb, sb, cg, sg = np.cos(a[0]), np.sin(a[0]), np.cos(a[1]), np.sin(a[1]), np.cos(a[2]), np.sin(a[2])
    Rx = np.array([[1, 0, 0], [0, ca, -sa], [0, sa, ca]])
    Ry = np.array([[cb, 0, sb], [0, 1, 0], [-sb, 0, cb]])
    Rz = np.array([[cg, -sg, 0], [sg, cg, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def independent_check(cfg, q, wrist, f_world, gap):
    """Checks of one grasp of a y-axis cylinder at the origin, from (q, wrist, world forces)."""
    hand = graspjax.dlr_hit2(cfg.hand.fingertip_radius)
    R, H, r = cfg.object.radius, cfg.object.height, cfg.hand.fingertip_radius
    assert np.all(q >= np.asarray(hand.q_min) - _JOINT_LIMIT_TOL_RAD) and \
        np.all(q <= np.asarray(hand.q_max) + _JOINT_LIMIT_TOL_RAD), "joint limits"
    tips = np.asarray(graspjax.fingertip_positions(hand, q, wrist))
    rho = np.hypot(tips[:, 0], tips[:, 2])
    np.testing.assert_allclose(rho - R, r, atol=TOL, err_msg="fingertip spheres on the lateral surface")
    assert np.all(np.abs(tips[:, 1]) <= H / 2 - r + TOL), "contacts on the lateral surface"
    n = -np.stack([tips[:, 0] / rho, np.zeros(5), tips[:, 2] / rho], axis=1)  # inward normals
    c = tips + r * n
    fn = np.sum(f_world * n, axis=1)
    ft = np.linalg.norm(f_world - fn[:, None] * n, axis=1)
    assert np.all(ft <= cfg.contact.mu * fn + TOL), "friction cones"
    weight = cfg.object.mass * np.asarray(cfg.contact.gravity)
    np.testing.assert_allclose(f_world.sum(axis=0), -weight, atol=TOL, err_msg="force balance")
    np.testing.assert_allclose(np.cross(c, f_world).sum(axis=0), 0.0, atol=TOL, err_msg="moment balance")
    y_wrist = _rotation_xyz(wrist[3:])[:, 1]
    for i, j in ((1, 2), (2, 3), (3, 4)):
        assert (c[i] - c[j]) @ y_wrist >= gap - TOL, "finger order index-middle-ring-pinky"
    assert np.all(np.linalg.norm(c[1:] - c[0], axis=1) >= gap - TOL), "thumb clear of the others"
    return float(np.sqrt(np.sum(fn**2)))


def mujoco_clearances(scene_xml: str):
    """(min link-object distance, min distance between geoms of different fingers) in a scene."""
    model = mujoco.MjModel.from_xml_string(scene_xml)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    names = [model.geom(i).name for i in range(model.ngeom)]
    obj = names.index("object")
    fromto = np.zeros(6)
    link_object, finger_finger = np.inf, np.inf
    fingers = graspjax.model.hand.FINGER_NAMES
    links = [i for i, nm in enumerate(names) if nm.split("_")[0] in fingers and nm.split("_")[-1]
             in ("proximal", "medial", "distal", "mount")]
    tips = [i for i, nm in enumerate(names) if nm.endswith("_tip")]
    for i in links:
        link_object = min(link_object, mujoco.mj_geomDistance(model, data, obj, i, 0.1, fromto))
    solid = links + tips
    for a in solid:
        for b in solid:
            fa, fb = names[a].split("_")[0], names[b].split("_")[0]
            if a < b and fa != fb and not (names[a].endswith("mount") or names[b].endswith("mount")):
                finger_finger = min(finger_finger, mujoco.mj_geomDistance(model, data, a, b, 0.1, fromto))
    return link_object, finger_finger


def _small(cfg_name_or_cfg, **tables):
    cfg = load_config(CONFIGS / cfg_name_or_cfg) if isinstance(cfg_name_or_cfg, str) else cfg_name_or_cfg
    return cfg.replace(**tables)


THESIS = dict(problem={"non_penetration": False}, hand={"fingertip_radius": 0.0})


@pytest.fixture(scope="module")
def default_sweep_dir(tmp_path_factory):
    """The CLI's default sweep (non-penetration on), in-process, 6 restarts."""
    out = tmp_path_factory.mktemp("sweep")
    assert cli.main(["sweep", "--restarts", "6", "--seed", "3", "--out", str(out)]) == 0
    return out


def test_cli_sweep_writes_every_output(default_sweep_dir, capsys):
    out = default_sweep_dir
    for name in ("summary.json", "grasps.npz", "best.xml", "convergence.png", "grasp_3d.png"):
        assert (out / name).stat().st_size > 0, name
    for png in ("convergence.png", "grasp_3d.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    summary = json.loads((out / "summary.json").read_text())
    for key in ("config", "versions", "device", "timings_s", "best", "feasible_fraction", "iterations"):
        assert key in summary
    assert summary["restarts"] == 6 and summary["config"]["problem"]["non_penetration"] is True
    # nothing half-written; the one hidden file is the directory's lock (docs/sweeps.md)
    assert not list(out.glob("*.tmp*")) and [p.name for p in out.glob(".*")] == [".graspjax.lock"]
    z = np.load(out / "grasps.npz")
    for key in ("x", "q", "wrist", "p_world_contact", "f", "f_world", "status", "objective", "components",
                "history_objective", "history_F", "history_violation"):
        assert z[key].shape[0] == 6, key


def test_default_sweep_best_grasp_is_physically_possible(default_sweep_dir):
    out = default_sweep_dir
    summary = json.loads((out / "summary.json").read_text())
    cfg = load_config(None)
    best = summary["best"]
    assert best is not None, "no feasible grasp in 6 restarts of the default sweep"
    F = independent_check(cfg, np.array(best["q_rad"]), np.array(best["wrist"]), np.array(best["f_world_N"]),
                          cfg.constraints.finger_gap)
    assert abs(F - best["components"]["F"]) < _ATOL_F_REPORTED_N and F >= FLOOR - _FLOOR_SLACK_N
    link_object, finger_finger = mujoco_clearances((out / "best.xml").read_text())
    assert link_object >= -TOL, f"a link enters the object by {-link_object:.2e} m (MuJoCo)"
    assert finger_finger >= -TOL, f"two fingers overlap by {-finger_finger:.2e} m (MuJoCo)"
    z = np.load(out / "grasps.npz")
    assert np.all(z["inner_iterations"] <= cfg.solver.outer_iterations * cfg.solver.inner_iterations)


@pytest.fixture(scope="module")
def surface_sweep():
    cfg = _small("ch4a_surface_cylinder_4cm.toml", **THESIS, sweep={"restarts": 4, "seed": 2})
    return cfg, sweep(cfg)


def test_sweep_runs_in_float64_when_the_caller_has_x64_off(surface_sweep):
    """A library user with JAX's default float32 gets the same float64 sweep (the compiled solver is
    reused), not a batch of lanes that all end infeasible at float32 rounding."""
    cfg, res = surface_sweep
    with jax.enable_x64(False):
        again = sweep(cfg)
        assert not jax.config.jax_enable_x64  # the caller's setting is restored
    assert again.x.dtype == np.float64
    np.testing.assert_array_equal(again.x, res.x)
    np.testing.assert_array_equal(again.feasible, res.feasible)


def test_solver_numbers_are_arguments_of_the_compiled_program(surface_sweep):
    """A sweep that changes only the solver's tolerances reuses the compiled program, and the new
    numbers take effect (a looser stall test ends the inner solves sooner)."""
    from graspjax.optimize import solve as go

    cfg, res = surface_sweep
    n_programs = len(go._COMPILED)
    loose = sweep(cfg.replace(solver={"stall_rtol": 1e-2}))
    assert len(go._COMPILED) == n_programs
    assert loose.inner_iterations.sum() < res.inner_iterations.sum()
    # the benchmarks' entry point runs the same program: the sweep's result, bit for bit
    prob = build_problem(cfg)
    run = go.compiled_solver(prob, go.settings_from_config(cfg), jnp.asarray(res.x0))
    out = run(prob, jnp.asarray(res.x0)).result
    assert len(go._COMPILED) == n_programs
    np.testing.assert_array_equal(np.asarray(out.x), res.x)


def test_surface_formulation_reaches_the_floor(surface_sweep):
    """4a under the thesis' constraints (a reproduction): every feasible restart passes the
    independent checks and lies on or above the floor 1.118 N; the best one reaches it. (No upper
    bound per restart: other local minima are valid grasps, and which restarts land in them
    changes with the last bits of the arithmetic, e.g. one at 1.94 N with XLA's YNNPACK fusions off.)"""
    cfg, res = surface_sweep
    assert res.reproduction_only
    assert res.feasible.sum() >= 2
    for b in np.flatnonzero(res.feasible):
        F = independent_check(cfg, res.q[b], res.wrist[b], res.f_world[b], cfg.constraints.finger_gap)
        assert F >= FLOOR - _FLOOR_SLACK_N
        assert F == pytest.approx(res.components[b, 0], rel=_RTOL_F_CHECKED)  # the solver's F is the checked one
    assert np.min(res.components[res.feasible, 0]) <= FLOOR * (1 + _RTOL_FLOOR_REACHED)


def test_surface_formulation_status_matches_checks(surface_sweep):
    _, res = surface_sweep
    solved = np.isin(res.status, (ALStatus.CONVERGED, ALStatus.MAX_ITERATIONS))
    assert np.all(res.feasible <= solved)
    assert np.all(res.violation[solved] <= res.config.solver.tol)


TASK = dict(force_directions=[[0.0, 0.0, 0.0, 0.0, 1.0, 0.0]], force_weights=[1.0], force_signs=[-1.0],
            velocity_directions=[[0.0, 0.0, 0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0, 1.0, 0.0]],
            velocity_weights=[0.5, 1.0], velocity_signs=[1.0, -1.0])


def test_task_term_is_the_public_compatibility_index():
    """C inside the joint formulation (ch. 6) equals task_compatibility of the grasp's own H."""
    cfg = load_config(None).replace(problem={"non_penetration": False}, hand={"fingertip_radius": 0.0},
                                    objective={"task": 0.1, "manipulability": 0.2}, task=TASK)
    prob = build_problem(cfg)
    x = initial_guesses(prob, cfg, 1, seed=3)[0][0]
    ev = jax.jit(evaluate_grasp)(prob, jnp.asarray(x))
    G = graspjax.grasp_matrix(ev.p_world_contact, None, np.zeros(3), frames=ev.R_world_contact)
    J = graspjax.hand_jacobian(prob.hand, ev.q, ev.wrist, ev.R_world_contact, ev.p_world_contact)
    C = graspjax.task_compatibility(graspjax.grasp.contacts.hand_object_jacobian(G, J), *prob.task)
    inv_M = np.exp(float(graspjax.optimize.problem.reference_log_manipulability(prob.hand)))
    inv_M /= float(graspjax.manipulability(J))
    np.testing.assert_allclose(float(ev.components[2]), float(C), rtol=_RTOL_PUBLIC)
    np.testing.assert_allclose(float(ev.components[1]), inv_M, rtol=_RTOL_PUBLIC)
    F = float(np.sqrt(np.sum(np.asarray(ev.f)[:, 0] ** 2)))
    np.testing.assert_allclose(float(ev.objective), F + 0.2 * inv_M + 0.1 * float(C), rtol=_RTOL_ROUNDING)


def test_bilevel_objective_is_the_exact_gfo_at_the_surface_optimum(surface_sweep):
    """At a 4a optimum, the bilevel objective (the exact GFO over the same contacts) is <= F(λ*)."""
    _, res = surface_sweep
    cfg = load_config(CONFIGS / "bilevel_cylinder_4cm.toml").replace(**THESIS)
    prob = build_problem(cfg)
    for b in np.flatnonzero(res.feasible)[:2]:
        ev = jax.jit(evaluate_grasp)(prob, jnp.asarray(res.x[b, 15:]))
        F_single = res.components[b, 0]
        assert float(ev.components[0]) <= F_single + _ATOL_BILEVEL_N
        assert float(ev.components[0]) >= FLOOR - _ATOL_BILEVEL_N  # the lateral-contact floor holds for the exact optimum
        np.testing.assert_allclose(np.asarray(ev.q), res.q[b], atol=_ATOL_SAME_IK_RAD)  # same contacts, same IK


@pytest.fixture(scope="module")
def synergy_sweep():
    cfg = _small("ch5_synergy_cylinder_6cm.toml", **THESIS, sweep={"restarts": 6, "seed": 1})
    return cfg, sweep(cfg)


def test_synergy_formulation(synergy_sweep):
    cfg, res = synergy_sweep
    assert res.feasible.any()
    W, q_mean = graspjax.load_synergies("builtin", 5)
    for b in np.flatnonzero(res.feasible):
        independent_check(cfg, res.q[b], res.wrist[b], res.f_world[b], cfg.constraints.finger_gap)
        sigma = W @ (res.q[b] - q_mean)  # the posture lies in the span of the synergies
        np.testing.assert_allclose(q_mean + W.T @ sigma, res.q[b], atol=_ATOL_SYNERGY_RAD)


def test_push_objective_is_the_worst_push_gfo():
    """objective.disturbance: F_push is the largest of the six pushes' exact GFO optima (Clarabel).

    At the returned contacts every push m × 10 m/s² along ±x, ±y, ±z must be resistible (the
    reference finds forces), and for every feasible lane F_push (the epigraph t) is no lower than
    the worst push's optimum and within 0.1 % of it: the worst push's λ_k is optimal. The epigraph
    rows converge slowly (no lane meets the stationarity test in 2400 steps), so the test asks for
    feasibility, which the independent check confirms, not for status "converged".
    """
    cfg = _small("ch4b_joint_cylinder_4cm.toml", **THESIS, objective={"disturbance": 1.0},
                 sweep={"restarts": 4, "seed": 1}, solver={"outer_iterations": 8, "inner_iterations": 300})
    # "auto" picks 10 with pushes (with 3 a feasible lane's t ended 1.1 % above the worst optimum)
    assert graspjax.io.config.initial_penalty(cfg) == 10.0
    res = sweep(cfg, history=False)
    assert res.feasible.sum() >= 2
    obj = build_problem(cfg).obj
    pushes = np.asarray(graspjax.model.objects.push_wrenches(obj, cfg.objective.disturbance_accel))
    np.testing.assert_allclose(np.abs(pushes[:, :3]).sum(axis=1), cfg.object.mass * 10.0, rtol=_RTOL_ROUNDING)
    for b in np.flatnonzero(res.feasible):
        independent_check(cfg, res.q[b], res.wrist[b], res.f_world[b], cfg.constraints.finger_gap)
        G = np.asarray(graspjax.grasp_matrix(res.p_world_contact[b], None, obj.position, frames=res.R_world_contact[b]))
        refs = [reference_gfo(G, w, cfg.contact.mu) for w in pushes]
        assert all(r[0].startswith("optimal") for r in refs), [r[0] for r in refs]
        worst = max(r[1] for r in refs)
        assert worst - _ATOL_PUSH_N <= res.components[b, 3] <= worst * (1 + _RTOL_PUSH)


@pytest.mark.parametrize("formulation", ["surface", "joint", "synergy"])
def test_penalty_gradient_matches_finite_differences(formulation):
    """∇ of z + Σh² + Σ max(g, 0)² (what L-BFGS sees) against central differences (float64).

    "joint" with non-penetration (the clearances), the others with the thesis' constraints; the
    M and C terms on ("synergy": C with the regularized H Hᵀ) and the six pushes' block
    (``objective.disturbance``: λ_k or δσ_k, their cones and the epigraph rows F(f_k) <= t). The bilevel objective's gradient is
    the implicit GFO derivative of tests/test_gfo_derivatives.py composed with the contacts."""
    cfg = load_config(None).replace(problem={"formulation": formulation, "non_penetration": formulation == "joint"},
                                    objective={"manipulability": 0.1, "task": 0.05, "disturbance": 0.5}, task=TASK,
                                    hand={"fingertip_radius": 0.01 if formulation == "joint" else 0.0})
    prob = build_problem(cfg)
    x = initial_guesses(prob, cfg, 1, seed=11)[0][0]
    # the six pushes' force parameters (λ_k, δσ_k) away from 0 and t below some F(f_k): every row active
    rng = np.random.default_rng(5)
    scale = 1e-4 if formulation == "synergy" else 0.3
    x[prob.n_base:-1] = scale * rng.normal(size=x.size - prob.n_base - 1)
    x[-1] = 1.5

    def merit(x):
        ev = evaluate_grasp(prob, x)
        return ev.objective + jnp.sum(ev.h**2) + jnp.sum(jnp.maximum(ev.g, 0.0) ** 2)

    f = jax.jit(merit)
    assert np.isfinite(float(f(jnp.asarray(x))))
    g = np.asarray(jax.jit(jax.grad(merit))(jnp.asarray(x)))
    fd = central_fd(lambda x: f(jnp.asarray(x)), x, eps=_FD_STEP)
    np.testing.assert_allclose(g, fd, rtol=_FD_TOL, atol=_FD_TOL * (1 + np.max(np.abs(fd))))


def test_cli_improve_runs_sgi_from_the_sweep(default_sweep_dir, capsys):
    assert cli.main(["improve", str(default_sweep_dir), "--steps", "3"]) == 0
    rep = json.loads((default_sweep_dir / "improve.json").read_text())
    assert rep["from_restart"] == json.loads((default_sweep_dir / "summary.json").read_text())["best"]["restart"]
    z, p_hist = np.asarray(rep["history"]["z"]), np.asarray(rep["history"]["p"])
    assert len(z) == rep["iterations"] + 1 and np.all(np.isfinite(z))
    assert rep["stop_reason"] in {m.message for m in SGIStatus}
    assert (rep["stop_reason"] == SGIStatus.MAX_ITERATIONS.message) == (rep["iterations"] == 3)
    np.testing.assert_allclose(rep["p_initial"], p_hist[0], atol=_ATOL_JSON)
    # the returned grasp is the best iterate of the history (SGI never returns a worse grasp)
    np.testing.assert_allclose(rep["p_final"], p_hist[int(np.argmin(z))], atol=_ATOL_JSON)
    assert cli.main(["improve", str(default_sweep_dir / "nothing_here")]) == 2


def test_collision_free_starts_are_the_first_clear_candidates():
    # the start sampler tests its candidates in two stages and in blocks; the postures it keeps
    # must be those that pass the hand's self-clearance (graspjax.grasp.clearance.self_clearance, checked against
    # clearances() and so against MuJoCo in test_clearance.py), in the order drawn; with a margin
    # no candidate meets, the least-overlapping ones
    from graspjax.optimize.starts import _self_clear_postures

    prob = build_problem(load_config(CONFIGS / "default.toml"))
    hand = prob.hand
    full = jax.jit(lambda q: graspjax.grasp.clearance.self_clearance(hand, q))

    def reference(seed, n, margin, lo, hi):
        rng = np.random.default_rng(seed)
        q = np.concatenate([rng.uniform(lo, hi, size=(64, hand.n_q)) for _ in range(16)])  # 16 rounds of 64
        m = np.asarray(full(jnp.asarray(q)))
        clear = np.flatnonzero(m >= margin)
        if clear.size >= n:
            return q[clear[:n]]
        return np.concatenate([q[clear], q[np.argsort(-np.where(m >= margin, -np.inf, m))[: n - clear.size]]])

    limits = (np.asarray(hand.q_min), np.asarray(hand.q_max))
    # a flexed thumb over extended fingers: a third of the postures that pass the capsule pairs
    # hit the palm, so the second stage decides
    thumb_in = (np.array([-0.2, 0.75, 1.0] + [-0.05, 0.1, 0.1] * 4), np.array([0.2, 0.9, 1.13] + [0.05, 0.4, 0.4] * 4))
    for seed, n, margin, (lo, hi) in ((5, 6, 1e-3, limits), (6, 3, 0.05, limits), (7, 8, 1e-3, thumb_in)):
        ours = _self_clear_postures(prob, np.random.default_rng(seed), n, lo, hi, margin)
        ref = reference(seed, n, margin, lo, hi)
        np.testing.assert_array_equal(ours, ref)
        if margin < 0.01:
            assert np.all(np.asarray(full(jnp.asarray(np.resize(ours, (1024, hand.n_q))))) >= margin)


# --- what a sweep reports (issue 33): forces at the optimum, a status partition, one sign convention ----


def test_reported_forces_are_clarabels_optimum_at_the_returned_contacts(default_sweep_dir):
    """Every feasible restart's F is the exact-cone GFO optimum at its own contacts: Clarabel (through
    cvxpy), given only the contact points, frames, μ and the weight, finds the same F to 1e-6
    (relative), and the reported forces are its minimizer's F; the solver's own forces are kept
    apart (f_al) and are never below the optimum."""
    from graspjax.io.results import load_sweep_outputs
    from graspjax.model.objects import weight_wrench

    summary, g = load_sweep_outputs(default_sweep_dir)
    cfg = config_from_dict(summary["config"])
    obj = graspjax.cylinder(cfg.object.radius, cfg.object.height, position=cfg.object.position,
                      orientation=cfg.object.orientation, mass=cfg.object.mass)
    w = np.asarray(weight_wrench(obj, np.asarray(cfg.contact.gravity)), np.float64)
    feasible = np.flatnonzero(g["feasible"])
    assert feasible.size >= 2
    for b in feasible:
        G = np.asarray(graspjax.grasp_matrix(g["p_world_contact"][b], None, np.asarray(obj.position), frames=g["R_world_contact"][b]))
        status, F_ref, _ = reference_gfo(G, w, cfg.contact.mu)
        assert status in ("optimal", "optimal_inaccurate")  # at its 1e-13 tolerances Clarabel may say "inaccurate"
        F = float(g["components"][b, 0])
        assert abs(F - F_ref) <= _RTOL_CLARABEL * F_ref, (b, F, F_ref)
        assert F == pytest.approx(np.sqrt(np.sum(g["f"][b, :, 0] ** 2)), rel=_RTOL_ROUNDING)
        assert float(np.sqrt(np.sum(g["f_al"][b, :, 0] ** 2))) >= F_ref * (1 - _RTOL_CLARABEL)
    assert summary["F"]["best"] == pytest.approx(float(np.min(g["components"][feasible, 0])), rel=_RTOL_SUMMARY)


def _clarabel_unresisted(G, pushes, mu):
    """How many of the pushes no forces in the exact cones resist (Clarabel: infeasible)."""
    n = 0
    for w in pushes:
        status, _, _ = reference_gfo(G, w, mu)
        assert status in ("optimal", "optimal_inaccurate", "infeasible", "infeasible_inaccurate"), status
        n += status.startswith("infeasible")
    return n


def test_unresisted_test_pushes_agree_with_clarabel(default_sweep_dir):
    """grasps.npz's ``unresisted`` (how many of the physics test's six pushes the contacts cannot
    resist) equals Clarabel's count of infeasible push problems at the same contacts, for every
    restart; ``best`` is the lowest objective among the feasible restarts that resist all six."""
    from graspjax.io.results import load_sweep_outputs
    from graspjax.model.objects import push_wrenches

    summary, g = load_sweep_outputs(default_sweep_dir)
    cfg = config_from_dict(summary["config"])
    prob = build_problem(cfg)
    pushes = np.asarray(push_wrenches(prob.obj, cfg.physics.force_accel))
    c = np.asarray(prob.obj.position)
    for b in range(g["objective"].shape[0]):
        G = np.asarray(graspjax.grasp_matrix(g["p_world_contact"][b], None, c, frames=g["R_world_contact"][b]))
        assert int(g["unresisted"][b]) == _clarabel_unresisted(G, pushes, cfg.contact.mu), b
    feas = g["feasible"].astype(bool)
    holding = feas & (g["unresisted"] == 0)
    pool = holding if holding.any() else feas
    assert summary["best"]["restart"] == int(np.flatnonzero(pool)[np.argmin(g["objective"][pool])])
    assert summary["test_pushes"]["feasible_resisting_all"] == int(holding.sum())


def test_contacts_on_one_face_resist_one_push_only():
    """Five contacts on the bottom face of a box (normals +z into it) resist the push down only:
    ``push_resistance`` says 5 unresisted and an infinite worst F, as Clarabel does; one more
    contact on the top face makes the grasp resist all six, with the worst push's optimal F."""
    from graspjax.model.objects import push_wrenches
    from graspjax.optimize.solve import push_resistance

    cfg = load_config(CONFIGS / "box_4x6x8cm.toml")
    prob = build_problem(cfg)
    h, c = np.asarray(prob.obj.half_extents), np.asarray(prob.obj.position)
    R = np.asarray(prob.obj.rotation)  # box frame -> world
    local = np.array([[x, y, -h[2]] for x, y in ((0, 0), (0.01, 0.01), (-0.01, 0.01), (0.01, -0.01), (-0.01, -0.01))])
    bottom = c + local @ R.T
    n_up = R[:, 2]
    frames = np.asarray(graspjax.contact_frames(np.tile(n_up, (5, 1))))
    pushes = np.asarray(push_wrenches(prob.obj, cfg.physics.force_accel))
    n, F = push_resistance(prob, jnp.asarray(bottom), jnp.asarray(frames))
    G = np.asarray(graspjax.grasp_matrix(bottom, None, c, frames=frames))
    assert int(n) == 5 == _clarabel_unresisted(G, pushes, float(prob.mu))
    assert np.isinf(float(F))
    pts = bottom.copy()
    pts[4] = c + R[:, 2] * h[2]  # the fifth finger on the top face, pressing down
    normals = np.tile(n_up, (5, 1))
    normals[4] = -n_up
    frames = np.asarray(graspjax.contact_frames(normals))
    n, F = push_resistance(prob, jnp.asarray(pts), jnp.asarray(frames))
    G = np.asarray(graspjax.grasp_matrix(pts, None, c, frames=frames))
    assert int(n) == 0 == _clarabel_unresisted(G, pushes, float(prob.mu))
    F_ref = max(reference_gfo(G, w, float(prob.mu))[1] for w in pushes)
    assert float(F) == pytest.approx(F_ref, rel=_RTOL_CLARABEL)


def test_rank_grasps_puts_holding_grasps_first():
    from graspjax.optimize.sweep import rank_grasps

    feasible = np.array([True, True, False, True, True])
    objective = np.array([1.0, 0.5, 0.1, 2.0, 0.7])
    unresisted = np.array([0, 3, 0, 0, 1])
    assert rank_grasps(feasible, objective, unresisted).tolist() == [0, 3, 1, 4]
    assert rank_grasps(np.zeros(3, bool), objective[:3], unresisted[:3]).tolist() == []


def test_statuses_partition_the_restarts(default_sweep_dir, capsys):
    """One status per restart: the summary's counts, grasps.npz and the definition agree and add up."""
    from graspjax.io.results import load_sweep_outputs
    from graspjax.optimize.sweep import GraspStatus, grasp_status

    summary, g = load_sweep_outputs(default_sweep_dir)
    counts = summary["status_counts"]
    assert set(counts) == set(GraspStatus.names())
    assert sum(counts.values()) == summary["restarts"] == g["grasp_status"].size
    for m in GraspStatus:
        assert counts[m.name.lower()] == int(np.sum(g["grasp_status"] == m))
    assert summary["feasible"] == counts["converged"] + counts["feasible_at_budget"] == int(g["feasible"].sum())
    # the classes follow from the recorded parts (the MJX check turns feasible ones into "collision")
    expected = grasp_status(g["status"], g["check_feasible"], g["gfo_status"], g["kkt_stationarity"],
                            g["kkt_complementarity"], float(g["kkt_tol"]))
    expected = np.where((expected <= GraspStatus.FEASIBLE_AT_BUDGET) & g["collision"], GraspStatus.COLLISION, expected)
    np.testing.assert_array_equal(g["grasp_status"], expected)
    assert float(g["kkt_tol"]) == summary["kkt"]["tol"] == 1e-6
    # every check is a violation: satisfied at <= tolerance, named with its unit
    for name, value in summary["best"]["checks"].items():
        assert value is None or value <= TOL, name  # None: -inf in strict JSON, a check that does not apply
    assert summary["best"]["checks"]["face_m"] is None  # a cylinder: no face rows
    assert set(summary["best"]["checks"]) == {"joint_limits_rad", "surface_m", "cone_N", "equilibrium_N_N_m",
                                              "finger_order_m", "clearance_m", "face_m"}


def test_grasp_status_classes():
    from graspjax.optimize.sweep import GraspStatus, grasp_status

    al = np.array([ALStatus.CONVERGED, ALStatus.MAX_ITERATIONS, ALStatus.MAX_ITERATIONS, ALStatus.INFEASIBLE,
                   ALStatus.NAN, ALStatus.CONVERGED, ALStatus.CONVERGED])
    checks = np.array([True, True, True, True, False, False, True])
    gfo = np.array([GFOStatus.CONVERGED] * 6 + [GFOStatus.INFEASIBLE])
    stat = np.array([1e-9, 1e-9, 1e-3, 1e-9, np.nan, 1e-9, 1e-9])
    comp = np.zeros(7)
    got = grasp_status(al, checks, gfo, stat, comp, 1e-6)
    assert [GraspStatus(int(c)).name for c in got] == ["CONVERGED", "CONVERGED", "FEASIBLE_AT_BUDGET", "INFEASIBLE",
                                                       "NAN", "INFEASIBLE", "INFEASIBLE"]
    assert GraspStatus.ok(got).tolist() == [True, True, True, False, False, False, False]


def test_face_excess_is_the_projects_into_a_face_predicate():
    """face_excess <= 0 exactly where a point projects into a face of the box at least ``margin``
    from its edges (brute force: at most one coordinate beyond its half extent less the margin)."""
    from graspjax.optimize.formulations import face_excess

    rng = np.random.default_rng(0)
    box = graspjax.box([0.02, 0.03, 0.04], position=[0.01, -0.02, 0.03], orientation=[0.3, -0.2, 0.5])
    R, c, h = np.asarray(box.rotation), np.asarray(box.position), np.asarray(box.half_extents)
    margin = 0.002
    pts = c + rng.uniform(-0.06, 0.06, size=(4000, 3))
    got = np.asarray(face_excess(box, jnp.asarray(pts), margin))
    u = (pts - c) @ R
    beyond = np.abs(u) > h - margin
    expected_inside = beyond.sum(axis=1) <= 1
    assert np.array_equal(got <= 0, expected_inside)
    # its value is the second largest excess
    e = np.sort(np.abs(u) - h + margin, axis=1)
    np.testing.assert_allclose(got, e[:, 1], rtol=0, atol=_ATOL_FACE_EXCESS_M)


@pytest.mark.slow
def test_box_grasps_touch_faces_not_edges(tmp_path):
    """A box sweep's feasible grasps (face contacts by default) have every contact point on a face
    at least face_margin from its edges, checked in NumPy from the contact points alone; with
    edge_contacts = true the face rows are gone (the problem is the unconstrained one)."""
    # 1 mm (the default before 5 mm): 8 restarts of seed 0 then give feasible grasps (7 here). The
    # face rows are the same with non-penetration on or off, so the thesis' constraints suffice:
    # their program compiles in a third of the collision-free one's time (35 s against ~110 s in CI)
    cfg = load_config(CONFIGS / "box_4x6x8cm.toml").replace(sweep={"restarts": 8, "seed": 0}, **THESIS,
                                                           constraints={"face_margin": 1e-3})
    res = sweep(cfg, history=False)
    assert res.feasible.any()
    box = build_problem(cfg).obj
    R, c, h = np.asarray(box.rotation), np.asarray(box.position), np.asarray(box.half_extents)
    margin = cfg.constraints.face_margin
    for b in np.flatnonzero(res.feasible):
        u = (res.p_world_contact[b] - c) @ R  # (nc, 3) contact points in the box frame
        on_face = np.isclose(np.abs(u), h, rtol=0, atol=TOL)
        assert np.all(on_face.sum(axis=1) == 1), u
        inner = np.where(on_face, -np.inf, np.abs(u) - h)
        assert np.all(inner.max(axis=1) <= -margin + TOL), inner
    assert np.all(res.checks.face[res.feasible] <= TOL)
    edges = build_problem(cfg.replace(constraints={"edge_contacts": True}))
    assert not edges.face_contacts
    assert np.isneginf(np.asarray(graspjax.check_grasps(edges, res.q[:1], res.wrist[:1], res.R_world_contact[:1],
                                                         res.f[:1]).face)).all()
