"""The stylesheet and the script of the report page (:mod:`graspjax.io.report`), inlined into it.

The script draws the page's three plotly figures from their JSON blocks, steps the 3D view
through the shown grasps (the selector, the ◀ ▶ buttons, the arrow keys and a click on a ranked
row of the table: ``Plotly.restyle`` of the traces' ``visible``, the friction cones following the
checkbox), highlights the selected grasp's convergence curves, and renders the all-restarts table
from its compact columns, sorted on a header click and paged.
"""

PAGE_CSS = """
body { font: 14px/1.4 system-ui, -apple-system, "Segoe UI", sans-serif; margin: 0 auto; max-width: 1500px;
       padding: 0 16px 40px; color: #222; }
h1 { font-size: 22px; margin: 16px 0 4px; } h2 { font-size: 18px; border-bottom: 1px solid #ccc; margin-top: 28px; }
h3 { font-size: 15px; margin: 6px 0; } h4 { font-size: 13px; margin: 10px 0 2px; color: #444; }
.note { color: #555; font-size: 13px; } code { font-size: 12px; }
.controls { display: flex; gap: 8px; align-items: center; margin: 8px 0; flex-wrap: wrap; }
.controls select { max-width: 900px; }
.row { display: flex; gap: 12px; align-items: flex-start; }
#view3d { flex: 1 1 62%; min-width: 500px; height: 620px; border: 1px solid #ddd; }
#grasp-info { flex: 1 1 38%; max-height: 620px; overflow: auto; font-size: 12px; }
table { border-collapse: collapse; } th, td { padding: 1px 6px; text-align: left; vertical-align: top; }
table.kv th { font-weight: 600; color: #333; white-space: nowrap; }
table.kv table.kv { font-size: 12px; }
tr.fail td { color: #b00; font-weight: 600; } tr.na td { color: #999; }
table.fingers td, table.fingers th { font-size: 12px; border-bottom: 1px solid #eee; }
table.data { font-size: 12px; width: 100%; }
table.data th { cursor: pointer; background: #f0f0f0; position: sticky; top: 0; white-space: nowrap; }
table.data th.sorted-asc::after { content: " ▲"; } table.data th.sorted-desc::after { content: " ▼"; }
table.data td { border-bottom: 1px solid #eee; font-variant-numeric: tabular-nums; }
table.data tr.shown { background: #fff6d5; cursor: pointer; } table.data tr.selected { background: #ffd970; }
.cols { display: flex; gap: 20px; flex-wrap: wrap; } .cols > div { flex: 1 1 420px; font-size: 12px; overflow-x: auto; }
.plot { width: 100%; }
"""

PAGE_SCRIPT = r"""
(function () {
  "use strict";
  function read(id) { return JSON.parse(document.getElementById(id).textContent); }
  var meta = read("report-meta");
  var config = {responsive: true, displaylogo: false};
  var figs = {};
  ["view3d", "conv", "dist"].forEach(function (id) {
    var fig = read("plot-" + id);
    var div = document.getElementById(id);
    if (fig && div) { Plotly.newPlot(div, fig.data, fig.layout, config); figs[id] = div; }
  });
  var view = figs.view3d, select = document.getElementById("grasp-select");
  var cones = document.getElementById("cone-toggle");
  var current = 0, count = meta.grasps.length;

  function show(k) {
    current = (k + count) % count;
    var visible = meta.owner.map(function (o, i) {
      if (o < 0) { return true; }
      if (o !== current) { return false; }
      return meta.kind[i] === "friction cones" ? (cones.checked ? true : "legendonly") : true;
    });
    Plotly.restyle(view, {visible: visible});
    for (var j = 0; j < count; j++) { document.getElementById("card-" + j).hidden = j !== current; }
    select.value = String(current);
    if (figs.conv) {
      var widths = figs.conv.data.map(function (t) { return t.legendgroup === String(current) ? 3 : 1.2; });
      Plotly.restyle(figs.conv, {"line.width": widths});
    }
    markRows();
  }
  select.addEventListener("change", function () { show(parseInt(select.value, 10)); });
  document.getElementById("grasp-prev").addEventListener("click", function () { show(current - 1); });
  document.getElementById("grasp-next").addEventListener("click", function () { show(current + 1); });
  cones.addEventListener("change", function () { show(current); });

  // --- the all-restarts table ---
  var columns = read("report-table-columns"), data = read("report-table-data");
  var nrows = data.length ? data[0].length : 0;
  function value(c, r) {
    var v = data[c][r];
    return v === null ? NaN : v === "inf" ? Infinity : v === "-inf" ? -Infinity : v;
  }
  function text(c, r) {
    var col = columns[c], v = value(c, r);
    if (col.kind === "cat") { return col.names[v] !== undefined ? col.names[v] : String(v); }
    if (col.kind === "flags") {
      if (v === 0) { return col.key === "mjx" ? "pass" : "none"; }
      return col.names.filter(function (n, b) { return (v >> b) & 1; }).join(", ");
    }
    if (col.kind === "int") { return v < 0 && col.key === "rank" ? "—" : String(v); }
    if (isNaN(v)) { return "—"; }
    if (!isFinite(v)) { return v > 0 ? "∞" : "−∞"; }
    return String(v);
  }
  var rankCol = columns.findIndex(function (c) { return c.key === "rank"; });
  var statusCol = columns.findIndex(function (c) { return c.key === "status"; });
  var shownRow = {};
  meta.grasps.forEach(function (g, k) { shownRow[g.restart] = k; });
  var order = [], sortCol = rankCol, sortDir = 1, page = 0, filter = "";
  var filterSel = document.getElementById("table-filter");
  columns[statusCol].names.forEach(function (n, i) {
    var o = document.createElement("option"); o.value = String(i); o.textContent = n; filterSel.appendChild(o);
  });
  function key(c, r) {
    var v = value(c, r);
    if (c === rankCol && v < 0) { return NaN; }
    if (columns[c].kind === "cat" || columns[c].kind === "flags") { return text(c, r); }
    return v;
  }
  function resort() {
    order = [];
    for (var r = 0; r < nrows; r++) { if (filter === "" || value(statusCol, r) === parseInt(filter, 10)) { order.push(r); } }
    order.sort(function (a, b) {
      var x = key(sortCol, a), y = key(sortCol, b);
      var xn = typeof x === "number" && isNaN(x), yn = typeof y === "number" && isNaN(y);
      if (xn || yn) { return xn === yn ? a - b : (xn ? 1 : -1); }
      return (x < y ? -1 : x > y ? 1 : a - b) * sortDir;
    });
  }
  var thead = document.querySelector("#restart-table thead"), tbody = document.querySelector("#restart-table tbody");
  function header() {
    var tr = document.createElement("tr");
    columns.forEach(function (col, c) {
      var th = document.createElement("th");
      th.textContent = col.label;
      if (c === sortCol) { th.className = sortDir > 0 ? "sorted-asc" : "sorted-desc"; }
      th.addEventListener("click", function () {
        if (sortCol === c) { sortDir = -sortDir; } else { sortCol = c; sortDir = 1; }
        page = 0; resort(); render();
      });
      tr.appendChild(th);
    });
    thead.replaceChildren(tr);
  }
  function render() {
    header();
    var pages = Math.max(1, Math.ceil(order.length / meta.page_rows));
    page = Math.min(Math.max(page, 0), pages - 1);
    var frag = document.createDocumentFragment();
    order.slice(page * meta.page_rows, (page + 1) * meta.page_rows).forEach(function (r) {
      var tr = document.createElement("tr");
      tr.dataset.restart = String(r);
      for (var c = 0; c < columns.length; c++) {
        var td = document.createElement("td"); td.textContent = text(c, r); tr.appendChild(td);
      }
      if (shownRow[r] !== undefined) {
        tr.classList.add("shown");
        tr.addEventListener("click", function () { show(shownRow[r]); view.scrollIntoView({behavior: "smooth"}); });
      }
      frag.appendChild(tr);
    });
    tbody.replaceChildren(frag);
    document.getElementById("page-info").textContent =
      "page " + (page + 1) + " of " + pages + " (" + order.length + " of " + nrows + " restarts)";
    markRows();
  }
  function markRows() {
    var restart = meta.grasps[current].restart;
    tbody.querySelectorAll("tr").forEach(function (tr) {
      tr.classList.toggle("selected", tr.dataset.restart === String(restart));
    });
  }
  filterSel.addEventListener("change", function () { filter = filterSel.value; page = 0; resort(); render(); });
  document.getElementById("page-prev").addEventListener("click", function () { page -= 1; render(); });
  document.getElementById("page-next").addEventListener("click", function () { page += 1; render(); });
  document.addEventListener("keydown", function (e) {
    if (e.target.tagName === "SELECT" || e.target.tagName === "INPUT") { return; }
    if (e.key === "ArrowRight") { show(current + 1); } else if (e.key === "ArrowLeft") { show(current - 1); }
  });
  resort(); render();
  window.graspjaxReport = {show: show, current: function () { return current; }};
})();
"""
