"""Hand model: the DLR/HIT II parameters (thesis Appendix A, docs/model.md §3) as an immutable pytree.

This module is host-side: it builds and validates a :class:`HandModel` with NumPy before
anything is traced. The model itself is a frozen dataclass registered as a JAX pytree whose
array fields are leaves (they can be traced, vmapped and differentiated) and whose sizes and
names are static metadata.

Conventions (docs/model.md §2):
  * SI units (m, rad). Fingers in the order thumb, index, middle, ring, pinky.
  * Per finger the actuated coordinates are (q0 abduction, q1 proximal flexion, q2 middle
    flexion); the distal joint q3 equals q2 (1:1 coupling). ``q`` in R^15 stacks them finger by
    finger.
  * Modified Denavit-Hartenberg (Craig) per finger, rows j = 0, 1, 2, 3 and the tip E:
    T_{j-1,j} = RotX(alpha_{j-1}) TransX(a_{j-1}) RotZ(theta_j) TransZ(d_j).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from graspjax._pytree import pytree_dataclass
from graspjax._validation import is_concrete

__all__ = [
    "HandModel",
    "FINGER_NAMES",
    "finger_reach",
    "largest_span",
    "make_hand",
    "dlr_hit2",
    "validate_transform",
]

FINGER_NAMES: tuple[str, ...] = ("thumb", "index", "middle", "ring", "pinky")

# --- DLR/HIT II raw data (thesis Appendix A, with the errata of docs/model.md §7) ----------------------

# Rotation rows of W_T_bi as printed, and translations as printed -- in centimetres (erratum 1).
# The ring finger's entry (1, 2) carries the sign fix of erratum 2 (+0.087156).
_DLR_BASE_ROTATIONS = np.array(
    [
        [[0.429051, -0.571047, -0.699872], [0.187173, 0.814200, -0.549586], [0.883675, 0.104803, 0.456218]],
        [[0.0, -0.087156, 0.996195], [0.0, -0.996195, -0.087156], [1.0, 0.0, 0.0]],
        [[0.0, 0.0, 1.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]],
        [[0.0, +0.087156, 0.996195], [0.0, -0.996195, 0.087156], [1.0, 0.0, 0.0]],
        [[0.0, 0.173648, 0.984808], [0.0, -0.984808, 0.173648], [1.0, 0.0, 0.0]],
    ]
)
_DLR_BASE_TRANSLATIONS_CM = np.array(
    [
        [6.2569057, 4.4544548, 8.0044647],
        [-0.2529881, 3.6800135, 10.8743545],
        [-0.37, 1.0, 11.9043545],
        [-0.2529881, -1.6800135, 11.4043545],
        [0.0971571, -4.3396306, 9.5043545],
    ]
)
# Table A.1: alpha_{j-1}, a_{j-1} [m], d_j [m], theta offset_j for j = 0, 1, 2, 3, E.
_DLR_DH_ALPHA = np.deg2rad([0.0, 90.0, 0.0, 0.0, -90.0])
_DLR_DH_A = np.array([0.0, 0.0, 0.055, 0.025, 0.0])
_DLR_DH_D = np.array([0.0, 0.0, 0.0, 0.0, 0.025])
_DLR_DH_THETA = np.deg2rad([0.0, 0.0, 0.0, -90.0, 180.0])
# Table A.2 joint limits of (q0, q1, q2) [rad]; q3 = q2 shares the q2 limits.
_DLR_Q_MIN = np.deg2rad([-15.0, 5.0, 5.0])
_DLR_Q_MAX = np.deg2rad([15.0, 85.0, 65.0])
# Collision geometry from public models (docs/model.md §3): Golem boxes 20x55x24 mm, 20x25x20 mm and a
# distal 20x20 mm tapering to 14x14 mm -> capsule radii of the proximal, medial, distal links.
_DLR_LINK_RADII = np.array([0.010, 0.010, 0.008])
# Link masses from the parameter sheet [kg] (proximal, medial, distal).
_DLR_LINK_MASSES = np.array([0.04437, 0.02711, 0.01818])
# Palm as a box in {W}: 40 mm thick (x), 100 mm wide (y), from the wrist (z = 0) to 105 mm,
# about the height of the finger bases (pinky 95 mm ... middle 119 mm). Finger bases outside
# the box are joined to it by a mount capsule (see `mount_segments`).
_DLR_PALM_CENTER = np.array([-0.005, 0.0, 0.0525])
_DLR_PALM_HALF_EXTENTS = np.array([0.020, 0.050, 0.0525])
_DLR_HAND_MASS = 1.5


def _static_field(**kw):
    return dataclasses.field(metadata=dict(static=True), **kw)


@pytree_dataclass
@dataclasses.dataclass(frozen=True)
class HandModel:
    """Kinematic and geometric parameters of a hand with coupled 4-joint fingers.

    Array fields are pytree leaves; ``finger_names`` is static. Shapes (nf = number of fingers,
    nq = 3 nf actuated joints):

    ==================== ============== =====================================================
    field                shape          meaning
    ==================== ============== =====================================================
    T_wrist_base         (nf, 4, 4)     finger base frames {b_i} in the wrist frame {W} [m]
    dh_alpha             (nf, 5)        modified-DH alpha_{j-1}, j = 0..3 and the tip E [rad]
    dh_a                 (nf, 5)        modified-DH a_{j-1} [m]
    dh_d                 (nf, 5)        modified-DH d_j [m]
    dh_theta             (nf, 5)        constant offset added to theta_j [rad]
    q_min, q_max         (nq,)          limits of the actuated joints [rad]
    fingertip_radius     ()             radius of the spherical fingertip centred at E [m];
                                        0 is the thesis' point fingertip
    link_radii           (3,)           collision capsule radii: proximal, medial, distal [m]
    link_masses          (3,)           link masses: proximal, medial, distal [kg]
    palm_center          (3,)           centre of the palm box in {W} [m]
    palm_half_extents    (3,)           half sizes of the palm box along W's axes [m]
    hand_mass            ()             total hand mass [kg]
    ==================== ============== =====================================================

    Build it with :func:`make_hand` or :func:`dlr_hit2`, which validate every field.
    """

    T_wrist_base: jax.Array
    dh_alpha: jax.Array
    dh_a: jax.Array
    dh_d: jax.Array
    dh_theta: jax.Array
    q_min: jax.Array
    q_max: jax.Array
    fingertip_radius: jax.Array
    link_radii: jax.Array
    link_masses: jax.Array
    palm_center: jax.Array
    palm_half_extents: jax.Array
    hand_mass: jax.Array
    finger_names: tuple[str, ...] = _static_field(default=FINGER_NAMES)

    @property
    def n_fingers(self) -> int:
        return len(self.finger_names)

    @property
    def n_q(self) -> int:
        return 3 * len(self.finger_names)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Names of the nq actuated joints in the order of ``q``."""
        return tuple(f"{f}_q{j}" for f in self.finger_names for j in range(3))

    @property
    def q_mid(self) -> jax.Array:
        """Middle of the joint range, q̄ of eq. 2.36."""
        if is_concrete(self.q_min) and is_concrete(self.q_max):
            # host-side: op by op, the two jnp operations would each compile on first use
            return jnp.asarray(0.5 * (np.asarray(self.q_min) + np.asarray(self.q_max)), dtype=self.q_min.dtype)
        return 0.5 * (self.q_min + self.q_max)

    def mount_segments(self) -> jax.Array:
        """Segments joining the palm box to each finger base, in {W}: (nf, 2, 3) [m].

        Row 0 is the point of the palm box nearest to the base origin, row 1 the base origin.
        Together with a capsule radius ``link_radii[0]`` they model the finger modules' mounts
        (the DLR/HIT II thumb sits 4 cm in front of the palm). A base inside the box gives a
        zero-length segment.
        """
        p_wrist_base = self.T_wrist_base[:, :3, 3]
        lo = (self.palm_center - self.palm_half_extents)[None, :]
        hi = (self.palm_center + self.palm_half_extents)[None, :]
        return jnp.stack([jnp.clip(p_wrist_base, lo, hi), p_wrist_base], axis=1)


# --- host-side validation ---------------------------------------------------------------------


def _as_float_array(name: str, value, shape: tuple[int, ...]) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: expected a real array of shape {shape}, got {value!r}") from exc
    if arr.shape != shape:
        raise ValueError(f"{name}: expected shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: contains NaN or inf")
    return arr


def validate_transform(name: str, T, *, atol: float = 1e-9) -> np.ndarray:
    """Check that ``T`` is a proper rigid transform (4, 4) and return it as float64.

    Raises ``ValueError`` naming ``name`` if the rotation block is not orthonormal to ``atol``,
    has determinant other than +1 (an improper rotation or a misprint such as the ring finger
    of thesis Appendix A), or the last row is not (0, 0, 0, 1).
    """
    T = _as_float_array(name, T, (4, 4))
    R = T[:3, :3]
    err = np.abs(R.T @ R - np.eye(3)).max()
    if err > atol:
        raise ValueError(f"{name}: rotation is not orthonormal (max |RᵀR - I| = {err:.3g} > {atol:g})")
    det = np.linalg.det(R)
    if abs(det - 1.0) > 10 * atol:
        raise ValueError(f"{name}: rotation has determinant {det:.6f}, not +1 (improper or not a rotation)")
    if not np.array_equal(T[3], np.array([0.0, 0.0, 0.0, 1.0])):
        raise ValueError(f"{name}: last row must be (0, 0, 0, 1), got {T[3]}")
    return T


def orthonormalize(name: str, R, *, max_error: float = 1e-4) -> np.ndarray:
    """Return the rotation nearest to ``R`` (polar decomposition via SVD).

    Meant for rotations printed to a few digits. Raises ``ValueError`` naming ``name`` when
    ``R`` is far from any rotation (``|RᵀR - I| > max_error``) or has negative determinant --
    re-orthonormalizing must never hide a wrong matrix.
    """
    R = _as_float_array(name, R, (3, 3))
    err = np.abs(R.T @ R - np.eye(3)).max()
    det = np.linalg.det(R)
    if det <= 0:
        raise ValueError(f"{name}: rotation has determinant {det:.6f} <= 0 (improper or not a rotation)")
    if err > max_error:
        raise ValueError(
            f"{name}: not a rotation to the printed precision (max |RᵀR - I| = {err:.3g} > {max_error:g}; "
            f"determinant {det:.6f})"
        )
    U, _, Vt = np.linalg.svd(R)
    return U @ Vt


def make_hand(
    *,
    T_wrist_base,
    dh_alpha,
    dh_a,
    dh_d,
    dh_theta,
    q_min,
    q_max,
    fingertip_radius: float = 0.0,
    link_radii=_DLR_LINK_RADII,
    link_masses=_DLR_LINK_MASSES,
    palm_center=_DLR_PALM_CENTER,
    palm_half_extents=_DLR_PALM_HALF_EXTENTS,
    hand_mass: float = _DLR_HAND_MASS,
    finger_names: Sequence[str] = FINGER_NAMES,
    dtype=None,
) -> HandModel:
    """Validate hand parameters on the host and build a :class:`HandModel`.

    DH rows may be given once, shape (5,), for identical fingers, or per finger, (nf, 5). The
    finger structure must be the DLR/HIT II one (two intersecting base joints, two planar links,
    a coupled distal joint and a tip offset): the closed-form inverse kinematics of Appendix A
    relies on it. Every failure raises ``ValueError`` naming the field.

    Args:
      T_wrist_base: (nf, 4, 4) base frames {b_i} in {W}, SI units; each must be a proper
        rigid transform.
      dh_alpha, dh_a, dh_d, dh_theta: modified-DH rows, (5,) or (nf, 5).
      q_min, q_max: joint limits of (q0, q1, q2), (3,) for all fingers or (3 nf,).
      fingertip_radius: fingertip sphere radius centred at E [m], >= 0.
      dtype: floating dtype of the arrays (default: JAX's default float, float64 under x64).
    """
    finger_names = tuple(str(n) for n in finger_names)
    if len(finger_names) == 0 or len(set(finger_names)) != len(finger_names):
        raise ValueError(f"finger_names: need distinct names, got {finger_names}")
    nf = len(finger_names)
    T = np.asarray(T_wrist_base, dtype=np.float64) if not isinstance(T_wrist_base, np.ndarray) else T_wrist_base
    T = _as_float_array("T_wrist_base", T, (nf, 4, 4))
    for i, name in enumerate(finger_names):
        validate_transform(f"T_wrist_base[{name}]", T[i])

    def dh_rows(name, value):
        arr = np.asarray(value, dtype=np.float64)
        if arr.shape == (5,):
            arr = np.broadcast_to(arr, (nf, 5)).copy()
        return _as_float_array(name, arr, (nf, 5))

    alpha = dh_rows("dh_alpha", dh_alpha)
    a = dh_rows("dh_a", dh_a)
    d = dh_rows("dh_d", dh_d)
    theta = dh_rows("dh_theta", dh_theta)
    ref_alpha = np.deg2rad([0.0, 90.0, 0.0, 0.0, -90.0])
    ref_theta = np.deg2rad([0.0, 0.0, 0.0, -90.0, 180.0])
    if not np.allclose(alpha, ref_alpha, atol=1e-12):
        raise ValueError("dh_alpha: the closed-form IK needs alpha = (0, 90°, 0, 0, -90°) per finger")
    if not np.allclose(theta, ref_theta, atol=1e-12):
        raise ValueError("dh_theta: the closed-form IK needs theta offsets = (0, 0, 0, -90°, 180°) per finger")
    if np.any(a[:, :2] != 0) or np.any(d[:, :4] != 0):
        raise ValueError("dh_a/dh_d: joints 0 and 1 must intersect (a0 = a1 = 0) and d0..d3 = 0")
    if np.any(a[:, 2:4] <= 0) or np.any(d[:, 4] <= 0):
        raise ValueError("dh_a/dh_d: link lengths a2, a3 and the tip offset d_E must be > 0")

    def limits(name, value):
        arr = np.asarray(value, dtype=np.float64)
        if arr.shape == (3,):
            arr = np.tile(arr, nf)
        return _as_float_array(name, arr, (3 * nf,))

    qmin = limits("q_min", q_min)
    qmax = limits("q_max", q_max)
    if np.any(qmin >= qmax):
        raise ValueError("q_min/q_max: every lower limit must be below its upper limit")
    if np.any(qmin < -np.pi) or np.any(qmax > np.pi):
        raise ValueError("q_min/q_max: limits must lie in [-pi, pi] rad (radians, not degrees?)")
    # Flexion must stay in (0, pi) so that the IK's branch choice (positive q2) is unique.
    if np.any(qmin.reshape(nf, 3)[:, 2] <= 0) or np.any(qmax.reshape(nf, 3)[:, 2] >= np.pi):
        raise ValueError("q_min/q_max: the coupled flexion q2 must lie in (0, pi) for the closed-form IK")

    # The IK takes the larger root of the quadratic in c = cos q2 (A.26); it is the only one in
    # range while |chain(q2)| grows with c, i.e. for q2 < arccos(-l2 (l1 + l3) / (4 l1 l3)).
    l1, l2, l3 = a[:, 2], a[:, 3], d[:, 4]
    q2_branch = np.arccos(np.clip(-l2 * (l1 + l3) / (4 * l1 * l3), -1.0, 1.0))
    if np.any(qmax.reshape(nf, 3)[:, 2] >= q2_branch):
        raise ValueError(
            f"q_max: the coupled flexion limit must stay below {np.rad2deg(q2_branch.min()):.1f}° for these link "
            "lengths, where the closed-form IK's root stops being unique"
        )

    r_tip = _as_float_array("fingertip_radius", fingertip_radius, ())
    if r_tip < 0:
        raise ValueError(f"fingertip_radius: must be >= 0 m, got {float(r_tip)}")
    finger_length = float(np.min(a[:, 2] + a[:, 3] + d[:, 4]))
    if r_tip >= finger_length:
        raise ValueError(f"fingertip_radius: must be smaller than the fingers ({finger_length:.3f} m long), got "
                         f"{float(r_tip)} m (metres, not millimetres?)")
    radii = _as_float_array("link_radii", link_radii, (3,))
    if np.any(radii <= 0):
        raise ValueError(f"link_radii: must be > 0 m, got {radii}")
    masses = _as_float_array("link_masses", link_masses, (3,))
    if np.any(masses <= 0):
        raise ValueError(f"link_masses: must be > 0 kg, got {masses}")
    pc = _as_float_array("palm_center", palm_center, (3,))
    ph = _as_float_array("palm_half_extents", palm_half_extents, (3,))
    if np.any(ph <= 0):
        raise ValueError(f"palm_half_extents: must be > 0 m, got {ph}")
    mh = _as_float_array("hand_mass", hand_mass, ())
    if mh <= 0:
        raise ValueError(f"hand_mass: must be > 0 kg, got {float(mh)}")

    dtype = jnp.zeros(()).dtype if dtype is None else jnp.dtype(dtype)
    cast = lambda x: jnp.asarray(x, dtype=dtype)  # noqa: E731
    return HandModel(
        T_wrist_base=cast(T),
        dh_alpha=cast(alpha),
        dh_a=cast(a),
        dh_d=cast(d),
        dh_theta=cast(theta),
        q_min=cast(qmin),
        q_max=cast(qmax),
        fingertip_radius=cast(r_tip),
        link_radii=cast(radii),
        link_masses=cast(masses),
        palm_center=cast(pc),
        palm_half_extents=cast(ph),
        hand_mass=cast(mh),
        finger_names=finger_names,
    )


def dlr_base_transforms() -> np.ndarray:
    """W_T_bi of thesis Appendix A in SI units, errata applied, rotations re-orthonormalized.

    Returns (5, 4, 4) float64. The printed rotations (6 digits) are projected onto SO(3) with
    :func:`orthonormalize`; the translations are read as centimetres (docs/model.md §7 erratum 1).
    """
    T = np.zeros((5, 4, 4))
    for i, name in enumerate(FINGER_NAMES):
        T[i, :3, :3] = orthonormalize(f"T_wrist_base[{name}]", _DLR_BASE_ROTATIONS[i])
        T[i, :3, 3] = _DLR_BASE_TRANSLATIONS_CM[i] * 1e-2
        T[i, 3, 3] = 1.0
    return T


def dlr_hit2(fingertip_radius: float = 0.0, *, dtype=None) -> HandModel:
    """The DLR/HIT II five-fingered hand (thesis Appendix A, docs/model.md §3), in SI units.

    Applies the errata of docs/model.md §7: base translations in cm (not mm), the ring finger's rotation
    entry (1, 2) = +0.087156, and the printed rotations re-orthonormalized. Joint limits of
    Table A.2 (q0 ∈ [-15°, 15°], q1 ∈ [5°, 85°], q2 = q3 ∈ [5°, 65°]); 1:1 distal coupling.

    Args:
      fingertip_radius: radius [m] of a spherical fingertip centred at E. 0 (default) is the
        thesis' point fingertip; about 0.010 fits the public mesh of the real hand.
      dtype: floating dtype of the model arrays (default: JAX's default float).
    """
    return make_hand(
        T_wrist_base=dlr_base_transforms(),
        dh_alpha=_DLR_DH_ALPHA,
        dh_a=_DLR_DH_A,
        dh_d=_DLR_DH_D,
        dh_theta=_DLR_DH_THETA,
        q_min=_DLR_Q_MIN,
        q_max=_DLR_Q_MAX,
        fingertip_radius=fingertip_radius,
        dtype=dtype,
    )


def finger_reach(hand: HandModel) -> tuple[np.ndarray, np.ndarray]:
    """Where the fingertips can be, as balls in the wrist frame (host-side, NumPy).

    Joints 0 and 1 of every finger intersect at its base origin and the chain a2, a3, d_E
    follows, so the fingertip centre E_i lies within ``a2 + a3 + d_E`` of the base b_i, and a
    contact point within that plus the fingertip radius. A cheap, conservative reach test:
    an object farther than this from a base cannot be touched by that finger.

    Returns:
      (p_wrist_base (nf, 3) [m], reach (nf,) [m]: the largest distance from b_i to a contact).
    """
    p_wrist_base = np.asarray(hand.T_wrist_base, np.float64)[:, :3, 3]
    a, d = np.asarray(hand.dh_a, np.float64), np.asarray(hand.dh_d, np.float64)
    reach = a[:, 2] + a[:, 3] + d[:, 4] + float(hand.fingertip_radius)
    return p_wrist_base, reach


def largest_span(hand: HandModel) -> float:
    """Upper bound [m] on the distance between the thumb's contact and any other finger's:
    max_k |b_0 - b_k| + reach_0 + reach_k (see :func:`finger_reach`)."""
    p, reach = finger_reach(hand)
    return float(np.max(np.linalg.norm(p[1:] - p[0], axis=1) + reach[0] + reach[1:]))
