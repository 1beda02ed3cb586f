//! The active configuration: arm, target and engine, from files or the defaults.

use std::path::PathBuf;

use coincide_arm::{load_validated, ArmConfig, ConfigError};
use coincide_engine::EngineConfig;
use coincide_target::TargetDescriptor;
use serde::{Deserialize, Serialize};

use crate::Error;

/// Where the arm, target and engine settings come from (`None`: the built-in defaults).
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ConfigPaths {
    pub arm: Option<PathBuf>,
    pub target: Option<PathBuf>,
    pub engine: Option<PathBuf>,
}

/// The arm, the (nominal) target and the engine's settings of a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Settings {
    pub arm: ArmConfig,
    pub target: TargetDescriptor,
    pub engine: EngineConfig,
}

impl Default for Settings {
    fn default() -> Self {
        Self {
            arm: ArmConfig::teachmover(),
            target: TargetDescriptor::teachmover_t(),
            engine: EngineConfig::default(),
        }
    }
}

impl Settings {
    /// Reads the files given, the defaults for the others; every file is checked.
    pub fn load(files: &ConfigPaths) -> Result<Self, Error> {
        let arm = match &files.arm {
            Some(p) => ArmConfig::from_toml_file(p)?,
            None => ArmConfig::teachmover(),
        };
        let target = match &files.target {
            Some(p) => TargetDescriptor::from_toml_file(p)?,
            None => TargetDescriptor::teachmover_t(),
        };
        let engine = match &files.engine {
            Some(p) => load_validated(p, "engine settings", EngineConfig::validate)?,
            None => EngineConfig::default(),
        };
        Ok(Self {
            arm,
            target,
            engine,
        })
    }

    /// Checks the engine settings, naming a bad one as `engine setting KEY`.
    pub fn validate_engine(&self) -> Result<(), Error> {
        self.engine.validate().map_err(engine_setting)
    }

    /// The configuration as one commented TOML text (what `coincide config` prints).
    pub fn to_toml(&self) -> String {
        #[derive(Serialize)]
        struct Engine<'a> {
            engine: &'a EngineConfig,
        }
        format!(
            "# coincide: the active configuration. Lengths in mm, angles in degrees.\n\
             # Each section can be saved to its own file and passed back with\n\
             # --arm FILE, --target FILE or --engine FILE (keys left out keep defaults;\n\
             # the arm and engine files hold the keys without their section header).\n\n\
             # ---- arm (--arm FILE) ----\n{}\n\
             # ---- target (--target FILE) ----\n{}\n\
             # ---- engine (--engine FILE) ----\n{}",
            self.arm.to_toml(),
            self.target.to_toml(),
            coincide_arm::to_toml_string(&Engine {
                engine: &self.engine
            })
            .trim_start_matches("[engine]\n")
            .replace("[engine.", "[")
        )
    }
}

/// An engine setting out of range, named as the user sets it (`engine setting KEY`).
pub(crate) fn engine_setting(e: ConfigError) -> Error {
    match e {
        ConfigError::OutOfRange {
            parameter,
            value,
            valid,
        } => Error::OutOfRange {
            name: match parameter.strip_prefix("engine.") {
                Some(key) => format!("engine setting {key}"),
                None => parameter,
            },
            value,
            expected: valid,
        },
        other => Error::Config(other),
    }
}
