//! A recorded run as the page shows it: [`RunView`], built from a
//! [`coincide_record::Recording`] (and, with `--replay`, a [`coincide_run::Replay`]).

use coincide_arm::{ArmConfig, Joints};
use coincide_engine::{EngineConfig, Phase, Request, SeekOutcome, Until};
use coincide_record::{events_sha256, Recording};
use coincide_run::{Replay, ReplayDetail, ReplayStatus};
use coincide_target::TargetDescriptor;
use serde::{Deserialize, Serialize};

use crate::ViewError;

mod extract;
#[cfg(test)]
mod long_tests;
mod recorded;
#[cfg(test)]
mod tests;

use extract::{drawing, drawn_rows, estimates, interpolate, joint_name, parse, phase_name, spread};
use recorded::{summary_items, ReportReading};
pub use recorded::{
    ConfigText, RecordedConfig, RecordedOutcome, RecordedReport, RecordedText, StoppedReport,
};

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
    /// The recording's configuration and result, read as their types; a text that does
    /// not read as its type (an older or foreign writer's) stays as it was written.
    pub config: RecordedConfig,
    /// The same texts exactly as recorded (what the page shows as recorded: a type
    /// reads an older text with today's names and defaults).
    pub texts: Vec<RecordedText>,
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
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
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
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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

impl RunView {
    /// The view of `rec`; `file` describes the file it came from.
    pub fn new(rec: &Recording, file: FileInfo) -> Result<Self, ViewError> {
        let h = &rec.header;
        let arm: ArmConfig = parse(rec, "arm_json", &h.arm_json)?;
        let target: TargetDescriptor = parse(rec, "target_json", &h.target_json)?;
        let engine: EngineConfig = parse(rec, "engine_json", &h.engine_json)?;
        let estimates = estimates(rec, &arm, &target, engine.clone());
        let estimate_complete = estimates.iter().all(Option::is_some);
        let config = RecordedConfig::read(rec, arm, target, engine);
        let (arm, target) = (&config.arm, &config.target);
        let report = ReportReading::of(rec);
        let fixed_point_mm = config.fixed_point_mm(&report);

        let mut requests = Vec::with_capacity(rec.events.len());
        let mut fixes = Vec::new();
        let mut cycles = Vec::new();
        let keep = drawn_rows(rec, arm);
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
                .map(|t| interpolate(arm, previous_truth, t, per_request));
            let estimate_path = estimate.filter(|_| drawn).map(|e| {
                let mut path = match previous_estimate {
                    Some((pe, pr)) => {
                        interpolate(arm, Some(pe), registers + (pe - pr), per_request - 1)
                    }
                    None => vec![],
                };
                let end = Pose::of(arm, &e);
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
            let truth_pose = truth.map(|t| Pose::of(arm, &t));
            let estimate_pose = estimate.map(|e| Pose::of(arm, &e));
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
            target: drawing(target, config.misplace_e_mm(&report), config.artwork_file()),
            trigger: config.trigger(),
            has_truth,
            estimate_complete,
            requests,
            fixes,
            cycles,
            fixed_point_mm,
            line_b_radial_mm: config.line_b_radial_mm(&report),
            summary: summary_items(rec, has_truth, &config, &report),
            config,
            texts: RecordedText::all(rec),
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
                    format!(
                        "the result differs: {}",
                        differences
                            .iter()
                            .map(ToString::to_string)
                            .collect::<Vec<_>>()
                            .join("; ")
                    )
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
