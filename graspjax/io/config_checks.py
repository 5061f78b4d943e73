"""The checks of a whole sweep configuration across its fields (host-side): the choices, ranges,
bounds and the reach of the hand, each failing with a ConfigError that names the field.

graspjax.io.config holds the tables (typed, frozen dataclasses), their loading and writing; it
calls check_values on every configuration it builds. This module imports nothing from it."""

from __future__ import annotations

import functools
import math
import pathlib

from graspjax.model import hand as hm
from graspjax.model.objects import COLLISION_MODELS
from graspjax.model.meshes import load_mesh
from graspjax.solvers.al_types import DIRECTIONS

__all__ = ["ConfigError", "check_values", "mesh_files", "FORMULATIONS", "OBJECT_TYPES", "CLEARANCE_MODELS", "MAX_RESTARTS",
           "MAX_ITERATION_BOUND", "MAX_MU", "MAX_OBJECT_DISTANCE"]

FORMULATIONS = ("surface", "joint", "synergy", "bilevel")


OBJECT_TYPES = ("cylinder", "sphere", "box", "ellipsoid", "mesh")


CLEARANCE_MODELS = ("analytic", "mjx")


class ConfigError(ValueError):
    """A configuration error: file, key and reason in one line."""


MAX_RESTARTS = 10_000_000  # x0 alone is ~3 GB at this size; split larger sweeps by seed


MAX_ITERATION_BOUND = 1_000_000  # outer x inner: int32 counters; the history keeps that many values per restart


MAX_MU = 1e3


MAX_OBJECT_DISTANCE = 2.0  # m: farther from the world origin is a unit slip (mm for m), not a grasp


@functools.cache
def _dlr_reach(fingertip_radius: float) -> tuple[float, float, float, float]:
    """(largest thumb-finger span, farthest fingertip reach along the palm normal x and along the
    fingers z of {W}, x of the palm's front face) of the DLR/HIT II [m] (host-side, cached)."""
    import numpy as np


    # NumPy float64 from the hand's parameters (graspjax.finger_reach of dlr_hit2 gives the same
    # numbers, but in JAX's default precision)
    p = hm.dlr_base_transforms()[:, :3, 3]
    reach = np.full(len(p), hm._DLR_DH_A[2] + hm._DLR_DH_A[3] + hm._DLR_DH_D[4] + fingertip_radius)
    span = float(np.max(np.linalg.norm(p[1:] - p[0], axis=1) + reach[0] + reach[1:]))
    front = float(hm._DLR_PALM_CENTER[0] + hm._DLR_PALM_HALF_EXTENTS[0])
    return span, float(np.max(p[:, 0] + reach)), float(np.max(p[:, 2] + reach)), front


@functools.lru_cache(maxsize=16)
def _file_hand(path: str, mtime_ns: int, tip_sites: tuple, wrist_body: str):
    """(hand, error message) of hand_from_mjcf (host-side, cached per file version and options)."""
    from graspjax.model.mjcf_hand import hand_from_mjcf

    try:
        hand = hand_from_mjcf(path, tip_sites=tip_sites or None, wrist_body=wrist_body or None)
    except ValueError as exc:
        return None, str(exc), None
    return hand, "", _file_hand_reach(hand)


def file_hand(cfg: "SweepConfig", fail):  # noqa: F821
    """The ``[hand] mjcf`` hand (MJCFHand, float64), or ``fail("hand.mjcf", ...)`` with the loader's message."""
    import pathlib

    path = pathlib.Path(cfg.hand.mjcf)
    if not path.is_file():
        fail("hand.mjcf", f"{path}: no such MJCF file")
    hand, message, reach = _file_hand(str(path), path.stat().st_mtime_ns, cfg.hand.tip_sites, cfg.hand.wrist_body)
    if hand is None:
        fail("hand.mjcf", message)
    return hand, reach


def _file_hand_reach(hand) -> tuple[float, float, float, float]:
    """_dlr_reach for a hand from a file (host-side, C MuJoCo): per finger, the base is its first
    joint's anchor and the reach the length of the chain anchor → anchor → … → tip (plus slide
    ranges and the tip radius), an upper bound of the tip's distance from the base at any posture;
    the palm's front face from its collision geoms (graspjax.model.mjcf_kinematics.palm_front)."""
    import mujoco
    import numpy as np

    from graspjax.model.mjcf_kinematics import palm_front

    model = mujoco.MjModel.from_xml_path(hand.source)
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    wb = data.body(hand.wrist_body)
    R_wb, p_wb = wb.xmat.reshape(3, 3), wb.xpos.copy()
    bases, reach = [], []
    for i, joints in enumerate(hand.finger_joints):
        pts = [R_wb.T @ (data.joint(j).xanchor - p_wb) for j in joints]
        tip = data.site(hand.tip_names[i]) if hand.tip_kinds[i] == "site" else data.body(hand.tip_names[i])
        pts.append(R_wb.T @ (tip.xpos - p_wb))
        slide = sum(float(np.ptp(model.joint(j).range)) for j in joints if model.joint(j).type == mujoco.mjtJoint.mjJNT_SLIDE)
        bases.append(pts[0])
        reach.append(float(np.sum(np.linalg.norm(np.diff(np.asarray(pts), axis=0), axis=1))) + slide
                     + float(np.asarray(hand.fingertip_radius)[i]))
    b, r = np.asarray(bases), np.asarray(reach)
    n = len(r)
    span = max((float(np.linalg.norm(b[i] - b[j]) + r[i] + r[j]) for i in range(n) for j in range(i + 1, n)), default=0.0)
    return span, float(np.max(b[:, 0] + r)), float(np.max(b[:, 2] + r)), palm_front(hand)


def _check_file_hand(cfg: "SweepConfig", fail):  # noqa: F821
    """A ``[hand] mjcf`` configuration: the file loads, the formulation and keys fit a file hand."""
    import numpy as np

    hand, reach = file_hand(cfg, fail)
    if cfg.problem.formulation in ("surface", "bilevel"):
        fail("problem.formulation", f"{cfg.problem.formulation!r} needs the built-in hand's closed-form inverse "
             "kinematics; a hand from an MJCF file takes 'joint' (4b) or 'synergy'")
    if cfg.problem.formulation == "synergy" and cfg.hand.synergies == "builtin":
        fail("hand.synergies", f"the built-in posture set is the DLR/HIT II's 15 joints; a hand from a file needs a CSV "
             f"of its own postures ({hand.n_q} joint angles per row, in the order {', '.join(hand.actuated_joint_names)})")
    if cfg.hand.n_synergies > hand.n_q:
        fail("hand.n_synergies", f"must be between 1 and the hand's {hand.n_q} actuated joints")
    if cfg.problem.non_penetration and float(np.min(np.asarray(hand.fingertip_radius))) <= 0:
        fail("hand.mjcf", f"{hand.source}: non-penetration needs a collision sphere at every fingertip (finger radii "
             f"{np.asarray(hand.fingertip_radius).tolist()} m); a point fingertip cannot touch the object without "
             "its link entering it")
    return hand, reach


def _succession(cfg: "SweepConfig", fail, names: tuple[str, ...], default_thumb: str):  # noqa: F821
    """The finger row's length and names, checking [hand] finger_row and thumb against the hand's fingers."""
    for n in cfg.hand.finger_row:
        if n not in names:
            fail("hand.finger_row", f"no finger {n!r} (the hand's fingers: {', '.join(names)})")
    if cfg.hand.thumb and cfg.hand.thumb not in names:
        fail("hand.thumb", f"no finger {cfg.hand.thumb!r} (the hand's fingers: {', '.join(names)})")
    thumb = cfg.hand.thumb or default_thumb
    if thumb in cfg.hand.finger_row:
        fail("hand.thumb", f"{thumb!r} is also in hand.finger_row")
    return list(cfg.hand.finger_row) or [n for n in names if n != thumb]


def _check_reach(cfg: "SweepConfig", fail) -> None:  # noqa: F821
    """The object out of the hand's reach (cheap, conservative bounds from the finger lengths):
    wider than any thumb-finger span, or placed by [sweep] beyond every fingertip at the start."""
    o = cfg.object
    distance = math.sqrt(math.fsum(v * v for v in o.position))
    if distance > MAX_OBJECT_DISTANCE:  # the sweep's free wrist would follow it; `graspjax grasp` rejects it
        fail("object.position", f"out of the hand's reach: the object is {distance:.3g} m from the world origin, "
             f"where the hand works (within {MAX_OBJECT_DISTANCE:g} m of it: the random starts, the scenes' floor "
             "and camera); positions are metres, not millimetres")
    r = cfg.hand.fingertip_radius
    if cfg.hand.mjcf:
        hand, (span, max_x, max_z, front) = _check_file_hand(cfg, fail)
        name = pathlib.Path(hand.source).name
        row = _succession(cfg, fail, hand.finger_names, next((t for t in ("thumb", "th") if t in hand.finger_names), ""))
    else:
        if r >= 0.105:  # dlr_hit2 itself rejects it with the finger length in the message
            fail("hand.fingertip_radius", "must be smaller than the fingers (0.105 m long)")
        span, max_x, max_z, front = _dlr_reach(r)
        name = "the DLR/HIT II"
        row = _succession(cfg, fail, hm.FINGER_NAMES, "thumb")
    if not cfg.hand.finger_order:
        row = []
    if o.files:
        _check_mesh_files(cfg, fail, lambda one, fail_one: _check_mesh_reach(one, fail_one, span, max_x, max_z, front,
                                                                             name, row))
        return
    if o.type == "mesh":
        _check_mesh_reach(cfg, fail, span, max_x, max_z, front, name, row)
        return
    key, width = {"cylinder": ("radius", 2 * o.radius), "sphere": ("radius", 2 * o.radius),
                  "box": ("half_extents", 2 * min(o.half_extents)), "ellipsoid": ("semi_axes", 2 * min(o.semi_axes))}[o.type]
    if width > span:
        fail(f"object.{key}", f"the {o.type} is out of the hand's reach: its smallest width {width:.4g} m exceeds "
             f"the largest finger-finger span of {name} ({span:.3f} m; metres, not millimetres?)")
    lo_standoff, lo_reach = cfg.sweep.standoff[0], cfg.sweep.reach[0]
    if front + lo_standoff > max_x:
        fail("sweep.standoff", f"every start puts the object's surface {lo_standoff} m or more in front of the palm, "
             f"beyond every fingertip (they reach {max_x - front:.3f} m in front of it)")
    # finger succession (eqs. 4.7, 4.14): index-middle, middle-ring and ring-pinky contacts at least
    # finger_gap apart along the wrist's y axis; no two contacts on the object are farther apart
    # than its largest extent, so a smaller object admits no grasp at all (e.g. the ⌀4 cm sphere
    # with the default 16 mm: 48 mm > 40 mm)
    extent = {"cylinder": math.hypot(o.height, 2 * o.radius), "sphere": 2 * o.radius,
              "box": 2 * math.sqrt(math.fsum(v * v for v in o.half_extents)), "ellipsoid": 2 * max(o.semi_axes)}[o.type]
    gap, k = cfg.constraints.finger_gap, max(len(row) - 1, 0)
    if k * gap > extent:
        fail("constraints.finger_gap", f"the finger succession (thesis eqs. 4.7, 4.14) puts {', '.join(row)} "
             f"{k} x {gap:g} m = {k * gap:.4g} m apart, more than the {o.type}'s largest extent ({extent:.4g} m): "
             "no grasp satisfies it; use a smaller finger_gap or a larger object")
    size = width / 2 if o.type in ("cylinder", "sphere") else \
        max(o.half_extents if o.type == "box" else o.semi_axes)
    if lo_reach - size > max_z:
        fail("sweep.reach", f"every start puts the object's centre {lo_reach} m along the fingers, beyond every "
             f"fingertip (they reach {max_z:.3f} m)")


def mesh_files(obj) -> list[str]:
    """The mesh files of an ``[object]`` table: ``[file]``, or the files that the glob ``files``
    matches (absolute, sorted by path; directories skipped; ``**`` matches subdirectories). Empty
    when the glob matches no file."""
    import glob
    import os

    if not obj.files:
        return [obj.file] if obj.file else []
    return sorted(f for f in glob.glob(obj.files, recursive=True) if os.path.isfile(f))


def _check_mesh_files(cfg: "SweepConfig", fail, check_one):  # noqa: F821
    """``[object] files``: a mesh type, not together with ``file``, at least one match and no more
    than the restarts; then ``check_one(cfg_of_one_file, fail)`` per file, its failures under the
    key object.files and naming the file."""
    import dataclasses

    o = cfg.object
    if o.type != "mesh":
        fail("object.files", f'a glob of mesh files needs type = "mesh", got type = {o.type!r}')
    if o.file:
        fail("object.files", "give either file (one mesh) or files (a glob of meshes), not both")
    files = mesh_files(o)
    if not files:
        fail("object.files", f"{o.files}: matches no file (a glob relative to the configuration file, or to the "
             "working directory for --objects)")
    if len(files) > cfg.sweep.restarts:
        fail("sweep.restarts", f"{cfg.sweep.restarts} restart(s) for the {len(files)} meshes of object.files: at least one "
             "per mesh")
    for f in files:
        one = dataclasses.replace(cfg, object=dataclasses.replace(o, file=f, files=""))

        def fail_one(key, reason, f=f):
            if key != "object.file":
                fail(key, reason)
            fail("object.files", reason if f in reason else f"{f}: {reason}")

        check_one(one, fail_one)


def _check_mesh(cfg: "SweepConfig", fail):  # noqa: F821
    """The mesh file loads and is a closed, outward-oriented solid of graspable size (ValueError
    of graspjax.model.meshes.load_mesh, naming the file and the problem)."""
    o = cfg.object
    if not o.file:
        fail("object.file", 'type = "mesh" needs file = "path/to/mesh.obj" (OBJ, STL, PLY; relative to the config file)')
    if not (o.scale > 0):
        fail("object.scale", "must be > 0")
    if o.density < 0:
        fail("object.density", "must be >= 0 kg/m³ (0: use object.mass)")
    if not 16 <= o.resolution <= 512:
        fail("object.resolution", "must be between 16 and 512 grid nodes per axis")
    if cfg.problem.formulation in ("surface", "bilevel"):
        fail("problem.formulation", f"{cfg.problem.formulation!r} needs surface coordinates, which a mesh has not: "
             "use 'joint' (4b) or 'synergy'")
    try:
        return load_mesh(o.file, o.scale)
    except ValueError as exc:
        fail("object.file", str(exc))


def _check_mesh_reach(cfg, fail, span, max_x, max_z, front, name, row) -> None:
    """_check_reach for a mesh: its smallest bounding-box width against the thumb-finger span,
    its diagonal against the finger succession, its largest half width against the reach."""
    import numpy as np

    tm = _check_mesh(cfg, fail)
    extents = np.asarray(tm.extents, np.float64)
    width = float(extents.min())
    if width > span:
        fail("object.file", f"the mesh is out of the hand's reach: its smallest width {width:.4g} m exceeds the "
             f"largest finger-finger span of {name} ({span:.3f} m; a file in millimetres needs scale = 0.001)")
    lo_standoff, lo_reach = cfg.sweep.standoff[0], cfg.sweep.reach[0]
    if front + lo_standoff > max_x:
        fail("sweep.standoff", f"every start puts the object's surface {lo_standoff} m or more in front of the palm, "
             f"beyond every fingertip (they reach {max_x - front:.3f} m in front of it)")
    extent = float(np.linalg.norm(extents))
    gap, k = cfg.constraints.finger_gap, max(len(row) - 1, 0)
    if k * gap > extent:
        fail("constraints.finger_gap", f"the finger succession (thesis eqs. 4.7, 4.14) puts {', '.join(row)} "
             f"{k} x {gap:g} m = {k * gap:.4g} m apart, more than the mesh's largest extent ({extent:.4g} m)")
    if lo_reach - 0.5 * float(extents.max()) > max_z:
        fail("sweep.reach", f"every start puts the object's centre {lo_reach} m along the fingers, beyond every "
             f"fingertip (they reach {max_z:.3f} m)")


def check_values(cfg: "SweepConfig", source: str) -> None:  # noqa: F821 (graspjax.io.config.SweepConfig)
    def fail(key, reason):
        raise ConfigError(f"{source}: {key}: {reason}")

    if cfg.problem.formulation not in FORMULATIONS:
        fail("problem.formulation", f"must be one of {', '.join(FORMULATIONS)}, got {cfg.problem.formulation!r}")
    if cfg.problem.clearance not in CLEARANCE_MODELS:
        fail("problem.clearance", f"must be one of {', '.join(CLEARANCE_MODELS)}, got {cfg.problem.clearance!r}")
    if cfg.problem.clearance == "mjx" and not cfg.problem.non_penetration:
        fail("problem.clearance", "'mjx' is a non-penetration model: it needs problem.non_penetration = true")
    if cfg.object.type not in OBJECT_TYPES:
        fail("object.type", f"must be one of {', '.join(OBJECT_TYPES)}, got {cfg.object.type!r}")
    if cfg.object.collision not in COLLISION_MODELS:
        fail("object.collision", f"must be one of {', '.join(COLLISION_MODELS)} (a mesh's MuJoCo/MJX collision model: "
             f"convex parts or the convex hull), got {cfg.object.collision!r}")
    if cfg.problem.formulation in ("surface", "bilevel") and cfg.object.type == "box":
        fail("object.type", f"formulation {cfg.problem.formulation!r} needs surface coordinates (cylinder, sphere or ellipsoid)")
    for key in ("force", "manipulability", "task", "disturbance"):
        if getattr(cfg.objective, key) < 0:
            fail(f"objective.{key}", "weights must be >= 0")
    ob = cfg.objective
    if ob.force + ob.manipulability + ob.task + ob.disturbance <= 0:
        fail("objective", "at least one weight must be positive")
    if not 0 < ob.disturbance_accel <= 1e3:
        fail("objective.disturbance_accel", "must be > 0 and <= 1000 m/s² (the pushes are m × disturbance_accel)")
    if ob.disturbance > 0 and cfg.problem.formulation == "bilevel":
        fail("objective.disturbance", "is not available for the bilevel formulation: its pushes' exact GFOs have no "
             "solution wherever the contacts are not force-closed, as at most random starts; use 'surface' or 'joint'")
    t = cfg.task
    for group in ("force", "velocity"):
        n = len(getattr(t, f"{group}_directions"))
        for key in ("weights", "signs"):
            if len(getattr(t, f"{group}_{key}")) != n:
                fail(f"task.{group}_{key}", f"needs one entry per direction ({n})")
        if any(w < 0 for w in getattr(t, f"{group}_weights")):
            fail(f"task.{group}_weights", "must be >= 0")
        if any(s not in (-1.0, 1.0) for s in getattr(t, f"{group}_signs")):
            fail(f"task.{group}_signs", "entries must be +1 or -1")
        if any(math.fsum(v * v for v in d) <= 0 for d in getattr(t, f"{group}_directions")):
            fail(f"task.{group}_directions", "directions must be non-zero")
    if cfg.objective.task > 0 and not (t.force_directions or t.velocity_directions):
        fail("objective.task", "is positive but [task] has no directions")
    if cfg.problem.formulation == "bilevel" and cfg.objective.task > 0:
        fail("objective.task", "the bilevel formulation supports the force and manipulability terms only")
    if cfg.hand.fingertip_radius < 0:
        fail("hand.fingertip_radius", "must be >= 0")
    if cfg.problem.non_penetration and cfg.hand.fingertip_radius <= 0 and not cfg.hand.mjcf:  # a file hand: its tips
        fail("hand.fingertip_radius", "non-penetration needs a fingertip sphere (> 0): a point fingertip cannot "
             "touch the object without its distal link entering it")
    if not 1 <= cfg.hand.n_synergies <= (15 if not cfg.hand.mjcf else 1000):  # a file hand: <= its n_q, below
        fail("hand.n_synergies", "must be between 1 and 15")
    if cfg.hand.stiffness <= 0:
        fail("hand.stiffness", "must be > 0")
    o = cfg.object
    for key in ("radius", "height", "mass"):
        if getattr(o, key) <= 0:
            fail(f"object.{key}", "must be > 0")
    for key in ("half_extents", "semi_axes"):
        if any(v <= 0 for v in getattr(o, key)):
            fail(f"object.{key}", "entries must be > 0")
    if not 0 < cfg.contact.mu <= MAX_MU:
        fail("contact.mu", f"must be > 0 and <= {MAX_MU:g} (a friction coefficient; larger is a typing mistake)")
    g2 = math.fsum(v * v for v in cfg.contact.gravity)
    if g2 <= 0:
        fail("contact.gravity", "must be non-zero (the weight is the external wrench)")
    if not math.isfinite(o.mass * math.sqrt(g2)) or o.mass * math.sqrt(g2) > 1e6:
        fail("object.mass", "the weight (mass × |gravity|) must be below 1e6 N")
    if cfg.constraints.finger_gap < 0:
        fail("constraints.finger_gap", "must be >= 0")
    fm = cfg.constraints.face_margin
    if not (math.isfinite(fm) and fm >= 0):
        fail("constraints.face_margin", "must be a finite number >= 0 [m]")
    if o.type == "box" and not cfg.constraints.edge_contacts and fm >= min(sorted(o.half_extents)[1:]):
        fail("constraints.face_margin", f"{fm} m leaves no face of the box to touch (its half extents are "
             f"{list(o.half_extents)} m)")
    s = cfg.solver
    if s.outer_iterations < 1 or s.inner_iterations < 1:
        fail("solver.outer_iterations" if s.outer_iterations < 1 else "solver.inner_iterations", "must be >= 1")
    if s.outer_iterations * s.inner_iterations > MAX_ITERATION_BOUND:
        fail("solver.inner_iterations", f"outer_iterations × inner_iterations must be <= {MAX_ITERATION_BOUND:,} "
             "(int32 iteration counters; the history keeps that many values per restart)")
    if s.penalty != "auto" and s.penalty <= 0:
        fail("solver.penalty", 'must be "auto" or a number > 0')
    if s.tol <= 0 or s.growth <= 1:
        fail("solver.tol" if s.tol <= 0 else "solver.growth", "tol must be > 0, growth > 1")
    if not 0 <= s.lanes <= MAX_RESTARTS:
        fail("solver.lanes", f"must be between 0 (one lane per restart) and {MAX_RESTARTS:,}")
    if s.stall_window < 0:  # a window longer than an inner solve never closes: no test, as with 0
        fail("solver.stall_window", "must be >= 0 (0: no stall test)")
    if not (math.isfinite(s.stall_rtol) and s.stall_rtol >= 0):
        fail("solver.stall_rtol", "must be a finite number >= 0")
    if not 0 <= s.polish_steps <= 100:
        fail("solver.polish_steps", "must be between 0 (no restoration steps) and 100")
    if not (math.isfinite(s.kkt_tol) and s.kkt_tol > 0):
        fail("solver.kkt_tol", "must be a finite number > 0")
    if not (math.isfinite(s.handoff_violation) and 0 <= s.handoff_violation <= 1.0):
        fail("solver.handoff_violation", "must be a number between 0 (off) and 1")
    if s.handoff_violation > 0 and s.polish_steps == 0:
        fail("solver.handoff_violation", "needs polish_steps > 0 (the polish takes a handed-off grasp to tol)")
    if s.direction not in DIRECTIONS:
        fail("solver.direction", f"expected one of {', '.join(map(repr, DIRECTIONS))}, got {s.direction!r}")
    w = cfg.sweep
    if not 1 <= w.restarts <= MAX_RESTARTS:
        fail("sweep.restarts", f"must be between 1 and {MAX_RESTARTS:,} (split larger sweeps over seeds)")
    if w.seed < 0:
        fail("sweep.seed", "must be >= 0")
    for key in ("standoff", "reach"):
        lo, hi = getattr(w, key)
        if not (0 <= lo <= hi):
            fail(f"sweep.{key}", "must be [min, max] with 0 <= min <= max")
    if w.tilt < 0:
        fail("sweep.tilt", "must be >= 0")
    _check_reach(cfg, fail)
    try:
        cfg.contact_check.validate(f"{source}: contact_check")
        cfg.physics.validate(f"{source}: physics")
    except ConfigError as exc:
        raise ConfigError(str(exc)) from None
