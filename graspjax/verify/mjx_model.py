"""The MJX model of a grasp check (host-side): the hand and the object in one MuJoCo model, its
collision pairs pruned to those that can touch (contype/conaffinity bit classes, the palm against
cylinders and ellipsoids measured analytically where MJX lacks the pair), put on the device.

graspjax.verify.mjx_check runs the batched check on it.

A hand read from an MJCF file (:class:`graspjax.model.mjcf_hand.MJCFHand`) gets a check model built
from its file (:mod:`graspjax.verify.mjcf_file`) with the same bits, margins, probes and classes:
its fingertip geoms are "tip", geoms moving with one finger "link", every other collision geom
"palm"; every box of it against a cylinder, an ellipsoid or a mesh is measured analytically.

A mesh with convex parts (``collision = "coacd"``, docs/meshes.md) has one collision geom per part;
the check reads them as one geom "object": a hand geom's object pair is the least distance over its
pairs with the parts (``pair_names`` and ``pair_geoms`` name the object, the first part's id)."""

from __future__ import annotations

import dataclasses
import xml.etree.ElementTree as ET

import mujoco
import numpy as np

from graspjax.model.hand import HandModel
from graspjax.model.mjcf_hand import MJCFHand
from graspjax.model.objects import Box, Cylinder, Ellipsoid, Mesh, Sphere
from graspjax.verify.mjcf import (
    OBJECT_VISUAL_GEOM,
    WRIST_JOINTS,
    add_object_assets,
    add_object_geoms,
    finger_joint_names,
    hand_mjcf,
    is_object_geom,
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
        out["mesh_convex_parts"] = np.asarray(float(obj.source.collision == "coacd"))
    for field in ("radius", "height", "half_extents", "semi_axes"):
        if hasattr(obj, field):
            out[field] = getattr(obj, field)
    return {k: np.asarray(v, dtype=np.float64) for k, v in out.items()}


def check_model_xml(hand: HandModel | MJCFHand, obj, *, report_range: float = DEFAULT_REPORT_RANGE,
                    palm_object: bool = True, probes: bool = False, no_object: tuple = ()) -> str:
    """MJCF of the check model: :func:`graspjax.hand_mjcf` plus the object (a static primitive
    ``object``), geom margins ``report_range / 2``, contact bits (see the module docstring) and,
    with ``probes``, one probe sphere ``{finger}_probe`` of radius r + report_range per finger.

    ``palm_object=False`` removes the palm–object pair (contype/conaffinity bits). A hand read from
    an MJCF file (:class:`MJCFHand`) gets its file, stripped to the hand's kinematics and collision
    geoms (:func:`graspjax.verify.mjcf_file_models.check_model_root`), the same bits and margins, and
    ``no_object`` names its geoms whose object pair is removed (boxes against a cylinder;
    ``palm_object=False``: every geom of class "palm").
    """
    # mujoco-mjx 3.17 collides meshes without margins only: for a mesh the pairs report
    # penetrations (dist < 0) and the probes' overlap (a fingertip within report_range), not gaps
    margin = "0" if isinstance(obj, Mesh) else repr(0.5 * float(report_range))
    if isinstance(hand, MJCFHand):
        from graspjax.verify import mjcf_file_models

        classes = mjcf_file_models.check_geom_classes(hand)
        no_object = set(no_object) | ({n for n, (c, _) in classes.items() if c == "palm"} if not palm_object else set())
        tips = {n for n, (c, _) in classes.items() if c == "tip" and n.startswith("gj_")}
        r_probe = np.asarray(hand.fingertip_radius, np.float64) + float(report_range)

        def bits(name):
            if name in tips:  # a sphere added inside a capsule's end: the fingertip against the object
                return _PROBE_BITS
            return _PALM_NO_OBJECT_BITS if name in no_object else _HAND_BITS

        root = mjcf_file_models.check_model_root(hand, bits=bits, margin=margin, probe_bits=_PROBE_BITS,
                                          r_probe=r_probe if probes else None)
        root.set("model", "file_hand_check")
        attrs = object_geom_attributes(obj)
        add_object_assets(root, obj)
        world = root.find("worldbody")
        body = ET.SubElement(world, "body", name="object", pos=attrs.pop("pos"), quat=attrs.pop("quat"))
        add_object_geoms(body, obj, {"name": "object", "class": "main", "contype": str(_OBJECT_BITS[0]),
                                     "conaffinity": str(_OBJECT_BITS[1]), "margin": margin, "gap": "0", **attrs})
        ET.indent(root)
        return ET.tostring(root, encoding="unicode") + "\n"
    root = ET.fromstring(hand_mjcf(hand, model_name="dlr_hit2_check"))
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
    add_object_geoms(body, obj, dict(name="object", contype=str(_OBJECT_BITS[0]), conaffinity=str(_OBJECT_BITS[1]),
                                     margin=margin, **attrs))
    ET.indent(root)
    return ET.tostring(root, encoding="unicode") + "\n"


@dataclasses.dataclass(frozen=True, eq=False)
class HandMJX:
    """The MJX model of hand + object and the static tables that read its contacts.

    Build with :func:`make_hand_mjx`; pass to :func:`check_contacts`. Not a pytree: it holds the
    compiled check functions (one compilation per batch shape).

    Attributes:
      hand: the hand model (a :class:`HandModel` or a hand read from an MJCF file, :class:`MJCFHand`);
        object_type: "cylinder" | "sphere" | "box" | "ellipsoid".
      model: the C ``MjModel`` of the same XML (names, and the reference in the tests).
      mjx_model: ``mjx.put_model(model)``.
      pair_geoms: (P, 2) geom ids of the checked pairs; pair_names: their geom names.
      pair_kind: (P,) "closed_form" | "convex" | "sdf" per pair (what MJX's dist means).
      pair_class: (P,) "finger_finger" | "finger_palm" | "tip_object" | "body_object" | "probe".
      body_geom_names: the non-fingertip hand geoms of ``object_penetration``.
      analytic_pairs: pairs measured with graspjax.grasp.clearance instead of MJX (see module doc):
        the palm for the built-in hand, every box of a file hand against a cylinder, ellipsoid or mesh.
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


def _file_analytic_pairs(missing, classify, unsupported: str) -> list[tuple[str, str]]:
    """A file hand's geom pairs MJX lacks, as (hand geom, "object") pairs measured with
    :func:`graspjax.box_object_distance`: each must be a box of the hand against the object (boxes
    against a cylinder, an ellipsoid or a mesh); ``ValueError`` naming them otherwise, or with
    ``unsupported="raise"``."""
    if not missing:
        return []
    pairs, other = [], []
    for a, ta, b, tb in missing:
        for hand_geom, t, obj_geom in ((a, ta, b), (b, tb, a)):
            if obj_geom == "object" and t == "box" and classify(hand_geom)[0] in ("palm", "link"):
                pairs.append((hand_geom, "object"))
                break
        else:
            other.append(f"{a} ({ta}) – {b} ({tb})")
    names = ", ".join(f"{a} ({ta}) – {b} ({tb})" for a, ta, b, tb in missing)
    if other:
        raise ValueError(f"hand: MJX (mujoco-mjx {mujoco.__version__}) has no collision function for the geom pair(s) "
                         f"{', '.join(other)}, and graspjax measures only a box of the hand against the object "
                         "analytically; use other primitives for these geoms")
    if unsupported == "raise":
        raise ValueError(
            f"obj: MJX (mujoco-mjx {mujoco.__version__}) has no collision function for the geom pair(s) {names}; "
            "pass unsupported='analytic' to measure the box–object pairs with graspjax.box_object_distance "
            "instead (reported in HandMJX.analytic_pairs)")
    return sorted(set(pairs), key=pairs.index)


def _check_convex_parts(model, tol: float) -> None:
    """``ValueError`` where mujoco-mjx's convex form of an object part (``mjx._src.mesh.convex``, what
    its mesh colliders use) has a face with a vertex more than ``tol`` in front of it: mujoco-mjx 3.17
    gives sliver facets inward normals, and its distances to such a part are wrong by centimetres
    (found on the torus's CoACD parts before graspjax.model.decomposition snapped their vertices)."""
    from mujoco.mjx._src import mesh as mjx_mesh

    for g in range(model.ngeom):
        name = model.geom(g).name
        if not name.startswith("object_part_"):
            continue
        c = mjx_mesh.convex(model, int(model.geom_dataid[g]))
        vert, face, normal = (np.asarray(x) for x in (c.vert, c.face, c.face_normal))
        worst = float(np.max(np.einsum("vk,fk->fv", vert, normal) - np.einsum("fk,fk->f", face[:, 0], normal)[:, None]))
        if worst > tol:
            raise ValueError(f"obj: mujoco-mjx's convex form of the collision part {name} has a face with a vertex "
                             f"{worst * 1e3:.3g} mm in front of it (its mesh distances would be wrong); use "
                             "[object] collision = \"hull\" for this mesh")


def make_hand_mjx(hand: HandModel, obj, *, unsupported: str = "raise", report_range: float = DEFAULT_REPORT_RANGE,
                  penetration_tol: float = DEFAULT_PENETRATION_TOL, tip_gap_tol: float = DEFAULT_TIP_GAP_TOL,
                  fast_compile: bool = False) -> HandMJX:
    """Host-side set-up of the MJX check for one hand and one object (§ module docstring).

    Args:
      hand: the hand model; needs fingertip spheres (``fingertip_radius > 0``). A hand read from an
        MJCF file (:class:`MJCFHand`) gets the check model of its file
        (:func:`check_model_xml`; docs/adding-a-hand.md, "Verification for a file hand").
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

    file_hand = isinstance(hand, MJCFHand)
    if not isinstance(hand, (HandModel, MJCFHand)):
        raise TypeError(f"hand: expected a HandModel or an MJCFHand, got {type(hand).__name__}")
    kind = _object_type(obj)
    if unsupported not in ("raise", "analytic"):
        raise ValueError(f"unsupported: must be 'raise' or 'analytic', got {unsupported!r}")
    if not np.all(np.asarray(hand.fingertip_radius, np.float64) > 0):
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
    if file_hand:
        from graspjax.verify import mjcf_file, mjcf_file_models

        table = mjcf_file_models.check_geom_classes(hand)
        classify = table.__getitem__
        model = mjcf_file.compile_checked(hand, xml, "MJX check model")
    else:
        def classify(name):
            return _geom_class(name, hand)

        model = mujoco.MjModel.from_xml_string(xml)
    analytic = []
    missing = []

    def gname(g):  # every collision geom of the object (a mesh's convex parts) is "object"
        name = model.geom(g).name
        return "object" if is_object_geom(name) else name

    for g1, g2, _ in collision_driver.geom_pairs(model):
        t1, t2 = int(model.geom_type[g1]), int(model.geom_type[g2])
        if not collision_driver.has_collision_fn(mujoco.mjtGeom(t1), mujoco.mjtGeom(t2)):
            row = (gname(g1), mujoco.mjtGeom(t1).name[7:].lower(), gname(g2), mujoco.mjtGeom(t2).name[7:].lower())
            if row not in missing:
                missing.append(row)
    if kind == "mesh" and not file_hand and not any("palm" in (a, b) for a, _, b, _ in missing):
        # mujoco-mjx 3.17 has box-mesh only without geom margins ("margin/gap not implemented")
        missing.append(("palm", "box", "object", "mesh"))
    if file_hand:
        if kind == "mesh":  # every box of the hand: box-mesh needs margins MJX 3.17 lacks
            listed = {a if b == "object" else b for a, _, b, _ in missing}
            missing += [(model.geom(g).name, "box", "object", "mesh") for g in range(model.ngeom)
                        if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX and model.geom(g).name not in listed
                        and classify(model.geom(g).name)[0] in ("palm", "link")]
        analytic = _file_analytic_pairs(missing, classify, unsupported)
        if analytic:
            xml = check_model_xml(hand, obj, report_range=report_range, probes=probes,
                                  no_object=tuple(a for a, _ in analytic))
            model = mjcf_file.compile_checked(hand, xml, "MJX check model")
    elif missing:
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

    _check_convex_parts(model, float(penetration_tol))
    # the contact layout of mjx.collision: groups in the order of collision_driver._geom_groups,
    # each pair repeated ncon times, grouped by condim (sorted). The object's convex parts are one
    # geom here (the first part's id): a hand geom's pair with the object is the least distance over
    # its pairs with the parts (the distance to their union, where it is apart from all of them)
    object_ids = [g for g in range(model.ngeom) if is_object_geom(model.geom(g).name)]

    def canonical(g):
        return object_ids[0] if g in object_ids else g

    groups = collision_driver._geom_groups(model)
    slots_by_condim: dict[int, list] = {}
    for key, rows in groups.items():
        ncon = collision_driver._COLLISION_FUNC[key.types].ncon
        for g1, g2, _ in rows:
            slots_by_condim.setdefault(int(key.condim), []).extend([(canonical(int(g1)), canonical(int(g2)))] * ncon)
    slots = [s for c in sorted(slots_by_condim) for s in slots_by_condim[c]]
    pair_list = sorted(set(slots), key=slots.index)
    pair_index = {p: k for k, p in enumerate(pair_list)}
    slot_pair = np.array([pair_index[s] for s in slots], dtype=np.int32)

    names, kinds, classes = [], [], []
    for g1, g2 in pair_list:
        n1, n2 = gname(g1), gname(g2)
        t = {int(model.geom_type[g1]), int(model.geom_type[g2])}
        kinds.append("convex" if t & _CONVEX_TYPES else "sdf" if t & _SDF_TYPES else "closed_form")
        (c1, _), (c2, _) = classify(n1), classify(n2)
        cs = {c1, c2}
        if "object" in cs:
            other = c2 if c1 == "object" else c1
            classes.append({"probe": "probe", "tip": "tip_object"}.get(other, "body_object"))
        elif cs & {"palm", "mount"}:
            classes.append("finger_palm")
        else:
            classes.append("finger_finger")
        names.append((n1, n2))

    hand_geoms = [model.geom(g).name for g in range(model.ngeom)
                  if model.geom(g).name not in ("floor", OBJECT_VISUAL_GEOM) and not is_object_geom(model.geom(g).name)]
    body_geoms = [n for n in hand_geoms if classify(n)[0] in ("palm", "mount", "link")]
    nf = hand.n_fingers
    tip_source = "probe" if probes else "tip_object"
    tip_pair = np.full(nf, -1, dtype=np.int32)
    body_pair = np.full(len(body_geoms), -1, dtype=np.int32)
    for k, ((n1, n2), cls) in enumerate(zip(names, classes)):
        other = n2 if n1 == "object" else n1
        if cls == tip_source:
            tip_pair[classify(other)[1]] = k
        elif cls == "body_object":
            body_pair[body_geoms.index(other)] = k
    if np.any(tip_pair < 0):
        raise AssertionError("every fingertip must have an object pair")  # pragma: no cover
    palm_analytic = -1
    if analytic and not file_hand:
        palm_analytic = body_geoms.index("palm")
    # a file hand's boxes measured analytically: (row of body_geoms, index into hand.geom_names)
    names_in_hand = [mjcf_file.model_name(n) for n in hand.geom_names] if file_hand else []
    analytic_geoms = tuple((body_geoms.index(a), names_in_hand.index(a)) for a, _ in analytic) if file_hand else ()
    no_pair = [palm_analytic] if palm_analytic >= 0 else [r for r, _ in analytic_geoms]
    if np.any(np.delete(body_pair, no_pair) < 0):
        raise AssertionError("every non-fingertip geom must have an object pair")  # pragma: no cover

    # qpos layout: wrist joints (x, y, z, γ, β, α) and the four joints per finger (q3 = q2)
    wrist_adr = np.array([model.joint(n).qposadr[0] for n in WRIST_JOINTS], dtype=np.int32)
    finger_adr, finger_src = [], []
    if file_hand:  # every hand joint: qpos = coupling_offset + coupling_matrix q
        joint_tables = dict(
            joint_adr=np.array([model.joint(mjcf_file.model_name(n)).qposadr[0] for n in hand.joint_names], np.int32),
            joint_offset=np.asarray(hand.coupling_offset, np.float64),
            joint_matrix=np.asarray(hand.coupling_matrix, np.float64), analytic_geoms=analytic_geoms)
    else:
        joint_tables = {}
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
        **joint_tables,
    )
    return HandMJX(hand=hand, object_type=kind, object_fields=fields, model=model, mjx_model=mjx.put_model(model),
                   xml=xml, pair_geoms=np.array(pair_list, dtype=np.int32), pair_names=tuple(names),
                   pair_kind=tuple(kinds), pair_class=tuple(classes), body_geom_names=tuple(body_geoms),
                   analytic_pairs=tuple(analytic), probes=probes, report_range=float(report_range),
                   penetration_tol=float(penetration_tol), tip_gap_tol=float(tip_gap_tol), fast_compile=bool(fast_compile),
                   _tables=tables)
