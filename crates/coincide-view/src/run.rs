//! A recorded run as the page shows it: [`RunView`], built from a
//! [`coincide_record::Recording`] (and, with `--replay`, a [`coincide_run::Replay`]).

use coincide_arm::{ArmConfig, Joint, Joints};
use coincide_engine::{Action, Engine, EngineConfig, Phase, Request, SeekOutcome, Until};
use coincide_record::{events_sha256, EventRow, Recording, PHASE_CODES};
use coincide_run::{Replay, ReplayDetail, ReplayStatus};
use coincide_target::TargetDescriptor;
use serde::Serialize;

use crate::ViewError;

/// The most poses drawn along one request's motion.
const MAX_FRAMES_PER_REQUEST: usize = 40;
/// One pose drawn per this much rotation of the moving joint (deg).
const FRAME_STEP_DEG: f64 = 0.5;
/// The most poses drawn in a whole run: a recording of many requests gets fewer per
/// request (one, beyond [`MAX_DRAWN_REQUESTS`]).
const MAX_FRAMES: usize = 6_000;
/// The most requests a page draws. A longer recording (the schema allows 100,000 rows)
/// is drawn from this many: in each of [`MAX_DRAWN_REQUESTS`] / [`PICKS_PER_STRETCH`]
/// equal stretches of the run, its first and last request, the extremes of each
/// register, of the signal and of the face height, its first trigger change and its first
/// found seek, then rows evenly spaced over the run; the page says so, and the full data
/// stays in the recording. With the fixes and
/// cycles capped too, a page stays under [`PAGE_CAP_BYTES`].
pub const MAX_DRAWN_REQUESTS: usize = 3_000;
/// The requests picked from one stretch of a long recording (at most).
const PICKS_PER_STRETCH: usize = 14;
/// The most fixes and cycles a page lists (evenly spread over the run beyond that).
pub const MAX_DRAWN_FIXES: usize = 1_000;
/// The most rows of a replay's side-by-side table: the last ones, up to the divergence.
pub const MAX_REPLAY_ROWS: usize = 500;
/// The size a page of a recording stays within (bytes), at the schema's maximum of rows
/// too (tests/browser checks it at 100,000 rows).
pub const PAGE_CAP_BYTES: usize = 10_000_000;

/// Everything the page of one recorded run shows.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunView {
    /// The recording file.
    pub file: FileInfo,
    pub schema_version: i64,
    pub software: String,
    /// Whether the writer finished the file (`complete = 1`).
    pub complete: bool,
    /// `ok`, `error`, or `running` for a file whose writer died.
    pub status: String,
    /// The run's error message, where it stopped.
    pub error: Option<String>,
    /// `analytic`, `sim` or `live`.
    pub rig: String,
    /// `ideal` or `physical`.
    pub sensor: String,
    pub seed: u64,
    /// The operator's start estimate (deg: waist, shoulder, elbow).
    pub start_deg: [f64; 3],
    pub hashes: Hashes,
    pub arm: ArmGeometry,
    pub target: TargetDrawing,
    /// The sensor's trigger: its height and, for the physical sensor, its thresholds.
    pub trigger: Trigger,
    /// Whether the rows carry the rig's true pose (a simulation; not a robot).
    pub has_truth: bool,
    /// Whether the engine's estimate could be followed through the whole run (it is
    /// rebuilt by feeding the recorded observations to the recorded engine).
    pub estimate_complete: bool,
    /// One per request, in order.
    pub requests: Vec<RequestView>,
    /// The edges the procedure fixed its estimate on, where they happened.
    pub fixes: Vec<FixView>,
    /// The wrist after each step 2 against the fixed point: this run's Table 2-1.
    pub cycles: Vec<CycleView>,
    /// The coincidence pose's wrist W (the model's fixed point), where the run finished.
    pub fixed_point_mm: Option<[f64; 2]>,
    /// Line B along the arm's plane, K / cos δ (mm), where the run finished.
    pub line_b_radial_mm: Option<f64>,
    /// The result in a few labelled numbers.
    pub summary: Vec<SummaryItem>,
    /// The recording's configuration texts, parsed (`arm`, `target`, `engine`, `sensor`,
    /// `run`, `outcome`, `summary`); text that is not JSON stays a string.
    pub config: Vec<(String, serde_json::Value)>,
    /// With `--replay`: the current engine against the recording.
    pub replay: Option<ReplayView>,
    /// What the page draws of the recording, where it is long.
    pub drawn: Drawn,
}

/// How much of the recording the page holds: all of it, or (a recording of more than
/// [`MAX_DRAWN_REQUESTS`] requests) a faithful selection.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Drawn {
    /// The recording's requests (rows), fixes and cycles.
    pub requests_total: usize,
    pub fixes_total: usize,
    pub cycles_total: usize,
    /// Of them, those in the page's data.
    pub requests: usize,
    pub fixes: usize,
    pub cycles: usize,
}

impl Drawn {
    /// Whether the page holds every request, fix and cycle.
    pub fn is_whole(&self) -> bool {
        self.requests == self.requests_total
            && self.fixes == self.fixes_total
            && self.cycles == self.cycles_total
    }
}

/// The rows a page draws: all of them up to [`MAX_DRAWN_REQUESTS`]; beyond, in each equal
/// stretch of the run, its first and last row, where each register, the signal and the
/// face height are lowest and highest, the first row whose trigger state differs from
/// the one before, and the first found seek (a fix's candidate); then rows evenly spaced
/// over the run up to [`MAX_DRAWN_REQUESTS`] rows at most.
fn drawn_rows(rec: &Recording, arm: &ArmConfig) -> Vec<bool> {
    let n = rec.events.len();
    if n <= MAX_DRAWN_REQUESTS {
        return vec![true; n];
    }
    let mut keep = vec![false; n];
    let stretches = MAX_DRAWN_REQUESTS / PICKS_PER_STRETCH;
    let face = |r: &EventRow| {
        r.truth()
            .map_or(f64::NAN, |t| arm.sensor_face(&t).height_mm)
    };
    let values: [&dyn Fn(&EventRow) -> f64; 5] = [
        &|r| r.reg_waist_rad,
        &|r| r.reg_shoulder_rad,
        &|r| r.reg_elbow_rad,
        &|r| r.signal_v,
        &face,
    ];
    for k in 0..stretches {
        let (a, b) = (k * n / stretches, (k + 1) * n / stretches);
        if a >= b {
            continue;
        }
        keep[a] = true;
        keep[b - 1] = true;
        for value in &values {
            let (mut lo, mut hi) = (None::<(usize, f64)>, None::<(usize, f64)>);
            for (i, r) in rec.events[a..b].iter().enumerate() {
                let v = value(r);
                if !v.is_finite() {
                    continue;
                }
                if lo.is_none_or(|(_, l)| v < l) {
                    lo = Some((a + i, v));
                }
                if hi.is_none_or(|(_, h)| v > h) {
                    hi = Some((a + i, v));
                }
            }
            for (i, _) in lo.into_iter().chain(hi) {
                keep[i] = true;
            }
        }
        let changes = (a.max(1)..b).find(|&i| rec.events[i].fired != rec.events[i - 1].fired);
        let found = (a..b).find(|&i| rec.events[i].seek_outcome == 1);
        for i in changes.into_iter().chain(found) {
            keep[i] = true;
        }
    }
    // The rest of the budget: rows evenly spaced over the run (some already picked).
    let room = MAX_DRAWN_REQUESTS - keep.iter().filter(|k| **k).count();
    for j in 0..room {
        keep[j * n / room] = true;
    }
    keep
}

/// At most `most` of `items`, evenly spread, the first and the last among them.
fn spread<T>(items: Vec<T>, most: usize) -> Vec<T> {
    let n = items.len();
    if n <= most {
        return items;
    }
    if most < 2 {
        return items.into_iter().take(most).collect();
    }
    let mut picks = (0..most).map(|k| k * (n - 1) / (most - 1)).peekable();
    items
        .into_iter()
        .enumerate()
        .filter_map(|(i, x)| {
            (picks.peek() == Some(&i)).then(|| {
                while picks.peek() == Some(&i) {
                    picks.next();
                }
                x
            })
        })
        .collect()
}

/// The recording file.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FileInfo {
    /// As given on the command line.
    pub path: String,
    pub bytes: Option<u64>,
    /// SHA-256 of the file's bytes.
    pub sha256: Option<String>,
}

/// The recording's hashes.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Hashes {
    /// SHA-256 of `target_json` (checked by the reader).
    pub target_sha256: String,
    /// SHA-256 of the printed artwork the sensor saw; empty for the ideal sensor.
    pub artwork_sha256: String,
    /// SHA-256 of the rows in the schema's canonical form (a version-2 file's
    /// `/events` attribute `sha256`, computed here for any version).
    pub events_sha256: String,
}

/// The arm's links (mm).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ArmGeometry {
    pub l1_mm: f64,
    pub l2_mm: f64,
    pub l3_mm: f64,
    /// Height of the shoulder axis above the work surface.
    pub h_mm: f64,
}

/// The target from above, in world mm (x, y; the waist axis at the origin).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TargetDrawing {
    pub name: String,
    pub k_mm: f64,
    pub e_mm: f64,
    /// The printed black areas (the head's rectangle, the body's sector) as closed
    /// polygons.
    pub ink: Vec<Vec<[f64; 2]>>,
    /// Line A (the body's working side) and line B (the head's outer edge), as segments.
    pub line_a: [[f64; 2]; 2],
    pub line_b: [[f64; 2]; 2],
    /// The target the simulated rig really had, where the run misplaced it
    /// (`init --misplace-e`): its ink.
    pub misplaced_ink: Option<Vec<Vec<[f64; 2]>>>,
    pub misplace_e_mm: f64,
    /// What the drawing is of: the descriptor's shapes, or a note on the artwork file.
    pub note: String,
}

/// The trigger's settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Trigger {
    /// The sensor face height at which it fires over white paper, h (mm).
    pub height_mm: Option<f64>,
    /// The physical sensor's Schmitt trigger thresholds (V): fires above `v_on`,
    /// releases below `v_off`.
    pub v_on: Option<f64>,
    pub v_off: Option<f64>,
}

/// A pose as drawn: joints, the arm's points in its plane, the sensor's footprint.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Pose {
    /// Waist, shoulder, elbow (deg, work-space angles).
    pub joints_deg: [f64; 3],
    /// In the arm's plane, (radial, height) mm: the elbow axis, W, the sensor face.
    pub elbow: [f64; 2],
    pub wrist: [f64; 2],
    pub face: [f64; 2],
    /// The sensor face's centre from above, world (x, y) mm.
    pub top: [f64; 2],
}

impl Pose {
    fn of(arm: &ArmConfig, j: &Joints) -> Self {
        let w = arm.wrist(j);
        let f = arm.sensor_face(j);
        let s = arm.sensor_world(j);
        Self {
            joints_deg: [
                j.waist_rad.to_degrees(),
                j.shoulder_rad.to_degrees(),
                j.elbow_rad.to_degrees(),
            ],
            elbow: [
                arm.l1_mm * j.shoulder_rad.cos(),
                arm.h_mm + arm.l1_mm * j.shoulder_rad.sin(),
            ],
            wrist: [w.radial_mm, w.height_mm],
            face: [f.radial_mm, f.height_mm],
            top: [s[0], s[1]],
        }
    }
}

/// One drawn moment of a request's motion: the true pose and the engine's estimate.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Frame {
    pub truth: Option<Pose>,
    pub estimate: Option<Pose>,
}

/// One request and the observation that answered it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RequestView {
    pub index: u32,
    /// Seconds after the recording started.
    pub time_s: f64,
    /// The phase's code name (`step2`), its cycle or reading number, and in words.
    pub phase: String,
    pub cycle: u32,
    pub phase_text: String,
    /// `read`, `move` or `seek`.
    pub kind: &'static str,
    pub joint: Option<&'static str>,
    /// A move's rotation, a seek's signed bound (deg).
    pub delta_deg: f64,
    /// A seek's wanted state: `fired` or `released`.
    pub until: Option<&'static str>,
    /// The request in words, e.g. `seek elbow at most +10.0000° until released`.
    pub text: String,
    /// The registers after it (deg) and in half-steps.
    pub registers_deg: [f64; 3],
    pub half_steps: [i64; 3],
    pub fired: bool,
    /// A seek's outcome: `found` or `exhausted`.
    pub seek: Option<&'static str>,
    /// A found seek's travel (deg, unsigned).
    pub travel_deg: Option<f64>,
    /// The analog signal (V) where the rig has one.
    pub signal_v: Option<f64>,
    /// The true pose and the engine's estimate after the request.
    pub truth: Option<Pose>,
    pub estimate: Option<Pose>,
    /// The motion that ends at this request, from the previous request's pose.
    pub frames: Vec<Frame>,
}

/// An edge the procedure fixed a joint on.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FixView {
    /// The request that found it.
    pub index: u32,
    /// `line A`, `step 1`, `step 2` (or a precise-waist edge).
    pub kind: String,
    pub cycle: Option<u32>,
    /// Where it happened: the true pose and the estimate after the request.
    pub truth: Option<Pose>,
    pub estimate: Option<Pose>,
}

/// The wrist after one step 2 (one row of the report's Table 2-1 for this run).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CycleView {
    pub cycle: u32,
    pub index: u32,
    /// W by the rig's truth and by the engine's estimate (radial, height) mm.
    pub truth_wrist_mm: Option<[f64; 2]>,
    pub estimate_wrist_mm: Option<[f64; 2]>,
    /// W − the fixed point (µm, x radial and y height): by the truth where the rig
    /// knows it, else by the estimate (`residual_by`).
    pub residual_um: Option<[f64; 2]>,
    pub residual_by: &'static str,
}

/// A labelled number or text of the result.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SummaryItem {
    pub label: String,
    pub value: String,
}

/// A replay's comparison, side by side.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReplayView {
    /// `matches` or `diverged`.
    pub status: String,
    pub matched: usize,
    pub recorded_requests: usize,
    pub tolerance_deg: f64,
    /// The index of the first difference, where there is one.
    pub diverged_at: Option<usize>,
    /// Why they differ there, or how the replay ended.
    pub why: String,
    /// The engine's estimate at the divergence (deg).
    pub estimate_deg: Option<[f64; 3]>,
    /// Recorded and new requests, up to and at the first difference (the last
    /// [`MAX_REPLAY_ROWS`] of them).
    pub rows: Vec<ReplayRow>,
}

/// One request of the recording beside the current engine's.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReplayRow {
    pub index: usize,
    pub recorded: Option<String>,
    pub new: Option<String>,
    /// Whether they agree.
    pub same: bool,
}

fn parse<T: serde::de::DeserializeOwned>(
    rec: &Recording,
    name: &str,
    text: &str,
) -> Result<T, ViewError> {
    serde_json::from_str(text).map_err(|e| {
        ViewError::new(format!(
            "{}: '/config' attribute '{name}' is not a valid description: {e}",
            rec.path.display()
        ))
    })
}

fn json_value(text: &str) -> serde_json::Value {
    serde_json::from_str(text).unwrap_or_else(|_| serde_json::Value::String(text.to_owned()))
}

fn phase_name(row: &EventRow) -> String {
    PHASE_CODES
        .get(usize::from(row.phase))
        .map_or_else(|| format!("phase {}", row.phase), |s| (*s).to_owned())
}

fn joint_name(j: Joint) -> &'static str {
    match j {
        Joint::Waist => "waist",
        Joint::Shoulder => "shoulder",
        Joint::Elbow => "elbow",
    }
}

/// Poses along a single-joint motion from `a` to `b` (a lone pose where there is no
/// `a`), one per [`FRAME_STEP_DEG`] of the largest joint change, at most `most_frames`.
fn interpolate(arm: &ArmConfig, a: Option<Joints>, b: Joints, most_frames: usize) -> Vec<Pose> {
    let Some(a) = a else {
        return vec![Pose::of(arm, &b)];
    };
    let d = b - a;
    let most = [d.waist_rad, d.shoulder_rad, d.elbow_rad]
        .iter()
        .fold(0.0f64, |m, x| m.max(x.abs()))
        .to_degrees();
    // (Less a hair, so that 8° in 0.5° steps is 16 poses, not 17 by rounding.)
    let n = ((most / FRAME_STEP_DEG - 1e-9).ceil() as usize).clamp(1, most_frames.max(1));
    (1..=n)
        .map(|k| {
            let t = k as f64 / n as f64;
            Pose::of(
                arm,
                &Joints::new(
                    a.waist_rad + t * d.waist_rad,
                    a.shoulder_rad + t * d.shoulder_rad,
                    a.elbow_rad + t * d.elbow_rad,
                ),
            )
        })
        .collect()
}

/// The engine's estimate after each row (work-space angles), and its offset before the
/// row's fix: the recorded observations fed to the recorded engine, as long as it asks
/// for the recorded requests.
fn estimates(
    rec: &Recording,
    arm: &ArmConfig,
    target: &TargetDescriptor,
    engine: EngineConfig,
) -> Vec<Option<Joints>> {
    let s = rec.header.start_deg;
    let mut out = vec![None; rec.events.len()];
    let Ok(mut engine) = Engine::new(
        arm.clone(),
        target,
        engine,
        Joints::from_deg(s[0], s[1], s[2]),
    ) else {
        return out;
    };
    let mut previous = None;
    for (i, row) in rec.events.iter().enumerate() {
        let action = engine.next(previous.as_ref());
        if i > 0 {
            out[i - 1] = engine.estimate();
        }
        let asked = match action {
            Ok(Action::Request { request, phase }) => (phase, request),
            _ => return out,
        };
        let (Ok(phase), Ok(request), Ok(obs)) = (row.phase(), row.request(), row.observation())
        else {
            return out;
        };
        let same_kind = std::mem::discriminant(&asked.1) == std::mem::discriminant(&request);
        if asked.0 != phase || !same_kind {
            return out;
        }
        previous = Some(obs);
    }
    if let Some(last) = out.len().checked_sub(1) {
        // Feeding the last observation ends the run (or its error); the estimate holds.
        let _ = engine.next(previous.as_ref());
        out[last] = engine.estimate();
    }
    out
}

/// The target's printed areas in world mm, with line A's offset `e_mm`.
fn ink(t: &TargetDescriptor, e_mm: f64) -> Vec<Vec<[f64; 2]>> {
    let a = t.line_a.azimuth_deg.to_radians();
    let (s, c) = a.sin_cos();
    let side = t.line_a.body_side.sign();
    let world = |u: f64, v: f64| {
        let vs = side * v;
        [u * c - vs * s, u * s + vs * c]
    };
    let k = t.line_b.k_mm;
    let width = t.body.width_deg.to_radians();
    let centre_v = e_mm + k * (0.5 * width).tan();
    let (u0, u1) = (k - t.head.depth_mm, k);
    let (v0, v1) = (
        centre_v - 0.5 * t.head.length_mm,
        centre_v + 0.5 * t.head.length_mm,
    );
    let head = vec![world(u0, v0), world(u1, v0), world(u1, v1), world(u0, v1)];
    let (r0, r1) = (k - t.head.depth_mm, t.body.outer_radius_mm);
    let steps = 48;
    let mut body = Vec::with_capacity(2 * steps + 2);
    for i in 0..=steps {
        let phi = width * i as f64 / steps as f64;
        body.push(world(r0 * phi.cos(), e_mm + r0 * phi.sin()));
    }
    for i in (0..=steps).rev() {
        let phi = width * i as f64 / steps as f64;
        body.push(world(r1 * phi.cos(), e_mm + r1 * phi.sin()));
    }
    vec![head, body]
}

fn drawing(t: &TargetDescriptor, misplace_e_mm: f64, artwork_file: bool) -> TargetDrawing {
    let a = t.line_a.azimuth_deg.to_radians();
    let (s, c) = a.sin_cos();
    let side = t.line_a.body_side.sign();
    let world = |u: f64, v: f64| {
        let vs = side * v;
        [u * c - vs * s, u * s + vs * c]
    };
    let e = t.line_a.e_mm;
    let k = t.line_b.k_mm;
    let centre_v = e + k * (0.5 * t.body.width_deg.to_radians()).tan();
    TargetDrawing {
        name: t.name.clone(),
        k_mm: k,
        e_mm: e,
        ink: ink(t, e),
        line_a: [world(0.0, e), world(t.body.outer_radius_mm, e)],
        line_b: [
            world(k, centre_v - 0.5 * t.head.length_mm),
            world(k, centre_v + 0.5 * t.head.length_mm),
        ],
        misplaced_ink: (misplace_e_mm != 0.0).then(|| ink(t, e + misplace_e_mm)),
        misplace_e_mm,
        note: if artwork_file {
            "the descriptor's T (the run's sensor saw a printed or scanned artwork file placed on the surface; its SHA-256 is below)".into()
        } else {
            "the descriptor's T, as the artwork the sensor saw was rendered from it".into()
        },
    }
}

fn number(v: &serde_json::Value, path: &[&str]) -> Option<f64> {
    path.iter().try_fold(v, |v, k| v.get(k))?.as_f64()
}

fn summary_items(
    rec: &Recording,
    has_truth: bool,
    summary: &serde_json::Value,
    outcome: &serde_json::Value,
) -> Vec<SummaryItem> {
    let mut items = Vec::new();
    let mut push = |label: &str, value: String| {
        items.push(SummaryItem {
            label: label.into(),
            value,
        });
    };
    let status = rec
        .result
        .as_ref()
        .map_or("running (incomplete)", |r| r.status.as_str());
    push("status", status.to_owned());
    if let Some(r) = rec.result.as_ref().filter(|r| !r.error.is_empty()) {
        push("error", r.error.clone());
    }
    let pose = |v: &serde_json::Value, key: &str| -> Option<String> {
        let p = v.get(key)?;
        Some(format!(
            "waist {:.3}°  shoulder {:.3}°  elbow {:.3}°",
            p.get("waist_deg")?.as_f64()?,
            p.get("shoulder_deg")?.as_f64()?,
            p.get("elbow_deg")?.as_f64()?
        ))
    };
    let by = if has_truth {
        "true"
    } else {
        "by the rig's registers and offsets"
    };
    if let Some(p) = pose(summary, "final_pose") {
        push(&format!("final pose ({by})"), p);
    }
    if let (Some(x), Some(y)) = (
        number(summary, &["wrist_mm", "x"]),
        number(summary, &["wrist_mm", "y"]),
    ) {
        push(
            &format!("wrist W ({by})"),
            format!("X = {x:.4} mm  Y = {y:.4} mm"),
        );
    }
    if let (Some(x), Some(y)) = (
        number(summary, &["fixed_point", "wrist_mm", "x"]),
        number(summary, &["fixed_point", "wrist_mm", "y"]),
    ) {
        push("fixed point", format!("X = {x:.4} mm  Y = {y:.4} mm"));
    } else if let (Some(x), Some(y)) = (
        number(outcome, &["wrist", "radial_mm"]),
        number(outcome, &["wrist", "height_mm"]),
    ) {
        push("fixed point", format!("X = {x:.4} mm  Y = {y:.4} mm"));
    }
    if let (Some(x), Some(y)) = (
        number(summary, &["error_um", "x"]),
        number(summary, &["error_um", "y"]),
    ) {
        push(
            &format!("residual (W {by} − fixed point)"),
            format!("x = {x:+.4} µm  y = {y:+.4} µm"),
        );
    }
    if let (Some(w), Some(s), Some(e)) = (
        number(outcome, &["offsets", "waist_rad"]),
        number(outcome, &["offsets", "shoulder_rad"]),
        number(outcome, &["offsets", "elbow_rad"]),
    ) {
        push(
            "offsets to apply (registers + offsets = work-space angles)",
            format!(
                "waist {:+.4}°  shoulder {:+.4}°  elbow {:+.4}°",
                w.to_degrees(),
                s.to_degrees(),
                e.to_degrees()
            ),
        );
    }
    for (label, key, unit) in [
        ("cycles after the first step 2", "cycles", ""),
        ("requests", "requests", ""),
        ("seeks", "seeks", ""),
        ("half-steps moved", "half_steps_moved", ""),
        ("sensor evaluations", "sensor_evaluations", ""),
        ("wall time", "wall_time_s", " s"),
    ] {
        let v = summary.get(key).or_else(|| outcome.get(key));
        if let Some(v) = v.filter(|v| v.is_number()) {
            push(label, format!("{v}{unit}"));
        }
    }
    items.push(SummaryItem {
        label: "events recorded".into(),
        value: rec.events.len().to_string(),
    });
    items
}

impl RunView {
    /// The view of `rec`; `file` describes the file it came from.
    pub fn new(rec: &Recording, file: FileInfo) -> Result<Self, ViewError> {
        let h = &rec.header;
        let arm: ArmConfig = parse(rec, "arm_json", &h.arm_json)?;
        let target: TargetDescriptor = parse(rec, "target_json", &h.target_json)?;
        let engine: EngineConfig = parse(rec, "engine_json", &h.engine_json)?;
        let sensor = json_value(&h.sensor_json);
        let run = json_value(&h.run_json);
        let (outcome, summary) = match &rec.result {
            Some(r) => (json_value(&r.outcome_json), json_value(&r.summary_json)),
            None => (serde_json::json!({}), serde_json::json!({})),
        };
        let estimates = estimates(rec, &arm, &target, engine.clone());
        let estimate_complete = estimates.iter().all(Option::is_some);
        let fixed_point_mm = match (
            number(&outcome, &["wrist", "radial_mm"]),
            number(&outcome, &["wrist", "height_mm"]),
        ) {
            (Some(x), Some(y)) => Some([x, y]),
            _ => None,
        };

        let mut requests = Vec::with_capacity(rec.events.len());
        let mut fixes = Vec::new();
        let mut cycles = Vec::new();
        let keep = drawn_rows(rec, &arm);
        let drawn_requests = keep.iter().filter(|k| **k).count();
        // A long recording's drawn requests are not one motion apart: one pose each.
        let per_request = if drawn_requests < rec.events.len() {
            1
        } else {
            (MAX_FRAMES / drawn_requests.max(1)).clamp(1, MAX_FRAMES_PER_REQUEST)
        };
        let mut previous_truth: Option<Joints> = None;
        let mut previous_estimate: Option<(Joints, Joints)> = None; // (estimate, registers)
        for (i, row) in rec.events.iter().enumerate() {
            let phase = row
                .phase()
                .map_err(|e| ViewError::new(format!("row {i}: {e}")))?;
            let request = row
                .request()
                .map_err(|e| ViewError::new(format!("row {i}: {e}")))?;
            let registers = Joints::new(row.reg_waist_rad, row.reg_shoulder_rad, row.reg_elbow_rad);
            let truth = row.truth();
            let estimate = estimates[i];
            let drawn = keep[i];
            // The motion: the truth as it went; the estimate with the offset it had
            // before this request's fix, then where the fix put it.
            let truth_path = truth
                .filter(|_| drawn)
                .map(|t| interpolate(&arm, previous_truth, t, per_request));
            let estimate_path = estimate.filter(|_| drawn).map(|e| {
                let mut path = match previous_estimate {
                    Some((pe, pr)) => {
                        interpolate(&arm, Some(pe), registers + (pe - pr), per_request - 1)
                    }
                    None => vec![],
                };
                let end = Pose::of(&arm, &e);
                if path.last() != Some(&end) {
                    path.push(end);
                }
                path
            });
            let n = truth_path
                .as_ref()
                .map_or(0, Vec::len)
                .max(estimate_path.as_ref().map_or(0, Vec::len))
                .max(1);
            let at = |p: &Option<Vec<Pose>>, k: usize| {
                p.as_ref().and_then(|v| {
                    // Spread the shorter path over the longer one's frames.
                    let m = v.len();
                    (m > 0).then(|| v[((k + 1) * m).div_ceil(n).saturating_sub(1).min(m - 1)])
                })
            };
            let frames = (0..n)
                .map(|k| Frame {
                    truth: at(&truth_path, k),
                    estimate: at(&estimate_path, k),
                })
                .collect();
            let (kind, joint, until) = match request {
                Request::Read => ("read", None, None),
                Request::Roll { .. } => ("roll", None, None),
                Request::Move { joint, .. } => ("move", Some(joint_name(joint)), None),
                Request::Seek(s) => (
                    "seek",
                    Some(joint_name(s.joint)),
                    Some(match s.until {
                        Until::Fired => "fired",
                        Until::Released => "released",
                    }),
                ),
            };
            let obs = row
                .observation()
                .map_err(|e| ViewError::new(format!("row {i}: {e}")))?;
            let truth_pose = truth.map(|t| Pose::of(&arm, &t));
            let estimate_pose = estimate.map(|e| Pose::of(&arm, &e));
            let found = matches!(obs.seek, Some(SeekOutcome::Found { .. }));
            let fix = match phase {
                Phase::WaistFindLineA => Some(("line A".to_owned(), None)),
                Phase::Step1(c) => Some(("step 1".to_owned(), Some(c))),
                Phase::Step2(c) => Some(("step 2".to_owned(), Some(c))),
                Phase::PreciseElbowToHead => Some(("precise waist: head".to_owned(), None)),
                _ => None,
            };
            if let (Some((kind, cycle)), true) = (fix, found) {
                fixes.push(FixView {
                    index: row.index,
                    kind,
                    cycle,
                    truth: truth_pose,
                    estimate: estimate_pose,
                });
            }
            if let Phase::Step2(c) = phase {
                let tw = truth
                    .map(|t| arm.wrist(&t))
                    .map(|w| [w.radial_mm, w.height_mm]);
                let ew = estimate
                    .map(|e| arm.wrist(&e))
                    .map(|w| [w.radial_mm, w.height_mm]);
                let (by, w) = match (tw, ew) {
                    (Some(w), _) => ("truth", Some(w)),
                    (None, Some(w)) => ("estimate", Some(w)),
                    _ => ("", None),
                };
                cycles.push(CycleView {
                    cycle: c,
                    index: row.index,
                    truth_wrist_mm: tw,
                    estimate_wrist_mm: ew,
                    residual_um: match (w, fixed_point_mm) {
                        (Some(w), Some(f)) => {
                            Some([1000.0 * (w[0] - f[0]), 1000.0 * (w[1] - f[1])])
                        }
                        _ => None,
                    },
                    residual_by: by,
                });
            }
            if !drawn {
                continue;
            }
            requests.push(RequestView {
                index: row.index,
                time_s: row.time_s,
                phase: phase_name(row),
                cycle: row.cycle,
                phase_text: phase.to_string(),
                kind,
                joint,
                delta_deg: row.delta_rad.to_degrees(),
                until,
                text: request.to_string(),
                registers_deg: [
                    row.reg_waist_rad.to_degrees(),
                    row.reg_shoulder_rad.to_degrees(),
                    row.reg_elbow_rad.to_degrees(),
                ],
                half_steps: [
                    row.reg_waist_half_steps,
                    row.reg_shoulder_half_steps,
                    row.reg_elbow_half_steps,
                ],
                fired: obs.fired,
                seek: match obs.seek {
                    None => None,
                    Some(SeekOutcome::Found { .. }) => Some("found"),
                    Some(SeekOutcome::Exhausted) => Some("exhausted"),
                },
                travel_deg: match obs.seek {
                    Some(SeekOutcome::Found { travel_rad }) => Some(travel_rad.to_degrees()),
                    _ => None,
                },
                signal_v: obs.signal_v,
                truth: truth_pose,
                estimate: estimate_pose,
                frames,
            });
            if truth.is_some() {
                previous_truth = truth;
            }
            if let Some(e) = estimate {
                previous_estimate = Some((e, registers));
            }
        }

        let drawn = Drawn {
            requests_total: rec.events.len(),
            fixes_total: fixes.len(),
            cycles_total: cycles.len(),
            requests: requests.len(),
            fixes: fixes.len().min(MAX_DRAWN_FIXES),
            cycles: cycles.len().min(MAX_DRAWN_FIXES),
        };
        let fixes = spread(fixes, MAX_DRAWN_FIXES);
        let cycles = spread(cycles, MAX_DRAWN_FIXES);
        let has_truth = rec.events.iter().any(|r| r.truth().is_some());
        let misplace_e_mm = number(&summary, &["misplace_e_mm"])
            .or_else(|| number(&run, &["misplace_e_mm"]))
            .unwrap_or(0.0);
        let artwork_file = run.get("artwork").is_some_and(|a| !a.is_null());
        let result = rec.result.as_ref();
        Ok(Self {
            file,
            schema_version: rec.schema_version,
            software: rec.software.clone(),
            complete: rec.complete,
            status: result.map_or("running".into(), |r| r.status.clone()),
            error: result
                .filter(|r| !r.error.is_empty())
                .map(|r| r.error.clone()),
            rig: h.rig.clone(),
            sensor: h.sensor.clone(),
            seed: h.seed,
            start_deg: h.start_deg,
            hashes: Hashes {
                target_sha256: h.target_sha256.clone(),
                artwork_sha256: h.artwork_sha256.clone(),
                events_sha256: events_sha256(&rec.events),
            },
            arm: ArmGeometry {
                l1_mm: arm.l1_mm,
                l2_mm: arm.l2_mm,
                l3_mm: arm.l3_mm,
                h_mm: arm.h_mm,
            },
            target: drawing(&target, misplace_e_mm, artwork_file),
            trigger: Trigger {
                height_mm: number(&sensor, &["trigger_height_mm"])
                    .or(Some(engine.trigger_height_mm)),
                v_on: number(&sensor, &["v_on"]),
                v_off: number(&sensor, &["v_off"]),
            },
            has_truth,
            estimate_complete,
            requests,
            fixes,
            cycles,
            fixed_point_mm,
            line_b_radial_mm: number(&outcome, &["line_b_radial_mm"]),
            summary: summary_items(rec, has_truth, &summary, &outcome),
            config: vec![
                ("arm".into(), json_value(&h.arm_json)),
                ("target".into(), json_value(&h.target_json)),
                ("engine".into(), json_value(&h.engine_json)),
                ("sensor".into(), sensor),
                ("run".into(), run),
                ("outcome".into(), outcome),
                ("summary".into(), summary),
            ],
            replay: None,
            drawn,
        })
    }

    /// Adds a replay's comparison: the recorded and the new requests side by side, up to
    /// and at the first difference.
    pub fn with_replay(mut self, rec: &Recording, replay: &Replay) -> Self {
        let recorded = |i: usize| -> Option<String> {
            let r = rec.events.get(i)?;
            Some(format!("{}: {}", r.phase().ok()?, r.request().ok()?))
        };
        let (diverged_at, why, estimate_deg, new_at) = match &replay.detail {
            ReplayDetail::Diverged {
                index,
                why,
                new,
                estimate,
                ..
            } => (
                Some(*index),
                why.clone(),
                estimate.map(|e| [e.waist_deg, e.shoulder_deg, e.elbow_deg]),
                Some(new.map_or(
                    "(the engine asked nothing more: it finished or stopped)".to_owned(),
                    |n| n.to_string(),
                )),
            ),
            ReplayDetail::RecordingEnded {
                next,
                recorded_error,
            } => (
                None,
                format!(
                    "the recording ended while the engine asked for more (next: {next}){}",
                    recorded_error
                        .as_ref()
                        .map_or(String::new(), |e| format!("; the run stopped: {e}"))
                ),
                None,
                None,
            ),
            ReplayDetail::Stopped { error, .. } => (
                None,
                format!("the engine stopped as recorded: {error}"),
                None,
                None,
            ),
            ReplayDetail::Finished { differences, .. } => (
                None,
                if differences.is_empty() {
                    "the engine finished with the recorded result".to_owned()
                } else {
                    format!("the result differs: {}", differences.join("; "))
                },
                None,
                None,
            ),
        };
        let upto = diverged_at.map_or(replay.matched, |d| d + 1);
        let rows = (upto.saturating_sub(MAX_REPLAY_ROWS)..upto)
            .map(|i| {
                let rec_text = recorded(i);
                if Some(i) == diverged_at {
                    ReplayRow {
                        index: i,
                        recorded: rec_text.or(Some("(the recording has no more requests)".into())),
                        new: new_at.clone(),
                        same: false,
                    }
                } else {
                    ReplayRow {
                        index: i,
                        new: rec_text.clone(),
                        recorded: rec_text,
                        same: true,
                    }
                }
            })
            .collect();
        self.replay = Some(ReplayView {
            status: match replay.status {
                ReplayStatus::Matches => "matches".into(),
                ReplayStatus::Diverged => "diverged".into(),
                ReplayStatus::Differs => "differs".into(),
            },
            matched: replay.matched,
            recorded_requests: replay.recorded_requests,
            tolerance_deg: replay.tolerance_deg,
            diverged_at,
            why,
            estimate_deg,
            rows,
        });
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn inside(poly: &[[f64; 2]], p: [f64; 2]) -> bool {
        let mut inside = false;
        let mut j = poly.len() - 1;
        for i in 0..poly.len() {
            let ([xi, yi], [xj, yj]) = (poly[i], poly[j]);
            if (yi > p[1]) != (yj > p[1]) && p[0] < (xj - xi) * (p[1] - yi) / (yj - yi) + xi {
                inside = !inside;
            }
            j = i;
        }
        inside
    }

    #[test]
    fn the_drawn_ink_is_where_the_target_is_dark() {
        for e in [0.0, 3.0] {
            let mut t = TargetDescriptor::teachmover_t();
            t.line_a.e_mm = e;
            t.line_a.azimuth_deg = 7.0;
            let polys = ink(&t, e);
            let (mut dark, mut checked) = (0, 0);
            // A grid offset from every round edge.
            for i in 0..300 {
                for k in 0..200 {
                    let p = [-10.0 + 0.9137 * f64::from(i), -60.0 + 0.8731 * f64::from(k)];
                    let drawn = polys.iter().any(|q| inside(q, p));
                    assert_eq!(drawn, t.is_dark(p), "e = {e}, at {p:?}");
                    dark += usize::from(drawn);
                    checked += 1;
                }
            }
            assert!(dark > checked / 50, "{dark} of {checked}");
        }
    }

    #[test]
    fn a_motion_is_drawn_from_its_start_to_its_end() {
        let arm = ArmConfig::teachmover();
        let a = Joints::from_deg(-8.0, 38.0, 277.0);
        let b = Joints::from_deg(-8.0, 30.0, 277.0);
        let poses = interpolate(&arm, Some(a), b, MAX_FRAMES_PER_REQUEST);
        assert_eq!(poses.len(), 16, "one pose per 0.5°");
        assert_eq!(poses.last(), Some(&Pose::of(&arm, &b)));
        assert!((poses[0].joints_deg[1] - 37.5).abs() < 1e-9);
        assert_eq!(interpolate(&arm, None, b, 40), vec![Pose::of(&arm, &b)]);
        // A long motion is capped.
        let c = Joints::from_deg(20.0, 38.0, 277.0);
        assert_eq!(
            interpolate(&arm, Some(a), c, MAX_FRAMES_PER_REQUEST).len(),
            MAX_FRAMES_PER_REQUEST
        );
        assert_eq!(interpolate(&arm, Some(a), c, 1).len(), 1);
    }
}

#[cfg(test)]
mod long_tests {
    use super::*;

    /// A recording of the schema's most rows: the fixture's run repeated.
    fn longest() -> Recording {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../fixtures/ideal-sim-backlash-rereads.h5");
        let mut rec = Recording::open(&path).unwrap();
        let one = rec.events.clone();
        let span = one.last().unwrap().time_s + 0.01;
        rec.events = (0..coincide_record::MAX_ROWS)
            .map(|i| {
                let mut r = one[i % one.len()];
                r.index = i as u32;
                r.time_s += span * (i / one.len()) as f64;
                r
            })
            .collect();
        rec
    }

    #[test]
    fn a_page_of_the_schemas_most_rows_stays_within_its_cap_and_says_what_it_dropped() {
        let rec = longest();
        let file = FileInfo {
            path: "long.h5".into(),
            bytes: None,
            sha256: None,
        };
        let view = RunView::new(&rec, file).unwrap();
        let d = view.drawn;
        assert_eq!(d.requests_total, coincide_record::MAX_ROWS);
        assert!(
            d.requests <= MAX_DRAWN_REQUESTS && d.requests > MAX_DRAWN_REQUESTS * 3 / 4,
            "{d:?}"
        );
        assert!(!d.is_whole());
        assert_eq!(view.requests.len(), d.requests);
        assert!(view.fixes.len() <= MAX_DRAWN_FIXES && view.cycles.len() <= MAX_DRAWN_FIXES);
        // In order, the first and the last row among them.
        assert!(view.requests.windows(2).all(|w| w[0].index < w[1].index));
        assert_eq!(view.requests[0].index, 0);
        assert_eq!(
            view.requests.last().map(|r| r.index as usize),
            Some(coincide_record::MAX_ROWS - 1)
        );
        // Every trigger state and every register's extremes are still drawn.
        for k in 0..3 {
            let all = |f: fn(f64, f64) -> f64| {
                rec.events
                    .iter()
                    .map(|r| [r.reg_waist_rad, r.reg_shoulder_rad, r.reg_elbow_rad][k].to_degrees())
                    .fold(f64::NAN, f)
            };
            let drawn = |f: fn(f64, f64) -> f64| {
                view.requests
                    .iter()
                    .map(|r| r.registers_deg[k])
                    .fold(f64::NAN, f)
            };
            assert_eq!(all(f64::min), drawn(f64::min), "register {k}");
            assert_eq!(all(f64::max), drawn(f64::max), "register {k}");
        }
        assert!(view.requests.iter().any(|r| r.fired) && view.requests.iter().any(|r| !r.fired));
        let html = crate::run_page(&view).unwrap();
        assert!(html.len() <= PAGE_CAP_BYTES, "{} bytes", html.len());
        eprintln!(
            "the page of {} rows: {} bytes",
            d.requests_total,
            html.len()
        );
        // A short recording is whole.
        let mut short = rec.clone();
        short.events.truncate(39);
        let file = FileInfo {
            path: "short.h5".into(),
            bytes: None,
            sha256: None,
        };
        assert!(RunView::new(&short, file).unwrap().drawn.is_whole());
    }

    #[test]
    fn spread_keeps_the_first_and_the_last_evenly() {
        assert_eq!(spread((0..10).collect(), 4), vec![0, 3, 6, 9]);
        assert_eq!(spread((0..3).collect(), 4), vec![0, 1, 2]);
        assert_eq!(spread((0..1000).collect::<Vec<_>>(), 1000).len(), 1000);
        assert_eq!(spread((0..1001).collect::<Vec<_>>(), 1000).len(), 1000);
    }
}
