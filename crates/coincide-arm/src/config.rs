use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::{read_input_file, Joint};

/// A value that is out of its valid range, or a file that cannot be used.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ConfigError {
    /// A parameter outside its valid range (NaN included).
    #[error("{parameter} = {value}: {valid}")]
    OutOfRange {
        parameter: String,
        value: String,
        valid: String,
    },
    /// A file that cannot be read.
    #[error("cannot read {path}: {source}")]
    Read {
        path: String,
        #[source]
        source: std::io::Error,
    },
    /// A file that is not valid TOML, or has unknown or mistyped keys.
    #[error("{path} is not a valid {what} file: {message}")]
    Parse {
        path: String,
        what: &'static str,
        message: String,
    },
}

impl ConfigError {
    /// The error for `parameter = value` with the range it must lie in.
    pub fn out_of_range(
        parameter: impl Into<String>,
        value: f64,
        valid: impl Into<String>,
    ) -> Self {
        ConfigError::OutOfRange {
            parameter: parameter.into(),
            value: display_number(value),
            valid: valid.into(),
        }
    }

    /// Reads and parses a TOML file; `what` names the kind of file in messages.
    pub fn load_toml<T: serde::de::DeserializeOwned>(
        path: &Path,
        what: &'static str,
    ) -> Result<T, ConfigError> {
        let bytes =
            read_input_file(path, MAX_SETTINGS_BYTES).map_err(|source| ConfigError::Read {
                path: path.display().to_string(),
                source,
            })?;
        let text = String::from_utf8(bytes).map_err(|e| ConfigError::Parse {
            path: path.display().to_string(),
            what,
            message: format!("not UTF-8 text (byte {})", e.utf8_error().valid_up_to()),
        })?;
        toml::from_str(&text).map_err(|e| ConfigError::Parse {
            path: path.display().to_string(),
            what,
            message: e.to_string().trim_end().replace('\n', "\n  "),
        })
    }
}

/// The largest settings file read (bytes): a TOML file of settings is a few kB.
pub const MAX_SETTINGS_BYTES: u64 = 1 << 20;

/// A number for a message: plain where that is short, else in scientific notation
/// (`1e308`, not 309 digits).
pub fn display_number(value: f64) -> String {
    let a = value.abs();
    if value.is_finite() && a != 0.0 && !(1e-4..1e9).contains(&a) {
        format!("{value:e}")
    } else {
        format!("{value}")
    }
}

/// Reads a TOML settings file and checks it with `validate`: the one way every
/// settings file (arm, target, engine, sensor) is loaded.
pub fn load_validated<T: serde::de::DeserializeOwned>(
    path: &Path,
    what: &'static str,
    validate: impl Fn(&T) -> Result<(), ConfigError>,
) -> Result<T, ConfigError> {
    let value: T = ConfigError::load_toml(path, what)?;
    validate(&value)?;
    Ok(value)
}

/// Settings as TOML, as a file would hold them.
pub fn to_toml_string<T: Serialize>(value: &T) -> String {
    toml::to_string(value).unwrap_or_else(|e| format!("# cannot serialise: {e}\n"))
}

/// Checks that a length is finite and strictly positive.
pub fn check_positive(parameter: &str, value: f64, unit: &str) -> Result<(), ConfigError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(ConfigError::out_of_range(
            parameter,
            value,
            format!("must be a finite value > 0 {unit}"),
        ))
    }
}

/// Half-steps per radian of each joint.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HalfStepsPerRad {
    pub waist: f64,
    pub shoulder: f64,
    pub elbow: f64,
}

impl HalfStepsPerRad {
    pub fn get(&self, joint: Joint) -> f64 {
        match joint {
            Joint::Waist => self.waist,
            Joint::Shoulder => self.shoulder,
            Joint::Elbow => self.elbow,
        }
    }
}

/// Joint ranges in degrees, `[min, max]`.
///
/// The elbow's range is that of the *relative* elbow joint, B − A (the angle between the
/// links, 0 with the arm straight, negative folding the forearm down), which is what the
/// TeachMover's mechanical stops limit.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointLimits {
    #[serde(deserialize_with = "crate::exact::array")]
    pub waist_deg: [f64; 2],
    #[serde(deserialize_with = "crate::exact::array")]
    pub shoulder_deg: [f64; 2],
    #[serde(deserialize_with = "crate::exact::array")]
    pub elbow_relative_deg: [f64; 2],
}

/// The arm's geometry and actuation. Every value is a setting; the defaults are the
/// TeachMover's, with the report's sensor-carrying end effector (L3 = 109 mm).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ArmConfig {
    /// Upper arm, shoulder axis to elbow axis.
    pub l1_mm: f64,
    /// Forearm, elbow axis to the wrist point W.
    pub l2_mm: f64,
    /// Height of the shoulder axis above the work surface.
    pub h_mm: f64,
    /// Wrist point W down to the sensor face, the hand held vertical.
    pub l3_mm: f64,
    pub half_steps_per_rad: HalfStepsPerRad,
    pub limits: JointLimits,
}

impl Default for ArmConfig {
    fn default() -> Self {
        Self::teachmover()
    }
}

/// The range of `half_steps_per_rad` accepted: from 10 (5.7° a half-step) to 100,000
/// (0.01 mrad), a hundred times the TeachMover's resolution at most; the simulated rig
/// plans every half-step of a motion, so the bound keeps a seek within a few MB.
pub const HALF_STEPS_PER_RAD_RANGE: (f64, f64) = (10.0, 1e5);

/// The longest link or height accepted (mm).
pub const MAX_LENGTH_MM: f64 = 10_000.0;

impl ArmConfig {
    /// The MICROBOT TeachMover with the report's end effector.
    pub fn teachmover() -> Self {
        Self {
            l1_mm: 177.8,
            l2_mm: 177.8,
            h_mm: 195.0,
            l3_mm: 109.0,
            half_steps_per_rad: HalfStepsPerRad {
                waist: 1125.0,
                shoulder: 1125.0,
                elbow: 661.8,
            },
            limits: JointLimits {
                waist_deg: [-90.0, 90.0],
                shoulder_deg: [-35.0, 144.0],
                elbow_relative_deg: [-149.0, 0.0],
            },
        }
    }

    /// Loads a TOML file; keys left out keep the TeachMover defaults.
    pub fn from_toml_file(path: &Path) -> Result<Self, ConfigError> {
        load_validated(path, "arm", Self::validate)
    }

    /// The configuration as TOML, as a file would hold it.
    pub fn to_toml(&self) -> String {
        to_toml_string(self)
    }

    /// Checks every value; the error names the parameter, its value and the valid range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check_positive("arm.l1_mm", self.l1_mm, "mm")?;
        check_positive("arm.l2_mm", self.l2_mm, "mm")?;
        check_positive("arm.h_mm", self.h_mm, "mm")?;
        check_positive("arm.l3_mm", self.l3_mm, "mm")?;
        for (name, v) in [
            ("arm.l1_mm", self.l1_mm),
            ("arm.l2_mm", self.l2_mm),
            ("arm.h_mm", self.h_mm),
            ("arm.l3_mm", self.l3_mm),
        ] {
            if v > MAX_LENGTH_MM {
                return Err(ConfigError::out_of_range(
                    name,
                    v,
                    format!("must be at most {MAX_LENGTH_MM} mm (a bench arm)"),
                ));
            }
        }
        for joint in Joint::ALL {
            let v = self.half_steps_per_rad.get(joint);
            if !(HALF_STEPS_PER_RAD_RANGE.0..=HALF_STEPS_PER_RAD_RANGE.1).contains(&v) {
                return Err(ConfigError::out_of_range(
                    format!("arm.half_steps_per_rad.{joint}"),
                    v,
                    format!(
                        "must lie in [{}, {}] half-steps per radian (the TeachMover has 1125 and 661.8; the simulated rig plans every half-step of a motion)",
                        HALF_STEPS_PER_RAD_RANGE.0,
                        display_number(HALF_STEPS_PER_RAD_RANGE.1)
                    ),
                ));
            }
        }
        let limits = [
            ("arm.limits.waist_deg", self.limits.waist_deg, 360.0),
            ("arm.limits.shoulder_deg", self.limits.shoulder_deg, 360.0),
            (
                "arm.limits.elbow_relative_deg",
                self.limits.elbow_relative_deg,
                360.0,
            ),
        ];
        for (name, [lo, hi], span) in limits {
            if !(lo.is_finite() && hi.is_finite() && lo < hi && hi - lo <= span) {
                return Err(ConfigError::OutOfRange {
                    parameter: name.to_string(),
                    value: format!("[{lo}, {hi}]"),
                    valid: format!("must be finite [min, max] in degrees with min < max and max - min <= {span}"),
                });
            }
        }
        Ok(())
    }
}
