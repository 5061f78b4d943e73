"""A hand from one MJCF file (graspjax/model/mjcf_hand.py) against C MuJoCo and the built-in hand.

References: MuJoCo C's ``mj_kinematics`` (body, site and geom frames) and ``mj_jacSite``/``mj_jacBody``
(Jacobians), MuJoCo's own equality-constraint residuals (couplings), central finite differences
(derivatives), graspjax.model.kinematics (the DLR/HIT II through the file ``graspjax mjcf`` writes), and
the published Allegro figures (the URDF and MuJoCo Menagerie, as cited in graspjax/assets/allegro_right.xml).
"""

import pathlib

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from helpers import central_fd
from scipy.spatial.transform import Rotation

import graspjax
from graspjax.model import mjcf_hand as mh
from graspjax.model import mjcf_kinematics as mk
from graspjax.verify import mjcf

ALLEGRO = pathlib.Path(graspjax.__file__).parent / "assets" / "allegro_right.xml"

_TOL_M = 1e-9  # positions and Jacobian rows [m, m/rad] against C MuJoCo and the built-in hand (the brief's 1e-9 m)
_TOL_ROT = 1e-12  # rotation matrix entries and angular Jacobian rows against C MuJoCo
_TOL_AUTODIFF = 1e-13  # the geometric Jacobian against autodiff of the FK (the same function, differentiated)
_FD_TOL = 1e-8  # against central differences with step 1e-6 (truncation ~ step² ≈ 1e-12, rounding ~ 1e-10)
_TOL_SAME = 1e-15  # jit / vmap / loop: the same arithmetic
_TOL_EQ = 1e-12  # MuJoCo's equality residual at the coupled qpos
_N_RANDOM = 12


@jax.jit
def kinematics(hand, q, wrist):
    """Everything compared with MuJoCo, in one compiled program per hand and batch shape."""
    return (
        mk.body_frames(hand, q, wrist),
        mk.tip_frames(hand, q, wrist),
        mk.geom_frames(hand, q, wrist),
        mk.tip_jacobian(hand, q, wrist),
    )


def tip_positions(hand, q, wrist):
    return np.asarray(kinematics(hand, q, wrist)[1])[..., :3, 3]


tip_jacobian_at = jax.jit(mk.tip_jacobian)
joint_positions = jax.jit(mk.joint_positions)


# --- fixtures --------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def dlr_path(tmp_path_factory):
    """The built-in DLR/HIT II written by the project's own writer (the function `graspjax mjcf` calls)."""
    return mjcf.write_hand_mjcf(
        tmp_path_factory.mktemp("dlr") / "dlr_hit2.xml", graspjax.dlr_hit2()
    )


@pytest.fixture(scope="module")
def hands(dlr_path):
    return {
        "allegro": (
            mh.hand_from_mjcf(ALLEGRO),
            mujoco.MjModel.from_xml_path(str(ALLEGRO)),
        ),
        "dlr": (
            mh.hand_from_mjcf(dlr_path),
            mujoco.MjModel.from_xml_path(str(dlr_path)),
        ),
    }


def _random_configurations(hand, rng, n):
    lo, hi = np.asarray(hand.q_min), np.asarray(hand.q_max)
    q = rng.uniform(lo, hi, size=(n, hand.n_q))
    wrist = np.concatenate(
        [rng.uniform(-0.2, 0.2, (n, 3)), rng.uniform(-np.pi, np.pi, (n, 3))], axis=1
    )
    return q, wrist


def _R_world_wrist(wrist):
    """R = Rz(γ) Ry(β) Rx(α), independently of graspjax (SciPy's lower-case axes are extrinsic)."""
    return Rotation.from_euler("xyz", wrist[3:]).as_matrix()


def _mujoco_reference(model, hand, q, wrist):
    """Body/tip/geom frames and tip Jacobians (w.r.t. the actuated q) from C MuJoCo.

    The wrist pose is put into the wrist body's pose (its own joints stay at qpos0); the hand's joints
    get the coupled qpos; the chain rule through the couplings uses the hand's coupling matrix (checked
    on its own in test_couplings_satisfy_mujocos_equality_constraints).
    """
    wb = model.body(hand.wrist_body).id
    saved = model.body_pos[wb].copy(), model.body_quat[wb].copy()
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, _R_world_wrist(wrist).reshape(9))
    model.body_pos[wb], model.body_quat[wb] = wrist[:3], quat
    try:
        data = mujoco.MjData(model)
        data.qpos[:] = model.qpos0
        qpos = np.asarray(hand.coupling_offset) + np.asarray(hand.coupling_matrix) @ q
        for name, value in zip(hand.joint_names, qpos):
            data.qpos[model.joint(name).qposadr[0]] = value
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        T = lambda R, p: np.block(
            [
                [np.reshape(R, (3, 3)), np.reshape(p, (3, 1))],
                [np.zeros((1, 3)), np.ones((1, 1))],
            ]
        )
        bodies = np.stack([T(data.xmat[b], data.xpos[b]) for b in hand.body_ids])
        geoms = np.stack(
            [T(data.geom_xmat[g], data.geom_xpos[g]) for g in hand.geom_ids]
        )
        tips, jac = [], []
        dofs = [model.joint(n).dofadr[0] for n in hand.joint_names]
        for kind, name in zip(hand.tip_kinds, hand.tip_names):
            jacp, jacr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
            if kind == "site":
                tips.append(T(data.site(name).xmat, data.site(name).xpos))
                mujoco.mj_jacSite(model, data, jacp, jacr, model.site(name).id)
            else:
                tips.append(T(data.body(name).xmat, data.body(name).xpos))
                mujoco.mj_jacBody(model, data, jacp, jacr, model.body(name).id)
            jac.append(
                np.concatenate([jacp, jacr])[:, dofs] @ np.asarray(hand.coupling_matrix)
            )
        return bodies, np.stack(tips), geoms, np.stack(jac)
    finally:
        model.body_pos[wb], model.body_quat[wb] = saved


# --- the Allegro file ------------------------------------------------------------------------------

# Figures as published ([URDF] simlabrobotics/allegro_hand_ros allegro_hand_description_right.urdf;
# [MASS] felixduvallet/allegro-hand-ros; [MENAG] mujoco_menagerie wonik_allegro/right_hand.xml), typed
# here from those files, not from graspjax's.
_URDF_LIMITS = [(-0.47, 0.47), (-0.196, 1.61), (-0.174, 1.709), (-0.227, 1.618)] * 3 + [
    (0.263, 1.396),
    (-0.105, 1.163),
    (-0.189, 1.644),
    (-0.162, 1.719),
]
_URDF_MASSES = (
    [0.4154]
    + [0.0119, 0.065, 0.0355, 0.0096, 0.0168] * 3
    + [0.0176, 0.0119, 0.038, 0.0388, 0.0168]
)
_MENAGERIE_TH_BASE_QUAT = [
    0.477714,
    -0.521334,
    -0.521334,
    -0.477714,
]  # the URDF's thumb rpy as a quaternion
_URDF_LINK_LENGTHS = {
    "ff": (0.0164, 0.054, 0.0384, 0.0267),
    "th": (0.0177, 0.0514, 0.0423),
}


def test_allegro_file_is_the_published_hand(hands):
    hand, model = hands["allegro"]
    assert model.nq == 16 and model.nu == 16 and model.neq == 0 and model.ntendon == 0
    assert (
        hand.finger_names == ("ff", "mf", "rf", "th")
        and hand.n_q == 16
        and hand.couplings == ()
    )
    assert hand.actuated_joint_names == tuple(
        f"{f}j{k}" for f in ("ff", "mf", "rf", "th") for k in range(4)
    )
    np.testing.assert_array_equal(np.stack([hand.q_min, hand.q_max], 1), _URDF_LIMITS)
    np.testing.assert_array_equal(hand.coupling_matrix, np.eye(16))
    np.testing.assert_array_equal(hand.coupling_offset, np.zeros(16))
    np.testing.assert_array_equal(hand.fingertip_radius, np.full(4, 0.012))
    assert hand.hand_mass == pytest.approx(sum(_URDF_MASSES), abs=1e-12)
    # Euler angles written as the URDF's rpy give the rotation Menagerie derived from the same URDF
    quat = model.body("th_base").quat
    np.testing.assert_allclose(
        quat * np.sign(quat[0]), _MENAGERIE_TH_BASE_QUAT, atol=1e-6
    )
    # joint-to-joint lengths: the distance between consecutive joint anchors (and to the tip) at any q
    q, wrist = _random_configurations(hand, np.random.default_rng(5), 1)
    T = np.asarray(kinematics(hand, q[0], wrist[0])[0])
    chains = {
        "ff": ["ff_base", "ff_proximal", "ff_medial", "ff_distal", "ff_tipball"],
        "th": ["th_proximal", "th_medial", "th_distal", "th_tipball"],
    }
    for f, lengths in _URDF_LINK_LENGTHS.items():
        p = [T[hand.body_names.index(b), :3, 3] for b in chains[f]]
        np.testing.assert_allclose(
            np.linalg.norm(np.diff(p, axis=0), axis=1), lengths, atol=1e-12
        )


def test_allegro_collision_model(hands):
    hand, model = hands["allegro"]
    assert hand.approximated_geoms == ()
    kinds = dict(zip(hand.geom_names, hand.geom_types))
    assert (
        kinds["palm"] == "box"
        and kinds["ff_base"] == "box"
        and kinds["th_base"] == "box"
    )
    assert all(
        kinds[f"{f}_{link}"] == "capsule"
        for f in ("ff", "mf", "rf", "th")
        for link in ("proximal", "medial", "distal")
    )
    assert all(kinds[f"{f}_tip"] == "sphere" for f in ("ff", "mf", "rf", "th"))
    finger = dict(zip(hand.geom_names, hand.geom_finger))
    assert finger["palm"] == -1 and finger["ff_tip"] == 0 and finger["th_medial"] == 3
    # no contacts at qpos0 between the links and the palm (the exclusions and the geometry fit)
    data = mujoco.MjData(model)
    data.qpos[:] = np.clip(0.0, model.jnt_range[:, 0], model.jnt_range[:, 1])
    mujoco.mj_forward(model, data)
    assert data.ncon == 0


# --- forward kinematics and Jacobians against C MuJoCo --------------------------------------------


@pytest.mark.parametrize("which", ["allegro", "dlr"])
def test_fk_and_jacobian_equal_mujoco_c(hands, which):
    hand, model = hands[which]
    q, wrist = _random_configurations(hand, np.random.default_rng(11), _N_RANDOM)
    q[0], wrist[0] = (
        np.asarray(hand.q_min),
        0.0,
    )  # a corner of the joint box, the identity wrist
    bodies, tips, geoms, jac = (np.asarray(x) for x in kinematics(hand, q, wrist))
    for k in range(_N_RANDOM):
        ref_bodies, ref_tips, ref_geoms, ref_jac = _mujoco_reference(
            model, hand, q[k], wrist[k]
        )
        for ours, ref in (
            (bodies[k], ref_bodies),
            (tips[k], ref_tips),
            (geoms[k], ref_geoms),
        ):
            np.testing.assert_allclose(
                ours[..., :3, 3], ref[..., :3, 3], rtol=0, atol=_TOL_M
            )
            np.testing.assert_allclose(
                ours[..., :3, :3], ref[..., :3, :3], rtol=0, atol=_TOL_ROT
            )
        np.testing.assert_allclose(jac[k][:, :3], ref_jac[:, :3], rtol=0, atol=_TOL_M)
        np.testing.assert_allclose(jac[k][:, 3:], ref_jac[:, 3:], rtol=0, atol=_TOL_ROT)


def test_dlr_wrist_joints_follow_the_projects_wrist_convention(hands):
    """The DLR file moves its wrist body with six joints (graspjax/verify/mjcf.py); driving them with
    qpos_from_q gives the same frames as the loaded hand's wrist pose."""
    hand, model = hands["dlr"]
    builtin = graspjax.dlr_hit2()
    q, wrist = _random_configurations(hand, np.random.default_rng(3), _N_RANDOM)
    data = mujoco.MjData(model)
    p_tip = tip_positions(hand, q, wrist)
    for k in range(_N_RANDOM):
        data.qpos[:] = mjcf.qpos_from_q(model, builtin, q[k], wrist[k])
        mujoco.mj_kinematics(model, data)
        np.testing.assert_allclose(
            joint_positions(hand, q[k]),
            [data.joint(n).qpos[0] for n in hand.joint_names],
            atol=0,
        )
        ref = np.stack([data.site(n).xpos for n in hand.tip_names])
        np.testing.assert_allclose(p_tip[k], ref, rtol=0, atol=_TOL_M)


# --- derivatives, batching ----------------------------------------------------------------------------


def _omega_from_rotations(dR, R):
    """Angular-velocity columns from dR/dq (..., 3, 3, n): skew(ω) = dR Rᵀ."""
    W = np.einsum("...ijn,...kj->...ikn", dR, R)
    return np.stack([W[..., 2, 1, :], W[..., 0, 2, :], W[..., 1, 0, :]], axis=-2)


@jax.jit
def _autodiff(hand, q, wrist, offset_tip):
    """jacfwd of the tip points and of points fixed to the tip bodies (offset_tip in the tip frames)."""

    def attached(x):
        T = mk.tip_frames(hand, x, wrist)
        return jnp.einsum("tij,tj->ti", T[:, :3, :3], offset_tip) + T[:, :3, 3]

    return (
        jax.jacfwd(lambda x: mk.tip_positions(hand, x, wrist))(q),
        jax.jacfwd(attached)(q),
        attached(q),
    )


@pytest.mark.parametrize("which", ["allegro", "dlr"])
def test_jacobian_matches_central_differences_and_autodiff(hands, which):
    hand, _ = hands[which]
    q, wrist = _random_configurations(hand, np.random.default_rng(7), 2)
    for k in range(2):  # the second configuration reuses the compiled programs
        _, T, _, J = (np.asarray(x) for x in kinematics(hand, q[k], wrist[k]))
        J_fd = central_fd(
            lambda x, w=wrist[k]: tip_positions(hand, x, w), q[k]
        )  # (nt, 3, na)
        np.testing.assert_allclose(J[:, :3], J_fd, rtol=0, atol=_FD_TOL)
        dR_fd = central_fd(
            lambda x, w=wrist[k]: np.asarray(kinematics(hand, x, w)[1])[:, :3, :3], q[k]
        )
        np.testing.assert_allclose(
            J[:, 3:], _omega_from_rotations(dR_fd, T[:, :3, :3]), rtol=0, atol=_FD_TOL
        )
        # autodiff of the FK, at the tips and at points fixed to the tip bodies (contact points on the spheres)
        offset_tip = np.random.default_rng(k).normal(size=(hand.n_fingers, 3)) * 0.01
        J_ad, J_attached_ad, p = (
            np.asarray(x) for x in _autodiff(hand, q[k], wrist[k], offset_tip)
        )
        np.testing.assert_allclose(J[:, :3], J_ad, rtol=0, atol=_TOL_AUTODIFF)
        J_p = np.asarray(tip_jacobian_at(hand, q[k], wrist[k], p))
        np.testing.assert_allclose(
            J_p[:, :3], J_attached_ad, rtol=0, atol=_TOL_AUTODIFF
        )
        np.testing.assert_allclose(J_p[:, 3:], J[:, 3:], rtol=0, atol=_TOL_SAME)


def test_jit_vmap_and_loop_agree(hands):
    hand, _ = hands["allegro"]
    q, wrist = _random_configurations(
        hand, np.random.default_rng(2), _N_RANDOM
    )  # the batch shape compiled above
    batched = np.asarray(kinematics(hand, q, wrist)[3])
    vmapped = np.asarray(
        jax.jit(jax.vmap(mk.tip_jacobian, in_axes=(None, 0, 0)))(hand, q, wrist)
    )
    looped = np.stack(
        [np.asarray(kinematics(hand, q[k], wrist[k])[3]) for k in range(_N_RANDOM)]
    )
    np.testing.assert_allclose(batched, looped, rtol=0, atol=_TOL_SAME)
    np.testing.assert_allclose(vmapped, looped, rtol=0, atol=_TOL_SAME)


# --- the DLR/HIT II through the MJCF path --------------------------------------------------------------


def test_dlr_from_its_mjcf_equals_the_builtin_kinematics(hands):
    hand, _ = hands["dlr"]
    builtin = graspjax.dlr_hit2()
    assert (
        hand.finger_names == builtin.finger_names
        and hand.actuated_joint_names == builtin.joint_names
    )
    assert [c[:2] for c in hand.couplings] == [
        (f"{f}_q3", f"{f}_q2") for f in builtin.finger_names
    ]
    np.testing.assert_array_equal(hand.q_min, builtin.q_min)
    np.testing.assert_array_equal(hand.q_max, builtin.q_max)
    np.testing.assert_array_equal(
        hand.fingertip_radius, np.zeros(5)
    )  # the distal capsule ends at E
    q, wrist = _random_configurations(hand, np.random.default_rng(13), _N_RANDOM)
    kin = graspjax.model.kinematics
    p_builtin = np.asarray(jax.jit(kin.fingertip_positions)(builtin, q, wrist))
    T_builtin = np.asarray(
        jax.jit(kin.link_frames)(builtin, q, wrist)
    )  # (N, 5, 6, 4, 4)
    R_id = np.broadcast_to(np.eye(3), (_N_RANDOM, 5, 3, 3))
    J_builtin = np.asarray(
        jax.jit(kin.hand_jacobian)(builtin, q, wrist, R_id, p_builtin)
    )  # world rows at the tips
    T_bodies, T_tip, _, J = (np.asarray(x) for x in kinematics(hand, q, wrist))
    np.testing.assert_allclose(T_tip[..., :3, 3], p_builtin, rtol=0, atol=_TOL_M)
    # the tip site is the DH frame {E}; bodies knuckle..distal are the joint frames 0..3
    np.testing.assert_allclose(
        T_tip, T_builtin[:, :, kin.FRAME_TIP], rtol=0, atol=_TOL_M
    )
    for i, f in enumerate(builtin.finger_names):
        for j, link in enumerate(mjcf.LINK_BODIES):
            np.testing.assert_allclose(
                T_bodies[:, hand.body_names.index(f"{f}_{link}")],
                T_builtin[:, i, kin.FRAME_J0 + j],
                rtol=0,
                atol=_TOL_M,
            )
    np.testing.assert_allclose(
        J[:, :, :3].reshape(_N_RANDOM, 15, 15), J_builtin, rtol=0, atol=_TOL_M
    )


def test_dlr_fingertip_radius_is_read_from_the_tip_spheres(tmp_path, hands):
    builtin = graspjax.dlr_hit2(fingertip_radius=0.01)
    with_spheres = mh.hand_from_mjcf(
        mjcf.write_hand_mjcf(tmp_path / "dlr_r10.xml", builtin)
    )
    np.testing.assert_array_equal(with_spheres.fingertip_radius, np.full(5, 0.01))
    assert [
        with_spheres.geom_types[with_spheres.geom_names.index(f"{f}_tip")]
        for f in builtin.finger_names
    ] == ["sphere"] * 5
    # the spheres change the collision model only: the kinematic tree is the radius-0 file's
    hand, _ = hands["dlr"]
    for field in (
        "body_pos",
        "body_R",
        "joint_axis",
        "joint_pos",
        "coupling_matrix",
        "tip_pos",
        "tip_R",
        "q_min",
        "q_max",
    ):
        np.testing.assert_array_equal(
            getattr(with_spheres, field), getattr(hand, field), err_msg=field
        )
    assert (
        with_spheres.body_names == hand.body_names
        and with_spheres.joint_names == hand.joint_names
    )


# --- couplings --------------------------------------------------------------------------------------

_COUPLED_XML = """
<mujoco>
  <compiler angle="radian" autolimits="true"/>
  <worldbody>
    <body name="object" pos="0.3 0 0"><joint name="object_slide" type="slide" range="-1 1"/><geom size="0.02"/></body>
    <body name="palm">
      <geom type="box" size="0.02 0.04 0.05"/>
      <body name="a" pos="0 0.01 0.05">
        <joint name="j0" axis="0 0 1" range="-0.5 0.5" ref="0.1"/>
        <geom type="capsule" fromto="0 0 0 0 0 0.04" size="0.008"/>
        <body name="b" pos="0 0 0.04">
          <joint name="j1" axis="0 1 0" range="0 1.5" ref="-0.2"/>
          <joint name="s1" type="slide" axis="0 0 1" range="0 0.01"/>
          <geom type="cylinder" fromto="0 0 0 0 0 0.03" size="0.007"/>
          <body name="c" pos="0.001 0 0.03">
            <joint name="j2" axis="0 1 0" pos="0 0 0.002" range="0 1.5" ref="0.3"/>
            <geom type="capsule" fromto="0 0 0 0 0 0.02" size="0.006"/>
            <body name="d" pos="0 0 0.02" euler="0.1 0.2 0.3">
              <joint name="j3" axis="0.6 0.8 0" range="-1 2"/>
              <geom type="sphere" pos="0 0 0.015" size="0.009"/>
              <site name="tip_a" pos="0 0 0.015"/>
            </body>
          </body>
        </body>
      </body>
      <body name="e" pos="0 -0.02 0.05">
        <joint name="k0" axis="0 1 0" range="-1 1"/>
        <joint name="k1" axis="1 0 0" range="-1 1" ref="0.25"/>
        <geom type="capsule" fromto="0 0 0 0 0 0.05" size="0.008"/>
        <body name="f" pos="0 0 0.05">
          <joint name="k2" axis="1 0 0" range="-1 1"/>
          <geom type="capsule" fromto="0 0 0 0 0 0.03" size="0.008"/>
        </body>
      </body>
    </body>
  </worldbody>
  <tendon><fixed name="t"><joint joint="k0" coef="0.7"/><joint joint="k2" coef="-1.4"/></fixed></tendon>
  <equality>
    <joint name="distal_couples" joint1="j3" joint2="j2" polycoef="0.05 0.8 0 0 0"/>
    <joint name="chain" joint1="j2" joint2="j1" polycoef="-0.1 1.2 0 0 0"/>
    <joint name="locked" joint1="k1" polycoef="0.1 0.7 0 0 0"/>
    <tendon name="tendon_couples" tendon1="t" polycoef="0.02 0.5 0 0 0"/>
    <joint name="object_lock" joint1="object_slide" polycoef="0 0 0 0 0"/>
    <weld name="not_a_coupling" body1="object"/>
  </equality>
</mujoco>
"""


@pytest.fixture(scope="module")
def coupled(tmp_path_factory):
    path = tmp_path_factory.mktemp("coupled") / "coupled.xml"
    path.write_text(_COUPLED_XML)
    return mh.hand_from_mjcf(
        path, tip_sites=("tip_a", "f"), finger_names=("a", "b"), wrist_body="palm"
    ), mujoco.MjModel.from_xml_path(str(path))


def test_couplings_satisfy_mujocos_equality_constraints(coupled):
    hand, model = coupled
    assert hand.actuated_joint_names == ("j0", "j1", "s1", "k0")
    assert hand.coupled_joint_names == ("j2", "j3", "k1", "k2")
    assert hand.tip_kinds == ("site", "body") and hand.wrist_joints == ()
    assert hand.finger_joints == (("j0", "j1", "s1", "j2", "j3"), ("k0", "k1", "k2"))
    q, wrist = _random_configurations(hand, np.random.default_rng(4), 6)
    eq_rows = [
        model.equality(n).id
        for n in ("distal_couples", "chain", "locked", "tendon_couples")
    ]
    for k in range(6):
        data = mujoco.MjData(model)
        for name, value in zip(
            hand.joint_names, np.asarray(joint_positions(hand, q[k]))
        ):
            data.qpos[model.joint(name).qposadr[0]] = value
        mujoco.mj_fwdPosition(model, data)
        is_eq = data.efc_type == mujoco.mjtConstraint.mjCNSTR_EQUALITY
        residual = data.efc_pos[is_eq][np.isin(data.efc_id[is_eq], eq_rows)]
        assert residual.size == 4
        np.testing.assert_allclose(residual, 0.0, atol=_TOL_EQ)
        ref = _mujoco_reference(model, hand, q[k], wrist[k])
        for ours, theirs in zip(kinematics(hand, q[k], wrist[k]), ref):
            np.testing.assert_allclose(np.asarray(ours), theirs, rtol=0, atol=_TOL_M)
    # the chain rule through the couplings, against central differences of the coupled FK
    J_fd = central_fd(lambda x: tip_positions(hand, x, wrist[0]), q[0])
    np.testing.assert_allclose(
        np.asarray(kinematics(hand, q[0], wrist[0])[3])[:, :3],
        J_fd,
        rtol=0,
        atol=_FD_TOL,
    )
    assert hand.fingertip_radius.tolist() == [
        0.009,
        0.0,
    ]  # a sphere at tip_a; nothing centred at body f


# --- bad files ------------------------------------------------------------------------------------------

_FINGER = """<body name="link" pos="0 0 0.05"><joint name="j1" axis="0 1 0" {limit}/>
  <geom type="capsule" fromto="0 0 0 0 0 0.04" size="0.008"/><site name="{tip}" pos="0 0 0.04"/>{extra}</body>"""


def _hand_xml(
    *,
    limit='range="0 1"',
    tip="f_tip",
    extra="",
    palm_joint="",
    more="",
    assets="",
    geom="",
):
    return f"""<mujoco><compiler angle="radian" autolimits="true"/><asset>{assets}</asset><worldbody>
      <body name="palm">{palm_joint}<geom type="box" size="0.02 0.04 0.05"/>{geom}{_FINGER.format(limit=limit, tip=tip, extra=extra)}</body>
    </worldbody>{more}</mujoco>"""


_MESH = (
    '<mesh name="blob" vertex="0 0 0  0.03 0 0  0 0.01 0  0 0 0.05  0.01 0.01 0.02"/>'
)
_BAD_FILES = {
    "no tip sites": (_hand_xml(tip="fingertip"), {}, "no tip sites found"),
    "unknown tip": (
        _hand_xml(),
        {"tip_sites": ("f_tip", "nope")},
        "no site or body named 'nope'",
    ),
    "free joint": (
        _hand_xml(palm_joint='<freejoint name="float"/>'),
        {},
        "joint 'float' on body 'palm' is a free joint",
    ),
    "ball joint": (
        _hand_xml(
            extra='<body name="x"><joint name="knob" type="ball"/><geom size="0.01"/></body>'
        ),
        {},
        "joint 'knob' on body 'x' is a ball joint",
    ),
    "missing limit": (_hand_xml(limit=""), {}, "joint 'j1' has no range"),
    "coupling to a joint that does not exist": (
        _hand_xml(
            more='<equality><joint name="mimic" joint1="j1" joint2="ghost"/></equality>'
        ),
        {},
        "MuJoCo cannot compile it: Error: unknown element 'ghost' in equality constraint",
    ),
    "coupling to a joint outside the hand": (
        _hand_xml(
            more='<worldbody><body name="obj"><joint name="obj_j" range="0 1"/><geom size="0.01"/></body></worldbody>'
            '<equality><joint name="mimic" joint1="j1" joint2="obj_j"/></equality>'
        ).replace("</worldbody><worldbody>", ""),
        {},
        "equality 'mimic' couples joint 'obj_j', which is not a joint of the hand",
    ),
    "nonlinear coupling": (
        _hand_xml(
            extra='<body name="y"><joint name="j2" range="0 1"/><geom size="0.01"/></body>',
            more='<equality><joint name="quad" joint1="j2" joint2="j1" polycoef="0 1 0.5 0 0"/></equality>',
        ),
        {},
        "equality 'quad': polycoef .* is not linear",
    ),
    "joint coupled twice": (
        _hand_xml(
            extra='<body name="y"><joint name="j2" range="0 1"/><geom size="0.01"/></body>',
            more='<equality><joint name="e1" joint1="j2" joint2="j1"/><joint name="e2" joint1="j2"/></equality>',
        ),
        {},
        "joint 'j2' is coupled twice",
    ),
    "coupling cycle": (
        _hand_xml(
            extra='<body name="y"><joint name="j2" range="0 1"/><joint name="j3" range="0 1"/><geom size="0.01"/></body>',
            more='<equality><joint name="e1" joint1="j2" joint2="j3"/><joint name="e2" joint1="j3" joint2="j2"/></equality>',
        ),
        {},
        "form a cycle",
    ),
    "mesh collision geom": (
        _hand_xml(assets=_MESH, geom='<geom name="shell" type="mesh" mesh="blob"/>'),
        {},
        "collision geom 'shell' on body 'palm' is of type mesh",
    ),
    "ellipsoid collision geom": (
        _hand_xml(geom='<geom name="egg" type="ellipsoid" size="0.01 0.02 0.03"/>'),
        {},
        "collision geom 'egg' on body 'palm' is of type ellipsoid",
    ),
    "not an MJCF file": (
        "<mujoco><worldbody><body></mujoco>",
        {},
        "MuJoCo cannot compile it",
    ),
}


@pytest.mark.parametrize("case", list(_BAD_FILES))
def test_bad_files_raise_value_error_naming_the_element(tmp_path, case):
    xml, kwargs, message = _BAD_FILES[case]
    path = tmp_path / "hand.xml"
    path.write_text(xml)
    with pytest.raises(ValueError, match=message):
        mh.hand_from_mjcf(path, **kwargs)


def test_the_bad_file_template_is_good(tmp_path):
    """The bad files above differ from a good one only by their defect."""
    path = tmp_path / "good.xml"
    path.write_text(
        _hand_xml(
            assets=_MESH,
            geom='<geom name="visual" type="mesh" mesh="blob" contype="0" conaffinity="0"/>',
        )
    )
    hand = mh.hand_from_mjcf(path)
    assert (
        hand.finger_names == ("f",)
        and hand.actuated_joint_names == ("j1",)
        and "visual" not in hand.geom_names
    )


def test_missing_file_and_bad_arguments(tmp_path, hands):
    with pytest.raises(ValueError, match="no such MJCF file"):
        mh.hand_from_mjcf(tmp_path / "absent.xml")
    path = tmp_path / "hand.xml"
    path.write_text(_hand_xml())
    with pytest.raises(ValueError, match="wrist_body: no body named 'arm'"):
        mh.hand_from_mjcf(path, wrist_body="arm")
    with pytest.raises(ValueError, match="finger_names"):
        mh.hand_from_mjcf(path, finger_names=("a", "b"))
    with pytest.raises(ValueError, match="tip_sites"):
        mh.hand_from_mjcf(path, tip_sites="f_tip")
    hand, _ = hands["allegro"]
    with pytest.raises(ValueError, match="q: expected shape"):
        mk.tip_positions(hand, np.zeros(15), np.zeros(6))
    with pytest.raises(ValueError, match="wrist: expected shape"):
        mk.tip_jacobian(hand, np.zeros(16), np.zeros(7))
    with pytest.raises(TypeError, match="hand: expected an MJCFHand"):
        mk.tip_positions(graspjax.dlr_hit2(), np.zeros(15), np.zeros(6))


def test_meshes_become_bounding_capsules_only_when_asked(tmp_path):
    path = tmp_path / "mesh.xml"
    path.write_text(
        _hand_xml(
            assets=_MESH,
            geom='<geom name="shell" type="mesh" mesh="blob" pos="0.01 0 0" euler="0.3 0 0.2"/>',
        )
    )
    with pytest.warns(
        UserWarning,
        match=r"mesh collision geoms \['shell'\] replaced by their bounding capsules",
    ):
        hand = mh.hand_from_mjcf(path, approximate_meshes=True)
    assert hand.approximated_geoms == ("shell",)
    g = hand.geom_names.index("shell")
    assert hand.geom_types[g] == "capsule"
    # every vertex of the mesh, placed by MuJoCo (mesh frame -> geom pose), lies inside the capsule
    model = mujoco.MjModel.from_xml_path(str(path))
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    mesh = model.mesh("blob")
    verts = model.mesh_vert[mesh.vertadr[0] : mesh.vertadr[0] + mesh.vertnum[0]].astype(
        np.float64
    )
    p_world = verts @ data.geom("shell").xmat.reshape(3, 3).T + data.geom("shell").xpos
    T = np.asarray(kinematics(hand, np.zeros(1), np.zeros(6))[2])[g]
    r, half = float(hand.geom_size[g, 0]), float(hand.geom_size[g, 1])
    a, b = T[:3, 3] - half * T[:3, 2], T[:3, 3] + half * T[:3, 2]
    t = np.clip(
        (p_world - a) @ (b - a) / max(float((b - a) @ (b - a)), 1e-30), 0.0, 1.0
    )
    dist = np.linalg.norm(p_world - (a + t[:, None] * (b - a)), axis=1)
    assert np.all(dist <= r + 1e-12)
    assert r <= np.max(
        np.linalg.norm(verts - verts.mean(0), axis=1)
    )  # not absurdly large
