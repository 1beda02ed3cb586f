//! The procedure follows the sensor: the trigger heights a sensor can fire at, the one
//! chosen for it, and the clearances that follow, all from its curve over uniform paper
//! (the solid-angle quadrature of `coincide_sensor::uniform_card_flux_w`).
//!
//! A sensor calibrated to fire at h over the standard paper (ρ_std) fires coming down
//! at the height where ρ G(h′) = ρ_std G(h). That works only where
//! - h is beyond the curve's peak (closer than the peak the signal first reaches V_on
//!   higher up, on the far side of the peak);
//! - the darkest paper of the study (ρ_lo = 0.75) still reaches V_on at the peak:
//!   ρ_lo G_peak ≥ ρ_std G(h), with a 5 % signal margin for noise and tilt;
//! - the ink never fires, even at the peak, with a factor 2 margin:
//!   ρ_ink G_peak ≤ ρ_lo G(h) / 2.
//!
//! A configured trigger height that meets them stands (the report's 8 mm for the
//! reference sensor and the TCRT5000); otherwise the nearest to the report's that does
//! is chosen: the procedure's geometry (start region, uncertain-start descent, B_o) was
//! set for 8 mm and degrades the lower the trigger (see the README's sensor section).

use coincide_sensor::{uniform_card_flux_w, CurveQuadrature, SensorConfig};
use serde::{Deserialize, Serialize};

use std::path::Path;

use crate::{Error, Settings};

/// Papers the procedure must work over (diffuse IR reflectance).
pub const PAPER_RANGE: [f64; 2] = [0.75, 0.95];
/// The signal margin over the darkest paper.
pub const SIGNAL_MARGIN: f64 = 0.95;
/// The margin over the engine's dead-sensor check (its volts and its fraction) a start
/// height must leave.
pub const RISE_MARGIN: f64 = 1.5;
/// The margin against the ink firing.
pub const INK_MARGIN: f64 = 2.0;

/// What a sensor allows.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SensorProcedure {
    /// The face height of the curve's peak over uniform paper (mm).
    pub peak_mm: f64,
    /// The trigger heights it can be calibrated to (mm): from the nearest with the
    /// signal margin over the darkest paper, to the farthest that still rejects the ink.
    pub fires_mm: [f64; 2],
    /// The report's trigger height (the engine's default) where the sensor can fire
    /// there, else the nearest height it can, to 0.1 mm inside its range (mm).
    pub trigger_height_mm: f64,
    /// Motions keep the face at least this high (mm): half the trigger height, at most
    /// the engine's default 1 mm.
    pub min_clearance_mm: f64,
    pub standard_reflectance: f64,
    pub ink_reflectance: f64,
}

/// The curve on a grid of face heights.
fn curve(config: &SensorConfig, step: f64, top: f64) -> Vec<(f64, f64)> {
    let q = CurveQuadrature::default();
    let n = (top / step).round() as usize;
    (0..=n)
        .map(|i| {
            let h = step * i as f64;
            (h, uniform_card_flux_w(config, h, 1.0, &q))
        })
        .collect()
}

impl SensorProcedure {
    /// The procedure `config` allows over paper of `standard` reflectance (the
    /// calibration's) printed with ink of `ink`.
    pub fn derive(config: &SensorConfig, standard: f64, ink: f64) -> Result<Self, Error> {
        let g = curve(config, 0.05, 40.0);
        let (ip, &(peak_mm, gmax)) = g
            .iter()
            .enumerate()
            .max_by(|a, b| a.1 .1.total_cmp(&b.1 .1))
            .ok_or(Error::SensorBlind {
                paper_reflectance: standard,
            })?;
        if gmax.is_nan() || gmax <= 0.0 {
            return Err(Error::SensorBlind {
                paper_reflectance: standard,
            });
        }
        let near_level = gmax * SIGNAL_MARGIN * PAPER_RANGE[0] / standard;
        let far_level = gmax * INK_MARGIN * ink / PAPER_RANGE[0];
        // Beyond the peak the curve falls: the first height at or below each level.
        let cross = |level: f64| -> Option<f64> {
            g[ip..].windows(2).find_map(|w| {
                let ((h0, g0), (h1, g1)) = (w[0], w[1]);
                (g0 >= level && g1 < level).then(|| h0 + (h1 - h0) * (g0 - level) / (g0 - g1))
            })
        };
        let near = cross(near_level).unwrap_or(peak_mm);
        let far = cross(far_level).unwrap_or(g[g.len() - 1].0);
        let report = coincide_engine::EngineConfig::default().trigger_height_mm;
        let trigger = report.clamp((near * 10.0).ceil() / 10.0, (far * 10.0).floor() / 10.0);
        Ok(Self {
            peak_mm,
            fires_mm: [near, far],
            trigger_height_mm: trigger,
            min_clearance_mm: (0.5 * trigger).min(1.0),
            standard_reflectance: standard,
            ink_reflectance: ink,
        })
    }

    /// The lowest face height at which the standard paper still reads white for a
    /// sensor calibrated at `trigger_height_mm` (the near end of its detection window,
    /// as the engine finds it), plus the sensing margin: step 2 must keep the face above.
    pub fn sensing_floor_mm(&self, config: &SensorConfig, trigger_height_mm: f64) -> f64 {
        let q = CurveQuadrature::default();
        let on = uniform_card_flux_w(config, trigger_height_mm, 1.0, &q);
        let near = (0..=((self.peak_mm / 0.02).ceil() as usize))
            .map(|i| 0.02 * i as f64)
            .find(|&h| uniform_card_flux_w(config, h, 1.0, &q) >= on)
            .unwrap_or(self.peak_mm);
        near + crate::SENSING_MARGIN_MM
    }

    /// The start region's largest forearm angle from vertical (deg): the report's
    /// tolerance B_o = cos⁻¹((L2 − h + c)/L2), c the larger of the motion clearance and
    /// the sensing floor, less the 0.25° the engine widens the region's joint box by and
    /// 0.05° more, and never more than `region_deg`.
    pub fn forearm_limit_deg(
        l2_mm: f64,
        trigger_height_mm: f64,
        floor_mm: f64,
        region_deg: f64,
    ) -> f64 {
        let c = ((l2_mm - trigger_height_mm + floor_mm) / l2_mm).clamp(-1.0, 1.0);
        (c.acos().to_degrees() - 0.3).max(0.1).min(region_deg)
    }

    /// The highest start (face height, mm) from which a working sensor passes the
    /// engine's dead-sensor check on the way down (`coincide_engine::SIGNAL_RISE`) with
    /// [`RISE_MARGIN`] to spare over paper of `paper` reflectance: at every height from
    /// the trigger height up to it, 2 mm of descent raises the signal by 1.5 times the
    /// volts and the fraction the check asks.
    pub fn max_start_height_mm(
        config: &SensorConfig,
        trigger_height_mm: f64,
        paper: f64,
        top_mm: f64,
    ) -> f64 {
        let (over, ratio, volts) = coincide_engine::SIGNAL_RISE;
        let q = CurveQuadrature::default();
        let e = &config.electronics;
        let v = |h: f64| {
            let light = paper * uniform_card_flux_w(config, h, 1.0, &q)
                + config.optics.ambient_w
                + e.crosstalk_w;
            e.load_ohm * (e.responsivity_a_per_w * light + e.dark_current_a)
        };
        let mut h = trigger_height_mm + over;
        while h <= top_mm {
            let (lo, hi) = (v(h - over), v(h));
            if !(lo - hi >= RISE_MARGIN * volts && lo >= (1.0 + RISE_MARGIN * (ratio - 1.0)) * hi) {
                return h - 0.5;
            }
            h += 0.5;
        }
        top_mm
    }

    /// Whether the sensor can be calibrated to fire at `h`.
    pub fn can_fire_at(&self, h: f64) -> bool {
        h >= self.fires_mm[0] - 1e-9 && h <= self.fires_mm[1] + 1e-9
    }

    /// Refuses a trigger height the sensor cannot fire at, naming where it can.
    pub fn check(&self, trigger_height_mm: f64, sensor: &str) -> Result<(), Error> {
        if self.can_fire_at(trigger_height_mm) {
            return Ok(());
        }
        Err(Error::OutOfRange {
            name: "engine.trigger_height_mm (--trigger-height)".into(),
            value: coincide_arm::display_number(trigger_height_mm),
            expected: format!(
                "{sensor} cannot fire there over paper {}–{} without risking the ink ({}): it can be \
                 calibrated to fire between {:.2} and {:.2} mm above the paper (its signal peaks at \
                 {:.2} mm; the nearest to the report's 8 mm: {:.1} mm)",
                PAPER_RANGE[0],
                PAPER_RANGE[1],
                self.ink_reflectance,
                self.fires_mm[0],
                self.fires_mm[1],
                self.peak_mm,
                self.trigger_height_mm
            ),
        })
    }
}

/// The signal's relative fall with height over uniform paper at face height `h`:
/// −d ln G / dh (1/mm), by a central difference 0.05 mm either side.
pub fn relative_rise_per_mm(config: &SensorConfig, h: f64) -> f64 {
    let q = CurveQuadrature::default();
    let d = 0.05;
    let g = |h: f64| uniform_card_flux_w(config, h, 1.0, &q);
    ((g(h - d) / g(h + d)).ln() / (2.0 * d)).abs()
}

/// How the engine's seek margins (set for the reference sensor at the report's 8 mm)
/// scale for `config` firing at `h`: the reference's relative rise there over this
/// sensor's at `h`, clamped to [1/4, 4]. A noise or hysteresis of a given fraction of
/// the signal spans less height where the signal changes faster. 1 for the reference
/// sensor at 8 mm.
pub fn margin_scale(config: &SensorConfig, h: f64) -> f64 {
    let reference = SensorConfig::default();
    let report = coincide_engine::EngineConfig::default().trigger_height_mm;
    if *config == reference && h == report {
        return 1.0;
    }
    let ours = relative_rise_per_mm(config, h);
    let theirs = relative_rise_per_mm(&reference, report);
    if !(ours.is_finite() && ours > 0.0 && theirs.is_finite()) {
        return 1.0;
    }
    (theirs / ours).clamp(0.25, 4.0)
}

/// The procedure follows the sensor: with a sensor file and no --trigger-height, the
/// engine's trigger height where the sensor can fire at it, else the nearest height it
/// can work at; any trigger height it cannot fire at refused
/// (exit 2) before anything moves, naming the heights where it can; the motion clearance
/// no lower than half the trigger height allows; the seek margins (the trigger margin and
/// the lift clearance) scaled by the sensor's rise ([`margin_scale`]) where they are the
/// engine's defaults; the start region's highest face and forearm limit from the curve.
pub fn follow_the_sensor(
    settings: &mut Settings,
    sensor: Option<&coincide_sensor::SensorConfig>,
    sensor_file: Option<&Path>,
    trigger_height: Option<f64>,
    inks: Option<&coincide_artwork::Inks>,
    ink: &str,
) -> Result<SensorProcedure, Error> {
    let default = coincide_sensor::SensorConfig::default();
    let config = sensor.unwrap_or(&default);
    let inks_default = coincide_artwork::Inks::default();
    let inks = inks.unwrap_or(&inks_default);
    let paper = inks.get("paper")?;
    let ink_r = inks.get(ink)?;
    let p = SensorProcedure::derive(config, paper, ink_r)?;
    let e = &mut settings.engine;
    if sensor_file.is_some() && trigger_height.is_none() && !p.can_fire_at(e.trigger_height_mm) {
        e.trigger_height_mm = p.trigger_height_mm;
    }
    let name = match sensor_file {
        Some(f) => format!("the sensor of {}", f.display()),
        None => "the reference sensor".to_string(),
    };
    p.check(e.trigger_height_mm, &name)?;
    e.min_clearance_mm = e.min_clearance_mm.min(p.min_clearance_mm);
    // The seek margins were set for the reference sensor at the report's 8 mm: scaled
    // by how steeply this sensor's signal changes with height where it fires (a given
    // fraction of signal, from noise or hysteresis, is that much less height where it
    // rises faster). Values a user set stand.
    let defaults = coincide_engine::EngineConfig::default();
    let scale = margin_scale(config, e.trigger_height_mm);
    if e.trigger_margin_mm == defaults.trigger_margin_mm {
        e.trigger_margin_mm = defaults.trigger_margin_mm * scale;
    }
    if e.lift_clearance_mm == defaults.lift_clearance_mm {
        e.lift_clearance_mm = defaults.lift_clearance_mm * scale;
    }
    // The start region: the forearm near enough vertical that step 2 keeps the face
    // above the clearance and the sensing floor at this trigger height.
    let floor = p
        .sensing_floor_mm(config, e.trigger_height_mm)
        .max(e.min_clearance_mm);
    let top = SensorProcedure::max_start_height_mm(
        config,
        e.trigger_height_mm,
        paper,
        e.start_region.face_height_mm[1],
    );
    let r = &mut e.start_region;
    if top < r.face_height_mm[0] {
        return Err(Error::Conflict(format!(
            "{name} at a trigger height of {} mm: its signal rises too little to tell a working sensor from a dead one above {top:.1} mm, below the start region's lowest face height {} mm (engine.start_region.face_height_mm)",
            e.trigger_height_mm, r.face_height_mm[0]
        )));
    }
    r.face_height_mm[1] = top;
    r.forearm_from_vertical_deg = SensorProcedure::forearm_limit_deg(
        settings.arm.l2_mm,
        e.trigger_height_mm,
        floor,
        r.forearm_from_vertical_deg,
    );
    settings.validate_engine()?;
    Ok(p)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use coincide_sensor::{flux, SensorPose, Uniform};

    /// The reference sensor can fire at the report's 8 mm, not at its peak (5.9 mm);
    /// the range's near end checked against the reference integrator's curve.
    #[test]
    fn the_reference_sensor_allows_the_reports_eight_millimetres() {
        let c = SensorConfig::default();
        let p = SensorProcedure::derive(&c, 0.85, 0.05).unwrap();
        assert!(p.can_fire_at(8.0) && !p.can_fire_at(6.0), "{p:?}");
        assert!(p.trigger_height_mm == 8.0 && p.fires_mm[1] > 15.0, "{p:?}");
        // At the near end the reference integrator's signal is the margin's fraction of
        // its peak (within 1 %).
        let at = |h: f64| flux(&c, &SensorPose::at_height(h), &Uniform(1.0));
        let peak = (0..40)
            .map(|i| at(p.peak_mm - 0.2 + 0.01 * f64::from(i)))
            .fold(0.0, f64::max);
        let ratio = at(p.fires_mm[0]) / peak;
        let want = SIGNAL_MARGIN * PAPER_RANGE[0] / 0.85;
        assert!((ratio / want - 1.0).abs() < 0.01, "{ratio} vs {want}");
    }

    /// The seek margins scale by the reference's relative rise at 8 mm over the
    /// sensor's where it fires: 1 for the reference itself; the rise checked against a
    /// finite difference of the reference integrator (within 2 %).
    #[test]
    fn the_seek_margins_scale_with_the_sensors_rise() {
        let c = SensorConfig::default();
        assert_eq!(margin_scale(&c, 8.0), 1.0);
        let at = |h: f64| flux(&c, &SensorPose::at_height(h), &Uniform(1.0));
        for h in [7.0, 8.0, 10.0] {
            let want = (at(h - 0.1) / at(h + 0.1)).ln() / 0.2;
            let got = relative_rise_per_mm(&c, h);
            assert!((got / want - 1.0).abs() < 0.02, "{h} mm: {got} vs {want}");
        }
        // Nearer the peak (5.9 mm), where the curve is flat, a fraction of signal spans
        // more height: larger margins.
        assert!(margin_scale(&c, 6.5) > 1.5, "{}", margin_scale(&c, 6.5));
        let mut steep = c.clone();
        steep.geometry.separation_mm = 3.0;
        let s = margin_scale(&steep, 8.0);
        assert!(
            s.is_finite() && s != 1.0 && (0.25..=4.0).contains(&s),
            "{s}"
        );
    }
}
