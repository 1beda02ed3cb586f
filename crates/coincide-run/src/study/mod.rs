//! Monte Carlo studies of the simulated initialization, shardable.
//!
//! Every run of a study draws its randomness (start offsets, travel, missed steps,
//! sensor noise) from a generator seeded by (study seed, run index) alone
//! ([`run_rng`]), so run *i* is the same whichever shard, machine or order computes
//! it. A study is run as a [`Shard`] of its run indices (all of them: `0/1`), giving
//! [`StudyRuns`]: its specification and one typed row per run. [`merge`] checks that
//! shards make one whole study and joins them; the summaries ([`repeatability`],
//! [`sweep`]) are computed from the rows in index order, so a merged study and an
//! unsharded one are equal to the bit.

mod columns;
mod draws;
pub mod repeatability;
pub mod sensors;
mod shard;
mod stats;
pub mod sweep;
pub mod tolerance;

pub use columns::{run_columns, Column};
pub use draws::{run_rng, Draw, SimStudy};
pub use shard::{
    merge, read_shard_file, shard_file_name, shard_text, write_shard_file, Shard, StudyRuns,
    MAX_SHARD_FILE_BYTES, MAX_SHARD_LINE_BYTES,
};
pub use stats::Summary;

use serde::{Deserialize, Serialize};

/// Which study a set of runs belongs to, with its specification.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "study", rename_all = "lowercase")]
pub enum StudySpec {
    Repeatability(repeatability::RepeatabilitySpec),
    Sweep(sweep::SweepSpec),
    Tolerance(tolerance::ToleranceSpec),
}

impl StudySpec {
    /// `repeatability` or `sweep`: the stem of the study's files.
    pub fn name(&self) -> &'static str {
        match self {
            StudySpec::Repeatability(_) => "repeatability",
            StudySpec::Sweep(_) => "sweep",
            StudySpec::Tolerance(_) => "tolerance",
        }
    }

    /// How many runs the whole study has.
    pub fn total_runs(&self) -> u64 {
        match self {
            StudySpec::Repeatability(r) => u64::from(r.runs),
            StudySpec::Sweep(s) => s.values.len() as u64 * u64::from(s.runs_per_value),
            StudySpec::Tolerance(t) => t.total_runs(),
        }
    }

    /// Checks the specification.
    pub fn validate(&self) -> Result<(), crate::Error> {
        match self {
            StudySpec::Repeatability(r) => r.validate(),
            StudySpec::Sweep(s) => s.validate(),
            StudySpec::Tolerance(t) => t.validate(),
        }
    }

    /// Computes `shard`'s runs; `progress(done, of)` after each.
    pub fn run(
        &self,
        shard: Shard,
        verbose: bool,
        notes: &mut dyn std::io::Write,
        progress: &mut dyn FnMut(u64, u64),
    ) -> Result<StudyRuns, crate::Error> {
        self.validate()?;
        shard.check()?;
        let clock = std::time::Instant::now();
        let (rows, sensor) = match self {
            StudySpec::Repeatability(r) => r.run_rows(shard, verbose, notes, progress)?,
            StudySpec::Sweep(s) => s.run_rows(shard, verbose, notes, progress)?,
            StudySpec::Tolerance(t) => t.run_rows(shard, verbose, notes, progress)?,
        };
        Ok(StudyRuns {
            spec: self.clone(),
            shards: vec![shard],
            sensor,
            wall_time_s: clock.elapsed().as_secs_f64(),
            rows,
        })
    }
}

/// A whole (or merged) study's summary, of whichever study it is: what `coincide study
/// ... --format json` prints (the summary itself, untagged) and, as `Display`, its text.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum StudySummary {
    Repeatability(Box<repeatability::RepeatabilitySummary>),
    Sweep(Box<sweep::SweepSummary>),
    Tolerance(Box<tolerance::ToleranceSummary>),
}

impl std::fmt::Display for StudySummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Repeatability(s) => s.fmt(f),
            Self::Sweep(s) => s.fmt(f),
            Self::Tolerance(s) => s.fmt(f),
        }
    }
}

impl StudyRuns {
    /// The study's summary, by its kind.
    pub fn summary(&self) -> Result<StudySummary, crate::Error> {
        Ok(match &self.spec {
            StudySpec::Repeatability(_) => {
                StudySummary::Repeatability(Box::new(repeatability::summarize(self)?))
            }
            StudySpec::Sweep(_) => StudySummary::Sweep(Box::new(sweep::summarize(self)?)),
            StudySpec::Tolerance(_) => {
                StudySummary::Tolerance(Box::new(tolerance::summarize(self)?))
            }
        })
    }

    /// The final wrist error's summaries (x, y) over the runs that finished, in index
    /// order.
    pub fn error_summary(&self) -> repeatability::XySummary {
        repeatability::Side::of(self.rows.iter().map(|r| &r.result)).error_um
    }

    /// The error for runs of another study than `wanted`.
    pub(crate) fn not_a(&self, wanted: &str) -> crate::Error {
        crate::Error::Shards(format!(
            "these are runs of a {} study, not of a {wanted} study",
            self.spec.name()
        ))
    }
}

/// How one run of a study ended.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "status", rename_all = "lowercase")]
pub enum RunResult {
    /// It finished: the true final wrist − the fixed point (µm), and the true joints −
    /// the fixed-point pose (half-steps).
    Ok {
        error_x_um: f64,
        error_y_um: f64,
        joint_error_half_steps: [i64; 3],
    },
    /// It stopped: why, and whether the sensor face touched the work surface (the
    /// simulated rig stops a motion at the surface and says so).
    Failed {
        error: String,
        #[serde(default)]
        contact: bool,
        /// It never started: the simulated person's positioning before the run (not the
        /// procedure) could not reach its start (a start drawn so low that the approach
        /// to it would pass through the surface).
        #[serde(default, skip_serializing_if = "std::ops::Not::not")]
        not_started: bool,
    },
}

impl RunResult {
    /// A run that stopped for `why`, without touching the surface.
    pub fn failed(why: impl std::fmt::Display) -> Self {
        RunResult::Failed {
            error: why.to_string(),
            contact: false,
            not_started: false,
        }
    }

    /// A run whose start could not be reached by the positioning before it.
    pub fn not_started(why: impl std::fmt::Display) -> Self {
        RunResult::Failed {
            error: why.to_string(),
            contact: false,
            not_started: true,
        }
    }

    /// Whether the run never started (its positioning failed).
    pub fn is_not_started(&self) -> bool {
        matches!(
            self,
            RunResult::Failed {
                not_started: true,
                ..
            }
        )
    }

    /// A run stopped by its rig: a collision is a contact.
    pub fn from_rig(e: &coincide_engine::RigError, context: &str) -> Self {
        RunResult::Failed {
            error: format!("{context}{e}"),
            contact: matches!(e, coincide_engine::RigError::Collision { .. }),
            not_started: false,
        }
    }

    /// Whether the run touched the surface.
    pub fn contact(&self) -> bool {
        matches!(self, RunResult::Failed { contact: true, .. })
    }
}

/// One run of a study: its inputs and its result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunRow {
    /// The run's index in the whole study.
    pub index: u64,
    /// What was drawn for it.
    #[serde(flatten)]
    pub draw: Draw,
    /// For a sweep: the swept value.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub value: Option<f64>,
    /// The lowest height the sensor face reached in the run, by the simulation's truth
    /// (mm; `None` where the run never started).
    pub lowest_face_mm: Option<f64>,
    #[serde(flatten)]
    pub result: RunResult,
    /// The same draw run again without edge compensation, where the study compares
    /// (the physical sensor with a compensation other than `none`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub uncompensated: Option<RunResult>,
    /// The same draw run again with the configured sensor's model (`--compensation
    /// model`), where the study's compensation is a file (a calibration): the three
    /// side by side. Absent in shard files written before it existed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model_only: Option<RunResult>,
}

impl RunResult {
    /// The wrist error (µm), for a run that finished.
    pub fn error_um(&self) -> Option<[f64; 2]> {
        match self {
            RunResult::Ok {
                error_x_um,
                error_y_um,
                ..
            } => Some([*error_x_um, *error_y_um]),
            RunResult::Failed { .. } => None,
        }
    }

    /// The joint errors (half-steps), for a run that finished.
    pub fn joint_error_half_steps(&self) -> Option<[i64; 3]> {
        match self {
            RunResult::Ok {
                joint_error_half_steps,
                ..
            } => Some(*joint_error_half_steps),
            RunResult::Failed { .. } => None,
        }
    }
}

impl RunRow {
    /// The wrist error (µm), for a run that finished.
    pub fn error_um(&self) -> Option<[f64; 2]> {
        self.result.error_um()
    }
}

/// The largest wrist error a row may hold (µm): a metre, beyond any arm on a bench; a
/// larger number in a file is damage, not a run.
pub const MAX_WRIST_ERROR_UM: f64 = 1e6;
/// The largest joint error a row may hold (half-steps): the largest register limit any
/// setting allows (`live.register_limit_half_steps` ≤ 1,000,000).
pub const MAX_JOINT_ERROR_HALF_STEPS: i64 = 1_000_000;
/// The largest angle a row's start or travel may hold (deg): ten turns.
pub const MAX_ROW_ANGLE_DEG: f64 = 3600.0;
/// The longest error text a row may hold (bytes).
pub const MAX_ROW_ERROR_BYTES: usize = 16 * 1024;

impl RunResult {
    /// Checks the numbers are ones a run can give: finite wrist errors within
    /// [`MAX_WRIST_ERROR_UM`], joint errors within [`MAX_JOINT_ERROR_HALF_STEPS`], an
    /// error text of bounded length without NUL.
    pub fn check(&self) -> Result<(), String> {
        match self {
            RunResult::Ok {
                error_x_um,
                error_y_um,
                joint_error_half_steps,
            } => {
                for (name, v) in [("error_x_um", error_x_um), ("error_y_um", error_y_um)] {
                    if !(v.is_finite() && v.abs() <= MAX_WRIST_ERROR_UM) {
                        return Err(format!(
                            "{name} = {}: beyond ±{MAX_WRIST_ERROR_UM:e} µm (a metre), which no run can give",
                            coincide_arm::display_number(*v)
                        ));
                    }
                }
                if let Some(h) = joint_error_half_steps
                    .iter()
                    .find(|h| h.unsigned_abs() > MAX_JOINT_ERROR_HALF_STEPS as u64)
                {
                    return Err(format!(
                        "joint_error_half_steps holds {h}: beyond ±{MAX_JOINT_ERROR_HALF_STEPS} half-steps, past any register"
                    ));
                }
            }
            RunResult::Failed { error, .. } => {
                if error.len() > MAX_ROW_ERROR_BYTES || error.contains('\0') {
                    return Err(format!(
                        "an error text of {} bytes{}: not one a run writes",
                        error.len(),
                        if error.contains('\0') {
                            " holding a NUL"
                        } else {
                            ""
                        }
                    ));
                }
            }
        }
        Ok(())
    }
}

impl RunRow {
    /// Checks a row read from a file: its result (and the uncompensated one) by
    /// [`RunResult::check`], finite angles within ±[`MAX_ROW_ANGLE_DEG`], a finite
    /// swept value and lowest face height (within ±10 m).
    pub fn check(&self) -> Result<(), String> {
        self.result.check()?;
        if let Some(u) = &self.uncompensated {
            u.check().map_err(|e| format!("uncompensated: {e}"))?;
        }
        if let Some(m) = &self.model_only {
            m.check().map_err(|e| format!("model_only: {e}"))?;
        }
        let angles = self.draw.start_deg.iter().chain(&self.draw.travel_deg);
        if let Some(a) = angles
            .copied()
            .find(|a| !(a.is_finite() && a.abs() <= MAX_ROW_ANGLE_DEG))
        {
            return Err(format!(
                "a start or travel angle of {} deg: beyond ±{MAX_ROW_ANGLE_DEG} deg",
                coincide_arm::display_number(a)
            ));
        }
        if let Some(v) = self.value.filter(|v| !v.is_finite()) {
            return Err(format!("the swept value is {v}: not a number"));
        }
        if let Some(h) = self
            .lowest_face_mm
            .filter(|h| !(h.is_finite() && h.abs() <= coincide_arm::MAX_LENGTH_MM))
        {
            return Err(format!(
                "lowest_face_mm = {}: beyond ±{} mm",
                coincide_arm::display_number(h),
                coincide_arm::MAX_LENGTH_MM
            ));
        }
        Ok(())
    }
}

/// A run that stopped, as a summary lists it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Failure {
    pub index: u64,
    #[serde(flatten)]
    pub draw: Draw,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub value: Option<f64>,
    pub error: String,
}

impl Failure {
    fn of(row: &RunRow) -> Option<Self> {
        match &row.result {
            RunResult::Failed { error, .. } => Some(Self {
                index: row.index,
                draw: row.draw.clone(),
                value: row.value,
                error: error.clone(),
            }),
            RunResult::Ok { .. } => None,
        }
    }
}

impl std::fmt::Display for Failure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let d = &self.draw;
        write!(
            f,
            "run {} (start waist={:.3},shoulder={:.3},elbow={:.3}, travel {:+.3}°/{:+.3}°/{:+.3}°, seed {}",
            self.index,
            d.start_deg[0],
            d.start_deg[1],
            d.start_deg[2],
            d.travel_deg[0],
            d.travel_deg[1],
            d.travel_deg[2],
            d.seed
        )?;
        if let Some(v) = self.value {
            write!(f, ", value {v}")?;
        }
        write!(f, "): {}", self.error)
    }
}

/// Every run as a CSV table: inputs, status, results, error message.
pub fn runs_csv(rows: &[RunRow]) -> String {
    let mut c = String::from(
        "run,value,seed,start_waist_deg,start_shoulder_deg,start_elbow_deg,travel_waist_deg,travel_shoulder_deg,travel_elbow_deg,lowest_face_mm,status,error_x_um,error_y_um,waist_half_steps,shoulder_half_steps,elbow_half_steps,contact,error,uncompensated_status,uncompensated_error_x_um,uncompensated_error_y_um,model_only_status,model_only_error_x_um,model_only_error_y_um\n",
    );
    for r in rows {
        let d = &r.draw;
        let value = r.value.map_or(String::new(), |v| v.to_string());
        let head = format!(
            "{},{value},{},{},{},{},{},{},{},{}",
            r.index,
            d.seed,
            d.start_deg[0],
            d.start_deg[1],
            d.start_deg[2],
            d.travel_deg[0],
            d.travel_deg[1],
            d.travel_deg[2],
            r.lowest_face_mm.map_or(String::new(), |h| h.to_string())
        );
        let side = |v: &Option<RunResult>| match v {
            None => ",,".to_string(),
            Some(u) => match u.error_um() {
                Some([x, y]) => format!("ok,{x},{y}"),
                None => "failed,,".to_string(),
            },
        };
        let tail = format!("{},{}", side(&r.uncompensated), side(&r.model_only));
        match &r.result {
            RunResult::Ok {
                error_x_um,
                error_y_um,
                joint_error_half_steps: [w, s, e],
            } => c.push_str(&format!(
                "{head},ok,{error_x_um},{error_y_um},{w},{s},{e},false,,{tail}\n"
            )),
            RunResult::Failed { error, contact, .. } => c.push_str(&format!(
                "{head},failed,,,,,,{contact},\"{}\",{tail}\n",
                error.replace('"', "\"\"").replace('\n', " ")
            )),
        }
    }
    c
}
