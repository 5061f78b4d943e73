"""The MJX model of a grasp check (host-side): the hand and the object in one MuJoCo model, its
collision pairs pruned to those that can touch (contype/conaffinity bit classes, the palm against
cylinders and ellipsoids measured analytically where MJX lacks the pair), put on the device.

graspjax.verify.mjx_check runs the batched check on it."""

from __future__ import annotations

import dataclasses
import xml.etree.ElementTree as ET

import mujoco
import numpy as np

from graspjax.model.hand import HandModel
from graspjax.model.objects import Box, Cylinder, Ellipsoid, Mesh, Sphere
from graspjax.verify.mjcf import (
    WRIST_JOINTS,
    add_object_assets,
    finger_joint_names,
    hand_mjcf,
    object_geom_attributes,
)

__all__ = ["HandMJX", "make_hand_mjx", "check_model_xml", "DEFAULT_REPORT_RANGE", "DEFAULT_PENETRATION_TOL",
           "DEFAULT_TIP_GAP_TOL"]


def _import_mjx():
    """``mujoco.mjx``, imported without the line it prints to stdout when the optional ``warp``
    package is absent ("Failed to import warp: ..."): the CLI's stdout stays the report."""
    import contextlib
    import io

    with contextlib.redirect_stdout(io.StringIO()):
        from mujoco import mjx
    return mjx


DEFAULT_REPORT_RANGE = 0.02  # [m] C MuJoCo reports pairs closer than this (geom margins), probes measure this far


DEFAULT_PENETRATION_TOL = 5e-4  # [m] allowed overlap (MJX's SDF colliders are approximate to ~0.2 mm at contact)


DEFAULT_TIP_GAP_TOL = 1e-3  # [m] a fingertip farther than this from the surface does not touch


# contype/conaffinity bits: hand geoms collide with each other (bit 1) and with the object (bit 2);
# the palm drops bit 2 when its object pair is measured analytically; probes see only the object.
_HAND_BITS = (1, 3)


_OBJECT_BITS = (2, 2)


_PALM_NO_OBJECT_BITS = (1, 1)


_PROBE_BITS = (0, 2)


_CONVEX_TYPES = {int(mujoco.mjtGeom.mjGEOM_BOX), int(mujoco.mjtGeom.mjGEOM_MESH)}


_SDF_TYPES = {int(mujoco.mjtGeom.mjGEOM_CYLINDER), int(mujoco.mjtGeom.mjGEOM_ELLIPSOID)}


def _object_type(obj) -> str:
    for cls, name in ((Cylinder, "cylinder"), (Sphere, "sphere"), (Box, "box"), (Ellipsoid, "ellipsoid"),
                      (Mesh, "mesh")):
        if isinstance(obj, cls):
            return name
    raise TypeError(f"obj: expected a Cylinder, Sphere, Box or Ellipsoid, got {type(obj).__name__}")


def _object_fingerprint(obj) -> dict[str, np.ndarray]:
    """The object's fields that the MJX model bakes in (host-side copies)."""
    out = {"position": obj.position, "rotation": obj.rotation}
    if isinstance(obj, Mesh):  # the mesh is baked in by its file's hash and scale
        out["mesh_sha256_scale"] = np.frombuffer(bytes.fromhex(obj.source.sha256), np.uint8).astype(np.float64)
        out["mesh_scale"] = np.asarray(obj.source.scale)
    for field in ("radius", "height", "half_extents", "semi_axes"):
        if hasattr(obj, field):
            out[field] = getattr(obj, field)
    return {k: np.asarray(v, dtype=np.float64) for k, v in out.items()}


def check_model_xml(hand: HandModel, obj, *, report_range: float = DEFAULT_REPORT_RANGE,
                    palm_object: bool = True, probes: bool = False) -> str:
    """MJCF of the check model: :func:`graspjax.hand_mjcf` plus the object (a static primitive
    ``object``), geom margins ``report_range / 2``, contact bits (see the module docstring) and,
    with ``probes``, one probe sphere ``{finger}_probe`` of radius r + report_range per finger.

    ``palm_object=False`` removes the palm–object pair (contype/conaffinity bits).
    """
    root = ET.fromstring(hand_mjcf(hand, model_name="dlr_hit2_check"))
    # mujoco-mjx 3.17 collides meshes without margins only: for a mesh the pairs report
    # penetrations (dist < 0) and the probes' overlap (a fingertip within report_range), not gaps
    margin = "0" if isinstance(obj, Mesh) else repr(0.5 * float(report_range))
    for geom in root.iter("geom"):
        if geom.get("name") == "floor":
            continue
        bits = _HAND_BITS if (palm_object or geom.get("name") != "palm") else _PALM_NO_OBJECT_BITS
        geom.set("contype", str(bits[0]))
        geom.set("conaffinity", str(bits[1]))
        geom.set("margin", margin)
    r_probe = float(hand.fingertip_radius) + float(report_range)
    if probes:
        for finger in hand.finger_names:
            body = root.find(f".//body[@name='{finger}_distal']")
            tip = body.find(f"site[@name='{finger}_tip']")
            ET.SubElement(body, "geom", name=f"{finger}_probe", type="sphere", size=repr(r_probe), pos=tip.get("pos"),
                          contype=str(_PROBE_BITS[0]), conaffinity=str(_PROBE_BITS[1]), margin=margin,
                          group="3", rgba="1 0 0 0.1", mass="0")
    attrs = object_geom_attributes(obj)
    add_object_assets(root, obj)
    world = root.find("worldbody")
    body = ET.SubElement(world, "body", name="object", pos=attrs.pop("pos"), quat=attrs.pop("quat"))
    ET.SubElement(body, "geom", name="object", contype=str(_OBJECT_BITS[0]), conaffinity=str(_OBJECT_BITS[1]),
                  margin=margin, **attrs)
    ET.indent(root)
    return ET.tostring(root, encoding="unicode") + "\n"


@dataclasses.dataclass(frozen=True, eq=False)
class HandMJX:
    """The MJX model of hand + object and the static tables that read its contacts.

    Build with :func:`make_hand_mjx`; pass to :func:`check_contacts`. Not a pytree: it holds the
    compiled check functions (one compilation per batch shape).

    Attributes:
      hand: the hand model; object_type: "cylinder" | "sphere" | "box" | "ellipsoid".
      model: the C ``MjModel`` of the same XML (names, and the reference in the tests).
      mjx_model: ``mjx.put_model(model)``.
      pair_geoms: (P, 2) geom ids of the checked pairs; pair_names: their geom names.
      pair_kind: (P,) "closed_form" | "convex" | "sdf" per pair (what MJX's dist means).
      pair_class: (P,) "finger_finger" | "finger_palm" | "tip_object" | "body_object" | "probe".
      body_geom_names: the non-fingertip hand geoms of ``object_penetration``.
      analytic_pairs: pairs measured with graspjax.grasp.clearance instead of MJX (see module doc).
      probes: whether fingertip distances come from probe spheres (box objects).
      report_range, penetration_tol, tip_gap_tol: [m]; fast_compile: see :func:`make_hand_mjx`.
    """

    hand: HandModel
    object_type: str
    object_fields: dict
    model: mujoco.MjModel
    mjx_model: object
    xml: str
    pair_geoms: np.ndarray
    pair_names: tuple
    pair_kind: tuple
    pair_class: tuple
    body_geom_names: tuple
    analytic_pairs: tuple
    probes: bool
    report_range: float
    penetration_tol: float
    tip_gap_tol: float
    fast_compile: bool
    _tables: dict = dataclasses.field(repr=False)
    _compiled: dict = dataclasses.field(default_factory=dict, repr=False)


def _geom_class(name: str, hand: HandModel) -> tuple[str, int]:
    """("palm" | "mount" | "link" | "tip" | "probe" | "object", finger index or -1)."""
    if name in ("palm", "object"):
        return name, -1
    finger, part = name.split("_", 1)
    i = hand.finger_names.index(finger)
    if part == "mount":
        return "mount", i
    if part in ("tip", "probe"):
        return part, i
    return "link", i


def make_hand_mjx(hand: HandModel, obj, *, unsupported: str = "raise", report_range: float = DEFAULT_REPORT_RANGE,
                  penetration_tol: float = DEFAULT_PENETRATION_TOL, tip_gap_tol: float = DEFAULT_TIP_GAP_TOL,
                  fast_compile: bool = False) -> HandMJX:
    """Host-side set-up of the MJX check for one hand and one object (§ module docstring).

    Args:
      hand: the hand model; needs fingertip spheres (``fingertip_radius > 0``).
      obj: a Cylinder, Sphere, Box or Ellipsoid; baked into the model (its type, size, pose).
      unsupported: "raise" (default) -- a ``ValueError`` naming any geom pair MJX has no
        collision function for; "analytic" -- measure such pairs (palm–cylinder,
        palm–ellipsoid) with :func:`graspjax.box_object_distance` and list them in
        ``analytic_pairs``.
      report_range: [m] margin range of the check model (C MuJoCo reports pairs closer than
        this) and the probe range for box objects.
      penetration_tol: [m] overlap tolerated by the pass/fail (MJX's SDF colliders are
        approximate); tip_gap_tol: [m] largest fingertip–surface gap that counts as touching.
      fast_compile: compile the check with XLA's CPU backend optimizations off (about 40 %
        less compile time, about twice the run time): for tests and small batches.
    Raises:
      ValueError naming the field for bad values, or naming the geom pair MJX lacks.
    """
    mjx = _import_mjx()
    from mujoco.mjx._src import collision_driver

    if not isinstance(hand, HandModel):
        raise TypeError(f"hand: expected a HandModel, got {type(hand).__name__}")
    kind = _object_type(obj)
    if unsupported not in ("raise", "analytic"):
        raise ValueError(f"unsupported: must be 'raise' or 'analytic', got {unsupported!r}")
    if not float(hand.fingertip_radius) > 0:
        raise ValueError("hand.fingertip_radius: the contact check needs fingertip spheres (> 0); a point fingertip "
                         "cannot touch the object without its distal link entering it")
    for name, value in (("report_range", report_range), ("penetration_tol", penetration_tol),
                        ("tip_gap_tol", tip_gap_tol)):
        if not (np.isfinite(value) and value > 0):
            raise ValueError(f"{name}: must be finite and > 0, got {value!r}")
    if tip_gap_tol >= report_range:
        raise ValueError(f"tip_gap_tol: must be < report_range ({report_range}), got {tip_gap_tol}")
    fields = _object_fingerprint(obj)
    for k, v in fields.items():
        if not np.all(np.isfinite(v)):
            raise ValueError(f"obj.{k}: contains NaN or inf")

    probes = kind in ("box", "mesh")
    xml = check_model_xml(hand, obj, report_range=report_range, probes=probes)
    model = mujoco.MjModel.from_xml_string(xml)
    analytic = []
    missing = []
    for g1, g2, _ in collision_driver.geom_pairs(model):
        t1, t2 = int(model.geom_type[g1]), int(model.geom_type[g2])
        if not collision_driver.has_collision_fn(mujoco.mjtGeom(t1), mujoco.mjtGeom(t2)):
            missing.append((model.geom(g1).name, mujoco.mjtGeom(t1).name[7:].lower(),
                            model.geom(g2).name, mujoco.mjtGeom(t2).name[7:].lower()))
    if kind == "mesh" and not any("palm" in (a, b) for a, _, b, _ in missing):
        # mujoco-mjx 3.17 has box-mesh only without geom margins ("margin/gap not implemented")
        missing.append(("palm", "box", "object", "mesh"))
    if missing:
        names = ", ".join(f"{a} ({ta}) – {b} ({tb})" for a, ta, b, tb in missing)
        pairs = {tuple(sorted((a, b))) for a, _, b, _ in missing}
        if unsupported == "raise" or pairs != {("object", "palm")}:
            raise ValueError(
                f"obj: MJX (mujoco-mjx {mujoco.__version__}) has no collision function for the geom pair(s) {names}; "
                "pass unsupported='analytic' to measure the palm–object pair with graspjax.box_object_distance "
                "instead (reported in HandMJX.analytic_pairs)")
        analytic.append(("palm", "object"))
        xml = check_model_xml(hand, obj, report_range=report_range, palm_object=False, probes=probes)
        model = mujoco.MjModel.from_xml_string(xml)

    # the contact layout of mjx.collision: groups in the order of collision_driver._geom_groups,
    # each pair repeated ncon times, grouped by condim (sorted)
    groups = collision_driver._geom_groups(model)
    slots_by_condim: dict[int, list] = {}
    for key, rows in groups.items():
        ncon = collision_driver._COLLISION_FUNC[key.types].ncon
        for g1, g2, _ in rows:
            slots_by_condim.setdefault(int(key.condim), []).extend([(int(g1), int(g2))] * ncon)
    slots = [s for c in sorted(slots_by_condim) for s in slots_by_condim[c]]
    pair_list = sorted(set(slots), key=slots.index)
    pair_index = {p: k for k, p in enumerate(pair_list)}
    slot_pair = np.array([pair_index[s] for s in slots], dtype=np.int32)

    names, kinds, classes = [], [], []
    for g1, g2 in pair_list:
        n1, n2 = model.geom(g1).name, model.geom(g2).name
        t = {int(model.geom_type[g1]), int(model.geom_type[g2])}
        kinds.append("convex" if t & _CONVEX_TYPES else "sdf" if t & _SDF_TYPES else "closed_form")
        (c1, _), (c2, _) = _geom_class(n1, hand), _geom_class(n2, hand)
        cs = {c1, c2}
        if "object" in cs:
            other = c2 if c1 == "object" else c1
            classes.append({"probe": "probe", "tip": "tip_object"}.get(other, "body_object"))
        elif cs & {"palm", "mount"}:
            classes.append("finger_palm")
        else:
            classes.append("finger_finger")
        names.append((n1, n2))

    hand_geoms = [model.geom(g).name for g in range(model.ngeom) if model.geom(g).name not in ("floor", "object")]
    body_geoms = [n for n in hand_geoms if _geom_class(n, hand)[0] in ("palm", "mount", "link")]
    nf = hand.n_fingers
    tip_source = "probe" if probes else "tip_object"
    tip_pair = np.full(nf, -1, dtype=np.int32)
    body_pair = np.full(len(body_geoms), -1, dtype=np.int32)
    for k, ((n1, n2), cls) in enumerate(zip(names, classes)):
        other = n2 if n1 == "object" else n1
        if cls == tip_source:
            tip_pair[_geom_class(other, hand)[1]] = k
        elif cls == "body_object":
            body_pair[body_geoms.index(other)] = k
    if np.any(tip_pair < 0):
        raise AssertionError("every fingertip must have an object pair")  # pragma: no cover
    palm_analytic = -1
    if analytic:
        palm_analytic = body_geoms.index("palm")
    if np.any(np.delete(body_pair, [palm_analytic] if palm_analytic >= 0 else []) < 0):
        raise AssertionError("every non-fingertip geom must have an object pair")  # pragma: no cover

    # qpos layout: wrist joints (x, y, z, γ, β, α) and the four joints per finger (q3 = q2)
    wrist_adr = np.array([model.joint(n).qposadr[0] for n in WRIST_JOINTS], dtype=np.int32)
    finger_adr, finger_src = [], []
    for i, finger in enumerate(hand.finger_names):
        for j, name in enumerate(finger_joint_names(finger)):
            finger_adr.append(model.joint(name).qposadr[0])
            finger_src.append(3 * i + min(j, 2))
    tables = dict(
        slot_pair=slot_pair, n_pairs=len(pair_list),
        convex=np.array([k == "convex" for k in kinds]),
        finger_finger=np.array([c == "finger_finger" for c in classes]),
        finger_palm=np.array([c == "finger_palm" for c in classes]),
        tip_pair=tip_pair, body_pair=body_pair, palm_analytic=palm_analytic,
        wrist_adr=wrist_adr, wrist_src=np.array([0, 1, 2, 5, 4, 3], dtype=np.int32),
        finger_adr=np.array(finger_adr, dtype=np.int32), finger_src=np.array(finger_src, dtype=np.int32),
        probe_offset=float(report_range) if probes else 0.0,
        slot_geoms=np.array(slots, dtype=np.int32),
    )
    return HandMJX(hand=hand, object_type=kind, object_fields=fields, model=model, mjx_model=mjx.put_model(model),
                   xml=xml, pair_geoms=np.array(pair_list, dtype=np.int32), pair_names=tuple(names),
                   pair_kind=tuple(kinds), pair_class=tuple(classes), body_geom_names=tuple(body_geoms),
                   analytic_pairs=tuple(analytic), probes=probes, report_range=float(report_range),
                   penetration_tol=float(penetration_tol), tip_gap_tol=float(tip_gap_tol), fast_compile=bool(fast_compile),
                   _tables=tables)
