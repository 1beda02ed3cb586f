//! The reader: [`Recording::open`] checks every size before reading and every field
//! after, so that no file, however damaged, crashes, hangs or exhausts the reader.

use std::path::{Path, PathBuf};

use hdf5::types::{FixedAscii, FixedUnicode, TypeDescriptor, VarLenAscii, VarLenUnicode};
use hdf5::File;

use crate::row::{events_sha256, events_sha256_v2, EventRow, EventRowV2, FIELDS, V2_FIELDS};
use crate::{
    sha256_hex, Header, RecordError, ReplayReport, RunResult, RIGS, SCHEMA, SCHEMA_VERSION, SENSORS,
};

/// The largest file a reader opens (bytes): a recording is tens of kilobytes.
pub const MAX_FILE_BYTES: u64 = 64 << 20;
/// The most rows `/events` may hold: one per request, a few hundred in a run.
pub const MAX_ROWS: usize = 100_000;
/// The largest row of `/events` a reader accepts (bytes): the schema's 24 fields take
/// 165 packed, a few more aligned; room is left for a writer's extra fields.
const MAX_ROW_BYTES: usize = 1024;
/// The longest text attribute (bytes).
pub const MAX_TEXT_BYTES: usize = 256 << 10;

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

fn missing(path: &Path, name: &str) -> RecordError {
    RecordError::malformed(path, format!("missing attribute '{name}'"))
}

/// A scalar attribute's datatype, checked before anything is read.
fn scalar_attr(
    loc: &hdf5::Location,
    name: &str,
    path: &Path,
) -> Result<(hdf5::Attribute, TypeDescriptor), RecordError> {
    let attr = loc.attr(name).map_err(|_| missing(path, name))?;
    let bad = |why: String| RecordError::malformed(path, format!("attribute '{name}': {why}"));
    let space = attr.space().map_err(|e| bad(e.to_string()))?;
    if space.ndim() != 0 {
        return Err(bad(format!("a scalar, not of shape {:?}", space.shape())));
    }
    let ty = attr
        .dtype()
        .and_then(|t| t.to_descriptor())
        .map_err(|e| bad(format!("its type does not read: {e}")))?;
    Ok((attr, ty))
}

/// Reads a fixed-length string of `n` bytes through a buffer of the next size up.
macro_rules! read_fixed {
    ($attr:expr, $kind:ident, $n:expr, $($cap:literal),*) => {{
        let n: usize = $n;
        $(if n <= $cap {
            $attr.read_scalar::<$kind<$cap>>().map(|s| s.as_bytes().to_vec())
        } else)* {
            // Read into the heap: a buffer this size does not belong on a stack.
            $attr
                .read_raw::<$kind<MAX_TEXT_BYTES>>()
                .map(|v| v.first().map(|s| s.as_bytes().to_vec()).unwrap_or_default())
        }
    }};
}

pub(crate) fn read_text(
    loc: &hdf5::Location,
    name: &str,
    path: &Path,
) -> Result<String, RecordError> {
    let (attr, ty) = scalar_attr(loc, name, path)?;
    let bad = |why: String| RecordError::malformed(path, format!("attribute '{name}': {why}"));
    let bytes = match ty {
        TypeDescriptor::FixedUnicode(n) | TypeDescriptor::FixedAscii(n) if n > MAX_TEXT_BYTES => {
            return Err(bad(format!(
                "a text of {n} bytes, more than a recording holds ({MAX_TEXT_BYTES})"
            )))
        }
        TypeDescriptor::FixedUnicode(n) => {
            read_fixed!(attr, FixedUnicode, n, 64, 1024, 16384)
        }
        TypeDescriptor::FixedAscii(n) => read_fixed!(attr, FixedAscii, n, 64, 1024, 16384),
        TypeDescriptor::VarLenUnicode => attr
            .read_scalar::<VarLenUnicode>()
            .map(|s| s.as_bytes().to_vec()),
        TypeDescriptor::VarLenAscii => attr
            .read_scalar::<VarLenAscii>()
            .map(|s| s.as_bytes().to_vec()),
        other => return Err(bad(format!("a string, not {other}"))),
    }
    .map_err(|e| bad(format!("does not read: {e}")))?;
    if bytes.len() > MAX_TEXT_BYTES {
        return Err(bad(format!(
            "a text of {} bytes, more than a recording holds",
            bytes.len()
        )));
    }
    // Fixed-length strings are NUL-padded; a variable-length one ends at its length.
    let end = bytes.iter().rposition(|&b| b != 0).map_or(0, |i| i + 1);
    let text = String::from_utf8(bytes[..end].to_vec())
        .map_err(|e| bad(format!("not UTF-8 text ({e})")))?;
    if text.contains('\0') {
        return Err(bad("a text with a NUL byte inside".into()));
    }
    Ok(text)
}

fn read_num<T: hdf5::H5Type>(
    loc: &hdf5::Location,
    name: &str,
    path: &Path,
) -> Result<T, RecordError> {
    let (attr, ty) = scalar_attr(loc, name, path)?;
    let want = T::type_descriptor();
    let same_class = matches!(
        (&ty, &want),
        (
            TypeDescriptor::Integer(_) | TypeDescriptor::Unsigned(_),
            TypeDescriptor::Integer(_) | TypeDescriptor::Unsigned(_)
        ) | (TypeDescriptor::Float(_), TypeDescriptor::Float(_))
    );
    if !same_class {
        return Err(RecordError::malformed(
            path,
            format!("attribute '{name}': {want}, not {ty}"),
        ));
    }
    attr.read_scalar::<T>()
        .map_err(|e| RecordError::malformed(path, format!("attribute '{name}': {e}")))
}

/// An optional attribute: `None` where it is absent.
fn optional<T>(
    loc: &hdf5::Location,
    name: &str,
    read: impl FnOnce() -> Result<T, RecordError>,
) -> Result<Option<T>, RecordError> {
    // Opened by name: listing the attributes decodes every one's header, which
    // hdf5-metno does not survive on a damaged file.
    if loc.attr(name).is_ok() {
        read().map(Some)
    } else {
        Ok(None)
    }
}

fn json_object(path: &Path, place: &str, text: &str) -> Result<(), RecordError> {
    type Object = std::collections::BTreeMap<String, serde::de::IgnoredAny>;
    if serde_json::from_str::<Object>(text).is_ok() {
        return Ok(());
    }
    match serde_json::from_str::<serde::de::IgnoredAny>(text) {
        Ok(_) => Err(RecordError::malformed(
            path,
            format!("{place} is JSON but not an object"),
        )),
        Err(e) => Err(RecordError::malformed(
            path,
            format!("{place} is not JSON: {e}"),
        )),
    }
}

fn is_sha256_hex(s: &str) -> bool {
    s.len() == 64 && s.bytes().all(|b| matches!(b, b'0'..=b'9' | b'a'..=b'f'))
}

/// The events, with the dataset's type, shape and storage checked before they are read:
/// the fields of `version` (a row of version 1 or 2 has the first 21, its roll and
/// held signal read as NaN).
fn read_events(
    file: &File,
    path: &Path,
    file_bytes: u64,
    version: i64,
) -> Result<Vec<EventRow>, RecordError> {
    let fields = if version >= 3 {
        &FIELDS[..]
    } else {
        &FIELDS[..V2_FIELDS]
    };
    let bad = |why: String| RecordError::malformed(path, format!("dataset '/events' {why}"));
    let ds = file
        .dataset("events")
        .map_err(|_| RecordError::malformed(path, "missing dataset '/events'"))?;
    let ty = ds
        .dtype()
        .and_then(|t| t.to_descriptor())
        .map_err(|e| bad(format!("has a type that does not read: {e}")))?;
    let TypeDescriptor::Compound(compound) = ty else {
        return Err(bad(format!("is of type {ty}, not the schema's compound")));
    };
    for (name, want) in fields {
        match compound.fields.iter().find(|f| f.name == *name) {
            None => return Err(bad(format!("has no field '{name}'"))),
            Some(f) if f.ty != *want => {
                return Err(bad(format!("field '{name}' is {}, not {want}", f.ty)))
            }
            Some(_) => {}
        }
    }
    if compound.size > MAX_ROW_BYTES {
        return Err(bad(format!(
            "has rows of {} bytes; the schema's are {} bytes at most",
            compound.size, MAX_ROW_BYTES
        )));
    }
    // Every field inside the row, the schema's fields apart: libhdf5 converts a field
    // at any offset it is told, past the row's end too.
    let mut spans: Vec<(usize, usize, &str)> = Vec::new();
    for f in &compound.fields {
        let end = f.offset.checked_add(f.ty.size());
        if end.is_none_or(|e| e > compound.size) {
            return Err(bad(format!(
                "field '{}' lies at byte {} past the row's {} bytes",
                f.name, f.offset, compound.size
            )));
        }
        if fields.iter().any(|(n, _)| *n == f.name) {
            spans.push((f.offset, f.offset + f.ty.size(), &f.name));
        }
    }
    spans.sort_unstable();
    if let Some(w) = spans.windows(2).find(|w| w[1].0 < w[0].1) {
        return Err(bad(format!("fields '{}' and '{}' overlap", w[0].2, w[1].2)));
    }
    let space = ds.space().map_err(|e| bad(e.to_string()))?;
    let shape = space.shape();
    let [rows] = shape[..] else {
        return Err(bad(format!("has shape {shape:?}, not one dimension")));
    };
    if rows > MAX_ROWS {
        return Err(bad(format!(
            "claims {rows} rows; a recording holds at most {MAX_ROWS} (one per request)"
        )));
    }
    let row_bytes = compound.size as u64;
    match ds.chunk() {
        Some(chunk) => {
            if chunk.len() != 1 || chunk[0] == 0 || chunk[0] > MAX_ROWS {
                return Err(bad(format!("has chunks of {chunk:?} rows")));
            }
        }
        None => {
            // Contiguous (or compact): its rows must be in the file.
            if (rows as u64).saturating_mul(row_bytes) > file_bytes {
                return Err(bad(format!(
                    "claims {rows} rows of {row_bytes} bytes, more than the file's {file_bytes} bytes"
                )));
            }
        }
    }
    if version >= 3 {
        ds.read_raw::<EventRow>()
            .map_err(|e| bad(format!("does not read: {e}")))
    } else {
        ds.read_raw::<EventRowV2>()
            .map(|rows| rows.into_iter().map(EventRow::from).collect())
            .map_err(|e| bad(format!("does not read: {e}")))
    }
}

impl Recording {
    /// Opens and checks a recording: its format, schema, version, every attribute and
    /// every row.
    pub fn open(path: &Path) -> Result<Self, RecordError> {
        let io = |message: String| RecordError::Io {
            path: path.to_path_buf(),
            message,
        };
        let meta = std::fs::metadata(path).map_err(|e| match e.kind() {
            std::io::ErrorKind::NotFound => io("no such file".into()),
            _ => io(e.to_string()),
        })?;
        if !meta.is_file() {
            return Err(io(format!(
                "not a regular file (it is {}): give a recording from `coincide init --record`",
                coincide_arm::file_kind(&meta)
            )));
        }
        if meta.len() > MAX_FILE_BYTES {
            return Err(io(format!(
                "{} bytes: larger than any recording ({MAX_FILE_BYTES} bytes at most)",
                meta.len()
            )));
        }
        // Opened without blocking and checked again on the descriptor: a FIFO swapped in
        // after the check above cannot hold the reader.
        let bytes =
            coincide_arm::read_input_file(path, MAX_FILE_BYTES).map_err(|e| io(e.to_string()))?;
        crate::heap::check(&bytes)
            .and_then(|()| crate::heap::check_attribute_messages(&bytes))
            .map_err(|why| RecordError::NotHdf5 {
                path: path.to_path_buf(),
                message: why,
            })?;
        // Without libhdf5's own flock: it opens files without O_CLOEXEC, so a child
        // process forked meanwhile inherits the lock (a reader needs none; writers hold
        // the project's `RecordingLock`).
        let file = File::with_options()
            .with_fapl(|p| p.file_locking(false))
            .open(path)
            .map_err(|e| RecordError::NotHdf5 {
                path: path.to_path_buf(),
                message: e.to_string(),
            })?;
        Self::read(&file, path, bytes.len() as u64)
    }

    fn read(file: &File, path: &Path, file_bytes: u64) -> Result<Self, RecordError> {
        let m = |what: String| RecordError::malformed(path, what);
        let foreign = |why: &str| RecordError::Foreign {
            path: path.to_path_buf(),
            why: why.into(),
        };
        let schema = read_text(file, "schema", path)
            .map_err(|_| foreign("it has no root attribute 'schema' = 'coincide-recording'"))?;
        if schema != SCHEMA {
            return Err(foreign(&format!(
                "its root attribute 'schema' is '{schema}', not '{SCHEMA}'"
            )));
        }
        let schema_version: i64 = read_num(file, "schema_version", path)?;
        if schema_version > i64::from(SCHEMA_VERSION) {
            return Err(RecordError::NewerSchema {
                path: path.to_path_buf(),
                version: schema_version,
            });
        }
        if schema_version < 1 {
            return Err(m(format!(
                "schema_version = {schema_version}: versions start at 1"
            )));
        }
        let software = read_text(file, "software", path)?;
        let complete = match read_num::<u8>(file, "complete", path)? {
            0 => false,
            1 => true,
            c => return Err(m(format!("complete = {c}: 0 or 1"))),
        };
        let status = optional(file, "status", || read_text(file, "status", path))?;
        if let Some(t) = optional(file, "created_unix_s", || {
            read_num::<f64>(file, "created_unix_s", path)
        })? {
            if !t.is_finite() {
                return Err(m(format!("created_unix_s = {t}: not a time")));
            }
        }
        let config = file
            .group("config")
            .map_err(|_| m("missing group '/config'".into()))?;
        let start = config
            .attr("start_deg")
            .map_err(|_| missing(path, "start_deg"))?;
        let shape = start.shape();
        let is_float = start
            .dtype()
            .and_then(|t| t.to_descriptor())
            .is_ok_and(|t| matches!(t, TypeDescriptor::Float(_)));
        if shape != [3] || !is_float {
            return Err(m(format!(
                "'/config' attribute 'start_deg' must be 3 floats, not of shape {shape:?}"
            )));
        }
        let start: Vec<f64> = start
            .read_raw::<f64>()
            .map_err(|e| m(format!("'/config' attribute 'start_deg': {e}")))?;
        let start_deg: [f64; 3] = [start[0], start[1], start[2]];
        if !start_deg.iter().all(|d| d.is_finite() && d.abs() <= 3600.0) {
            return Err(m(format!(
                "'/config' attribute 'start_deg' = {start_deg:?}: three finite angles in degrees"
            )));
        }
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
        check_header(&header, path)?;
        let events = read_events(file, path, file_bytes, schema_version)?;
        let mut last_time = 0.0;
        for (i, row) in events.iter().enumerate() {
            let at = |why: String| m(format!("/events row {i}: {why}"));
            row.check().map_err(at)?;
            if row.index as usize != i {
                return Err(at(format!(
                    "index = {}: rows are numbered from 0 in order",
                    row.index
                )));
            }
            if row.time_s < last_time {
                return Err(at(format!(
                    "time_s = {} is before the previous row's {last_time}",
                    row.time_s
                )));
            }
            last_time = row.time_s;
        }
        if schema_version >= 2 {
            let ds = file
                .dataset("events")
                .map_err(|_| m("missing dataset '/events'".into()))?;
            let stored = read_text(&ds, "sha256", path)?;
            let actual = if schema_version >= 3 {
                events_sha256(&events)
            } else {
                events_sha256_v2(&events)
            };
            if stored != actual {
                return Err(m(format!(
                    "the rows of '/events' do not match their checksum (attribute 'sha256' {stored}, the rows give {actual}): the recording was changed or damaged"
                )));
            }
        }
        let result = if complete {
            let group = file
                .group("result")
                .map_err(|_| m("marked complete but has no group '/result'".into()))?;
            let text = |name: &str| -> Result<String, RecordError> {
                Ok(optional(&group, name, || read_text(&group, name, path))?.unwrap_or_default())
            };
            let r = RunResult {
                status: read_text(&group, "status", path)?,
                error: text("error")?,
                outcome_json: text("outcome_json")?,
                summary_json: text("summary_json")?,
            };
            check_result(&r, path)?;
            if let Some(n) = optional(&group, "events", || read_num::<u64>(&group, "events", path))?
            {
                if n != events.len() as u64 {
                    return Err(m(format!(
                        "'/result' attribute 'events' = {n}, but '/events' holds {} rows",
                        events.len()
                    )));
                }
            }
            if let Some(t) = optional(&group, "wall_time_s", || {
                read_num::<f64>(&group, "wall_time_s", path)
            })? {
                if !(t.is_finite() && t >= 0.0) {
                    return Err(m(format!(
                        "'/result' attribute 'wall_time_s' = {t}: a duration"
                    )));
                }
            }
            Some(r)
        } else {
            None
        };
        match (&status, &result) {
            (None, _) => {}
            (Some(s), None) if s == "running" => {}
            (Some(s), Some(r)) if *s == r.status => {}
            (Some(s), r) => {
                return Err(m(format!(
                    "root attribute 'status' = '{s}' but the recording is {}",
                    r.as_ref().map_or(
                        "incomplete (it would be 'running')".to_string(),
                        |r| format!("complete with '/result' status '{}'", r.status)
                    )
                )))
            }
        }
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

fn check_header(h: &Header, path: &Path) -> Result<(), RecordError> {
    let m = |what: String| RecordError::malformed(path, what);
    if !RIGS.contains(&h.rig.as_str()) {
        return Err(m(format!(
            "'/config' attribute 'rig' = '{}': one of {}",
            h.rig,
            RIGS.join(", ")
        )));
    }
    if !SENSORS.contains(&h.sensor.as_str()) {
        return Err(m(format!(
            "'/config' attribute 'sensor' = '{}': one of {}",
            h.sensor,
            SENSORS.join(", ")
        )));
    }
    for (name, text) in [
        ("arm_json", &h.arm_json),
        ("target_json", &h.target_json),
        ("engine_json", &h.engine_json),
        ("sensor_json", &h.sensor_json),
        ("run_json", &h.run_json),
    ] {
        json_object(path, &format!("'/config' attribute '{name}'"), text)?;
    }
    let sha = sha256_hex(h.target_json.as_bytes());
    if h.target_sha256 != sha {
        return Err(m(format!(
            "'/config' attribute 'target_sha256' = '{}', but the SHA-256 of target_json is {sha}: the recording was changed or damaged",
            h.target_sha256
        )));
    }
    if !(h.artwork_sha256.is_empty() || is_sha256_hex(&h.artwork_sha256)) {
        return Err(m(format!(
            "'/config' attribute 'artwork_sha256' = '{}': 64 hexadecimal digits, or empty",
            h.artwork_sha256
        )));
    }
    Ok(())
}

fn check_result(r: &RunResult, path: &Path) -> Result<(), RecordError> {
    let m = |what: String| RecordError::malformed(path, what);
    match (r.status.as_str(), r.error.is_empty()) {
        ("ok", true) | ("error", false) => {}
        ("ok", false) => return Err(m("'/result' status 'ok' with an error message".into())),
        ("error", true) => return Err(m("'/result' status 'error' without a message".into())),
        (s, _) => {
            return Err(m(format!(
                "'/result' attribute 'status' = '{s}': 'ok' or 'error'"
            )))
        }
    }
    if !r.outcome_json.is_empty() || r.status == "ok" {
        json_object(path, "'/result' attribute 'outcome_json'", &r.outcome_json)?;
    }
    if !r.summary_json.is_empty() {
        json_object(path, "'/result' attribute 'summary_json'", &r.summary_json)?;
    }
    Ok(())
}

/// The whole reader over a file: [`Recording::open`], an engine built from the
/// recorded configuration, and [`crate::replay`] of its rows (rotations compared
/// within 1e-9°).
pub fn check_file(path: &Path) -> Result<(Recording, ReplayReport), RecordError> {
    let rec = Recording::open(path)?;
    let m = |what: String| RecordError::malformed(path, what);
    let arm: coincide_arm::ArmConfig = serde_json::from_str(&rec.header.arm_json)
        .map_err(|e| m(format!("'/config' attribute 'arm_json': {e}")))?;
    let target: coincide_target::TargetDescriptor =
        serde_json::from_str(&rec.header.target_json)
            .map_err(|e| m(format!("'/config' attribute 'target_json': {e}")))?;
    let config: coincide_engine::EngineConfig = serde_json::from_str(&rec.header.engine_json)
        .map_err(|e| m(format!("'/config' attribute 'engine_json': {e}")))?;
    let s = rec.header.start_deg;
    let start = coincide_arm::Joints::from_deg(s[0], s[1], s[2]);
    let mut engine = coincide_engine::Engine::new(arm.clone(), &target, config, start)
        .map_err(|e| m(format!("the recorded configuration is refused: {e}")))?;
    let report = crate::replay(&mut engine, &rec.events, &arm, 1e-9_f64.to_radians());
    Ok((rec, report))
}

/// [`check_file`] over bytes (written to a temporary file first): the fuzzing entry
/// point. Any input gives `Ok` or a [`RecordError`], never a panic, a hang or an
/// allocation beyond the reader's bounds.
pub fn check_bytes(bytes: &[u8]) -> Result<ReplayReport, RecordError> {
    use std::sync::atomic::{AtomicU64, Ordering};
    static N: AtomicU64 = AtomicU64::new(0);
    let path = std::env::temp_dir().join(format!(
        "coincide-check-{}-{}.h5",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    ));
    let io = |e: std::io::Error| RecordError::Io {
        path: path.clone(),
        message: e.to_string(),
    };
    {
        use std::io::Write;
        let mut f = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&path)
            .map_err(io)?;
        f.write_all(bytes).map_err(io)?;
    }
    let result = check_file(&path).map(|(_, report)| report);
    let _ = std::fs::remove_file(&path);
    result
}
