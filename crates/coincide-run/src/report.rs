//! The typed result of a run: [`RunReport`]. Its serialization is what
//! `coincide init --format json` prints (the keys are documented in the README).

use coincide_arm::{wrap_360_deg, ArmConfig, HalfSteps, Joints};
use coincide_engine::{EdgeReport, EngineConfig, Outcome};
use serde::{Deserialize, Serialize};

use crate::sensor::SensorReport;

/// A pose in degrees, the elbow in [0, 360).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PoseDeg {
    pub waist_deg: f64,
    pub shoulder_deg: f64,
    pub elbow_deg: f64,
}

impl From<&Joints> for PoseDeg {
    fn from(j: &Joints) -> Self {
        Self {
            waist_deg: j.waist_rad.to_degrees(),
            shoulder_deg: j.shoulder_rad.to_degrees(),
            elbow_deg: wrap_360_deg(j.elbow_rad.to_degrees()),
        }
    }
}

impl std::fmt::Display for PoseDeg {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "waist {:8.3}°  shoulder {:8.3}°  elbow {:8.3}°",
            self.waist_deg, self.shoulder_deg, self.elbow_deg
        )
    }
}

/// A point of the arm's plane (mm): x radial from the waist axis, y the height.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PlaneMm {
    pub x: f64,
    pub y: f64,
}

/// A pose with its wrist point.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FixedPoint {
    pub pose: PoseDeg,
    pub wrist_mm: PlaneMm,
}

/// A pose in degrees and in half-steps.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PoseSteps {
    pub pose: PoseDeg,
    pub half_steps: HalfSteps,
}

/// A run's status in its report: a finished run is `ok` (a run that stopped is an
/// [`crate::Error`], reported as a [`FailureReport`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RunStatus {
    Ok,
}

/// A stopped run's status in its report: always `error`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum StoppedStatus {
    Error,
}

/// A finished run. It deserializes from what it serializes to (`init --format json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunReport {
    /// Always `ok`.
    pub status: RunStatus,
    /// `analytic`, `sim` or `live`.
    pub rig: crate::RigKind,
    /// Half-steps the motors were commanded, all joints together.
    pub half_steps_moved: i64,
    pub sensor: SensorReport,
    /// Flux evaluations (simulated) or sensor reads (live); `None` on the analytic rig.
    pub sensor_evaluations: Option<u64>,
    /// Backend batches (simulated) or serial round trips (live).
    pub sensor_dispatches: Option<u64>,
    /// Wall time of the procedure, rig building excluded (s).
    pub wall_time_s: f64,
    pub seed: u64,
    /// The operator's start estimate.
    pub start: PoseDeg,
    /// A simulated arm's true start, where it differs from the estimate.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub true_start: Option<PoseDeg>,
    /// The rig's true final pose (the engine's estimate where the rig cannot know it).
    pub final_pose: PoseDeg,
    /// W at the final pose.
    pub wrist_mm: PlaneMm,
    /// The coincidence pose the engine reports, and its wrist point.
    pub fixed_point: FixedPoint,
    /// True wrist − fixed point (µm), where the truth is known.
    pub error_um: Option<PlaneMm>,
    pub truth_known: bool,
    /// What to add to the registers to get work-space angles.
    pub offsets: PoseSteps,
    /// The registers at the end.
    pub registers: PoseSteps,
    pub cycles: u32,
    /// W's height at the end of every step 2 (mm), where the truth is known.
    pub cycle_wrist_heights_mm: Vec<f64>,
    pub line_b_radial_mm: f64,
    pub requests: u32,
    pub seeks: u32,
    pub edges: Vec<EdgeReport>,
    pub engine: EngineConfig,
    /// The target's name.
    pub target: String,
    pub misplace_e_mm: f64,
    /// Where the simulation's sensor or print is not the configured one
    /// (`--true-sensor`, `--true-inks`): what differs, and the configured sensor the
    /// engine and its model used (`sensor` is then the simulated, true one).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub truth: Option<TruthReport>,
}

/// A simulated sensor or print that is not the configured one.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TruthReport {
    /// What of the true sensor and print differs from the configuration, in words
    /// (empty where the true files say what the configuration says).
    pub differences: Vec<String>,
    /// The configured sensor, as the engine and its edge model take it: calibrated to
    /// fire at h over the configured paper, over the configured print.
    pub configured: crate::sensor::PhysicalReport,
}

impl RunReport {
    /// The residual in µm, where the truth is known.
    pub fn error_um(&self) -> Option<[f64; 2]> {
        self.error_um.map(|e| [e.x, e.y])
    }
}

/// What `init --format json` prints for a run that stopped.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FailureReport {
    /// Always `error`.
    pub status: StoppedStatus,
    pub error: String,
    pub bad_input: bool,
    /// The rig's true pose where the run stopped, where it is known.
    pub pose: Option<PoseDeg>,
}

impl FailureReport {
    pub fn of(e: &crate::Error) -> Self {
        Self {
            status: StoppedStatus::Error,
            error: match e {
                crate::Error::Run { source, .. } => source.to_string(),
                other => other.to_string(),
            },
            bad_input: e.is_bad_input(),
            pose: match e {
                crate::Error::Run { pose, .. } => pose.as_ref().map(PoseDeg::from),
                _ => None,
            },
        }
    }
}

pub(crate) fn pose_steps(arm: &ArmConfig, j: &Joints) -> PoseSteps {
    PoseSteps {
        pose: j.into(),
        half_steps: arm.to_half_steps(j),
    }
}

pub(crate) fn offsets(arm: &ArmConfig, o: &Outcome) -> PoseSteps {
    PoseSteps {
        pose: (&o.offsets).into(),
        half_steps: arm.to_half_steps(&o.pose) - arm.to_half_steps(&o.registers),
    }
}
