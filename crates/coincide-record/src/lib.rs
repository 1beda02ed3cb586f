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
//! every event up to its last flush, with the root attribute `complete` = 0. [`Recording::open`] reads one back, naming
//! what is wrong with a file that is not a readable recording. [`replay`] feeds its
//! observations to an engine and compares the engine's requests with the recorded ones.
#![warn(unreachable_pub)]

mod replay;
mod row;

use std::path::{Path, PathBuf};
use std::time::Instant;

use hdf5::types::VarLenUnicode;
use hdf5::File;

pub use replay::{replay, Divergence, ReplayEnd, ReplayReport};
pub use row::{phase_code, EventRow, PHASE_CODES};

/// The root attribute `schema` of every recording.
pub const SCHEMA: &str = "coincide-recording";
/// The layout version this crate writes, and the newest it reads.
pub const SCHEMA_VERSION: u32 = 1;
/// Rows per chunk of `/events`.
const CHUNK_ROWS: usize = 256;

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
#[derive(Debug, Clone, PartialEq)]
pub struct Header {
    /// The writer, e.g. `coincide 0.1.0`.
    pub software: String,
    /// `analytic`, `sim`, `live`...
    pub rig: String,
    /// `ideal` or `physical`.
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
#[derive(Debug, Clone, PartialEq)]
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

/// A recording being written.
///
/// HDF5 is not safe against a writer that dies between two writes: a chunk rewritten
/// after a flush can leave the flushed index pointing at overwritten bytes (the first
/// version of this writer lost whole files to SIGKILL that way). So every flush writes
/// the whole recording afresh to `FILE.h5.tmp`, syncs it, and renames it over
/// `FILE.h5`: the file at the recording's path is always a complete, closed HDF5 file,
/// holding every event up to its last flush. A recording is a few hundred rows at most
/// (one per request, not per half-step), so each flush is a few milliseconds.
#[derive(Debug)]
pub struct Recorder {
    path: PathBuf,
    tmp: PathBuf,
    header: Header,
    rows: Vec<EventRow>,
    arm: coincide_arm::ArmConfig,
    started: Instant,
    created_unix_s: f64,
    last_flush: Instant,
}

impl Recorder {
    /// Creates the recording at `path` (an empty one, flushed); an existing file is
    /// left alone and refused.
    pub fn create(
        path: &Path,
        header: &Header,
        arm: &coincide_arm::ArmConfig,
    ) -> Result<Self, RecordError> {
        if path.exists() {
            return Err(RecordError::Io {
                path: path.to_path_buf(),
                message: "exists already; remove it or record to another file (a recording is never overwritten)".into(),
            });
        }
        let mut tmp = path.as_os_str().to_owned();
        tmp.push(".tmp");
        let now = Instant::now();
        let mut recorder = Self {
            path: path.to_path_buf(),
            tmp: PathBuf::from(tmp),
            header: header.clone(),
            rows: Vec::new(),
            arm: arm.clone(),
            started: now,
            created_unix_s: unix_now_s(),
            last_flush: now,
        };
        recorder.write(None).map_err(|e| match e {
            RecordError::Write { path, message } => RecordError::Io {
                path,
                message: format!("cannot create: {message}"),
            },
            other => other,
        })?;
        Ok(recorder)
    }

    /// Appends one event; flushes at the end of a seek, and when a second has passed
    /// since the last flush.
    pub fn record(&mut self, event: &coincide_engine::Event) -> Result<(), RecordError> {
        self.rows.push(EventRow::from_event(
            event,
            self.started.elapsed().as_secs_f64(),
            &self.arm,
        ));
        let seek = matches!(event.request, coincide_engine::Request::Seek(_));
        if seek || self.last_flush.elapsed().as_secs_f64() >= 1.0 {
            self.flush()?;
        }
        Ok(())
    }

    /// Writes everything so far to the file.
    pub fn flush(&mut self) -> Result<(), RecordError> {
        self.write(None)
    }

    /// Writes the result and marks the recording complete.
    pub fn finish(mut self, result: &RunResult) -> Result<PathBuf, RecordError> {
        self.write(Some(result))?;
        Ok(self.path.clone())
    }

    /// Writes the whole recording to the temporary file, syncs it, and renames it over
    /// the recording.
    fn write(&mut self, result: Option<&RunResult>) -> Result<(), RecordError> {
        let w = write_err(&self.path);
        let _ = std::fs::remove_file(&self.tmp);
        {
            let file = File::create_excl(&self.tmp).map_err(&w)?;
            self.write_into(&file, result).map_err(&w)?;
            file.flush().map_err(&w)?;
        }
        let io = |e: std::io::Error| RecordError::Write {
            path: self.path.clone(),
            message: e.to_string(),
        };
        std::fs::File::open(&self.tmp)
            .and_then(|f| f.sync_all())
            .map_err(io)?;
        std::fs::rename(&self.tmp, &self.path).map_err(io)?;
        self.last_flush = Instant::now();
        Ok(())
    }

    fn write_into(&self, file: &File, result: Option<&RunResult>) -> Result<(), hdf5::Error> {
        let header = &self.header;
        put_text(file, "schema", SCHEMA)?;
        put(file, "schema_version", SCHEMA_VERSION)?;
        put_text(file, "software", &header.software)?;
        put(file, "complete", u8::from(result.is_some()))?;
        put_text(
            file,
            "status",
            result.map_or("running", |r| r.status.as_str()),
        )?;
        put(file, "created_unix_s", self.created_unix_s)?;
        let config = file.create_group("config")?;
        put_text(&config, "rig", &header.rig)?;
        put_text(&config, "sensor", &header.sensor)?;
        put(&config, "seed", header.seed)?;
        config
            .new_attr::<f64>()
            .shape(3)
            .create("start_deg")
            .and_then(|a| a.write(&header.start_deg))?;
        for (name, value) in [
            ("arm_json", &header.arm_json),
            ("target_json", &header.target_json),
            ("engine_json", &header.engine_json),
            ("sensor_json", &header.sensor_json),
            ("run_json", &header.run_json),
            ("target_sha256", &header.target_sha256),
            ("artwork_sha256", &header.artwork_sha256),
        ] {
            put_text(&config, name, value)?;
        }
        let mut builder = file
            .new_dataset::<EventRow>()
            .chunk(CHUNK_ROWS)
            .shape(hdf5::Extent::resizable(self.rows.len()));
        if hdf5::filters::deflate_available() {
            builder = builder.shuffle().deflate(4);
        }
        let events = builder.create("events")?;
        if !self.rows.is_empty() {
            events.write(&self.rows)?;
        }
        put_text(&events, "phase_codes", &row::phase_codes_text())?;
        put_text(
            &events,
            "codes",
            "request: 0 read, 1 move, 2 seek; joint: 0 waist, 1 shoulder, 2 elbow, 255 none; \
             until: 0 none, 1 fired, 2 released; seek_outcome: 0 none, 1 found, 2 exhausted",
        )?;
        if let Some(result) = result {
            let group = file.create_group("result")?;
            put_text(&group, "status", &result.status)?;
            put_text(&group, "error", &result.error)?;
            put_text(&group, "outcome_json", &result.outcome_json)?;
            put_text(&group, "summary_json", &result.summary_json)?;
            put(&group, "events", self.rows.len() as u64)?;
            put(&group, "wall_time_s", self.started.elapsed().as_secs_f64())?;
        }
        Ok(())
    }
}

fn write_err(path: &Path) -> impl Fn(hdf5::Error) -> RecordError {
    let path = path.to_path_buf();
    move |e| RecordError::Write {
        path: path.clone(),
        message: e.to_string(),
    }
}

fn text(s: &str) -> Result<VarLenUnicode, hdf5::Error> {
    s.parse::<VarLenUnicode>()
        .map_err(|e| hdf5::Error::from(e.to_string()))
}

fn put_text(loc: &hdf5::Location, name: &str, value: &str) -> Result<(), hdf5::Error> {
    loc.new_attr::<VarLenUnicode>()
        .create(name)?
        .write_scalar(&text(value)?)
}

fn put<T: hdf5::H5Type>(loc: &hdf5::Location, name: &str, value: T) -> Result<(), hdf5::Error> {
    loc.new_attr::<T>().create(name)?.write_scalar(&value)
}

fn unix_now_s() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// A recording read back.
#[derive(Debug, Clone)]
pub struct Recording {
    pub path: PathBuf,
    pub schema_version: i64,
    pub software: String,
    /// False for a recording whose writer stopped before the end of the run.
    pub complete: bool,
    pub header: Header,
    pub events: Vec<EventRow>,
    /// `None` for an incomplete recording.
    pub result: Option<RunResult>,
}

fn read_text(loc: &hdf5::Location, name: &str, path: &Path) -> Result<String, RecordError> {
    let attr = loc
        .attr(name)
        .map_err(|_| RecordError::malformed(path, format!("missing attribute '{name}'")))?;
    if let Ok(s) = attr.read_scalar::<VarLenUnicode>() {
        return Ok(s.as_str().to_owned());
    }
    if let Ok(s) = attr.read_scalar::<hdf5::types::VarLenAscii>() {
        return Ok(s.as_str().to_owned());
    }
    Err(RecordError::malformed(
        path,
        format!("attribute '{name}' is not a variable-length string"),
    ))
}

fn read_num<T: hdf5::H5Type>(
    loc: &hdf5::Location,
    name: &str,
    path: &Path,
) -> Result<T, RecordError> {
    loc.attr(name)
        .map_err(|_| RecordError::malformed(path, format!("missing attribute '{name}'")))?
        .read_scalar::<T>()
        .map_err(|e| RecordError::malformed(path, format!("attribute '{name}': {e}")))
}

impl Recording {
    /// Opens and checks a recording: its format, schema, version and every row.
    pub fn open(path: &Path) -> Result<Self, RecordError> {
        if !path.is_file() {
            return Err(RecordError::Io {
                path: path.to_path_buf(),
                message: "no such file".into(),
            });
        }
        let file = File::open(path).map_err(|e| RecordError::NotHdf5 {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        let foreign = |why: &str| RecordError::Foreign {
            path: path.to_path_buf(),
            why: why.into(),
        };
        let schema = read_text(&file, "schema", path)
            .map_err(|_| foreign("it has no root attribute 'schema' = 'coincide-recording'"))?;
        if schema != SCHEMA {
            return Err(foreign(&format!(
                "its root attribute 'schema' is '{schema}', not '{SCHEMA}'"
            )));
        }
        let schema_version: i64 = read_num(&file, "schema_version", path)?;
        if schema_version > i64::from(SCHEMA_VERSION) {
            return Err(RecordError::NewerSchema {
                path: path.to_path_buf(),
                version: schema_version,
            });
        }
        if schema_version < 1 {
            return Err(RecordError::malformed(
                path,
                format!("schema_version = {schema_version}: versions start at 1"),
            ));
        }
        let software = read_text(&file, "software", path)?;
        let complete = read_num::<u8>(&file, "complete", path)? == 1;
        let config = file
            .group("config")
            .map_err(|_| RecordError::malformed(path, "missing group '/config'"))?;
        let start: Vec<f64> = config
            .attr("start_deg")
            .and_then(|a| a.read_raw::<f64>())
            .map_err(|_| {
                RecordError::malformed(
                    path,
                    "missing or unreadable '/config' attribute 'start_deg' (3 floats)",
                )
            })?;
        let start_deg: [f64; 3] = start.try_into().map_err(|v: Vec<f64>| {
            RecordError::malformed(
                path,
                format!(
                    "'/config' attribute 'start_deg' has {} values, not 3",
                    v.len()
                ),
            )
        })?;
        let header = Header {
            software: software.clone(),
            rig: read_text(&config, "rig", path)?,
            sensor: read_text(&config, "sensor", path)?,
            seed: read_num(&config, "seed", path)?,
            start_deg,
            arm_json: read_text(&config, "arm_json", path)?,
            target_json: read_text(&config, "target_json", path)?,
            engine_json: read_text(&config, "engine_json", path)?,
            sensor_json: read_text(&config, "sensor_json", path)?,
            run_json: read_text(&config, "run_json", path)?,
            target_sha256: read_text(&config, "target_sha256", path)?,
            artwork_sha256: read_text(&config, "artwork_sha256", path)?,
        };
        let events = file
            .dataset("events")
            .map_err(|_| RecordError::malformed(path, "missing dataset '/events'"))?
            .read_raw::<EventRow>()
            .map_err(|e| {
                RecordError::malformed(
                    path,
                    format!("dataset '/events' does not have the documented fields: {e}"),
                )
            })?;
        for (i, row) in events.iter().enumerate() {
            row.check()
                .map_err(|why| RecordError::malformed(path, format!("/events row {i}: {why}")))?;
        }
        let result = if complete {
            let group = file.group("result").map_err(|_| {
                RecordError::malformed(path, "marked complete but has no group '/result'")
            })?;
            let optional = |name: &str| {
                if group.attr(name).is_ok() {
                    read_text(&group, name, path)
                } else {
                    Ok(String::new())
                }
            };
            Some(RunResult {
                status: read_text(&group, "status", path)?,
                error: optional("error")?,
                outcome_json: optional("outcome_json")?,
                summary_json: optional("summary_json")?,
            })
        } else {
            None
        };
        Ok(Self {
            path: path.to_path_buf(),
            schema_version,
            software,
            complete,
            header,
            events,
            result,
        })
    }
}
