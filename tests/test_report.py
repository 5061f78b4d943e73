"""``graspjax report DIR``: the self-contained HTML page of a sweep (graspjax/io/report.py, docs/report.md).

Quick tests use constructed output directories (summary.json, grasps.npz and physics.npz written
as a sweep and ``graspjax evaluate`` write them, with known rankings and outcomes): the geometry
against independent distances (point-segment distances, :func:`graspjax.signed_distance`), the
ranking against a plain sort, the table's columns against the arrays, the page's figures and
cards, the command line's errors, and the page in headless Chromium (no JavaScript error, the 3D
view drew, the selector changes the view). The slow tests run a real sweep (``graspjax sweep
--report``), ``graspjax evaluate`` and the report of that, in the browser too.
"""

import contextlib
import html.parser
import io
import json
import re
import shutil
import tempfile
import typing

import jax
import numpy as np
import pytest

import graspjax
from graspjax import cli
from graspjax.io.config import config_to_dict, load_config
from graspjax.io.files import file_digest, savez_atomic, write_json_atomic
from graspjax.io.report import build_report, physics_outcomes, restart_table, shown_restarts
from graspjax.io.report_geometry import OBJECT_MESHES, capsule_mesh, friction_cone_mesh, object_mesh
from graspjax.model import objects
from graspjax.optimize.problem import COMPONENTS
from graspjax.optimize.sweep import GraspStatus

_OBJECTS = {
    "cylinder": {"type": "cylinder", "radius": 0.02, "height": 0.15},
    "sphere": {"type": "sphere", "radius": 0.02},
    "box": {"type": "box", "half_extents": [0.02, 0.03, 0.04]},
    "ellipsoid": {"type": "ellipsoid", "semi_axes": [0.02, 0.03, 0.025]},
}
_WRIST = np.array([-0.0749, 0.1268, 0.0556, 2.1819, -0.6013, -0.1207])  # the default sweep's best wrist
_N = 7  # restarts of a constructed directory
_fingertips = jax.jit(graspjax.fingertip_positions)
_signed_distance = jax.jit(graspjax.signed_distance)
_BROWSER_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
)


def _rotations(rng, n):
    Q, R = np.linalg.qr(rng.normal(size=(n, 3, 3)))
    Q = Q * np.sign(np.diagonal(R, axis1=1, axis2=2))[:, None, :]
    return Q * np.sign(np.linalg.det(Q))[:, None, None]


def _constructed_dir(d, obj_table, *, physics: bool, seed: int = 0):
    """An output directory as sweep (and evaluate, with ``physics``) write it, for _N restarts of
    known status: restarts 1, 2, 4, 5 feasible (5 with an unresisted test push), the others not."""
    rng = np.random.default_rng(seed)
    cfg = config_to_dict(load_config(None))
    cfg["object"] = {**cfg["object"], **obj_table}
    cfg["constraints"]["finger_gap"] = 0.012  # as configs/sphere_4cm_push.toml: the default 16 mm spans 48 mm
    hand = graspjax.dlr_hit2(cfg["hand"]["fingertip_radius"])
    lo, hi = np.asarray(hand.q_min), np.asarray(hand.q_max)
    q = lo + (hi - lo) * rng.uniform(0.2, 0.8, size=(_N, hand.n_q))
    wrist = np.repeat(_WRIST[None], _N, 0) + rng.normal(scale=0.003, size=(_N, 6))
    p = np.asarray(_fingertips(hand, q, wrist))
    R = _rotations(rng, _N * 5).reshape(_N, 5, 3, 3)
    fn = rng.uniform(0.2, 1.0, size=(_N, 5))
    angle = rng.uniform(0, 2 * np.pi, size=(_N, 5))
    ft = 0.8 * fn * rng.uniform(0, 1, size=(_N, 5))
    f = np.stack([fn, ft * np.cos(angle), ft * np.sin(angle)], -1)
    grasp_status = np.array([2, 1, 0, 2, 1, 1, 3])
    feasible = np.isin(grasp_status, (0, 1))
    objective = np.array([0.9, 1.3, 1.2, np.nan, 1.25, 1.0, 1.5])
    unresisted = np.array([0, 0, 0, 4, 0, 1, 0])
    components = np.zeros((_N, len(COMPONENTS)))
    components[:, 0] = objective
    check = np.where(feasible, 0.0, 1e-3)
    T = 40
    hist = np.abs(rng.normal(size=(_N, T))).astype(np.float32) + 1.0
    arrays = {
        "q": q,
        "wrist": wrist,
        "p_world_contact": p,
        "R_world_contact": R,
        "f": f,
        "f_world": np.einsum("nkij,nkj->nki", R, f),
        "objective": objective,
        "components": components,
        "violation": np.where(feasible, 1e-12, 0.1 * np.arange(1, _N + 1)),
        "status": np.where(feasible, 2, 1),
        "inner_iterations": np.full(_N, 300),
        "feasible": feasible,
        "grasp_status": grasp_status,
        "grasp_status_names": np.asarray(GraspStatus.names()),
        "component_names": np.asarray(COMPONENTS),
        "unresisted": unresisted,
        "F_worst_push": np.where(unresisted > 0, np.inf, 2.0),
        "kkt_stationarity": np.full(_N, 1e-3),
        **{
            f"check_{k}": check for k in ("joint_limits", "surface", "cone", "equilibrium", "finger_order", "clearance")
        },
        "check_face": np.full(_N, -np.inf),
        "check_feasible": feasible,
        "contact_passed": grasp_status != 3,
        "contact_status": np.where(grasp_status == 3, 1 | 8, 0),
        "history_objective": hist,
        "history_violation": hist * 1e-3,
        "history_length": np.array([40, 30, 40, 20, 40, 35, 40]),
    }
    d.mkdir(parents=True, exist_ok=True)
    savez_atomic(d / "grasps.npz", **arrays)
    summary = {
        "config": cfg,
        "versions": {"graspjax": graspjax.__version__},
        "device": {"platform": "cpu"},
        "timings_s": {"total_s": 1.0},
        "restarts": _N,
        "status_meaning": {m.name.lower(): m.message for m in GraspStatus},
        "best": {"restart": 5, "objective": 1.0},
        "files": {"grasps.npz": file_digest(d / "grasps.npz")},
    }
    if physics:
        restarts = np.flatnonzero(feasible)  # 1, 2, 4, 5
        ok = np.ones((len(restarts), 6), bool)
        ok[1, 3] = False  # restart 2 dropped in the -y push
        success = ok.all(axis=1)
        success[3] = False  # restart 5 unstable
        savez_atomic(
            d / "physics.npz",
            restarts=restarts,
            success=success,
            unstable=np.arange(4) == 3,
            direction_ok=ok,
            displacement=np.full((4, 6), 1e-4),
            rotation=np.full((4, 6), 1e-3),
            directions=np.asarray(["+x", "-x", "+y", "-y", "+z", "-z"]),
        )
        summary["physics"] = {"engine": "c", "protocol_name": "graspjax", "grasps": 4, "success": int(success.sum())}
    write_json_atomic(d / "summary.json", summary)
    return d, arrays


@pytest.fixture(scope="module")
def constructed(tmp_path_factory):
    """Constructed output directories: per object type without physics, and the cylinder with it."""
    base = tmp_path_factory.mktemp("constructed")
    dirs = {name: _constructed_dir(base / name, table, physics=False) for name, table in _OBJECTS.items()}
    dirs["physics"] = _constructed_dir(base / "physics", _OBJECTS["cylinder"], physics=True)
    return dirs


def _external_resources(page: str) -> list:
    """The src/href of every script, link, img and iframe tag (script bodies are not parsed)."""
    found = []

    class Tags(html.parser.HTMLParser):
        def handle_starttag(self, tag, attrs):
            found.extend(v for k, v in attrs if k in ("src", "href") and tag in ("script", "link", "img", "iframe"))

    Tags().feed(page)
    return found


def _page_parts(page: str) -> dict:
    """The JSON blocks of a page, parsed."""
    blocks = dict(re.findall(r"<script type='application/json' id='([^']+)'>(.*?)</script>", page, flags=re.DOTALL))
    return {k: json.loads(v) for k, v in blocks.items()}


# --- geometry ------------------------------------------------------------------------------------


def _point_segment_distance(x, a, b):
    ab = b - a
    t = np.clip(((x - a) @ ab) / max(ab @ ab, 1e-300), 0.0, 1.0)
    return np.linalg.norm(x - (a + t[:, None] * ab), axis=1)


def test_capsule_mesh_lies_on_the_capsule(rng):
    for _ in range(5):
        a, b = rng.normal(size=3) * 0.05, rng.normal(size=3) * 0.05
        r = rng.uniform(0.002, 0.02)
        for end in (b, a):  # a capsule, then a sphere (zero-length segment)
            v, f = capsule_mesh(a, end, r)
            np.testing.assert_allclose(_point_segment_distance(v, a, end), r, rtol=1e-12)
            assert f.min() == 0 and f.max() == len(v) - 1 and f.shape[1] == 3
            # it reaches both ends: the points farthest along the axis are r beyond them
            if end is b:
                u = (b - a) / np.linalg.norm(b - a)
                np.testing.assert_allclose(((v - a) @ u).min(), -r, atol=1e-12)
                np.testing.assert_allclose(((v - a) @ u).max(), np.linalg.norm(b - a) + r, atol=1e-12)


def test_friction_cone_mesh_is_the_coulomb_cone(rng):
    """The rim is at height h along the inward normal n̂ with tangential radius μ h (eq. 2.25); a
    force inside the cone points into the drawn cone, one outside does not."""
    R = _rotations(rng, 1)[0]
    p, mu, h = rng.normal(size=3), 0.7, 0.015
    v, f = friction_cone_mesh(p, R, mu, h)
    np.testing.assert_allclose(v[0], p)
    local = (v[1:] - p) @ R  # (n, t, o) components
    np.testing.assert_allclose(local[:, 0], h, rtol=1e-12)
    np.testing.assert_allclose(np.hypot(local[:, 1], local[:, 2]), mu * h, rtol=1e-12)
    assert f.shape == (len(v) - 1, 3) and f.min() == 0


@pytest.mark.parametrize("name", list(_OBJECTS))
def test_object_mesh_lies_on_the_surface(name):
    """Every vertex of the drawn object (in a rotated, shifted pose) is on its surface, by the
    package's signed distance, and the mesh spans the object."""
    t = _OBJECTS[name]
    kw = {"position": (0.01, -0.02, 0.03), "orientation": (0.3, -0.5, 0.9)}
    obj = {
        "cylinder": lambda: objects.cylinder(t["radius"], t["height"], **kw),
        "sphere": lambda: objects.sphere(t["radius"], **kw),
        "box": lambda: objects.box(t["half_extents"], **kw),
        "ellipsoid": lambda: objects.ellipsoid(t["semi_axes"], **kw),
    }[name]()
    v, f = object_mesh(obj)
    d = np.asarray(_signed_distance(obj, v))
    assert np.max(np.abs(d)) < 1e-9, name
    p_object = (v - np.asarray(obj.position)) @ np.asarray(obj.rotation)
    extent = {
        "cylinder": [t.get("radius"), t.get("height", 0) / 2, t.get("radius")],
        "sphere": [t.get("radius")] * 3,
        "box": t.get("half_extents"),
        "ellipsoid": t.get("semi_axes"),
    }[name]
    np.testing.assert_allclose(np.abs(p_object).max(axis=0), extent, rtol=0.01)
    assert f.min() >= 0 and f.max() < len(v)


def test_every_object_type_has_a_drawing():
    assert set(OBJECT_MESHES) == set(typing.get_args(objects.GraspObject))


# --- what the page shows -----------------------------------------------------------------------


def test_shown_restarts_are_the_sweeps_ranking(constructed):
    _, g = constructed["cylinder"]
    shown, rank, _ = shown_restarts(g, 3)
    # feasible 1, 2, 4, 5; 5 leaves a test push unresisted: 2 (1.2), 4 (1.25), 1 (1.3), then 5
    expected = sorted(np.flatnonzero(g["feasible"]), key=lambda r: (g["unresisted"][r] > 0, g["objective"][r]))
    assert list(shown) == expected[:3] == [2, 4, 1]
    assert [int(rank[r]) for r in expected] == [0, 1, 2, 3] and set(np.flatnonzero(rank < 0)) == {0, 3, 6}
    held = dict(
        g,
        physics_outcome=np.array([-1, 0, 1, -1, 0, 1, -1], np.int8),
        physics_outcome_names=np.asarray(["not_simulated", "dropped", "held", "unstable"]),
        physics_outcome_codes=np.array([-1, 0, 1, 2], np.int8),
    )
    assert list(shown_restarts(held, 4)[0]) == [2, 5, 4, 1]  # sweep --validate: the held ones first
    none = dict(g, feasible=np.zeros(_N, bool))
    shown, rank, note = shown_restarts(none, 3)
    assert list(shown) == [int(np.argmin(g["violation"]))] and (rank < 0).all() and "no feasible" in note


def test_restart_table_columns_are_the_arrays(constructed):
    _, g = constructed["physics"]
    physics = dict(np.load(constructed["physics"][0] / "physics.npz"))
    phys = physics_outcomes(g, physics)
    assert list(phys["outcome"]) == [3, 0, 1, 3, 0, 2, 3]  # held, dropped (-y), held, unstable
    assert [d for b, d in enumerate(phys["directions"]) if phys["failed"][2] >> b & 1] == ["-y"]
    _, rank, _ = shown_restarts(g, 12)
    table = restart_table(g, rank, phys)
    data = json.loads(table["data_json"])
    cols = {c["key"]: (c, data[i]) for i, c in enumerate(table["columns"])}
    assert table["rows"] == _N and all(len(col) == _N for col in data)
    z = cols["z"][1]
    assert z[3] is None and np.allclose(
        [x for x in z if x is not None], g["objective"][~np.isnan(g["objective"])], rtol=5e-5
    )
    assert cols["Fw"][1][3] == "inf" and cols["Fw"][1][0] == 2
    assert cols["rank"][1] == [int(r) + 1 if r >= 0 else -1 for r in rank]
    assert [cols["status"][0]["names"][c] for c in cols["status"][1]] == [
        GraspStatus.names()[s] for s in g["grasp_status"]
    ]
    assert cols["phys"][1] == list(phys["outcome"])
    names = cols["checks"][0]["names"]
    failed = [[n for b, n in enumerate(names) if m >> b & 1] for m in cols["checks"][1]]
    assert failed[1] == [] and set(failed[0]) == {
        "joint_limits",
        "surface",
        "cone",
        "equilibrium",
        "finger_order",
        "clearance",
    }
    assert "face" in names and all("face" not in x for x in failed)  # -inf: not applicable, never failed


@pytest.mark.parametrize("name", list(_OBJECTS))
def test_page_of_each_object_type(constructed, name):
    d, _ = constructed[name]
    page = build_report(d, top=3)
    assert _external_resources(page) == []  # plotly inlined: the page opens with no network
    assert page.count("</html>") == 1
    parts = _page_parts(page)
    view, meta = parts["plot-view3d"], parts["report-meta"]
    per_grasp = 5 + 5  # one trace per finger, palm, contacts, forces, force heads, friction cones
    assert len(view["data"]) == 1 + 3 * per_grasp == len(meta["owner"])
    assert [m["restart"] for m in meta["grasps"]] == [2, 4, 1]
    vis = [t.get("visible", True) for t in view["data"]]
    assert all(v is True for v, o, k in zip(vis, meta["owner"], meta["kind"]) if o in (-1, 0) and k != "friction cones")
    assert [v for v, k in zip(vis, meta["kind"]) if k == "friction cones"] == ["legendonly", False, False]
    assert all(v is False for v, o in zip(vis, meta["owner"]) if o > 0)
    assert len(parts["plot-conv"]["data"]) == 2 * 3  # objective and violation of each shown grasp
    cards = re.findall(r"<div class='card' id='card-(\d)' data-restart='(\d+)'", page)
    assert cards == [("0", "2"), ("1", "4"), ("2", "1")]
    assert "physics test</th><td>not run" in page
    assert f"All {_N} restarts" in page


def test_page_shows_the_physics_outcome_per_grasp(constructed):
    d, _ = constructed["physics"]
    page = build_report(d, top=4)
    cards = dict(re.findall(r"data-restart='(\d+)'.*?physics test</th><td>([^<]*)<", page, flags=re.DOTALL))
    assert cards["2"].startswith("dropped (failed -y); max displacement 0.1 mm")
    assert cards["4"].startswith("held;") and cards["1"].startswith("held;") and cards["5"].startswith("unstable")
    dist = _page_parts(page)["plot-dist"]
    bars = {tuple(t["x"]): t["y"] for t in dist["data"] if t.get("name") == "physics outcome"}
    assert next(iter(bars.values())) == [2, 1, 1, 3]


# --- command line -----------------------------------------------------------------------------


def _run(*argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = cli.main(list(argv))
    return code, out.getvalue(), err.getvalue()


def test_cli_report_writes_the_page_and_rejects_bad_input(constructed, tmp_path):
    d = tmp_path / "out"
    shutil.copytree(constructed["cylinder"][0], d)
    code, out, err = _run("report", str(d), "--top", "2")
    assert code == 0, err
    page = (d / "report.html").read_text()
    assert len(_page_parts(page)["report-meta"]["grasps"]) == 2 and "wrote" in out
    code, _, err = _run("report", str(d), "--out", str(tmp_path / "elsewhere.html"))
    assert code == 0 and (tmp_path / "elsewhere.html").stat().st_size > 1e6, err
    assert not list(d.glob(".*.tmp"))  # written atomically
    bad = tmp_path / "bad"
    shutil.copytree(d, bad)
    with open(bad / "grasps.npz", "r+b") as fh:  # one byte changed: the recorded SHA-256 differs
        fh.seek(200)
        byte = fh.read(1)
        fh.seek(200)
        fh.write(bytes([byte[0] ^ 1]))
    (tmp_path / "empty").mkdir()
    cases = [
        ((str(tmp_path / "missing"),), "no such directory"),
        ((str(d / "summary.json"),), "not a directory"),
        ((str(tmp_path / "empty"),), "no summary.json"),
        ((str(d), "--top", "0"), "--top must be >= 1"),
        ((str(bad),), "corrupt"),
        ((str(d), "--out", str(tmp_path / "no" / "r.html")), "no such directory"),
        ((str(d), "--out", str(tmp_path)), "expected a file path"),
    ]
    for argv, words in cases:
        code, _, err = _run("report", *argv)
        assert code == 2 and err.count("\n") == 1 and words in err, (argv, err)


# --- the page in a real browser ----------------------------------------------------------------


@pytest.fixture(scope="module")
def browser():
    """Headless Chromium through chromedriver (Debian's packages; .ci/run installs them)."""
    chromium, driver = shutil.which("chromium"), shutil.which("chromedriver")
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
    except ImportError:
        pytest.skip("selenium is not installed (pip install -e '.[test]')")
    if chromium is None or driver is None:
        pytest.skip("chromium or chromedriver is not installed (apt-get install chromium chromium-driver)")
    opts = webdriver.ChromeOptions()
    for flag in _BROWSER_FLAGS:
        opts.add_argument(flag)
    profile = tempfile.mkdtemp(prefix="graspjax-chromium-")
    opts.add_argument(f"--user-data-dir={profile}")
    opts.add_argument("--window-size=1400,1000")
    opts.binary_location = chromium
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    drv = webdriver.Chrome(service=Service(driver), options=opts)
    drv.set_page_load_timeout(180)
    yield drv
    drv.quit()
    shutil.rmtree(profile, ignore_errors=True)


def _visible(drv):
    return drv.execute_script("return document.getElementById('view3d').data.map(function (t) { return t.visible; })")


def _check_in_browser(drv, page, tmp_path, n_grasps, n_traces):
    """Open the page: no JavaScript error, the 3D view drew, the selector changes the view."""
    from PIL import Image
    from selenium.webdriver.support.ui import WebDriverWait

    drv.get_log("browser")  # drop what an earlier page logged
    drv.get(page.as_uri())
    WebDriverWait(drv, 120).until(
        lambda x: x.execute_script(
            "var v = document.getElementById('view3d'); return !!(v && v._fullLayout && v.querySelector('canvas'));"
        )
    )
    WebDriverWait(drv, 60).until(
        lambda x: x.execute_script("return document.querySelectorAll('#restart-table tbody tr').length > 0;")
    )
    assert drv.execute_script("return document.getElementById('view3d').data.length") == n_traces
    assert drv.execute_script("return document.querySelectorAll('#grasp-select option').length") == n_grasps
    shot = tmp_path / "view3d.png"
    drv.find_element("id", "view3d").screenshot(str(shot))
    pixels = np.asarray(Image.open(shot).convert("RGB"), np.float64)
    assert pixels.std() > 10 and len(np.unique(pixels.reshape(-1, 3), axis=0)) > 200, "the 3D view looks blank"
    before = _visible(drv)
    owners = drv.execute_script("return JSON.parse(document.getElementById('report-meta').textContent).owner")
    assert all(v is not False for v, o in zip(before, owners) if o in (-1, 0))
    assert all(v is False for v, o in zip(before, owners) if o > 0)
    drv.execute_script(
        "var s = document.getElementById('grasp-select'); s.value = '1';s.dispatchEvent(new Event('change'));"
    )
    after = _visible(drv)
    assert after != before
    assert all(v is False for v, o in zip(after, owners) if o == 0) and any(
        v is True for v, o in zip(after, owners) if o == 1
    )
    assert drv.execute_script("return document.getElementById('card-1').hidden") is False
    drv.find_element("id", "cone-toggle").click()  # the friction cones of grasp 2 on demand
    cones = [
        v
        for v, o, k in zip(
            _visible(drv),
            owners,
            drv.execute_script("return JSON.parse(document.getElementById('report-meta').textContent).kind"),
        )
        if o == 1 and k == "friction cones"
    ]
    assert cones == [True]
    drv.find_element("css selector", "#restart-table thead th:nth-child(4)").click()  # sort by objective
    z = drv.execute_script(
        "return Array.from(document.querySelectorAll('#restart-table tbody tr td:nth-child(4)'))"
        ".map(function (td) { return td.textContent; })"
    )
    values = [float(x) for x in z if x != "—"]
    assert values == sorted(values) and len(z) >= 1
    errors = [e for e in drv.get_log("browser") if e["level"] == "SEVERE"]
    assert errors == []


def test_page_in_a_browser(constructed, browser, tmp_path):
    d, _ = constructed["box"]
    page = tmp_path / "report.html"
    page.write_text(build_report(d, top=3))
    _check_in_browser(browser, page, tmp_path, 3, 1 + 3 * 10)


# --- a real sweep (slow) -----------------------------------------------------------------------


@pytest.fixture(scope="module")
def real_sweep(tmp_path_factory):
    """``graspjax sweep --report`` of the default problem (6 restarts, seed 3), then ``graspjax
    evaluate`` and ``graspjax report`` of a copy."""
    d = tmp_path_factory.mktemp("sweep") / "out"
    code, out, err = _run("sweep", "--restarts", "6", "--seed", "3", "--no-plots", "--report", "--out", str(d))
    assert code == 0, err
    e = tmp_path_factory.mktemp("evaluated") / "out"
    shutil.copytree(d, e)
    code, _, err = _run("evaluate", str(e))
    assert code == 0, err
    code, _, err = _run("report", str(e))
    assert code == 0, err
    return d, e, out


@pytest.mark.slow
def test_sweep_report_shows_the_sweeps_best_grasp_first(real_sweep):
    d, _, out = real_sweep
    assert f"wrote {d / 'report.html'}" in out
    summary = json.loads((d / "summary.json").read_text())
    g = dict(np.load(d / "grasps.npz"))
    page = (d / "report.html").read_text()
    meta = _page_parts(page)["report-meta"]
    ranked = sorted(np.flatnonzero(g["feasible"]), key=lambda r: (g["unresisted"][r] > 0, g["objective"][r]))
    assert [m["restart"] for m in meta["grasps"]] == ranked[:12]
    assert meta["grasps"][0]["restart"] == summary["best"]["restart"]
    assert "physics test</th><td>not run" in page


@pytest.mark.slow
def test_evaluated_sweep_report_in_a_browser(real_sweep, browser, tmp_path):
    _, e, _ = real_sweep
    page = (e / "report.html").read_text()
    physics = dict(np.load(e / "physics.npz"))
    cards = dict(re.findall(r"data-restart='(\d+)'.*?physics test</th><td>([^<]*)<", page, flags=re.DOTALL))
    for r, ok in zip(physics["restarts"], physics["success"]):
        if str(r) in cards:
            assert cards[str(r)].startswith("held" if ok else ("unstable", "dropped")), cards[str(r)]
    k = len(cards)
    _check_in_browser(browser, e / "report.html", tmp_path, k, 1 + 10 * k)
