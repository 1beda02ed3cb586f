//! Why the engine stopped.

use coincide_arm::ConfigError;

use super::Phase;
use crate::model::ModelError;

/// Why the engine stopped. The `Start*` kinds are problems with the start pose or the
/// settings, found before any motion.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum EngineError {
    #[error(transparent)]
    Config(#[from] ConfigErrorText),
    #[error("start pose: {0}")]
    StartOutsideLimits(coincide_arm::LimitError),
    #[error("start pose: the sensor face is {height_mm:.2} mm above the surface; start between {min_mm} and {max_mm} mm (the report: one to five centimetres)")]
    StartHeight {
        height_mm: f64,
        min_mm: f64,
        max_mm: f64,
    },
    #[error("start pose: the forearm is {from_vertical_deg:.2}° from vertical; step 2 would take the sensor face to {predicted_height_mm:.2} mm (minimum {clearance_mm:.2} mm: the clearance, or the sensor's sensing floor). Start within B_o = {tolerance_deg:.2}° of vertical (cos⁻¹((L2 − h + clearance)/L2) for h = {h_mm} mm; the report's B_o, with no clearance, is {report_tolerance_deg:.2}°)")]
    StartOutsideTolerance {
        from_vertical_deg: f64,
        predicted_height_mm: f64,
        clearance_mm: f64,
        tolerance_deg: f64,
        h_mm: f64,
        report_tolerance_deg: f64,
    },
    #[error("start pose: the waist is at {waist_deg:.2}°, {side}; start over the white surface on the side of line A away from the target body, within {search_deg}°")]
    StartWrongSide {
        waist_deg: f64,
        side: &'static str,
        search_deg: f64,
    },
    #[error("start pose: after step 1 the hand would be {radial_mm:.1} mm from the waist axis, not beyond line B at {line_b_mm:.1} mm; start over the white surface beyond line B")]
    StartInsideLineB { radial_mm: f64, line_b_mm: f64 },
    #[error("start pose: {0}")]
    StartUnreachable(ModelError),
    #[error("the sensor was already fired before {phase}; lift the sensor clear (a larger A_r) before a seek")]
    AlreadyFired { phase: Phase },
    #[error(
        "{phase}: no trigger within the travel of {travel_deg:.2}°; the arm is left where it is"
    )]
    NoTrigger { phase: Phase, travel_deg: f64 },
    #[error("refusing {phase}: before line B it would take the sensor face to {predicted_height_mm:.2} mm, below its sensing floor {floor_mm:.2} mm (the near end of its detection window: there white reads dark, a false line B); the forearm is {from_vertical_deg:.2}° from vertical, tolerance B_o = {tolerance_deg:.2}°")]
    WouldLoseSight {
        phase: Phase,
        predicted_height_mm: f64,
        floor_mm: f64,
        from_vertical_deg: f64,
        tolerance_deg: f64,
    },
    #[error("refusing {phase}: it would take the sensor face to {predicted_height_mm:.2} mm above the surface (minimum {clearance_mm} mm); the forearm is {from_vertical_deg:.2}° from vertical, tolerance B_o = {tolerance_deg:.2}°")]
    WouldCollide {
        phase: Phase,
        predicted_height_mm: f64,
        clearance_mm: f64,
        from_vertical_deg: f64,
        tolerance_deg: f64,
    },
    #[error("refusing {phase}: {limit}")]
    WouldExceedLimits {
        phase: Phase,
        limit: coincide_arm::LimitError,
    },
    #[error("{phase}: after backing off {retreat_deg}° the sensor still reads the far side of the edge; raise engine.edge_retreat_deg above the sensor's hysteresis")]
    EdgeNotCleared { phase: Phase, retreat_deg: f64 },
    #[error("{phase}: the last {samples} readings of the edge spread over {spread_deg:.4}° (tolerance {tolerance_deg}°) after {readings} readings: {why}; the arm is left at the last reading")]
    EdgeUnrepeatable {
        phase: Phase,
        samples: u32,
        readings: u32,
        spread_deg: f64,
        tolerance_deg: f64,
        why: &'static str,
    },
    #[error("{phase}: the model has no answer: {source}")]
    Model { phase: Phase, source: ModelError },
    /// What the sensor said contradicts every pose the start allows.
    #[error("{phase}: {why}; the arm is left where it is")]
    Contradiction { phase: Phase, why: String },
    /// No motion is safe for every pose the start allows.
    #[error("start pose: {why}")]
    StartRegion { why: String },
    #[error("protocol error: {0}")]
    Protocol(&'static str),
}

impl EngineError {
    /// Whether the error is in the start pose or the settings (a user's input), not in
    /// what happened during the run.
    pub fn is_bad_input(&self) -> bool {
        matches!(
            self,
            EngineError::Config(_)
                | EngineError::StartOutsideLimits(_)
                | EngineError::StartHeight { .. }
                | EngineError::StartOutsideTolerance { .. }
                | EngineError::StartWrongSide { .. }
                | EngineError::StartInsideLineB { .. }
                | EngineError::StartUnreachable(_)
                | EngineError::StartRegion { .. }
        )
    }
}

/// A configuration error as text (so that [`EngineError`] stays `Clone + PartialEq`).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct ConfigErrorText(pub String);

impl From<ConfigError> for EngineError {
    fn from(e: ConfigError) -> Self {
        EngineError::Config(ConfigErrorText(e.to_string()))
    }
}
