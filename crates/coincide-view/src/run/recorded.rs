//! The recording's texts read as their types: the arm, target and engine it ran with,
//! the sensor's report, the run's description, the engine's outcome and the run's
//! report (`/config` and `/result` attributes). An older or partial recording still
//! opens: a text that does not read as its type is kept as it was written.

use coincide_arm::{ArmConfig, Joints, PlanePoint};
use coincide_engine::{EdgeReport, EngineConfig};
use coincide_record::Recording;
use coincide_run::{FixedPoint, PlaneMm, PoseDeg, RunReport, RunSpec, SensorReport};
use coincide_target::TargetDescriptor;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use super::{SummaryItem, Trigger};

/// A JSON text of the recording: read as `T`, or (an older or foreign writer's text,
/// or not JSON at all) the text as it was written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum ConfigText<T> {
    Parsed(T),
    Text(String),
}

impl<T: DeserializeOwned> ConfigText<T> {
    /// `text` read as `T`, or kept as it is.
    pub fn of(text: &str) -> Self {
        serde_json::from_str(text).map_or_else(|_| Self::Text(text.to_owned()), Self::Parsed)
    }
}

impl<T> ConfigText<T> {
    /// The text as `T`, where it reads so.
    pub fn parsed(&self) -> Option<&T> {
        match self {
            Self::Parsed(t) => Some(t),
            Self::Text(_) => None,
        }
    }
}

/// The engine's outcome as a recording keeps it (`/result` attribute `outcome_json`,
/// a [`coincide_engine::Outcome`]): the fields an older engine did not report absent.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RecordedOutcome {
    /// Cycles after the first step 2.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cycles: Option<u32>,
    /// The coincidence pose in work-space angles (rad).
    pub pose: Joints,
    /// W at that pose (mm).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wrist: Option<PlanePoint>,
    /// The registers at the end (rad).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub registers: Option<Joints>,
    /// What to add to the registers to get work-space angles (rad).
    pub offsets: Joints,
    /// Line B's distance along the arm's plane (mm).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub line_b_radial_mm: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub requests: Option<u32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seeks: Option<u32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub edges: Option<Vec<EdgeReport>>,
}

/// What a stopped run's recording keeps as its report (a [`coincide_run::FailureReport`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StoppedReport {
    /// `error`.
    pub status: String,
    pub error: String,
    /// Whether the run was refused for its input.
    #[serde(default)]
    pub bad_input: bool,
    /// The rig's true pose where the run stopped, where it is known.
    #[serde(default)]
    pub pose: Option<PoseDeg>,
}

/// The run's report as a recording keeps it (`/result` attribute `summary_json`), where
/// it reads as this version's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum RecordedReport {
    /// A finished run's ([`RunReport`]).
    Finished(Box<RunReport>),
    /// A stopped run's.
    Stopped(StoppedReport),
}

/// The parts of a run's report (`summary_json`) the page's result shows, each where the
/// text has it: a report of this version or an older one, a stopped run's (none of
/// them), or a text that is not a report (none).
///
/// Each field is read on its own: one that does not read as its type (a foreign
/// writer's `null`, a string) is absent, and the others still show.
#[derive(Debug, Clone, Copy, Default, PartialEq, Deserialize)]
#[serde(default)]
pub(super) struct ReportReading {
    #[serde(deserialize_with = "lenient")]
    final_pose: Option<PoseDeg>,
    #[serde(deserialize_with = "lenient")]
    wrist_mm: Option<PlaneMm>,
    #[serde(deserialize_with = "lenient")]
    fixed_point: Option<FixedPoint>,
    #[serde(deserialize_with = "lenient")]
    error_um: Option<PlaneMm>,
    #[serde(deserialize_with = "lenient")]
    cycles: Option<u32>,
    #[serde(deserialize_with = "lenient")]
    requests: Option<u32>,
    #[serde(deserialize_with = "lenient")]
    seeks: Option<u32>,
    #[serde(deserialize_with = "lenient")]
    half_steps_moved: Option<i64>,
    #[serde(deserialize_with = "lenient")]
    sensor_evaluations: Option<u64>,
    #[serde(deserialize_with = "lenient")]
    wall_time_s: Option<f64>,
    #[serde(deserialize_with = "lenient")]
    line_b_radial_mm: Option<f64>,
    #[serde(deserialize_with = "lenient")]
    misplace_e_mm: Option<f64>,
}

/// The trigger as a sensor's report gives it, each field read on its own: for a sensor
/// text that does not read as this version's [`SensorReport`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Deserialize)]
#[serde(default)]
struct TriggerReading {
    #[serde(deserialize_with = "lenient")]
    trigger_height_mm: Option<f64>,
    #[serde(deserialize_with = "lenient")]
    v_on: Option<f64>,
    #[serde(deserialize_with = "lenient")]
    v_off: Option<f64>,
}

/// A field read as `T` where it reads so, else absent: the field's JSON text is taken
/// whole and read on its own, so that a value of another type does not fail the rest.
fn lenient<'de, D, T>(d: D) -> Result<Option<T>, D::Error>
where
    D: serde::Deserializer<'de>,
    T: DeserializeOwned,
{
    let raw: Box<serde_json::value::RawValue> = Deserialize::deserialize(d)?;
    Ok(serde_json::from_str(raw.get()).ok())
}

impl ReportReading {
    /// The report of `rec`'s result, where it has one.
    pub(super) fn of(rec: &Recording) -> Self {
        rec.result
            .as_ref()
            .and_then(|r| serde_json::from_str(&r.summary_json).ok())
            .unwrap_or_default()
    }
}

/// One of the recording's JSON texts exactly as it was written (`arm`, `target`,
/// `engine`, `sensor`, `run`, and with a result `outcome` and `summary`): what the page
/// shows as recorded.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RecordedText {
    pub name: String,
    pub text: String,
}

impl RecordedText {
    /// Every text of `rec`, in the order above.
    pub(super) fn all(rec: &Recording) -> Vec<Self> {
        let h = &rec.header;
        let mut texts = vec![
            ("arm", &h.arm_json),
            ("target", &h.target_json),
            ("engine", &h.engine_json),
            ("sensor", &h.sensor_json),
            ("run", &h.run_json),
        ];
        if let Some(r) = &rec.result {
            texts.extend([("outcome", &r.outcome_json), ("summary", &r.summary_json)]);
        }
        texts
            .into_iter()
            .map(|(name, text)| Self {
                name: name.into(),
                text: text.clone(),
            })
            .collect()
    }
}

/// The recording's configuration and result, read as their types (the arm, target and
/// engine must read: the page is drawn with them).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RecordedConfig {
    pub arm: ArmConfig,
    pub target: TargetDescriptor,
    pub engine: EngineConfig,
    /// The sensor's report ([`SensorReport`]).
    pub sensor: ConfigText<SensorReport>,
    /// The run's description ([`RunSpec`]; `{}` in a recording made without one).
    pub run: ConfigText<RunSpec>,
    /// The engine's outcome; `None` where the recording has no result (its writer did
    /// not finish).
    pub outcome: Option<ConfigText<RecordedOutcome>>,
    /// The run's report (an older version's as written); `None` where the recording has
    /// no result.
    pub summary: Option<ConfigText<RecordedReport>>,
}

impl RecordedConfig {
    /// The texts of `rec` beside its arm, target and engine (already read).
    pub(super) fn read(
        rec: &Recording,
        arm: ArmConfig,
        target: TargetDescriptor,
        engine: EngineConfig,
    ) -> Self {
        let h = &rec.header;
        Self {
            arm,
            target,
            engine,
            sensor: ConfigText::of(&h.sensor_json),
            run: ConfigText::of(&h.run_json),
            outcome: rec.result.as_ref().map(|r| ConfigText::of(&r.outcome_json)),
            summary: rec.result.as_ref().map(|r| ConfigText::of(&r.summary_json)),
        }
    }

    /// The engine's outcome, where it reads.
    pub fn outcome(&self) -> Option<&RecordedOutcome> {
        self.outcome.as_ref().and_then(ConfigText::parsed)
    }

    /// The coincidence pose's wrist W (radial, height) mm: the model's fixed point.
    pub(super) fn fixed_point_mm(&self, report: &ReportReading) -> Option<[f64; 2]> {
        self.outcome()
            .and_then(|o| o.wrist)
            .map(|w| [w.radial_mm, w.height_mm])
            .or_else(|| report.fixed_point.map(|f| [f.wrist_mm.x, f.wrist_mm.y]))
    }

    /// Line B along the arm's plane (mm).
    pub(super) fn line_b_radial_mm(&self, report: &ReportReading) -> Option<f64> {
        self.outcome()
            .and_then(|o| o.line_b_radial_mm)
            .or(report.line_b_radial_mm)
    }

    /// How far the simulated rig's line A was from the descriptor's (mm).
    pub(super) fn misplace_e_mm(&self, report: &ReportReading) -> f64 {
        report
            .misplace_e_mm
            .or_else(|| self.run.parsed().map(|s| s.misplace_e_mm))
            .unwrap_or(0.0)
    }

    /// Whether the sensor saw an artwork file rather than the rendered descriptor.
    pub fn artwork_file(&self) -> bool {
        self.run.parsed().is_some_and(|s| s.artwork.is_some())
    }

    /// The trigger: the sensor report's, else the engine's height.
    pub fn trigger(&self) -> Trigger {
        let (height, v) = match self.sensor.parsed() {
            Some(SensorReport::Ideal {
                trigger_height_mm, ..
            })
            | Some(SensorReport::Live {
                trigger_height_mm, ..
            }) => (*trigger_height_mm, None),
            Some(SensorReport::Physical(p)) => (p.trigger_height_mm, Some((p.v_on, p.v_off))),
            None => {
                // An older or foreign writer's report: its fields where they read.
                let t = match &self.sensor {
                    ConfigText::Text(text) => serde_json::from_str(text).unwrap_or_default(),
                    ConfigText::Parsed(_) => TriggerReading::default(),
                };
                return Trigger {
                    height_mm: t.trigger_height_mm.or(Some(self.engine.trigger_height_mm)),
                    v_on: t.v_on,
                    v_off: t.v_off,
                };
            }
        };
        Trigger {
            height_mm: Some(height),
            v_on: v.map(|v| v.0),
            v_off: v.map(|v| v.1),
        }
    }
}

/// The result in a few labelled numbers.
pub(super) fn summary_items(
    rec: &Recording,
    has_truth: bool,
    c: &RecordedConfig,
    report: &ReportReading,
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
    let by = if has_truth {
        "true"
    } else {
        "by the rig's registers and offsets"
    };
    let outcome = c.outcome();
    if let Some(p) = report.final_pose {
        push(
            &format!("final pose ({by})"),
            format!(
                "waist {:.3}°  shoulder {:.3}°  elbow {:.3}°",
                p.waist_deg, p.shoulder_deg, p.elbow_deg
            ),
        );
    }
    if let Some(w) = report.wrist_mm {
        push(
            &format!("wrist W ({by})"),
            format!("X = {:.4} mm  Y = {:.4} mm", w.x, w.y),
        );
    }
    if let Some([x, y]) = c.fixed_point_mm(report) {
        push("fixed point", format!("X = {x:.4} mm  Y = {y:.4} mm"));
    }
    if let Some(e) = report.error_um {
        push(
            &format!("residual (W {by} − fixed point)"),
            format!("x = {:+.4} µm  y = {:+.4} µm", e.x, e.y),
        );
    }
    if let Some(o) = outcome.map(|o| o.offsets) {
        push(
            "offsets to apply (registers + offsets = work-space angles)",
            format!(
                "waist {:+.4}°  shoulder {:+.4}°  elbow {:+.4}°",
                o.waist_rad.to_degrees(),
                o.shoulder_rad.to_degrees(),
                o.elbow_rad.to_degrees()
            ),
        );
    }
    let count = |of_report: Option<u32>, of_outcome: Option<u32>| {
        of_report.or(of_outcome).map(|n| n.to_string())
    };
    for (label, value) in [
        (
            "cycles after the first step 2",
            count(report.cycles, outcome.and_then(|o| o.cycles)),
        ),
        (
            "requests",
            count(report.requests, outcome.and_then(|o| o.requests)),
        ),
        ("seeks", count(report.seeks, outcome.and_then(|o| o.seeks))),
        (
            "half-steps moved",
            report.half_steps_moved.map(|n| n.to_string()),
        ),
        (
            "sensor evaluations",
            report.sensor_evaluations.map(|n| n.to_string()),
        ),
        ("wall time", report.wall_time_s.map(|t| format!("{t} s"))),
    ] {
        if let Some(v) = value {
            push(label, v);
        }
    }
    items.push(SummaryItem {
        label: "events recorded".into(),
        value: rec.events.len().to_string(),
    });
    items
}
