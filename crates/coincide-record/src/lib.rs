//! Recordings of initialization runs in HDF5, and their replay against the engine.
//!
//! A recording holds the run's configuration (as JSON texts, so that any reader can
//! parse them), every request the engine made with the observation that answered it
//! ([`EventRow`], one row of the compound dataset `/events`), and the result. The layout
//! is documented, field by field, in `docs/recording-schema.md`; [`SCHEMA_VERSION`]
//! changes whenever it does.
//!
//! [`Recorder`] writes a recording as the run goes: the file is flushed (written whole
//! to a temporary file and renamed over the recording) at the end of every seek and at
//! least once a second, so a process killed mid-run leaves a file that opens and holds
//! every event up to its last flush, with the root attribute `complete` = 0. A
//! [`RecordingLock`] keeps a second writer off the same path. [`Recording::open`] reads
//! one back, naming what is wrong with a file that is not a readable recording: every
//! size is checked before anything is read, and every field is validated.
//! [`replay`] feeds its observations to an engine, compares the engine's requests with
//! the recorded ones and checks that each recorded observation follows from the
//! request it answered. [`check_bytes`] is the whole reader over bytes (the fuzzing
//! entry point).
#![warn(unreachable_pub)]

mod heap;
mod read;
mod replay;
mod row;
mod write;

use std::path::{Path, PathBuf};

pub use read::{check_bytes, check_file, Recording, MAX_FILE_BYTES, MAX_ROWS, MAX_TEXT_BYTES};
pub use replay::{replay, Divergence, ReplayEnd, ReplayReport};
pub use row::{events_sha256, events_sha256_v2, phase_code, EventRow, MAX_SIGNAL_V, PHASE_CODES};
pub use write::{Recorder, RecordingLock};

/// The root attribute `schema` of every recording.
pub const SCHEMA: &str = "coincide-recording";
/// The layout version this crate writes, and the newest it reads: 3, whose rows carry the
/// wrist roll (register and truth) and a found seek's `signal_held_v`. Versions 2 (the
/// rows without those three fields) and 1 (texts as variable-length strings, no
/// checksums) are still read, the missing fields NaN.
pub const SCHEMA_VERSION: u32 = 3;

/// The rigs a recording may name (`/config` attribute `rig`).
pub const RIGS: [&str; 3] = ["analytic", "sim", "live"];
/// The sensors a recording may name (`/config` attribute `sensor`).
pub const SENSORS: [&str; 2] = ["ideal", "physical"];

/// What went wrong with a recording.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RecordError {
    #[error("{path}: {message}")]
    Io { path: PathBuf, message: String },
    #[error(
        "{path} is not a readable HDF5 file (corrupt, truncated or of another format): {message}"
    )]
    NotHdf5 { path: PathBuf, message: String },
    #[error("{path} is an HDF5 file but not a coincide recording: {why}")]
    Foreign { path: PathBuf, why: String },
    #[error("{path} was written with recording schema version {version}; this coincide reads versions 1 to {SCHEMA_VERSION}: use a newer coincide")]
    NewerSchema { path: PathBuf, version: i64 },
    #[error("{path}: {what} (see docs/recording-schema.md)")]
    Malformed { path: PathBuf, what: String },
    #[error("{path}: writing the recording failed: {message}")]
    Write { path: PathBuf, message: String },
    #[error("{path} is being recorded by another coincide (it holds the lock {lock}); wait for that run to end, or record to another file")]
    Busy { path: PathBuf, lock: PathBuf },
}

impl RecordError {
    fn malformed(path: &Path, what: impl Into<String>) -> Self {
        RecordError::Malformed {
            path: path.to_path_buf(),
            what: what.into(),
        }
    }
}

/// The configuration of a run, as the recording keeps it.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Header {
    /// The writer, e.g. `coincide 0.1.0`.
    pub software: String,
    /// `analytic`, `sim` or `live` ([`RIGS`]).
    pub rig: String,
    /// `ideal` or `physical` ([`SENSORS`]).
    pub sensor: String,
    pub seed: u64,
    /// The operator's start estimate the engine began from (work-space angles, deg).
    pub start_deg: [f64; 3],
    /// `coincide_arm::ArmConfig` as JSON.
    pub arm_json: String,
    /// The nominal `coincide_target::TargetDescriptor` (the engine's) as JSON.
    pub target_json: String,
    /// The `coincide_engine::EngineConfig` the engine ran with, as JSON.
    pub engine_json: String,
    /// The sensor's description (kind, backend, calibration, the physical model's
    /// settings) as JSON.
    pub sensor_json: String,
    /// Everything needed to make the run again (the writer's own description of it; for
    /// `coincide`, the options of `init`) as JSON; `{}` where there is none.
    pub run_json: String,
    /// SHA-256 (hex) of the target descriptor's JSON text.
    pub target_sha256: String,
    /// SHA-256 (hex) of the printed artwork's raster the sensor saw; empty where the
    /// sensor does not see artwork (the ideal sensor).
    pub artwork_sha256: String,
}

/// How a recorded run ended.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RunResult {
    /// `ok` or `error`.
    pub status: String,
    /// The error message, empty when `ok`.
    pub error: String,
    /// The engine's outcome as JSON (`{}` after an error).
    pub outcome_json: String,
    /// The writer's report of the run as JSON (for `coincide`, what `init --format json`
    /// prints: the true final pose, the residual...); `{}` where there is none.
    pub summary_json: String,
}

/// SHA-256 of `bytes`, as lowercase hex.
pub fn sha256_hex(bytes: &[u8]) -> String {
    use sha2::Digest;
    sha2::Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}
