//! The sensor's settings. The defaults are the reference sensor of
//! `shared/notes/sensor-physics.md`; every value can be overridden from TOML.

use coincide_arm::ConfigError;
use serde::{Deserialize, Serialize};

/// Where the emitter and receiver sit and where they look, in the package frame:
/// x along the baseline (emitter side positive), y across it, z up (away from the
/// surface); the origin is the centre of the package face.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Geometry {
    /// Emitter-receiver separation, centre to centre, in the plane of the axes.
    pub separation_mm: f64,
    /// Where the two axes cross, in front of the package's front face.
    pub crossing_distance_mm: f64,
    /// How far the emitter and receiver sit behind the front face (mm). Every height
    /// (a pose's, the trigger height, a datasheet's distance) is the front face's; the
    /// optics are `recess_mm` higher. 0 for the reference sensor.
    pub recess_mm: f64,
    /// Explicit emitter position (package frame); overrides the separation.
    #[serde(default, deserialize_with = "coincide_arm::exact::option_array")]
    pub emitter_position_mm: Option<[f64; 3]>,
    /// Explicit emitter axis (package frame, normalised on use).
    #[serde(default, deserialize_with = "coincide_arm::exact::option_array")]
    pub emitter_axis: Option<[f64; 3]>,
    #[serde(default, deserialize_with = "coincide_arm::exact::option_array")]
    pub receiver_position_mm: Option<[f64; 3]>,
    #[serde(default, deserialize_with = "coincide_arm::exact::option_array")]
    pub receiver_axis: Option<[f64; 3]>,
}

impl Default for Geometry {
    fn default() -> Self {
        Self {
            separation_mm: 5.0,
            crossing_distance_mm: 10.0,
            recess_mm: 0.0,
            emitter_position_mm: None,
            emitter_axis: None,
            receiver_position_mm: None,
            receiver_axis: None,
        }
    }
}

/// The IR LED: I(θ) = I0 cos^m θ inside a cutoff cone.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Emitter {
    /// On-axis radiant intensity I0.
    pub intensity_w_per_sr: f64,
    /// m (cos^m θ½ = 1/2: m = 20 gives θ½ ≈ 15°).
    pub exponent: f64,
    pub cutoff_deg: f64,
}

impl Default for Emitter {
    fn default() -> Self {
        Self {
            intensity_w_per_sr: 0.010,
            exponent: 20.0,
            cutoff_deg: 45.0,
        }
    }
}

/// The receiver's aperture.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum Aperture {
    /// A point with the area of the disk (the note's reference numbers use it).
    Point { radius_mm: f64 },
    /// A disk perpendicular to the receiver axis, integrated over its area.
    Disk { radius_mm: f64 },
}

impl Aperture {
    pub fn radius_mm(&self) -> f64 {
        match *self {
            Aperture::Point { radius_mm } | Aperture::Disk { radius_mm } => radius_mm,
        }
    }

    pub fn area_mm2(&self) -> f64 {
        std::f64::consts::PI * self.radius_mm().powi(2)
    }
}

/// The phototransistor's lens: response cos^k θ inside a hard acceptance limit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Receiver {
    pub aperture: Aperture,
    pub exponent: f64,
    pub acceptance_deg: f64,
}

impl Default for Receiver {
    fn default() -> Self {
        Self {
            aperture: Aperture::Disk { radius_mm: 0.5 },
            exponent: 10.0,
            acceptance_deg: 60.0,
        }
    }
}

/// A glossy lobe on top of the Lambertian print (normalised Phong).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Specular {
    /// Specular albedo ρ_s (0 = matte).
    pub reflectance: f64,
    /// Lobe exponent n: larger is sharper.
    pub exponent: f64,
}

impl Default for Specular {
    fn default() -> Self {
        Self {
            reflectance: 0.0,
            exponent: 50.0,
        }
    }
}

/// Optics beyond the device: the surface's gloss, ambient IR, the sensor's tilt.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Optics {
    pub specular: Specular,
    /// Ambient IR flux reaching the receiver whatever the surface.
    pub ambient_w: f64,
    /// Tilt of the package about its baseline (x) and across it (y): the wrist not
    /// quite vertical.
    #[serde(deserialize_with = "coincide_arm::exact::array")]
    pub tilt_deg: [f64; 2],
}

impl Default for Optics {
    fn default() -> Self {
        Self {
            specular: Specular::default(),
            ambient_w: 0.0,
            tilt_deg: [0.0, 0.0],
        }
    }
}

/// The electronics: photocurrent over a load resistor into a Schmitt trigger.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Electronics {
    /// Collector current per watt of IR on the aperture (phototransistor gain included).
    pub responsivity_a_per_w: f64,
    pub load_ohm: f64,
    pub dark_current_a: f64,
    /// Flux that leaks from emitter to receiver inside the package.
    pub crosstalk_w: f64,
    /// Noise on the signal, RMS (from a seeded generator).
    pub noise_v_rms: f64,
    pub seed: u64,
    /// Explicit trigger thresholds; when absent they come from the calibration.
    pub v_on: Option<f64>,
    pub v_off: Option<f64>,
}

impl Default for Electronics {
    fn default() -> Self {
        Self {
            responsivity_a_per_w: 20.0,
            load_ohm: 10_000.0,
            dark_current_a: 1e-8,
            crosstalk_w: 0.0,
            noise_v_rms: 0.0,
            seed: 1,
            v_on: None,
            v_off: None,
        }
    }
}

/// The report's variable resistor: the on threshold set so that the sensor fires at
/// `trigger_height_mm` above paper of `paper_reflectance`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Calibration {
    /// The reflectance of the paper the threshold is set over, in [0, 1]. Spelled
    /// `background_reflectance` before 0.1.0; that key is still read.
    #[serde(alias = "background_reflectance")]
    pub paper_reflectance: f64,
    pub trigger_height_mm: f64,
    /// V_off = V_on (1 − hysteresis).
    pub hysteresis: f64,
}

impl Default for Calibration {
    fn default() -> Self {
        Self {
            paper_reflectance: 0.85,
            trigger_height_mm: 8.0,
            hysteresis: 0.1,
        }
    }
}

/// The whole sensor.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorConfig {
    pub geometry: Geometry,
    pub emitter: Emitter,
    pub receiver: Receiver,
    pub optics: Optics,
    pub electronics: Electronics,
    pub calibration: Calibration,
}

fn range(name: &str, v: f64, lo: f64, hi: f64, lo_open: bool) -> Result<(), ConfigError> {
    let ok = v.is_finite() && v <= hi && if lo_open { v > lo } else { v >= lo };
    if ok {
        Ok(())
    } else {
        let open = if lo_open { "(" } else { "[" };
        Err(ConfigError::out_of_range(
            name,
            v,
            format!("must lie in {open}{lo}, {hi}]"),
        ))
    }
}

fn vector(name: &str, v: &Option<[f64; 3]>, nonzero: bool) -> Result<(), ConfigError> {
    if let Some(v) = v {
        let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        if !v.iter().all(|c| c.is_finite()) || (nonzero && n < 1e-12) {
            return Err(ConfigError::OutOfRange {
                parameter: name.to_string(),
                value: format!("{v:?}"),
                valid: "must be three finite numbers (a direction must not be zero)".into(),
            });
        }
    }
    Ok(())
}

impl SensorConfig {
    /// Loads a TOML file; keys left out keep the reference sensor's values.
    pub fn from_toml_file(path: &std::path::Path) -> Result<Self, ConfigError> {
        coincide_arm::load_validated(path, "sensor", Self::validate)
    }

    pub fn to_toml(&self) -> String {
        coincide_arm::to_toml_string(self)
    }

    /// Checks every value; the error names the parameter, its value and the valid range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let g = &self.geometry;
        range(
            "sensor.geometry.separation_mm",
            g.separation_mm,
            0.0,
            100.0,
            false,
        )?;
        range(
            "sensor.geometry.crossing_distance_mm",
            g.crossing_distance_mm,
            0.0,
            1000.0,
            true,
        )?;
        range("sensor.geometry.recess_mm", g.recess_mm, 0.0, 50.0, false)?;
        vector(
            "sensor.geometry.emitter_position_mm",
            &g.emitter_position_mm,
            false,
        )?;
        vector(
            "sensor.geometry.receiver_position_mm",
            &g.receiver_position_mm,
            false,
        )?;
        vector("sensor.geometry.emitter_axis", &g.emitter_axis, true)?;
        vector("sensor.geometry.receiver_axis", &g.receiver_axis, true)?;
        let e = &self.emitter;
        range(
            "sensor.emitter.intensity_w_per_sr",
            e.intensity_w_per_sr,
            0.0,
            100.0,
            true,
        )?;
        range("sensor.emitter.exponent", e.exponent, 0.0, 10_000.0, false)?;
        range("sensor.emitter.cutoff_deg", e.cutoff_deg, 0.0, 90.0, true)?;
        let r = &self.receiver;
        range(
            "sensor.receiver.aperture.radius_mm",
            r.aperture.radius_mm(),
            0.0,
            50.0,
            true,
        )?;
        range("sensor.receiver.exponent", r.exponent, 0.0, 10_000.0, false)?;
        range(
            "sensor.receiver.acceptance_deg",
            r.acceptance_deg,
            0.0,
            90.0,
            true,
        )?;
        let o = &self.optics;
        range(
            "sensor.optics.specular.reflectance",
            o.specular.reflectance,
            0.0,
            1.0,
            false,
        )?;
        range(
            "sensor.optics.specular.exponent",
            o.specular.exponent,
            0.0,
            100_000.0,
            false,
        )?;
        range("sensor.optics.ambient_w", o.ambient_w, 0.0, 1.0, false)?;
        range(
            "sensor.optics.tilt_deg[0]",
            o.tilt_deg[0],
            -45.0,
            45.0,
            false,
        )?;
        range(
            "sensor.optics.tilt_deg[1]",
            o.tilt_deg[1],
            -45.0,
            45.0,
            false,
        )?;
        let el = &self.electronics;
        range(
            "sensor.electronics.responsivity_a_per_w",
            el.responsivity_a_per_w,
            0.0,
            1e6,
            true,
        )?;
        range("sensor.electronics.load_ohm", el.load_ohm, 0.0, 1e9, true)?;
        range(
            "sensor.electronics.dark_current_a",
            el.dark_current_a,
            0.0,
            1.0,
            false,
        )?;
        range(
            "sensor.electronics.crosstalk_w",
            el.crosstalk_w,
            0.0,
            1.0,
            false,
        )?;
        range(
            "sensor.electronics.noise_v_rms",
            el.noise_v_rms,
            0.0,
            100.0,
            false,
        )?;
        if let Some(v) = el.v_on {
            range("sensor.electronics.v_on", v, 0.0, 1e6, true)?;
        }
        if let (Some(on), Some(off)) = (el.v_on, el.v_off) {
            range("sensor.electronics.v_off", off, 0.0, on, false)?;
        }
        let c = &self.calibration;
        range(
            "sensor.calibration.paper_reflectance",
            c.paper_reflectance,
            0.0,
            1.0,
            true,
        )?;
        range(
            "sensor.calibration.trigger_height_mm",
            c.trigger_height_mm,
            0.0,
            100.0,
            true,
        )?;
        range(
            "sensor.calibration.hysteresis",
            c.hysteresis,
            0.0,
            1.0,
            false,
        )?;
        Ok(())
    }

    /// The emitter's half-intensity angle θ½ (cos^m θ½ = 1/2), degrees.
    pub fn emitter_half_angle_deg(&self) -> f64 {
        0.5f64
            .powf(1.0 / self.emitter.exponent.max(1e-12))
            .acos()
            .to_degrees()
    }
}

#[cfg(test)]
mod tests {
    use super::SensorConfig;

    #[test]
    fn the_paper_reflectance_keeps_its_old_key_as_an_alias() {
        let dir = std::env::temp_dir().join(format!("coincide-alias-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let read = |key: &str| {
            let p = dir.join(format!("{key}.toml"));
            std::fs::write(&p, format!("[calibration]\n{key} = 0.7\n")).unwrap();
            SensorConfig::from_toml_file(&p).unwrap()
        };
        let (old, new) = (read("background_reflectance"), read("paper_reflectance"));
        std::fs::remove_dir_all(&dir).ok();
        assert_eq!(old.calibration.paper_reflectance, 0.7);
        assert_eq!(old, new);
        assert!(new.to_toml().contains("paper_reflectance = 0.7"));
        assert!(!new.to_toml().contains("background_reflectance"));
    }
}
