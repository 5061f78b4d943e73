"""Plots of a sweep: the convergence plot (:func:`plot_convergence`, the objective z and its
components against the iterations as in thesis Figs. 4.5-4.6, with the maximum constraint
violation on a log scale; median, 10-90 % band and best restart for a batch), the 3D grasp view
(:func:`plot_grasp_3d`, thesis Fig. 4.3) and the MuJoCo render of a scene
(:func:`render_scene_png`).

matplotlib is imported on first use; the figures are ``matplotlib.figure.Figure`` objects drawn
by the Agg canvas (no pyplot, no global backend state). SI units: m, N, rad.

Longer than 500 lines: the two figures share the hand's drawn points (the built-in hand's DH chain
and a file hand's joint anchors), the object's surface patches and the axis set-up.
"""

from __future__ import annotations

import os
import pathlib
import warnings
from collections.abc import Mapping, Sequence

import numpy as np

from graspjax.io.files import _write_atomic, savefig_atomic
from graspjax.model.hand import HandModel
from graspjax.model.mjcf_hand import MJCFHand
from graspjax.model.kinematics import (
    FRAME_BASE,
    FRAME_J2,
    FRAME_J3,
    FRAME_TIP,
    link_frames,
    wrist_transform,
)
from graspjax.model.objects import Box, Cylinder, Ellipsoid, Mesh, Sphere

_SERIES_LABELS = {"objective": "z (objective)", "F": "F [N]", "inv_M": "1/M", "C": "C", "Q": "Q",
                  "F_push": "F, worst push [N]"}

_VIOLATION_FLOOR = 1e-16  # values <= this (exact feasibility) are drawn at it on the log axis

_BAND = (10.0, 90.0)  # percentiles of the restart band


def _new_figure(figsize):
    from matplotlib.figure import Figure  # Agg canvas on savefig; no pyplot state

    return Figure(figsize=figsize, layout="constrained")


def _history_series(history: Mapping, key: str) -> np.ndarray | None:
    """history[key] as float64 (iterations,) or (restarts, iterations); None to skip it."""
    if key not in history or history[key] is None:
        return None
    arr = np.asarray(history[key], dtype=np.float64)
    if arr.ndim not in (1, 2):
        raise ValueError(f"history[{key!r}]: expected shape (iterations,) or (restarts, iterations), got {arr.shape}")
    if arr.size == 0 or np.all((arr == 0) | ~np.isfinite(arr)):
        return None
    return arr


def _last_finite(arr2d: np.ndarray) -> np.ndarray:
    """Last finite value of every row (runs that stopped early may be NaN-padded); NaN if none."""
    finite = np.isfinite(arr2d)
    idx = arr2d.shape[1] - 1 - np.argmax(finite[:, ::-1], axis=1)
    out = arr2d[np.arange(arr2d.shape[0]), idx]
    return np.where(finite.any(axis=1), out, np.nan)


def _best_restart(objective, violation, feasibility_tol: float) -> int:
    """Lowest final objective among restarts ending feasible; else the lowest final violation."""
    if violation is not None:
        v_end = _last_finite(violation)
        feasible = v_end <= feasibility_tol
        if objective is not None and feasible.any():
            z_end = np.where(feasible, _last_finite(objective), np.inf)
            return int(np.nanargmin(np.where(np.isnan(z_end), np.inf, z_end)))
        return int(np.nanargmin(np.where(np.isnan(v_end), np.inf, v_end)))
    z_end = _last_finite(objective)
    return int(np.nanargmin(np.where(np.isnan(z_end), np.inf, z_end)))


def _with_final(arr: np.ndarray, final) -> tuple[np.ndarray, np.ndarray]:
    """``arr`` (1-D: one run, ``final`` a number; 2-D: ``final`` (restarts,)) with each run's final
    value put right after its last finite entry, and the iteration of that point per run."""
    rows = np.atleast_2d(arr)
    f = np.asarray(final, dtype=np.float64).reshape(-1)
    if f.shape != (rows.shape[0],):
        raise ValueError(f"final: expected one value per run ({rows.shape[0]},), got {np.shape(final)}")
    finite = np.isfinite(rows)
    at = np.where(finite.any(axis=1), rows.shape[1] - np.argmax(finite[:, ::-1], axis=1), 0)
    out = np.full((rows.shape[0], max(rows.shape[1], int(at.max()) + 1)), np.nan)
    out[:, : rows.shape[1]] = rows
    out[np.arange(rows.shape[0]), at] = f
    return (out[0] if arr.ndim == 1 else out), at


def _draw_series(ax, arr, label, color, best, floor=None, lw=1.6, zorder=2, alpha=1.0, final_at=None):
    """One curve (1-D) or median + 10-90 % band + best restart (2-D); ``final_at`` (the iteration
    of each run's final value, :func:`_with_final`) marks the result of the run (of the best)."""
    clip = (lambda a: np.maximum(a, floor)) if floor is not None else (lambda a: a)
    if arr.ndim == 1:
        ax.plot(np.arange(arr.shape[0]), clip(arr), color=color, lw=lw, label=label, zorder=zorder, alpha=alpha)
        if final_at is not None:
            ax.plot(final_at[:1], clip(arr[final_at[:1]]), ls="none", marker="o", ms=5, color=color, zorder=zorder + 1)
        return
    x = np.arange(arr.shape[1])
    with warnings.catch_warnings():  # iterations where every restart is NaN (padding)
        warnings.simplefilter("ignore", RuntimeWarning)
        med = np.nanmedian(arr, axis=0)
        lo, hi = np.nanpercentile(arr, _BAND, axis=0)
    ax.fill_between(x, clip(lo), clip(hi), color=color, alpha=0.18 * alpha, lw=0, zorder=zorder - 1)
    ax.plot(x, clip(med), color=color, lw=lw, label=label, zorder=zorder, alpha=alpha)
    ax.plot(x, clip(arr[best]), color=color, lw=max(1.0, lw - 0.6), ls="--", zorder=zorder, alpha=alpha)
    if final_at is not None:
        k = int(final_at[best])
        ax.plot([k], clip(arr[best, k:k + 1]), ls="none", marker="o", ms=5, color=color, zorder=zorder + 1)


def plot_convergence(
    path,
    history: Mapping,
    *,
    title: str = "",
    components: Sequence[str] = ("F", "inv_M", "C"),
    best: int | None = None,
    feasibility_tol: float = 1e-6,
    yscale: str = "linear",
    dpi: int = 120,
    final: Mapping | None = None,
) -> pathlib.Path:
    """Objective, its components and the constraint violation against the iterations (PNG).

    The thesis' Figs. 4.5-4.6 plot z and its components F and 1/M over the fmincon iterations.
    Top panel: ``history["objective"]`` and every component in ``components`` (on a linear
    axis, ``yscale`` to change it); bottom panel: ``history["violation"]``, the maximum
    constraint violation, on a log axis (exact zeros drawn at 1e-16), with ``feasibility_tol``
    as a dotted line. Keys that are absent, ``None``, all zero or all non-finite are skipped.

    Each entry is either 1-D (iterations,) -- one run, drawn as a line -- or 2-D (restarts,
    iterations): then the median over restarts (solid), the 10-90 % band (shaded) and the best
    restart (dashed) are drawn. NaN entries (restarts that stopped early and were padded) are
    ignored. Entries may have different lengths.

    ``final`` holds what each run ended at, by key (a number for a 1-D entry, one value per
    restart for a 2-D one): a history stops before graspjax's restoration polish and force
    re-solve, so without it the plot never shows the result. Each final value is drawn one
    iteration after the run's last recorded one, the best (or single) run's marked with a dot.
    The objective is a wide band under its components: visible where it equals one of them (z =
    F when only the force term is weighted; the legend then says so).

    Args:
      path: the PNG to write (atomically).
      history: mapping of names to arrays, see above.
      title: figure title.
      components: the component keys to draw besides "objective".
      best: index of the restart to draw dashed (2-D histories); default: the lowest final
        objective among restarts whose final violation is <= ``feasibility_tol``, or the lowest
        final violation if none is feasible.
      feasibility_tol: the violation tolerance of the solver.
      yscale: matplotlib scale of the top panel ("linear", "log", "symlog").
      dpi: resolution.
      final: the runs' final values by key, see above (keys absent from the history are ignored).
    Returns:
      The path written.
    Raises:
      ValueError: nothing to draw, an entry that is not 1-D/2-D, or 2-D entries with different
        numbers of restarts.
    """
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    keys = ["objective", *[c for c in components if c != "objective"]]
    series = {k: a for k in keys if (a := _history_series(history, k)) is not None}
    violation = _history_series(history, "violation")
    final_at = {}
    for k, value in (final or {}).items():
        if value is not None and k in series:
            series[k], final_at[k] = _with_final(series[k], value)
        elif value is not None and k == "violation" and violation is not None:
            violation, final_at[k] = _with_final(violation, value)
    if not series and violation is None:
        raise ValueError(f"history: nothing to draw (no non-zero entry among {keys + ['violation']})")
    batched = [a for a in [*series.values(), violation] if a is not None and a.ndim == 2]
    n_restarts = {a.shape[0] for a in batched}
    if len(n_restarts) > 1:
        raise ValueError(f"history: 2-D entries have different numbers of restarts {sorted(n_restarts)}")
    if batched:
        n = n_restarts.pop()
        if best is None:
            z2 = series.get("objective")
            z2 = z2 if z2 is not None and z2.ndim == 2 else None
            v2 = violation if violation is not None and violation.ndim == 2 else None
            best = _best_restart(z2, v2, feasibility_tol) if (z2 is not None or v2 is not None) else 0
        if not 0 <= best < n:
            raise ValueError(f"best: restart index {best} outside [0, {n})")

    panels = int(bool(series)) + int(violation is not None)
    fig = _new_figure((7.0, 5.2 if panels == 2 else 3.6))
    axes = fig.subplots(panels, 1, sharex=True, squeeze=False, height_ratios=[2, 1][:panels] if panels == 2 else None)[:, 0]
    colors = {"objective": "black", "F": "tab:blue", "inv_M": "tab:orange", "C": "tab:green", "Q": "tab:purple",
              "F_push": "tab:red"}
    palette = iter(["tab:red", "tab:brown", "tab:pink", "tab:olive", "tab:cyan", "tab:gray"])
    top = axes[0] if series else None
    for k, arr in series.items():
        color = colors.get(k) or next(palette, "tab:gray")
        label = _SERIES_LABELS.get(k, k)
        style = {}
        if k == "objective":  # wide and underneath: visible where a component lies on it
            same = [_SERIES_LABELS.get(c, c).split(" [")[0] for c, a in series.items() if c != k and a.shape == arr.shape
                    and np.allclose(a, arr, rtol=1e-9, atol=1e-12, equal_nan=True)]  # z = F: only wF > 0
            label = "z (objective)" + "".join(f" = {c}" for c in same)
            style = dict(lw=4.0, zorder=1.5, alpha=0.45)
        _draw_series(top, arr, label, color, best, final_at=final_at.get(k), **style)
    extra = []
    if batched:
        extra = [Line2D([], [], color="0.3", lw=1.6, label=f"median of {n} restarts"),
                 Patch(color="0.3", alpha=0.18, label=f"{_BAND[0]:g}-{_BAND[1]:g} % of restarts"),
                 Line2D([], [], color="0.3", lw=1.0, ls="--", label=f"best restart (#{best})")]
    if final_at:
        extra.append(Line2D([], [], color="0.3", ls="none", marker="o", ms=5,
                            label="the final result" + (f" of #{best}" if batched else "")))
    if top is not None:
        top.set_yscale(yscale)
        top.set_ylabel("objective and components")
        top.grid(True, alpha=0.3)
        handles, _ = top.get_legend_handles_labels()
        top.legend(handles=handles + extra, fontsize=8, loc="upper right")
    if violation is not None:
        ax = axes[-1]
        label = "max violation" + (f" (0 drawn at {_VIOLATION_FLOOR:g})" if np.any(violation <= _VIOLATION_FLOOR) else "")
        _draw_series(ax, violation, label, "tab:red", best, floor=_VIOLATION_FLOOR, final_at=final_at.get("violation"))
        ax.axhline(feasibility_tol, color="0.4", ls=":", lw=1.0, label=f"tolerance {feasibility_tol:g}")
        ax.set_yscale("log")
        ax.set_ylabel("max constraint\nviolation")
        ax.grid(True, which="major", alpha=0.3)
        handles, _ = ax.get_legend_handles_labels()
        ax.legend(handles=handles + (extra if top is None else []), fontsize=8, loc="upper right")
    axes[-1].set_xlabel("iteration")
    if title:
        fig.suptitle(title)
    return savefig_atomic(fig, path, dpi=dpi)

_FINGER_COLORS = ("tab:red", "tab:orange", "tab:green", "tab:blue", "tab:purple")

# the 12 edges of a box whose corners are indexed by bits (x, y, z) = (k & 1, k & 2, k & 4)
_BOX_EDGES = tuple((a, b) for a in range(8) for b in range(a + 1, 8) if bin(a ^ b).count("1") == 1)

_BOX_SIGNS = np.array([[1 if k & 1 else -1, 1 if k & 2 else -1, 1 if k & 4 else -1] for k in range(8)], dtype=np.float64)


def _hand_points(hand: HandModel, q, wrist) -> dict[str, np.ndarray]:
    """World points of the drawn hand [m]: per finger the chain base (= joints 0, 1), joint 2,
    joint 3, tip E (nf, 4, 3) from the DH frames of :func:`graspjax.link_frames`; the mount
    segments (nf, 2, 3); the palm box corners (8, 3)."""
    q = np.asarray(q, dtype=np.float64)
    wrist = np.asarray(wrist, dtype=np.float64)
    if isinstance(hand, MJCFHand):
        return _file_hand_points(hand, q, wrist)
    T_world_frames = np.asarray(link_frames(hand, q, wrist))  # (nf, 6, 4, 4)
    chain = T_world_frames[..., :3, 3][:, [FRAME_BASE, FRAME_J2, FRAME_J3, FRAME_TIP]]  # (nf, 4, 3)
    T_world_wrist = np.asarray(wrist_transform(wrist))
    R, p = T_world_wrist[:3, :3], T_world_wrist[:3, 3]
    p_wrist_palm_corners = np.asarray(hand.palm_center) + _BOX_SIGNS * np.asarray(hand.palm_half_extents)
    p_wrist_mounts = np.asarray(hand.mount_segments())
    return dict(chain=chain, mounts=p_wrist_mounts @ R.T + p, palm=p_wrist_palm_corners @ R.T + p)


def _file_hand_points(hand, q, wrist) -> dict[str, np.ndarray]:
    """_hand_points for a hand from an MJCF file: per finger its chain of joint anchors and the tip
    (graspjax.model.mjcf_kinematics), the corners of its largest palm box (none: an empty array),
    no mounts."""
    import jax.numpy as jnp

    from graspjax.model import mjcf_kinematics as mk

    dt = hand.body_pos.dtype
    qj, wj = jnp.asarray(q, dt), jnp.asarray(wrist, dt)
    _, p_tip, anchors, _ = (np.asarray(a, np.float64) for a in mk._tip_core(hand, qj, wj))
    names = list(hand.joint_names)
    chain = [np.concatenate([anchors[[names.index(j) for j in joints]], p_tip[i][None]])
             for i, joints in enumerate(hand.finger_joints)]
    T = np.asarray(mk.geom_frames(hand, qj, wj), np.float64)
    size = np.asarray(hand.geom_size, np.float64)
    boxes = [g for g, (kind, f) in enumerate(zip(hand.geom_types, hand.geom_finger)) if kind == "box" and f == -1]
    palm = np.zeros((0, 3))
    if boxes:
        g = max(boxes, key=lambda g: float(np.prod(size[g])))
        palm = (_BOX_SIGNS * size[g]) @ T[g, :3, :3].T + T[g, :3, 3]
    return dict(chain=chain, mounts=np.zeros((0, 2, 3)), palm=palm)


def _object_mesh(obj, n: int = 28) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Surface grids (X, Y, Z) of the object in the world frame, one per smooth patch."""
    R_world_object = np.asarray(obj.rotation, dtype=np.float64)
    p_world_object = np.asarray(obj.position, dtype=np.float64)
    to_world = lambda P: P @ R_world_object.T + p_world_object  # noqa: E731  (..., 3) object -> world
    patches = []
    if isinstance(obj, Cylinder):
        r, h = float(obj.radius), float(obj.height)
        phi = np.linspace(0, 2 * np.pi, n + 1)
        y = np.linspace(-h / 2, h / 2, max(4, int(np.ceil(n * h / (np.pi * r)) // 2)))
        Phi, Y = np.meshgrid(phi, y)
        patches.append(np.stack([r * np.cos(Phi), Y, -r * np.sin(Phi)], -1))
        rho = np.linspace(0, r, 3)
        Rho, Phi = np.meshgrid(rho, phi)
        for s in (-1, 1):  # the caps
            patches.append(np.stack([Rho * np.cos(Phi), np.full_like(Rho, s * h / 2), -Rho * np.sin(Phi)], -1))
    elif isinstance(obj, (Sphere, Ellipsoid)):
        scale = np.full(3, float(obj.radius)) if isinstance(obj, Sphere) else np.asarray(obj.semi_axes, dtype=np.float64)
        theta, phi = np.meshgrid(np.linspace(0, np.pi, n // 2 + 1), np.linspace(0, 2 * np.pi, n + 1))
        u = np.stack([np.sin(theta) * np.cos(phi), np.cos(theta), -np.sin(theta) * np.sin(phi)], -1)
        patches.append(u * scale)
    elif isinstance(obj, Box):
        a = np.asarray(obj.half_extents, dtype=np.float64)
        s = np.linspace(-1, 1, 2)
        S, T = np.meshgrid(s, s)
        for axis in range(3):
            i, j = [k for k in range(3) if k != axis]
            for sign in (-1, 1):
                P = np.zeros(S.shape + (3,))
                P[..., axis], P[..., i], P[..., j] = sign * a[axis], S * a[i], T * a[j]
                patches.append(P)
    else:
        raise TypeError(f"obj: expected a Cylinder, Sphere, Box or Ellipsoid, got {type(obj).__name__}")
    return [tuple(np.moveaxis(to_world(P), -1, 0)) for P in patches]


def _object_triangles(obj: Mesh) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (V, 3) in the world frame [m], faces (F, 3)) of a mesh object, from its file."""
    from graspjax.model.meshes import mesh_geometry

    v_object, faces = mesh_geometry(obj.source)
    return v_object @ np.asarray(obj.rotation, np.float64).T + np.asarray(obj.position, np.float64), faces


def _draw_hand(ax, points, *, final: bool):
    alpha, ls = (1.0, "-") if final else (0.4, "--")
    lw = 4.5 if final else 2.0
    for i, chain in enumerate(points["chain"]):
        color = _FINGER_COLORS[i % len(_FINGER_COLORS)]
        ax.plot(*chain.T, color=color, lw=lw, ls=ls, alpha=alpha, solid_capstyle="round")
        ax.plot(*chain[:3].T, ls="none", marker="o", ms=3.5 if final else 2.5, color="k", alpha=alpha)
    for seg in points["mounts"]:
        if np.linalg.norm(seg[1] - seg[0]) > 1e-9:
            ax.plot(*seg.T, color="0.35", lw=lw, ls=ls, alpha=alpha)
    palm = points["palm"]
    for a, b in _BOX_EDGES if len(palm) else ():
        ax.plot(*palm[[a, b]].T, color="0.2" if final else "0.5", lw=1.4 if final else 1.0, ls=ls, alpha=alpha)


def plot_grasp_3d(
    path,
    hand: HandModel,
    obj,
    q_final,
    wrist_final,
    *,
    q_initial=None,
    wrist_initial=None,
    contacts=None,
    forces=None,
    title: str = "",
    force_scale: float | None = None,
    views: Sequence[tuple[float, float]] = ((18.0, -50.0), (18.0, 40.0)),
    vertical_axis: str = "y",
    dpi: int = 120,
) -> pathlib.Path:
    """3D view of a grasp, like thesis Fig. 4.3 (PNG).

    Draws the object (translucent surface and wireframe of the primitive in its pose, or the triangles of a mesh), the
    final hand solid and the initial hand (if given) faded and dashed: each finger as thick
    lines through its joint origins to the tip E (from :func:`graspjax.link_frames`; one colour
    per finger, thumb to pinky = red, orange, green, blue, purple), the mounts joining finger
    bases to the palm and the palm box's edges; the contact points as red dots; the contact
    forces as arrows that end at their contact points (the finger pushes along the arrow).
    Equal scale on all axes.

    Args:
      path: the PNG to write (atomically).
      hand: the hand model.
      obj: a Cylinder, Sphere, Box or Ellipsoid.
      q_final, wrist_final: (nq,) joint angles [rad] and (6,) wrist pose of the result.
      q_initial, wrist_initial: the initial posture (both or neither).
      contacts: (k, 3) contact points p_world_contact [m].
      forces: (k, 3) contact forces on the object in the world frame [N] (needs ``contacts``).
      title: figure title.
      force_scale: arrow length per newton [m/N]; default: the largest force is 3 cm long.
      views: (elevation, azimuth) in degrees, one panel each.
      vertical_axis: the world axis drawn upwards ("y": the thesis' and
        :func:`graspjax.weight_wrench`'s vertical).
      dpi: resolution.
    Returns:
      The path written.
    Raises:
      ValueError: shapes, only one of q_initial/wrist_initial, forces without contacts.
    """
    from matplotlib.lines import Line2D

    def vec(name, x, shape):
        arr = np.asarray(x, dtype=np.float64)
        if arr.ndim != len(shape) or any(s is not None and s != m for s, m in zip(shape, arr.shape)):
            raise ValueError(f"{name}: expected shape {shape}, got {arr.shape}")
        return arr

    q_final = vec("q_final", q_final, (hand.n_q,))
    wrist_final = vec("wrist_final", wrist_final, (6,))
    if (q_initial is None) != (wrist_initial is None):
        raise ValueError("q_initial, wrist_initial: give both or neither")
    if contacts is not None:
        contacts = vec("contacts", contacts, (None, 3))
    if forces is not None:
        if contacts is None:
            raise ValueError("forces: need the contact points (contacts) to draw forces")
        forces = vec("forces", forces, contacts.shape)

    final = _hand_points(hand, q_final, wrist_final)
    initial = None
    if q_initial is not None:
        initial = _hand_points(hand, vec("q_initial", q_initial, (hand.n_q,)), vec("wrist_initial", wrist_initial, (6,)))
    # a triangle mesh is drawn as its triangles, a primitive as surface grids of its smooth patches
    triangles = _object_triangles(obj) if isinstance(obj, Mesh) else None
    mesh = [] if triangles is not None else _object_mesh(obj)
    arrows = None
    if forces is not None:
        magnitude = np.linalg.norm(forces, axis=-1)
        if force_scale is None:
            f_max = float(np.nanmax(magnitude)) if np.any(np.isfinite(magnitude)) else 0.0
            force_scale = 0.03 / f_max if f_max > 0 else 0.0
        arrows = force_scale * forces
    cloud = [*(np.reshape(c, (-1, 3)) for c in final["chain"]), final["palm"], *(np.stack(p, -1).reshape(-1, 3) for p in mesh)]
    if triangles is not None:
        cloud.append(triangles[0])
    if initial is not None:
        cloud += [*(np.reshape(c, (-1, 3)) for c in initial["chain"]), initial["palm"]]
    if contacts is not None:
        cloud.append(contacts)
    if arrows is not None:
        cloud.append(contacts - arrows)
    cloud = np.concatenate(cloud)
    cloud = cloud[np.all(np.isfinite(cloud), axis=1)]
    center = 0.5 * (cloud.min(0) + cloud.max(0))
    half = 0.5 * float(np.max(cloud.max(0) - cloud.min(0))) * 1.05 + 1e-3

    fig = _new_figure((5.6 * len(views), 5.6))
    for k, (elev, azim) in enumerate(views):
        ax = fig.add_subplot(1, len(views), k + 1, projection="3d")
        for X, Y, Z in mesh:
            ax.plot_surface(X, Y, Z, color="lightsteelblue", alpha=0.25, lw=0, shade=True)
            ax.plot_wireframe(X, Y, Z, color="steelblue", lw=0.4, alpha=0.5, rcount=12, ccount=16)
        if triangles is not None:
            (vx, vy, vz), faces = triangles[0].T, triangles[1]
            ax.plot_trisurf(vx, vy, vz, triangles=faces, color="lightsteelblue", alpha=0.35, lw=0.1,
                            edgecolor="steelblue", shade=True)
        if initial is not None:
            _draw_hand(ax, initial, final=False)
        _draw_hand(ax, final, final=True)
        if contacts is not None:
            ax.scatter(*contacts.T, s=36, color="red", edgecolors="k", linewidths=0.6, depthshade=False, zorder=5)
        if arrows is not None:
            tails = contacts - arrows
            ax.quiver(*tails.T, *arrows.T, color="crimson", lw=1.6, arrow_length_ratio=0.3)
        for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), center):
            setter(c - half, c + half)
        ax.set_box_aspect((1.0, 1.0, 1.0))
        ax.view_init(elev=elev, azim=azim, vertical_axis=vertical_axis)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_zlabel("z [m]")
        ax.tick_params(labelsize=7)
    handles = [Line2D([], [], color=_FINGER_COLORS[i % len(_FINGER_COLORS)], lw=3, label=f)
               for i, f in enumerate(hand.finger_names)]
    handles.append(Line2D([], [], color="0.3", lw=3, label="final"))
    if initial is not None:
        handles.append(Line2D([], [], color="0.3", lw=2, ls="--", alpha=0.5, label="initial"))
    if contacts is not None:
        handles.append(Line2D([], [], ls="none", marker="o", color="red", mec="k", label="contacts"))
    if arrows is not None:
        handles.append(Line2D([], [], color="crimson", lw=1.6, label=f"forces (1 N = {1e3 * force_scale:.3g} mm)"))
    fig.legend(handles=handles, loc="outside lower center", ncols=min(len(handles), 5), fontsize=8, frameon=False)
    if title:
        fig.suptitle(title)
    return savefig_atomic(fig, path, dpi=dpi)

_RENDER_SCRIPT = r"""
import sys, mujoco, numpy as np
from PIL import Image
model = mujoco.MjModel.from_xml_path(sys.argv[1])
data = mujoco.MjData(model)
if model.nkey:
    mujoco.mj_resetDataKeyframe(model, data, 0)
mujoco.mj_forward(model, data)
width, height = int(sys.argv[3]), int(sys.argv[4])
model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
model.vis.global_.offheight = max(model.vis.global_.offheight, height)
renderer = mujoco.Renderer(model, height=height, width=width)
cam = mujoco.MjvCamera()
mujoco.mjv_defaultFreeCamera(model, cam)
cam.distance = 0.45
cam.azimuth, cam.elevation = float(sys.argv[5]), -25.0
renderer.update_scene(data, cam)
Image.fromarray(renderer.render()).save(sys.argv[2])
"""


def render_scene_png(scene_xml_path, png_path, *, width: int = 640, height: int = 480, azimuth: float = 135.0,
                     backends=("egl", "osmesa"), timeout: float = 60.0) -> tuple[pathlib.Path | None, str]:
    """Render a grasp scene (:func:`graspjax.write_scene_mjcf`, keyframe "grasp") off-screen with MuJoCo.

    MuJoCo picks its GL backend from ``MUJOCO_GL`` when it is first imported, so each backend
    (EGL on GPU machines, OSMesa on CPU ones; ``MUJOCO_GL`` first if set) is tried in a fresh
    subprocess; the PNG is written atomically.

    Returns:
      (path, message): the path or None where no backend works (message says why: no GL here,
      the render is skipped -- never an exception).
    """
    import subprocess
    import sys

    png_path = pathlib.Path(png_path)
    env_gl = os.environ.get("MUJOCO_GL")
    tried = ([env_gl] if env_gl else []) + [b for b in backends if b != env_gl]
    errors = []
    for backend in tried:
        tmp = png_path.with_name(f".{png_path.name}.{backend}.tmp.png")
        env = dict(os.environ, MUJOCO_GL=backend, PYOPENGL_PLATFORM=backend)
        try:
            proc = subprocess.run([sys.executable, "-c", _RENDER_SCRIPT, str(scene_xml_path), str(tmp), str(width),
                                   str(height), str(azimuth)], env=env, capture_output=True, text=True, timeout=timeout)
        except subprocess.TimeoutExpired:
            errors.append(f"{backend}: timed out")
            continue
        if proc.returncode == 0 and tmp.exists():
            data = tmp.read_bytes()
            tmp.unlink()
            _write_atomic(png_path, lambda f: f.write(data))
            return png_path, f"rendered with MUJOCO_GL={backend}"
        tmp.unlink(missing_ok=True)
        last = (proc.stderr.strip().splitlines() or ["failed"])[-1]
        errors.append(f"{backend}: {last}")
    return None, "MuJoCo off-screen rendering skipped (no GL backend available: " + "; ".join(errors) + ")"
