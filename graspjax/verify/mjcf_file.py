"""The verification models of a hand read from an MJCF file (:class:`graspjax.model.mjcf_hand.MJCFHand`):
the grasp scene, the MJX check model and the physics model, each the user's file itself, edited.

Every model starts from the file (``hand.source``, its ``<include>``s inlined), edited as XML:

  * the asset directories (``meshdir``, ``texturedir``, ``assetdir``) made absolute, so that the
    model compiles from a string or from a file written anywhere (the scene's ``best.xml``);
  * every element of the hand (the wrist body's subtree) that has no name gets one, ``gj_<kind><id>``
    with the id in the compiled file (:func:`model_name`: how a name of ``hand.joint_names``,
    ``hand.geom_names`` ... reads in these models); the mapping is checked against MuJoCo's compile;
  * the hand alone: the file's keyframes, every world geom and site, every body that is not the wrist
    body's subtree (an object, a floor, an arm) and everything referring to them (actuators, sensors,
    equalities, tendons, contact pairs and excludes) are removed; lights are kept;
  * the wrist body moved to the world body (keeping the ``childclass`` it inherited) and its own
    joints (``hand.wrist_joints``) replaced by the wrist pose: six joints ``wrist_x`` … ``wrist_rx``
    as the built-in model has (slides x, y, z, then hinges z, y, x: R = Rz(γ) Ry(β) Rx(α),
    :func:`graspjax.model.kinematics.wrist_transform`), at the identity (the check model) or with
    the grasp's pose baked into the body frame and the joints' ``ref`` (the scene), or no joints at
    the identity (the physics model, whose frame is the wrist frame {W}). Welds and connects of the
    wrist body (an arm's, a scene's) are removed; the couplings (joint and tendon equalities) stay.

:mod:`graspjax.verify.mjcf_file_models` builds the scene's, the check's and the physics test's
hand on it.

Why XML and not ``mujoco.MjSpec``: ``MjSpec.to_xml`` (MuJoCo 3.17) writes every number with six
significant digits, which moves the DLR/HIT II's bodies by up to 5e-7 m; the XML here keeps the
file's numbers as they are and writes new ones with ``repr``.

Not supported (a ``ValueError`` naming the file): files whose compiled element order is not the
document's (``<replicate>``, ``<attach>``, ``fusestatic``, ``discardvisual``).

SI units, radians (hinge ``ref``s are written in degrees where the file's compiler says so).
"""

from __future__ import annotations

import copy
import pathlib
import re
import xml.etree.ElementTree as ET

import mujoco
import numpy as np

from graspjax.verify.wrist import WRIST_JOINTS, _wrist_joint_frames

__all__ = ["model_name", "hand_qpos", "tip_geoms", "file_hand_tree", "FileHandTree", "OBJECT_NAMES", "place_wrist",
           "remove_sections", "section", "compile_checked"]

_COMMENT = re.compile(r"<!--.*?-->", re.DOTALL)
_UNNAMED = re.compile(r"^<unnamed (\w+) (\d+)>$")
_KINDS = {"body": mujoco.mjtObj.mjOBJ_BODY, "joint": mujoco.mjtObj.mjOBJ_JOINT, "geom": mujoco.mjtObj.mjOBJ_GEOM,
          "site": mujoco.mjtObj.mjOBJ_SITE}
# names the verification models add (besides WRIST_JOINTS); a hand element of one of these names is refused
OBJECT_NAMES = ("object", "object_free", "object_mesh", "object_proxy", "object_visual", "wrist_hold")
OBJECT_PART_PREFIX = "object_part_"  # a decomposed mesh's parts (graspjax.verify.mjcf.OBJECT_PART)
_ORIENTATION_ATTRS = ("quat", "euler", "axisangle", "xyaxes", "zaxis")
# attributes that refer to an element by name, per kind (sensors' objname/refname follow objtype/reftype)
_REF_ATTRS = {
    "joint": ("joint", "joint1", "joint2", "jointinparent"),
    "body": ("body", "body1", "body2"),
    "geom": ("geom", "geom1", "geom2"),
    "site": ("site", "site1", "site2", "cranksite", "slidersite", "refsite"),
    "tendon": ("tendon", "tendon1", "tendon2"),
    "actuator": ("actuator",),
    "camera": ("camera",),
}
_OBJTYPES = {"body": "body", "xbody": "body", "joint": "joint", "geom": "geom", "site": "site", "camera": "camera",
             "tendon": "tendon", "actuator": "actuator"}
_REF_SECTIONS = ("actuator", "sensor", "equality", "contact", "tendon")


def _fmt(x) -> str:
    return " ".join(repr(float(v)) for v in np.atleast_1d(np.asarray(x, dtype=np.float64)))


def _quat(R: np.ndarray) -> np.ndarray:
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(R, dtype=np.float64).reshape(9))
    return quat


def model_name(name: str) -> str:
    """The name in the verification models of an element of the hand, given as the
    :class:`MJCFHand` names it (``hand.geom_names`` …): the same, or ``gj_<kind><id>`` for an
    element the file leaves unnamed (``"<unnamed geom 12>"`` → ``"gj_geom12"``)."""
    m = _UNNAMED.match(name)
    return f"gj_{m[1]}{m[2]}" if m else name


def hand_qpos(hand, q) -> np.ndarray:
    """MuJoCo qpos of every hand joint (..., nj) from the actuated q (..., na): couplings applied
    (host-side NumPy, float64; as :func:`graspjax.model.mjcf_kinematics.joint_positions`)."""
    q = np.asarray(q, np.float64)
    return np.asarray(hand.coupling_offset, np.float64) + q @ np.asarray(hand.coupling_matrix, np.float64).T


def tip_geoms(hand) -> tuple[tuple[int, str] | None, ...]:
    """Per finger, the collision geom that is its fingertip, as (index into ``hand.geom_names``,
    "sphere" | "capsule"), or None: the loader's rule (docs/adding-a-hand.md) -- a sphere on the
    tip's body centred at the tip, else a capsule on it whose outer end-cap centre is the tip."""
    pos, size = np.asarray(hand.geom_pos, np.float64), np.asarray(hand.geom_size, np.float64)
    R = np.asarray(hand.geom_R, np.float64)
    tip_pos, radius = np.asarray(hand.tip_pos, np.float64), np.asarray(hand.fingertip_radius, np.float64)
    out = []
    for i, body in enumerate(hand.tip_body):
        found = None
        for k, (kind, b) in enumerate(zip(hand.geom_types, hand.geom_body)):
            if b != body or size[k, 0] != radius[i] or radius[i] <= 0:
                continue
            if kind == "sphere" and np.linalg.norm(pos[k] - tip_pos[i]) < 1e-9:
                found = (k, "sphere")
                break
            ends = [pos[k] + s * size[k, 1] * R[k, :, 2] for s in (-1.0, 1.0)]
            outer = ends[int(np.linalg.norm(ends[1]) >= np.linalg.norm(ends[0]))]
            if kind == "capsule" and found is None and np.linalg.norm(outer - tip_pos[i]) < 1e-9:
                found = (k, "capsule")
        out.append(found)
    return tuple(out)


# --- reading the file's XML -----------------------------------------------------------------------


def _parse(path: pathlib.Path, base: pathlib.Path, depth: int = 0) -> ET.Element:
    """The ``<mujoco>`` element of ``path`` with its ``<include>``s inlined (paths relative to the
    main file's directory ``base``, as MuJoCo resolves them)."""
    if depth > 20:
        raise ValueError(f"{path}: <include> nested more than 20 deep")
    # comments dropped first: MuJoCo's parser (tinyxml2) accepts "--" inside them, expat does not
    text = _COMMENT.sub("", pathlib.Path(path).read_text())
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise ValueError(f"{path}: graspjax cannot parse it as XML: {exc}") from None
    _inline_includes(root, base, depth)
    return root


def _inline_includes(parent: ET.Element, base: pathlib.Path, depth: int) -> None:
    for k, child in enumerate(list(parent)):
        if child.tag == "include":
            file = pathlib.Path(child.get("file", ""))
            file = file if file.is_absolute() else base / file
            included = _parse(file, base, depth + 1)
            idx = list(parent).index(child)
            parent.remove(child)
            for j, sub in enumerate(list(included)):
                parent.insert(idx + j, sub)
        else:
            _inline_includes(child, base, depth)


def _absolute_assets(root: ET.Element, base: pathlib.Path) -> None:
    """Make the compiler's asset directories absolute (relative ones are relative to ``base``)."""
    compilers = root.findall("compiler")
    given = {}
    for comp in compilers:  # a later compiler element overrides an earlier one
        for attr in ("assetdir", "meshdir", "texturedir"):
            if comp.get(attr) is not None:
                given[attr] = comp.attrib.pop(attr)
    if not compilers:
        compilers = [ET.Element("compiler")]
        root.insert(0, compilers[0])
    for attr in ("meshdir", "texturedir"):  # meshdir and texturedir take precedence over assetdir
        p = pathlib.Path(given.get(attr, given.get("assetdir", "")))
        compilers[0].set(attr, str(p if p.is_absolute() else (base / p).resolve()))


def _children(el: ET.Element, tags) -> list[ET.Element]:
    """Elements of ``tags`` that belong to ``el`` (a body): its children and those of its ``<frame>``s, in
    document order."""
    out = []
    for child in el:
        if child.tag in tags:
            out.append(child)
        elif child.tag == "frame":
            out.extend(_children(child, tags))
    return out


def _document_order(root: ET.Element):
    """(bodies, {kind: elements}) in MuJoCo's compiled order, assuming it is the document's: bodies
    depth-first (the world first, as None), each body's joints, geoms and sites in document order."""
    worlds = root.findall("worldbody")
    bodies = [None]
    per_kind = {"joint": [], "geom": [], "site": []}
    tags = {"joint": ("joint", "freejoint"), "geom": ("geom",), "site": ("site",)}
    for world in worlds:  # the world body's own elements (several <worldbody> after includes)
        for kind in ("geom", "site"):
            per_kind[kind].extend(_children(world, tags[kind]))
    order = []

    def visit(body):
        order.append(body)
        for child in _children(body, ("body",)):
            visit(child)

    for world in worlds:
        for body in _children(world, ("body",)):
            visit(body)
    for body in order:
        bodies.append(body)
        for kind, els in per_kind.items():
            els.extend(_children(body, tags[kind]))
    # MuJoCo orders a body's elements per kind; bodies' elements follow the bodies' order
    return bodies, per_kind


class FileHandTree:
    """The file's XML with every element of the hand named (:func:`model_name`) and the maps to it.

    Attributes:
      root: the ``<mujoco>`` element (includes inlined, asset directories absolute).
      model: the compiled original file (``hand.source``).
      degree: the file's angles are in degrees.
    """

    def __init__(self, hand):
        src = pathlib.Path(hand.source)
        self.hand = hand
        self.model = mujoco.MjModel.from_xml_path(str(src))
        self.degree = bool(mujoco.MjSpec.from_file(str(src)).compiler.degree)
        base = src.resolve().parent
        self.root = _parse(src, base)
        _absolute_assets(self.root, base)
        bodies, per_kind = _document_order(self.root)
        m = self.model
        counts = {"body": m.nbody, "joint": m.njnt, "geom": m.ngeom, "site": m.nsite}
        elements = {"body": bodies, **per_kind}
        if any(len(elements[k]) != counts[k] for k in counts):
            raise self._mapping_error()
        hand_bodies = set(hand.body_ids)
        owner = {"joint": m.jnt_bodyid, "geom": m.geom_bodyid, "site": m.site_bodyid}
        for kind, els in elements.items():
            for i, el in enumerate(els):
                if el is None:
                    continue
                b = i if kind == "body" else int(owner[kind][i])
                if b in hand_bodies and not el.get("name") and el.tag != "freejoint":
                    el.set("name", f"gj_{kind}{i}")
        # the names must now pick the ids of the original: compile the named tree and compare
        named = mujoco.MjModel.from_xml_string(ET.tostring(self.root, encoding="unicode"))
        for kind, els in elements.items():
            if _count(named, kind) != counts[kind]:
                raise self._mapping_error()
            for i, el in enumerate(els):
                if el is not None and el.get("name") and mujoco.mj_name2id(named, _KINDS[kind], el.get("name")) != i:
                    raise self._mapping_error()
        if not (np.array_equal(named.geom_size, m.geom_size) and np.array_equal(named.body_pos, m.body_pos)
                and np.array_equal(named.jnt_axis, m.jnt_axis)):
            raise self._mapping_error()
        taken = (set(hand.body_names) | set(hand.geom_names) | set(hand.joint_names)
                 | {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_EQUALITY, e) for e in range(m.neq)})
        for name in sorted((taken & set(OBJECT_NAMES + WRIST_JOINTS))
                           | {n for n in taken if (n or "").startswith(OBJECT_PART_PREFIX)}):
            raise ValueError(f"{src}: the name {name!r} of an element of the hand is one the verification models "
                             "add (the object, the wrist joints); rename it")

    def _mapping_error(self):
        return ValueError(f"{self.hand.source}: graspjax cannot match the file's XML elements to its compiled "
                          "model (generated elements: <replicate>, <attach>, compiler fusestatic or discardvisual); "
                          "write those elements out in the file")

    def copy(self) -> ET.Element:
        return copy.deepcopy(self.root)


def _count(model, kind):
    return {"body": model.nbody, "joint": model.njnt, "geom": model.ngeom, "site": model.nsite}[kind]


def file_hand_tree(hand) -> FileHandTree:
    """:class:`FileHandTree` of ``hand`` (an :class:`MJCFHand`)."""
    return FileHandTree(hand)


# --- editing it ---------------------------------------------------------------------------------


def _find(root: ET.Element, tag: str, name: str) -> ET.Element:
    for el in root.iter(tag):
        if el.get("name") == name:
            return el
    raise KeyError(f"no <{tag} name={name!r}>")  # pragma: no cover (the names were checked)


def _names(el: ET.Element, out: dict) -> None:
    """Add the names of ``el`` and everything below it to ``out`` ({kind: set})."""
    kinds = {"body": "body", "joint": "joint", "freejoint": "joint", "geom": "geom", "site": "site",
             "camera": "camera"}
    for sub in el.iter():
        if sub.get("name") and sub.tag in kinds:
            out.setdefault(kinds[sub.tag], set()).add(sub.get("name"))


def _refers(el: ET.Element, removed: dict) -> bool:
    for sub in el.iter():
        for kind, attrs in _REF_ATTRS.items():
            if any(sub.get(a) in removed.get(kind, ()) for a in attrs):
                return True
        for name_attr, type_attr in (("objname", "objtype"), ("refname", "reftype")):
            kind = _OBJTYPES.get(sub.get(type_attr, ""))
            if sub.get(name_attr) is not None and kind and sub.get(name_attr) in removed.get(kind, ()):
                return True
    return False


def _prune_references(root: ET.Element, removed: dict) -> None:
    """Remove every actuator, sensor, equality, tendon, contact pair and exclude that refers to a
    removed element, and what refers to those in turn."""
    kinds = {"actuator": "actuator", "tendon": "tendon"}
    parents = {c: p for p in root.iter() for c in p}
    for el in [e for tag in ("light", "camera") for e in root.iter(tag)]:  # a light or camera aimed at a removed body
        if el.get("target") in removed.get("body", ()) and el in parents:
            parents[el].remove(el)
    changed = True
    while changed:
        changed = False
        for section in [s for tag in _REF_SECTIONS for s in root.iter(tag)]:
            for el in list(section):
                if _refers(el, removed):
                    section.remove(el)
                    changed = True
                    kind = kinds.get(section.tag)
                    if kind and el.get("name"):
                        removed.setdefault(kind, set()).add(el.get("name"))


def _hand_only(tree: FileHandTree, root: ET.Element) -> ET.Element:
    """Strip ``root`` (a copy of ``tree.root``) to the hand (module docstring): returns the wrist
    body's element, moved to the first world body, its own joints removed."""
    hand = tree.hand
    for keyframe in root.findall("keyframe"):
        root.remove(keyframe)
    parents = {c: p for p in root.iter() for c in p}
    wrist = _find(root, "body", model_name(hand.body_names[0]))
    childclass = None
    node = parents.get(wrist)
    while node is not None and node.tag in ("body", "frame") and childclass is None:
        childclass = node.get("childclass")
        node = parents.get(node)
    parents[wrist].remove(wrist)
    if wrist.get("childclass") is None and childclass is not None:
        wrist.set("childclass", childclass)
    removed: dict = {}
    worlds = root.findall("worldbody")
    for world in worlds:
        for child in list(world):
            if child.tag != "light":
                _names(child, removed)
                world.remove(child)
    worlds[0].insert(0, wrist)
    for joint in [c for c in wrist if c.tag in ("joint", "freejoint")]:
        _names(joint, removed)
        wrist.remove(joint)
    hand_bodies = {model_name(b) for b in hand.body_names[1:]}
    for section in root.iter("equality"):  # welds and connects holding the wrist (an arm, a scene) go
        for el in list(section):
            if (el.tag in ("weld", "connect") and el.get("body1") is not None
                    and not {el.get("body1"), el.get("body2")} <= hand_bodies):
                section.remove(el)
    _prune_references(root, removed)
    for attr in ("pos", "mocap", *_ORIENTATION_ATTRS):
        wrist.attrib.pop(attr, None)
    return wrist


def _wrist_joint(name: str, kind: str, axis, ref: float, degree: bool) -> ET.Element:
    """A wrist joint with every attribute that matters given (no class default reaches it)."""
    joint = ET.Element("joint", {"name": name, "class": "main", "type": kind, "axis": _fmt(axis), "pos": "0 0 0",
                                 "limited": "false", "damping": "0", "stiffness": "0", "armature": "0",
                                 "frictionloss": "0", "springref": "0"})
    if ref:
        joint.set("ref", _fmt(np.rad2deg(ref) if (degree and kind == "hinge") else ref))
    return joint


def place_wrist(tree: FileHandTree, wrist: ET.Element, mode: str, pose=None) -> None:
    """Give the wrist body its pose: ``mode`` "joints" (identity frame, six wrist joints at 0, as
    the built-in model), "posed" (six wrist joints with the pose ``pose`` (6,) baked into the frame
    and the ``ref``s, as the built-in scene) or "fixed" (identity frame, no joints)."""
    if mode == "posed":
        pose = np.asarray(pose, np.float64)
        p_world_wrist, R_world_wrist, axes = _wrist_joint_frames(pose)
        refs = pose[[0, 1, 2, 5, 4, 3]]
        wrist.set("pos", _fmt(p_world_wrist))
        wrist.set("quat", _fmt(_quat(R_world_wrist)))
    else:
        wrist.set("pos", "0 0 0")
        wrist.set("quat", "1 0 0 0")
        axes, refs = np.concatenate([np.eye(3), np.eye(3)[::-1]]), np.zeros(6)
    if mode == "fixed":
        return
    for k, (name, axis) in enumerate(zip(WRIST_JOINTS, axes)):
        wrist.insert(k, _wrist_joint(name, "slide" if k < 3 else "hinge", axis, float(refs[k]), tree.degree))


def remove_sections(root: ET.Element, tags) -> None:
    for tag in tags:
        for el in root.findall(tag):
            root.remove(el)


def section(root: ET.Element, tag: str) -> ET.Element:
    el = root.find(tag)
    if el is None:
        el = ET.SubElement(root, tag)
    return el


def compile_checked(hand, xml: str, what: str) -> mujoco.MjModel:
    """``mujoco.MjModel.from_xml_string(xml)`` with a ``ValueError`` naming the file on failure."""
    try:
        return mujoco.MjModel.from_xml_string(xml)
    except ValueError as exc:
        msg = " ".join(str(exc).split())
        raise ValueError(f"{hand.source}: MuJoCo cannot compile the {what} built from it: {msg}") from None
