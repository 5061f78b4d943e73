"""Sweep configurations: TOML files validated into typed, frozen dataclasses (host-side).

A configuration file has the tables below; every key is optional and defaults to the value
shown by ``graspjax sweep --print-config``. Unknown tables or keys, wrong types and impossible
values raise :class:`ConfigError` (a ``ValueError``) naming the file, the key and the reason,
before anything is traced.

========================= ===================================================================
table                     keys
========================= ===================================================================
``[problem]``             ``formulation`` ("surface" = thesis 4a, "joint" = 4b, "synergy" = ch. 5,
                          "bilevel" = 4a with the exact GFO as inner problem), ``non_penetration``
                          (links with their thickness outside the object and clear of each other
                          and the palm; default on), ``clearance`` ("analytic": graspjax's exact
                          capsule/box distances, the default; "mjx": MJX's own collision distances
                          of the check model as the constraints), ``label`` (free text)
``[objective]``           weights ``force`` (wF), ``manipulability`` (wM, term wM·M_ref/M),
                          ``task`` (wC, ch. 6: z = wF F + wC C), ``disturbance`` (wD, not in the
                          thesis: + wD max_k F(f_k), the contact forces that resist each of the
                          physics test's pushes m × ``disturbance_accel`` [m/s²] along ±x, ±y, ±z,
                          each with its own λ_k and friction cones; default 0 = off)
``[task]``                ``force_directions``/``velocity_directions`` (lists of 6-vectors),
                          ``*_weights``, ``*_signs`` (±1: the exponent of α, β in eq. 2.53; z
                          minimizes C, so -1 asks for a large ratio along that direction)
``[hand]``                ``fingertip_radius`` [m], ``synergies`` ("builtin" or a CSV path of
                          postures, one row of 15 joint angles [rad] per posture), ``n_synergies``,
                          ``stiffness`` k [N/m] (K = k I, ch. 5)
``[object]``              ``type`` (cylinder, sphere, box, ellipsoid), ``radius``, ``height``,
                          ``half_extents``, ``semi_axes``, ``position``, ``orientation`` (X-Y-Z fixed
                          angles [rad]), ``mass`` [kg]
``[contact]``             ``mu``, ``gravity`` [m/s²]
``[constraints]``         ``finger_gap`` [m] (the thesis' finger succession: neighbouring contacts
                          at least this far apart, in the order index-middle-ring-pinky along the
                          hand's spread axis), ``face_margin`` [m] and ``edge_contacts`` (on a
                          box every fingertip touches a face at least face_margin from its edges,
                          so the contact normal is the face normal; ``edge_contacts = true``
                          allows edge and corner contacts, and the summary says so)
``[solver]``              ``outer_iterations``, ``inner_iterations``, ``tol``, ``penalty`` (the
                          initial AL penalty ρ₀, or "auto": :func:`initial_penalty`),
                          ``growth``, ``lanes`` (0: one solver lane per restart of a chunk; N: the
                          chunk's restarts stream through N lanes, a finished lane taking the
                          next restart at once), ``stall_window``, ``stall_rtol`` (an inner solve
                          stops once L fell by at most stall_rtol × max(1, |L|) over that many
                          steps; window 0 turns the test off), ``polish_steps`` (Gauss-Newton
                          restoration steps onto the active constraints after the last outer
                          iteration; 0: none, which also compiles faster), ``handoff_violation``
                          (the outer loop also ends once an inner solve converged with the
                          violation at most this, and the polish finishes; 0: only at tol),
                          ``kkt_tol`` (the KKT test that "converged" means: relative
                          stationarity and complementarity at most this; default 1e-6)
``[contact_check]``       the MJX contact check (:mod:`graspjax.verify.mjx_check`): ``enabled``,
                          ``penetration_tol`` [m], ``tip_gap_tol`` [m], ``report_range`` [m],
                          ``unsupported`` ("analytic" or "raise": geom pairs MJX lacks)
``[physics]``             physics validation (:mod:`graspjax.verify.physics`, ``graspjax evaluate``):
                          ``squeeze`` [m], ``kp`` [N m/rad], ``squeeze_time``, ``force_time`` [s],
                          ``force_accel`` [m/s²], ``max_displacement`` [m], ``max_rotation``
                          [rad], ``timestep`` [s], ``threads``, ``best_k``, ``squeeze_mode``
                          ("internal": servo targets q + Jᵀ f_int / kp with a balanced internal
                          force; "normal": ``squeeze`` along the normals), ``squeeze_factor``,
                          ``impratio`` and ``noslip_iterations`` (MuJoCo's friction settings)
``[sweep]``               ``restarts``, ``seed``, ``standoff`` [m] (gap between palm and object at
                          the start, [min, max]), ``reach`` [m] (object centre along the fingers,
                          [min, max]), ``tilt`` [rad] (random tilt of the hand's spread axis
                          against the cylinder axis)
========================= ===================================================================

Longer than 500 lines: the whole configuration schema -- every table's dataclass, its defaults and
its host-side validation with one message per field -- stays in one module, so that a field and
its check cannot drift apart.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import pathlib
import tomllib
from typing import Any

from graspjax.model import hand as hm

__all__ = ["ConfigError", "SweepConfig", "ContactCheckConfig", "PhysicsConfig", "load_config", "config_from_dict", "config_to_dict",
           "initial_penalty", "FORMULATIONS"]

FORMULATIONS = ("surface", "joint", "synergy", "bilevel")
OBJECT_TYPES = ("cylinder", "sphere", "box", "ellipsoid")
CLEARANCE_MODELS = ("analytic", "mjx")


class ConfigError(ValueError):
    """A configuration error: file, key and reason in one line."""


@dataclasses.dataclass(frozen=True)
class ProblemConfig:
    formulation: str = "joint"
    non_penetration: bool = True
    clearance: str = "analytic"
    label: str = "default: 4b joint angles, ⌀4 cm cylinder, collision-free"


@dataclasses.dataclass(frozen=True)
class ObjectiveConfig:
    force: float = 1.0
    manipulability: float = 0.0
    task: float = 0.0
    disturbance: float = 0.0
    disturbance_accel: float = 10.0


@dataclasses.dataclass(frozen=True)
class TaskConfig:
    force_directions: tuple = ()
    force_weights: tuple = ()
    force_signs: tuple = ()
    velocity_directions: tuple = ()
    velocity_weights: tuple = ()
    velocity_signs: tuple = ()


@dataclasses.dataclass(frozen=True)
class HandConfig:
    fingertip_radius: float = 0.010
    synergies: str = "builtin"
    n_synergies: int = 5
    stiffness: float = 1e5


@dataclasses.dataclass(frozen=True)
class ObjectConfig:
    type: str = "cylinder"
    radius: float = 0.02
    height: float = 0.15
    half_extents: tuple = (0.02, 0.05, 0.02)
    semi_axes: tuple = (0.02, 0.04, 0.02)
    position: tuple = (0.0, 0.0, 0.0)
    orientation: tuple = (0.0, 0.0, 0.0)
    mass: float = 2.0 / 9.81


@dataclasses.dataclass(frozen=True)
class ContactConfig:
    mu: float = 0.8
    gravity: tuple = (0.0, -9.81, 0.0)


@dataclasses.dataclass(frozen=True)
class ConstraintConfig:
    finger_gap: float = 0.016
    edge_contacts: bool = False
    face_margin: float = 0.001


@dataclasses.dataclass(frozen=True)
class SolverConfig:
    outer_iterations: int = 4
    inner_iterations: int = 300
    tol: float = 1e-7
    penalty: float | str = "auto"
    growth: float = 10.0
    lanes: int = 0
    stall_window: int = 25
    stall_rtol: float = 1e-7
    polish_steps: int = 4
    handoff_violation: float = 0.0
    kkt_tol: float = 1e-6


@dataclasses.dataclass(frozen=True)
class SamplingConfig:
    restarts: int = 32
    seed: int = 0
    standoff: tuple = (0.01, 0.04)
    reach: tuple = (0.07, 0.11)
    tilt: float = 0.35


@dataclasses.dataclass(frozen=True)
class ContactCheckConfig:
    """The ``[contact_check]`` table: the MJX contact check of :mod:`graspjax.verify.mjx_check`.

    Attributes:
      enabled: run the check on a sweep's grasps (``graspjax sweep``).
      penetration_tol: [m] overlap tolerated (MJX's SDF colliders are approximate).
      tip_gap_tol: [m] largest fingertip-surface gap that counts as touching.
      report_range: [m] geom-margin range of the check model and probe range (box objects).
      unsupported: "analytic" (geom pairs MJX lacks -- the palm against a cylinder or an
        ellipsoid -- are measured by graspjax.grasp.clearance, and the summary says so) or "raise".
    """

    enabled: bool = True
    penetration_tol: float = 5e-4
    tip_gap_tol: float = 1e-3
    report_range: float = 0.02
    unsupported: str = "analytic"

    def validate(self, where: str = "contact_check") -> None:
        """Raise :class:`ConfigError` naming ``where.key`` for an impossible value."""
        for name in ("penetration_tol", "tip_gap_tol", "report_range"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"{where}.{name}: must be finite and > 0, got {v!r}")
        if self.tip_gap_tol >= self.report_range:
            raise ConfigError(f"{where}.tip_gap_tol: must be < report_range ({self.report_range})")
        if self.unsupported not in ("analytic", "raise"):
            raise ConfigError(f"{where}.unsupported: must be 'analytic' or 'raise', got {self.unsupported!r}")


@dataclasses.dataclass(frozen=True)
class PhysicsConfig:
    """Parameters of the protocol (the ``[physics]`` table of a sweep configuration).

    Attributes:
      squeeze_mode: how the grip is commanded before the pushes (graspjax.verify.physics):
        "internal" (default) -- servo targets q + Jᵀ f_int / kp, f_int a balanced internal force
        (G f_int = 0, inside the friction cones) from the exact-cone GFO of the six pushes, scaled
        by ``squeeze_factor``; "normal" -- every fingertip target ``squeeze`` further along its
        inward normal (the protocol before issue 33).
      squeeze_factor: ["internal"] c of f_int = c × ½ Σ_k f_k*, f_k* the GFO optimum of push k;
        the default 1 is the least grip of that form that leaves every push a force in the cones.
      squeeze: ["normal"] [m] how far inside the surface the fingertip targets are commanded.
      kp: [N m/rad] gain of the 15 finger position servos in the simulation (the MJCF's own
        2 N m/rad lets every grasp slip; 20 N m/rad with a 2 mm squeeze presses a fingertip
        with a few N, within the DLR/HIT II's ~10 N).
      squeeze_time: [s] simulated time of the squeeze before the first push.
      force_time: [s] duration of each push (2 s).
      force_accel: [m/s²] the push is mass × this (10 m/s²).
      max_displacement: [m] largest allowed movement of the object's centre (5 cm).
      max_rotation: [rad] largest allowed rotation of the object (15°).
      timestep: [s] MuJoCo time step.
      impratio: MuJoCo's ratio of frictional to normal constraint impedance (elliptic cones); > 1
        makes friction stiffer, so that a held object does not creep (MuJoCo's soft friction lets
        a tangential load slide it slowly); DexGraspBench uses 10.
      noslip_iterations: iterations of MuJoCo's no-slip solver after the main one (0: off);
        DexGraspBench uses 2.
      threads: rollout threads (0: the machine's CPU count).
      best_k: also report the pass rates of the k best grasps (by objective).
    """

    squeeze_mode: str = "internal"
    squeeze_factor: float = 1.0
    squeeze: float = 0.002
    kp: float = 20.0
    squeeze_time: float = 0.3
    force_time: float = 2.0
    force_accel: float = 10.0
    max_displacement: float = 0.05
    max_rotation: float = math.radians(15.0)
    timestep: float = 0.002
    impratio: float = 10.0
    noslip_iterations: int = 2
    threads: int = 0
    best_k: int = 10

    def validate(self, where: str = "physics") -> None:
        """Raise :class:`ConfigError` naming ``where.key`` for an impossible value."""
        if self.squeeze_mode not in ("internal", "normal"):
            raise ConfigError(f"{where}.squeeze_mode: must be 'internal' or 'normal' "
                              f"(internal: balanced internal forces of the grasp; normal: fingertips "
                              f"`squeeze` m along the inward normal), got {self.squeeze_mode!r}")
        if not (isinstance(self.squeeze_factor, (int, float)) and math.isfinite(self.squeeze_factor)
                and self.squeeze_factor > 0):
            raise ConfigError(f"{where}.squeeze_factor: must be finite and > 0, got {self.squeeze_factor!r}")
        if not (math.isfinite(self.squeeze) and self.squeeze >= 0):
            raise ConfigError(f"{where}.squeeze: must be finite and >= 0, got {self.squeeze!r}")
        for name in ("kp", "squeeze_time", "force_time", "force_accel", "max_displacement", "max_rotation", "timestep"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"{where}.{name}: must be finite and > 0, got {v!r}")
        if self.max_rotation >= math.pi:
            raise ConfigError(f"{where}.max_rotation: must be < π, got {self.max_rotation!r}")
        if self.timestep > min(self.squeeze_time, self.force_time):
            raise ConfigError(f"{where}.timestep: must not exceed squeeze_time and force_time")
        if not (math.isfinite(self.impratio) and self.impratio >= 1):
            raise ConfigError(f"{where}.impratio: must be finite and >= 1 (MuJoCo's frictional-to-normal impedance "
                              f"ratio), got {self.impratio!r}")
        if not 0 <= self.noslip_iterations <= 1000:
            raise ConfigError(f"{where}.noslip_iterations: must be >= 0 and <= 1000, got {self.noslip_iterations!r}")
        if self.threads < 0:
            raise ConfigError(f"{where}.threads: must be >= 0, got {self.threads!r}")
        if self.best_k < 1:
            raise ConfigError(f"{where}.best_k: must be >= 1, got {self.best_k!r}")


@dataclasses.dataclass(frozen=True)
class SweepConfig:
    """A whole sweep: problem, objective, task, hand, object, contact, constraints, solver, sweep."""

    problem: ProblemConfig = ProblemConfig()
    objective: ObjectiveConfig = ObjectiveConfig()
    task: TaskConfig = TaskConfig()
    hand: HandConfig = HandConfig()
    object: ObjectConfig = ObjectConfig()
    contact: ContactConfig = ContactConfig()
    constraints: ConstraintConfig = ConstraintConfig()
    solver: SolverConfig = SolverConfig()
    sweep: SamplingConfig = SamplingConfig()
    contact_check: ContactCheckConfig = ContactCheckConfig()
    physics: PhysicsConfig = PhysicsConfig()

    def replace(self, **tables) -> "SweepConfig":
        """A copy with some keys changed: ``cfg.replace(sweep={"restarts": 8})``."""
        d = config_to_dict(self)
        for table, values in tables.items():
            d.setdefault(table, {}).update(values)
        return config_from_dict(d, "replace()")


_TABLE_TYPES = {
    "problem": ProblemConfig, "objective": ObjectiveConfig, "task": TaskConfig, "hand": HandConfig,
    "object": ObjectConfig, "contact": ContactConfig, "constraints": ConstraintConfig, "solver": SolverConfig,
    "sweep": SamplingConfig, "contact_check": ContactCheckConfig, "physics": PhysicsConfig,
}

# shapes of the list-valued keys: an int is a fixed length, "n6" a list of 6-vectors, "n" any length
_LIST_SHAPES = {
    ("task", "force_directions"): "n6", ("task", "velocity_directions"): "n6",
    ("task", "force_weights"): "n", ("task", "velocity_weights"): "n",
    ("task", "force_signs"): "n", ("task", "velocity_signs"): "n",
    ("object", "half_extents"): 3, ("object", "semi_axes"): 3, ("object", "position"): 3,
    ("object", "orientation"): 3, ("contact", "gravity"): 3, ("sweep", "standoff"): 2, ("sweep", "reach"): 2,
}


def _number(value, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{where}: expected a number, got {type(value).__name__}")
    try:
        value = float(value)
    except OverflowError:
        raise ConfigError(f"{where}: too large, got an integer of {len(str(value))} digits") from None
    if not math.isfinite(value):
        raise ConfigError(f"{where}: must be finite, got {value}")
    return value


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


def _check_reach(cfg: "SweepConfig", fail) -> None:
    """The object out of the hand's reach (cheap, conservative bounds from the finger lengths):
    wider than any thumb-finger span, or placed by [sweep] beyond every fingertip at the start."""
    o = cfg.object
    distance = math.sqrt(math.fsum(v * v for v in o.position))
    if distance > MAX_OBJECT_DISTANCE:  # the sweep's free wrist would follow it; `graspjax grasp` rejects it
        fail("object.position", f"out of the hand's reach: the object is {distance:.3g} m from the world origin, "
             f"where the hand works (within {MAX_OBJECT_DISTANCE:g} m of it: the random starts, the scenes' floor "
             "and camera); positions are metres, not millimetres")
    r = cfg.hand.fingertip_radius
    if r >= 0.105:  # dlr_hit2 itself rejects it with the finger length in the message
        fail("hand.fingertip_radius", "must be smaller than the fingers (0.105 m long)")
    span, max_x, max_z, front = _dlr_reach(r)
    key, width = {"cylinder": ("radius", 2 * o.radius), "sphere": ("radius", 2 * o.radius),
                  "box": ("half_extents", 2 * min(o.half_extents)), "ellipsoid": ("semi_axes", 2 * min(o.semi_axes))}[o.type]
    if width > span:
        fail(f"object.{key}", f"the {o.type} is out of the hand's reach: its smallest width {width:.4g} m exceeds "
             f"the largest thumb-finger span of the DLR/HIT II ({span:.3f} m; metres, not millimetres?)")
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
    gap = cfg.constraints.finger_gap
    if 3 * gap > extent:
        fail("constraints.finger_gap", f"the finger succession (thesis eqs. 4.7, 4.14) puts index, middle, ring and pinky "
             f"3 x {gap:g} m = {3 * gap:.4g} m apart, more than the {o.type}'s largest extent ({extent:.4g} m): "
             "no grasp satisfies it; use a smaller finger_gap or a larger object")
    size = width / 2 if o.type in ("cylinder", "sphere") else \
        max(o.half_extents if o.type == "box" else o.semi_axes)
    if lo_reach - size > max_z:
        fail("sweep.reach", f"every start puts the object's centre {lo_reach} m along the fingers, beyond every "
             f"fingertip (they reach {max_z:.3f} m)")


def _convert(table: str, key: str, value, default, where: str):
    if (table, key) == ("solver", "penalty"):  # "auto" or a number
        if value == "auto":
            return value
        if isinstance(value, str):
            raise ConfigError(f'{where}: expected "auto" or a number, got the string {value!r}')
        return _number(value, where)
    shape = _LIST_SHAPES.get((table, key))
    if shape is not None:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where}: expected a list, got {type(value).__name__}")
        if shape == "n6":
            out = []
            for i, row in enumerate(value):
                if not isinstance(row, (list, tuple)) or len(row) != 6:
                    raise ConfigError(f"{where}[{i}]: expected a list of 6 numbers (a wrench or twist direction)")
                out.append(tuple(_number(v, f"{where}[{i}]") for v in row))
            return tuple(out)
        if isinstance(shape, int) and len(value) != shape:
            raise ConfigError(f"{where}: expected {shape} numbers, got {len(value)}")
        return tuple(_number(v, where) for v in value)
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {type(value).__name__}")
        return value
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: expected an integer, got {type(value).__name__}")
        return value
    if isinstance(default, float):
        return _number(value, where)
    if isinstance(default, str):
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {type(value).__name__}")
        return value
    raise AssertionError(f"unhandled key {table}.{key}")  # pragma: no cover


def _check_values(cfg: SweepConfig, source: str) -> None:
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
    if cfg.problem.non_penetration and cfg.hand.fingertip_radius <= 0:
        fail("hand.fingertip_radius", "non-penetration needs a fingertip sphere (> 0): a point fingertip cannot "
             "touch the object without its distal link entering it")
    if not 1 <= cfg.hand.n_synergies <= 15:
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


# The initial penalties that [solver] penalty = "auto" picks (initial_penalty says why)
AUTO_PENALTY = 3.0
AUTO_PENALTY_HARD = 10.0


def initial_penalty(cfg: "SweepConfig") -> float:
    """The initial augmented-Lagrangian penalty ρ₀ of a sweep (``[solver] penalty``).

    A number is used as it is. ``"auto"`` (the default) picks ρ₀ by problem class, from A/B runs on
    the same random starts (2-core AMD EPYC, float64; not a thesis setting, the thesis used fmincon):

    - **3** for the surface (4a), joint (4b) and bilevel formulations without pushes, ch. 6's
      task objective included. 4a under the thesis' constraints, 1024 restarts: 21 % fewer L-BFGS
      steps, 980 against 966 feasible, 62.6 against 51.2 feasible grasps/s; 4b: 14 % fewer steps,
      80.3 against 69.5/s. With non-penetration, 128 restarts: 4a 48 against 39 feasible, 4b ⌀6 cm
      78 against 73, ch. 6 task 89 against 61, the default sweep (256 restarts) 172 against 143,
      the ⌀4 cm sphere 89 against 87, the default box 81 against 77, the default ellipsoid 87
      against 88, with equal best F; the bilevel ⌀4 cm cylinder 43 against 43 (median F 1.134
      against 1.155 N) in 5 % fewer steps. (Measured with the halving line search before f7719ac.)
    - **10** with pushes in the objective (``[objective] disturbance`` > 0): the epigraph rows of
      the pushes did not reach the worst push's optimum with 3 (a feasible lane's t ended 1.1 %
      above it), and the ⌀4 cm sphere with pushes found 23 feasible grasps against 42 with 10.
    - **10** for the synergy formulation (ch. 5, ch. 6 with synergies: 36 against 35 and 17
      against 22 feasible with 3, no gain).
    """
    p = cfg.solver.penalty
    if p != "auto":
        return float(p)
    if cfg.objective.disturbance > 0 or cfg.problem.formulation == "synergy":
        return AUTO_PENALTY_HARD
    return AUTO_PENALTY


def config_from_dict(user: dict, source: str = "config") -> SweepConfig:
    """Validate a nested dict (as parsed from TOML) into a :class:`SweepConfig`."""
    if not isinstance(user, dict):
        raise ConfigError(f"{source}: expected a table of tables")
    tables = {}
    for table, values in user.items():
        if table not in _TABLE_TYPES:
            raise ConfigError(f"{source}: unknown table [{table}] (known: {', '.join(_TABLE_TYPES)})")
        if not isinstance(values, dict):
            raise ConfigError(f"{source}: [{table}] must be a table")
        cls = _TABLE_TYPES[table]
        defaults = cls()
        known = {f.name for f in dataclasses.fields(cls)}
        kw = {}
        for key, value in values.items():
            if key not in known:
                raise ConfigError(f"{source}: unknown key {table}.{key} (known: {', '.join(sorted(known))})")
            kw[key] = _convert(table, key, value, getattr(defaults, key), f"{source}: {table}.{key}")
        tables[table] = cls(**kw)
    cfg = SweepConfig(**tables)
    _check_values(cfg, source)
    return cfg


def load_config(path: str | pathlib.Path | None) -> SweepConfig:
    """Read and validate a TOML configuration (``None``: the built-in default sweep)."""
    if path is None:
        return SweepConfig()
    path = str(path)
    try:
        with open(path, "rb") as fh:
            user = tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise ConfigError(f"{path}: is a directory, not a TOML file") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not a text file (byte {exc.start} is not UTF-8; a TOML file is UTF-8 text)") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML ({exc})") from None
    except OSError as exc:
        raise ConfigError(f"{path}: unreadable ({exc.strerror or exc})") from None
    return config_from_dict(user, path)


def _plain(v: Any):
    if isinstance(v, tuple):
        return [_plain(x) for x in v]
    return v


def config_to_dict(cfg: SweepConfig) -> dict:
    """The configuration as a plain nested dict (JSON/TOML-serializable)."""
    return {name: {k: _plain(v) for k, v in dataclasses.asdict(getattr(cfg, name)).items()} for name in _TABLE_TYPES}


def config_to_toml(cfg: SweepConfig) -> str:
    """TOML text of a configuration (for ``graspjax sweep --print-config``)."""
    import json

    lines = []
    for table, values in config_to_dict(cfg).items():
        lines.append(f"[{table}]")
        for k, v in values.items():
            if isinstance(v, bool):
                lines.append(f"{k} = {'true' if v else 'false'}")
            else:
                # JSON numbers, lists and strings are TOML, except ASCII-only JSON's surrogate-pair
                # escapes of characters beyond U+FFFF and a literal DEL (found by tests/test_properties.py)
                lines.append(f"{k} = " + json.dumps(v, ensure_ascii=False).replace("\x7f", "\\u007f"))
        lines.append("")
    return "\n".join(lines)

