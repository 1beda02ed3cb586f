//! A recording fed back to the current engine ([`replay_recorded`]), or its
//! configuration simulated again ([`resimulate`]), with typed differences.

use std::io::Write;
use std::path::PathBuf;

use coincide_arm::{ArmConfig, Joints};
use coincide_engine::{Engine, EngineConfig, Outcome, Phase, Request};
use coincide_record::{replay as replay_events, Recording, ReplayEnd};
use coincide_target::TargetDescriptor;
use serde::{Deserialize, Serialize};

use crate::report::{PlaneMm, PoseDeg};
use crate::{execute, Backend, Error, FailureReport, RigKind, RunOptions, RunReport, RunSpec};

fn parse<T: serde::de::DeserializeOwned>(
    r: &Recording,
    name: &str,
    text: &str,
) -> Result<T, Error> {
    serde_json::from_str(text).map_err(|e| Error::Recording {
        path: r.path.clone(),
        why: format!("'/config' attribute '{name}' is not a valid description: {e}"),
    })
}

/// Whether a replay or a re-simulation agrees with its recording.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ReplayStatus {
    Matches,
    /// The replayed engine parted from the recording.
    Diverged,
    /// The re-simulation ended differently.
    Differs,
}

/// A request and the phase it was made in.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RequestAt {
    pub phase: Phase,
    pub request: Request,
}

impl RequestAt {
    fn of(p: Option<(Phase, Request)>) -> Option<Self> {
        p.map(|(phase, request)| Self { phase, request })
    }
}

impl std::fmt::Display for RequestAt {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.phase, self.request)
    }
}

/// A value a [`Difference`] shows.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Shown {
    /// First: an integer reads back as a count, not as a number (every `f64` prints
    /// with a decimal point, which an `i64` refuses).
    Count(i64),
    Number(f64),
    Text(String),
    /// The recording has the field and the engine none, or the other way round.
    Absent,
}

/// Where a replay's result or a re-simulation differs from its recording: the field, the
/// value recorded, the value now, and the unit both are in.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Difference {
    /// The field, as a path into the outcome or the report (`pose.waist_rad`,
    /// `final_pose.elbow_deg`, `edges[3].readings`).
    pub field: String,
    pub recorded: Shown,
    pub now: Shown,
    /// `rad`, `deg`, `um`, `mm`, `half-steps`, or empty.
    pub unit: String,
}

impl Difference {
    fn number(field: impl Into<String>, recorded: f64, now: f64, unit: &'static str) -> Self {
        Self {
            field: field.into(),
            recorded: Shown::Number(recorded),
            now: Shown::Number(now),
            unit: unit.to_owned(),
        }
    }

    fn count(field: impl Into<String>, recorded: i64, now: i64, unit: &'static str) -> Self {
        Self {
            field: field.into(),
            recorded: Shown::Count(recorded),
            now: Shown::Count(now),
            unit: unit.to_owned(),
        }
    }

    fn text(field: impl Into<String>, recorded: impl Into<String>, now: impl Into<String>) -> Self {
        Self {
            field: field.into(),
            recorded: Shown::Text(recorded.into()),
            now: Shown::Text(now.into()),
            unit: String::new(),
        }
    }
}

impl std::fmt::Display for Difference {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let show = |v: &Shown| match (v, self.unit.as_str()) {
            (Shown::Number(x), "rad") => format!("{x:.12} rad"),
            (Shown::Number(x), "deg") => format!("{x:.9}°"),
            (Shown::Number(x), "um") => format!("{x:+.3} µm"),
            (Shown::Number(x), "mm") => format!("{x:.9} mm"),
            (Shown::Number(x), _) => format!("{x}"),
            (Shown::Count(n), "") => n.to_string(),
            (Shown::Count(n), unit) => format!("{n} {unit}"),
            (Shown::Text(t), _) => format!("{t:?}"),
            (Shown::Absent, _) => "none".into(),
        };
        write!(
            f,
            "{}: recorded {}, now {}",
            self.field,
            show(&self.recorded),
            show(&self.now)
        )
    }
}

/// How the engine's run under the replay ended.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum ReplayDetail {
    /// The engine's request `index` parted from the recorded one.
    Diverged {
        index: usize,
        why: String,
        recorded: Option<RequestAt>,
        new: Option<RequestAt>,
        /// The engine's pose estimate then.
        estimate: Option<PoseDeg>,
    },
    /// The recording ended while the engine had more requests: an incomplete
    /// recording, or a run that stopped on a rig error (`recorded_error`).
    RecordingEnded {
        next: RequestAt,
        recorded_error: Option<String>,
    },
    /// The engine stopped with `error` (as recorded, where the statuses match).
    Stopped {
        error: String,
        recorded_error: Option<String>,
    },
    /// The engine finished; `differences` lists where its result differs from the
    /// recorded outcome beyond the tolerance.
    Finished {
        differences: Vec<Difference>,
        pose: PoseDeg,
        offsets: PoseDeg,
        /// The recorded run's error, where it stopped instead.
        #[serde(skip)]
        recorded_error: Option<String>,
    },
}

/// The replay of a recording's observations.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Replay {
    pub file: PathBuf,
    pub software: String,
    pub complete: bool,
    pub recorded_requests: usize,
    pub matched: usize,
    pub status: ReplayStatus,
    /// The tolerance on rotations the requests were compared with (deg).
    pub tolerance_deg: f64,
    #[serde(flatten)]
    pub detail: ReplayDetail,
}

/// Feeds the recorded observations to the current engine and compares its requests
/// with the recorded ones, rotations within `tolerance_deg`.
pub fn replay_recorded(rec: &Recording, tolerance_deg: f64) -> Result<Replay, Error> {
    if !(tolerance_deg.is_finite() && tolerance_deg >= 0.0) {
        return Err(Error::out_of_range(
            "--tolerance",
            tolerance_deg,
            "a non-negative angle in degrees",
        ));
    }
    let arm: ArmConfig = parse(rec, "arm_json", &rec.header.arm_json)?;
    let target: TargetDescriptor = parse(rec, "target_json", &rec.header.target_json)?;
    let engine: EngineConfig = parse(rec, "engine_json", &rec.header.engine_json)?;
    let s = rec.header.start_deg;
    let start = Joints::from_deg(s[0], s[1], s[2]);
    check_run_json(rec)?;
    let mut engine =
        Engine::new(arm.clone(), &target, engine, start).map_err(|e| Error::Recording {
            path: rec.path.clone(),
            why: format!("the recorded configuration is refused: {e}"),
        })?;
    let tol = tolerance_deg.to_radians();
    let rep = replay_events(&mut engine, &rec.events, &arm, tol);
    let recorded_error = rec
        .result
        .as_ref()
        .filter(|r| r.status == "error")
        .map(|r| r.error.clone());
    let (ok, detail) = match rep.end {
        ReplayEnd::Diverged(d) => (
            false,
            ReplayDetail::Diverged {
                index: d.index,
                why: d.why,
                recorded: RequestAt::of(d.recorded),
                new: RequestAt::of(d.new),
                estimate: d.estimate.as_ref().map(PoseDeg::from),
            },
        ),
        // A complete recording that ran out: the run stopped on a rig error (its failed
        // request has no observation), or the recording lost rows.
        ReplayEnd::RecordingEnded { next } => (
            !rec.complete || recorded_error.is_some(),
            ReplayDetail::RecordingEnded {
                next: RequestAt {
                    phase: next.0,
                    request: next.1,
                },
                recorded_error,
            },
        ),
        ReplayEnd::Failed(e) => {
            let recorded = rec.result.as_ref().map(|r| r.error.clone());
            (
                recorded.as_ref().is_none_or(|r| *r == e.to_string()),
                ReplayDetail::Stopped {
                    error: e.to_string(),
                    recorded_error: recorded,
                },
            )
        }
        ReplayEnd::Finished(outcome) => {
            let recorded = rec.result.as_ref().map(|r| r.outcome_json.as_str());
            let differences = compare_outcome(recorded, &outcome, tol);
            (
                differences.is_empty() && recorded_error.is_none(),
                ReplayDetail::Finished {
                    differences,
                    pose: (&outcome.pose).into(),
                    offsets: (&outcome.offsets).into(),
                    recorded_error,
                },
            )
        }
    };
    Ok(Replay {
        file: rec.path.clone(),
        software: rec.software.clone(),
        complete: rec.complete,
        recorded_requests: rep.recorded,
        matched: rep.matched,
        tolerance_deg,
        status: if ok {
            ReplayStatus::Matches
        } else {
            ReplayStatus::Diverged
        },
        detail,
    })
}

/// A recording's `run_json`: `{}`, or a run specification that agrees with the rest of
/// the header (rig, seed, start estimate).
fn check_run_json(rec: &Recording) -> Result<(), Error> {
    let text = rec.header.run_json.trim();
    if text.is_empty() || text == "{}" {
        return Ok(());
    }
    let spec: RunSpec = parse(rec, "run_json", text)?;
    let h = &rec.header;
    let mut differs = Vec::new();
    if spec.rig.name() != h.rig {
        differs.push(format!(
            "rig '{}' (the header says '{}')",
            spec.rig.name(),
            h.rig
        ));
    }
    if spec.seed != h.seed {
        differs.push(format!("seed {} (the header says {})", spec.seed, h.seed));
    }
    if spec.start_deg != h.start_deg {
        differs.push(format!(
            "start {:?} (the header says {:?})",
            spec.start_deg, h.start_deg
        ));
    }
    if differs.is_empty() {
        Ok(())
    } else {
        Err(Error::Recording {
            path: rec.path.clone(),
            why: format!(
                "'/config' attribute 'run_json' disagrees with the recording's header: {}",
                differs.join(", ")
            ),
        })
    }
}

/// Whether `a` and `b` agree within `tol`: false where either is NaN.
fn within(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

/// The engine's outcome as a recording keeps it (`/result` attribute `outcome_json`):
/// every field the engine reports, those an older engine did not report absent, and any
/// the engine no longer reports kept by name.
#[derive(Debug, Deserialize)]
struct RecordedOutcome {
    pose: Joints,
    offsets: Joints,
    #[serde(default)]
    cycles: Option<u32>,
    #[serde(default)]
    wrist: Option<coincide_arm::PlanePoint>,
    #[serde(default)]
    registers: Option<Joints>,
    #[serde(default)]
    line_b_radial_mm: Option<f64>,
    #[serde(default)]
    requests: Option<u32>,
    #[serde(default)]
    seeks: Option<u32>,
    #[serde(default)]
    edges: Option<Vec<coincide_engine::EdgeReport>>,
    #[serde(flatten)]
    other: std::collections::BTreeMap<String, serde::de::IgnoredAny>,
}

/// Joints' differences beyond `tol` (rad, and a relative 1e-12).
fn joint_differences(name: &str, old: &Joints, new: &Joints, tol: f64, out: &mut Vec<Difference>) {
    for (key, x, v) in [
        ("waist_rad", old.waist_rad, new.waist_rad),
        ("shoulder_rad", old.shoulder_rad, new.shoulder_rad),
        ("elbow_rad", old.elbow_rad, new.elbow_rad),
    ] {
        if !within(x, v, tol + 1e-12 * x.abs().max(v.abs())) {
            out.push(Difference::number(format!("{name}.{key}"), x, v, "rad"));
        }
    }
}

/// The differences between a recorded outcome and a new one, beyond `tol` (rad; other
/// numbers within `tol` and a relative 1e-12; counts and names exactly).
fn compare_outcome(recorded: Option<&str>, outcome: &Outcome, tol: f64) -> Vec<Difference> {
    let missing = |why: String| {
        vec![Difference {
            field: "outcome".into(),
            recorded: Shown::Text(why),
            now: Shown::Absent,
            unit: String::new(),
        }]
    };
    let Some(text) = recorded else {
        return missing("the recording has no outcome to compare with".into());
    };
    let r: RecordedOutcome = match serde_json::from_str(text) {
        Ok(r) => r,
        Err(e) => return missing(format!("the recorded outcome does not read: {e}")),
    };
    let mut out = Vec::new();
    joint_differences("pose", &r.pose, &outcome.pose, tol, &mut out);
    joint_differences("offsets", &r.offsets, &outcome.offsets, tol, &mut out);
    if !out.is_empty() {
        return out;
    }
    // Every other field of the recorded outcome, as the engine reports it now.
    let number = |field: &str, x: f64, y: f64, unit, out: &mut Vec<Difference>| {
        if !within(x, y, tol + 1e-12 * x.abs().max(y.abs())) {
            out.push(Difference::number(field, x, y, unit));
        }
    };
    let count = |field: &str, x: u32, y: u32, out: &mut Vec<Difference>| {
        if x != y {
            out.push(Difference::count(field, x.into(), y.into(), ""));
        }
    };
    if let Some(c) = r.cycles {
        count("cycles", c, outcome.cycles, &mut out);
    }
    if let Some(w) = r.wrist {
        number(
            "wrist.radial_mm",
            w.radial_mm,
            outcome.wrist.radial_mm,
            "mm",
            &mut out,
        );
        number(
            "wrist.height_mm",
            w.height_mm,
            outcome.wrist.height_mm,
            "mm",
            &mut out,
        );
    }
    if let Some(reg) = &r.registers {
        joint_differences("registers", reg, &outcome.registers, tol, &mut out);
    }
    if let Some(k) = r.line_b_radial_mm {
        number(
            "line_b_radial_mm",
            k,
            outcome.line_b_radial_mm,
            "mm",
            &mut out,
        );
    }
    if let Some(n) = r.requests {
        count("requests", n, outcome.requests, &mut out);
    }
    if let Some(n) = r.seeks {
        count("seeks", n, outcome.seeks, &mut out);
    }
    if let Some(edges) = &r.edges {
        if edges.len() != outcome.edges.len() {
            out.push(Difference::count(
                "edges",
                edges.len() as i64,
                outcome.edges.len() as i64,
                "entries",
            ));
        } else {
            for (i, (a, b)) in edges.iter().zip(&outcome.edges).enumerate() {
                if a.phase != b.phase {
                    out.push(Difference::text(
                        format!("edges[{i}].phase"),
                        a.phase.to_string(),
                        b.phase.to_string(),
                    ));
                }
                if a.joint != b.joint {
                    out.push(Difference::text(
                        format!("edges[{i}].joint"),
                        a.joint.to_string(),
                        b.joint.to_string(),
                    ));
                }
                count(
                    &format!("edges[{i}].readings"),
                    a.readings,
                    b.readings,
                    &mut out,
                );
                number(
                    &format!("edges[{i}].spread_deg"),
                    a.spread_deg,
                    b.spread_deg,
                    "deg",
                    &mut out,
                );
            }
        }
    }
    for name in r.other.keys() {
        out.push(Difference {
            field: name.clone(),
            recorded: Shown::Text("a value".into()),
            now: Shown::Absent,
            unit: String::new(),
        });
    }
    out
}

/// What a re-simulation accepts as equal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ResimulationTolerance {
    /// Final pose, per joint (deg).
    pub pose_deg: f64,
    /// The residual of the true wrist (µm).
    pub wrist_um: f64,
}

/// The parts of a recorded run report a re-simulation compares.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RecordedSummary {
    pub status: String,
    #[serde(default)]
    pub error: Option<String>,
    #[serde(default)]
    pub registers: Option<crate::PoseSteps>,
    #[serde(default)]
    pub final_pose: Option<PoseDeg>,
    #[serde(default)]
    pub error_um: Option<PlaneMm>,
}

/// The run made again: its report, or how it stopped.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum NewRun {
    Finished(Box<RunReport>),
    Stopped(FailureReport),
}

/// A recorded configuration simulated again, compared with its recorded report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Resimulation {
    pub file: PathBuf,
    pub rig: String,
    pub status: ReplayStatus,
    pub differences: Vec<Difference>,
    pub tolerance_deg: f64,
    pub tolerance_um: f64,
    /// The parts of the recorded report a re-simulation compares.
    pub recorded: RecordedSummary,
    pub new: NewRun,
}

/// Runs the recorded configuration again on the simulator (on `backend` instead of the
/// recorded one, if given) and compares: status, registers to the half-step, final
/// pose and wrist residual within `tol`.
pub fn resimulate(
    rec: &Recording,
    backend: Option<Backend>,
    tol: ResimulationTolerance,
    verbose: bool,
    notes: &mut dyn Write,
) -> Result<Resimulation, Error> {
    if !(tol.pose_deg.is_finite() && tol.pose_deg >= 0.0) {
        return Err(Error::out_of_range(
            "--tolerance",
            tol.pose_deg,
            "a non-negative angle in degrees",
        ));
    }
    if !(tol.wrist_um.is_finite() && tol.wrist_um >= 0.0) {
        return Err(Error::out_of_range(
            "--tolerance-um",
            tol.wrist_um,
            "a non-negative distance in micrometres",
        ));
    }
    let refuse = |why: &str| Error::Recording {
        path: rec.path.clone(),
        why: why.into(),
    };
    if rec.header.run_json.trim().is_empty() || rec.header.run_json.trim() == "{}" {
        return Err(refuse("the recording has no run description ('/config' attribute 'run_json'), so it cannot be simulated again; replay its observations instead (without --rig)"));
    }
    let mut spec: RunSpec = parse::<RunSpec>(rec, "run_json", &rec.header.run_json)?.upgrade();
    if spec.rig == RigKind::Live {
        return Err(refuse("a run on a robot cannot be simulated again from its configuration (the true start pose is unknown); replay its observations instead (without --rig)"));
    }
    if let Some(b) = backend {
        spec.backend = b;
    }
    let summary = rec
        .result
        .as_ref()
        .map(|r| r.summary_json.as_str())
        .filter(|t| !t.trim().is_empty())
        .ok_or_else(|| refuse("the recording has no result to compare with (it is incomplete, or has no '/result' summary_json)"))?;
    let recorded: RecordedSummary =
        serde_json::from_str(summary).map_err(|e| Error::Recording {
            path: rec.path.clone(),
            why: format!("'/result' summary_json is not a run report: {e}"),
        })?;
    let options = RunOptions {
        verbose,
        ..RunOptions::default()
    };
    let new = match execute(&spec, &options, notes, &mut |_| {}) {
        Ok(r) => NewRun::Finished(Box::new(r)),
        Err(e) => NewRun::Stopped(FailureReport::of(&e)),
    };
    let mut differs = Vec::new();
    match (&new, recorded.status.as_str()) {
        (NewRun::Finished(n), "ok") => {
            if let Some(r) = &recorded.registers {
                let (a, b) = (r.half_steps, n.registers.half_steps);
                for (j, x, y) in [
                    ("waist", a.waist, b.waist),
                    ("shoulder", a.shoulder, b.shoulder),
                    ("elbow", a.elbow, b.elbow),
                ] {
                    if x != y {
                        differs.push(Difference::count(
                            format!("registers.half_steps.{j}"),
                            x,
                            y,
                            "half-steps",
                        ));
                    }
                }
            }
            if let Some(p) = &recorded.final_pose {
                let q = n.final_pose;
                for (j, x, y) in [
                    ("waist", p.waist_deg, q.waist_deg),
                    ("shoulder", p.shoulder_deg, q.shoulder_deg),
                    ("elbow", p.elbow_deg, q.elbow_deg),
                ] {
                    if !within(x, y, tol.pose_deg) {
                        differs.push(Difference::number(
                            format!("final_pose.{j}_deg"),
                            x,
                            y,
                            "deg",
                        ));
                    }
                }
            }
            if let (Some(a), Some(b)) = (recorded.error_um, n.error_um) {
                for (axis, x, y) in [("x", a.x, b.x), ("y", a.y, b.y)] {
                    if !within(x, y, tol.wrist_um) {
                        differs.push(Difference::number(format!("error_um.{axis}"), x, y, "um"));
                    }
                }
            }
        }
        (NewRun::Stopped(n), "error") => {
            if recorded.error.as_deref() != Some(n.error.as_str()) {
                differs.push(Difference::text(
                    "error",
                    recorded.error.as_deref().unwrap_or(""),
                    n.error.as_str(),
                ));
            }
        }
        (NewRun::Finished(_), old) => {
            differs.push(Difference::text("status", old, "ok"));
        }
        (NewRun::Stopped(n), old) => {
            differs.push(Difference::text(
                "status",
                old,
                format!("error: {}", n.error),
            ));
        }
    }
    Ok(Resimulation {
        file: rec.path.clone(),
        rig: "sim".into(),
        status: if differs.is_empty() {
            ReplayStatus::Matches
        } else {
            ReplayStatus::Differs
        },
        differences: differs,
        tolerance_deg: tol.pose_deg,
        tolerance_um: tol.wrist_um,
        recorded,
        new,
    })
}

impl std::fmt::Display for Replay {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let (r, tolerance) = (self, self.tolerance_deg);
        let name = self.file.display();
        let text = {
            let incomplete = if r.complete {
                ""
            } else {
                " (the recording is incomplete: its writer stopped before the run ended)"
            };
            let request =
                |p: &Option<RequestAt>| p.as_ref().map_or("nothing".into(), |p| p.to_string());
            let ok = r.status == ReplayStatus::Matches;
            match &r.detail {
        ReplayDetail::Diverged {
            index,
            why,
            recorded,
            new,
            estimate,
        } => format!(
            "{name}: diverges at request {index}: {why}\n  recorded: {}\n  engine:   {}\n  engine estimate: {}",
            request(recorded),
            request(new),
            estimate.map_or("none yet".into(), |e| e.to_string())
        ),
        ReplayDetail::RecordingEnded {
            next,
            recorded_error,
        } => match recorded_error {
            _ if !r.complete => format!(
                "matches: {} requests{incomplete}; the engine's next request would be {next}",
                r.matched
            ),
            Some(e) => format!(
                "matches: {} requests; the recorded run stopped there with an error of the rig ({e}) while answering {next}",
                r.matched
            ),
            None => format!(
                "{name}: diverges at request {}: the recording ends, marked complete, but the engine goes on with {next}",
                r.matched
            ),
        },
        ReplayDetail::Stopped {
            error,
            recorded_error,
        } => {
            if ok {
                format!(
                    "matches: {} requests; the engine stops as recorded: {error}{incomplete}",
                    r.matched
                )
            } else {
                format!(
                    "{name}: the requests match ({}) but the engine now stops with: {error}\n  recorded: {}",
                    r.matched,
                    recorded_error.as_deref().unwrap_or("")
                )
            }
        }
        ReplayDetail::Finished {
            differences,
            recorded_error,
            ..
        } => match recorded_error {
            _ if ok => format!(
                "matches: {} requests; the result agrees (pose and offsets within {tolerance}°){incomplete}",
                r.matched
            ),
            Some(e) => format!(
                "{name}: the requests match ({}) but the engine now finishes; the recorded run stopped with: {e}",
                r.matched
            ),
            None => format!(
                "{name}: the requests match ({}) but the result differs: {}",
                r.matched,
                differences
                    .iter()
                    .map(ToString::to_string)
                    .collect::<Vec<_>>()
                    .join("; ")
            ),
        },
    }
        };
        f.write_str(&text)
    }
}

#[cfg(test)]
mod tests;
