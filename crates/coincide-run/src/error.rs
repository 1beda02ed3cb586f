//! One error type for runs and studies: what went wrong, with its parts as fields, and
//! whether it is the caller's input (exit status 2 on the command line) or a run that
//! failed (exit status 1).

use std::path::PathBuf;

use coincide_engine::RunError;
use coincide_render::RenderError;

/// Why a run, a study, a replay or a merge could not be done.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A setting or option out of its range: `name = value: expected`.
    #[error("{name} = {value}: {expected}")]
    OutOfRange {
        /// The option (`--missed-steps`) or setting (`engine.cycles`) as the user wrote it.
        name: String,
        value: String,
        /// What it must be.
        expected: String,
    },
    /// Options that do not go together, or one missing: the message says which to add.
    #[error("{0}")]
    Conflict(String),
    /// A calibration refused: its measurements do not fit, or the robot does not move
    /// as commanded (bad input: the rig or its settings are at fault).
    #[error("calibrate: {0}")]
    Calibration(String),
    /// A calibration stopped by the rig (a link, a motion).
    #[error("calibrate: {0}")]
    CalibrationFailed(String),
    /// A settings, target, sensor or placement file that did not load.
    #[error(transparent)]
    Config(#[from] coincide_arm::ConfigError),
    /// The target artwork or its inks.
    #[error(transparent)]
    Artwork(#[from] coincide_artwork::ArtworkError),
    /// The flux backend (GPU adapter, shader, device) failed, or cannot take the artwork.
    #[error(transparent)]
    Render(#[from] RenderError),
    /// The physical sensor never fires over the paper it was given.
    #[error(
        "the sensor never fires over the paper (ρ = {paper_reflectance}): check --sensor-file"
    )]
    SensorBlind { paper_reflectance: f64 },
    /// The engine refused the settings or the start before any motion.
    #[error("{0}")]
    Refused(coincide_engine::EngineError),
    /// The run stopped; `pose` is the rig's true pose at that moment, where it knows it.
    #[error("{}", run_failed_text(.source, .pose))]
    Run {
        source: RunError,
        pose: Option<coincide_arm::Joints>,
    },
    /// Opening the live link (or the sensor board) failed; nothing moved.
    #[error("{what}: {message}; check the port path, that nothing else holds it, and the wiring")]
    Port { what: &'static str, message: String },
    /// The path given for a port is not a terminal (a regular file, `/dev/null`, a
    /// FIFO): the caller's input, not the link.
    #[error("{what}: {message}")]
    NotATerminal { what: &'static str, message: String },
    /// The robot did not answer as it should before any motion.
    #[error("connecting to the TeachMover on {port}: {message}; nothing was moved")]
    Connect { port: String, message: String },
    /// A recording could not be created, written or read.
    #[cfg(feature = "hdf5")]
    #[error(transparent)]
    Record(#[from] coincide_record::RecordError),
    /// What was asked for needs a part this build left out (a Cargo feature off).
    #[error("{what}: this coincide was built without its `{feature}` feature; rebuild with it (cargo build --features {feature})")]
    NotBuilt {
        what: &'static str,
        feature: &'static str,
    },
    /// A recording's configuration does not describe a run this library can make again.
    #[error("{path}: {why}")]
    Recording { path: PathBuf, why: String },
    /// Writing an output failed.
    #[error("cannot write {path}: {message}")]
    Write { path: PathBuf, message: String },
    /// Shards that do not make one study: the message names the files or run indices.
    #[error("{0}")]
    Shards(String),
}

fn run_failed_text(source: &RunError, pose: &Option<coincide_arm::Joints>) -> String {
    match pose {
        Some(p) if !run_error_is_bad_input(source) => format!(
            "{source}\n  the arm is at waist {:8.3}°  shoulder {:8.3}°  elbow {:8.3}°",
            p.waist_rad.to_degrees(),
            p.shoulder_rad.to_degrees(),
            coincide_arm::wrap_360_deg(p.elbow_rad.to_degrees())
        ),
        _ => source.to_string(),
    }
}

fn run_error_is_bad_input(e: &RunError) -> bool {
    matches!(e, RunError::Engine(x) if x.is_bad_input())
}

impl Error {
    /// Whether the caller's input was at fault (exit status 2), not the run (1).
    pub fn is_bad_input(&self) -> bool {
        match self {
            Error::OutOfRange { .. }
            | Error::Conflict(_)
            | Error::Calibration(_)
            | Error::Config(_)
            | Error::Artwork(_)
            | Error::SensorBlind { .. }
            | Error::Refused(_)
            | Error::Recording { .. }
            | Error::Shards(_)
            | Error::NotATerminal { .. }
            | Error::NotBuilt { .. } => true,
            Error::Render(e) => matches!(
                e,
                RenderError::BadArtwork { .. } | RenderError::NotBuilt { .. }
            ),
            Error::Run { source, .. } => run_error_is_bad_input(source),
            #[cfg(feature = "hdf5")]
            Error::Record(e) => !matches!(e, coincide_record::RecordError::Write { .. }),
            Error::Port { .. }
            | Error::Connect { .. }
            | Error::Write { .. }
            | Error::CalibrationFailed(_) => false,
        }
    }

    /// `name = value: expected`.
    pub fn out_of_range(
        name: impl Into<String>,
        value: impl std::fmt::Display,
        expected: impl Into<String>,
    ) -> Self {
        // A number prints as a number: 1e308, not 309 digits.
        let text = value.to_string();
        let value = match text.parse::<f64>() {
            Ok(v) if text.len() > 16 => coincide_arm::display_number(v),
            _ => text,
        };
        Error::OutOfRange {
            name: name.into(),
            value,
            expected: expected.into(),
        }
    }

    /// A write to `path` that failed, as a closure for `map_err`.
    pub fn write(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> Error {
        let path = path.into();
        move |e| Error::Write {
            path,
            message: e.to_string(),
        }
    }
}

/// Checks a probability in [0, 1).
pub(crate) fn check_probability(name: &str, p: f64) -> Result<(), Error> {
    if (0.0..1.0).contains(&p) {
        Ok(())
    } else {
        Err(Error::out_of_range(name, p, "a probability in [0, 1)"))
    }
}
