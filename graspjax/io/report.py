"""``graspjax report``: one self-contained HTML page of a sweep's output directory
(docs/report.md).

:func:`build_report` reads ``summary.json``, ``grasps.npz`` (verified against the digest recorded
in the summary, :func:`graspjax.io.results.load_sweep_outputs`) and, after ``graspjax evaluate``,
``physics.npz``, and returns the page as a string; :func:`write_report` writes it atomically
(:func:`graspjax.io.files.write_text_atomic`). The page holds plotly's JavaScript inline, so it
opens with no network:

* a 3D view of each of the top K grasps, in the sweep's own ranking
  (:func:`graspjax.optimize.sweep.rank_grasps`), with a selector: the object, the link, mount and
  fingertip capsules (:func:`graspjax.grasp.clearance.hand_capsules`, placed as in the MJCF), the
  palm box, the contact points, the contact forces on the object as arrows from their contacts
  (into the translucent object) and, on demand, the friction cones drawn the same way (apex at
  the contact, opening inwards: a force is in its cone exactly when its arrow lies inside the
  drawn cone, thesis eq. 2.25);
* per shown grasp: objective, components, the independent checks, the MJX contact check and the
  physics outcome ("not run" where ``graspjax evaluate`` was not run);
* the convergence of the shown grasps (objective and constraint violation per iteration),
  histograms of F and of the status classes over all restarts, a sortable, paged table of all
  restarts, and the configuration, versions, device and timings.

Cost: the 3D view and the curves grow with K; everything over all restarts (ranking, the table's
columns, the histograms) is a NumPy pass over the arrays, and the table is sent as compact
columns that the page renders 100 rows at a time, so the page grows by about 60 bytes a restart.

The figures are built in :mod:`graspjax.io.report_figures`, the meshes they draw in
:mod:`graspjax.io.report_geometry` (one function per object type, so a new type is one more
entry), the page's script and style are :mod:`graspjax.io.report_assets`. SI units: m, N, rad.
"""

from __future__ import annotations

import html
import json
import pathlib

import numpy as np

from graspjax.io.config import config_from_dict
from graspjax.io.files import write_text_atomic
from graspjax.io.report_assets import PAGE_CSS, PAGE_SCRIPT
from graspjax.io.report_figures import (
    PHYSICS_OUTCOMES,
    convergence_figure,
    distribution_figure,
    view_figure,
)
from graspjax.io.report_geometry import FRICTION_CONE_HEIGHT
from graspjax.io.results import load_sweep_outputs
from graspjax.optimize.checks import CHECK_TOL, CHECK_UNITS
from graspjax.optimize.problem import build_problem
from graspjax.optimize.sweep import rank_grasps
from graspjax.solvers.al_types import ALStatus
from graspjax.verify.mjx_check import ContactStatus

DEFAULT_TOP = 12
TABLE_PAGE_ROWS = 100  # rows of the all-restarts table rendered at a time


# --- what the page shows -----------------------------------------------------------------------


def shown_restarts(grasps: dict, top: int) -> tuple[np.ndarray, np.ndarray, str]:
    """(restarts to show, rank of every restart (-1 unranked), note): the first ``top`` of the sweep's
    ranking (:func:`graspjax.optimize.sweep.rank_grasps`: feasible, those resisting all six test
    pushes first, by objective; after ``sweep --validate`` those that held first); without a feasible restart, the one of lowest violation (as the
    sweep's grasp_3d.png)."""
    n = len(grasps["objective"])
    unresisted = grasps["unresisted"] if "unresisted" in grasps else np.zeros(n, int)
    held = None
    if "physics_outcome" in grasps:  # graspjax sweep --validate ranks the grasps that held first
        codes = dict(
            zip([str(x) for x in grasps["physics_outcome_names"]], np.asarray(grasps["physics_outcome_codes"]).tolist())
        )
        held = np.asarray(grasps["physics_outcome"]) == codes.get("held")
    order = rank_grasps(grasps["feasible"], grasps["objective"], unresisted, held)
    rank = np.full(n, -1, np.int64)
    rank[order] = np.arange(len(order))
    if len(order):
        return (
            order[:top],
            rank,
            f"the best {min(top, len(order))} of {len(order)} feasible restarts, as the sweep ranks them",
        )
    violation = np.where(np.isfinite(grasps["violation"]), grasps["violation"], np.inf)
    return (np.array([int(np.argmin(violation))]), rank, "no feasible restart: the one of lowest constraint violation")


def physics_outcomes(grasps: dict, physics: dict | None) -> dict | None:
    """The physics test per restart, from ``physics.npz`` (``graspjax evaluate``) or else from
    grasps.npz's ``physics_outcome`` (``graspjax sweep --validate``); None where neither ran.

    Returns {"outcome": (n,) codes into :data:`PHYSICS_OUTCOMES`, "failed": (n,) bit mask of the
    failed push directions (or None), "directions", "displacement" and "rotation": (n,) the largest
    over the pushes [m], [rad] (NaN where not simulated), "source"}.
    """
    n = len(grasps["objective"])
    out = {
        "outcome": np.full(n, 3, np.int8),
        "failed": None,
        "directions": [],
        "displacement": np.full(n, np.nan),
        "rotation": np.full(n, np.nan),
    }
    if physics is not None:
        r = np.asarray(physics["restarts"], np.int64)
        success, unstable = (np.asarray(physics["success"], bool), np.asarray(physics["unstable"], bool))
        out["outcome"][r] = np.where(success, 0, np.where(unstable, 2, 1))
        ok = np.asarray(physics["direction_ok"], bool)
        out["failed"] = np.zeros(n, np.int64)
        out["failed"][r] = ((~ok) * (1 << np.arange(ok.shape[1]))).sum(axis=1)
        out["directions"] = [str(d) for d in physics.get("directions", [])]
        out["displacement"][r] = np.max(np.asarray(physics["displacement"], np.float64).reshape(len(r), -1), axis=1)
        out["rotation"][r] = np.max(np.asarray(physics["rotation"], np.float64).reshape(len(r), -1), axis=1)
        out["source"] = "graspjax evaluate (physics.npz)"
        return out
    if "physics_outcome" not in grasps:
        return None
    names = dict(
        zip(np.asarray(grasps["physics_outcome_codes"]).tolist(), [str(x) for x in grasps["physics_outcome_names"]])
    )
    code = np.asarray(grasps["physics_outcome"]).astype(np.int64)
    for page_code, name in enumerate(PHYSICS_OUTCOMES):
        for file_code, file_name in names.items():
            if file_name.replace("_", " ") == name:
                out["outcome"][code == file_code] = page_code
    for key in ("displacement", "rotation"):
        if f"physics_{key}" in grasps:
            v = np.asarray(grasps[f"physics_{key}"], np.float64).reshape(n, -1)
            out[key] = np.where(
                np.all(np.isnan(v), axis=1), np.nan, np.nanmax(np.where(np.isnan(v), -np.inf, v), axis=1)
            )
    out["source"] = "graspjax sweep --validate (grasps.npz)"
    return out


def _check_names(grasps: dict) -> list[str]:
    return [k for k in CHECK_UNITS if f"check_{k}" in grasps]


def restart_table(grasps: dict, rank: np.ndarray, phys: dict | None) -> dict:
    """The all-restarts table as compact columns: {"columns": [...], "rows": n, "data": [[...]]}.
    Numbers keep 5 significant digits; categories are codes into each column's ``names``."""
    n = len(grasps["objective"])
    checks = _check_names(grasps)
    mask = np.zeros(n, np.int64)
    for bit, k in enumerate(checks):
        v = np.asarray(grasps[f"check_{k}"], np.float64)
        mask |= ((v > CHECK_TOL) | np.isnan(v)).astype(np.int64) << bit
    comp_names = [str(c) for c in grasps.get("component_names", ["F"])]
    cols = [
        ("restart", "restart", "int", np.arange(n), None),
        ("rank", "rank", "int", np.where(rank >= 0, rank + 1, -1), None),
        ("status", "status", "cat", grasps["grasp_status"], [str(s) for s in grasps["grasp_status_names"]]),
        ("z", "objective z", "num", grasps["objective"], None),
    ]
    for i, c in enumerate(comp_names):
        v = grasps["components"][:, i]
        if i == 0 or np.any(np.nan_to_num(v) != 0):
            cols.append((f"c{i}", {"F": "F [N]", "F_push": "F_push [N]"}.get(c, c), "num", v, None))
    if "F_worst_push" in grasps:
        cols.append(("Fw", "F worst push [N]", "num", grasps["F_worst_push"], None))
    if "unresisted" in grasps:
        cols.append(("unres", "unresisted pushes", "int", grasps["unresisted"], None))
    cols += [
        ("viol", "violation", "num", grasps["violation"], None),
        ("checks", "failed checks", "flags", mask, checks),
    ]
    if "contact_status" in grasps:
        cols.append(
            (
                "mjx",
                "MJX contacts",
                "flags",
                grasps["contact_status"],
                [f.name.lower() for f in ContactStatus if f.value],
            )
        )
    if phys is not None:
        cols.append(("phys", "physics", "cat", phys["outcome"], list(PHYSICS_OUTCOMES)))
    cols += [
        ("solver", "solver status", "cat", grasps["status"], list(ALStatus.names())),
        ("iters", "iterations", "int", grasps["inner_iterations"], None),
    ]
    data = []
    for _, _, kind, values, _ in cols:
        v = np.asarray(values)
        if kind == "num":
            v = v.astype(np.float64)
            text = np.char.mod("%.5g", np.where(np.isfinite(v), v, 0.0)).astype(object)
            text[np.isnan(v)] = "null"
            text[np.isposinf(v)] = '"inf"'
            text[np.isneginf(v)] = '"-inf"'
        else:
            text = np.char.mod("%d", v.astype(np.int64))
        data.append("[" + ",".join(text.tolist()) + "]")
    meta = [
        {"key": k, "label": lab, "kind": kind, **({"names": names} if names is not None else {})}
        for k, lab, kind, _, names in cols
    ]
    return {"columns": meta, "rows": n, "data_json": "[" + ",".join(data) + "]"}


# --- HTML ----------------------------------------------------------------------------------------


def _esc(x) -> str:
    return html.escape(str(x), quote=True)


def _fmt(x, digits: int = 5) -> str:
    if x is None:
        return "—"
    x = float(x)
    if np.isnan(x):
        return "—"
    if np.isinf(x):
        return "∞" if x > 0 else "−∞"
    return f"{x:.{digits}g}"


def _value_html(v, depth: int = 0) -> str:
    """A summary.json value as HTML: dicts as nested tables, long lists cut to 12 items."""
    if isinstance(v, dict):
        if depth > 3:
            return _esc(json.dumps(v)[:200])
        rows = "".join(f"<tr><th>{_esc(k)}</th><td>{_value_html(x, depth + 1)}</td></tr>" for k, x in v.items())
        return f"<table class='kv'>{rows}</table>"
    if isinstance(v, list):
        items = ", ".join(_fmt(x) if isinstance(x, float) else _esc(json.dumps(x, ensure_ascii=False)) for x in v[:12])
        return f"[{items}{f', … ({len(v)} items)' if len(v) > 12 else ''}]"
    if isinstance(v, float):
        return _fmt(v, 6)
    return _esc(v if isinstance(v, str) else json.dumps(v))


def _grasp_rows(grasps, shown, rank, phys, mu, hand) -> tuple[list[dict], list[str]]:
    """Per shown grasp: the selector's label and its card (objective, checks, MJX, physics, fingers)."""
    names = [str(s) for s in grasps["grasp_status_names"]]
    comp = [str(c) for c in grasps.get("component_names", ["F"])]
    checks = _check_names(grasps)
    info, cards = [], []
    for k, r in enumerate(shown):
        status = names[int(grasps["grasp_status"][r])]
        if "contact_passed" in grasps:
            mjx = (
                "pass"
                if grasps["contact_passed"][r]
                else f"fail: {ContactStatus.describe(int(grasps['contact_status'][r]))}"
            )
        else:
            mjx = "not run"
        if phys is None:
            outcome = "not run"
        elif phys["outcome"][r] == 3:
            outcome = "not simulated (only the feasible restarts are, unless graspjax evaluate --all)"
        else:
            bad = (
                []
                if phys["failed"] is None
                else [d for b, d in enumerate(phys["directions"]) if phys["failed"][r] >> b & 1]
            )
            outcome = (
                f"{PHYSICS_OUTCOMES[int(phys['outcome'][r])]}{' (failed ' + ', '.join(bad) + ')' if bad else ''}; "
                f"max displacement {_fmt(1e3 * phys['displacement'][r], 3)} mm, rotation "
                f"{_fmt(np.degrees(phys['rotation'][r]), 3)}°"
            )
        short_phys = outcome.split(";")[0].split(" (")[0]
        label = (
            f"#{k + 1}: restart {r}, z {_fmt(grasps['objective'][r])}, F {_fmt(grasps['components'][r, 0])} N, "
            f"{status}, MJX {mjx.split(':')[0]}, physics {short_phys}"
        )
        info.append({"restart": int(r), "label": label})
        crow = "".join(
            f"<tr><th>{_esc(c)}</th><td>{_fmt(grasps['components'][r, i])}</td></tr>" for i, c in enumerate(comp)
        )
        chk = []
        for c in checks:
            v = float(grasps[f"check_{c}"][r])
            verdict = "n/a" if np.isneginf(v) else ("ok" if v <= CHECK_TOL else "FAIL")
            chk.append(
                f"<tr class='{verdict.lower().replace('/', '')}'><th>{_esc(c)}</th><td>{_fmt(v, 3)} {CHECK_UNITS[c]}"
                f"</td><td>{verdict}</td></tr>"
            )
        fingers = []
        for i, fname in enumerate(hand.finger_names):
            f = grasps["f"][r, i]
            ft = float(np.hypot(f[1], f[2]))
            qq = grasps["q"][r, 3 * i : 3 * i + 3]
            pc = grasps["p_world_contact"][r, i]
            fingers.append(
                f"<tr><th>{_esc(fname)}</th><td>{' '.join(f'{1e3 * c:.2f}' for c in pc)}</td><td>{f[0]:.4g}</td>"
                f"<td>{ft:.4g}</td><td>{ft / f[0] if f[0] > 0 else float('nan'):.3g}</td>"
                f"<td>{' '.join(f'{a:.3f}' for a in qq)}</td></tr>"
            )
        unres = int(grasps["unresisted"][r]) if "unresisted" in grasps else None
        head = [
            ("rank", f"{k + 1} of {int((rank >= 0).sum())} ranked" if rank[r] >= 0 else "unranked (infeasible)"),
            ("restart", r),
            ("status", status),
            ("objective z", _fmt(grasps["objective"][r], 6)),
            ("solver status", ALStatus.names()[int(grasps["status"][r])]),
            ("constraint violation", _fmt(grasps["violation"][r], 3)),
            ("iterations (inner)", int(grasps["inner_iterations"][r])),
            ("test pushes unresisted", "—" if unres is None else unres),
            ("F worst push [N]", _fmt(grasps["F_worst_push"][r]) if "F_worst_push" in grasps else "—"),
            ("MJX contact check", mjx),
            ("physics test", outcome),
        ]
        if "kkt_stationarity" in grasps:
            head.insert(5, ("KKT stationarity", _fmt(grasps["kkt_stationarity"][r], 3)))
        htab = "".join(f"<tr><th>{_esc(a)}</th><td>{_esc(b)}</td></tr>" for a, b in head)
        cards.append(
            f"<div class='card' id='card-{k}' data-restart='{r}'{'' if k == 0 else ' hidden'}>"
            f"<h3>#{k + 1}: restart {r}</h3><table class='kv'>{htab}</table>"
            f"<h4>objective components</h4><table class='kv'>{crow}</table>"
            f"<h4>independent checks (violation, ok at ≤ {CHECK_TOL:g})</h4><table class='kv checks'>{''.join(chk)}</table>"
            f"<h4>contacts (μ {mu:g})</h4><table class='fingers'><tr><th></th><th>p_world [mm]</th><th>f_n [N]</th>"
            f"<th>|f_t| [N]</th><th>|f_t|/f_n</th><th>q [rad]</th></tr>{''.join(fingers)}</table></div>"
        )
    return info, cards


def _plot_json(fig) -> str:
    import plotly.io as pio

    return pio.to_json(fig, validate=False, engine="json").replace("</", "<\\/") if fig is not None else "null"


def _json_script(obj) -> str:
    return json.dumps(obj, ensure_ascii=False, allow_nan=False).replace("</", "<\\/")


def load_report_inputs(out_dir) -> tuple[dict, dict, dict | None]:
    """(summary, grasps, physics or None) of a sweep's output directory (``load_sweep_outputs``
    verifies grasps.npz; ``physics.npz`` is read when ``graspjax evaluate`` wrote it)."""
    d = pathlib.Path(out_dir)
    summary, grasps = load_sweep_outputs(d)
    missing = [
        k
        for k in (
            "objective",
            "feasible",
            "q",
            "wrist",
            "p_world_contact",
            "R_world_contact",
            "f",
            "f_world",
            "components",
            "violation",
            "grasp_status",
            "grasp_status_names",
            "status",
            "inner_iterations",
        )
        if k not in grasps
    ]
    if missing:
        raise ValueError(f"{d / 'grasps.npz'}: not a sweep's grasps (no {', '.join(missing)})")
    physics = None
    if (d / "physics.npz").is_file() and summary.get("physics") is not None:
        try:
            with np.load(d / "physics.npz", allow_pickle=False) as z:
                physics = {k: z[k] for k in z.files}
        except Exception as exc:  # noqa: BLE001 - zip and format errors: a one-line message naming the file
            raise ValueError(f"{d / 'physics.npz'}: unreadable ({type(exc).__name__}: {exc})") from None
        n = len(grasps["objective"])
        r = physics.get("restarts")
        if r is None or r.ndim != 1 or (r.size and (r.min() < 0 or r.max() >= n)) or "success" not in physics:
            raise ValueError(f"{d / 'physics.npz'}: not the physics results of these {n} restarts")
    return summary, grasps, physics


def build_report(out_dir, top: int = DEFAULT_TOP) -> str:
    """The report page (HTML) of a sweep's output directory, with the top ``top`` grasps in 3D.

    Raises:
      ValueError (``CheckpointError`` included) naming the file: a missing or corrupt
      summary.json, grasps.npz or physics.npz, or ``top`` < 1.
    """
    if isinstance(top, bool) or not isinstance(top, (int, np.integer)) or top < 1:
        raise ValueError(f"top: must be an integer >= 1, got {top!r}")
    from plotly.offline import get_plotlyjs

    d = pathlib.Path(out_dir)
    summary, grasps, physics = load_report_inputs(d)
    cfg = config_from_dict(summary["config"], str(d / "summary.json"))
    prob = build_problem(cfg)
    n = len(grasps["objective"])
    shown, rank, shown_note = shown_restarts(grasps, int(top))
    phys = physics_outcomes(grasps, physics)
    mu = float(cfg.contact.mu)
    view, owner, kind, scale = view_figure(prob.hand, prob.obj, grasps, shown, mu)
    conv = convergence_figure(grasps, shown, float(cfg.solver.tol))
    dist = distribution_figure(grasps, phys)
    table = restart_table(grasps, rank, phys)
    info, cards = _grasp_rows(grasps, shown, rank, phys, mu, prob.hand)
    label = cfg.problem.label or cfg.problem.formulation
    feas = int(np.sum(grasps["feasible"]))
    best = summary.get("best") or {}
    phys_line = "physics test: not run (graspjax evaluate DIR)"
    if phys is not None:
        ph = summary.get("physics") or {}
        simulated = int(np.sum(phys["outcome"] != 3))
        phys_line = (
            f"physics test ({_esc(phys['source'])}; {_esc(ph.get('engine', '?'))}, "
            f"{_esc(ph.get('protocol_name', '?'))} protocol): {int(np.sum(phys['outcome'] == 0))} of {simulated} "
            "simulated grasps hold"
        )
    meta = {
        "owner": owner,
        "kind": kind,
        "grasps": info,
        "page_rows": TABLE_PAGE_ROWS,
    }
    options = "".join(f"<option value='{k}'>{_esc(g['label'])}</option>" for k, g in enumerate(info))
    run = {
        k: summary[k]
        for k in (
            "versions",
            "device",
            "timings_s",
            "sweep_devices",
            "iterations",
            "kkt",
            "initial_penalty",
            "status_counts",
            "solver_status_counts",
            "test_pushes",
            "contact_check",
            "forces",
            "constraints",
            "files",
        )
        if k in summary
    }
    sections = [
        (
            f"<header><h1>graspjax report: {_esc(label)}</h1><p>{_esc(cfg.object.type)} object, {_esc(cfg.problem.formulation)} "
            f"formulation; {n} restarts, {feas} feasible ({100.0 * feas / max(n, 1):.1f} %); best grasp: restart "
            f"{_esc(best.get('restart', '—'))}, z {_fmt(best.get('objective'))}; {phys_line}. Directory "
            f"<code>{_esc(d.resolve())}</code>.</p><p class='note'>{_esc(summary.get('constraints', ''))}</p></header>"
        ),
        (
            f"<section id='grasps'><h2>Top grasps in 3D</h2><p class='note'>{_esc(shown_note)}. Drag to rotate, scroll to zoom; "
            f"the legend toggles each part. The forces on the object are arrows from their contacts into the object (1 N = "
            f"{1e3 * scale:.3g} mm), the friction cones ({1e3 * FRICTION_CONE_HEIGHT:g} mm high, μ {mu:g}) are drawn the same "
            "way: a force is in its cone exactly when its arrow lies inside.</p><div class='controls'><button id='grasp-prev' type='button'>◀</button>"
            f"<select id='grasp-select'>{options}</select><button id='grasp-next' type='button'>▶</button>"
            "<label><input type='checkbox' id='cone-toggle'> friction cones</label></div>"
            f"<div class='row'><div id='view3d' class='plot'></div><div id='grasp-info'>{''.join(cards)}</div></div></section>"
        ),
        "<section id='convergence'><h2>Convergence of the shown grasps</h2>"
        + ("<div id='conv' class='plot'></div>" if conv is not None else "<p>No history recorded (--no-history).</p>")
        + "</section>",
        (
            "<section id='distributions'><h2>All restarts: F and status classes</h2><div id='dist' class='plot'></div>"
            f"<table class='kv'>{''.join(f'<tr><th>{_esc(k)}</th><td>{_esc(v)}</td></tr>' for k, v in (summary.get('status_meaning') or {}).items())}</table></section>"
        ),
        (
            f"<section id='restarts'><h2>All {n} restarts</h2><p class='note'>Click a header to sort (again: reverse); "
            f"{TABLE_PAGE_ROWS} rows a page; a ranked row among the shown grasps opens it in the 3D view. Failed checks: "
            f"violation &gt; {CHECK_TOL:g} in its unit.</p><div class='controls'><label>status <select id='table-filter'>"
            "<option value=''>all</option></select></label><button id='page-prev' type='button'>◀</button>"
            "<span id='page-info'></span><button id='page-next' type='button'>▶</button></div>"
            "<table id='restart-table' class='data'><thead></thead><tbody></tbody></table></section>"
        ),
        "<section id='run'><h2>Configuration, versions, device, timings</h2><div class='cols'>"
        f"<div><h3>configuration</h3>{_value_html(summary['config'])}</div><div><h3>run</h3>{_value_html(run)}</div>"
        + (f"<div><h3>physics</h3>{_value_html(summary['physics'])}</div>" if summary.get("physics") else "")
        + "</div></section>",
    ]
    plots = {"view3d": _plot_json(view), "conv": _plot_json(conv), "dist": _plot_json(dist)}
    data_script = (
        f"<script type='application/json' id='report-meta'>{_json_script(meta)}</script>"
        f"<script type='application/json' id='report-table-columns'>{_json_script(table['columns'])}</script>"
        f"<script type='application/json' id='report-table-data'>{table['data_json']}</script>"
        + "".join(f"<script type='application/json' id='plot-{k}'>{v}</script>" for k, v in plots.items())
    )
    return (
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
        f"<title>graspjax report: {_esc(label)}</title><style>{PAGE_CSS}</style>"
        f"<script>{get_plotlyjs()}</script></head><body>{''.join(sections)}{data_script}"
        f"<script>{PAGE_SCRIPT}</script></body></html>\n"
    )


def write_report(out_dir, top: int = DEFAULT_TOP, out=None) -> pathlib.Path:
    """Write the report of a sweep's output directory atomically to ``out`` (default
    ``out_dir/report.html``) and return its path (see :func:`build_report`)."""
    path = pathlib.Path(out_dir) / "report.html" if out is None else pathlib.Path(out)
    return write_text_atomic(path, build_report(out_dir, top))
