//! The active configuration: arm, target and engine, from files or the defaults.

use coincide_arm::{load_validated, ArmConfig};
use coincide_engine::EngineConfig;
use coincide_target::TargetDescriptor;
use serde::{Deserialize, Serialize};

use crate::{CliError, ConfigFiles};

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Settings {
    pub arm: ArmConfig,
    pub target: TargetDescriptor,
    pub engine: EngineConfig,
}

impl Settings {
    pub fn load(files: &ConfigFiles) -> Result<Self, CliError> {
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
        )
    }
}
