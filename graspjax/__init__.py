"""graspjax: JAX-differentiable grasp synthesis for multi-fingered hands (DLR/HIT II).

Data flow, one module per stage: ``hand_model`` (parameters, host-side validation) ->
``kinematics`` (FK, IK, hand Jacobian) -> ``objects`` (analytic surfaces) -> ``clearance``
(non-penetration distances of links, palm and object) -> ``contacts`` (contact frames, grasp
matrix, hand-object Jacobian) -> ``metrics`` (F, M, Q, α, β, C, ε) ->
``force_optimization`` (exact-cone GFO, implicit derivatives) and ``synergies`` (ch. 5 force
model) -> ``augmented_lagrangian``
(the batched solver) -> ``grasp_optimization`` (ch. 4-6 formulations, ``sweep``; ``config``
validates its TOML files) -> ``grasp_improvement`` (ch. 7 sensitivities, SGI) -> ``mjcf`` (the
MuJoCo model of the hand, grasp scenes) -> checks: ``mjx_check`` (batched MJX contact check) and
``physics`` (C MuJoCo six-push validation) -> ``outputs`` (atomic result files, convergence and 3D
grasp plots) -> ``cli``.
"""

from graspjax import _xla_flags

_xla_flags.apply()  # must run before JAX compiles anything; see the module

from graspjax import (  # noqa: E402
    augmented_lagrangian,
    checkpoint,
    clearance,
    cli,
    config,
    contacts,
    force_optimization,
    grasp_improvement,
    grasp_optimization,
    hand_model,
    sharding,
    kinematics,
    metrics,
    mjcf,
    mjx_check,
    objects,
    outputs,
    physics,
    synergies,
)
from graspjax.clearance import *  # noqa: F403, E402
from graspjax.contacts import *  # noqa: F403, E402
from graspjax.augmented_lagrangian import ALResult, ALSettings, ALStatus, al_solve  # noqa: E402
from graspjax.checkpoint import CheckpointError, StopOnSignals  # noqa: E402
from graspjax.config import ConfigError, SweepConfig, config_from_dict, config_to_toml, load_config  # noqa: E402
from graspjax.force_optimization import GFOResult, GFOStatus, solve_gfo  # noqa: E402
from graspjax.grasp_optimization import (  # noqa: E402
    GraspChecks,
    GraspProblem,
    SweepResult,
    build_problem,
    check_grasps,
    evaluate_grasp,
    initial_guesses,
    solve_grasps,
    sweep,
    apply_contact_check,
)
from graspjax.grasp_improvement import (  # noqa: E402
    GraspState,
    SensitivityStatus,
    Sensitivities,
    SGIResult,
    grasp_state,
    improve,
    kkt_sensitivities,
    sgi_objective,
)
from graspjax.hand_model import FINGER_NAMES, HandModel, dlr_hit2, finger_reach, largest_span, make_hand, validate_transform
from graspjax.kinematics import (
    CONTACT_MODELS,
    IKSolution,
    dh_transform,
    expand_coupling,
    finger_inverse_kinematics,
    fingertip_frames,
    fingertip_positions,
    hand_jacobian,
    inverse_kinematics,
    link_frames,
    rotation_xyz_fixed,
    wrist_transform,
)
from graspjax.metrics import *  # noqa: F403
from graspjax.mjcf import hand_mjcf, scene_mjcf, write_hand_mjcf, write_scene_mjcf
from graspjax.outputs import load_sweep_outputs, write_sweep_outputs  # noqa: E402
from graspjax.mjx_check import ContactReport, ContactStatus, HandMJX, check_contacts, make_hand_mjx  # noqa: E402
from graspjax.physics import PhysicsReport, validate_grasps  # noqa: E402
from graspjax.objects import *  # noqa: F403
from graspjax.synergies import *  # noqa: F403
from graspjax.sharding import initialize_distributed, resolve_devices  # noqa: E402

__version__ = "0.1.0"
