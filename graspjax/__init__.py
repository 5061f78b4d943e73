"""graspjax: JAX-differentiable grasp synthesis for multi-fingered hands (DLR/HIT II).

The subpackages follow the pipeline (``docs/architecture.md``):

=============== ======================================================== =================
stage           modules                                                  thesis
=============== ======================================================== =================
model           ``model.hand``, ``model.kinematics``, ``model.objects``,  ch. 2, 3, 5
                ``model.synergies``
grasp           ``grasp.contacts``, ``grasp.metrics``,                   ch. 2, 3
                ``grasp.clearance``, ``grasp.forces`` (the GFO layer)
solvers         ``solvers.augmented_lagrangian``, ``solvers.socp``,
                ``solvers.linalg``
optimize        ``optimize.problem``, ``.formulations``, ``.starts``,    ch. 4-7
                ``.checks``, ``.solve``, ``.sweep``, ``.sharding``,
                ``.improvement``
verify          ``verify.mjcf``, ``verify.mjx_model``, ``verify.mjx_check``,
                ``verify.contact_check``, ``verify.physics``, ``verify.mjx_physics``,
                ``verify.physics_model``, ``verify.squeeze``
io              ``io.files`` (leaf), ``io.config``, ``io.checkpoint``,
                ``io.results``, ``io.plots``, ``io.trace_cache``
cli             ``cli.app`` and one module per group of commands
=============== ======================================================== =================

``__all__`` below lists the names a user needs; everything else is reachable through its module.
"""

from graspjax import _xla_flags

_xla_flags.apply()  # must run before JAX compiles anything; see the module

from graspjax._version import __version__  # noqa: E402
from graspjax.grasp.clearance import Clearances, clearances  # noqa: E402
from graspjax.grasp.contacts import contact_frames, grasp_matrix  # noqa: E402
from graspjax.grasp.forces import GFOResult, GFOStatus, solve_gfo  # noqa: E402
from graspjax.grasp.metrics import (  # noqa: E402
    ferrari_canny_epsilon,
    force_norm,
    is_force_closure,
    manipulability,
    task_compatibility,
)
from graspjax.io.config import SweepConfig, load_config  # noqa: E402
from graspjax.io.config_checks import ConfigError  # noqa: E402
from graspjax.io.files import CheckpointError  # noqa: E402
from graspjax.io.results import load_sweep_outputs  # noqa: E402
from graspjax.model.hand import HandModel, dlr_hit2, make_hand  # noqa: E402
from graspjax.model.mjcf_hand import MJCFHand, hand_from_mjcf  # noqa: E402
from graspjax.model.kinematics import (  # noqa: E402
    IKSolution,
    fingertip_positions,
    hand_jacobian,
    inverse_kinematics,
)
from graspjax.model.objects import (  # noqa: E402
    Box,
    Cylinder,
    Ellipsoid,
    Sphere,
    box,
    cylinder,
    ellipsoid,
    sphere,
    weight_wrench,
)
from graspjax.model.surfaces import signed_distance, surface_frame  # noqa: E402
from graspjax.model.synergies import load_synergies  # noqa: E402
from graspjax.optimize.checks import GraspChecks, check_grasps  # noqa: E402
from graspjax.optimize.formulations import evaluate_grasp  # noqa: E402
from graspjax.optimize.improvement import (  # noqa: E402
    Sensitivities,
    SGIResult,
    SGIStatus,
    improve,
    kkt_sensitivities,
)
from graspjax.optimize.problem import GraspEvaluation, GraspProblem, build_problem  # noqa: E402
from graspjax.optimize.solve import compiled_solver, solve_grasps  # noqa: E402
from graspjax.optimize.starts import initial_guesses  # noqa: E402
from graspjax.optimize.sweep import SweepResult, sweep  # noqa: E402
from graspjax.solvers.al_types import ALResult, ALSettings, ALStatus  # noqa: E402
from graspjax.verify.contact_check import apply_contact_check  # noqa: E402
from graspjax.verify.mjcf import write_scene_mjcf  # noqa: E402
from graspjax.verify.mjx_check import ContactReport, ContactStatus  # noqa: E402
from graspjax.verify.physics import PhysicsReport, validate_grasps  # noqa: E402

__all__ = [
    # model
    "HandModel", "dlr_hit2", "make_hand", "MJCFHand", "hand_from_mjcf",
    "fingertip_positions", "hand_jacobian", "inverse_kinematics", "IKSolution",
    "Cylinder", "Sphere", "Box", "Ellipsoid", "cylinder", "sphere", "box", "ellipsoid",
    "signed_distance", "surface_frame", "weight_wrench", "load_synergies",
    # grasp geometry, metrics, forces
    "contact_frames", "grasp_matrix",
    "force_norm", "manipulability", "task_compatibility", "ferrari_canny_epsilon", "is_force_closure",
    "clearances", "Clearances", "solve_gfo", "GFOResult", "GFOStatus",
    # whole-grasp optimization (solve_grasps takes ALSettings and returns ALResult)
    "SweepConfig", "load_config", "ConfigError",
    "GraspProblem", "GraspEvaluation", "GraspChecks", "SweepResult", "build_problem", "evaluate_grasp",
    "initial_guesses", "solve_grasps", "compiled_solver", "ALSettings", "ALResult", "ALStatus",
    "check_grasps", "sweep", "CheckpointError",
    "improve", "SGIResult", "SGIStatus", "kkt_sensitivities", "Sensitivities",
    # verification and results
    "apply_contact_check", "ContactReport", "ContactStatus", "validate_grasps", "PhysicsReport",
    "write_scene_mjcf", "load_sweep_outputs",
    "__version__",
]
