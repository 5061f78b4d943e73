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
                          ``stiffness`` k [N/m] (K = k I, ch. 5); ``mjcf`` (a hand from an MJCF
                          file, relative to the configuration file; docs/adding-a-hand.md),
                          ``tip_sites``, ``wrist_body``; the finger succession's ``finger_row``
                          (fingers along the wrist's +y), ``thumb``, ``finger_order`` (on/off)
``[object]``              ``type`` (cylinder, sphere, box, ellipsoid, mesh), ``radius``, ``height``,
                          ``half_extents``, ``semi_axes``, ``position``, ``orientation`` (X-Y-Z fixed
                          angles [rad]), ``mass`` [kg]; for a mesh ``file`` (OBJ/STL/PLY, relative
                          to the configuration file) or ``files`` (a glob, relative to it: one sweep
                          over every matching mesh, the restarts split between them; docs/sweeps.md),
                          ``scale``, ``density`` [kg/m³] (> 0 replaces ``mass``), ``resolution``,
                          ``collision`` ("coacd" convex parts or "hull", MuJoCo/MJX's collision
                          model; docs/meshes.md)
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
                          stationarity and complementarity at most this; default 1e-6),
                          ``direction`` (the inner steps: "lbfgs", the default, or "bfgs",
                          dense BFGS)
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

The checks across fields (choices, ranges, the hand's reach) are in :mod:`graspjax.io.config_checks`.

Longer than 500 lines: the table above documents every key, and the tables, their parsing and their
TOML round trip are one unit.
"""

from __future__ import annotations

import dataclasses
import math
import pathlib
import tomllib
from typing import Any

from graspjax.io.config_checks import ConfigError, check_values, mesh_files

__all__ = ["ConfigError", "SweepConfig", "ContactCheckConfig", "PhysicsConfig", "load_config", "config_from_dict", "config_to_dict", "mesh_files",
           "initial_penalty"]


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
    # a hand from an MJCF file (docs/adding-a-hand.md; relative to the configuration file; "": the
    # built-in DLR/HIT II), its tip sites (default: the sites named <finger>_tip) and wrist body
    mjcf: str = ""
    tip_sites: tuple = ()
    wrist_body: str = ""
    # the finger succession (eqs. 4.7, 4.14): the fingers in their row along the wrist's +y axis, and
    # the thumb (kept finger_gap from every other contact); defaults: the DLR/HIT II's index, middle,
    # ring, pinky and thumb; for a file hand its fingers in file order less the one named "thumb" or
    # "th" (none: no thumb row); finger_order = false drops the rows
    finger_row: tuple = ()
    thumb: str = ""
    finger_order: bool = True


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
    # type = "mesh" (docs/meshes.md): the mesh file (relative to the configuration file), a scale on
    # its coordinates, a density [kg/m³] instead of the mass (0: use mass), the SDF grid's nodes per axis;
    # or files: a glob of mesh files (relative to the configuration file), one sweep over all of them
    # with the same scale, pose, mass or density and μ (graspjax.optimize.objects_sweep, docs/sweeps.md)
    file: str = ""
    files: str = ""
    scale: float = 1.0
    density: float = 0.0
    resolution: int = 128
    # MuJoCo/MJX collision model of a mesh: "coacd" (convex parts, graspjax.model.decomposition) or
    # "hull" (its convex hull); the primitives collide as themselves
    collision: str = "coacd"


@dataclasses.dataclass(frozen=True)
class ContactConfig:
    mu: float = 0.8
    gravity: tuple = (0.0, -9.81, 0.0)


@dataclasses.dataclass(frozen=True)
class ConstraintConfig:
    finger_gap: float = 0.016
    edge_contacts: bool = False
    face_margin: float = 0.005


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
    direction: str = "lbfgs"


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


# the named physics protocols: (object mass [kg] or None = the configured one, (μ tangential,
# torsional [m], rolling [m]) or None = the hand model's) -- docs/checks-and-physics.md
PHYSICS_PROTOCOLS = {"graspjax": (None, None), "dexgraspbench": (0.1, (0.6, 0.02, 0.0001))}


PHYSICS_ENGINES = ("auto", "c", "mjx")
MJX_PAIR_SETS = ("grasp", "object")  # graspjax.verify.mjx_physics.mjx_physics_xml(pairs=...)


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
      best_k: also report the pass rates of the k best grasps (ranked as the sweep ranks).
      protocol: "graspjax" (default: the object's configured mass, the hand model's friction μ 0.8
        and 0.02 N m torsional) or "dexgraspbench" (the DexGraspBench/BODex protocol: object mass
        0.1 kg, μ 0.6 tangential and 0.02 torsional on every geom; the same six pushes, 5 cm and
        15°), so that success rates compare with published ones (docs/checks-and-physics.md).
      engine: "auto" (default: the engine measured faster for the device -- "c" on every device
        measured so far, docs/checks-and-physics.md "Engines"), "c" (C MuJoCo, multi-threaded
        rollouts) or "mjx" (MuJoCo's JAX engine, all grasps × pushes batched).
      mjx_pairs: [mjx] the contact pairs MJX simulates: "grasp" (hand–object, links–palm and
        neighbouring fingers) or "object" (hand–object only; about 3× cheaper per step).
      mjx_iterations, mjx_tolerance: [mjx] the constraint solver's (CG) iteration bound and
        tolerance; C MuJoCo keeps MuJoCo's 100 and 1e-8. Every MJX world of a batch runs as many
        iterations as the slowest, so the bound sets the cost (20 iterations: 11× cheaper than 100).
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
    protocol: str = "graspjax"
    engine: str = "auto"
    mjx_pairs: str = "grasp"
    mjx_iterations: int = 100
    mjx_tolerance: float = 1e-8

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
        if self.protocol not in PHYSICS_PROTOCOLS:
            raise ConfigError(f"{where}.protocol: must be one of {', '.join(map(repr, PHYSICS_PROTOCOLS))}, "
                              f"got {self.protocol!r}")
        if self.engine not in PHYSICS_ENGINES:
            raise ConfigError(f"{where}.engine: must be one of {', '.join(map(repr, PHYSICS_ENGINES))} "
                              f"(auto: the engine measured faster for the device, c today), got {self.engine!r}")
        if self.mjx_pairs not in MJX_PAIR_SETS:
            raise ConfigError(f"{where}.mjx_pairs: must be one of {', '.join(map(repr, MJX_PAIR_SETS))}, "
                              f"got {self.mjx_pairs!r}")
        if not (isinstance(self.mjx_iterations, int) and 1 <= self.mjx_iterations <= 1000):
            raise ConfigError(f"{where}.mjx_iterations: must be an integer from 1 to 1000, got {self.mjx_iterations!r}")
        if not (math.isfinite(self.mjx_tolerance) and 0 < self.mjx_tolerance < 1):
            raise ConfigError(f"{where}.mjx_tolerance: must be finite, > 0 and < 1, got {self.mjx_tolerance!r}")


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


_STRING_LISTS = {("hand", "tip_sites"), ("hand", "finger_row")}


def _convert(table: str, key: str, value, default, where: str):
    if (table, key) == ("solver", "penalty"):  # "auto" or a number
        if value == "auto":
            return value
        if isinstance(value, str):
            raise ConfigError(f'{where}: expected "auto" or a number, got the string {value!r}')
        return _number(value, where)
    if (table, key) in _STRING_LISTS:
        if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) and v for v in value):
            raise ConfigError(f"{where}: expected a list of names (strings)")
        if len(set(value)) != len(value):
            raise ConfigError(f"{where}: names must be distinct")
        return tuple(value)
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
    check_values(cfg, source)
    return cfg


def read_toml(path, error=ConfigError) -> dict:
    """The tables of a TOML file, every failure an ``error`` naming the file in one line: missing,
    a directory, unreadable, not UTF-8 text (a binary file), not valid TOML."""
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise error(f"{path}: no such file") from None
    except IsADirectoryError:
        raise error(f"{path}: is a directory, not a TOML file") from None
    except UnicodeDecodeError as exc:
        raise error(f"{path}: not a text file (byte {exc.start} is not UTF-8; a TOML file is UTF-8 text)") from None
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{path}: not valid TOML ({exc})") from None
    except OSError as exc:
        raise error(f"{path}: unreadable ({exc.strerror or exc})") from None


def load_config(path: str | pathlib.Path | None) -> SweepConfig:
    """Read and validate a TOML configuration (``None``: the built-in default sweep)."""
    if path is None:
        return SweepConfig()
    path = str(path)
    user = read_toml(path)
    for table, key in (("object", "file"), ("hand", "mjcf")):
        values = user.get(table)
        if isinstance(values, dict) and isinstance(values.get(key), str) and values[key]:
            # a mesh or hand file is relative to the configuration file (kept absolute from here on)
            values[key] = str((pathlib.Path(path).resolve().parent / pathlib.Path(values[key]).expanduser()).resolve())
    values = user.get("object")
    if isinstance(values, dict) and isinstance(values.get("files"), str) and values["files"]:
        values["files"] = absolute_glob(values["files"], pathlib.Path(path).resolve().parent)
    return config_from_dict(user, path)


def absolute_glob(pattern: str, base) -> str:
    """A glob pattern of mesh files made absolute against ``base`` (the configuration file's
    directory, or the working directory for ``graspjax sweep --objects``); ``~`` expanded."""
    import os

    return os.path.normpath(os.path.join(str(base), os.path.expanduser(pattern)))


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

