//! The edge model: where a real sensor switches, relative to where the report's ideal
//! sensor would.
//!
//! The report's sensor is a point: it fires when the face reaches the trigger height and
//! changes state when W's projection crosses a line. A physical sensor switches when
//! enough of its footprint covers the ink, so it changes state a little before or after
//! the line, by an amount that depends on the face's height; and step 1 fires at the
//! height where the flux over *this* paper meets the threshold, which is not the nominal
//! h unless the paper is the calibration sheet.
//!
//! The engine needs no physics to use it: for each kind of fix it takes the offset, as a
//! function of the face height it believes the sensor is at, from a table. The direction
//! of travel at each kind of fix is fixed by the procedure (the waist always toward the
//! body, the elbow always inward, the shoulder always down: "one side of every edge"),
//! and the azimuth of the sensor's baseline relative to each line is fixed by the arm's
//! plane and the waist offset δ, which the model records and the engine checks.
//! With every offset zero the engine behaves exactly as without a model.

use coincide_arm::ConfigError;
use serde::{Deserialize, Serialize};

/// The offsets of a sensor's switch points from the ideal sensor's, per kind of fix.
/// Lengths in mm; positive offsets mean the sensor switched *before* W reached the line
/// (W still on the side it came from).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EdgeModel {
    /// Where the model came from (`none`, `model`, `file PATH`): for reports.
    pub source: String,
    /// The waist offset δ (deg) the line-B offsets were measured with (the baseline's
    /// azimuth to line B depends on it); `None` for a model with no line-B offsets.
    pub waist_offset_deg: Option<f64>,
    /// Step 1: the face height at which the sensor fires over the work surface's paper,
    /// less the nominal trigger height (mm). W is then at D = L3 + h + this.
    pub trigger_height_offset_mm: f64,
    /// The face heights (mm, ascending) at which the two line offsets are given;
    /// between them the offsets are interpolated linearly, beyond them held.
    pub face_heights_mm: Vec<f64>,
    /// Line A, found by the waist turning toward the body until the sensor releases:
    /// W's distance short of line A (mm of arc at W's radius, on the free side) at the
    /// release.
    pub line_a_mm: Vec<f64>,
    /// Line B, found by the elbow turning inward until the sensor releases: W's radial
    /// distance outside line B (mm, along the arm's plane) at the release.
    pub line_b_mm: Vec<f64>,
    /// How finely the rig's seeks stop (half-steps; 0: continuously, as the analytic
    /// rig's). A seek stops at the first step whose state changed, so the switch lies
    /// on average half a step before it: the engine takes it there, and reports the
    /// final pose from its fixes (the registers past the switch included) rather than
    /// as the model's fixed point.
    pub seek_step_half_steps: f64,
    /// After line A the waist turns back δ and this much more, then forward again by
    /// this; each back rotation B_r of the elbow likewise (deg; 0: straight back, as
    /// the report). The joint's play is then taken up the same way as when it was
    /// fixed, so its register means what it meant at the fix (the next step 1 relies on
    /// the elbow's).
    pub takeup_deg: f64,
    /// The trigger's thresholds (V: on, off), where the rig reports the analog signal
    /// with each seek's switch (the signal at the switch and at the half-step before it,
    /// `Observation::signal_v` and `signal_held_v`): the engine then puts each switch
    /// where the signal crossed the threshold between the two half-steps that bracket
    /// it, instead of half a step back. `None`: the trigger bit alone.
    pub signal_thresholds_v: Option<[f64; 2]>,
}

impl Default for EdgeModel {
    fn default() -> Self {
        Self::none()
    }
}

/// The largest offset accepted (mm): a footprint is a few millimetres across.
const MAX_OFFSET_MM: f64 = 20.0;

impl EdgeModel {
    /// The ideal sensor's: every offset zero.
    pub fn none() -> Self {
        Self {
            source: "none".into(),
            waist_offset_deg: None,
            trigger_height_offset_mm: 0.0,
            face_heights_mm: Vec::new(),
            line_a_mm: Vec::new(),
            line_b_mm: Vec::new(),
            seek_step_half_steps: 0.0,
            takeup_deg: 0.0,
            signal_thresholds_v: None,
        }
    }

    /// Whether every offset is zero and the procedure is the report's.
    pub fn is_zero(&self) -> bool {
        self.trigger_height_offset_mm == 0.0
            && self.line_a_mm.iter().all(|x| *x == 0.0)
            && self.line_b_mm.iter().all(|x| *x == 0.0)
            && self.seek_step_half_steps == 0.0
            && self.takeup_deg == 0.0
            && self.signal_thresholds_v.is_none()
    }

    /// How many half-steps before the position a seek stopped at its switch lay: where
    /// the signal crossed the threshold of the state it stopped at (`until`: on for
    /// fired, off for released) between `held_v` (a half-step before) and `at_v` (at
    /// the stop), in [0, 1]; half a step without the signal or the thresholds, or where
    /// the two readings do not bracket the threshold (noise).
    pub fn switch_back(&self, until_fired: bool, held_v: Option<f64>, at_v: Option<f64>) -> f64 {
        let (Some([on, off]), Some(held), Some(at)) = (self.signal_thresholds_v, held_v, at_v)
        else {
            return 0.5;
        };
        let threshold = if until_fired { on } else { off };
        // Fired: the signal rose through `on`; released: it fell through `off`.
        let (rise, need) = if until_fired {
            (at - held, threshold - held)
        } else {
            (held - at, held - threshold)
        };
        if !(rise > 0.0 && (0.0..=rise).contains(&need)) {
            return 0.5;
        }
        1.0 - need / rise
    }

    /// W's distance short of line A at the release, with the face at `face_mm`.
    pub fn line_a_at(&self, face_mm: f64) -> f64 {
        interpolate(&self.face_heights_mm, &self.line_a_mm, face_mm)
    }

    /// W's radial distance outside line B at the release, with the face at `face_mm`.
    pub fn line_b_at(&self, face_mm: f64) -> f64 {
        interpolate(&self.face_heights_mm, &self.line_b_mm, face_mm)
    }

    /// Checks the table's shape and values, and that it was made for this waist
    /// offset; the error names the field.
    pub fn validate(&self, waist_offset_deg: f64) -> Result<(), ConfigError> {
        let n = self.face_heights_mm.len();
        for (name, v) in [
            ("engine.edge_model.line_a_mm", &self.line_a_mm),
            ("engine.edge_model.line_b_mm", &self.line_b_mm),
        ] {
            if v.len() != n {
                return Err(ConfigError::out_of_range(
                    name,
                    v.len() as f64,
                    format!("needs one offset per face height ({n} in engine.edge_model.face_heights_mm)"),
                ));
            }
            if let Some(x) = v
                .iter()
                .find(|x| !(x.is_finite() && x.abs() <= MAX_OFFSET_MM))
            {
                return Err(ConfigError::out_of_range(
                    name,
                    *x,
                    format!("every offset must lie in [−{MAX_OFFSET_MM}, {MAX_OFFSET_MM}] mm"),
                ));
            }
        }
        let h = &self.face_heights_mm;
        if let Some(x) = h
            .iter()
            .find(|x| !(x.is_finite() && (0.0..=200.0).contains(*x)))
        {
            return Err(ConfigError::out_of_range(
                "engine.edge_model.face_heights_mm",
                *x,
                "every height must lie in [0, 200] mm",
            ));
        }
        if h.windows(2).any(|w| w[1] <= w[0]) {
            return Err(ConfigError::out_of_range(
                "engine.edge_model.face_heights_mm",
                h.first().copied().unwrap_or(0.0),
                "the heights must be strictly ascending",
            ));
        }
        if let Some([on, off]) = self.signal_thresholds_v {
            let ok = |v: f64| v.is_finite() && v > 0.0 && v <= 1000.0;
            if !(ok(on) && ok(off) && off <= on) {
                return Err(ConfigError::out_of_range(
                    "engine.edge_model.signal_thresholds_v",
                    if ok(on) { off } else { on },
                    "the trigger's on and off thresholds (V): 0 < off ≤ on ≤ 1000",
                ));
            }
        }
        let dh = self.trigger_height_offset_mm;
        if !(dh.is_finite() && dh.abs() <= MAX_OFFSET_MM) {
            return Err(ConfigError::out_of_range(
                "engine.edge_model.trigger_height_offset_mm",
                dh,
                format!("must lie in [−{MAX_OFFSET_MM}, {MAX_OFFSET_MM}] mm"),
            ));
        }
        for (name, v, hi) in [
            (
                "engine.edge_model.seek_step_half_steps",
                self.seek_step_half_steps,
                100.0,
            ),
            ("engine.edge_model.takeup_deg", self.takeup_deg, 10.0),
        ] {
            if !(v.is_finite() && (0.0..=hi).contains(&v)) {
                return Err(ConfigError::out_of_range(
                    name,
                    v,
                    format!("must lie in [0, {hi}]"),
                ));
            }
        }
        if self.line_b_mm.iter().any(|x| *x != 0.0) {
            // Line B's offsets hold for one angle of the baseline to the line: δ's.
            let d = self.waist_offset_deg.unwrap_or(f64::NAN);
            if !(d.is_finite() && (d - waist_offset_deg).abs() <= 1e-6) {
                return Err(ConfigError::out_of_range(
                    "engine.edge_model.waist_offset_deg",
                    d,
                    format!(
                        "the line-B offsets hold for the waist offset δ they were measured with ({}), but the engine uses δ = {waist_offset_deg}° (engine.waist_offset_deg): the baseline meets line B at another angle; give the δ of the measurement, or compute the model again for δ = {waist_offset_deg}°",
                        if d.is_finite() { format!("{d}°") } else { "not given".into() }
                    ),
                ));
            }
        }
        Ok(())
    }
}

/// Piecewise-linear interpolation of `ys` over ascending `xs`, held beyond the ends;
/// 0 for an empty table.
fn interpolate(xs: &[f64], ys: &[f64], x: f64) -> f64 {
    match xs.len() {
        0 => 0.0,
        1 => ys[0],
        n => {
            if x <= xs[0] {
                return ys[0];
            }
            if x >= xs[n - 1] {
                return ys[n - 1];
            }
            let i = xs.partition_point(|v| *v <= x).clamp(1, n - 1);
            let t = (x - xs[i - 1]) / (xs[i] - xs[i - 1]);
            ys[i - 1] + t * (ys[i] - ys[i - 1])
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table() -> EdgeModel {
        EdgeModel {
            source: "test".into(),
            waist_offset_deg: Some(5.0),
            trigger_height_offset_mm: 0.4,
            face_heights_mm: vec![6.0, 8.0, 10.0],
            line_a_mm: vec![1.0, 2.0, 4.0],
            line_b_mm: vec![-1.0, 0.0, 1.0],
            seek_step_half_steps: 1.0,
            takeup_deg: 1.0,
            signal_thresholds_v: None,
        }
    }

    #[test]
    fn offsets_interpolate_linearly_and_hold_beyond_the_ends() {
        let m = table();
        assert_eq!(m.line_a_at(7.0), 1.5);
        assert_eq!(m.line_a_at(9.5), 3.5);
        assert_eq!(m.line_a_at(2.0), 1.0);
        assert_eq!(m.line_a_at(12.0), 4.0);
        assert_eq!(m.line_b_at(8.0), 0.0);
        assert_eq!(EdgeModel::none().line_b_at(8.0), 0.0);
        assert!(EdgeModel::none().is_zero() && !m.is_zero());
    }

    #[test]
    fn the_switch_lies_where_the_signal_crossed_the_threshold() {
        let m = EdgeModel {
            signal_thresholds_v: Some([2.0, 1.5]),
            ..table()
        };
        // Fired: the signal rose from 1.0 to 3.0 through 2.0, halfway: half a step back.
        assert_eq!(m.switch_back(true, Some(1.0), Some(3.0)), 0.5);
        // From 1.9 to 2.3: the crossing a quarter of the way, three quarters back.
        assert!((m.switch_back(true, Some(1.9), Some(2.3)) - 0.75).abs() < 1e-12);
        // Released: fell from 1.6 to 1.2 through 1.5 (off): a quarter of the way.
        assert!((m.switch_back(false, Some(1.6), Some(1.2)) - 0.75).abs() < 1e-12);
        // Readings that do not bracket the threshold (noise), a missing reading, or no
        // thresholds: half a step, as the bit alone.
        assert_eq!(m.switch_back(true, Some(2.1), Some(2.3)), 0.5);
        assert_eq!(m.switch_back(false, Some(1.2), Some(1.6)), 0.5);
        assert_eq!(m.switch_back(true, None, Some(2.3)), 0.5);
        assert_eq!(table().switch_back(true, Some(1.0), Some(3.0)), 0.5);
        // Thresholds that are not a trigger's are refused with the field named.
        for t in [[1.0, 2.0], [f64::NAN, 1.0], [2.0, 0.0], [2000.0, 1.0]] {
            let m = EdgeModel {
                signal_thresholds_v: Some(t),
                ..table()
            };
            let e = m.validate(5.0).unwrap_err().to_string();
            assert!(e.contains("signal_thresholds_v"), "{t:?}: {e}");
        }
    }

    #[test]
    fn a_malformed_table_is_refused_with_the_field_named() {
        let mut m = table();
        assert!(m.validate(5.0).is_ok());
        let e = m.validate(4.0).unwrap_err().to_string();
        assert!(e.contains("waist_offset_deg") && e.contains("4"), "{e}");
        m.line_b_mm.pop();
        let e = m.validate(5.0).unwrap_err().to_string();
        assert!(e.contains("line_b_mm"), "{e}");
        let mut m = table();
        m.face_heights_mm = vec![6.0, 6.0, 10.0];
        assert!(m
            .validate(5.0)
            .unwrap_err()
            .to_string()
            .contains("ascending"));
        let mut m = table();
        m.line_a_mm[1] = f64::NAN;
        assert!(m.validate(5.0).is_err());
        // Line-B offsets without the δ they hold for, or with a δ that is not a number.
        for d in [None, Some(f64::NAN)] {
            let m = EdgeModel {
                waist_offset_deg: d,
                ..table()
            };
            let e = m.validate(5.0).unwrap_err().to_string();
            assert!(e.contains("waist_offset_deg"), "{e}");
        }
    }
}
