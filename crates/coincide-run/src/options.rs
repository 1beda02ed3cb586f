//! What a caller asks for, before it is resolved into a [`RunSpec`]: the options of
//! `coincide init` and `coincide study` as plain typed values (files as paths, angles in
//! degrees, lengths in mm), with the command line's defaults. The command line and the
//! Python package both fill these in and call [`InitOptions::spec`] or
//! [`SimOptions::spec`], so that the same options make the same run, refused with the
//! same message.

use std::path::PathBuf;

use crate::{
    ArtworkFile, Backend, Compensation, ConfigPaths, Error, LiveSpec, RigKind, RunSpec, SensorKind,
    Settings, SignalUse, DEFAULT_BACKLASH_HALF_STEPS, DEFAULT_START_DEG,
};

/// The settings files, and the engine settings given over them (`None`: the file's, or
/// the default).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct EngineOptions {
    /// Arm settings (TOML).
    pub arm: Option<PathBuf>,
    /// Target descriptor (TOML).
    pub target: Option<PathBuf>,
    /// Engine settings (TOML).
    pub engine: Option<PathBuf>,
    /// Shoulder/elbow cycles after the first step 2.
    pub cycles: Option<u32>,
    /// The trigger height h (mm), from the sensor's face.
    pub trigger_height_mm: Option<f64>,
    /// Step 3's shoulder back rotation A_r (deg).
    pub back_rotation_shoulder_deg: Option<f64>,
    /// Step 3's elbow back rotation B_r (deg).
    pub back_rotation_elbow_deg: Option<f64>,
    /// The waist offset δ back into the start quadrant (deg).
    pub waist_offset_deg: Option<f64>,
    /// The report's precise waist procedure before the waist search.
    pub precise_waist: bool,
    /// Readings of every edge.
    pub edge_samples: Option<u32>,
    /// Largest spread of the readings accepted (deg).
    pub edge_tolerance_deg: Option<f64>,
    /// Extra readings allowed while the spread exceeds the tolerance.
    pub edge_retries: Option<u32>,
    /// How far a joint backs off before reading an edge again (deg).
    pub edge_retreat_deg: Option<f64>,
    /// How far the true start may be from the estimate, per joint (deg).
    pub start_uncertainty_deg: Option<[f64; 3]>,
}

impl EngineOptions {
    /// The settings files with these options over them, checked.
    pub fn settings(&self) -> Result<Settings, Error> {
        let mut s = Settings::load(&ConfigPaths {
            arm: self.arm.clone(),
            target: self.target.clone(),
            engine: self.engine.clone(),
        })?;
        let e = &mut s.engine;
        let set = |slot: &mut f64, v: Option<f64>| {
            if let Some(v) = v {
                *slot = v;
            }
        };
        if let Some(v) = self.cycles {
            e.cycles = v;
        }
        set(&mut e.trigger_height_mm, self.trigger_height_mm);
        set(
            &mut e.back_rotation_shoulder_deg,
            self.back_rotation_shoulder_deg,
        );
        set(&mut e.back_rotation_elbow_deg, self.back_rotation_elbow_deg);
        set(&mut e.waist_offset_deg, self.waist_offset_deg);
        e.precise_waist |= self.precise_waist;
        if let Some(v) = self.edge_samples {
            e.edge_samples = v;
        }
        set(&mut e.edge_tolerance_deg, self.edge_tolerance_deg);
        if let Some(v) = self.edge_retries {
            e.edge_retries = v;
        }
        set(&mut e.edge_retreat_deg, self.edge_retreat_deg);
        if let Some(u) = self.start_uncertainty_deg {
            if let Some(bad) = u.iter().find(|v| !v.is_finite()) {
                return Err(Error::out_of_range(
                    "--start-uncertainty",
                    bad,
                    "must be finite angles in degrees",
                ));
            }
            e.start_uncertainty_deg = u;
        }
        s.validate_engine()?;
        Ok(s)
    }
}

/// Where the engine's edge model comes from, as asked (`--compensation`).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub enum CompensationChoice {
    /// From the configured sensor's model (an edge model in the engine file stands).
    #[default]
    Model,
    /// None: the ideal sensor assumed.
    None,
    /// A calibration file, or a TOML file with an `[edge_model]` table.
    File(PathBuf),
}

impl CompensationChoice {
    /// `model`, `none`, or a path.
    pub fn parse(text: &str) -> Self {
        match text.trim() {
            "model" => Self::Model,
            "none" => Self::None,
            path => Self::File(PathBuf::from(path)),
        }
    }

    /// The compensation, once a file's edge model is put into `settings` (after it is
    /// checked to be for the configured `sensor`, which `sensor_text` names, and for
    /// the settings' target).
    pub fn resolve(
        &self,
        settings: &mut Settings,
        sensor: Option<&coincide_sensor::SensorConfig>,
        sensor_text: &str,
    ) -> Result<Compensation, Error> {
        Ok(match self {
            // An edge model given in the engine file is the user's: it stands.
            Self::Model if settings.engine.edge_model != coincide_engine::EdgeModel::none() => {
                Compensation::Given
            }
            Self::Model => Compensation::Model,
            Self::None => Compensation::None,
            Self::File(path) => {
                let file = crate::CalibrationFile::read(path)?;
                file.check_for(path, sensor, sensor_text, &settings.target)?;
                settings.engine.edge_model = coincide_engine::EdgeModel {
                    source: format!("file {}", path.display()),
                    ..file.edge_model
                };
                settings.validate_engine()?;
                Compensation::Given
            }
        })
    }
}

/// The simulated arm and its sensor: what `init`, `study` and `emulate` share.
#[derive(Debug, Clone, PartialEq)]
pub struct SimOptions {
    /// The sensor (`None`: physical; the analytic rig has only the ideal one).
    pub sensor: Option<SensorKind>,
    pub backend: Backend,
    /// Play between each motor and its joint (`None`: 2 on a stepped rig).
    pub backlash_half_steps: Option<u32>,
    /// Probability that a commanded half-step is lost, in [0, 1).
    pub missed_steps: f64,
    pub seed: u64,
    /// Physical sensor settings (TOML).
    pub sensor_file: Option<PathBuf>,
    /// Resolution of the built-in artwork (dpi).
    pub dpi: f64,
    /// A grey-level PNG of the target instead of the built-in one.
    pub artwork: Option<PathBuf>,
    /// Its placement (`None`: FILE.placement.toml beside it).
    pub placement: Option<PathBuf>,
    /// The ink the target is printed with (a name of `inks`).
    pub ink: String,
    /// Infrared reflectances by name, `paper` included (TOML).
    pub inks: Option<PathBuf>,
    /// Angle from the arm's plane to the sensor's baseline (deg).
    pub baseline_deg: f64,
    /// The simulated sensor's true settings (TOML). Only the simulation knows them.
    pub true_sensor: Option<PathBuf>,
    /// The simulated print's true reflectances (TOML). Only the simulation knows them.
    pub true_inks: Option<PathBuf>,
    /// Fault: the physical sensor sees no light.
    pub dead_sensor: bool,
    /// The package's true offset off the roll axis (mm, along the arm's plane, across
    /// it, at roll 0). Only the simulation knows it.
    pub mount_offset_mm: Option<[f64; 2]>,
    pub compensation: CompensationChoice,
    pub signal: SignalUse,
    pub engine: EngineOptions,
}

impl Default for SimOptions {
    fn default() -> Self {
        Self {
            sensor: None,
            backend: Backend::Auto,
            backlash_half_steps: None,
            missed_steps: 0.0,
            seed: 1,
            sensor_file: None,
            dpi: 300.0,
            artwork: None,
            placement: None,
            ink: "carbon-black".to_string(),
            inks: None,
            baseline_deg: 0.0,
            true_sensor: None,
            true_inks: None,
            dead_sensor: false,
            mount_offset_mm: None,
            compensation: CompensationChoice::Model,
            signal: SignalUse::Edges,
            engine: EngineOptions::default(),
        }
    }
}

/// A mount offset (mm) checked: finite, within [`coincide_arm::MAX_MOUNT_OFFSET_MM`] of
/// the roll axis. `text` is what the caller wrote, for the message.
pub fn check_mount_offset(offset: [f64; 2], text: &str) -> Result<[f64; 2], Error> {
    let bad = |why: &str| {
        Error::out_of_range(
            "--mount-offset",
            coincide_arm::escape_text(text),
            format!("{why}; give X,Y in mm, e.g. --mount-offset 0.5,-0.25"),
        )
    };
    let [x, y] = offset;
    if !(x.is_finite() && y.is_finite()) {
        return Err(bad("X and Y must be finite numbers (mm)"));
    }
    let max = coincide_arm::MAX_MOUNT_OFFSET_MM;
    if x.hypot(y) > max {
        return Err(bad(&format!(
            "{:.3} mm off the roll axis; a mount offset is at most {max} mm",
            x.hypot(y)
        )));
    }
    Ok(offset)
}

impl SimOptions {
    /// The configured sensor in words, as a calibration file's identity names it.
    pub fn sensor_text(&self) -> String {
        match &self.sensor_file {
            Some(f) => format!("the sensor of {}", f.display()),
            None => "the reference sensor".to_string(),
        }
    }

    /// A run of these options on the simulated rig from `start_deg`.
    pub fn spec(&self, start_deg: [f64; 3]) -> Result<RunSpec, Error> {
        let sensor_config = self
            .sensor_file
            .as_deref()
            .map(coincide_sensor::SensorConfig::from_toml_file)
            .transpose()?;
        let mut settings = self.engine.settings()?;
        let inks = self
            .inks
            .as_deref()
            .map(coincide_artwork::Inks::with_file)
            .transpose()?;
        if self.sensor.unwrap_or(SensorKind::Physical) == SensorKind::Physical {
            crate::procedure::follow_the_sensor(
                &mut settings,
                sensor_config.as_ref(),
                self.sensor_file.as_deref(),
                self.engine.trigger_height_mm,
                inks.as_ref(),
                &self.ink,
            )?;
        }
        let artwork = match &self.artwork {
            Some(png) => Some(ArtworkFile::load(
                png,
                self.placement.as_deref(),
                Some(&settings.target.name),
            )?),
            None => None,
        };
        let compensation = self.compensation.resolve(
            &mut settings,
            sensor_config.as_ref(),
            &self.sensor_text(),
        )?;
        let true_sensor_config = self
            .true_sensor
            .as_deref()
            .map(coincide_sensor::SensorConfig::from_toml_file)
            .transpose()?;
        let true_inks = self
            .true_inks
            .as_deref()
            .map(coincide_artwork::Inks::with_file)
            .transpose()?;
        let true_mount_offset_mm = match self.mount_offset_mm {
            Some(o) => Some(check_mount_offset(o, &format!("{},{}", o[0], o[1]))?),
            None => None,
        };
        Ok(RunSpec {
            true_sensor_config,
            true_inks,
            compensation,
            signal: self.signal,
            sensor: self.sensor.unwrap_or(SensorKind::Physical),
            backend: self.backend,
            start_deg,
            backlash_half_steps: self
                .backlash_half_steps
                .unwrap_or(DEFAULT_BACKLASH_HALF_STEPS),
            missed_steps: self.missed_steps,
            seed: self.seed,
            dpi: self.dpi,
            ink: self.ink.clone(),
            baseline_deg: self.baseline_deg,
            sensor_config,
            artwork,
            inks,
            dead_sensor: self.dead_sensor,
            true_mount_offset_mm,
            settings,
            ..RunSpec::default()
        })
    }
}

/// `coincide init`'s options: a rig, a start, and the simulated arm (or the live link).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct InitOptions {
    pub rig: RigKind,
    /// The operator's start estimate (deg; `None`: the default start, or on a live rig
    /// somewhere in the default start region, the engine uncertain by its extent).
    pub start_deg: Option<[f64; 3]>,
    /// Where a simulated arm really starts (deg; `None`: at the estimate).
    pub true_start_deg: Option<[f64; 3]>,
    /// The rig's line A this far beyond the descriptor's e (mm).
    pub misplace_e_mm: f64,
    pub sim: SimOptions,
    /// The live link: the TeachMover's serial port.
    pub port: Option<String>,
    /// The external sensor board's serial port.
    pub sensor_port: Option<String>,
    /// The link's settings (TOML).
    pub live_settings: Option<PathBuf>,
}

impl InitOptions {
    /// The run these options describe.
    pub fn spec(&self) -> Result<RunSpec, Error> {
        let start = self.start_deg.unwrap_or(DEFAULT_START_DEG);
        let mut spec = self.sim.spec(start)?;
        spec.true_start_deg = self.true_start_deg;
        spec.rig = self.rig;
        spec.misplace_e_mm = self.misplace_e_mm;
        if self.rig == RigKind::Live && self.start_deg.is_none() {
            // A robot does not know where it is: start from the default region.
            let region = spec.settings.engine.start_region;
            spec = spec.in_region(&region).ok_or_else(|| {
                Error::Conflict(
                    "the default start region is out of the arm's reach: give --start".into(),
                )
            })?;
        }
        if self.rig == RigKind::Analytic {
            // The analytic rig has continuous joints and the ideal sensor only.
            spec.backlash_half_steps = self.sim.backlash_half_steps.unwrap_or(0);
            spec.sensor = self.sim.sensor.unwrap_or(SensorKind::Ideal);
        }
        if self.rig == RigKind::Live {
            // The robot has its own sensor and motors: simulation options mean nothing.
            for (given, option) in [
                (self.sim.backlash_half_steps.is_some(), "--backlash"),
                (self.sim.sensor.is_some(), "--sensor"),
                (self.sim.missed_steps > 0.0, "--missed-steps"),
                (self.sim.dead_sensor, "--dead-sensor"),
                (self.sim.artwork.is_some(), "--artwork"),
                (self.sim.true_sensor.is_some(), "--true-sensor"),
                (self.sim.true_inks.is_some(), "--true-inks"),
                (self.sim.mount_offset_mm.is_some(), "--mount-offset"),
            ] {
                if given {
                    return Err(Error::Conflict(format!(
                        "{option} is for a simulated rig; with --rig live the robot's own sensor and motors are used: leave it out"
                    )));
                }
            }
        } else if self.live_settings.is_some() {
            return Err(Error::Conflict(
                "--live-settings is for --rig live (the serial link's settings); leave it out or add --rig live --port PATH".into(),
            ));
        }
        spec.live = match (self.rig, &self.port) {
            (RigKind::Live, Some(port)) => Some(LiveSpec {
                port: port.clone(),
                sensor_port: self.sensor_port.clone(),
                config: match &self.live_settings {
                    Some(p) => coincide_live::LiveConfig::from_toml_file(p)?,
                    None => coincide_live::LiveConfig::default(),
                },
            }),
            (RigKind::Live, None) => None,
            _ if self.port.is_some() || self.sensor_port.is_some() => {
                return Err(Error::Conflict(
                    "--port and --sensor-port are for --rig live".into(),
                ))
            }
            _ => None,
        };
        Ok(spec)
    }
}
