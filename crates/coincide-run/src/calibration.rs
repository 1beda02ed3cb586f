//! The calibration file (`--compensation FILE`): a versioned TOML file that says what it
//! was measured for (the configured sensor, the target), the engine's edge model, and
//! the measurements behind it, each with its standard error.
//!
//! ```toml
//! format_version = 1
//! comment = "coincide calibrate --rig sim, 2026-12-18"
//!
//! [identity]
//! sensor_sha256 = "…"   # SHA-256 of the configured sensor's canonical TOML (sensor_sha256)
//! sensor = "sensors/tcrt5000.toml"   # for people; not checked
//! target = "teachmover-t"            # the target's name
//! target_sha256 = "…"   # SHA-256 of its descriptor's JSON, as a recording's /config has it
//!
//! [edge_model]           # the fields of engine.edge_model in `init --format json`
//! …
//!
//! [measured]             # each optional: value and standard error
//! paper_reflectance = { value = 0.84, standard_error = 0.003 }
//! mount_offset_mm = { value = [0.12, -0.05], standard_error = [0.02, 0.02] }
//! residual_rms_v = 0.004
//! ```
//!
//! Reading refuses a future `format_version` (before anything else in the file is
//! read), and [`CalibrationFile::check_for`] a file measured for another sensor or
//! another target. A plain file with only `comment` and an `[edge_model]` table (what
//! [`crate::compensation::EdgeModelFile`] writes) still reads, as version 0 without an
//! identity: accepted for any sensor and target.

use std::path::Path;

use coincide_engine::EdgeModel;
use coincide_sensor::SensorConfig;
use coincide_target::TargetDescriptor;
use serde::{Deserialize, Serialize};

use crate::Error;

/// The calibration file's layout this library writes and reads.
pub const CALIBRATION_FORMAT_VERSION: u32 = 1;

/// A measured value and its standard error (the value's unit).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Measurement {
    pub value: f64,
    pub standard_error: f64,
}

/// A measured point of the plane (x, y) and the standard errors of its coordinates.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Measurement2 {
    #[serde(deserialize_with = "coincide_arm::exact::array")]
    pub value: [f64; 2],
    #[serde(deserialize_with = "coincide_arm::exact::array")]
    pub standard_error: [f64; 2],
}

/// What the calibration measured (each where it was measured).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Measured {
    /// The paper's diffuse IR reflectance in place.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub paper_reflectance: Option<Measurement>,
    /// The ink's diffuse IR reflectance in place.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ink_reflectance: Option<Measurement>,
    /// Where the sensor fires over this paper, from the trigger height (mm).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub trigger_height_offset_mm: Option<Measurement>,
    /// The sensor package's centre off the hand's roll axis, in the package frame at
    /// roll 0 (mm): x along the arm's plane, y across it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mount_offset_mm: Option<Measurement2>,
    /// The fit's residual RMS (V).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub residual_rms_v: Option<f64>,
    /// The package's centre off the roll axis across the arm's plane (mm), from the two
    /// rolls' crossings of line A (`coincide calibrate`; the footprint taken as
    /// symmetric about its baseline, as an emitter and a receiver on the baseline make it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mount_offset_y_mm: Option<Measurement>,
    /// Along the arm's plane, the two rolls' half-difference at line B at the firing
    /// height (mm): the mount offset plus the footprint's own asymmetry along its
    /// baseline, which two rolls cannot tell apart.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub roll_half_difference_x_mm: Option<Measurement>,
    /// The fit's residual RMS (µm) and the signal's noise at rest (V RMS).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub residual_rms_um: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise_v_rms: Option<f64>,
}

/// What a calibration was measured for.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrationIdentity {
    /// SHA-256 (hex) of the configured sensor's canonical TOML ([`sensor_sha256`]).
    pub sensor_sha256: String,
    /// The sensor in words (a file's path, or "the reference sensor"), for people: not
    /// checked.
    #[serde(default)]
    pub sensor: String,
    /// The target's name.
    pub target: String,
    /// SHA-256 (hex) of the target's descriptor ([`target_sha256`]).
    pub target_sha256: String,
}

impl CalibrationIdentity {
    /// The identity of `sensor` (`None`: the reference sensor), described as
    /// `sensor_text`, over `target`.
    pub fn of(sensor: Option<&SensorConfig>, sensor_text: &str, target: &TargetDescriptor) -> Self {
        Self {
            sensor_sha256: sensor_sha256(sensor),
            sensor: sensor_text.into(),
            target: target.name.clone(),
            target_sha256: target_sha256(target),
        }
    }
}

/// SHA-256 (hex) of a sensor's canonical TOML: its settings with every default filled
/// in, serialized in the fields' order (`SensorConfig::to_toml`), so that two files that
/// describe the same sensor (comments, key order, keys left at their defaults) have the
/// same hash. `None`: the reference sensor.
pub fn sensor_sha256(sensor: Option<&SensorConfig>) -> String {
    let default = SensorConfig::default();
    crate::sha256_hex(sensor.unwrap_or(&default).to_toml().as_bytes())
}

/// The hash [`sensor_sha256`] gave before 0.1.0, when the canonical TOML spelled the
/// paper's reflectance `background_reflectance`: a calibration file measured then
/// still names the same sensor.
fn legacy_sensor_sha256(sensor: Option<&SensorConfig>) -> String {
    let default = SensorConfig::default();
    let text = sensor.unwrap_or(&default).to_toml();
    let old = text.replacen("\npaper_reflectance = ", "\nbackground_reflectance = ", 1);
    crate::sha256_hex(old.as_bytes())
}

/// SHA-256 (hex) of a target descriptor's JSON: the hash a recording's header keeps as
/// `target_sha256`.
pub fn target_sha256(target: &TargetDescriptor) -> String {
    crate::sha256_hex(serde_json::to_string(target).unwrap_or_default().as_bytes())
}

/// A calibration file: its version, what it was measured for, the edge model, the
/// measurements.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrationFile {
    /// [`CALIBRATION_FORMAT_VERSION`]; 0 for a plain `[edge_model]` file (not written).
    pub format_version: u32,
    /// What wrote it, and when (text, for people).
    #[serde(default)]
    pub comment: String,
    /// What it was measured for (`None` only in a plain `[edge_model]` file).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub identity: Option<CalibrationIdentity>,
    pub edge_model: EdgeModel,
    #[serde(default)]
    pub measured: Measured,
}

/// The largest standard error or |value| a measurement may hold: beyond any length on
/// a bench (mm), reflectance or voltage.
const MAX_MEASURED: f64 = 1e6;

impl CalibrationFile {
    /// A version-1 file of `edge_model` measured for `identity`.
    pub fn new(identity: CalibrationIdentity, edge_model: EdgeModel, measured: Measured) -> Self {
        Self {
            format_version: CALIBRATION_FORMAT_VERSION,
            comment: String::new(),
            identity: Some(identity),
            edge_model,
            measured,
        }
    }

    /// Reads and checks `path` (TOML); the error names the file and what is wrong (bad
    /// input). A future `format_version` is refused before the rest is read.
    pub fn read(path: &Path) -> Result<Self, Error> {
        let bad =
            |why: String| Error::Conflict(format!("--compensation {}: {why}", path.display()));
        let bytes = coincide_arm::read_input_file(path, coincide_arm::MAX_SETTINGS_BYTES)
            .map_err(|e| bad(format!("cannot read it: {e}; give model, none or a calibration file (TOML, as `coincide calibrate` writes it, or a plain [edge_model] table: the fields of engine.edge_model in `init --format json`)")))?;
        let text = String::from_utf8(bytes).map_err(|_| bad("not UTF-8 text".into()))?;
        Self::parse(&text).map_err(bad)
    }

    /// Parses and checks a file's text; the error says what is wrong.
    pub fn parse(text: &str) -> Result<Self, String> {
        let value: toml::Table = toml::from_str(text).map_err(|e| {
            format!("not a calibration file (TOML with format_version, [identity] and [edge_model], or a plain [edge_model] table): {e}")
        })?;
        let file = match value.get("format_version") {
            None => {
                let plain: crate::compensation::EdgeModelFile =
                    toml::from_str(text).map_err(|e| {
                        format!("not an edge-model file (a TOML [edge_model] table, the fields of engine.edge_model in `init --format json`; a calibration file has format_version = {CALIBRATION_FORMAT_VERSION} and [identity] too): {e}")
                    })?;
                Self {
                    format_version: 0,
                    comment: plain.comment,
                    identity: None,
                    edge_model: plain.edge_model,
                    measured: Measured::default(),
                }
            }
            Some(v) => {
                let version = v.as_integer().ok_or_else(|| {
                    format!("format_version = {v}: not a whole number; this coincide reads version {CALIBRATION_FORMAT_VERSION}")
                })?;
                if version > i64::from(CALIBRATION_FORMAT_VERSION) {
                    return Err(format!(
                        "format_version = {version}: written by a newer coincide (this one reads calibration files up to version {CALIBRATION_FORMAT_VERSION}); update coincide, or calibrate again with this one"
                    ));
                }
                if version < 1 {
                    return Err(format!(
                        "format_version = {version}: calibration files start at version 1 (a plain [edge_model] file has no format_version)"
                    ));
                }
                let file: Self = toml::from_str(text)
                    .map_err(|e| format!("not a calibration file of version {version}: {e}"))?;
                if file.identity.is_none() {
                    return Err(format!(
                        "format_version = {version} but no [identity] section: a calibration file names the sensor and target it was measured for (sensor_sha256, target, target_sha256)"
                    ));
                }
                file
            }
        };
        file.check()?;
        Ok(file)
    }

    /// Checks the texts, the edge model and the measurements.
    fn check(&self) -> Result<(), String> {
        coincide_arm::check_text("comment", &self.comment, 16 * 1024, true)
            .map_err(|e| e.to_string())?;
        if let Some(id) = &self.identity {
            for (name, hash) in [
                ("identity.sensor_sha256", &id.sensor_sha256),
                ("identity.target_sha256", &id.target_sha256),
            ] {
                if hash.len() != 64 || !hash.bytes().all(|b| b.is_ascii_hexdigit()) {
                    return Err(format!(
                        "{name} = \"{}\": not a SHA-256 (64 hexadecimal digits)",
                        coincide_arm::escape_text(hash)
                    ));
                }
            }
            coincide_arm::check_text("identity.sensor", &id.sensor, 4096, false)
                .map_err(|e| e.to_string())?;
            coincide_arm::check_text("identity.target", &id.target, 4096, false)
                .map_err(|e| e.to_string())?;
        }
        self.edge_model
            .validate(self.edge_model.waist_offset_deg.unwrap_or(5.0))
            .map_err(|e| e.to_string())?;
        let m = &self.measured;
        let mut numbers: Vec<(&str, f64, bool)> = Vec::new();
        for (name, x) in [
            ("measured.paper_reflectance", &m.paper_reflectance),
            ("measured.ink_reflectance", &m.ink_reflectance),
            (
                "measured.trigger_height_offset_mm",
                &m.trigger_height_offset_mm,
            ),
        ] {
            if let Some(x) = x {
                numbers.push((name, x.value, false));
                numbers.push((name, x.standard_error, true));
            }
        }
        if let Some(x) = &m.mount_offset_mm {
            for k in 0..2 {
                numbers.push(("measured.mount_offset_mm", x.value[k], false));
                numbers.push(("measured.mount_offset_mm", x.standard_error[k], true));
            }
        }
        if let Some(v) = m.residual_rms_v {
            numbers.push(("measured.residual_rms_v", v, true));
        }
        for (name, v, nonnegative) in numbers {
            if !(v.is_finite() && v.abs() <= MAX_MEASURED && (!nonnegative || v >= 0.0)) {
                return Err(format!(
                    "{name}: {} is not a measurement ({})",
                    coincide_arm::display_number(v),
                    if nonnegative {
                        "a standard error or an RMS is a finite number ≥ 0"
                    } else {
                        "a value is a finite number"
                    }
                ));
            }
        }
        for (name, x) in [
            ("measured.paper_reflectance", &m.paper_reflectance),
            ("measured.ink_reflectance", &m.ink_reflectance),
        ] {
            if let Some(x) = x {
                coincide_artwork::check_reflectance(name, x.value).map_err(|e| e.to_string())?;
            }
        }
        Ok(())
    }

    /// Refuses (bad input) a file measured for another sensor than `sensor` (`None`: the
    /// reference sensor; `sensor_text` names it in the message) or another target than
    /// `target`. A plain `[edge_model]` file (no identity) is accepted. `path` names the
    /// file in the message.
    pub fn check_for(
        &self,
        path: &Path,
        sensor: Option<&SensorConfig>,
        sensor_text: &str,
        target: &TargetDescriptor,
    ) -> Result<(), Error> {
        let Some(id) = &self.identity else {
            return Ok(());
        };
        let bad =
            |why: String| Error::Conflict(format!("--compensation {}: {why}", path.display()));
        let ours = sensor_sha256(sensor);
        let same = |hash: &str| id.sensor_sha256.eq_ignore_ascii_case(hash);
        if !same(&ours) && !same(&legacy_sensor_sha256(sensor)) {
            return Err(bad(format!(
                "measured for another sensor ({}sensor_sha256 {}…) than this run's, {sensor_text} (sensor_sha256 {}…): calibrate this sensor (`coincide calibrate`), or give the sensor file the calibration was measured for (--sensor-file)",
                if id.sensor.is_empty() {
                    String::new()
                } else {
                    format!("{}, ", coincide_arm::escape_text(&id.sensor))
                },
                &id.sensor_sha256[..12.min(id.sensor_sha256.len())],
                &ours[..12]
            )));
        }
        let theirs_target = target_sha256(target);
        if id.target != target.name || !id.target_sha256.eq_ignore_ascii_case(&theirs_target) {
            return Err(bad(format!(
                "measured on another target ('{}', target_sha256 {}…) than this run's ('{}', target_sha256 {}…): calibrate on this target, or give the target the calibration was measured on (--target)",
                coincide_arm::escape_text(&id.target),
                &id.target_sha256[..12.min(id.target_sha256.len())],
                coincide_arm::escape_text(&target.name),
                &theirs_target[..12]
            )));
        }
        Ok(())
    }

    /// The file's text (TOML).
    pub fn to_toml(&self) -> Result<String, Error> {
        toml::to_string_pretty(self).map_err(|e| Error::Conflict(format!("calibration file: {e}")))
    }

    /// Writes the file to `path` whole: to a temporary name beside it (unique to the
    /// process and call), synced, then renamed over it, so no half-written file is left
    /// under its name. A `path` that exists and is not a regular file is refused.
    pub fn write(&self, path: &Path) -> Result<(), Error> {
        use std::io::Write;
        use std::sync::atomic::{AtomicU64, Ordering};
        static COUNTER: AtomicU64 = AtomicU64::new(0);
        if let Ok(meta) = std::fs::metadata(path) {
            if !meta.is_file() {
                return Err(Error::Conflict(format!(
                    "{}: it exists and is {}, not a regular file; refusing to replace it with a calibration file",
                    path.display(),
                    coincide_arm::file_kind(&meta)
                )));
            }
        }
        let text = self.to_toml()?;
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let tmp = coincide_arm::TempPath::new(path.with_file_name(format!(
            ".{name}.{}.{}.partial",
            std::process::id(),
            COUNTER.fetch_add(1, Ordering::Relaxed)
        )));
        let mut f = std::fs::File::create(tmp.path()).map_err(Error::write(tmp.path()))?;
        f.write_all(text.as_bytes())
            .map_err(Error::write(tmp.path()))?;
        f.sync_all().map_err(Error::write(tmp.path()))?;
        drop(f);
        tmp.persist(path).map_err(Error::write(path))
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    fn model() -> EdgeModel {
        EdgeModel {
            source: "model".into(),
            waist_offset_deg: Some(5.0),
            trigger_height_offset_mm: -0.01,
            face_heights_mm: vec![6.0, 7.0, 8.0],
            line_a_mm: vec![-1.7, -1.75, -1.8],
            line_b_mm: vec![-1.8, -1.85, -1.9],
            seek_step_half_steps: 0.0,
            takeup_deg: 0.0,
            signal_thresholds_v: None,
        }
    }

    fn file() -> CalibrationFile {
        let mut f = CalibrationFile::new(
            CalibrationIdentity::of(
                None,
                "the reference sensor",
                &TargetDescriptor::teachmover_t(),
            ),
            model(),
            Measured {
                paper_reflectance: Some(Measurement {
                    value: 0.84,
                    standard_error: 0.003,
                }),
                mount_offset_mm: Some(Measurement2 {
                    value: [0.12, -0.05],
                    standard_error: [0.02, 0.03],
                }),
                residual_rms_v: Some(0.004),
                ..Measured::default()
            },
        );
        f.comment = "a test".into();
        f
    }

    /// Written and read back, the same file; the temporary name is gone.
    #[test]
    fn a_calibration_file_reads_back_as_written() {
        let dir = std::env::temp_dir().join(format!("coincide-calibration-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("cal.toml");
        let f = file();
        f.write(&path).unwrap();
        assert_eq!(CalibrationFile::read(&path).unwrap(), f);
        let left: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(left, vec![std::ffi::OsString::from("cal.toml")]);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// The sensor's hash is of the settings, not of how a file spells them; another
    /// sensor has another.
    #[test]
    fn the_sensor_hash_is_of_the_settings() {
        let reference = SensorConfig::default();
        assert_eq!(sensor_sha256(None), sensor_sha256(Some(&reference)));
        let spelled: SensorConfig =
            toml::from_str("# a comment\n[emitter]\nexponent = 22.0\n").unwrap();
        let mut set = SensorConfig::default();
        set.emitter.exponent = 22.0;
        assert_eq!(sensor_sha256(Some(&spelled)), sensor_sha256(Some(&set)));
        assert_ne!(sensor_sha256(Some(&set)), sensor_sha256(None));
        assert_eq!(sensor_sha256(None).len(), 64);
    }

    /// A file measured when the canonical TOML spelled the paper's reflectance
    /// `background_reflectance` names the same sensor; another sensor's old hash does not.
    #[test]
    fn a_calibration_hashed_under_the_old_key_still_names_its_sensor() {
        let old_text = SensorConfig::default()
            .to_toml()
            .replace("paper_reflectance", "background_reflectance");
        assert!(old_text.contains("background_reflectance = 0.85"));
        let mut f = file();
        if let Some(id) = f.identity.as_mut() {
            id.sensor_sha256 = crate::sha256_hex(old_text.as_bytes());
        }
        let t = TargetDescriptor::teachmover_t();
        let p = Path::new("cal.toml");
        f.check_for(p, None, "the reference sensor", &t).unwrap();
        let mut other = SensorConfig::default();
        other.calibration.paper_reflectance = 0.8;
        assert!(f.check_for(p, Some(&other), "x", &t).is_err());
    }

    /// A future version is refused by its number, whatever else the file holds; a
    /// version-1 file without identity, and a bad measurement, are refused by name.
    #[test]
    fn a_future_version_and_a_file_without_identity_are_refused() {
        let text = file().to_toml().unwrap();
        let future = text.replace("format_version = 1", "format_version = 2")
            + "\n[a_section_of_the_future]\nx = 1\n";
        let e = CalibrationFile::parse(&future).unwrap_err();
        assert!(
            e.contains("format_version = 2") && e.contains("newer"),
            "{e}"
        );
        let mut anonymous = file();
        anonymous.identity = None;
        let e = CalibrationFile::parse(&anonymous.to_toml().unwrap()).unwrap_err();
        assert!(e.contains("[identity]"), "{e}");
        let negative = text.replace("standard_error = 0.003", "standard_error = -0.003");
        let e = CalibrationFile::parse(&negative).unwrap_err();
        assert!(e.contains("measured.paper_reflectance"), "{e}");
    }

    /// A plain `[edge_model]` file reads as version 0 without identity, and passes the
    /// identity check for any sensor and target.
    #[test]
    fn a_plain_edge_model_file_still_reads() {
        let plain = crate::compensation::EdgeModelFile {
            comment: "old".into(),
            edge_model: model(),
        };
        let f = CalibrationFile::parse(&plain.to_toml().unwrap()).unwrap();
        assert_eq!((f.format_version, f.identity.as_ref()), (0, None));
        assert_eq!(f.edge_model, model());
        let mut other = SensorConfig::default();
        other.geometry.separation_mm = 4.0;
        f.check_for(
            Path::new("x.toml"),
            Some(&other),
            "another",
            &TargetDescriptor::teachmover_t(),
        )
        .unwrap();
    }

    /// The identity check: this sensor and target pass; another sensor, or another
    /// target, are refused as bad input naming what differs.
    #[test]
    fn another_sensor_or_target_is_refused() {
        let f = file();
        let t = TargetDescriptor::teachmover_t();
        let p = Path::new("cal.toml");
        f.check_for(p, None, "the reference sensor", &t).unwrap();
        let mut other = SensorConfig::default();
        other.receiver.exponent += 1.0;
        let e = f
            .check_for(p, Some(&other), "the sensor of x.toml", &t)
            .unwrap_err();
        assert!(
            e.is_bad_input() && e.to_string().contains("another sensor"),
            "{e}"
        );
        let mut moved = t.clone();
        moved.line_b.k_mm += 1.0;
        let e = f
            .check_for(p, None, "the reference sensor", &moved)
            .unwrap_err();
        assert!(
            e.is_bad_input() && e.to_string().contains("another target"),
            "{e}"
        );
    }
}
