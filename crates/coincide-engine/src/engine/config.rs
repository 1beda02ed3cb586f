//! The engine's settings and their validation.

use coincide_arm::ConfigError;
use serde::{Deserialize, Serialize};

/// The engine's settings. Angles in degrees (they come from files and the command line).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EngineConfig {
    /// Sensor face height above the standard background at which the sensor fires (h);
    /// the wrist is then at D = L3 + h.
    pub trigger_height_mm: f64,
    /// Shoulder/elbow cycles after the first step 2 (the report: two or three suffice).
    pub cycles: u32,
    /// Step 3's shoulder back rotation A_r (up, away from the surface).
    pub back_rotation_shoulder_deg: f64,
    /// Step 3's elbow back rotation B_r (outward, away from line B).
    pub back_rotation_elbow_deg: f64,
    /// Waist offset δ back into the start quadrant after line A is found.
    pub waist_offset_deg: f64,
    /// Run the report's precise waist procedure (section 4) before the waist search.
    pub precise_waist: bool,
    /// No motion may take the sensor face lower than this above the surface.
    pub min_clearance_mm: f64,
    /// The lowest face height at which the sensor still sees white: the near end of its
    /// detection window (a converging sensor reads white as dark closer than that; 0 for
    /// the report's ideal sensor). Step 2 must keep the face above it, or the sensor
    /// releases over white and reports a false line B: the start check and every step 2
    /// refuse a path below it.
    pub sensing_floor_mm: f64,
    /// Travel bound of the waist search for line A.
    pub waist_search_deg: f64,
    /// How far past the expected line B step 2 may travel before it gives up.
    pub line_b_overshoot_mm: f64,
    /// Highest sensor face height accepted at the start (the report: 1 to 5 cm).
    pub max_start_height_mm: f64,
    /// Before each step 1 the sensor face must be this far above the trigger height,
    /// or the shoulder lifts it there first (by at least A_r).
    pub lift_clearance_mm: f64,
    /// Readings of every edge the seeks find (1: the report's single seek). With more,
    /// the engine backs the joint off by `edge_retreat_deg`, seeks the edge again from
    /// the same side, and uses the mean once the last `edge_samples` readings agree
    /// within `edge_tolerance_deg`.
    pub edge_samples: u32,
    /// The largest spread (max − min) of the last `edge_samples` readings accepted.
    pub edge_tolerance_deg: f64,
    /// Extra readings allowed while the spread exceeds the tolerance. A reading that
    /// makes the spread grow stops the run at once: the edge (or the arm) is not holding.
    pub edge_retries: u32,
    /// How far the joint backs off from an edge before it reads it again; more than the
    /// sensor's hysteresis, so that it reads the near side again.
    pub edge_retreat_deg: f64,
    /// How far the true start may lie from the start estimate, per joint (waist,
    /// shoulder, elbow; deg). 0 (the default): the estimate is exact. Otherwise every
    /// check holds for every pose still consistent with what the sensor has said (a box
    /// around the estimate, narrowed at each fix), and step 1 descends in seeks each safe
    /// for the lowest such pose, until the sensor fires.
    #[serde(deserialize_with = "coincide_arm::exact::array")]
    pub start_uncertainty_deg: [f64; 3],
    /// Where a person sets the hand by eye (`init --rig live` without `--start` starts
    /// from it; `study tolerance` draws its true starts over it).
    pub start_region: crate::StartRegion,
    /// How far below the trigger height a working sensor may still not have fired, and
    /// how far above it may fire (mm): what "not fired" and "fired" tell the engine
    /// about the face's height, with an uncertain start.
    pub trigger_margin_mm: f64,
    /// Where the sensor switches relative to the report's ideal sensor, per kind of fix
    /// (see [`crate::EdgeModel`]); applied at each fix and in the final pose. The
    /// default, all zero, is the ideal sensor's.
    pub edge_model: crate::EdgeModel,
}

impl Default for EngineConfig {
    fn default() -> Self {
        Self {
            trigger_height_mm: 8.0,
            cycles: 3,
            back_rotation_shoulder_deg: 2.0,
            back_rotation_elbow_deg: 5.0,
            waist_offset_deg: 5.0,
            precise_waist: false,
            min_clearance_mm: 1.0,
            sensing_floor_mm: 0.0,
            waist_search_deg: 30.0,
            line_b_overshoot_mm: 10.0,
            max_start_height_mm: 60.0,
            lift_clearance_mm: 2.0,
            edge_samples: 1,
            edge_tolerance_deg: 0.2,
            edge_retries: 3,
            edge_retreat_deg: 1.0,
            start_uncertainty_deg: [0.0; 3],
            start_region: crate::StartRegion::default(),
            trigger_margin_mm: 0.3,
            edge_model: crate::EdgeModel::none(),
        }
    }
}

impl EngineConfig {
    /// Checks every value; the error names the parameter, its value and the valid range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let ranges: [(&str, f64, f64, f64); 19] = [
            (
                "engine.edge_samples",
                f64::from(self.edge_samples),
                1.0,
                20.0,
            ),
            (
                "engine.edge_tolerance_deg",
                self.edge_tolerance_deg,
                0.0,
                10.0,
            ),
            (
                "engine.edge_retries",
                f64::from(self.edge_retries),
                0.0,
                20.0,
            ),
            ("engine.edge_retreat_deg", self.edge_retreat_deg, 0.01, 10.0),
            (
                "engine.lift_clearance_mm",
                self.lift_clearance_mm,
                0.0,
                50.0,
            ),
            (
                "engine.trigger_height_mm",
                self.trigger_height_mm,
                0.5,
                100.0,
            ),
            (
                "engine.back_rotation_shoulder_deg",
                self.back_rotation_shoulder_deg,
                0.0,
                30.0,
            ),
            (
                "engine.back_rotation_elbow_deg",
                self.back_rotation_elbow_deg,
                0.0,
                30.0,
            ),
            ("engine.waist_offset_deg", self.waist_offset_deg, 0.1, 45.0),
            (
                "engine.min_clearance_mm",
                self.min_clearance_mm,
                -1000.0,
                self.trigger_height_mm,
            ),
            ("engine.waist_search_deg", self.waist_search_deg, 0.1, 180.0),
            (
                "engine.line_b_overshoot_mm",
                self.line_b_overshoot_mm,
                0.0,
                100.0,
            ),
            (
                "engine.max_start_height_mm",
                self.max_start_height_mm,
                self.trigger_height_mm,
                500.0,
            ),
            ("engine.cycles", f64::from(self.cycles), 0.0, 50.0),
            // After the trigger height, which bounds it.
            (
                "engine.sensing_floor_mm",
                self.sensing_floor_mm,
                0.0,
                self.trigger_height_mm,
            ),
            (
                "engine.start_uncertainty_deg[0]",
                self.start_uncertainty_deg[0],
                0.0,
                45.0,
            ),
            (
                "engine.start_uncertainty_deg[1]",
                self.start_uncertainty_deg[1],
                0.0,
                45.0,
            ),
            (
                "engine.start_uncertainty_deg[2]",
                self.start_uncertainty_deg[2],
                0.0,
                45.0,
            ),
            (
                "engine.trigger_margin_mm",
                self.trigger_margin_mm,
                0.0,
                self.trigger_height_mm,
            ),
        ];
        self.start_region.validate()?;
        self.edge_model.validate(self.waist_offset_deg)?;
        for (name, value, lo, hi) in ranges {
            if !(value.is_finite() && (lo..=hi).contains(&value)) {
                let why = if name == "engine.min_clearance_mm" {
                    format!(
                        "must lie in [{lo}, {hi}] mm: below the trigger height \
                         (engine.trigger_height_mm = {hi} mm)"
                    )
                } else {
                    format!("must lie in [{lo}, {hi}]")
                };
                return Err(ConfigError::out_of_range(name, value, why));
            }
        }
        // Where the sensor fires must leave the procedure room: above the clearance and
        // the sensing floor, no higher than a start may be.
        let fires = self.trigger_height_mm + self.edge_model.trigger_height_offset_mm;
        let low = self.min_clearance_mm.max(self.sensing_floor_mm);
        if !(fires > low && fires <= self.max_start_height_mm) {
            return Err(ConfigError::out_of_range(
                "engine.edge_model.trigger_height_offset_mm",
                self.edge_model.trigger_height_offset_mm,
                format!(
                    "the sensor would fire at {fires} mm (engine.trigger_height_mm + this): it must fire above {low} mm (the clearance or the sensing floor) and at most {} mm (engine.max_start_height_mm)",
                    self.max_start_height_mm
                ),
            ));
        }
        Ok(())
    }
}
