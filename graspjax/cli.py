"""The ``graspjax`` command line.

    graspjax                       evaluate the built-in grasp and print a table
    graspjax grasp [FILE.toml]     evaluate a grasp (hand posture, wrist, object) from a file
    graspjax mjcf --out PATH       write the hand's MJCF (open it in the MuJoCo viewer)
    graspjax sweep [CONFIG.toml] [--restarts N] [--seed S] [--out DIR]
                                   batched random-restart grasp optimization (thesis ch. 4-6)
    graspjax improve DIR           sequential grasp improvement (ch. 7) from a sweep's best grasp
    graspjax evaluate DIR          physics validation (C MuJoCo, six pushes) of a sweep's grasps

Bad input exits with status 2 and one line on stderr (``--debug`` shows the traceback).

Compiled programs are kept in JAX's persistent compilation cache, so that a second ``graspjax
sweep`` of the same problem and chunk size loads its solver instead of compiling it again
(:func:`enable_compile_cache`; ``--no-compile-cache`` or ``GRASPJAX_COMPILE_CACHE=off`` turn it
off, ``GRASPJAX_CACHE_DIR`` moves it, a ``JAX_COMPILATION_CACHE_DIR`` of the user's is used as is).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import pathlib
import sys
import tomllib
from typing import Any

__all__ = ["main", "DEFAULT_GRASP", "enable_compile_cache", "compile_cache_dir"]

# A grasp of the thesis' cylinder (⌀4 cm x 15 cm, 200 g, axis along y, μ = 0.8) with the point
# fingertip: fingertips on the surface within the joint limits (found by least squares on the
# fingertip signed distances from random starts, keeping fingertips off the caps and choosing a
# large Ferrari-Canny ε). It
# satisfies the thesis' constraints only -- its links pass into the object (the MuJoCo line of
# the report says by how much): a reproduction-mode grasp, not a physically possible one.
DEFAULT_GRASP: dict[str, Any] = {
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

_SCHEMA: dict[str, dict[str, type | tuple[type, ...]]] = {
    "hand": {"fingertip_radius": (int, float)},
    "object": {"type": str, "radius": (int, float), "height": (int, float), "half_extents": list, "semi_axes": list,
               "position": list, "orientation": list, "mass": (int, float)},
    "contact": {"mu": (int, float), "model": str, "gravity": list, "cone_edges": int},
    "grasp": {"q": list, "wrist": list},
}
_OBJECT_SIZES = {"cylinder": ("radius", "height"), "sphere": ("radius",), "box": ("half_extents",), "ellipsoid": ("semi_axes",)}


class UsageError(ValueError):
    """Bad command-line or file input: reported in one line, exit status 2."""


def _merge(source: str, user: dict) -> dict:
    """Overlay a user's grasp file on the defaults, rejecting unknown tables and keys."""
    out = json.loads(json.dumps(DEFAULT_GRASP))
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
            out[table][key] = value
        if table == "object" and "type" in values:  # sizes of another shape do not carry over
            for k in ("radius", "height", "half_extents", "semi_axes"):
                if k not in values:
                    out["object"].pop(k, None)
    return out


def _load(path: str | None) -> dict:
    if path is None:
        return json.loads(json.dumps(DEFAULT_GRASP))
    try:
        with open(path, "rb") as fh:
            user = tomllib.load(fh)
    except FileNotFoundError:
        raise UsageError(f"{path}: no such file") from None
    except tomllib.TOMLDecodeError as exc:
        raise UsageError(f"{path}: not valid TOML ({exc})") from None
    return _merge(path, user)


def evaluate(cfg: dict, source: str = "grasp") -> dict:
    """Place the grasp of ``cfg`` and compute its geometry and metrics (host-side, eager).

    Returns a JSON-serializable report. Raises ``ValueError`` naming the field on bad input.
    Precision follows JAX's configuration (the command line turns on float64).
    """
    import numpy as np

    import graspjax as gj

    def field(fn, name, *args, **kw):
        try:
            return fn(*args, **kw)
        except ValueError as exc:
            raise UsageError(f"{source}: {name}: {exc}") from None

    hand = field(gj.dlr_hit2, "hand", cfg["hand"]["fingertip_radius"])
    o = cfg["object"]
    kind = o["type"]
    if kind not in _OBJECT_SIZES:
        raise UsageError(f"{source}: object.type must be one of {', '.join(_OBJECT_SIZES)}, got {kind!r}")
    missing = [k for k in _OBJECT_SIZES[kind] if k not in o]
    if missing:
        raise UsageError(f"{source}: object.{missing[0]} is required for a {kind}")
    sizes = [o[k] for k in _OBJECT_SIZES[kind]]
    obj = field(getattr(gj, kind), "object", *sizes, position=o["position"], orientation=o["orientation"], mass=o["mass"])
    c = cfg["contact"]
    mu = c["mu"]
    from graspjax.config import MAX_MU

    if not 0 < mu <= MAX_MU:
        raise UsageError(f"{source}: contact.mu must be > 0 and <= {MAX_MU:g}, got {mu}")
    if c["model"] not in gj.CONTACT_MODELS:
        raise UsageError(f"{source}: contact.model must be one of {', '.join(gj.CONTACT_MODELS)}, got {c['model']!r}")
    if c["cone_edges"] < 3:
        raise UsageError(f"{source}: contact.cone_edges must be an integer >= 3, got {c['cone_edges']}")
    q = field(lambda: np.asarray(gj.kinematics.as_array("q", cfg["grasp"]["q"], (15,))), "grasp")
    wrist = field(lambda: np.asarray(gj.kinematics.as_array("wrist", cfg["grasp"]["wrist"], (6,))), "grasp")
    if q.ndim != 1 or wrist.ndim != 1:
        raise UsageError(f"{source}: grasp.q and grasp.wrist must be flat lists of 15 and 6 numbers")
    gravity = field(lambda: gj.weight_wrench(obj, c["gravity"]), "contact.gravity")
    # the object within the hand's reach: no finger whose base is farther from the surface than
    # the finger is long (a cheap bound; catches wrong units and misplaced objects)
    p_wrist_base, reach = gj.finger_reach(hand)
    T = np.asarray(gj.kinematics.wrist_transform(wrist))
    sd_base = np.asarray(gj.signed_distance(obj, p_wrist_base @ T[:3, :3].T + T[:3, 3]))
    for name, sd, rch in zip(hand.finger_names, sd_base, reach):
        if sd > rch:
            raise UsageError(f"{source}: object.position: out of the hand's reach: the {name} finger's base is "
                             f"{sd:.3f} m from the object's surface and reaches {rch:.3f} m (check grasp.wrist and "
                             "object.position, in metres)")

    p_tip = np.asarray(gj.fingertip_positions(hand, q, wrist))
    r_tip = float(hand.fingertip_radius)
    normals = np.asarray(gj.surface_normal(obj, p_tip))  # inward, at the nearest surface point
    p_contact = p_tip + r_tip * normals
    distance = np.asarray(gj.signed_distance(obj, p_tip)) - r_tip
    R = np.asarray(gj.contact_frames(normals))
    com = np.asarray(obj.position)
    G = np.asarray(gj.grasp_matrix(p_contact, None, com, c["model"], frames=R))
    J = np.asarray(gj.hand_jacobian(hand, q, wrist, R, p_contact, contact=c["model"]))
    H = np.asarray(gj.hand_object_jacobian(G, J))
    ik = gj.inverse_kinematics(hand, p_tip, wrist)
    lo, hi = np.asarray(hand.q_min), np.asarray(hand.q_max)
    in_limits = ((q >= lo - 1e-12) & (q <= hi + 1e-12)).reshape(5, 3).all(axis=1)
    # Minimum-norm contact forces balancing the weight: f = G†(-w_ext), eq. 4.1 with λ = 0. The
    # optimal forces (min F over the friction cones) need the GFO solver of the next issue.
    w_ext = np.asarray(gravity)
    f0 = np.asarray(gj.grasp_pinv(G)) @ (-w_ext)
    m = {"hard": 3, "soft": 4, "frictionless": 1}[c["model"]]
    fb = f0.reshape(5, m)
    cone_ok = bool(np.all(np.hypot(fb[:, 1], fb[:, 2]) <= mu * fb[:, 0])) if m >= 3 else bool(np.all(fb[:, 0] >= 0))
    hard = c["model"] == "hard"
    eps = float(gj.ferrari_canny_epsilon(p_contact, None, com, mu, frames=R, k=c["cone_edges"])) if hard else None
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
            "F_min_norm_force_N": float(gj.force_norm(f0, c["model"])),
            "min_norm_force_in_cones": cone_ok,
            "M": float(gj.manipulability(J)),
            "Q": float(gj.joint_limit_distance(q, hand.q_min, hand.q_max)),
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
    """Deepest penetration between hand geoms and the object, and among hand geoms, by C MuJoCo."""
    import mujoco

    from graspjax import mjcf

    attrs = " ".join(f'{k}="{v}"' for k, v in mjcf.object_geom_attributes(obj).items())
    geom = f'<geom name="object" {attrs}/>'
    model = mujoco.MjModel.from_xml_string(mjcf.hand_mjcf(hand).replace("<worldbody>", "<worldbody>" + geom, 1))
    data = mujoco.MjData(model)
    data.qpos[:] = mjcf.qpos_from_q(model, hand, q, wrist)
    mujoco.mj_forward(model, data)
    obj_id = model.geom("object").id
    tips = {model.geom(f"{f}_tip").id for f in hand.finger_names if float(hand.fingertip_radius) > 0}
    worst_obj, worst_obj_pair, worst_hand, worst_hand_pair = 0.0, None, 0.0, None
    for con in data.contact[: data.ncon]:
        g1, g2 = int(con.geom1), int(con.geom2)
        pair = (model.geom(g1).name, model.geom(g2).name)
        if obj_id in (g1, g2):
            other = g2 if g1 == obj_id else g1
            if other not in tips and con.dist < worst_obj:
                worst_obj, worst_obj_pair = float(con.dist), pair
        elif con.dist < worst_hand:
            worst_hand, worst_hand_pair = float(con.dist), pair
    return {"deepest_link_object_penetration_m": -worst_obj, "link_object_pair": worst_obj_pair,
            "deepest_hand_hand_penetration_m": -worst_hand, "hand_hand_pair": worst_hand_pair}


def _print_table(rep: dict) -> None:
    o = rep["object"]
    sizes = ", ".join(f"{k} {o[k]}" for k in ("radius", "height", "half_extents", "semi_axes") if k in o)
    print(f"{rep['hand']} grasp of a {o['type']} ({sizes} m, mass {o['mass']} kg), "
          f"mu {rep['mu']}, {rep['contact_model']}-finger contacts, fingertip radius {rep['fingertip_radius_m']} m")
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
        ("   that force inside the friction cones (eq. 2.25)", "yes" if m["min_norm_force_in_cones"] else "no"),
        ("M  manipulability sqrt(det J Jᵀ) (eq. 2.35)", f"{m['M']:.4e}"),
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


def compile_cache_dir() -> pathlib.Path | None:
    """Where the command line keeps compiled programs: ``$GRASPJAX_CACHE_DIR``, else
    ``$XDG_CACHE_HOME/graspjax/jax`` (``~/.cache/graspjax/jax``); None when
    ``GRASPJAX_COMPILE_CACHE`` is ``off`` (or ``0``, ``false``, ``no``)."""
    if os.environ.get("GRASPJAX_COMPILE_CACHE", "").strip().lower() in ("off", "0", "false", "no"):
        return None
    if os.environ.get("GRASPJAX_CACHE_DIR"):
        return pathlib.Path(os.environ["GRASPJAX_CACHE_DIR"]).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return pathlib.Path(base) / "graspjax" / "jax"


COMPILE_CACHE_MAX_BYTES = 2 << 30  # the compile cache's bound (a default sweep's programs take ~5 MB)


def enable_compile_cache() -> str | None:
    """Turn on JAX's persistent compilation cache for this process at :func:`compile_cache_dir`.

    A sweep's solver takes 15-20 s to compile on a 2-core CPU; from the cache it loads in well
    under that (tracing it still takes a few seconds). JAX keys every entry by the program, the
    compile options, the backend and the jax/jaxlib versions, so a changed problem, chunk size,
    setting or version compiles anew. Programs that took >= 0.1 s to compile are kept (JAX's
    default is 1 s), unless ``JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS`` is set. The cache is
    bounded to :data:`COMPILE_CACHE_MAX_BYTES` (least recently used entries go first), which also
    makes JAX lock it around reads and writes, so that concurrent runs can share it; not when
    ``JAX_COMPILATION_CACHE_MAX_SIZE`` is set (-1: unbounded, unlocked) or
    ``jax_compilation_cache_max_size`` was set to a bound, nor for a directory this process cannot
    write (a lock and access times need writes) or without the filelock package. The MJX
    contact check's traced program is kept too, in ``traces/`` (:mod:`graspjax._trace_cache`,
    bounded to its ``MAX_BYTES``): tracing MJX's collision code is most of the check's cost from
    the cache. A cache
    directory the user has configured for JAX
    (``JAX_COMPILATION_CACHE_DIR`` or ``jax_compilation_cache_dir``) is left as it is. A
    directory that cannot be created leaves the cache off (with a note on stderr): caching
    never stops a run. Returns the directory in use, or None.
    """
    import jax

    current = jax.config.jax_compilation_cache_dir
    if current:
        return str(current)
    target = compile_cache_dir()
    if target is None:
        return None
    try:
        target.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        print(f"graspjax: note: compilation cache off ({target}: {exc.strerror or exc})", file=sys.stderr)
        return None
    jax.config.update("jax_compilation_cache_dir", str(target))
    from graspjax import _trace_cache

    _trace_cache.set_directory(target / "traces")  # the MJX check's traced program (jax.export)
    if "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS" not in os.environ:
        # JAX keeps only programs that took >= 1 s to compile; the start sampler's tests and the
        # reference log M take 0.5-1 s each on a 2-core CPU
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.1)
    if "JAX_COMPILATION_CACHE_MAX_SIZE" not in os.environ and jax.config.jax_compilation_cache_max_size == -1 \
            and os.access(target, os.W_OK) and importlib.util.find_spec("filelock") is not None:
        # JAX's default (-1: unbounded) reads and writes entries without a lock: a run can read
        # an entry another run is still writing (JAX then warns and compiles), and two runs can
        # write one entry at once (JAX never replaces an existing entry, so a damaged one would
        # stay). With a bound, JAX locks the directory (filelock) around every read and write and
        # evicts the least recently used entries.
        jax.config.update("jax_compilation_cache_max_size", COMPILE_CACHE_MAX_BYTES)
    if jax.config.jax_compilation_cache_max_size != -1:
        _stamp_unbounded_entries(target)
    return str(target)


def _stamp_unbounded_entries(directory: pathlib.Path) -> None:
    """Give entries written by an unbounded cache (graspjax before 2026-12-17, or JAX's default)
    the access-time file JAX's eviction reads (``<key>-atime`` next to ``<key>-cache``,
    jax/_src/lru_cache.py); without it every later write of that cache would fail with a
    warning. Best effort."""
    import time

    stamp = time.time_ns().to_bytes(8, "little")
    try:
        for entry in directory.glob("*-cache"):
            atime = entry.with_name(entry.name[: -len("-cache")] + "-atime")
            if not atime.exists():
                atime.write_bytes(stamp)
    except OSError:
        pass


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2
        self.exit(2, f"graspjax: error: {message}\n")


def _parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="graspjax", description="JAX-differentiable grasp synthesis for the DLR/HIT II hand.")
    ap.add_argument("--debug", action="store_true", help="show tracebacks")
    ap.add_argument("--no-compile-cache", action="store_true",
                    help="do not keep compiled programs in the persistent cache (default: $GRASPJAX_CACHE_DIR, "
                    "else ~/.cache/graspjax/jax)")
    sub = ap.add_subparsers(dest="cmd")
    g = sub.add_parser("grasp", help="evaluate a grasp and print a table (default command)")
    g.add_argument("file", nargs="?", help="TOML file with [hand], [object], [contact], [grasp] tables; "
                   "missing entries take the built-in grasp's values")
    g.add_argument("--json", action="store_true", help="print the report as JSON")
    g.add_argument("--fingertip-radius", type=float, help="override hand.fingertip_radius [m]")
    g.add_argument("--mu", type=float, help="override contact.mu")
    sw = sub.add_parser("sweep", help="optimize grasps from many random restarts at once (thesis ch. 4-6)")
    sw.add_argument("config", nargs="?", help="sweep configuration (TOML, see configs/); default: the built-in "
                    "default sweep (DLR/HIT II, ⌀4 cm cylinder, joint-angle formulation, non-penetration on)")
    sw.add_argument("--restarts", type=int, help="number of random restarts (overrides sweep.restarts)")
    sw.add_argument("--seed", type=int, help="random seed (overrides sweep.seed)")
    sw.add_argument("--out", help="output directory (default: sweep_out)")
    sw.add_argument("--resume", metavar="DIR", help="continue an interrupted sweep in DIR (its configuration, "
                    "restarts, seed and chunk size are the stored ones); ends with the same results as an "
                    "uninterrupted run")
    sw.add_argument("--chunk", type=int, help="restarts per compiled batch (default min(restarts, 256))")
    sw.add_argument("--lanes", type=int, help="stream each chunk's restarts through this many solver lanes, a "
                    "finished lane taking the next restart at once (overrides solver.lanes; 0: one lane per restart)")
    sw.add_argument("--devices", metavar="all|N", help="spread the chunks over N devices (or all) of a 1-D mesh, "
                    "one chunk per device per step; on a CPU, N devices are made with jax_num_cpu_devices")
    sw.add_argument("--sharding", choices=("replicas", "spmd"), default="replicas",
                    help="replicas (default): the one-device program on every device, bit-identical results "
                    "whatever the device count; spmd: one shard_map program")
    sw.add_argument("--distributed", action="store_true",
                    help="several hosts: jax.distributed.initialize from JAX_COORDINATOR_ADDRESS, "
                    "JAX_NUM_PROCESSES and JAX_PROCESS_ID (one command per host; process 0 writes --out)")
    sw.add_argument("--no-history", action="store_true", help="do not record the per-iteration history")
    sw.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    sw.add_argument("--thesis-constraints", action="store_true",
                    help="reproduction mode: the thesis' constraints only (point fingertips, non-penetration off; "
                    "links may pass through the object, SPEC §5)")
    sw.add_argument("--print-config", action="store_true", help="print the effective configuration and exit")
    sw.add_argument("--no-contact-check", action="store_true",
                    help="skip the MJX contact check of the grasps (contact_check.enabled = false)")
    im = sub.add_parser("improve", help="run SGI (thesis ch. 7) from the best grasp of a sweep's output directory")
    im.add_argument("dir", help="a directory written by graspjax sweep")
    im.add_argument("--method", choices=("sign", "line_search"), default="sign")
    im.add_argument("--steps", type=int, default=240, help="maximum SGI iterations")
    ev = sub.add_parser("evaluate", help="physics validation of a sweep's grasps in MuJoCo (six pushes, [physics] "
                        "table); results go into DIR/summary.json")
    ev.add_argument("dir", help="a directory written by graspjax sweep")
    ev.add_argument("--all", action="store_true", help="simulate every restart, not only the analytically feasible ones")
    mj = sub.add_parser("mjcf", help="write the hand's MJCF model")
    mj.add_argument("--out", required=True, help="output path (.xml)")
    mj.add_argument("--fingertip-radius", type=float, default=0.0)
    for p in (g, mj, sw, im, ev):
        p.error = _Parser.error.__get__(p)  # type: ignore[method-assign]
        # also after the command (graspjax sweep --no-compile-cache); SUPPRESS keeps the top-level value
        p.add_argument("--no-compile-cache", action="store_true", default=argparse.SUPPRESS,
                       help="do not keep compiled programs in the persistent cache")
    return ap


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    import jax

    jax.config.update("jax_enable_x64", True)  # the command line works in float64 throughout
    if not args.no_compile_cache:
        enable_compile_cache()
    if getattr(args, "cmd", None) == "sweep":
        try:
            _setup_devices(args)
        except (ValueError, RuntimeError) as e:
            print(f"graspjax: error: {e}", file=sys.stderr)
            return 2
    try:
        if args.cmd == "mjcf":
            import graspjax as gj

            if not args.fingertip_radius >= 0:
                raise UsageError(f"--fingertip-radius must be >= 0, got {args.fingertip_radius}")
            import pathlib

            target = pathlib.Path(args.out)
            if not args.out or target.is_dir():
                raise UsageError(f"--out {args.out!r}: expected a file path (.xml)")
            if not target.parent.is_dir():
                raise UsageError(f"--out {args.out}: no such directory {target.parent}")
            hand = gj.dlr_hit2(args.fingertip_radius)
            path = gj.write_hand_mjcf(target, hand)
            print(f"wrote {path}  (view: python -m mujoco.viewer --mjcf={path})")
            return 0
        if args.cmd == "sweep":
            return _cmd_sweep(args)
        if args.cmd == "improve":
            return _cmd_improve(args)
        if args.cmd == "evaluate":
            return _cmd_evaluate(args)
        file = getattr(args, "file", None)
        cfg = _load(file)
        if getattr(args, "fingertip_radius", None) is not None:
            cfg["hand"]["fingertip_radius"] = args.fingertip_radius
        if getattr(args, "mu", None) is not None:
            cfg["contact"]["mu"] = args.mu
        rep = evaluate(cfg, source=file or "built-in grasp")
        if getattr(args, "json", False):
            print(json.dumps(rep, indent=2))
        else:
            _print_table(rep)
        return 0
    except KeyboardInterrupt:
        print("graspjax: interrupted (files already written are complete)", file=sys.stderr)
        return 130
    except (UsageError, ValueError, OSError) as exc:
        if args.debug:
            raise
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f"graspjax: error: {msg}", file=sys.stderr)
        return 2
    except Exception as exc:  # noqa: BLE001 - a bug, not bad input: one line, exit 1, --debug for the traceback
        if args.debug:
            raise
        msg = str(exc).splitlines()[0] if str(exc) else ""
        print(f"graspjax: internal error: {type(exc).__name__}: {msg} (please report it; --debug shows the traceback)",
              file=sys.stderr)
        return 1



# --- graspjax sweep / improve -----------------------------------------------------------------------


class _Progress:
    """A one-line progress bar on stderr: restarts done, feasible so far, best objective."""

    def __init__(self, stream=None, width: int = 24):
        self.stream = sys.stderr if stream is None else stream
        self.width = width
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()

    def __call__(self, done, total, feasible, best):
        filled = int(round(self.width * done / max(total, 1)))
        bar = "#" * filled + "." * (self.width - filled)
        best_s = "-" if best == float("inf") else f"{best:.4f}"
        line = f"[{bar}] {done}/{total} restarts, {feasible} feasible, best z {best_s}"
        end = "" if (self.tty and done < total) else "\n"
        print(("\r" if self.tty else "") + line, end=end, file=self.stream, flush=True)


def _print_sweep_table(result, paths) -> None:
    import numpy as np

    from graspjax.grasp_optimization import COMPONENTS

    cfg = result.config
    n = result.objective.shape[0]
    feas = result.feasible
    mode = "thesis constraints only (reproduction: links may enter the object)" if result.reproduction_only \
        else "non-penetration on"
    print(f"\ngraspjax sweep: {cfg.problem.label} ({cfg.problem.formulation} formulation, {cfg.object.type}, {mode})")
    rows = [("restarts", f"{n}"), ("feasible", f"{int(feas.sum())} ({100.0 * feas.mean():.1f} %)")]
    if feas.any():
        zf = result.objective[feas]
        Ff = result.components[feas, 0]
        rows += [("best objective z", f"{zf.min():.6f}"), ("median objective z (feasible)", f"{np.median(zf):.6f}"),
                 ("best F [N]", f"{result.components[result.best, 0]:.6f}"), ("median F [N] (feasible)", f"{np.median(Ff):.6f}")]
    rows += [("iterations (median / max / bound)", f"{int(np.median(result.inner_iterations))} / "
              f"{int(result.inner_iterations.max())} / {cfg.solver.outer_iterations * cfg.solver.inner_iterations}"),
             ("time [s] (setup / compile / solve / total)",
              " / ".join(f"{result.timings.get(k, float('nan')):.1f}" for k in ("setup_s", "compile_s", "solve_s", "total_s")))]
    width = max(len(a) for a, _ in rows)
    for a, b in rows:
        print(f"  {a:{width}s}  {b}")
    if result.best >= 0:
        b = result.best
        print(f"\nbest grasp (restart {b}): " + ", ".join(f"{name} {result.components[b, i]:.5g}"
                                                        for i, name in enumerate(COMPONENTS)))
        print(f"  {'finger':8s} {'q0':>8s} {'q1':>8s} {'q2':>8s}   {'contact x':>9s} {'y':>9s} {'z':>9s}   {'fn [N]':>7s} {'|ft| [N]':>8s}")
        import graspjax as gj

        for i, name in enumerate(gj.FINGER_NAMES):
            qq = result.q[b, 3 * i: 3 * i + 3]
            c = result.p_world_contact[b, i]
            f = result.f[b, i]
            print(f"  {name:8s} {qq[0]:8.4f} {qq[1]:8.4f} {qq[2]:8.4f}   {c[0]:9.5f} {c[1]:9.5f} {c[2]:9.5f}   "
                  f"{f[0]:7.4f} {float(np.hypot(f[1], f[2])):8.4f}")
        w = result.wrist[b]
        print(f"  wrist (x, y, z [m], α, β, γ [rad]): {' '.join(f'{v:.5f}' for v in w)}")
        chk = result.checks
        print(f"  checks: joint limits {chk.joint_limits[b]:.1e} rad, on surface {chk.surface[b]:.1e} m, cones "
              f"{chk.cone[b]:.1e} N, equilibrium {chk.equilibrium[b]:.1e}, finger order {chk.finger_order[b]:.1e} m"
              + ("" if result.reproduction_only else f", min clearance {1e3 * chk.min_clearance[b]:.3f} mm"))
    else:
        print("\nno feasible grasp: try more restarts or iterations (see summary.json for the statuses)")
    print("\nwrote " + ", ".join(str(p) for p in paths.values()))
    if "best_scene" in paths:
        print(f"view: python -m mujoco.viewer --mjcf={paths['best_scene']}")


def _resume_settings(args):
    """(config, chunk, history, out) of ``graspjax sweep --resume DIR`` from DIR/checkpoint."""
    import pathlib

    from graspjax.checkpoint import CheckpointError, ChunkStore
    from graspjax.config import config_from_dict

    given = [flag for flag, v in (("CONFIG", args.config), ("--restarts", args.restarts), ("--seed", args.seed),
                                  ("--chunk", args.chunk), ("--lanes", args.lanes), ("--out", args.out)) if v is not None]
    given += [flag for flag, v in (("--thesis-constraints", args.thesis_constraints), ("--no-history", args.no_history)) if v]
    if given:
        raise UsageError(f"--resume uses the configuration, restarts, seed and chunk size stored in {args.resume}; "
                         f"drop {', '.join(given)}")
    out = pathlib.Path(args.resume)
    if not out.is_dir():
        raise UsageError(f"--resume {out}: no such directory")
    manifest = ChunkStore.read_manifest(out / "checkpoint")
    if manifest is None:
        try:
            done = json.loads((out / "summary.json").read_text()).get("complete") is not False
        except (OSError, ValueError, AttributeError):
            done = False
        raise UsageError(f"--resume {out}: nothing to resume, the sweep there is complete" if done else
                         f"--resume {out}: no interrupted sweep there (no checkpoint/manifest.json)")
    fp = manifest["fingerprint"]
    where = str(out / "checkpoint" / "manifest.json")
    chunk, history = fp.get("chunk"), fp.get("history")
    if not (isinstance(chunk, int) and not isinstance(chunk, bool) and chunk >= 1 and isinstance(history, bool)):
        raise CheckpointError(f"{where}: corrupt fingerprint (chunk {chunk!r}, history {history!r})")
    cfg = config_from_dict(fp.get("config"), where)
    return cfg, chunk, history, out


def _setup_devices(args) -> None:
    """--devices and --distributed, before JAX starts its backends."""
    if args.devices is not None:
        # a CPU has one JAX device unless told otherwise: one per requested device (per usable
        # core for "all"); GPUs are unaffected, a device count set in XLA_FLAGS stands. The
        # helper validates the count too, before anything starts
        from graspjax.sharding import request_cpu_devices

        try:
            request_cpu_devices(args.devices)
        except ValueError as e:
            raise UsageError(f"--{e}") from None
    if args.distributed:
        from graspjax.sharding import initialize_distributed

        initialize_distributed()


def _cmd_sweep(args) -> int:
    import pathlib

    from graspjax.config import config_to_toml, load_config

    if args.resume is not None:
        cfg, chunk, history, out = _resume_settings(args)
    else:
        cfg = load_config(args.config)
        over = {}
        if args.restarts is not None:
            from graspjax.config import MAX_RESTARTS

            if args.restarts < 1:
                raise UsageError(f"--restarts must be >= 1, got {args.restarts}")
            if args.restarts > MAX_RESTARTS:
                raise UsageError(f"--restarts must be <= {MAX_RESTARTS:,} (split larger sweeps over seeds), got {args.restarts}")
            over["restarts"] = args.restarts
        if args.seed is not None:
            if args.seed < 0:
                raise UsageError(f"--seed must be >= 0, got {args.seed}")
            over["seed"] = args.seed
        if args.chunk is not None and args.chunk < 1:
            raise UsageError(f"--chunk must be >= 1, got {args.chunk}")
        if over:
            cfg = cfg.replace(sweep=over)
        if args.lanes is not None:
            from graspjax.config import MAX_RESTARTS

            if not 0 <= args.lanes <= MAX_RESTARTS:
                raise UsageError(f"--lanes must be between 0 and {MAX_RESTARTS:,}, got {args.lanes}")
            cfg = cfg.replace(solver={"lanes": args.lanes})
        if args.thesis_constraints:
            cfg = cfg.replace(problem={"non_penetration": False, "label": (cfg.problem.label or cfg.problem.formulation)
                                       + " [thesis constraints]"}, hand={"fingertip_radius": 0.0})
        chunk, history = args.chunk, not args.no_history
        out = pathlib.Path("sweep_out" if args.out is None else args.out)
    if args.print_config:
        print(config_to_toml(cfg))
        return 0
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out}: exists and is not a directory")
    from graspjax.checkpoint import ChunkStore, StopOnSignals
    from graspjax.grasp_optimization import sweep
    from graspjax.outputs import sweep_summary, write_json_atomic, write_sweep_outputs

    if args.resume is None and (out / "checkpoint" / "manifest.json").exists():
        raise UsageError(f"--out {out}: holds an interrupted sweep; continue it with graspjax sweep --resume {out}, "
                         f"or remove {out / 'checkpoint'} to start over")
    # SIGINT/SIGTERM during the sweep: finish the chunk in flight (it is saved), write the summary
    # of the restarts done, exit 128 + signal; graspjax sweep --resume DIR continues
    with StopOnSignals() as stop:
        what = f"the sweep in {out}" if args.resume is not None else (args.config or "the built-in default")
        print(f"graspjax sweep: {cfg.sweep.restarts} restarts of {what} "
              "(the first batch includes JAX compilation)", file=sys.stderr, flush=True)
        result = sweep(cfg, history=history, chunk=chunk, progress=_Progress(), checkpoint=out / "checkpoint",
                       stop=stop, devices=args.devices, sharding=args.sharding)
    import jax

    if jax.process_index() != 0:  # several hosts: process 0 writes the outputs
        return 0
    if not result.complete:
        summary = sweep_summary(result)
        summary["resume"] = f"graspjax sweep --resume {out}"
        path = write_json_atomic(out / "summary.json", summary)
        print(f"graspjax sweep: stopped by {stop.name} after {len(result.objective)} of {cfg.sweep.restarts} restarts "
              f"(saved in {out / 'checkpoint'}, summary of those in {path}); continue with: graspjax sweep --resume {out}",
              file=sys.stderr)
        return stop.exit_code
    if cfg.contact_check.enabled and not args.no_contact_check and cfg.hand.fingertip_radius > 0:
        from graspjax.grasp_optimization import apply_contact_check

        print("graspjax sweep: MJX contact check of every restart (includes its compilation)", file=sys.stderr)
        result = apply_contact_check(result)
    paths = write_sweep_outputs(out, result, plots=not args.no_plots)
    ChunkStore(out / "checkpoint", {}, 0).clear()  # the chunks are in grasps.npz now
    _print_sweep_table(result, paths)
    if result.contact_check is not None:
        cc = result.contact_check
        print(f"MJX contact check: {int(cc['collision'].sum())} of {len(cc['collision'])} restarts collide "
              f"(status 'collision'); {int(result.feasible.sum())} of {int(cc['feasible_analytic'].sum())} analytically "
              f"feasible pass" + (f"; pairs measured analytically (MJX lacks them): {cc['analytic_pairs']}"
                                  if cc["analytic_pairs"] else ""))
    if "best_scene" in paths and not args.no_plots:
        from graspjax.outputs import render_scene_png

        _, msg = render_scene_png(paths["best_scene"], out / "best_mujoco.png")
        print(f"{msg}: {out / 'best_mujoco.png'}" if msg.startswith("rendered") else msg)
    return 0


def _cmd_improve(args) -> int:
    import pathlib

    import numpy as np

    import graspjax as gj
    from graspjax.config import config_from_dict
    from graspjax.grasp_optimization import build_problem
    from graspjax.outputs import load_sweep_outputs, write_json_atomic

    d = pathlib.Path(args.dir)
    summary, _ = load_sweep_outputs(d)
    if not summary.get("best"):
        raise UsageError(f"{d}: the sweep found no feasible grasp to improve")
    if args.steps < 1:
        raise UsageError(f"--steps must be >= 1, got {args.steps}")
    cfg = config_from_dict(summary["config"], str(d / "summary.json"))
    if cfg.object.type not in ("cylinder", "sphere", "ellipsoid"):
        raise UsageError(f"object.type {cfg.object.type!r}: SGI needs surface coordinates (cylinder, sphere, ellipsoid)")
    prob = build_problem(cfg)
    best = summary["best"]
    try:
        restart = int(best["restart"])
        contacts = np.asarray(best["p_world_contact_m"], dtype=np.float64)
        wrist = np.asarray(best["wrist"], dtype=np.float64)
    except (KeyError, TypeError, ValueError) as exc:
        raise UsageError(f"{d / 'summary.json'}: best: not a grasp ({type(exc).__name__}: {exc})") from None
    if contacts.shape != (prob.hand.n_fingers, 3) or wrist.shape != (6,) or not (
            np.all(np.isfinite(contacts)) and np.all(np.isfinite(wrist))):
        raise UsageError(f"{d / 'summary.json'}: best: expected finite p_world_contact_m (5, 3) and wrist (6,), got "
                         f"shapes {contacts.shape} and {wrist.shape}")
    best["restart"] = restart
    coords = np.asarray(gj.surface_coordinates(prob.obj, contacts))
    p0 = np.concatenate([coords[:, 0], coords[:, 1], wrist])
    res = gj.improve(prob.hand, prob.obj, p0, mu=cfg.contact.mu, weights=(1.0, 0.3, 0.3), method=args.method,
                     max_iterations=args.steps, gravity=cfg.contact.gravity)
    h = res.history
    rep = {"method": res.method, "from_restart": best["restart"], "iterations": res.iterations,
           "stop_reason": res.stop_reason, "p_initial": p0, "p_final": res.p, "q_final_rad": res.q,
           "history": h, "log_m_ref": res.log_m_ref,
           "note": "SGI (thesis ch. 7, z = F + 0.3 M_ref/M + 0.3 Q) keeps the thesis' constraints (IK limits, finger "
                   "order, force closure); it does not re-check non-penetration: a reproduction of ch. 7"}
    path = write_json_atomic(d / "improve.json", rep)
    print(f"SGI ({res.method}) from restart {best['restart']}: {res.iterations} steps, stopped: {res.stop_reason}")
    print(f"  F {h['F'][0]:.5f} -> {h['F'][-1]:.5f} N,  M_ref/M {h['inv_M'][0]:.4f} -> {h['inv_M'][-1]:.4f},  "
          f"Q {h['Q'][0]:.4f} -> {h['Q'][-1]:.4f}")
    print(f"wrote {path}")
    return 0


def _cmd_evaluate(args) -> int:
    """``graspjax evaluate DIR``: physics validation of a sweep's grasps, into DIR/summary.json."""
    import pathlib

    import numpy as np

    from graspjax import physics
    from graspjax.config import config_from_dict
    from graspjax.grasp_optimization import build_problem
    from graspjax.outputs import load_sweep_outputs, render_scene_png, savez_atomic, to_jsonable, write_json_atomic

    d = pathlib.Path(args.dir)
    summary, grasps = load_sweep_outputs(d)
    missing = [k for k in ("feasible", "q", "wrist", "objective") if k not in grasps]
    if missing:
        raise UsageError(f"{d / 'grasps.npz'}: not a sweep's grasps (no {', '.join(missing)})")
    n = len(grasps["objective"])
    if grasps["q"].shape != (n, 15) or grasps["wrist"].shape != (n, 6) or grasps["feasible"].shape != (n,):
        raise UsageError(f"{d / 'grasps.npz'}: not a sweep's grasps (q {grasps['q'].shape}, wrist "
                         f"{grasps['wrist'].shape}, feasible {grasps['feasible'].shape} for {n} restarts)")
    cfg = config_from_dict(summary["config"], str(d / "summary.json"))
    prob = build_problem(cfg)
    feasible_analytic = np.asarray(grasps.get("feasible_analytic", grasps["feasible"]), bool)
    passed = grasps.get("contact_passed")
    if passed is None and cfg.hand.fingertip_radius > 0:
        from graspjax import mjx_check

        cc = cfg.contact_check
        hm = mjx_check.make_hand_mjx(prob.hand, prob.obj, unsupported=cc.unsupported, report_range=cc.report_range,
                                     penetration_tol=cc.penetration_tol, tip_gap_tol=cc.tip_gap_tol)
        passed = np.asarray(mjx_check.check_contacts(hm, prob.obj, grasps["q"], grasps["wrist"]).passed)
    selected = np.arange(len(feasible_analytic)) if args.all else np.flatnonzero(feasible_analytic)
    if selected.size == 0:
        raise UsageError(f"{d}: no analytically feasible grasp to simulate (use --all to simulate every restart)")
    print(f"graspjax evaluate: simulating {selected.size} grasps x 6 pushes in C MuJoCo", file=sys.stderr)
    rep = physics.validate_grasps(prob.hand, prob.obj, cfg.object.mass, grasps["q"][selected], grasps["wrist"][selected],
                                  cfg.physics)
    order = np.argsort(grasps["objective"][selected], kind="stable")  # best first, positions in `selected`
    block = physics.physics_summary(rep, cfg.physics, order=order)
    block["selection"] = "every restart" if args.all else "analytically feasible restarts"
    block["restarts"] = selected
    if passed is not None:
        mjx_ok = np.asarray(passed, bool)[selected]
        both = mjx_ok & rep.success
        k = min(cfg.physics.best_k, selected.size)
        block["mjx_pass"] = int(mjx_ok.sum())
        block["mjx_and_physics_pass"] = int(both.sum())
        block["mjx_and_physics_rate"] = float(both.mean())
        block["best_k"]["mjx_and_physics_success"] = int(both[order[:k]].sum())
        block["best_k"]["mjx_and_physics_rate"] = float(both[order[:k]].mean())
    summary["physics"] = to_jsonable(block)
    savez_atomic(d / "physics.npz", restarts=selected, displacement=rep.displacement, rotation=rep.rotation,
                 direction_ok=rep.direction_ok, success=rep.success, squeeze_displacement=rep.squeeze_displacement,
                 initial_penetration=rep.initial_penetration, squeeze_penetration=rep.squeeze_penetration,
                 directions=np.asarray(physics.DIRECTIONS))
    path = write_json_atomic(d / "summary.json", summary)
    print(f"physics validation: {int(rep.success.sum())} of {selected.size} grasps hold in all six pushes "
          f"({100.0 * rep.success.mean():.1f} %); failures per direction "
          + ", ".join(f"{k} {v}" for k, v in block["failures_per_direction"].items()))
    if "mjx_and_physics_pass" in block:
        bk = block["best_k"]
        print(f"  MJX check and physics: {block['mjx_and_physics_pass']} of {selected.size}; best {bk['k']} by objective: "
              f"{bk['mjx_and_physics_success']} pass both")
    pen = block["penetration_m"]
    print(f"  deepest penetration: initial {1e3 * pen['initial_max']:.3f} mm, after the squeeze "
          f"{1e3 * pen['after_squeeze_max']:.3f} mm;  {rep.timings['simulate_s']:.1f} s simulated on "
          f"{rep.timings['threads']} threads")
    if (d / "best.xml").exists() and not (d / "best_mujoco.png").exists():
        _, msg = render_scene_png(d / "best.xml", d / "best_mujoco.png")
        print(msg)
    print(f"wrote {path}, {d / 'physics.npz'}")
    return 0
