"""The report page's plotly figures (:mod:`graspjax.io.report`): the 3D view of the shown grasps
(:func:`view_figure`), their convergence (:func:`convergence_figure`) and the histograms over all
restarts (:func:`distribution_figure`). plotly is imported on first use. SI units: m, N, rad.
"""

from __future__ import annotations

import numpy as np

from graspjax.grasp.clearance import hand_capsules, palm_box
from graspjax.model.mjcf_hand import MJCFHand
from graspjax.io.report_geometry import (
    box_mesh,
    capsule_mesh,
    friction_cone_mesh,
    merge_meshes,
    object_mesh,
)
from graspjax.model.objects import Box

FORCE_ARROW_MAX = 0.03  # [m] drawn length of the largest contact force of the shown grasps
FINGER_COLORS = ("#d62728", "#ff7f0e", "#2ca02c", "#1f77b4", "#9467bd")  # thumb .. pinky, as io/plots.py
VIOLATION_FLOOR = 1e-16  # violations <= this are drawn at it on the log axis (as io/plots.py)
#: the 3D view's traces of one shown grasp after one per finger (its links and fingertip)
GRASP_PARTS = ("palm", "contacts", "forces", "force heads", "friction cones")
PHYSICS_OUTCOMES = ("held", "dropped", "unstable", "not simulated")  # the page's codes 0..3


class _Trace:
    """Collects the 3D view's traces and who owns each (-1: every grasp; k: shown grasp k)."""

    def __init__(self):
        self.traces, self.owner, self.kind = [], [], []

    def add(self, trace, owner: int, kind: str):
        self.traces.append(trace)
        self.owner.append(owner)
        self.kind.append(kind)


def _mesh_trace(go, verts, faces, **kw):
    faces = np.asarray(faces)
    idx = faces.astype(np.uint16 if len(verts) < 65536 else np.int32)
    v = np.asarray(verts, np.float32)
    return go.Mesh3d(x=v[:, 0], y=v[:, 1], z=v[:, 2], i=idx[:, 0], j=idx[:, 1], k=idx[:, 2], **kw)


def _builtin_hand_parts(hand, q, wrist):
    """Per shown grasp: the triangle meshes of each finger (link capsules, fingertip sphere) and of
    the palm box with the mounts, for the built-in hand (graspjax.grasp.clearance.hand_capsules)."""
    import jax

    caps = jax.jit(hand_capsules)(hand, q, wrist)  # one compiled program (op by op: ~13 s on 2 cores)
    palms = jax.jit(jax.vmap(palm_box, in_axes=(None, 0)))(hand, wrist)
    segments, radii = np.asarray(caps.segments), np.asarray(caps.radii)
    mounts, mount_r = (np.asarray(caps.mount_segments), float(np.asarray(caps.mount_radius).reshape(-1)[0]))
    fingers, palm = [], []
    for k in range(len(q)):
        fingers.append([[capsule_mesh(a, b, rad) for (a, b), rad in zip(segments[k, i], radii[k, i]) if rad > 0]
                        for i in range(hand.n_fingers)])
        parts = [capsule_mesh(a, b, mount_r) for a, b in mounts[k] if np.linalg.norm(b - a) > 1e-9]
        c_palm, f_palm = box_mesh(np.asarray(palms.half_extents[k]))
        parts.append((c_palm @ np.asarray(palms.rotation[k]).T + np.asarray(palms.position[k]), f_palm))
        palm.append(parts)
    return fingers, palm, [segments.reshape(-1, 3), mounts.reshape(-1, 3)]


def _file_hand_parts(hand, q, wrist):
    """_builtin_hand_parts for a hand from an MJCF file: its collision geoms at their world poses
    (graspjax.model.mjcf_kinematics.geom_frames): capsules, spheres, boxes; cylinders drawn as capsules."""
    import jax

    from graspjax.model.mjcf_kinematics import geom_frames

    T = np.asarray(jax.jit(geom_frames)(hand, q, wrist))  # (k, ng, 4, 4)
    size = np.asarray(hand.geom_size, np.float64)
    fingers, palm = [], []
    for k in range(len(q)):
        per = [[] for _ in range(hand.n_fingers)]
        rest = []
        for g, (kind, finger) in enumerate(zip(hand.geom_types, hand.geom_finger)):
            R, p = T[k, g, :3, :3], T[k, g, :3, 3]
            if kind == "box":
                c, f = box_mesh(size[g])
                mesh = (c @ R.T + p, f)
            else:
                half = 0.0 if kind == "sphere" else size[g, 1]
                mesh = capsule_mesh(p - half * R[:, 2], p + half * R[:, 2], size[g, 0])
            (per[finger] if finger >= 0 else rest).append(mesh)
        fingers.append(per)
        palm.append(rest)
    return fingers, palm, [T[..., :3, 3].reshape(-1, 3)]


def view_figure(hand, obj, grasps: dict, shown: np.ndarray, mu: float):
    """The 3D view: the object (shared by all) and, per shown grasp, one trace per finger (links and
    fingertip) and the :data:`GRASP_PARTS`; the first grasp's visible, its friction cones on demand.
    Returns (figure, owner per trace: -1 shared or k, kind per trace, force scale [m/N])."""
    import plotly.graph_objects as go

    col = _Trace()
    v_obj, f_obj = object_mesh(obj)
    col.add(
        _mesh_trace(
            go,
            v_obj,
            f_obj,
            color="lightsteelblue",
            opacity=0.45,
            name="object",
            showlegend=True,
            flatshading=isinstance(obj, Box),
            hoverinfo="skip",
        ),
        -1,
        "object",
    )
    q, wrist = grasps["q"][shown], grasps["wrist"][shown]
    if isinstance(hand, MJCFHand):
        finger_parts, palm_parts, hand_points = _file_hand_parts(hand, q, wrist)
    else:
        finger_parts, palm_parts, hand_points = _builtin_hand_parts(hand, q, wrist)
    p, R, f_world = (grasps["p_world_contact"][shown], grasps["R_world_contact"][shown], grasps["f_world"][shown])
    f_contact = grasps["f"][shown]
    magnitude = np.linalg.norm(f_world, axis=-1)
    f_max = float(np.nanmax(magnitude)) if np.any(np.isfinite(magnitude)) else 0.0
    scale = FORCE_ARROW_MAX / f_max if f_max > 0 else 0.0
    names = hand.finger_names
    for k, r in enumerate(shown):
        first = k == 0
        for i, name in enumerate(names):
            v, f = merge_meshes(finger_parts[k][i])
            col.add(
                _mesh_trace(
                    go,
                    v,
                    f,
                    color=FINGER_COLORS[i % len(FINGER_COLORS)],
                    name=name,
                    visible=first,
                    legendgroup=f"finger{i}",
                    hoverinfo="name",
                    showlegend=True,
                ),
                k,
                "finger",
            )
        v, f = merge_meshes(palm_parts[k])
        col.add(
            _mesh_trace(
                go,
                v,
                f,
                color="#8c8c8c",
                name="palm and mounts",
                visible=first,
                flatshading=True,
                hoverinfo="name",
                showlegend=True,
            ),
            k,
            "palm",
        )
        fn, ft = f_contact[k, :, 0], np.hypot(f_contact[k, :, 1], f_contact[k, :, 2])
        text = [
            f"{n}: f_n {a:.4g} N, |f_t| {b:.4g} N, |f| {c:.4g} N" for n, a, b, c in zip(names, fn, ft, magnitude[k])
        ]
        col.add(
            go.Scatter3d(
                x=p[k, :, 0],
                y=p[k, :, 1],
                z=p[k, :, 2],
                mode="markers",
                name="contacts",
                visible=first,
                marker={"size": 5, "color": "red", "line": {"color": "black", "width": 1}},
                text=text,
                hoverinfo="text",
            ),
            k,
            "contacts",
        )
        tips = p[k] + scale * f_world[k]  # the force on the object, from its contact into the object
        xyz = np.full((len(names), 3, 3), np.nan)
        xyz[:, 0], xyz[:, 1] = p[k], tips
        xyz = xyz.reshape(-1, 3)
        label = f"forces (1 N = {1e3 * scale:.3g} mm)"
        col.add(
            go.Scatter3d(
                x=xyz[:, 0],
                y=xyz[:, 1],
                z=xyz[:, 2],
                mode="lines",
                name=label,
                visible=first,
                line={"color": "crimson", "width": 6},
                legendgroup=f"forces{k}",
                hoverinfo="skip",
            ),
            k,
            "forces",
        )
        unit = f_world[k] / np.where(magnitude[k] > 0, magnitude[k], 1.0)[:, None]
        head = 0.2 * FORCE_ARROW_MAX * unit
        col.add(
            go.Cone(
                x=tips[:, 0],
                y=tips[:, 1],
                z=tips[:, 2],
                u=head[:, 0],
                v=head[:, 1],
                w=head[:, 2],
                anchor="tip",
                sizemode="raw",
                sizeref=1.0,
                showscale=False,
                colorscale=[[0, "crimson"], [1, "crimson"]],
                name=label,
                legendgroup=f"forces{k}",
                showlegend=False,
                visible=first,
                hoverinfo="skip",
            ),
            k,
            "force heads",
        )
        v, f = merge_meshes(friction_cone_mesh(p[k, j], R[k, j], mu) for j in range(len(names)))
        col.add(
            _mesh_trace(
                go,
                v,
                f,
                color="gold",
                opacity=0.35,
                name=f"friction cones (μ {mu:g})",
                visible="legendonly" if first else False,
                showlegend=True,
                hoverinfo="skip",
            ),
            k,
            "friction cones",
        )
    # equal scales and one fixed box for every grasp, so stepping through them does not move the view
    cloud = [
        v_obj,
        *hand_points,
        p.reshape(-1, 3),
        (p + scale * f_world).reshape(-1, 3),
    ]
    cloud = np.concatenate(cloud)
    cloud = cloud[np.all(np.isfinite(cloud), axis=1)]
    center = 0.5 * (cloud.min(0) + cloud.max(0))
    half = 0.5 * float(np.max(cloud.max(0) - cloud.min(0))) + 0.015
    axes = {
        f"{a}axis": {"range": [float(c - half), float(c + half)], "title": f"{a} [m]"} for a, c in zip("xyz", center)
    }
    fig = go.Figure(data=col.traces)
    fig.update_layout(
        scene=dict(
            aspectmode="cube", camera={"up": {"x": 0, "y": 1, "z": 0}, "eye": {"x": 1.15, "y": 0.65, "z": 1.15}}, **axes
        ),
        margin={"l": 0, "r": 0, "t": 30, "b": 0},
        height=620,
        legend={"itemsizing": "constant"},
        uirevision="view",
    )
    return fig, col.owner, col.kind, scale


def convergence_figure(grasps: dict, shown: np.ndarray, tol: float):
    """Objective and maximum constraint violation per iteration of the shown grasps (the
    history ends before the restoration polish, as convergence.png); None without a history."""
    if "history_objective" not in grasps:
        return None
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    fig = make_subplots(
        rows=2,
        cols=1,
        shared_xaxes=True,
        vertical_spacing=0.06,
        subplot_titles=("objective z", "max constraint violation (scaled units)"),
    )
    length = grasps.get("history_length", np.full(len(grasps["objective"]), grasps["history_objective"].shape[1]))
    palette = (
        "#1f77b4",
        "#ff7f0e",
        "#2ca02c",
        "#d62728",
        "#9467bd",
        "#8c564b",
        "#e377c2",
        "#7f7f7f",
        "#bcbd22",
        "#17becf",
    )
    for k, r in enumerate(shown):
        n = int(length[r])
        it = np.arange(n, dtype=np.int32)
        color = palette[k % len(palette)]
        z = np.asarray(grasps["history_objective"][r, :n], np.float32)
        fig.add_trace(
            go.Scatter(
                x=it,
                y=z,
                mode="lines",
                name=f"#{k + 1} (restart {r})",
                legendgroup=str(k),
                line={"color": color, "width": 3 if k == 0 else 1.2},
            ),
            row=1,
            col=1,
        )
        if "history_violation" in grasps:
            v = np.maximum(np.asarray(grasps["history_violation"][r, :n], np.float32), VIOLATION_FLOOR)
            fig.add_trace(
                go.Scatter(
                    x=it,
                    y=v,
                    mode="lines",
                    name=f"#{k + 1} (restart {r})",
                    legendgroup=str(k),
                    showlegend=False,
                    line={"color": color, "width": 3 if k == 0 else 1.2},
                ),
                row=2,
                col=1,
            )
    fig.add_hline(y=tol, line={"color": "gray", "dash": "dot"}, row=2, col=1, annotation_text=f"tolerance {tol:g}")
    fig.update_yaxes(type="log", row=2, col=1, exponentformat="power")
    positive = np.all(grasps["history_objective"][shown] > 0)
    if positive:
        fig.update_yaxes(type="log", row=1, col=1)
    fig.update_xaxes(title="iteration", row=2, col=1)
    fig.update_layout(height=520, margin={"l": 60, "r": 20, "t": 40, "b": 40})
    return fig


def distribution_figure(grasps: dict, phys: dict | None):
    """Histograms over all restarts: F (log-spaced bins, stacked by status class) and the status
    classes (with the physics outcomes where the physics test ran). Counts are binned here, so the
    figure's size does not grow with the restarts."""
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    names = [str(s) for s in grasps["grasp_status_names"]]
    status = np.asarray(grasps["grasp_status"])
    F = np.asarray(grasps["components"][:, 0], np.float64)
    ok = np.isfinite(F) & (F > 0)
    fig = make_subplots(
        rows=1,
        cols=2,
        column_widths=[0.62, 0.38],
        subplot_titles=(
            f"F [N] over all restarts ({int((~ok).sum())} without a finite F > 0 not shown)",
            "restarts per class",
        ),
    )
    if ok.any():
        lo, hi = float(F[ok].min()), float(F[ok].max())
        edges = np.geomspace(lo, hi * (1 + 1e-9), 41) if hi > lo * (1 + 1e-9) else np.array([lo * 0.99, lo * 1.01])
        mid = np.sqrt(edges[:-1] * edges[1:])
        for code, name in enumerate(names):
            sel = ok & (status == code)
            if sel.any():
                counts, _ = np.histogram(F[sel], edges)
                fig.add_trace(
                    go.Bar(
                        x=mid,
                        y=counts,
                        width=np.diff(edges),
                        name=name,
                        legendgroup=name,
                        hovertemplate="F %{x:.4g} N: %{y} restarts",
                    ),
                    row=1,
                    col=1,
                )
        fig.update_xaxes(type="log", title="F [N]", row=1, col=1)
    counts = [int(np.sum(status == code)) for code in range(len(names))]
    fig.add_trace(
        go.Bar(
            x=names,
            y=counts,
            name="status class",
            showlegend=False,
            marker_color="#4c72b0",
            text=counts,
            textposition="outside",
        ),
        row=1,
        col=2,
    )
    if phys is not None:
        pc = [int(np.sum(phys["outcome"] == i)) for i in range(len(PHYSICS_OUTCOMES))]
        fig.add_trace(
            go.Bar(
                x=[f"physics: {a}" for a in PHYSICS_OUTCOMES],
                y=pc,
                name="physics outcome",
                showlegend=False,
                marker_color="#dd8452",
                text=pc,
                textposition="outside",
            ),
            row=1,
            col=2,
        )
    fig.update_layout(barmode="stack", height=420, margin={"l": 60, "r": 20, "t": 40, "b": 60}, bargap=0.05)
    return fig
