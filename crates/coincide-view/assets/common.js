// coincide view: helpers shared by the run and study pages (no libraries).

const SVG_NS = "http://www.w3.org/2000/svg";

/** An HTML element: el("td", {class: "num"}, "1.0", otherNode, ...). */
function el(tag, attrs, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (v === null || v === undefined || v === false) continue;
    if (k.startsWith("on")) e.addEventListener(k.slice(2), v);
    else e.setAttribute(k, v === true ? "" : String(v));
  }
  for (const c of children.flat()) {
    if (c === null || c === undefined) continue;
    e.append(c instanceof Node ? c : document.createTextNode(String(c)));
  }
  return e;
}

/** An SVG element. */
function sv(tag, attrs, ...children) {
  const e = document.createElementNS(SVG_NS, tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (v === null || v === undefined) continue;
    e.setAttribute(k, String(v));
  }
  for (const c of children.flat()) {
    if (c === null || c === undefined) continue;
    e.append(c instanceof Node ? c : document.createTextNode(String(c)));
  }
  return e;
}

/** A number with `digits` decimals, or a dash where there is none. */
function fmt(v, digits = 3) {
  if (v === null || v === undefined || !Number.isFinite(v)) return "—";
  return v.toFixed(digits);
}

/** A signed number. */
function sfmt(v, digits = 3) {
  if (v === null || v === undefined || !Number.isFinite(v)) return "—";
  return (v >= 0 ? "+" : "") + v.toFixed(digits);
}

/** The page's data (the JSON element the generator wrote). */
function pageData() {
  return JSON.parse(document.getElementById("view-data").textContent);
}

/** About `n` round tick values covering [lo, hi]. */
function niceTicks(lo, hi, n = 6, integer = false) {
  if (!(hi > lo)) { hi = lo + 1; lo = lo - 1; }
  // A range wider than a double holds (±1e308): its ends and zero.
  if (!Number.isFinite(hi - lo)) return [lo, 0, hi];
  let step = Math.pow(10, Math.floor(Math.log10((hi - lo) / n)));
  for (const m of [1, 2, 5, 10]) {
    if ((hi - lo) / (step * m) <= n) { step *= m; break; }
  }
  if (integer) step = Math.max(1, Math.round(step));
  const ticks = [];
  for (let t = Math.ceil(lo / step) * step; t <= hi + step * 1e-9 && ticks.length < 100; t += step) {
    ticks.push(Math.abs(t) < step * 1e-9 ? 0 : t);
  }
  return ticks;
}

function tickText(t) {
  const a = Math.abs(t);
  if (a !== 0 && (a >= 1e6 || a < 1e-3)) return t.toExponential(1);
  return String(Number(t.toPrecision(6)));
}

/** The finite range of values, widened a little (and around a single value). */
function extent(values, pad = 0.05) {
  let lo = Infinity, hi = -Infinity;
  for (const v of values) {
    if (Number.isFinite(v)) { lo = Math.min(lo, v); hi = Math.max(hi, v); }
  }
  if (!Number.isFinite(lo)) return [0, 1];
  if (hi - lo < 1e-12 * Math.max(1, Math.abs(lo))) {
    const w = Math.max(0.5, Math.abs(lo) * 0.05);
    return [Math.max(-Number.MAX_VALUE, lo - w), Math.min(Number.MAX_VALUE, hi + w)];
  }
  // Halves first, so that a range as wide as a double holds (±1e308) stays finite.
  const p = (hi / 2 - lo / 2) * (2 * pad);
  const big = Number.MAX_VALUE;
  return [Math.max(-big, lo - p), Math.min(big, hi + p)];
}

/** A map from [a0, a1] onto [b0, b1], finite for any finite values (a range as wide as a
 * double holds, too). */
function scale(a0, a1, b0, b1) {
  const half = a1 / 2 - a0 / 2;
  return (v) => b0 + ((v / 2 - a0 / 2) / half) * (b1 - b0);
}

/**
 * A plot of lines against x, as SVG. spec: {id, title, xLabel, yLabel, series: [{name,
 * points: [[x, y|null], ...], color, dash, step, markers, width}], hlines: [{y, label,
 * color, dash}], vlines: [{x, label, color, dash}], xDomain, yDomain, integerY, height,
 * scatter}. Returns {node, setCursor(x), onPick(fn)}.
 */
function linePlot(spec) {
  const W = 640, H = spec.height || 240;
  const m = { l: 62, r: 14, t: spec.title ? 24 : 10, b: 40 };
  const xs = [], ys = [];
  for (const s of spec.series) for (const [x, y] of s.points) { xs.push(x); if (y !== null) ys.push(y); }
  for (const h of spec.hlines || []) ys.push(h.y);
  for (const v of spec.vlines || []) xs.push(v.x);
  const [x0, x1] = spec.xDomain || extent(xs, 0.02);
  const [y0, y1] = spec.yDomain || extent(ys, 0.08);
  const X = scale(x0, x1, m.l, W - m.r);
  const Y = scale(y0, y1, H - m.b, m.t);
  const svg = sv("svg", { viewBox: `0 0 ${W} ${H}`, role: "img", id: spec.id || null, "data-plot": "line" });
  svg.append(sv("title", {}, spec.title || spec.yLabel || "plot"));
  const grid = sv("g", {});
  for (const t of niceTicks(y0, y1, 5, spec.integerY)) {
    grid.append(sv("line", { class: "gridline", x1: m.l, x2: W - m.r, y1: Y(t), y2: Y(t) }));
    grid.append(sv("text", { class: "tick", x: m.l - 6, y: Y(t) + 4, "text-anchor": "end" }, tickText(t)));
  }
  for (const t of niceTicks(x0, x1, 8, spec.integerX)) {
    grid.append(sv("line", { class: "gridline", y1: m.t, y2: H - m.b, x1: X(t), x2: X(t) }));
    grid.append(sv("text", { class: "tick", x: X(t), y: H - m.b + 15, "text-anchor": "middle" }, tickText(t)));
  }
  svg.append(grid);
  svg.append(sv("rect", { class: "axis", x: m.l, y: m.t, width: W - m.l - m.r, height: H - m.t - m.b }));
  if (spec.title) svg.append(sv("text", { class: "plot-title", x: m.l, y: 16 }, spec.title));
  svg.append(sv("text", { class: "axis-label", x: (m.l + W - m.r) / 2, y: H - 6, "text-anchor": "middle" }, spec.xLabel || ""));
  svg.append(sv("text", { class: "axis-label", x: 12, y: (m.t + H - m.b) / 2, "text-anchor": "middle",
    transform: `rotate(-90 12 ${(m.t + H - m.b) / 2})` }, spec.yLabel || ""));
  const clipId = "clip-" + Math.random().toString(36).slice(2);
  svg.append(sv("clipPath", { id: clipId }, sv("rect", { x: m.l, y: m.t, width: W - m.l - m.r, height: H - m.t - m.b })));
  const body = sv("g", { "clip-path": `url(#${clipId})` });
  for (const h of spec.hlines || []) {
    body.append(sv("line", { x1: m.l, x2: W - m.r, y1: Y(h.y), y2: Y(h.y), stroke: h.color || "#777",
      "stroke-width": 1.5, "stroke-dasharray": h.dash ? "6 4" : null, "data-ref": h.label }));
    body.append(sv("text", { class: "tick", x: W - m.r - 4, y: Y(h.y) + (h.below ? 12 : -4), "text-anchor": "end", fill: h.color || "#777" }, h.label));
  }
  for (const v of spec.vlines || []) {
    body.append(sv("line", { x1: X(v.x), x2: X(v.x), y1: m.t, y2: H - m.b, stroke: v.color || "#777",
      "stroke-width": v.width || 1.5, "stroke-dasharray": v.dash ? "6 4" : null, "data-ref": v.label }));
  }
  for (const s of spec.series) {
    const color = s.color || "#1f77b4";
    if (spec.scatter || s.markers) {
      const g = sv("g", { "data-series": s.name });
      for (const [x, y] of s.points) {
        if (y === null || !Number.isFinite(y)) continue;
        g.append(sv("circle", { cx: X(x), cy: Y(y), r: 3.5, fill: color }));
      }
      body.append(g);
      if (spec.scatter) continue;
    }
    // Split at gaps; a step series holds each value until the next x.
    let d = "", pen = false, last = null;
    for (const [x, y] of s.points) {
      if (y === null || !Number.isFinite(y)) { pen = false; last = null; continue; }
      if (!pen) { d += `M${X(x).toFixed(1)},${Y(y).toFixed(1)}`; pen = true; }
      else if (s.step && last !== null) d += `H${X(x).toFixed(1)}V${Y(y).toFixed(1)}`;
      else d += `L${X(x).toFixed(1)},${Y(y).toFixed(1)}`;
      last = y;
    }
    // A value alone between gaps is a marker, or it would not show.
    const alone = s.points.filter((p, i, a) => p[1] !== null && Number.isFinite(p[1])
      && !(i > 0 && a[i - 1][1] !== null && Number.isFinite(a[i - 1][1]))
      && !(i + 1 < a.length && a[i + 1][1] !== null && Number.isFinite(a[i + 1][1])));
    if (!s.markers) for (const [x, y] of alone) body.append(sv("circle", { cx: X(x), cy: Y(y), r: 3, fill: color }));
    body.append(sv("path", { d, fill: "none", stroke: color, "stroke-width": s.width || 2,
      "stroke-dasharray": s.dash ? "6 4" : null, "data-series": s.name,
      "data-points": s.points.filter((p) => p[1] !== null).length }));
  }
  svg.append(body);
  const cursor = sv("line", { class: "cursor", x1: 0, x2: 0, y1: m.t, y2: H - m.b, stroke: "#000",
    "stroke-width": 1, "stroke-dasharray": "2 3", visibility: "hidden" });
  svg.append(cursor);
  const handlers = [];
  svg.addEventListener("click", (ev) => {
    const r = svg.getBoundingClientRect();
    const px = ((ev.clientX - r.left) / r.width) * W;
    const t = (px - m.l) / (W - m.l - m.r);
    const x = (1 - t) * x0 + t * x1;
    for (const h of handlers) h(x);
  });
  const legend = el("ul", { class: "legend" },
    spec.series.map((s) => el("li", {}, el("span", { class: "key" + (s.dash ? " dash" : "") + (spec.scatter ? " dot" : ""),
      style: spec.scatter ? `background:${s.color}` : `border-color:${s.color}` }), s.name)),
    (spec.hlines || []).concat(spec.vlines || []).filter((h) => h.legend).map((h) =>
      el("li", {}, el("span", { class: "key" + (h.dash ? " dash" : ""), style: `border-color:${h.color}` }), h.legend)));
  const node = el("div", { class: "plot" }, svg, legend);
  return {
    node,
    svg,
    setCursor(x) {
      if (x === null || !Number.isFinite(x)) { cursor.setAttribute("visibility", "hidden"); return; }
      cursor.setAttribute("x1", X(x)); cursor.setAttribute("x2", X(x));
      cursor.setAttribute("visibility", "visible");
    },
    onPick(fn) { handlers.push(fn); svg.style.cursor = "crosshair"; },
  };
}

/**
 * A histogram (coincide_plot::Histogram: edges, counts, n, mean, std) as SVG bars on a
 * whole-number count axis, zero and the mean ± σ marked.
 */
function histogramPlot(h, color = "#1f77b4") {
  const W = 640, H = 280;
  const m = { l: 52, r: 14, t: 26, b: 42 };
  const lo = h.edges[0], hi = h.edges[h.edges.length - 1];
  const marks = [0, h.mean - h.std, h.mean + h.std];
  let [x0, x1] = [Math.min(lo, ...marks), Math.max(hi, ...marks)];
  const pad = (x1 - x0) * 0.03;
  x0 -= pad; x1 += pad;
  const top = Math.max(...h.counts) + 1 + Math.floor(Math.max(...h.counts) / 4);
  const X = (x) => m.l + ((x - x0) / (x1 - x0)) * (W - m.l - m.r);
  const Y = (c) => H - m.b - (c / top) * (H - m.t - m.b);
  const svg = sv("svg", { viewBox: `0 0 ${W} ${H}`, role: "img", id: "hist-" + h.id, "data-plot": "histogram" });
  svg.append(sv("title", {}, h.title));
  for (const t of niceTicks(0, top, 6, true)) {
    svg.append(sv("line", { class: "gridline", x1: m.l, x2: W - m.r, y1: Y(t), y2: Y(t) }));
    svg.append(sv("text", { class: "tick", x: m.l - 6, y: Y(t) + 4, "text-anchor": "end" }, String(t)));
  }
  for (const t of niceTicks(x0, x1, 8)) {
    svg.append(sv("text", { class: "tick", x: X(t), y: H - m.b + 15, "text-anchor": "middle" }, tickText(t)));
    svg.append(sv("line", { class: "axis", x1: X(t), x2: X(t), y1: H - m.b, y2: H - m.b + 4 }));
  }
  h.counts.forEach((c, i) => {
    const bar = sv("rect", { class: "bar", x: X(h.edges[i]), width: Math.max(0.5, X(h.edges[i + 1]) - X(h.edges[i])),
      y: Y(c), height: Y(0) - Y(c), fill: color, "fill-opacity": 0.75, stroke: "#fff", "data-count": c });
    bar.append(sv("title", {}, `${tickText(h.edges[i])} to ${tickText(h.edges[i + 1])}: ${c} run${c === 1 ? "" : "s"}`));
    svg.append(bar);
  });
  svg.append(sv("rect", { class: "axis", x: m.l, y: m.t, width: W - m.l - m.r, height: H - m.t - m.b }));
  const vline = (x, stroke, width, dash, name) =>
    sv("line", { x1: X(x), x2: X(x), y1: m.t, y2: H - m.b, stroke, "stroke-width": width, "stroke-dasharray": dash, "data-ref": name });
  svg.append(vline(0, "#000", 2, null, "zero"));
  svg.append(vline(h.mean, "#d62728", 2, null, "mean"));
  svg.append(vline(h.mean - h.std, "#d62728", 1.2, "6 4", "mean-sigma"));
  svg.append(vline(h.mean + h.std, "#d62728", 1.2, "6 4", "mean+sigma"));
  svg.append(sv("text", { class: "plot-title", x: m.l, y: 16 }, h.title));
  svg.append(sv("text", { class: "axis-label", x: (m.l + W - m.r) / 2, y: H - 6, "text-anchor": "middle" }, h.x_label));
  svg.append(sv("text", { class: "axis-label", x: 12, y: (m.t + H - m.b) / 2, "text-anchor": "middle",
    transform: `rotate(-90 12 ${(m.t + H - m.b) / 2})` }, "runs"));
  const width = h.edges.length > 1 ? h.edges[1] - h.edges[0] : 0;
  const legend = el("ul", { class: "legend" },
    el("li", {}, el("span", { class: "key box", style: `background:${color};opacity:0.75` }), `runs per bin (${tickText(width)} wide), ${h.n} runs`),
    el("li", {}, el("span", { class: "key", style: "border-color:#000" }), "zero"),
    el("li", {}, el("span", { class: "key", style: "border-color:#d62728" }), `mean ${sfmt(h.mean, 3)}`),
    el("li", {}, el("span", { class: "key dash", style: "border-color:#d62728" }), `mean ± σ (σ = ${fmt(h.std, 3)})`));
  return el("figure", { class: "histogram" }, svg, legend);
}

/** A table from a header row and rows of cells (strings, numbers or nodes). */
function table(head, rows, attrs) {
  return el("table", attrs || {},
    el("thead", {}, el("tr", {}, head.map((h) => (h instanceof Node ? h : el("th", {}, h))))),
    el("tbody", {}, rows));
}

/** A <details> holding pretty JSON. */
function jsonDetails(name, value, open = false) {
  return el("details", { open }, el("summary", {}, name), el("pre", {}, JSON.stringify(value, null, 2)));
}

/** A <details> holding a recorded text as written: pretty where it is JSON. */
function textDetails(name, text, open = false) {
  let shown = text.trim() === "" ? "— (empty)" : text;
  try {
    shown = JSON.stringify(JSON.parse(text), null, 2);
  } catch (_) {
    // Not JSON: the text itself.
  }
  return el("details", { open }, el("summary", {}, name), el("pre", {}, shown));
}

/** Shows a script error on the page itself, so that a broken page says so. */
window.addEventListener("error", (ev) => {
  const app = document.getElementById("app");
  if (app) app.prepend(el("p", { class: "warning" }, "This page failed to draw: " + ev.message));
});
