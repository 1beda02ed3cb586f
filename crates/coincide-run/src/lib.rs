//! Runs and studies of coincide as a library: everything the `coincide` command does
//! between parsing its options and printing its results.
//!
//! - [`RunSpec`]: a run, resolved and versioned (the recording's `run_json`);
//!   [`execute`] builds its rig and engine, runs it (optionally recording it) and
//!   returns a typed [`RunReport`], whose serialization is `init --format json`.
//! - [`replay_recorded`] and [`resimulate`]: a recording fed back to the engine, or its
//!   configuration simulated again, with typed differences.
//! - [`study`]: Monte Carlo studies (repeatability, sweeps) whose every run is seeded
//!   from (study seed, run index), so that shards computed anywhere merge into the
//!   study an unsharded run gives.
//! - [`sensor_study`]: the physical sensor on its own (curve, edge, trigger height,
//!   scan over artwork), typed, on either flux backend.
//! - [`Error`]: one error type; [`Error::is_bad_input`] tells the caller's input from a
//!   run that failed.
#![warn(unreachable_pub)]

mod artwork;
pub mod calibrate;
pub mod calibration;
pub mod compensation;
mod error;
mod execute;
pub mod flux;
mod kinds;
mod live;
pub mod options;
pub mod procedure;
mod recording;
#[cfg(feature = "hdf5")]
mod replay;
mod report;
mod sensor;
pub mod sensor_study;
mod settings;
mod spec;
pub mod study;
mod text;

pub use calibration::CalibrationFile;
pub use compensation::{Compensation, SignalUse};
pub use error::Error;
pub use execute::{build_rig, check, execute, stepped_rig, BuiltRig, RunOptions};
pub use options::{CompensationChoice, EngineOptions, InitOptions, SimOptions};
pub use procedure::SensorProcedure;
#[cfg(feature = "hdf5")]
pub use replay::{
    replay_recorded, resimulate, Difference, NewRun, RecordedSummary, Replay, ReplayDetail,
    ReplayStatus, RequestAt, Resimulation, ResimulationTolerance, Shown,
};
pub use report::{
    FailureReport, FixedPoint, PlaneMm, PoseDeg, PoseSteps, RunReport, RunStatus, StoppedStatus,
    TruthReport,
};
pub use sensor::{
    open_backend, physical_sensor, raster_sha256, sha256_hex, BackendReport, BuiltSensor,
    PhysicalReport, PhysicalSpec, SensorReport, SENSING_MARGIN_MM,
};
pub use settings::{ConfigPaths, Settings};
pub use spec::{
    truth_differences, ArtworkFile, Backend, LiveSpec, RigKind, RunSpec, SensorKind,
    DEFAULT_BACKLASH_HALF_STEPS, DEFAULT_START_DEG, RUN_SPEC_VERSION,
};
pub use text::RunText;
