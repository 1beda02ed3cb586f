// coincide view: the page of one study (coincide_view::StudyView).

const S = pageData();
const app = document.getElementById("app");
const STUDY_WORDS = {
  repeatability: "initializations from random starts near one start pose, each after a random travel (so that the backlash shows): how far the final wrist lands from the fixed point",
  sweep: "initializations at each value of one parameter, beside the ideal model's (the analytic rig): the report's Figures 7 to 10 redone with the simulated sensor and actuators",
  tolerance: "initializations from true starts over the start region (a person's hand set by eye), the engine told only the region: where it succeeds, fails or touches the surface",
};

app.append(
  el("h1", {}, `Study: ${S.study}`),
  el("p", { class: "lead" },
    el("span", { class: "badge " + (S.failed === 0 ? "ok" : "error") }, S.failed === 0 ? "no failures" : `${S.failed} failed`), " ",
    `${S.runs} runs in `, el("code", {}, S.dir), `: ${S.succeeded} finished, ${S.failed} stopped. `, STUDY_WORDS[S.study] || ""),
  el("p", { class: "note" }, "The error of a run is the true final wrist W minus the fixed point (the pose the engine reports), in µm: x along the arm's plane, y in height; the joint error is the true joints minus the fixed-point pose, in half-steps."));

// Distributions.
const dist = el("section", { id: "distributions" }, el("h2", {}, "Distributions"));
if (S.histograms.length === 0) {
  dist.append(el("p", { class: "warning" }, "No run finished: there is no distribution to show."));
} else {
  const g = el("div", { class: "grid two" });
  const colors = { "error-x": "#2ca02c", "error-y": "#9467bd", "lowest-face": "#8c564b" };
  for (const h of S.histograms) g.append(histogramPlot(h, colors[h.id] || "#1f77b4"));
  dist.append(g, el("p", { class: "note" }, "Bars: runs per bin (whole counts; hover a bar for its range). Black: zero. Red: the mean, dashed the mean ± one standard deviation (n − 1)."));
}
app.append(dist);

// Curves.
if (S.curves.length > 0) {
  const sec = el("section", { id: "curves" }, el("h2", {}, S.study === "sweep" ? "Sweep curves" : "Maps"));
  const g = el("div", { class: "grid two" });
  const palette = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#17becf"];
  const scatterColors = { succeeded: "#2ca02c", failed: "#d62728", contact: "#000" };
  for (const c of S.curves) {
    const p = linePlot({
      id: "curve-" + c.id, title: c.title, xLabel: c.x_label, yLabel: c.y_label, scatter: c.scatter, height: 280,
      hlines: c.scatter ? [] : [{ y: 0, label: "0", color: "#000" }],
      series: c.series.map((s, k) => ({ name: s.name, points: s.points, color: scatterColors[s.name] || palette[k % palette.length], markers: !c.scatter, dash: k === 1 })),
    });
    g.append(el("figure", {}, p.node));
  }
  sec.append(g);
  app.append(sec);
}

// Failures.
const fail = el("section", { id: "failures" }, el("h2", {}, `Failures (${S.failures.length})`));
if (S.failures.length === 0) {
  fail.append(el("p", {}, "Every run finished."));
} else {
  fail.append(el("p", { class: "note" }, "To look at one, run its command with --record FILE.h5, then `coincide view FILE.h5 --out DIR`. Note: " + S.rerun_note + "."));
  const rows = S.failures.map((f) => {
    if (f.command === null) {
      return el("tr", { id: "run-" + f.index },
        el("td", { class: "num" }, el("a", { href: "#run-" + f.index }, f.index)),
        el("td", { class: "num" }, "—"), el("td", { class: "num" }, "—"), el("td", { class: "num" }, f.seed),
        S.study === "sweep" ? el("td", { class: "num" }, f.value === null ? "—" : f.value) : null,
        el("td", {}, f.error), el("td", { class: "note" }, "nothing ran: no pose of the region at this point"));
    }
    const code = el("code", {}, f.command);
    const copy = el("button", { title: "copy the command", onclick: () => {
      const done = () => { copy.textContent = "copied"; setTimeout(() => { copy.textContent = "copy"; }, 1200); };
      if (navigator.clipboard && navigator.clipboard.writeText) navigator.clipboard.writeText(f.command).then(done, () => selectText(code));
      else selectText(code);
    } }, "copy");
    return el("tr", { id: "run-" + f.index },
      el("td", { class: "num" }, el("a", { href: "#run-" + f.index }, f.index)),
      el("td", { class: "num" }, f.start_deg.map((v) => fmt(v, 3)).join(" / ")),
      el("td", { class: "num" }, f.travel_deg.map((v) => sfmt(v, 3)).join(" / ")),
      el("td", { class: "num" }, f.seed),
      S.study === "sweep" ? el("td", { class: "num" }, f.value === null ? "—" : f.value) : null,
      el("td", {}, f.error + (f.contact ? " (the sensor face touched the surface)" : "")),
      el("td", {}, el("div", { class: "command" }, code, copy)));
  });
  const head = ["run", "start waist / shoulder / elbow (deg)", "travel before it (deg)", "seed"];
  if (S.study === "sweep") head.push("value");
  head.push("why it stopped", "run it again");
  fail.append(el("div", { class: "scroll" }, table(head, rows, { id: "failure-table" })));
}
app.append(fail);

function selectText(node) {
  const r = document.createRange();
  r.selectNodeContents(node);
  const s = window.getSelection();
  s.removeAllRanges();
  s.addRange(r);
}

// Summary, files and specification.
const more = el("section", { id: "summary" }, el("h2", {}, "Summary, files and specification"),
  el("pre", { id: "summary-text" }, S.text));
if (S.files.length > 0) {
  more.append(el("h3", {}, "Files in this folder"),
    el("ul", {}, S.files.map((f) => el("li", {}, el("a", { href: encodeURIComponent(f) }, f)))));
}
more.append(jsonDetails("the study's specification (JSON)", S.spec));
app.append(more);
document.body.dataset.ready = "true";
