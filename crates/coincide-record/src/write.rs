//! The writer: [`Recorder`] (schema version 2: fixed-length texts, checksummed metadata
//! and events) and the [`RecordingLock`] that keeps a second writer off its path.

use std::path::{Path, PathBuf};
use std::time::Instant;

use hdf5::types::{FixedUnicode, TypeDescriptor};
use hdf5::File;

use crate::row::{self, EventRow};
use crate::{Header, RecordError, RunResult, MAX_TEXT_BYTES, SCHEMA, SCHEMA_VERSION};

/// Rows per chunk of `/events`.
const CHUNK_ROWS: usize = 256;

/// The exclusive right to record to one path, held from before a run's work starts
/// until its recorder is dropped.
///
/// It is an advisory lock (`flock`) on `FILE.h5.lock`, taken without waiting: a second
/// `coincide init --record FILE.h5` is refused at once ([`RecordError::Busy`]), before
/// any work or motion, instead of both writers sharing `FILE.h5.tmp`. The operating
/// system releases it when its process dies, so a killed run leaves no stale lock; the
/// lock file is removed when the lock is dropped.
#[derive(Debug)]
pub struct RecordingLock {
    path: PathBuf,
    /// The lock file, removed on drop and by the signal handler's sweep.
    lock_file: Option<coincide_arm::TempPath>,
    file: Option<std::fs::File>,
}

fn sibling(path: &Path, suffix: &str) -> PathBuf {
    let mut s = path.as_os_str().to_owned();
    s.push(suffix);
    PathBuf::from(s)
}

fn exists_already(path: &Path) -> RecordError {
    RecordError::Io {
        path: path.to_path_buf(),
        message:
            "exists already; remove it or record to another file (a recording is never overwritten)"
                .into(),
    }
}

impl RecordingLock {
    /// Takes the lock for a recording at `path`, refusing a path that exists already or
    /// that another process is recording to.
    pub fn acquire(path: &Path) -> Result<Self, RecordError> {
        if path.exists() {
            return Err(exists_already(path));
        }
        let lock_path = sibling(path, ".lock");
        let io = |e: std::io::Error| RecordError::Io {
            path: path.to_path_buf(),
            message: format!("cannot create the lock file {}: {e}", lock_path.display()),
        };
        // A regular file only, opened without blocking: a FIFO or a device under the
        // lock's name is refused, not waited on.
        let existed = lock_path.exists();
        let file = coincide_arm::open_lock_file(&lock_path).map_err(io)?;
        // Ours to remove unless another run's (whose lock we fail to take below).
        let guard = coincide_arm::TempPath::new(&lock_path);
        match file.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                guard.release();
                return Err(RecordError::Busy {
                    path: path.to_path_buf(),
                    lock: lock_path,
                });
            }
            Err(std::fs::TryLockError::Error(e)) => {
                if existed {
                    guard.release();
                }
                return Err(io(e));
            }
        }
        let lock = Self {
            path: path.to_path_buf(),
            lock_file: Some(guard),
            file: Some(file),
        };
        // A run that finished while this one was taking the lock.
        if path.exists() {
            return Err(exists_already(path));
        }
        Ok(lock)
    }

    /// The recording's path.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for RecordingLock {
    fn drop(&mut self) {
        // Removed while still held, so that no other writer can hold it meanwhile.
        drop(self.lock_file.take());
        drop(self.file.take());
    }
}

/// A recording being written.
///
/// HDF5 is not safe against a writer that dies between two writes: a chunk rewritten
/// after a flush can leave the flushed index pointing at overwritten bytes (the first
/// version of this writer lost whole files to SIGKILL that way). So every flush writes
/// the whole recording afresh to `FILE.h5.tmp`, syncs it, and renames it over
/// `FILE.h5`: the file at the recording's path is always a complete, closed HDF5 file,
/// holding every event up to its last flush. A recording is a few hundred rows at most
/// (one per request, not per half-step), so each flush is a few milliseconds. The first
/// flush links the file into place (which fails rather than replace a file that
/// appeared meanwhile); a [`RecordingLock`] is held throughout.
#[derive(Debug)]
pub struct Recorder {
    path: PathBuf,
    /// `FILE.h5.tmp`: removed on drop (a refused or failed recording leaves none) and
    /// by the signal handler's sweep.
    tmp: coincide_arm::TempPath,
    header: Header,
    rows: Vec<EventRow>,
    arm: coincide_arm::ArmConfig,
    started: Instant,
    created_unix_s: f64,
    last_flush: Instant,
    published: bool,
    _lock: RecordingLock,
}

impl Recorder {
    /// Creates the recording at `path` (an empty one, flushed); an existing file is
    /// left alone and refused, and so is a path another process is recording to.
    pub fn create(
        path: &Path,
        header: &Header,
        arm: &coincide_arm::ArmConfig,
    ) -> Result<Self, RecordError> {
        Self::create_locked(RecordingLock::acquire(path)?, header, arm)
    }

    /// Creates the recording whose lock the caller took (before its run's work began).
    pub fn create_locked(
        lock: RecordingLock,
        header: &Header,
        arm: &coincide_arm::ArmConfig,
    ) -> Result<Self, RecordError> {
        let path = lock.path.clone();
        let now = Instant::now();
        let mut recorder = Self {
            tmp: coincide_arm::TempPath::new(sibling(&path, ".tmp")),
            path,
            header: header.clone(),
            rows: Vec::new(),
            arm: arm.clone(),
            started: now,
            created_unix_s: unix_now_s(),
            last_flush: now,
            published: false,
            _lock: lock,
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
        let _ = std::fs::remove_file(self.tmp.path());
        {
            let file = File::with_options()
                .with_fapl(|p| p.libver_v110().file_locking(false))
                .create_excl(self.tmp.path())
                .map_err(&w)?;
            self.write_into(&file, result).map_err(&w)?;
            file.flush().map_err(&w)?;
        }
        let io = |e: std::io::Error| RecordError::Write {
            path: self.path.clone(),
            message: e.to_string(),
        };
        std::fs::File::open(self.tmp.path())
            .and_then(|f| f.sync_all())
            .map_err(io)?;
        if self.published {
            std::fs::rename(self.tmp.path(), &self.path).map_err(io)?;
        } else {
            // The first flush never replaces a file: a link fails where one appeared.
            match std::fs::hard_link(self.tmp.path(), &self.path) {
                Ok(()) => {
                    let _ = std::fs::remove_file(self.tmp.path());
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    let _ = std::fs::remove_file(self.tmp.path());
                    return Err(exists_already(&self.path));
                }
                // A file system without hard links: the lock and the check before it.
                Err(_) if !self.path.exists() => {
                    std::fs::rename(self.tmp.path(), &self.path).map_err(io)?;
                }
                Err(_) => {
                    let _ = std::fs::remove_file(self.tmp.path());
                    return Err(exists_already(&self.path));
                }
            }
            self.published = true;
        }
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
        // Fletcher32 checksums every chunk (HDF5's metadata is checksummed by the
        // v1.10 file format); an empty recording gets one chunk too.
        let mut builder = file
            .new_dataset::<EventRow>()
            .chunk(CHUNK_ROWS)
            .shape(hdf5::Extent::resizable(self.rows.len()));
        if hdf5::filters::deflate_available() {
            builder = builder.shuffle().deflate(4);
        }
        let events = builder.fletcher32().create("events")?;
        if !self.rows.is_empty() {
            events.write(&self.rows)?;
        }
        put_text(&events, "phase_codes", &row::phase_codes_text())?;
        put_text(
            &events,
            "codes",
            "request: 0 read, 1 move, 2 seek, 3 roll; joint: 0 waist, 1 shoulder, 2 elbow, 255 none; \
             until: 0 none, 1 fired, 2 released; seek_outcome: 0 none, 1 found, 2 exhausted",
        )?;
        put_text(&events, "sha256", &row::events_sha256(&self.rows))?;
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

/// A text as a fixed-length UTF-8 string attribute of exactly its length (at least 1
/// byte, NUL-padded): stored inside the checksummed object header, never in the global
/// heap that variable-length strings use.
fn put_text(loc: &hdf5::Location, name: &str, value: &str) -> Result<(), hdf5::Error> {
    let n = value.len();
    if n > MAX_TEXT_BYTES {
        return Err(hdf5::Error::from(format!(
            "attribute '{name}' is {n} bytes, more than a recording holds ({MAX_TEXT_BYTES})"
        )));
    }
    let attr = loc
        .new_attr_builder()
        .empty_as(TypeDescriptor::FixedUnicode(n.max(1)))
        .create(name)?;
    // The text goes through a buffer of the next size up; HDF5 converts it to the
    // attribute's exact length.
    macro_rules! through {
        ($($cap:literal),*) => {
            $(if n <= $cap {
                let s: FixedUnicode<$cap> = value
                    .parse()
                    .map_err(|e: hdf5::types::StringError| hdf5::Error::from(e.to_string()))?;
                return attr.write_scalar(&s);
            })*
        };
    }
    through!(64, 1024, 16384);
    let s: Box<FixedUnicode<MAX_TEXT_BYTES>> = Box::new(
        value
            .parse()
            .map_err(|e: hdf5::types::StringError| hdf5::Error::from(e.to_string()))?,
    );
    attr.write_scalar(&*s)
}

fn put<T: hdf5::H5Type>(loc: &hdf5::Location, name: &str, value: T) -> Result<(), hdf5::Error> {
    loc.new_attr::<T>().create(name)?.write_scalar(&value)
}

fn unix_now_s() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}
