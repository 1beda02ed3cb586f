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
    /// The wrist roll and the sensor package's mount on it.
    pub wrist: WristConfig,
}

/// The wrist roll: it turns the sensor package about the hand's vertical axis (through W;
/// the pitch stays held at vertical). On the TeachMover it is motors 4 and 5 as a
/// differential (`coincide-live`); the engine's three-joint procedure never rolls.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WristConfig {
    /// Where the package's centre sits off the roll axis (mm), in the package frame at
    /// roll 0: x along the arm's plane away from the waist axis, y across it,
    /// counter-clockwise seen from above. What the engine believes (0, 0 by default);
    /// the simulation's true offset is its own option (`--mount-offset`). At most
    /// [`MAX_MOUNT_OFFSET_MM`] from the axis.
    #[serde(deserialize_with = "crate::exact::array")]
    pub mount_offset_mm: [f64; 2],
    /// Roll half-steps per degree (4.27, the TeachMover's wrist motors' 1536 half-steps
    /// a turn; unconfirmed: one source gives 241 per radian).
    pub roll_half_steps_per_deg: f64,
    /// The roll's range `[min, max]` (deg) from its register zero, which must lie inside.
    #[serde(deserialize_with = "crate::exact::array")]
    pub roll_limits_deg: [f64; 2],
}

/// The farthest the sensor package's centre may sit from the roll axis (mm): a mount
/// error of a few millimetres, not another tool.
pub const MAX_MOUNT_OFFSET_MM: f64 = 5.0;

impl Default for WristConfig {
    fn default() -> Self {
        Self {
            mount_offset_mm: [0.0, 0.0],
            roll_half_steps_per_deg: 4.27,
            roll_limits_deg: [-360.0, 360.0],
        }
    }
}

impl WristConfig {
    /// Roll half-steps per radian.
    pub fn roll_half_steps_per_rad(&self) -> f64 {
        self.roll_half_steps_per_deg.to_degrees()
    }

    /// A roll (rad) to the nearest half-step count (saturating; NaN to 0).
    pub fn roll_to_half_steps(&self, roll_rad: f64) -> i64 {
        (roll_rad * self.roll_half_steps_per_rad()).round() as i64
    }

    /// A roll half-step count to its angle (rad).
    pub fn roll_half_steps_to_rad(&self, steps: i64) -> f64 {
        steps as f64 / self.roll_half_steps_per_rad()
    }

    /// Checks every value; the error names the parameter, its value and the valid range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let [dx, dy] = self.mount_offset_mm;
        if !(dx.is_finite() && dy.is_finite() && dx.hypot(dy) <= MAX_MOUNT_OFFSET_MM) {
            return Err(ConfigError::OutOfRange {
                parameter: "arm.wrist.mount_offset_mm".into(),
                value: format!("[{dx}, {dy}]"),
                valid: format!(
                    "must be two finite lengths (mm) within {MAX_MOUNT_OFFSET_MM} mm of the roll axis"
                ),
            });
        }
        let s = self.roll_half_steps_per_deg;
        if !(s.is_finite() && (0.5..=1000.0).contains(&s)) {
            return Err(ConfigError::out_of_range(
                "arm.wrist.roll_half_steps_per_deg",
                s,
                "must lie in [0.5, 1000] half-steps per degree (the TeachMover's wrist has 4.27)",
            ));
        }
        let [lo, hi] = self.roll_limits_deg;
        if !(lo.is_finite()
            && hi.is_finite()
            && lo <= 0.0
            && hi >= 0.0
            && lo < hi
            && hi - lo <= 720.0)
        {
            return Err(ConfigError::OutOfRange {
                parameter: "arm.wrist.roll_limits_deg".into(),
                value: format!("[{lo}, {hi}]"),
                valid: "must be finite [min, max] in degrees with min <= 0 <= max, min < max and max - min <= 720".into(),
            });
        }
        Ok(())
    }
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
            wrist: WristConfig::default(),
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
        self.wrist.validate()
    }
}
