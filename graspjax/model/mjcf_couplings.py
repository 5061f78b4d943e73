"""The couplings of a hand read from MJCF (:func:`graspjax.model.mjcf_hand.hand_from_mjcf`): joint
and fixed-tendon equality constraints as q_dep = c0 + c1 q_indep, resolved through chains into
qpos_hand = c_off + C q over the actuated joints q (the DLR/HIT II's q3 = q2; conventions in
docs/adding-a-hand.md).
"""

from __future__ import annotations

import mujoco
import numpy as np

__all__ = ["read_couplings"]


def _name(model: mujoco.MjModel, objtype, i: int, kind: str) -> str:
    name = mujoco.mj_id2name(model, objtype, i)
    return name if name else f"<unnamed {kind} {i}>"




def read_couplings(model: mujoco.MjModel, src: str, joints: list[int], hand_body: str):
    """The hand's couplings q_dep = c0 + c1 q_indep from the model's active joint equalities and
    fixed-tendon equalities (module docstring of :mod:`graspjax.model.mjcf_hand`), resolved through
    chains.

    Args:
      model: the compiled model; src: the file (for messages); joints: the hand's joint ids in
        file order; hand_body: the name of the hand's top body (for messages).
    Returns:
      (couplings, actuated, C, c_off): ``couplings`` a list of (dependent joint, independent joint
      or "" for a locked one, c0, c1); ``actuated`` the positions in ``joints`` of the joints no
      coupling determines; qpos_hand = c_off + C q with C (len(joints), len(actuated)).
    Raises:
      ValueError naming the file and the equality, tendon or joint.
    """
    jindex = {j: k for k, j in enumerate(joints)}
    nj = len(joints)

    def joint_name(j):
        return _name(model, mujoco.mjtObj.mjOBJ_JOINT, j, "joint")

    direct: dict[int, tuple[int | None, float, float, str]] = {}
    couplings = []
    for e in range(model.neq):
        if not model.eq_active0[e]:
            continue
        ename = _name(model, mujoco.mjtObj.mjOBJ_EQUALITY, e, "equality")
        etype = int(model.eq_type[e])
        poly = np.asarray(model.eq_data[e, :5], dtype=np.float64)
        if etype == int(mujoco.mjtEq.mjEQ_JOINT):
            j1, j2 = int(model.eq_obj1id[e]), int(model.eq_obj2id[e])
            if j1 not in jindex and (j2 < 0 or j2 not in jindex):
                continue  # a constraint between joints of other bodies (an object, the wrist)
            for jj in (j1, j2):
                if jj >= 0 and jj not in jindex:
                    raise ValueError(
                        f"{src}: equality {ename!r} couples joint {joint_name(jj)!r}, which is not a joint "
                        f"of the hand below body {hand_body!r}"
                    )
            if j2 >= 0 and np.any(poly[2:] != 0):  # without joint2 MuJoCo uses a0 only
                raise ValueError(
                    f"{src}: equality {ename!r}: polycoef {poly.tolist()} is not linear; graspjax reads "
                    "couplings q1 - q1_0 = a0 + a1 (q2 - q2_0) only"
                )
            y0 = float(model.qpos0[model.jnt_qposadr[j1]])
            if j2 < 0:
                dep, ind, c0, c1 = j1, None, y0 + poly[0], 0.0
            else:
                x0 = float(model.qpos0[model.jnt_qposadr[j2]])
                dep, ind, c0, c1 = j1, j2, y0 + poly[0] - poly[1] * x0, poly[1]
        elif etype == int(mujoco.mjtEq.mjEQ_TENDON):
            t1, t2 = int(model.eq_obj1id[e]), int(model.eq_obj2id[e])
            tname = _name(model, mujoco.mjtObj.mjOBJ_TENDON, t1, "tendon")
            adr, num = int(model.tendon_adr[t1]), int(model.tendon_num[t1])
            wraps = [
                (
                    int(model.wrap_type[w]),
                    int(model.wrap_objid[w]),
                    float(model.wrap_prm[w]),
                )
                for w in range(adr, adr + num)
            ]
            if not any(wt == int(mujoco.mjtWrap.mjWRAP_JOINT) and o in jindex for wt, o, _ in wraps):
                continue  # not a tendon of the hand's joints
            if t2 >= 0 or num != 2 or any(wt != int(mujoco.mjtWrap.mjWRAP_JOINT) for wt, _, _ in wraps):
                raise ValueError(
                    f"{src}: equality {ename!r} on tendon {tname!r}: graspjax reads only a fixed tendon of "
                    "two joints held at its length (no tendon2)"
                )
            (_, ja, ka), (_, jb, kb) = wraps
            for jj in (ja, jb):
                if jj not in jindex:
                    raise ValueError(
                        f"{src}: tendon {tname!r} (equality {ename!r}) couples joint {joint_name(jj)!r}, "
                        f"which is not a joint of the hand below body {hand_body!r}"
                    )
            if kb == 0:  # without tendon2 MuJoCo uses a0 of polycoef only
                raise ValueError(
                    f"{src}: equality {ename!r} on tendon {tname!r}: the coefficient of its second joint "
                    f"{joint_name(jb)!r} is 0, so it determines no joint"
                )
            qa0, qb0 = (float(model.qpos0[model.jnt_qposadr[jj]]) for jj in (ja, jb))
            # ka (qa - qa0) + kb (qb - qb0) = a0  =>  qb = qb0 + (a0 + ka qa0)/kb - (ka/kb) qa
            dep, ind, c0, c1 = jb, ja, qb0 + (poly[0] + ka * qa0) / kb, -ka / kb
        else:
            continue  # connect, weld, flex: not joint couplings (a scene's wrist weld, for instance)
        if dep in direct:
            raise ValueError(
                f"{src}: joint {joint_name(dep)!r} is coupled twice (equalities {direct[dep][3]!r} and {ename!r})"
            )
        if ind == dep:
            raise ValueError(f"{src}: equality {ename!r} couples joint {joint_name(dep)!r} to itself")
        direct[dep] = (ind, float(c0), float(c1), ename)
        couplings.append(
            (
                joint_name(dep),
                "" if ind is None else joint_name(ind),
                float(c0),
                float(c1),
            )
        )

    actuated = [jindex[j] for j in joints if j not in direct]
    if not actuated:
        raise ValueError(f"{src}: every joint of the hand is coupled; nothing is actuated")
    col = {j: a for a, j in enumerate(actuated)}
    C = np.zeros((nj, len(actuated)))
    c_off = np.zeros(nj)

    def resolve(j: int, seen: tuple[int, ...]) -> tuple[float, np.ndarray]:
        k = jindex[j]
        if j not in direct:
            row = np.zeros(len(actuated))
            row[col[k]] = 1.0
            return 0.0, row
        if j in seen:
            raise ValueError(f"{src}: the couplings of joints {[joint_name(s) for s in seen]} form a cycle")
        ind, c0, c1, _ = direct[j]
        if ind is None:
            return c0, np.zeros(len(actuated))
        o, row = resolve(ind, seen + (j,))
        return c0 + c1 * o, c1 * row

    for j in joints:
        c_off[jindex[j]], C[jindex[j]] = resolve(j, ())
    return couplings, actuated, C, c_off
