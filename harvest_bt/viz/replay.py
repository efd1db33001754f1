"""A self-contained HTML replay of a recorded run: step through the ticks and see the tree's state.

One file, no network: inline CSS and vanilla JS, the tree structure and tick records embedded as
JSON in ``<script type="application/json" id="replay-data">``, and optionally the Graphviz SVG of the
tree inline (its ``<g id="n<k>">`` nodes are recoloured per tick). The page shows, for the selected
tick, every node's status (graph and/or indented tree), the blackboard as it stood then (latest
value per key up to that tick, with its writer; keys written in this tick highlighted), that tick's
activity and the feedback messages. It renders one tick at a time and looks values up by binary
search, so runs of thousands of ticks stay responsive.
"""

from __future__ import annotations

import html
import json
import re
from pathlib import Path
from typing import Any

from harvest_bt.outputs import write_atomic

_CSS = """
:root { --ok:#9be39b; --fail:#f4a3a3; --run:#9cc3f5; --inv:#e0e0e0; --line:#d0d0d0; }
* { box-sizing: border-box; }
body { margin: 0; font: 13px/1.4 system-ui, sans-serif; color: #222; background: #fafafa; }
header { display: flex; gap: 1.5em; align-items: baseline; padding: .6em 1em; background: #263238; color: #fff; }
header h1 { font-size: 16px; margin: 0; font-weight: 600; }
header .info { font-family: ui-monospace, monospace; }
.controls { display: flex; gap: .5em; align-items: center; padding: .5em 1em; border-bottom: 1px solid var(--line);
  background: #fff; position: sticky; top: 0; z-index: 2; }
.controls button { min-width: 2.4em; padding: .2em .5em; font-size: 14px; cursor: pointer; }
.controls input[type=range] { flex: 1; }
main { display: grid; grid-template-columns: minmax(0, 3fr) minmax(280px, 2fr); gap: 1em; padding: 1em; }
section { background: #fff; border: 1px solid var(--line); border-radius: 4px; padding: .5em .8em; margin-bottom: 1em; }
h2 { font-size: 13px; margin: .2em 0 .5em; text-transform: uppercase; letter-spacing: .05em; color: #555; }
.legend { float: right; font-size: 11px; }
.tabs button { margin-right: .3em; cursor: pointer; }
.tabs button.active { font-weight: 600; }
#svg-wrap { overflow: auto; max-height: 80vh; }
#svg-wrap svg { max-width: 100%; height: auto; }
#svg-wrap g.node { cursor: pointer; }
#tree-view { font-family: ui-monospace, monospace; white-space: nowrap; overflow: auto; max-height: 80vh; }
.tv-row { padding: 1px 4px; border-left: 4px solid transparent; cursor: pointer; }
.tv-row .meta { color: #666; }
.tv-row.selected { outline: 1px solid #333; }
.s-SUCCESS { background: var(--ok); } .s-FAILURE { background: var(--fail); }
.s-RUNNING { background: var(--run); } .s-INVALID { background: transparent; color: #777; }
.badge { display: inline-block; padding: 0 .4em; border-radius: 3px; }
table { border-collapse: collapse; width: 100%; font-family: ui-monospace, monospace; font-size: 12px; }
td, th { text-align: left; vertical-align: top; padding: 2px 4px; border-bottom: 1px solid #eee; }
td.value { word-break: break-word; overflow-wrap: anywhere; min-width: 12em; max-width: 28em;
           font-family: monospace; font-size: 11px; }
td.writer { white-space: nowrap; }
tr.fresh { background: #fff3b0; }
.muted { color: #888; }
ul.plain { list-style: none; padding: 0; margin: 0; font-family: ui-monospace, monospace; font-size: 12px; }
ul.plain li { padding: 1px 0; border-bottom: 1px solid #f0f0f0; word-break: break-all; }
"""

_JS = r"""
"use strict";
(function () {
  const data = JSON.parse(document.getElementById("replay-data").textContent);
  const records = data.records;
  const MODIFY = new Set(["INITIALISED", "WRITE", "UNSET"]);
  const GLYPH = { Sequence: "→", Selector: "?", Parallel: "⇉" };
  const el = (id) => document.getElementById(id);
  const make = (tag, cls, text) => {
    const e = document.createElement(tag);
    if (cls) e.className = cls;
    if (text !== undefined) e.textContent = text;
    return e;
  };
  const show = (v) => {
    const s = typeof v === "string" ? v : JSON.stringify(v);
    return s.length > 300 ? s.slice(0, 299) + "…" : s;
  };

  // Flatten the structure (pre-order, same ids as the SVG) and build the tree view once.
  const nodes = [];
  (function flatten(n, depth) {
    nodes.push({ id: n.id, path: n.path, name: n.name, type: n.type, kind: n.kind,
                 params: n.params, subtree: n.subtree, depth: depth });
    n.children.forEach((c) => flatten(c, depth + 1));
  })(data.structure, 0);

  const treeView = el("tree-view");
  nodes.forEach((n) => {
    const row = make("div", "tv-row");
    row.style.paddingLeft = (4 + 18 * n.depth) + "px";
    const glyph = GLYPH[n.type] || (n.kind === "decorator" ? "◇" : n.kind === "leaf" ? "•" : "▪");
    row.appendChild(make("span", "", glyph + " " + n.name));
    let meta = n.type !== n.name ? " " + n.type : "";
    if (n.subtree) meta += " ⇢ subtree '" + n.subtree + "'";
    row.appendChild(make("span", "meta", meta));
    row.addEventListener("click", () => select(n));
    treeView.appendChild(row);
    n.row = row;
  });

  // SVG node shapes, recoloured per tick.
  const FILL = { SUCCESS: "#9be39b", FAILURE: "#f4a3a3", RUNNING: "#9cc3f5", INVALID: "#e0e0e0" };
  const svgWrap = el("svg-wrap");
  nodes.forEach((n) => {
    const g = svgWrap ? svgWrap.querySelector("g[id='" + n.id + "']") : null;
    n.shapes = g ? Array.from(g.querySelectorAll("polygon, ellipse, path")) : [];
    if (g) g.addEventListener("click", () => select(n));
  });

  // Blackboard history: key -> [{i, op, value, by}] in tick order, looked up by binary search.
  const history = new Map();
  records.forEach((r, i) => (r.activity || []).forEach((a) => {
    if (!MODIFY.has(a.op)) return;
    if (!history.has(a.key)) history.set(a.key, []);
    history.get(a.key).push({ i: i, op: a.op, value: a.value, by: a.by });
  }));
  const keys = Array.from(history.keys()).sort();
  const latest = (entries, i) => {
    let lo = 0, hi = entries.length - 1, found = null;
    while (lo <= hi) {
      const mid = (lo + hi) >> 1;
      if (entries[mid].i <= i) { found = entries[mid]; lo = mid + 1; } else { hi = mid - 1; }
    }
    return found;
  };

  const slider = el("slider");
  let current = 0, timer = null, selected = null;
  slider.max = Math.max(records.length - 1, 0);

  function statusOf(r, path) { return (r && r.status[path]) || "INVALID"; }

  function renderBlackboard(i) {
    const body = el("bb-body");
    body.replaceChildren();
    keys.forEach((key) => {
      const e = latest(history.get(key), i);
      if (!e || e.op === "UNSET") return;
      const tr = make("tr", e.i === i ? "fresh" : "");
      tr.appendChild(make("td", "", key));
      tr.appendChild(make("td", "value", show(e.value)));
      const writer = make("td", "muted writer", e.by.split("/").slice(-2).join("/") + " @" + records[e.i].tick);
      writer.title = e.by;
      tr.appendChild(writer);
      body.appendChild(tr);
    });
    if (!body.children.length) {
      const tr = make("tr"); tr.appendChild(make("td", "muted", "(empty)")); body.appendChild(tr);
    }
  }

  function renderList(id, items) {
    const list = el(id);
    list.replaceChildren();
    items.forEach((text) => list.appendChild(make("li", "", text)));
    if (!items.length) list.appendChild(make("li", "muted", "(none)"));
  }

  function renderDetails() {
    const box = el("details");
    if (!selected) { box.textContent = "Click a node to see its details."; return; }
    const r = records[current];
    const counts = selected.counts;
    const lines = [
      "path: " + selected.path, "type: " + selected.type + " (" + selected.kind + ")",
      "params: " + JSON.stringify(selected.params),
      "status now: " + statusOf(r, selected.path),
      "feedback: " + ((r && r.feedback[selected.path]) || "—"),
      "ticks per status: " + Object.keys(counts).sort().map((k) => k + " " + counts[k]).join(" · "),
    ];
    if (selected.subtree) lines.splice(2, 0, "subtree: " + selected.subtree);
    box.replaceChildren(...lines.map((t) => make("div", "", t)));
  }

  function select(n) {
    if (selected) selected.row.classList.remove("selected");
    selected = n;
    if (!n.counts) {
      n.counts = {};
      records.forEach((rec) => { const s = statusOf(rec, n.path); n.counts[s] = (n.counts[s] || 0) + 1; });
    }
    n.row.classList.add("selected");
    renderDetails();
  }

  function render() {
    const r = records[current];
    slider.value = current;
    if (!r) { el("info").textContent = "no ticks recorded"; return; }
    const t = typeof r.t === "number" ? r.t.toFixed(3) : r.t;
    el("info").textContent = "tick " + r.tick + "  (" + (current + 1) + "/" + records.length + ")  t = " +
      t + " s  root: " + r.root;
    nodes.forEach((n) => {
      const s = statusOf(r, n.path);
      n.row.className = "tv-row s-" + s + (n === selected ? " selected" : "");
      n.shapes.forEach((shape) => shape.setAttribute("fill", FILL[s] || FILL.INVALID));
    });
    renderBlackboard(current);
    renderList("activity", (r.activity || []).map((a) => a.op + " " + a.key + " by " + a.by + " = " + show(a.value)));
    renderList("feedback", Object.keys(r.feedback || {}).map((p) => p + ": " + r.feedback[p]));
    renderDetails();
  }

  function go(i) {
    current = Math.min(Math.max(i, 0), Math.max(records.length - 1, 0));
    render();
  }

  function play(on) {
    if (timer) { clearInterval(timer); timer = null; }
    if (on && records.length) {
      if (current >= records.length - 1) go(0);
      timer = setInterval(() => {
        if (current >= records.length - 1) { play(false); return; }
        go(current + 1);
      }, 1000 / Number(el("speed").value));
    }
    el("play").textContent = timer ? "⏸" : "▶";
  }

  el("first").addEventListener("click", () => go(0));
  el("prev").addEventListener("click", () => go(current - 1));
  el("next").addEventListener("click", () => go(current + 1));
  el("last").addEventListener("click", () => go(records.length - 1));
  el("play").addEventListener("click", () => play(!timer));
  el("speed").addEventListener("change", () => { if (timer) play(true); });
  slider.addEventListener("input", () => go(Number(slider.value)));
  document.addEventListener("keydown", (e) => {
    if (e.target === slider || e.target.tagName === "SELECT") return;
    const step = e.shiftKey ? 10 : 1;
    if (e.key === "ArrowLeft") go(current - step);
    else if (e.key === "ArrowRight") go(current + step);
    else if (e.key === "Home") go(0);
    else if (e.key === "End") go(records.length - 1);
    else if (e.key === " ") play(!timer);
    else return;
    e.preventDefault();
  });

  const tabs = document.querySelectorAll(".tabs button");
  tabs.forEach((b) => b.addEventListener("click", () => {
    tabs.forEach((o) => o.classList.toggle("active", o === b));
    el("svg-wrap").hidden = b.dataset.view !== "graph";
    treeView.hidden = b.dataset.view !== "tree";
  }));

  const linked = /^#tick=(-?\d+)$/.exec(location.hash);  // replay.html#tick=120 opens that tick
  go(linked ? Math.max(records.findIndex((r) => String(r.tick) === linked[1]), 0) : 0);
})();
"""

_PAGE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>@TITLE@</title>
<style>@CSS@</style>
</head>
<body>
<header><h1>@TITLE@</h1><span class="info" id="info"></span></header>
<div class="controls">
  <button id="first" title="first tick (Home)">« first</button>
  <button id="prev" title="previous tick (←, shift: 10)">‹ prev</button>
  <button id="play" title="play / pause (space)">▶</button>
  <button id="next" title="next tick (→, shift: 10)">next ›</button>
  <button id="last" title="last tick (End)">last »</button>
  <input type="range" id="slider" min="0" max="0" value="0" aria-label="tick">
  <label>ticks/s <select id="speed"><option>1</option><option>2</option><option selected>5</option>
    <option>10</option><option>25</option><option>50</option></select></label>
</div>
<main>
  <div>
    <section>
      <h2>Tree</h2>
      <div class="legend"><span class="badge s-SUCCESS">SUCCESS</span> <span class="badge s-FAILURE">FAILURE</span>
        <span class="badge s-RUNNING">RUNNING</span> <span class="badge s-INVALID">INVALID</span></div>
      @TABS@
      @SVG@
      <div id="tree-view"@TREE_HIDDEN@></div>
    </section>
  </div>
  <div>
    <section><h2>Node</h2><div id="details"></div></section>
    <section><h2>Blackboard</h2>
      <table><thead><tr><th>key</th><th>value</th><th>written by @ tick</th></tr></thead>
      <tbody id="bb-body"></tbody></table></section>
    <section><h2>Activity this tick</h2><ul class="plain" id="activity"></ul></section>
    <section><h2>Feedback</h2><ul class="plain" id="feedback"></ul></section>
  </div>
</main>
<script type="application/json" id="replay-data">@DATA@</script>
<script>@JS@</script>
</body>
</html>
"""

_TABS = ('<div class="tabs"><button class="active" data-view="graph">graph</button>'
         '<button data-view="tree">tree</button></div>')


def _inline_svg(svg: str) -> str:
    """The ``<svg>`` element of a Graphviz SVG document, without its XML prolog and DOCTYPE."""
    start = svg.find("<svg")
    if start < 0:
        raise ValueError("svg: no <svg> element found")
    return re.sub(r"<!--.*?-->", "", svg[start:], flags=re.DOTALL)


def _json_for_script(payload: Any) -> str:
    """JSON safe inside a ``<script>`` element: every ``<`` escaped, so no ``</script>`` or ``<!--``."""
    return json.dumps(payload, ensure_ascii=False, allow_nan=False, separators=(",", ":")).replace("<", "\\u003c")


def write_replay_html(path: str | Path, structure: dict[str, Any], records: list[dict[str, Any]], title: str,
                      svg: str | None = None) -> None:
    """Write the replay page for ``records`` (from :class:`~harvest_bt.viz.recorder.TickRecorder`) to ``path``.

    ``structure`` is :func:`~harvest_bt.viz.recorder.tree_structure` of the same tree; ``svg``, if
    given, is ``render(to_dot(root), "svg")`` decoded, shown as the graph view next to the tree view.
    """
    parts = {
        "CSS": _CSS,
        "TABS": _TABS if svg else "",
        "SVG": f'<div id="svg-wrap">{_inline_svg(svg)}</div>' if svg else "",
        "TREE_HIDDEN": " hidden" if svg else "",
        "TITLE": html.escape(title),
        "JS": _JS,
        "DATA": _json_for_script({"title": title, "structure": structure, "records": records}),
    }
    page = re.sub(r"@([A-Z_]+)@", lambda m: parts[m.group(1)], _PAGE)  # one pass: inserted text stays as is
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    write_atomic(Path(path), page)
