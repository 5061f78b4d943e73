"""``graspjax grasp``: evaluate one grasp (posture, wrist, object) from a TOML file or the
built-in default and print its metrics, checks and MuJoCo penetration table.
"""

from __future__ import annotations

import json
import pathlib
from typing import Any

from graspjax.grasp.contacts import (
    contact_frames,
    grasp_matrix,
    grasp_pinv,
    hand_object_jacobian,
)
from graspjax.grasp.metrics import (
    ferrari_canny_epsilon,
    force_norm,
    joint_limit_distance,
    manipulability,
)
from graspjax.io.config import read_toml
from graspjax.io.config_checks import MAX_MU
from graspjax.model import kinematics
from graspjax.model.hand import dlr_hit2, finger_reach
from graspjax.model.kinematics import (
    CONTACT_MODELS,
    fingertip_positions,
    hand_jacobian,
    inverse_kinematics,
)
from graspjax.model.objects import box, cylinder, ellipsoid, sphere, weight_wrench
from graspjax.model.surfaces import signed_distance, surface_normal
from graspjax.verify import mjcf

# A grasp of the thesis' cylinder (⌀4 cm x 15 cm, 200 g, axis along y, μ = 0.8) with the point
# fingertip: fingertips on the surface within the joint limits (found by least squares on the
# fingertip signed distances from random starts, keeping fingertips off the caps and choosing a
# large Ferrari-Canny ε). It
# satisfies the thesis' constraints only -- its links pass into the object (the MuJoCo line of
# the report says by how much): a reproduction-mode grasp, not a physically possible one, shown by
# ``graspjax grasp --reproduction``.
REPRODUCTION_GRASP: dict[str, Any] = {
    "hand": {"fingertip_radius": 0.0},
    "object": {"type": "cylinder", "radius": 0.02, "height": 0.15, "position": [0.0, 0.0, 0.0],
               "orientation": [0.0, 0.0, 0.0], "mass": 0.2},
    "contact": {"mu": 0.8, "model": "hard", "gravity": [0.0, -9.81, 0.0], "cone_edges": 8},
    "grasp": {
        "q": [-0.14726607627720514, 0.5780472293426899, 0.5371766932830822, 0.08117413918105258, 0.7114708962999682,
              0.5902388144908601, -0.007868518806443549, 0.6577952560730264, 0.5214164425546454, 0.03099834649465372,
              0.8492023218784992, 0.6870782587957107, -0.20875321938545252, 0.6266977344347382, 0.49475671392382314],
        "wrist": [0.014140430358818118, -0.05728569610417934, 0.16174669172508468, 3.1237426702994635,
                  0.1820271989205448, 1.9772513511433614],
    },
}

DEFAULT_GRASP = REPRODUCTION_GRASP  # the name the tests of other modules import its values by

# What a bare ``graspjax`` shows: a physically possible grasp of the same cylinder (weighing 2 N)
# with the 10 mm fingertip spheres -- the best feasible grasp of ``graspjax sweep --restarts 6``
# (the built-in default configuration: joint-angle formulation 4b, non-penetration on, seed 0;
# restart 5, commit 8cc3983, float64, tests/data/grasp_cylinder_4cm_collision_free.json):
# fingertips on the surface, every link, the palm and the fingers clear of the object and of each
# other, the exact-cone optimal grasp force F* = 1.188072 N.
COLLISION_FREE_GRASP: dict[str, Any] = {
    "hand": {"fingertip_radius": 0.01},
    "object": {"type": "cylinder", "radius": 0.02, "height": 0.15, "position": [0.0, 0.0, 0.0],
               "orientation": [0.0, 0.0, 0.0], "mass": 0.2038735983690112},
    "contact": {"mu": 0.8, "model": "hard", "gravity": [0.0, -9.81, 0.0], "cone_edges": 8},
    "grasp": {
        "q": [-0.2604386924795412, 0.089578699044829, 0.08777705946312948, 0.04367948275414754, 0.3600416783018293,
              0.3018245558825109, 0.08662358988426527, 0.635639789640953, 0.10741324728060692, -0.2617891999247208,
              0.9384746402728336, 0.5970102772580517, 0.2317045063503764, 0.6922299137388827, 0.08796985194492403],
        "wrist": [0.11987418382535585, -0.049887807481717505, -0.13055402547711067,
                  0.024829352591853832, -1.2929615408022146, -0.568957235799713],
    },
}
COLLISION_FREE_F_STAR = 1.188072  # N, the GFO optimum at its contacts (from the sweep that found it)

_SCHEMA: dict[str, dict[str, type | tuple[type, ...]]] = {
    "hand": {"fingertip_radius": (int, float)},
    "object": {"type": str, "radius": (int, float), "height": (int, float), "half_extents": list, "semi_axes": list,
               "file": str, "scale": (int, float), "resolution": int, "position": list, "orientation": list, "mass": (int, float)},
    "contact": {"mu": (int, float), "model": str, "gravity": list, "cone_edges": int},
    "grasp": {"q": list, "wrist": list},
}

def _mesh_object(file, **kw):
    """A mesh object (docs/meshes.md; imported when used): its distance grid is cached on disk."""
    from graspjax.model.meshes import mesh

    return mesh(file, **kw)


_OBJECT_CONSTRUCTORS = {"cylinder": cylinder, "sphere": sphere, "box": box, "ellipsoid": ellipsoid, "mesh": _mesh_object}
_OBJECT_SIZES = {"cylinder": ("radius", "height"), "sphere": ("radius",), "box": ("half_extents",), "ellipsoid": ("semi_axes",),
                 "mesh": ("file",)}
_SIZE_KEYS = ("radius", "height", "half_extents", "semi_axes", "file", "scale", "resolution")


class UsageError(ValueError):
    """Bad command-line or file input: reported in one line, exit status 2."""


def _merge(source: str, user: dict, base: dict | None = None) -> dict:
    """Overlay a user's grasp file on ``base`` (default :data:`REPRODUCTION_GRASP`), rejecting
    unknown tables and keys."""
    out = json.loads(json.dumps(REPRODUCTION_GRASP if base is None else base))
    for table, values in user.items():
        if table not in _SCHEMA:
            raise UsageError(f"{source}: unknown table [{table}] (known: {', '.join(_SCHEMA)})")
        if not isinstance(values, dict):
            raise UsageError(f"{source}: [{table}] must be a table")
        for key, value in values.items():
            if key not in _SCHEMA[table]:
                raise UsageError(f"{source}: unknown key {table}.{key} (known: {', '.join(_SCHEMA[table])})")
            if isinstance(value, bool) or not isinstance(value, _SCHEMA[table][key]):
                raise UsageError(f"{source}: {table}.{key} has the wrong type ({type(value).__name__})")
            if table == "object" and key == "file":  # relative to the grasp file, as in a sweep's configuration
                value = str(pathlib.Path(source).parent / pathlib.Path(value).expanduser())
            out[table][key] = value
        if table == "object" and "type" in values:  # sizes of another shape do not carry over
            for k in _SIZE_KEYS:
                if k not in values:
                    out["object"].pop(k, None)
    return out


def _load(path: str | None, base: dict | None = None) -> dict:
    """The grasp of a file overlaid on ``base``, or ``base`` itself (default: :data:`REPRODUCTION_GRASP`,
    the library's long-standing default; ``graspjax`` passes :data:`COLLISION_FREE_GRASP`)."""
    base = REPRODUCTION_GRASP if base is None else base
    if path is None:
        return json.loads(json.dumps(base))
    return _merge(path, read_toml(path, UsageError), base)


def evaluate(cfg: dict, source: str = "grasp") -> dict:
    """Place the grasp of ``cfg`` and compute its geometry and metrics (host-side, eager).

    Returns a JSON-serializable report. Raises ``ValueError`` naming the field on bad input.
    Precision follows JAX's configuration (the command line turns on float64).
    """
    import numpy as np


    def field(fn, name, *args, **kw):
        try:
            return fn(*args, **kw)
        except ValueError as exc:
            raise UsageError(f"{source}: {name}: {exc}") from None

    hand = field(dlr_hit2, "hand", cfg["hand"]["fingertip_radius"])
    o = cfg["object"]
    kind = o["type"]
    if kind not in _OBJECT_SIZES:
        raise UsageError(f"{source}: object.type must be one of {', '.join(_OBJECT_SIZES)}, got {kind!r}")
    missing = [k for k in _OBJECT_SIZES[kind] if k not in o]
    if missing:
        raise UsageError(f"{source}: object.{missing[0]} is required for a {kind}")
    sizes = [o[k] for k in _OBJECT_SIZES[kind]]
    extra = {k: o[k] for k in ("scale", "resolution") if k in o}  # the mesh's; mesh() has the defaults
    if kind != "mesh" and extra:
        raise UsageError(f"{source}: object.{next(iter(extra))} is for a mesh, not a {kind}")
    if kind == "mesh" and not pathlib.Path(o["file"]).is_file():
        raise UsageError(f"{source}: object.file: no such file: {o['file']}")
    obj = field(_OBJECT_CONSTRUCTORS[kind], "object", *sizes, position=o["position"], orientation=o["orientation"],
                mass=o["mass"], **extra)
    c = cfg["contact"]
    mu = c["mu"]

    if not 0 < mu <= MAX_MU:
        raise UsageError(f"{source}: contact.mu must be > 0 and <= {MAX_MU:g}, got {mu}")
    if c["model"] not in CONTACT_MODELS:
        raise UsageError(f"{source}: contact.model must be one of {', '.join(CONTACT_MODELS)}, got {c['model']!r}")
    if c["cone_edges"] < 3:
        raise UsageError(f"{source}: contact.cone_edges must be an integer >= 3, got {c['cone_edges']}")
    q = field(lambda: np.asarray(kinematics.as_array("q", cfg["grasp"]["q"], (15,))), "grasp")
    wrist = field(lambda: np.asarray(kinematics.as_array("wrist", cfg["grasp"]["wrist"], (6,))), "grasp")
    if q.ndim != 1 or wrist.ndim != 1:
        raise UsageError(f"{source}: grasp.q and grasp.wrist must be flat lists of 15 and 6 numbers")
    gravity = field(lambda: weight_wrench(obj, c["gravity"]), "contact.gravity")
    # the object within the hand's reach: no finger whose base is farther from the surface than
    # the finger is long (a cheap bound; catches wrong units and misplaced objects)
    p_wrist_base, reach = finger_reach(hand)
    T = np.asarray(kinematics.wrist_transform(wrist))
    sd_base = np.asarray(signed_distance(obj, p_wrist_base @ T[:3, :3].T + T[:3, 3]))
    for name, sd, rch in zip(hand.finger_names, sd_base, reach):
        if sd > rch:
            raise UsageError(f"{source}: object.position: out of the hand's reach: the {name} finger's base is "
                             f"{sd:.3f} m from the object's surface and reaches {rch:.3f} m (check grasp.wrist and "
                             "object.position, in metres)")

    p_tip = np.asarray(fingertip_positions(hand, q, wrist))
    r_tip = float(hand.fingertip_radius)
    normals = np.asarray(surface_normal(obj, p_tip))  # inward, at the nearest surface point
    p_contact = p_tip + r_tip * normals
    distance = np.asarray(signed_distance(obj, p_tip)) - r_tip
    R = np.asarray(contact_frames(normals))
    com = np.asarray(obj.position)
    G = np.asarray(grasp_matrix(p_contact, None, com, c["model"], frames=R))
    J = np.asarray(hand_jacobian(hand, q, wrist, R, p_contact, contact=c["model"]))
    H = np.asarray(hand_object_jacobian(G, J))
    ik = inverse_kinematics(hand, p_tip, wrist)
    lo, hi = np.asarray(hand.q_min), np.asarray(hand.q_max)
    in_limits = ((q >= lo - 1e-12) & (q <= hi + 1e-12)).reshape(5, 3).all(axis=1)
    # Minimum-norm contact forces balancing the weight: f = G†(-w_ext), eq. 4.1 with λ = 0. The
    # optimal forces (min F over the friction cones) need the GFO solver of the next issue.
    w_ext = np.asarray(gravity)
    f0 = np.asarray(grasp_pinv(G)) @ (-w_ext)
    m = {"hard": 3, "soft": 4, "frictionless": 1}[c["model"]]
    fb = f0.reshape(5, m)
    cone_ok = bool(np.all(np.hypot(fb[:, 1], fb[:, 2]) <= mu * fb[:, 0])) if m >= 3 else bool(np.all(fb[:, 0] >= 0))
    hard = c["model"] == "hard"
    eps = float(ferrari_canny_epsilon(p_contact, None, com, mu, frames=R, k=c["cone_edges"])) if hard else None
    report = {
        "hand": "DLR/HIT II", "fingertip_radius_m": r_tip,
        "object": {k: (list(map(float, v)) if isinstance(v, list) else v) for k, v in o.items()},
        "mu": mu, "contact_model": c["model"],
        "fingers": [
            {"finger": name, "q_rad": [float(x) for x in q[3 * i : 3 * i + 3]], "tip_world_m": p_tip[i].tolist(),
             "surface_distance_m": float(distance[i]), "within_limits": bool(in_limits[i])}
            for i, name in enumerate(hand.finger_names)
        ],
        "metrics": {
            "F_min_norm_force_N": float(force_norm(f0, c["model"])),
            "min_norm_force_in_cones": cone_ok,
            "M": float(manipulability(J)),
            "Q": float(joint_limit_distance(q, hand.q_min, hand.q_max)),
            "rank_G": int(np.linalg.matrix_rank(G)),
            "ferrari_canny_epsilon": eps,
            "force_closure": None if eps is None else eps > 1e-9,
            "ik_round_trip_rad": float(np.abs(np.asarray(ik.q) - q).max()),
            "H_force_ratio_min": float(1.0 / np.sqrt(np.linalg.eigvalsh(H @ H.T).max())),
        },
        "mujoco": _mujoco_penetration(hand, obj, q, wrist),
    }
    return report


def _mujoco_penetration(hand, obj, q, wrist) -> dict:
    """Deepest penetration between hand geoms and the object, and among hand geoms, by C MuJoCo.

    A mesh object is collided as MuJoCo collides it in the sweep's checks: its convex parts (or
    its hull), in a static body at the object's pose (graspjax.verify.mjcf_object)."""
    import xml.etree.ElementTree as ET

    import mujoco

    from graspjax.verify import mjcf_object

    root = ET.fromstring(mjcf.hand_mjcf(hand))
    attrs = {"name": "object", **mjcf.object_geom_attributes(obj)}
    body = ET.Element("body", name="object_body", pos=attrs.pop("pos", "0 0 0"), quat=attrs.pop("quat", "1 0 0 0"))
    root.find("worldbody").insert(0, body)
    attrs.pop("mass", None)
    mjcf_object.add_object_assets(root, obj)
    mjcf_object.add_object_geoms(body, obj, attrs)
    model = mujoco.MjModel.from_xml_string(ET.tostring(root, encoding="unicode"))
    data = mujoco.MjData(model)
    data.qpos[:] = mjcf.qpos_from_q(model, hand, q, wrist)
    mujoco.mj_forward(model, data)
    obj_ids = set(mjcf_object.object_collision_geoms(model))
    tips = {model.geom(f"{f}_tip").id for f in hand.finger_names if float(hand.fingertip_radius) > 0}
    worst_obj, worst_obj_pair, worst_hand, worst_hand_pair = 0.0, None, 0.0, None
    for con in data.contact[: data.ncon]:
        g1, g2 = int(con.geom1), int(con.geom2)
        pair = (model.geom(g1).name, model.geom(g2).name)
        if g1 in obj_ids or g2 in obj_ids:
            other = g2 if g1 in obj_ids else g1
            if other not in tips and other not in obj_ids and con.dist < worst_obj:
                worst_obj, worst_obj_pair = float(con.dist), pair
        elif con.dist < worst_hand:
            worst_hand, worst_hand_pair = float(con.dist), pair
    return {"deepest_link_object_penetration_m": max(0.0, -worst_obj), "link_object_pair": worst_obj_pair,
            "deepest_hand_hand_penetration_m": max(0.0, -worst_hand), "hand_hand_pair": worst_hand_pair}


def _print_table(rep: dict) -> None:
    o = rep["object"]
    if o["type"] == "mesh":
        sizes = f"{pathlib.Path(o['file']).name}, scale {o.get('scale', 1.0)}"
    else:
        sizes = ", ".join(f"{k} {o[k]}" for k in ("radius", "height", "half_extents", "semi_axes") if k in o) + " m"
    print(f"{rep['hand']} grasp of a {o['type']} ({sizes}, mass {o['mass']:.4g} kg), "
          f"mu {rep['mu']}, {rep['contact_model']}-finger contacts, fingertip radius {rep['fingertip_radius_m']} m")
    builtin = rep.get("builtin")
    if builtin == "collision-free":
        print(f"the built-in grasp: collision-free, found by the default sweep (6 restarts, seed 0); its optimal "
              f"grasp force F* = {COLLISION_FREE_F_STAR:.4f} N; "
              "graspjax grasp --reproduction shows the thesis-mode one")
    elif builtin == "reproduction":
        print("the built-in reproduction-mode grasp: the thesis' constraints only, point fingertips "
              "(links may enter the object)")
    print()
    print(f"{'finger':8s} {'q0':>8s} {'q1':>8s} {'q2':>8s}   {'tip x':>9s} {'tip y':>9s} {'tip z':>9s}   {'dist to surface':>15s}  limits")
    for f in rep["fingers"]:
        qa = f["q_rad"]
        x, y, z = f["tip_world_m"]
        print(f"{f['finger']:8s} {qa[0]:8.4f} {qa[1]:8.4f} {qa[2]:8.4f}   {x:9.5f} {y:9.5f} {z:9.5f}   "
              f"{f['surface_distance_m']:15.3e}  {'ok' if f['within_limits'] else 'VIOLATED'}")
    print("(angles in rad, positions in m, world frame)")
    print()
    m = rep["metrics"]
    lines = [
        ("F  at the min-norm force f = G†(-w) (eq. 2.29, 4.1 with λ = 0)", f"{m['F_min_norm_force_N']:.4f} N"),
        ("   that force inside the friction cones (eq. 2.25)", "yes" if m["min_norm_force_in_cones"] else
         "no (internal forces are needed: see force closure)"),
        ("M  manipulability sqrt(det J Jᵀ) (eq. 2.35)",
         f"{m['M']:.4e} m¹⁵ (J maps rad to m: small in SI units)" if m["M"] > 0 else f"{m['M']:.4e}"),
        ("Q  joint-limit distance (eq. 2.36)", f"{m['Q']:.4f}"),
        ("rank G (eq. 2.19)", f"{m['rank_G']}"),
        ("Ferrari-Canny ε (8-edge cones, torque / max |c - cm|)",
         "n/a" if m["ferrari_canny_epsilon"] is None else f"{m['ferrari_canny_epsilon']:.4f}"),
        ("force closure", "n/a" if m["force_closure"] is None else ("yes" if m["force_closure"] else "no")),
        ("IK(FK(q)) - q, max", f"{m['ik_round_trip_rad']:.1e} rad"),
    ]
    mj = rep["mujoco"]
    lines.append(("MuJoCo: deepest link-object penetration",
                  f"{1e3 * mj['deepest_link_object_penetration_m']:.1f} mm" + (f" ({'/'.join(mj['link_object_pair'])})" if mj["link_object_pair"] else "")))
    lines.append(("MuJoCo: deepest penetration between hand parts",
                  f"{1e3 * mj['deepest_hand_hand_penetration_m']:.1f} mm" + (f" ({'/'.join(mj['hand_hand_pair'])})" if mj["hand_hand_pair"] else "")))
    width = max(len(a) for a, _ in lines)
    for a, b in lines:
        print(f"{a:{width}s}  {b}")
    if mj["deepest_link_object_penetration_m"] > 1e-4 or mj["deepest_hand_hand_penetration_m"] > 1e-4:
        print("\nNote: links penetrate -- this grasp satisfies the thesis' constraints only (reproduction mode).")
    elif rep["fingertip_radius_m"] > 0:
        print("\nNo link, palm or finger enters the object or another finger (MuJoCo): a grasp the hand can make.")
