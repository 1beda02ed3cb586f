// The pages of `coincide view` in a real browser: Debian's chromium, headless, driven by
// playwright-core (no browser download). For every fixture recording, a diverged replay
// and three small studies it writes the page, loads it from file://, and checks that it
// renders without console errors or network requests, that the path, the arm and the
// series are drawn, and that the slider moves the arm; it saves a screenshot of each.
// A recording of the schema's most rows (100,000) must give a page of at most 10 MB
// that draws within 5 s; pages and an SVG made from names that hold markup and script
// must run none of it and show it as text.
//
//   make test-browser            (installs chromium and playwright-core first)
//   node tests/browser/view.test.mjs
//
// Environment: COINCIDE (the binary; default target/debug/coincide), OUT (the folder
// for pages and screenshots; default target/browser-test), CHROMIUM (default
// /usr/bin/chromium), SCREENSHOTS_TO (also write the README's screenshots there, e.g.
// docs/view).

import { execFileSync } from "node:child_process";
import { mkdirSync, readdirSync, rmSync, existsSync, readFileSync, writeFileSync, copyFileSync, statSync } from "node:fs";
import { join, resolve, dirname, basename, relative } from "node:path";
import { fileURLToPath, pathToFileURL } from "node:url";
import { chromium } from "playwright-core";

const here = dirname(fileURLToPath(import.meta.url));
const root = resolve(here, "../..");
const coincide = resolve(root, process.env.COINCIDE || "target/debug/coincide");
const out = resolve(root, process.env.OUT || "target/browser-test");
const executablePath = process.env.CHROMIUM || "/usr/bin/chromium";
const screenshotsTo = process.env.SCREENSHOTS_TO ? resolve(root, process.env.SCREENSHOTS_TO) : null;

if (!existsSync(coincide)) {
  console.error(`${coincide} is missing: run \`cargo build --bin coincide\` first (make test-browser does)`);
  process.exit(2);
}
if (!existsSync(executablePath)) {
  console.error(`${executablePath} is missing: install Debian's chromium (make test-browser does: scripts/setup-browser.sh)`);
  process.exit(2);
}

rmSync(out, { recursive: true, force: true });
mkdirSync(join(out, "screenshots"), { recursive: true });
if (screenshotsTo) mkdirSync(screenshotsTo, { recursive: true });

// Paths on the command line relative to the repository (the pages show them).
const rel = (p) => (p.startsWith(root + "/") ? relative(root, p) : p);
const run = (args) => execFileSync(coincide, args.map(rel), { cwd: root, stdio: ["ignore", "pipe", "pipe"], env: { ...process.env, XDG_RUNTIME_DIR: process.env.XDG_RUNTIME_DIR || "/tmp" } }).toString();

// ------------------------------------------------------------------ the pages
const pages = [];
const fixtures = readdirSync(join(root, "fixtures")).filter((f) => f.endsWith(".h5")).sort();
for (const f of fixtures) {
  const name = basename(f, ".h5");
  const dir = join(out, "pages", name);
  run(["view", join("fixtures", f), "--out", dir]);
  pages.push({ name, kind: "run", dir });
}
// A recording the current engine does not replay (request 5's rotation changed).
const diverged = join(out, "diverged.h5");
execFileSync("/usr/bin/python3", [join(here, "make-diverged.py"), join(root, "fixtures/ideal-sim-backlash-rereads.h5"), diverged]);
run(["view", diverged, "--replay", "--out", join(out, "pages", "replay-diverged")]);
pages.push({ name: "replay-diverged", kind: "run", dir: join(out, "pages", "replay-diverged"), diverged: 5 });
run(["view", join("fixtures", "physical-cpu.h5"), "--replay", "--out", join(out, "pages", "replay-matches")]);
pages.push({ name: "replay-matches", kind: "run", dir: join(out, "pages", "replay-matches"), matches: true });
// The longest recording the reader accepts: 100,000 rows (a fixture's run repeated). Its
// page must stay within the documented cap and draw within 5 s.
const PAGE_CAP_BYTES = 10_000_000;
const longest = join(out, "longest.h5");
execFileSync("/usr/bin/python3", [join(here, "make-long.py"), join(root, "fixtures/ideal-sim-backlash-rereads.h5"), longest, "100000"]);
run(["view", longest, "--out", join(out, "pages", "longest")]);
pages.push({ name: "longest", kind: "run", dir: join(out, "pages", "longest"), rows: 100000, maxBytes: PAGE_CAP_BYTES, maxMs: 5000 });

// Names that hold markup and script: in a recording's path, a study's folder and a file
// in it. The pages must run none of it (window.__pwned stays unset, no dialog) and show
// the names as text.
const INJECTED = `</script><script>window.__pwned=1</script>"><img src=x onerror="window.__pwned=2">'<svg onload=window.__pwned=3>`;
const injectedRun = join(out, "inj", INJECTED, "run.h5");
mkdirSync(dirname(injectedRun), { recursive: true });
copyFileSync(join(root, "fixtures", "ideal-analytic.h5"), injectedRun);
run(["view", injectedRun, "--out", join(out, "pages", "injected-run")]);
pages.push({ name: "injected-run", kind: "run", dir: join(out, "pages", "injected-run"), injected: rel(injectedRun) });
const injectedStudy = join(out, "inj-study", INJECTED);
run(["study", "repeatability", "--sensor", "ideal", "--runs", "60", "--spread", "10", "--travel", "10", "--seed", "1", "--out", injectedStudy]);
const injectedFile = `"><img src=x onerror=window.__pwned=4>.png`;
writeFileSync(join(injectedStudy, injectedFile), "");
run(["view", injectedStudy, "--out", injectedStudy]);
pages.push({ name: "injected-study", kind: "study", dir: injectedStudy, injected: rel(injectedStudy), injectedFile });

// Small studies (the ideal sensor: well under a second each), the page in their folders.
const studies = [
  ["study-repeatability", ["study", "repeatability", "--sensor", "ideal", "--runs", "60", "--spread", "10", "--travel", "10", "--seed", "1"]],
  ["study-sweep", ["study", "sweep", "--param", "back-rotation", "--values", "2:10:2", "--runs", "4", "--sensor", "ideal"]],
  ["study-tolerance", ["study", "tolerance", "--grid", "7", "--sensor", "ideal"]],
];
for (const [name, args] of studies) {
  const dir = join(out, "pages", name);
  run([...args, "--out", dir]);
  run(["view", dir, "--out", dir]);
  pages.push({ name, kind: "study", dir });
}

// ------------------------------------------------------------------ the checks
const failures = [];
const check = (page, ok, what) => {
  if (!ok) failures.push(`${page}: ${what}`);
  return ok;
};

const browser = await chromium.launch({
  executablePath,
  headless: true,
  args: ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking",
    "--disable-component-update", "--disable-sync"],
});

async function open(p) {
  const context = await browser.newContext({ viewport: { width: 1360, height: 1000 }, deviceScaleFactor: 1 });
  const page = await context.newPage();
  const problems = [];
  page.on("dialog", (d) => { problems.push(`a dialog opened: ${d.type()} ${d.message()}`); d.dismiss().catch(() => {}); });
  page.on("console", (m) => { if (m.type() === "error" || m.type() === "warning") problems.push(`console ${m.type()}: ${m.text()}`); });
  page.on("pageerror", (e) => problems.push(`page error: ${e.message}`));
  page.on("request", (r) => { if (!r.url().startsWith("file://") && !r.url().startsWith("data:")) problems.push(`network request: ${r.url()}`); });
  const file = join(p.dir, "index.html");
  const bytes = statSync(file).size;
  if (p.maxBytes && bytes > p.maxBytes) problems.push(`the page is ${bytes} bytes, more than its cap of ${p.maxBytes}`);
  const url = pathToFileURL(file).href;
  const started = Date.now();
  await page.goto(url, { waitUntil: "load", timeout: 60000 });
  await page.waitForSelector("body[data-ready=true]", { timeout: p.maxMs ? 60000 : 10000 }).catch(() => problems.push("the page never finished drawing"));
  const ms = Date.now() - started;
  if (p.maxMs && ms > p.maxMs) problems.push(`the page took ${ms} ms to draw, more than ${p.maxMs} ms`);
  if (p.maxBytes) console.log(`     ${p.name}: ${bytes} bytes, drawn in ${ms} ms`);
  return { context, page, problems };
}

/** No script from the data ran, and the injected names show as text. */
async function checkInjected(p, page) {
  const pwned = await page.evaluate(() => window.__pwned);
  check(p.name, pwned === undefined, `script from the data ran (window.__pwned = ${pwned})`);
  const text = await page.evaluate(() => document.body.innerText);
  check(p.name, text.includes(p.injected), "the injected name does not show as text");
  check(p.name, (await page.title()).includes(p.injected), `the title is not the name as text: ${await page.title()}`);
  check(p.name, (await page.$$eval("img, svg[onload], [onerror]", (es) => es.length)) === 0 && (await page.evaluate(() => document.scripts.length)) === 2, "markup from the data became elements");
  if (p.injectedFile) {
    const links = await page.$$eval("#summary a", (as) => as.map((a) => a.textContent));
    check(p.name, links.includes(p.injectedFile), `the injected file name is not a link's text (${links})`);
  }
}

async function checkRun(p, page) {
  const data = await page.evaluate(() => JSON.parse(document.getElementById("view-data").textContent));
  const n = data.requests.length;
  check(p.name, n >= 1, "no requests in the page's data");
  if (p.rows) {
    check(p.name, data.drawn.requests_total === p.rows && n < p.rows, `drawn ${n} of ${data.drawn.requests_total} requests`);
    const note = await page.textContent("#drawn-note").catch(() => "");
    check(p.name, note.includes(`of the recording's ${p.rows.toLocaleString("en-US")} requests`) && note.includes(data.file.path), `the page does not say what it dropped: ${note}`);
  } else {
    check(p.name, data.drawn.requests_total === n && (await page.$("#drawn-note")) === null, "a short recording's page drops requests");
  }
  // The target and the path from above.
  const ink = await page.$$eval("#top-view polygon.ink", (ps) => ps.map((q) => q.getAttribute("points").trim().split(/\s+/).length));
  check(p.name, ink.length >= 2 && ink.every((k) => k >= 4), `the target's ink is not drawn (${ink})`);
  const ends = await page.$$eval("#request-ends circle", (cs) => cs.length);
  check(p.name, ends === n, `request end points: ${ends} drawn, ${n} requests`);
  const fixes = await page.$$eval("#fixes g.fix", (gs) => gs.length);
  check(p.name, fixes === data.fixes.length, `fixes: ${fixes} drawn, ${data.fixes.length} in the data`);
  if (n > 1) {
    const points = await page.$eval("#path-shown", (e) => e.getAttribute("points").trim().split(/\s+/).length).catch(() => 0);
    check(p.name, points >= n, `the sensor's path has ${points} points for ${n} requests`);
    if (data.has_truth) check(p.name, (await page.$("#path-estimate")) !== null, "no estimated path beside the truth");
    check(p.name, data.fixes.length >= 3, `only ${data.fixes.length} fixes in a finished run`);
  }
  // The arm: drawn, and moved by the slider.
  const arm = () => page.evaluate(() => ["arm-l1", "arm-l2", "arm-l3"].map((id) => {
    const e = document.getElementById(id);
    return ["x1", "y1", "x2", "y2"].map((a) => Number(e.getAttribute(a)));
  }));
  const len = (l) => Math.hypot(l[2] - l[0], l[3] - l[1]);
  const atEnd = await arm();
  check(p.name, atEnd.every((l) => l.every(Number.isFinite) && len(l) > 10), `the arm is not drawn: ${JSON.stringify(atEnd)}`);
  const l1 = len(atEnd[0]), l2 = len(atEnd[1]);
  check(p.name, Math.abs(l1 - data.arm.l1_mm) < 0.01 && Math.abs(l2 - data.arm.l2_mm) < 0.01, `links drawn ${l1}, ${l2} mm long, not L1, L2`);
  if (n > 1) {
    await page.locator("#slider").fill("0");
    const atStart = await arm();
    check(p.name, JSON.stringify(atStart) !== JSON.stringify(atEnd), "moving the slider to the start did not move the arm");
    const readout = await page.textContent("#readout");
    check(p.name, readout.includes(`request 0 (of 0 to ${data.drawn.requests_total - 1})`) && readout.includes(data.requests[0].phase), `the readout at the start says: ${readout}`);
    const now = await page.$eval("#top-now", (c) => [c.getAttribute("cx"), c.getAttribute("cy")]);
    const first = data.requests[0].truth || data.requests[0].estimate;
    check(p.name, Math.abs(Number(now[0]) - first.top[0]) < 1e-6, "the marker from above is not at the first pose");
    // Play moves it on; pause stops it.
    await page.click("#play");
    await page.waitForTimeout(400);
    await page.click("#play");
    const after = Number(await page.inputValue("#slider"));
    check(p.name, after > 0, "play did not move the slider");
    // The next-request button lands on the end of a request.
    await page.click("#next");
    check(p.name, (await page.textContent("#readout")).includes("request "), "next request: no readout");
    await page.locator("#slider").fill(String(await page.$eval("#slider", (s) => s.max)));
  }
  // The series.
  for (const id of ["plot-register-waist", "plot-register-shoulder", "plot-register-elbow", "plot-face", "plot-fired"]) {
    const segs = await page.$$eval(`#${id} path[data-series]`, (ps) => ps.map((q) => (q.getAttribute("d").match(/[MLHV]/g) || []).length + q.parentNode.querySelectorAll("circle").length));
    check(p.name, segs.length >= 1 && segs.some((k) => k >= Math.min(n, 2)), `${id} draws no data (${segs})`);
  }
  if (data.requests.some((r) => r.signal_v !== null)) {
    const marks = await page.$$eval("#plot-signal circle", (cs) => cs.length);
    check(p.name, marks === data.requests.filter((r) => r.signal_v !== null).length, `signal: ${marks} points drawn`);
    const thresholds = await page.$$eval("#plot-signal line[data-ref]", (ls) => ls.map((l) => l.getAttribute("data-ref")));
    check(p.name, thresholds.length === 2, `signal: the on and off thresholds are not drawn (${thresholds})`);
  }
  // Against time instead of the request index, and back.
  await page.click("#x-axis");
  const byTime = await page.$eval("#plot-register-waist", (svg) => svg.textContent.includes("time since the recording started"));
  check(p.name, byTime, "the series do not switch to time");
  check(p.name, (await page.$$eval("#series-grid path[data-series]", (ps) => ps.length)) >= 5, "the series are not drawn against time");
  await page.click("#x-axis");
  const cycles = await page.$$eval("#cycle-table tbody tr", (rs) => rs.length).catch(() => 0);
  check(p.name, cycles === data.cycles.length, `the cycles' table has ${cycles} rows, ${data.cycles.length} cycles`);
  check(p.name, (await page.$$eval("#hash-table td.hash", (t) => t.filter((c) => /^[0-9a-f]{64}$/.test(c.textContent)).length)) >= 3, "the hashes are not shown");
  if (p.diverged !== undefined) {
    const rows = await page.$$eval("#replay-table tbody tr", (rs) => rs.map((r) => [r.id, r.className]));
    check(p.name, rows.length === p.diverged + 1, `replay: ${rows.length} rows, not up to and at request ${p.diverged}`);
    check(p.name, rows.length > 0 && rows[rows.length - 1][1] === "diverged" && rows[rows.length - 1][0] === `replay-${p.diverged}`, `replay: the difference is not marked at ${p.diverged}`);
    check(p.name, (await page.textContent("#replay")).includes("diverged"), "replay: the status is not shown");
  }
  if (p.matches) {
    check(p.name, (await page.textContent("#replay")).includes("matches"), "replay: 'matches' is not shown");
  }
}

async function checkStudy(p, page) {
  const data = await page.evaluate(() => JSON.parse(document.getElementById("view-data").textContent));
  const hists = await page.$$eval("svg[data-plot=histogram]", (ss) => ss.map((s) => ({
    id: s.id,
    counts: [...s.querySelectorAll("rect.bar")].map((r) => r.getAttribute("data-count")),
    refs: [...s.querySelectorAll("line[data-ref]")].map((l) => l.getAttribute("data-ref")),
    ticks: [...s.querySelectorAll("text.tick")].map((t) => t.textContent),
  })));
  check(p.name, hists.length >= 2, `${hists.length} histograms drawn`);
  for (const h of hists) {
    check(p.name, h.counts.length > 0 && h.counts.every((c) => /^\d+$/.test(c)), `${h.id}: counts not whole numbers (${h.counts})`);
    check(p.name, ["zero", "mean", "mean-sigma", "mean+sigma"].every((r) => h.refs.includes(r)), `${h.id}: zero or mean ± σ not marked (${h.refs})`);
    if (h.id === "hist-error-x" || h.id === "hist-error-y") {
      const sum = h.counts.reduce((a, c) => a + Number(c), 0);
      check(p.name, sum === data.succeeded, `${h.id}: ${sum} runs counted, ${data.succeeded} finished`);
    }
  }
  const failures = await page.$$eval("#failure-table tbody tr", (rs) => rs.map((r) => (r.querySelector("code") || {}).textContent || null));
  check(p.name, failures.length === data.failures.length, `${failures.length} failures listed, ${data.failures.length} in the data`);
  for (const c of failures) if (c !== null) check(p.name, c.startsWith("coincide init --rig sim"), `a failure's command: ${c}`);
  if (p.name === "study-repeatability") check(p.name, failures.length >= 1 && failures[0] !== null, "the repeatability study was meant to show failures");
  if (data.study === "sweep") {
    const curves = await page.$$eval("#curves svg path[data-series]", (ps) => ps.map((q) => Number(q.getAttribute("data-points"))));
    check(p.name, curves.length >= 4 && curves.every((k) => k >= 2), `sweep curves: ${curves}`);
  }
  if (data.study === "tolerance") {
    const dots = await page.$$eval("#curves svg circle", (cs) => cs.length);
    check(p.name, dots === data.runs, `the tolerance map has ${dots} points, ${data.runs} runs`);
  }
  const links = await page.$$eval("#summary a", (as) => as.map((a) => a.getAttribute("href")));
  check(p.name, links.some((l) => l.endsWith(".png")), `no link to the study's plots (${links})`);
}

const shots = {
  "physical-cpu": ["run.png", null],
  "replay-diverged": ["replay.png", "#replay"],
  "study-repeatability": ["study.png", null],
  "study-sweep": ["sweep.png", "#curves"],
};

for (const p of pages) {
  const { context, page, problems } = await open(p);
  try {
    if (p.kind === "run") await checkRun(p, page);
    else await checkStudy(p, page);
    if (p.injected) await checkInjected(p, page);
  } catch (e) {
    failures.push(`${p.name}: ${e.message}`);
  }
  for (const q of problems) failures.push(`${p.name}: ${q}`);
  await page.screenshot({ path: join(out, "screenshots", `${p.name}.png`), fullPage: true });
  if (screenshotsTo && shots[p.name]) {
    const [file, selector] = shots[p.name];
    if (selector) await page.locator(selector).scrollIntoViewIfNeeded();
    else await page.evaluate(() => window.scrollTo(0, 0));
    await page.screenshot({ path: join(screenshotsTo, file), fullPage: false });
    if (p.name === "physical-cpu") {
      await page.locator("#series").scrollIntoViewIfNeeded();
      await page.screenshot({ path: join(screenshotsTo, "run-series.png"), fullPage: false });
    }
  }
  console.log(`${problems.length === 0 && !failures.some((f) => f.startsWith(p.name + ":")) ? "ok  " : "FAIL"} ${p.name}`);
  await context.close();
}
// `coincide target render` of targets whose names would end the SVG's comment and bring
// in an XSLT stylesheet that runs script (the old SVG ran it: window.__pwned = 5), or
// hold `--`, which no comment may: each SVG must parse, run nothing, and have the name
// as its title. (Names within the descriptor's 256 bytes.)
{
  const xsl = `<script xmlns='http://www.w3.org/1999/xhtml' xmlns:x='http://www.w3.org/1999/XSL/Transform' x:version='1.0'>__pwned=5</script>`;
  const names = [
    `--><?xml-stylesheet type="text/xsl" href="data:text/xml;base64,${Buffer.from(xsl).toString("base64")}"?><!--`,
    `a -- b <script>window.__pwned=6</script> & "q" 'r' ]]>`,
  ];
  const dir = join(out, "svg");
  mkdirSync(dir, { recursive: true });
  const context = await browser.newContext();
  for (const [k, name] of names.entries()) {
    const toml = readFileSync(join(root, "targets", "teachmover-t.toml"), "utf8").replace(/^name = .*$/m, `name = ${JSON.stringify(name)}`);
    writeFileSync(join(dir, `injected-${k}.toml`), toml);
    run(["target", "render", "--target", join(dir, `injected-${k}.toml`), "--dpi", "20", "--out", join(dir, `injected-${k}.png`)]);
    const page = await context.newPage();
    const problems = [];
    page.on("dialog", (d) => { problems.push(`a dialog opened: ${d.message()}`); d.dismiss().catch(() => {}); });
    page.on("pageerror", (e) => problems.push(`page error: ${e.message}`));
    page.on("console", (m) => { if (m.type() === "error") problems.push(`console error: ${m.text()}`); });
    await page.goto(pathToFileURL(join(dir, `injected-${k}.svg`)).href, { waitUntil: "load" });
    await page.waitForTimeout(300);
    const got = await page.evaluate(() => ({
      pwned: window.__pwned,
      root: document.documentElement.localName,
      parseError: document.getElementsByTagName("parsererror").length,
      title: (document.querySelector("svg > title") || {}).textContent,
    }));
    const what = `injected-svg-${k}`;
    check(what, got.pwned === undefined, `script from the target's name ran (window.__pwned = ${got.pwned})`);
    check(what, got.root === "svg" && got.parseError === 0, `the SVG is not well-formed (root ${got.root}, ${got.parseError} parser errors)`);
    check(what, got.title === name, `the title is not the name: ${got.title}`);
    for (const q of problems) failures.push(`${what}: ${q}`);
    console.log(`${failures.some((f) => f.startsWith(what + ":")) ? "FAIL" : "ok  "} ${what}`);
    await page.close();
  }
  await context.close();
}
await browser.close();

console.log(`\n${pages.length} pages, screenshots in ${join(out, "screenshots")}`);
if (failures.length > 0) {
  console.error(`\n${failures.length} check(s) failed:\n  ` + failures.join("\n  "));
  process.exit(1);
}
console.log("every page rendered and passed its checks");
