"""Hand model: docs/model.md §3 parameters, errata, validation, pytree behaviour."""
import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import graspjax
from graspjax.model import hand as hm

# tolerances
_TOL_ORTHONORMAL = 1e-14  # rotations: RᵀR = I, det R = 1
_TOL_PRINTED = 2e-6  # the base rotations against the thesis' printed (rounded) matrices
_TOL_SAME = 1e-15  # [m, rad] stored values: offsets, limits, the base translations
_TOL_FORMULA = 1e-12  # [m] positions from the DH parameters recomputed
_TOL_F32_M = 1e-6  # [m] float32 fingertip positions against float64


def test_base_transforms_are_proper_rotations(hand):
    T = np.asarray(hand.T_wrist_base)
    for i in range(5):
        R = T[i, :3, :3]
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=_TOL_ORTHONORMAL)
        assert abs(np.linalg.det(R) - 1) < _TOL_ORTHONORMAL
        # re-orthonormalization moves the printed 6-digit rotations by no more than the print precision
        np.testing.assert_allclose(R, hm._DLR_BASE_ROTATIONS[i], atol=_TOL_PRINTED)


def test_units_are_si_and_translations_are_centimetres(hand):
    T = np.asarray(hand.T_wrist_base)
    # middle finger base printed as (-0.37, 1, 11.9043545) cm
    np.testing.assert_allclose(T[2, :3, 3], [-0.0037, 0.01, 0.119043545], atol=_TOL_SAME)
    np.testing.assert_allclose(np.asarray(hand.dh_a)[0], [0, 0, 0.055, 0.025, 0])
    np.testing.assert_allclose(np.asarray(hand.dh_d)[0], [0, 0, 0, 0, 0.025])


def test_fingers_extend_along_wrist_z_and_flex_towards_palm_side(hand):
    """docs/model.md §3: with cm translations the fingers extend along +z of {W}, spread along y, flex to +x."""
    q_straight = np.tile([0.0, 0.0, 0.0], 5)
    q_flexed = np.tile([0.0, 0.5, 0.5], 5)
    p0 = np.asarray(graspjax.fingertip_positions(hand, q_straight, np.zeros(6)))
    p1 = np.asarray(graspjax.fingertip_positions(hand, q_flexed, np.zeros(6)))
    base = np.asarray(hand.T_wrist_base)[:, :3, 3]
    # non-thumb fingers: straight finger is 0.105 m along +z from its base
    np.testing.assert_allclose(p0[1:, 2] - base[1:, 2], 0.105 * np.asarray(hm._DLR_BASE_ROTATIONS)[1:, 2, 0], atol=_TOL_FORMULA)
    assert np.all(p1[1:, 0] > p0[1:, 0] + 0.02)  # flexion moves the tip towards +x
    assert np.all(np.diff(base[1:, 1]) < 0)  # index ... pinky spread along -y


def test_ring_rotation_as_printed_is_rejected():
    printed = hm._DLR_BASE_ROTATIONS[3].copy()
    printed[0, 1] = -0.087156  # the thesis' misprint (docs/model.md §7 erratum 2)
    with pytest.raises(ValueError, match="ring"):
        hm.orthonormalize("T_wrist_base[ring]", printed)
    T = hm.dlr_base_transforms()
    T[3, :3, :3] = printed
    with pytest.raises(ValueError, match=r"T_wrist_base\[ring\]"):
        graspjax.make_hand(T_wrist_base=T, dh_alpha=hm._DLR_DH_ALPHA, dh_a=hm._DLR_DH_A, dh_d=hm._DLR_DH_D,
                           dh_theta=hm._DLR_DH_THETA, q_min=hm._DLR_Q_MIN, q_max=hm._DLR_Q_MAX)


def _kwargs(**over):
    kw = dict(T_wrist_base=hm.dlr_base_transforms(), dh_alpha=hm._DLR_DH_ALPHA, dh_a=hm._DLR_DH_A, dh_d=hm._DLR_DH_D,
              dh_theta=hm._DLR_DH_THETA, q_min=hm._DLR_Q_MIN, q_max=hm._DLR_Q_MAX)
    kw.update(over)
    return kw


def _improper():
    T = hm.dlr_base_transforms()
    T[1, :3, 0] *= -1  # a reflection: orthonormal, det = -1
    return T


def _not_orthonormal():
    T = hm.dlr_base_transforms()
    T[2, :3, :3] *= 1.01
    return T


@pytest.mark.parametrize(
    "over, field",
    [
        (dict(T_wrist_base=_improper()), r"T_wrist_base\[index\].*determinant"),
        (dict(T_wrist_base=_not_orthonormal()), r"T_wrist_base\[middle\].*orthonormal"),
        (dict(T_wrist_base=np.zeros((4, 4, 4))), "T_wrist_base: expected shape"),
        (dict(fingertip_radius=-0.01), "fingertip_radius"),
        (dict(fingertip_radius=np.nan), "fingertip_radius"),
        (dict(q_min=np.array([0.1, 0.1, 0.1]), q_max=np.array([0.0, 1.0, 1.0])), "q_min/q_max"),
        (dict(q_max=np.array([15.0, 85.0, 65.0])), "q_min/q_max"),  # degrees instead of radians
        (dict(dh_a=np.array([0, 0, -0.055, 0.025, 0])), "dh_a"),
        (dict(dh_alpha=np.zeros(5)), "dh_alpha"),
        (dict(link_radii=np.array([0.01, 0.0, 0.01])), "link_radii"),
        (dict(hand_mass=0.0), "hand_mass"),
        (dict(q_min=np.array([np.nan, 0.1, 0.1])), "q_min"),
    ],
)
def test_bad_parameters_raise_value_error_naming_the_field(over, field):
    with pytest.raises(ValueError, match=field):
        graspjax.make_hand(**_kwargs(**over))


def test_validate_transform_checks_last_row():
    T = np.eye(4)
    T[3, 0] = 1.0
    with pytest.raises(ValueError, match="T_test: last row"):
        graspjax.model.hand.validate_transform("T_test", T)


def test_model_is_an_immutable_pytree_with_static_names(hand):
    leaves, treedef = jax.tree_util.tree_flatten(hand)
    assert all(isinstance(x, jax.Array) for x in leaves)
    assert len(leaves) == 13
    rebuilt = jax.tree_util.tree_unflatten(treedef, leaves)
    assert rebuilt.finger_names == hand.finger_names and rebuilt.n_q == 15
    with pytest.raises(dataclasses.FrozenInstanceError):
        hand.fingertip_radius = 1.0  # type: ignore[misc]

    # the hand can be a traced argument and differentiated through (fingertip radius here)
    n = jnp.broadcast_to(jnp.array([1.0, 0.0, 0.0]), (5, 3))

    def contact_x(h):
        return jnp.sum(graspjax.fingertip_positions(h, h.q_mid, jnp.zeros(6))[:, 0] + h.fingertip_radius * n[:, 0])

    g = jax.grad(contact_x)(hand)
    np.testing.assert_allclose(g.fingertip_radius, 5.0)


def test_dtype_float32(hand):
    h32 = graspjax.dlr_hit2(dtype=jnp.float32)
    assert h32.T_wrist_base.dtype == jnp.float32
    q = np.asarray(hand.q_mid)
    p32 = graspjax.fingertip_positions(h32, jnp.asarray(q, jnp.float32), jnp.zeros(6, jnp.float32))
    p64 = graspjax.fingertip_positions(hand, q, np.zeros(6))
    assert p32.dtype == jnp.float32
    np.testing.assert_allclose(p32, p64, atol=_TOL_F32_M)


# docs/model.md §3 typed in literally (rotation rows, translations in cm; ring entry (1, 2) = +0.087156),
# independent of the module's own tables.
_SPEC_ROWS = {
    "thumb": ([[0.429051, -0.571047, -0.699872], [0.187173, 0.814200, -0.549586], [0.883675, 0.104803, 0.456218]],
              [6.2569057, 4.4544548, 8.0044647]),
    "index": ([[0, -0.087156, 0.996195], [0, -0.996195, -0.087156], [1, 0, 0]], [-0.2529881, 3.6800135, 10.8743545]),
    "middle": ([[0, 0, 1], [0, -1, 0], [1, 0, 0]], [-0.37, 1, 11.9043545]),
    "ring": ([[0, 0.087156, 0.996195], [0, -0.996195, 0.087156], [1, 0, 0]], [-0.2529881, -1.6800135, 11.4043545]),
    "pinky": ([[0, 0.173648, 0.984808], [0, -0.984808, 0.173648], [1, 0, 0]], [0.0971571, -4.3396306, 9.5043545]),
}


def test_base_transforms_match_the_spec_table_literally(hand):
    T = np.asarray(hand.T_wrist_base)
    for i, name in enumerate(hand.finger_names):
        rows, t_cm = _SPEC_ROWS[name]
        np.testing.assert_allclose(T[i, :3, :3], rows, atol=_TOL_PRINTED)
        np.testing.assert_allclose(T[i, :3, 3], np.asarray(t_cm) / 100.0, atol=_TOL_SAME)
    np.testing.assert_allclose(hand.q_min, np.deg2rad(np.tile([-15.0, 5.0, 5.0], 5)), atol=_TOL_SAME)
    np.testing.assert_allclose(hand.q_max, np.deg2rad(np.tile([15.0, 85.0, 65.0], 5)), atol=_TOL_SAME)


def test_flexion_limit_beyond_the_unique_ik_branch_is_rejected():
    # |chain(q2)| stops growing with cos q2 at arccos(-l2 (l1 + l3) / (4 l1 l3)) = 111.3° for the DLR links
    with pytest.raises(ValueError, match="q_max: the coupled flexion limit"):
        graspjax.make_hand(**_kwargs(q_max=np.deg2rad([15.0, 85.0, 115.0])))
    graspjax.make_hand(**_kwargs(q_max=np.deg2rad([15.0, 85.0, 110.0])))  # still fine
