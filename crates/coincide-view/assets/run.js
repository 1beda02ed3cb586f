// coincide view: the page of one recorded initialization (coincide_view::RunView).

const D = pageData();
const app = document.getElementById("app");
const TRUTH = "#1f77b4", ESTIMATE = "#e8730c", FIX = "#c2185b", JOINT_COLORS = ["#2ca02c", "#9467bd", "#8c564b"];
const JOINTS = ["waist", "shoulder", "elbow"];

// Every drawn moment of the run, in order: {req, truth, estimate}.
const frames = [];
D.requests.forEach((r, i) => {
  for (const f of r.frames) frames.push({ req: i, truth: f.truth, estimate: f.estimate });
});
const firstFrameOf = [];
frames.forEach((f, k) => { if (firstFrameOf[f.req] === undefined) firstFrameOf[f.req] = k; });
const lastFrameOf = [];
frames.forEach((f, k) => { lastFrameOf[f.req] = k; });
/** The drawn request nearest the recording's row `index` (a long recording's page draws
 * some of its rows). */
function posOf(index) {
  let lo = 0, hi = D.requests.length - 1;
  while (lo < hi) {
    const mid = (lo + hi) >> 1;
    if (D.requests[mid].index < index) lo = mid + 1; else hi = mid;
  }
  return lo;
}
/** The pose a frame draws: the truth where the rig knew it, else the estimate. */
const shown = (f) => (f ? f.truth || f.estimate : null);

// ---------------------------------------------------------------- header
const statusText = D.status === "ok" ? "finished" : D.status === "error" ? "stopped with an error" : "incomplete (the writer did not finish)";
app.append(
  el("h1", {}, "Initialization recorded in ", el("code", {}, D.file.path)),
  el("p", { class: "lead" },
    el("span", { class: "badge " + D.status }, D.status), " ",
    `${D.requests.length} requests on the ${D.rig} rig with the ${D.sensor} sensor, ${statusText}. `,
    D.has_truth ? "The rig knew the arm's true pose: blue is the truth, orange the engine's estimate (registers + the offsets it fixed)."
      : "The rig did not know the true pose (a robot): what is drawn is the engine's estimate (registers + the offsets it fixed)."),
  el("p", { class: "warning", hidden: !D.error }, "The run stopped: " + (D.error || "")),
  drawnNote(),
  el("p", { class: "note" }, "Yang & Siegel's initialization: the waist finds line A (the T's body edge), then cycles of step 1 (shoulder down until the sensor fires at height h), step 2 (elbow inward until the sensor releases at line B, the head's outer edge) and step 3 (a small back rotation) converge on a pose that does not depend on the start. Lengths in mm, angles in degrees; x is along the arm's plane from the waist axis, y the height above the work surface."),
);

/** What a long recording's page leaves out, where it leaves anything out. */
function drawnNote() {
  const d = D.drawn;
  if (d.requests === d.requests_total && d.fixes === d.fixes_total && d.cycles === d.cycles_total) return null;
  const n = (v) => v.toLocaleString("en-US");
  return el("p", { class: "warning", id: "drawn-note" },
    `This page draws ${n(d.requests)} of the recording's ${n(d.requests_total)} requests` +
    (d.fixes < d.fixes_total ? `, ${n(d.fixes)} of its ${n(d.fixes_total)} fixes` : "") +
    (d.cycles < d.cycles_total ? `, ${n(d.cycles)} of its ${n(d.cycles_total)} cycles` : "") +
    ": in each stretch of the run its first and last request, the extremes of each register, the signal and the face height, the first trigger change and the first found seek (so the plots keep their range and their edges, but not every step between). The full data is in the recording, ",
    el("code", {}, D.file.path), " (", el("code", {}, "coincide replay"), ", or any HDF5 reader).");
}

// ---------------------------------------------------------------- replay
if (D.replay) {
  const R = D.replay;
  const sec = el("section", { id: "replay" }, el("h2", {}, "Replay against the current engine"));
  sec.append(el("p", {},
    el("span", { class: "badge " + R.status }, R.status), " ",
    R.diverged_at === null
      ? `${R.matched} of ${R.recorded_requests} recorded requests asked again, the same (rotations within ${R.tolerance_deg}°). ${R.why}.`
      : `The current engine asked the same as the recording for ${R.matched} requests, then parted from it at request ${R.diverged_at}: ${R.why}.`));
  if (R.estimate_deg) {
    sec.append(el("p", {}, `The engine's estimate there: waist ${fmt(R.estimate_deg[0])}°, shoulder ${fmt(R.estimate_deg[1])}°, elbow ${fmt(R.estimate_deg[2])}°.`));
  }
  const rows = R.rows.map((r) => el("tr", { class: r.same ? null : "diverged", id: "replay-" + r.index,
    title: "show this request", style: "cursor:pointer", onclick: () => { if (D.requests.length > 0) setFrame(lastFrameOf[posOf(r.index)]); } },
    el("td", { class: "num" }, r.index), el("td", {}, r.recorded || "—"),
    el("td", {}, r.same ? "the same" : r.new || "—"), el("td", {}, r.same ? "✓" : "✗ differs")));
  sec.append(el("div", { class: "scroll" }, table(["#", "recorded request", "current engine's request", ""], rows, { id: "replay-table" })));
  app.append(sec);
}

// ---------------------------------------------------------------- top view
function topView() {
  const T = D.target;
  const pts = [];
  for (const r of D.requests) for (const f of r.frames) {
    if (f.truth) pts.push(f.truth.top);
    if (f.estimate) pts.push(f.estimate.top);
  }
  const box = (list, margin) => {
    const [x0, x1] = extent(list.map((p) => p[0]), 0);
    const [y0, y1] = extent(list.map((p) => p[1]), 0);
    return [x0 - margin, x1 + margin, y0 - margin, y1 + margin];
  };
  // Zoomed: the path with line B's stretch beside it; whole: the head, the waist axis
  // and the path (the body runs on out of the frame).
  const atLeast = (b, wMin, hMin) => {
    const [x0, x1, y0, y1] = b;
    const cx = (x0 + x1) / 2, cy = (y0 + y1) / 2;
    const w = Math.max(x1 - x0, wMin), h = Math.max(y1 - y0, hMin);
    return [cx - w / 2, cx + w / 2, cy - h / 2, cy + h / 2];
  };
  const zooms = {
    path: atLeast(box(pts.length ? pts : T.line_b, 12), 60, 40),
    whole: box(pts.concat(T.ink[0], T.line_b, [[0, 0]]), 15),
  };
  let zoom = "path";
  const svg = sv("svg", { id: "top-view", role: "img" });
  const now = sv("circle", { id: "top-now", r: 2.2, fill: "none", stroke: "#000", "stroke-width": 2, "vector-effect": "non-scaling-stroke", cx: 0, cy: 0 });
  const nowEst = sv("circle", { id: "top-now-estimate", r: 1.6, fill: "none", stroke: ESTIMATE, "stroke-width": 1.5, "vector-effect": "non-scaling-stroke", cx: 0, cy: 0 });
  const P = (p) => `${p[0].toFixed(3)},${(-p[1]).toFixed(3)}`;
  const NS = { "vector-effect": "non-scaling-stroke" };
  function build() {
    const [x0, x1, y0, y1] = zooms[zoom];
    const w = x1 - x0, h = y1 - y0;
    const u = w / 160; // one "point" of text and markers, in mm
    svg.setAttribute("viewBox", `${x0} ${-y1} ${w} ${h}`);
    svg.dataset.widthMm = w.toFixed(1);
    svg.replaceChildren(sv("title", {}, "The target from above, to scale (mm), with the sensor face's path"));
    const g10 = w > 120 ? 10 : w > 40 ? 5 : 1;
    const grid = sv("g", { stroke: "#e3e6ea", "stroke-width": 1 });
    for (let x = Math.ceil(x0 / g10) * g10; x <= x1; x += g10) grid.append(sv("line", { x1: x, x2: x, y1: -y1, y2: -y0, ...NS }));
    for (let y = Math.ceil(y0 / g10) * g10; y <= y1; y += g10) grid.append(sv("line", { y1: -y, y2: -y, x1: x0, x2: x1, ...NS }));
    svg.append(grid);
    for (const poly of T.ink) svg.append(sv("polygon", { class: "ink", points: poly.map(P).join(" "), fill: "#111" }));
    if (T.misplaced_ink) {
      for (const poly of T.misplaced_ink) svg.append(sv("polygon", { class: "misplaced", points: poly.map(P).join(" "),
        fill: "none", stroke: "#d62728", "stroke-width": 1.5, "stroke-dasharray": "5 3", ...NS }));
    }
    svg.append(sv("line", { x1: T.line_a[0][0], y1: -T.line_a[0][1], x2: T.line_a[1][0], y2: -T.line_a[1][1], stroke: "#2ca02c", "stroke-width": 1.5, "stroke-dasharray": "6 3", ...NS }));
    svg.append(sv("line", { x1: T.line_b[0][0], y1: -T.line_b[0][1], x2: T.line_b[1][0], y2: -T.line_b[1][1], stroke: "#2ca02c", "stroke-width": 2, ...NS }));
    const label = (p, text, anchor = "start", color = "#000") => sv("text", { x: p[0], y: -p[1], "font-size": 5 * u, "text-anchor": anchor, fill: color }, text);
    const clampX = (x) => Math.max(x0 + 2 * u, Math.min(x1 - 2 * u, x));
    const clampY = (y) => Math.max(y0 + 6 * u, Math.min(y1 - 6 * u, y));
    // Line A's label where it is in view; line B's beside it, low in the frame.
    const la = T.line_a[0], lz = T.line_a[1];
    const tA = Math.max(0, Math.min(1, (x1 - 4 * u - la[0]) / (lz[0] - la[0] || 1)));
    svg.append(label([clampX(la[0] + tA * (lz[0] - la[0])), clampY(la[1] + tA * (lz[1] - la[1]) + 2 * u)], "line A", "end", "#2ca02c"));
    svg.append(label([clampX(T.line_b[0][0] + 2 * u), clampY(y0 + 10 * u)], `line B (K = ${T.k_mm} mm)`, "start", "#2ca02c"));
    svg.append(label([x0 + 2 * u, y1 - 6 * u], `grid ${g10} mm`, "start", "#5c6370"));
    if (0 >= x0 && 0 <= x1 && 0 >= y0 && 0 <= y1) {
      svg.append(sv("circle", { cx: 0, cy: 0, r: 1.5 * u, fill: "none", stroke: "#333", "stroke-width": 1, ...NS }));
      svg.append(label([2 * u, 2 * u], "waist axis"));
    }
    const path = (key, color, dash, id) => {
      const p = [];
      for (const r of D.requests) for (const f of r.frames) if (f[key]) p.push(f[key].top);
      if (p.length === 0) return;
      svg.append(sv("polyline", { id, points: p.map(P).join(" "), fill: "none", stroke: color, "stroke-width": dash ? 1.5 : 2,
        "stroke-dasharray": dash ? "5 3" : null, "stroke-linejoin": "round", "data-points": p.length, ...NS }));
    };
    if (D.has_truth) path("estimate", ESTIMATE, true, "path-estimate");
    path(D.has_truth ? "truth" : "estimate", D.has_truth ? TRUTH : ESTIMATE, false, "path-shown");
    const ends = sv("g", { id: "request-ends" });
    D.requests.forEach((r, i) => {
      const p = r.truth || r.estimate;
      if (!p) return;
      const c = sv("circle", { cx: p.top[0], cy: -p.top[1], r: 1.3 * u, fill: "#fff", stroke: D.has_truth ? TRUTH : ESTIMATE, "stroke-width": 1.2, "data-index": i, ...NS });
      c.append(sv("title", {}, `request ${i}: ${r.phase_text}; ${r.text}`));
      c.addEventListener("click", () => setFrame(lastFrameOf[i]));
      c.style.cursor = "pointer";
      ends.append(c);
    });
    svg.append(ends);
    const fixes = sv("g", { id: "fixes" });
    // Labels of fixes at one place stack instead of overlapping.
    const placed = [];
    for (const f of D.fixes) {
      const p = f.truth || f.estimate;
      if (!p) continue;
      const name = f.kind === "line A" ? "A" : f.kind === "step 1" ? `1·${f.cycle}` : f.kind === "step 2" ? `2·${f.cycle}` : "P";
      const [x, y] = [p.top[0], -p.top[1]];
      const r = 2.4 * u;
      const g = sv("g", { class: "fix", "data-kind": f.kind, "data-index": f.index });
      g.append(sv("path", { d: `M${x - r},${y}L${x},${y - r}L${x + r},${y}L${x},${y + r}Z`, fill: FIX, stroke: "#fff", "stroke-width": 1, ...NS }));
      const near = placed.filter((q) => Math.hypot(q[0] - x, q[1] - y) < 12 * u).length;
      placed.push([x, y]);
      g.append(sv("text", { x: x + r + u, y: y - r + near * 5 * u, "font-size": 4.5 * u, fill: FIX, "font-weight": "bold" }, name));
      g.append(sv("title", {}, `fix at request ${f.index}: ${f.kind}${f.cycle === null ? "" : " of cycle " + f.cycle}`));
      fixes.append(g);
    }
    svg.append(fixes);
    // A scale bar.
    const bar = [1, 2, 5, 10, 20, 50, 100].filter((b) => b <= w / 4).pop() || 1;
    const sb = [x1 - bar - 4 * u, y0 + 4 * u];
    svg.append(sv("line", { x1: sb[0], x2: sb[0] + bar, y1: -sb[1], y2: -sb[1], stroke: "#000", "stroke-width": 3, ...NS }));
    svg.append(label([sb[0], sb[1] + 2 * u], `${bar} mm`));
    now.setAttribute("r", 2.6 * u); nowEst.setAttribute("r", 1.9 * u);
    svg.append(now, nowEst);
    if (actual) svg.style.width = `${w.toFixed(1)}mm`;
  }
  let actual = false;
  const sizeButton = el("button", { id: "actual-size", onclick: () => {
    actual = !actual;
    svg.style.width = actual ? `${svg.dataset.widthMm}mm` : "";
    sizeButton.textContent = actual ? "fit to the panel" : "actual size (1:1 on a calibrated screen)";
  } }, "actual size (1:1 on a calibrated screen)");
  const zoomButton = el("button", { id: "zoom", onclick: () => {
    zoom = zoom === "path" ? "whole" : "path";
    zoomButton.textContent = zoom === "path" ? "show the whole head" : "zoom to the path";
    build();
  } }, "show the whole head");
  build();
  const fig = el("figure", { id: "top" },
    el("h3", {}, "The target from above, to scale"),
    el("div", { style: "overflow:auto" }, svg),
    el("div", { class: "controls" }, zoomButton, sizeButton),
    el("ul", { class: "legend" },
      el("li", {}, el("span", { class: "key box", style: "background:#111" }), "ink (" + T.name + ")"),
      T.misplaced_ink ? el("li", {}, el("span", { class: "key dash", style: "border-color:#d62728" }), `the rig's target, misplaced by e = ${T.misplace_e_mm} mm`) : null,
      el("li", {}, el("span", { class: "key", style: "border-color:#2ca02c" }), "lines A and B"),
      el("li", {}, el("span", { class: "key", style: `border-color:${D.has_truth ? TRUTH : ESTIMATE}` }), D.has_truth ? "sensor face centre, true path" : "sensor face centre, estimated path"),
      D.has_truth ? el("li", {}, el("span", { class: "key dash", style: `border-color:${ESTIMATE}` }), "the engine's estimate of it") : null,
      el("li", {}, el("span", { class: "key dot", style: `background:#fff;border:1px solid ${D.has_truth ? TRUTH : ESTIMATE}` }), "each request's end point"),
      el("li", {}, el("span", { class: "key dot", style: `background:${FIX}` }), "fixes: A = line A, 1·c = step 1 of cycle c, 2·c = step 2 of cycle c"),
      el("li", {}, el("span", { class: "key dot", style: "border:1px solid #000" }), "now")),
    el("figcaption", {}, `World x, y in mm, the waist axis at the origin; ${T.note}. The path is the centre of the sensor face's footprint. Click a point to go to its request.`));
  return { fig, now, nowEst };
}

// ---------------------------------------------------------------- arm in its plane
function armView() {
  const A = D.arm;
  const faces = frames.map((f) => shown(f)).filter(Boolean);
  const xsAll = faces.flatMap((p) => [p.elbow[0], p.wrist[0], 0]);
  const ysAll = faces.flatMap((p) => [p.elbow[1], p.wrist[1], A.h_mm, 0]);
  let [x0, x1] = extent(xsAll, 0.08);
  let [y0, y1] = extent(ysAll, 0.08);
  x0 = Math.min(x0, -40); y0 = Math.min(y0, -25);
  x1 = Math.max(x1, (D.line_b_radial_mm || D.target.k_mm) + 90);
  const w = x1 - x0, h = y1 - y0;
  const svg = sv("svg", { id: "arm-view", viewBox: `${x0} ${-y1} ${w} ${h}`, role: "img" });
  svg.append(sv("title", {}, "The arm in its plane (mm)"));
  svg.append(sv("rect", { x: x0, y: 0, width: w, height: -y0, fill: "#f1efe9" }));
  svg.append(sv("line", { x1: x0, x2: x1, y1: 0, y2: 0, stroke: "#555", "stroke-width": 1 }));
  svg.append(sv("text", { x: x0 + 4, y: 10, "font-size": 7, fill: "#555" }, "work surface"));
  const ink = sv("g", { id: "plane-ink" });
  svg.append(ink);
  if (D.trigger.height_mm !== null) {
    svg.append(sv("line", { x1: x0, x2: x1, y1: -D.trigger.height_mm, y2: -D.trigger.height_mm, stroke: "#2ca02c", "stroke-width": 0.6, "stroke-dasharray": "4 3" }));
    svg.append(sv("text", { x: x1 - 3, y: -D.trigger.height_mm - 2, "font-size": 6, "text-anchor": "end", fill: "#2ca02c" }, `trigger height h = ${fmt(D.trigger.height_mm, 1)} mm`));
  }
  if (D.line_b_radial_mm) {
    svg.append(sv("line", { x1: D.line_b_radial_mm, x2: D.line_b_radial_mm, y1: 0, y2: -35, stroke: "#2ca02c", "stroke-width": 0.6 }));
    svg.append(sv("text", { x: D.line_b_radial_mm + 2, y: -30, "font-size": 6, fill: "#2ca02c" }, `line B at K / cos δ = ${fmt(D.line_b_radial_mm, 2)}`));
  }
  if (D.fixed_point_mm) {
    svg.append(sv("circle", { cx: D.fixed_point_mm[0], cy: -D.fixed_point_mm[1], r: 2.2, fill: "none", stroke: FIX, "stroke-width": 0.8 }));
    svg.append(sv("text", { x: D.fixed_point_mm[0] - 4, y: -D.fixed_point_mm[1] + 9, "font-size": 6, fill: FIX, "text-anchor": "end" }, "fixed point W∞"));
  }
  // The base column and the shoulder axis.
  svg.append(sv("rect", { x: -14, y: -A.h_mm, width: 28, height: A.h_mm, fill: "#d9dde3", stroke: "#888", "stroke-width": 0.6 }));
  svg.append(sv("text", { x: -16, y: -A.h_mm / 2, "font-size": 6, "text-anchor": "end" }, `h = ${A.h_mm}`));
  const ghost = sv("g", { id: "arm-estimate", stroke: ESTIMATE, "stroke-width": 1.2, "stroke-dasharray": "4 3", fill: "none", visibility: "hidden" });
  const gl = [sv("line", {}), sv("line", {}), sv("line", {})];
  ghost.append(...gl);
  svg.append(ghost);
  const color = D.has_truth ? TRUTH : ESTIMATE;
  const l1 = sv("line", { id: "arm-l1", stroke: color, "stroke-width": 5, "stroke-linecap": "round" });
  const l2 = sv("line", { id: "arm-l2", stroke: color, "stroke-width": 4, "stroke-linecap": "round" });
  const l3 = sv("line", { id: "arm-l3", stroke: "#555", "stroke-width": 3 });
  const face = sv("rect", { id: "arm-face", width: 12, height: 3, fill: "#000" });
  const joints = [sv("circle", { r: 3.5, fill: "#fff", stroke: "#333" }), sv("circle", { r: 3, fill: "#fff", stroke: "#333" }), sv("circle", { r: 2.5, fill: "#333" })];
  const labels = [sv("text", { "font-size": 7 }, "L1"), sv("text", { "font-size": 7 }, "L2"), sv("text", { "font-size": 7 }, "L3"), sv("text", { "font-size": 7 }, "W")];
  const beam = sv("line", { id: "arm-beam", stroke: "#d62728", "stroke-width": 0.8, "stroke-dasharray": "1.5 1.5" });
  svg.append(beam, l1, l2, l3, face, ...joints, ...labels);
  const set = (line, a, b) => { line.setAttribute("x1", a[0]); line.setAttribute("y1", -a[1]); line.setAttribute("x2", b[0]); line.setAttribute("y2", -b[1]); };
  const sh = [0, A.h_mm];
  function draw(f) {
    const p = shown(f);
    if (!p) return;
    set(l1, sh, p.elbow); set(l2, p.elbow, p.wrist); set(l3, p.wrist, p.face);
    face.setAttribute("x", p.face[0] - 6); face.setAttribute("y", -p.face[1]);
    set(beam, p.face, [p.face[0], 0]);
    beam.setAttribute("stroke", D.requests[f.req].fired ? "#d62728" : "#bbb");
    [sh, p.elbow, p.wrist].forEach((q, k) => { joints[k].setAttribute("cx", q[0]); joints[k].setAttribute("cy", -q[1]); });
    const mid = (a, b, dx, dy) => [(a[0] + b[0]) / 2 + dx, -(a[1] + b[1]) / 2 + dy];
    [[sh, p.elbow], [p.elbow, p.wrist], [p.wrist, p.face]].forEach(([a, b], k) => {
      const [x, y] = mid(a, b, 5, 0); labels[k].setAttribute("x", x); labels[k].setAttribute("y", y);
    });
    labels[3].setAttribute("x", p.wrist[0] + 5); labels[3].setAttribute("y", -p.wrist[1] - 4);
    if (D.has_truth && f.estimate) {
      const e = f.estimate;
      set(gl[0], sh, e.elbow); set(gl[1], e.elbow, e.wrist); set(gl[2], e.wrist, e.face);
      ghost.setAttribute("visibility", "visible");
    } else ghost.setAttribute("visibility", "hidden");
    // The ink under the arm's plane now, along the surface.
    ink.replaceChildren();
    const az = (p.joints_deg[0] * Math.PI) / 180;
    let start = null;
    const step = 0.5;
    for (let r = 0; r <= x1 + step; r += step) {
      const dark = r <= x1 && inInk([r * Math.cos(az), r * Math.sin(az)]);
      if (dark && start === null) start = r;
      if (!dark && start !== null) {
        ink.append(sv("rect", { x: start, y: 0, width: r - start, height: 2.5, fill: "#111" }));
        start = null;
      }
    }
  }
  const fig = el("figure", { id: "arm" },
    el("h3", {}, "The arm in its plane"),
    svg,
    el("ul", { class: "legend" },
      el("li", {}, el("span", { class: "key", style: `border-color:${color}` }), D.has_truth ? "the arm's true pose (L1, L2; L3 down to the sensor face)" : "the arm as the engine estimates it"),
      D.has_truth ? el("li", {}, el("span", { class: "key dash", style: `border-color:${ESTIMATE}` }), "the engine's estimate") : null,
      el("li", {}, el("span", { class: "key box", style: "background:#111" }), "ink under the arm's plane"),
      el("li", {}, el("span", { class: "key dash", style: "border-color:#d62728" }), "sensor beam: red while fired")),
    el("figcaption", {}, `x: distance from the waist axis, y: height above the work surface (mm). L1 = ${A.l1_mm}, L2 = ${A.l2_mm}, L3 = ${A.l3_mm} mm; the hand is held vertical, so the sensor face is L3 below the wrist W.`));
  return { fig, draw };
}

/** Whether a world point is printed (inside any ink polygon). */
function inInk(p) {
  for (const poly of D.target.ink) {
    let inside = false;
    for (let i = 0, j = poly.length - 1; i < poly.length; j = i++) {
      const [xi, yi] = poly[i], [xj, yj] = poly[j];
      if ((yi > p[1]) !== (yj > p[1]) && p[0] < ((xj - xi) * (p[1] - yi)) / (yj - yi) + xi) inside = !inside;
    }
    if (inside) return true;
  }
  return false;
}

const topPanel = topView();
const arm = armView();
const readout = el("div", { class: "readout", id: "readout", "aria-live": "polite" });
const slider = el("input", { type: "range", id: "slider", min: 0, max: Math.max(0, frames.length - 1), value: Math.max(0, frames.length - 1), step: 1, "aria-label": "moment of the run" });
let playing = null;
const playButton = el("button", { id: "play", onclick: () => togglePlay() }, "▶ play");
const prevButton = el("button", { id: "prev", title: "previous request", onclick: () => gotoRequest(-1) }, "◀ request");
const nextButton = el("button", { id: "next", title: "next request", onclick: () => gotoRequest(+1) }, "request ▶");
const overview = el("section", { id: "overview" },
  el("h2", {}, "The run as it happened"),
  el("div", { class: "controls" }, playButton, prevButton, nextButton, slider),
  readout,
  el("div", { class: "grid two", style: "margin-top:10px" }, topPanel.fig, arm.fig));
app.append(overview);

// ---------------------------------------------------------------- time series
const plots = [];
// The series' x: the request index, or the time since the recording started.
let xByTime = false;
const xOf = (r) => (xByTime ? r.time_s : r.index);
function seriesGrid() {
  plots.length = 0;
  const idx = D.requests.map(xOf);
  const xl = xByTime ? "time since the recording started (s)" : "request";
  const ix = !xByTime;
  const grid = el("div", { class: "grid two", id: "series-grid" });
  JOINTS.forEach((name, k) => {
    const p = linePlot({ id: `plot-register-${name}`, title: `${name} register (deg)`, xLabel: xl, yLabel: "deg", integerX: ix, height: 200,
      series: [{ name: `${name} register, from the rig's register zero`, color: JOINT_COLORS[k], step: true, points: D.requests.map((r, i) => [idx[i], r.registers_deg[k]]) }] });
    plots.push(p); grid.append(p.node);
  });
  const faceSeries = [];
  if (D.has_truth) faceSeries.push({ name: "sensor face height, true", color: TRUTH, points: D.requests.map((r, i) => [idx[i], r.truth ? r.truth.face[1] : null]) });
  faceSeries.push({ name: "sensor face height, engine's estimate", color: ESTIMATE, dash: D.has_truth, points: D.requests.map((r, i) => [idx[i], r.estimate ? r.estimate.face[1] : null]) });
  const fh = linePlot({ id: "plot-face", title: "sensor face height above the surface (mm)", xLabel: xl, yLabel: "mm", integerX: ix, height: 200, series: faceSeries,
    hlines: D.trigger.height_mm === null ? [] : [{ y: D.trigger.height_mm, label: `h = ${fmt(D.trigger.height_mm, 1)} mm`, color: "#2ca02c", dash: true, legend: "trigger height h" }] });
  plots.push(fh); grid.append(fh.node);
  const hasSignal = D.requests.some((r) => r.signal_v !== null);
  if (hasSignal) {
    const hl = [];
    if (D.trigger.v_on !== null) hl.push({ y: D.trigger.v_on, label: `on ${fmt(D.trigger.v_on, 4)} V`, above: true, color: "#d62728", dash: true, legend: "threshold on: fires above" });
    if (D.trigger.v_off !== null) hl.push({ y: D.trigger.v_off, label: `off ${fmt(D.trigger.v_off, 4)} V`, below: true, color: "#9467bd", dash: true, legend: "threshold off: releases below" });
    const sp = linePlot({ id: "plot-signal", title: "analog signal (V)", xLabel: xl, yLabel: "V", integerX: ix, height: 200, hlines: hl,
      series: [{ name: "signal at the last pose the trigger ran on", color: "#17becf", markers: true, points: D.requests.map((r, i) => [idx[i], r.signal_v]) }] });
    plots.push(sp); grid.append(sp.node);
  } else {
    grid.append(el("figure", { id: "plot-signal-none" }, el("h3", {}, "analog signal"), el("p", { class: "note" }, `This recording has no analog signal: the ${D.sensor} sensor${D.rig === "live" ? " on the robot" : ""} reports only its trigger state.`)));
  }
  const fired = linePlot({ id: "plot-fired", title: "trigger output (1 = fired)", xLabel: xl, yLabel: "fired", integerX: ix, integerY: true, height: 160, yDomain: [-0.2, 1.2],
    series: [{ name: "fired", color: "#d62728", step: true, points: D.requests.map((r, i) => [idx[i], r.fired ? 1 : 0]) }] });
  plots.push(fired); grid.append(fired.node);
  // A click goes to the request nearest it.
  const nearest = (x) => D.requests.reduce((best, r, i) => (Math.abs(xOf(r) - x) < Math.abs(xOf(D.requests[best]) - x) ? i : best), 0);
  for (const p of plots) p.onPick((x) => setFrame(lastFrameOf[nearest(x)]));
  return grid;
}
function seriesSection() {
  const sec = el("section", { id: "series" });
  const heading = el("h2", {}, "Against the request index");
  let grid = seriesGrid();
  const toggle = el("button", { id: "x-axis", onclick: () => {
    xByTime = !xByTime;
    heading.textContent = xByTime ? "Against time" : "Against the request index";
    toggle.textContent = xByTime ? "plot against the request index" : "plot against time (s)";
    const g = seriesGrid();
    grid.replaceWith(g);
    grid = g;
    setFrame(Number(slider.value));
  } }, "plot against time (s)");
  sec.append(heading,
    el("div", { class: "controls" }, el("span", { class: "note" }, "One point per request: the value after it. The dotted line is the moment the slider shows; click a plot to go to a request."), toggle),
    grid);

  // Table 2-1 for this run.
  sec.append(el("h3", { id: "residuals" }, "Each cycle's step 2 against the fixed point (this run's Table 2-1)"));
  if (D.cycles.length === 0) {
    sec.append(el("p", { class: "note" }, "No step 2 was reached."));
  } else {
    const g = el("div", { class: "grid two" });
    const rp = linePlot({ id: "plot-residual", title: "W − fixed point after each step 2 (µm)", xLabel: "cycle", yLabel: "µm", integerX: true, height: 220,
      hlines: [{ y: 0, label: "0", color: "#000" }],
      series: [
        { name: "x (radial)", color: "#2ca02c", markers: true, points: D.cycles.map((c) => [c.cycle, c.residual_um ? c.residual_um[0] : null]) },
        { name: "y (height): the report's Y − Y∞", color: "#9467bd", markers: true, points: D.cycles.map((c) => [c.cycle, c.residual_um ? c.residual_um[1] : null]) }] });
    g.append(rp.node);
    const rows = D.cycles.map((c) => el("tr", {},
      el("td", { class: "num" }, c.cycle), el("td", { class: "num" }, c.index),
      el("td", { class: "num" }, c.truth_wrist_mm ? fmt(c.truth_wrist_mm[0], 4) : "—"), el("td", { class: "num" }, c.truth_wrist_mm ? fmt(c.truth_wrist_mm[1], 4) : "—"),
      el("td", { class: "num" }, c.estimate_wrist_mm ? fmt(c.estimate_wrist_mm[1], 4) : "—"),
      el("td", { class: "num" }, c.residual_um ? sfmt(c.residual_um[0], 2) : "—"), el("td", { class: "num" }, c.residual_um ? sfmt(c.residual_um[1], 2) : "—"),
      el("td", {}, c.residual_by || "—")));
    g.append(el("div", {}, table(["cycle", "request", "true W x (mm)", "true W y (mm)", "estimated W y (mm)", "residual x (µm)", "residual y (µm)", "by"], rows, { id: "cycle-table" }),
      el("p", { class: "note" }, D.fixed_point_mm ? `Fixed point W∞ = (${fmt(D.fixed_point_mm[0], 4)}, ${fmt(D.fixed_point_mm[1], 4)}) mm: the coincidence pose's wrist, on line B at K / cos δ, at the model's Y∞. The residual is W − W∞, by the truth where the rig knew it.` : "The run did not finish, so there is no fixed point to compare with.")));
    sec.append(g);
  }
  return sec;
}
app.append(seriesSection());

// ---------------------------------------------------------------- configuration, result, hashes
function configSection() {
  const sec = el("section", { id: "config" }, el("h2", {}, "Result, configuration and hashes"));
  const g = el("div", { class: "grid two" });
  g.append(el("div", {}, el("h3", {}, "Result"),
    table(["", ""], D.summary.map((s) => el("tr", {}, el("th", {}, s.label), el("td", {}, s.value))), { id: "summary-table" })));
  const rows = [
    ["file", D.file.path], ["file size", D.file.bytes === null ? "—" : `${D.file.bytes} bytes`],
    ["SHA-256 of the file", D.file.sha256 || "—"],
    ["SHA-256 of the events (canonical rows)", D.hashes.events_sha256],
    ["SHA-256 of the target descriptor", D.hashes.target_sha256],
    ["SHA-256 of the artwork the sensor saw", D.hashes.artwork_sha256 || "— (the ideal sensor sees no artwork)"],
    ["written by", `${D.software}, recording schema version ${D.schema_version}`],
    ["complete", D.complete ? "yes (the writer finished the file)" : "no (the writer died; what is here is every event up to its last flush)"],
    ["rig, sensor, seed", `${D.rig}, ${D.sensor}, seed ${D.seed}`],
    ["start estimate", `waist ${D.start_deg[0]}°, shoulder ${D.start_deg[1]}°, elbow ${D.start_deg[2]}°`],
    ["engine's estimate", D.estimate_complete ? "followed through every request (the recorded observations fed to the recorded engine)" : "followed only part of the way: the current engine asks other requests than the recording (see replay)"],
  ];
  g.append(el("div", {}, el("h3", {}, "Recording"),
    table(["", ""], rows.map(([k, v]) => el("tr", {}, el("th", {}, k), el("td", { class: k.startsWith("SHA") ? "hash" : null }, v))), { id: "hash-table" })));
  sec.append(g);
  sec.append(el("h3", {}, "Configuration as recorded (JSON)"));
  // Each text exactly as the recording holds it (pretty where it is JSON); the result's
  // texts are absent where the writer did not finish.
  for (const t of D.texts) sec.append(textDetails(t.name, t.text));
  if (!D.texts.some((t) => t.name === "summary")) {
    sec.append(el("details", {}, el("summary", {}, "outcome, summary"), el("p", {}, "— (the recording has no result: its writer did not finish)")));
  }
  return sec;
}
app.append(configSection());

// ---------------------------------------------------------------- every request
const requestRows = D.requests.map((r, i) => el("tr", { id: "request-" + i, class: D.fixes.some((f) => f.index === r.index) ? "fix" : null },
  el("td", { class: "num" }, r.index), el("td", { class: "num" }, fmt(r.time_s, 3)),
  el("td", {}, r.phase_text), el("td", {}, r.text),
  el("td", { class: "num" }, r.registers_deg.map((v) => fmt(v, 3)).join(" / ")),
  el("td", { class: "num" }, r.half_steps.join(" / ")),
  el("td", {}, r.fired ? "fired" : "—"), el("td", {}, r.seek ? r.seek + (r.travel_deg !== null ? ` after ${fmt(r.travel_deg, 4)}°` : "") : ""),
  el("td", { class: "num" }, fmt(r.signal_v, 4)),
  el("td", { class: "num" }, r.truth ? fmt(r.truth.face[1], 3) : r.estimate ? fmt(r.estimate.face[1], 3) + " (est.)" : "—")));
app.append(el("section", { id: "requests" }, el("h2", {}, "Every request"),
  el("details", {}, el("summary", {}, `${D.requests.length} requests and the observations that answered them`),
    el("div", { class: "scroll" }, table(["#", "time (s)", "phase", "request", "registers waist / shoulder / elbow (deg)", "half-steps", "trigger", "seek", "signal (V)", "face height (mm)"], requestRows, { id: "request-table" })))));

// ---------------------------------------------------------------- the moment shown
let current = -1;
function setFrame(k) {
  if (frames.length === 0) return;
  k = Math.max(0, Math.min(frames.length - 1, k | 0));
  slider.value = String(k);
  const f = frames[k];
  arm.draw(f);
  const p = shown(f);
  if (p) { topPanel.now.setAttribute("cx", p.top[0]); topPanel.now.setAttribute("cy", -p.top[1]); }
  if (D.has_truth && f.estimate) {
    topPanel.nowEst.setAttribute("cx", f.estimate.top[0]); topPanel.nowEst.setAttribute("cy", -f.estimate.top[1]);
    topPanel.nowEst.setAttribute("visibility", "visible");
  } else topPanel.nowEst.setAttribute("visibility", "hidden");
  for (const pl of plots) pl.setCursor(xOf(D.requests[f.req]));
  const r = D.requests[f.req];
  if (current !== f.req) {
    const old = document.getElementById("request-" + current);
    if (old) old.classList.remove("current");
    const row = document.getElementById("request-" + f.req);
    if (row) row.classList.add("current");
    current = f.req;
  }
  const cyc = ["lift", "step1", "step2", "back_shoulder", "back_elbow"].includes(r.phase) ? `cycle ${r.cycle}` : r.phase === "retreat" || r.phase === "reread" ? `reading ${r.cycle}` : "before the cycles";
  const moving = k < lastFrameOf[f.req] ? " (moving)" : "";
  readout.replaceChildren(
    el("b", {}, `request ${r.index} (of 0 to ${D.drawn.requests_total - 1})${moving}`), ` · ${cyc} · phase `, el("b", { id: "readout-phase" }, r.phase), ` — ${r.phase_text}`, el("br", {}),
    `${r.text}; trigger ${r.fired ? "fired" : "released"}${r.seek ? `, seek ${r.seek}` : ""} · t = ${fmt(r.time_s, 3)} s`,
    p ? ` · joints ${p.joints_deg.map((v) => fmt(v, 2)).join("°, ")}° · face ${fmt(p.face[1], 2)} mm above the surface` : "");
}
function gotoRequest(d) {
  const f = frames[Number(slider.value)];
  const target = Math.max(0, Math.min(D.requests.length - 1, f.req + d));
  setFrame(lastFrameOf[target]);
}
function togglePlay() {
  if (playing !== null) { clearInterval(playing); playing = null; playButton.textContent = "▶ play"; return; }
  if (Number(slider.value) >= frames.length - 1) setFrame(0);
  playButton.textContent = "❚❚ pause";
  playing = setInterval(() => {
    const k = Number(slider.value) + 1;
    if (k >= frames.length) { togglePlay(); return; }
    setFrame(k);
  }, 40);
}
slider.addEventListener("input", () => setFrame(Number(slider.value)));
setFrame(frames.length - 1);
document.body.dataset.ready = "true";
