//! `coincide._native`: the compiled half of the Python package `coincide`
//! (python/coincide). It takes the command line's options as the command line takes
//! them (so a keyword means what its flag means, with the same defaults and the same
//! refusals), runs the library with the GIL released, and hands back typed results:
//! reports as the JSON `--format json` prints, columns as numpy arrays. The Python half
//! turns them into classes with attributes and docstrings.

use std::path::PathBuf;
use std::sync::Mutex;

use coincide_cli::CliError;
use coincide_record::EventRow;
use coincide_run::study::{Column, Shard};
use numpy::{PyArray1, PyArray2, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// An error as a Python exception: `coincide.BadInput` (a `ValueError`) for the
/// caller's input, `coincide.RunError` (a `RuntimeError`) for a run that failed, with
/// the error's parts as attributes.
struct Failure {
    bad_input: bool,
    message: String,
    fields: Vec<(&'static str, FieldValue)>,
}

enum FieldValue {
    Text(String),
    Number(f64),
    Pose([f64; 3]),
}

impl Failure {
    fn bad_input(message: impl std::fmt::Display) -> Self {
        Self {
            bad_input: true,
            message: message.to_string(),
            fields: Vec::new(),
        }
    }

    fn into_py(self, py: Python<'_>) -> PyErr {
        let make = || -> PyResult<PyErr> {
            let module = py.import("coincide._errors")?;
            let class = module.getattr(if self.bad_input {
                "BadInput"
            } else {
                "RunError"
            })?;
            let kw = PyDict::new(py);
            for (k, v) in &self.fields {
                match v {
                    FieldValue::Text(t) => kw.set_item(k, t)?,
                    FieldValue::Number(n) => kw.set_item(k, n)?,
                    FieldValue::Pose(p) => kw.set_item(k, (p[0], p[1], p[2]))?,
                }
            }
            Ok(PyErr::from_value(class.call((&self.message,), Some(&kw))?))
        };
        make().unwrap_or_else(|e| e)
    }
}

impl From<CliError> for Failure {
    fn from(e: CliError) -> Self {
        Self {
            bad_input: e.is_bad_input(),
            message: e.to_string(),
            fields: Vec::new(),
        }
    }
}

impl From<coincide_run::Error> for Failure {
    fn from(e: coincide_run::Error) -> Self {
        use coincide_run::Error as E;
        use FieldValue::{Number, Text};
        let mut fields = vec![("kind", Text(kind(&e).to_string()))];
        match &e {
            E::OutOfRange {
                name,
                value,
                expected,
            } => {
                fields.push(("name", Text(name.clone())));
                fields.push(("value", Text(value.clone())));
                fields.push(("expected", Text(expected.clone())));
            }
            E::SensorBlind { paper_reflectance } => {
                fields.push(("paper_reflectance", Number(*paper_reflectance)));
            }
            E::Run { pose: Some(p), .. } => {
                let d = coincide_run::PoseDeg::from(p);
                fields.push((
                    "pose_deg",
                    FieldValue::Pose([d.waist_deg, d.shoulder_deg, d.elbow_deg]),
                ));
            }
            E::Recording { path, why } => {
                fields.push(("path", Text(path.display().to_string())));
                fields.push(("why", Text(why.clone())));
            }
            E::Write { path, .. } => fields.push(("path", Text(path.display().to_string()))),
            E::Port { what, .. } | E::NotATerminal { what, .. } => {
                fields.push(("port", Text(what.to_string())));
            }
            _ => {}
        }
        Self {
            bad_input: e.is_bad_input(),
            // As the command line prints it after `error: `.
            message: e.to_string(),
            fields,
        }
    }
}

/// The error's variant, as a word an exception handler can test.
fn kind(e: &coincide_run::Error) -> &'static str {
    use coincide_run::Error as E;
    match e {
        E::OutOfRange { .. } => "out_of_range",
        E::Conflict(_) => "conflict",
        E::Calibration(_) => "calibration",
        E::CalibrationFailed(_) => "calibration_failed",
        E::Config(_) => "config",
        E::Artwork(_) => "artwork",
        E::Render(_) => "render",
        E::SensorBlind { .. } => "sensor_blind",
        E::Refused(_) => "refused",
        E::Run { .. } => "run",
        E::Port { .. } => "port",
        E::NotATerminal { .. } => "not_a_terminal",
        E::Connect { .. } => "connect",
        E::Record(_) => "record",
        E::Recording { .. } => "recording",
        E::Write { .. } => "write",
        E::Shards(_) => "shards",
        _ => "other",
    }
}

type Native<T> = Result<T, Failure>;

fn raise<T>(py: Python<'_>, r: Native<T>) -> PyResult<T> {
    r.map_err(|f| f.into_py(py))
}

fn json(v: &impl serde::Serialize) -> Native<String> {
    serde_json::to_string(v).map_err(|e| Failure {
        bad_input: false,
        message: format!("cannot render the result as JSON: {e}"),
        fields: Vec::new(),
    })
}

/// Event rows as columns (name → numpy array), as the recording's `/events` holds them.
fn event_columns<'py>(py: Python<'py>, rows: &[EventRow]) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    macro_rules! col {
        ($($f:ident),*) => {$(
            d.set_item(
                stringify!($f),
                PyArray1::from_vec(py, rows.iter().map(|r| r.$f).collect::<Vec<_>>()),
            )?;
        )*};
    }
    col!(
        index,
        time_s,
        phase,
        cycle,
        request,
        joint,
        delta_rad,
        until,
        reg_waist_rad,
        reg_shoulder_rad,
        reg_elbow_rad,
        reg_waist_half_steps,
        reg_shoulder_half_steps,
        reg_elbow_half_steps,
        fired,
        seek_outcome,
        seek_travel_rad,
        signal_v,
        true_waist_rad,
        true_shoulder_rad,
        true_elbow_rad,
        reg_roll_rad,
        true_roll_rad,
        signal_held_v
    );
    Ok(d)
}

/// The order of the event columns, as `/events` and [`EventRow`] have them.
const EVENT_FIELDS: &str = "index time_s phase cycle request joint delta_rad until reg_waist_rad reg_shoulder_rad reg_elbow_rad reg_waist_half_steps reg_shoulder_half_steps reg_elbow_half_steps fired seek_outcome seek_travel_rad signal_v true_waist_rad true_shoulder_rad true_elbow_rad reg_roll_rad true_roll_rad signal_held_v";

/// `coincide init ARGS`: the report (JSON, as `--format json`), its events (columns),
/// the notes the run wrote (text).
#[pyfunction]
fn init<'py>(py: Python<'py>, args: Vec<String>) -> PyResult<(String, Bound<'py, PyDict>, String)> {
    let call = raise(
        py,
        coincide_cli::bindings::init_call(&args).map_err(Failure::from),
    )?;
    let (result, rows, notes) = py.detach(move || {
        let options = coincide_run::RunOptions {
            record: call.record.as_deref(),
            verbose: false,
            stop: None,
        };
        let arm = call.spec.settings.arm.clone();
        let t0 = std::time::Instant::now();
        let mut rows = Vec::new();
        let mut notes = Vec::new();
        let result = coincide_run::execute(&call.spec, &options, &mut notes, &mut |ev| {
            rows.push(EventRow::from_event(ev, t0.elapsed().as_secs_f64(), &arm));
        });
        (result, rows, String::from_utf8_lossy(&notes).into_owned())
    });
    let report = raise(py, result.map_err(Failure::from).and_then(|r| json(&r)))?;
    Ok((report, event_columns(py, &rows)?, notes))
}

/// A study's columns (name → numpy array).
fn study_columns<'py>(
    py: Python<'py>,
    runs: &coincide_run::study::StudyRuns,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (name, col) in coincide_run::study::run_columns(&runs.rows) {
        match col {
            Column::F64(v) => d.set_item(name, PyArray1::from_vec(py, v))?,
            Column::U64(v) => d.set_item(name, PyArray1::from_vec(py, v))?,
            Column::I64(v) => d.set_item(name, PyArray1::from_vec(py, v))?,
            Column::Bool(v) => d.set_item(name, PyArray1::from_vec(py, v))?,
            Column::Text(v) => d.set_item(name, v)?,
        }
    }
    Ok(d)
}

/// What a study hands back: summary (JSON, as `--format json`), summary (text),
/// columns, the shard's file text (JSON Lines, for `merge`), wall time (s).
type StudyOut<'py> = (String, String, Bound<'py, PyDict>, String, f64);

fn study_out<'py>(
    py: Python<'py>,
    runs: &coincide_run::study::StudyRuns,
    shard_text: String,
) -> PyResult<StudyOut<'py>> {
    let (text, summary) = raise(
        py,
        coincide_cli::bindings::study_summary(runs).map_err(Failure::from),
    )?;
    Ok((
        summary,
        text,
        study_columns(py, runs)?,
        shard_text,
        runs.wall_time_s,
    ))
}

/// `coincide study KIND ARGS`; `progress(done, total)` is called as runs finish.
#[pyfunction]
#[pyo3(signature = (kind, args, progress=None))]
fn study<'py>(
    py: Python<'py>,
    kind: String,
    args: Vec<String>,
    progress: Option<Py<PyAny>>,
) -> PyResult<StudyOut<'py>> {
    let call = raise(
        py,
        coincide_cli::bindings::study_call(&kind, &args).map_err(Failure::from),
    )?;
    // The first error the callback raised, given back once the study ends.
    let callback_error: Mutex<Option<PyErr>> = Mutex::new(None);
    let result = py.detach(|| {
        let mut notes = Vec::new();
        let shard = call.shard.unwrap_or(Shard::ALL);
        let mut on_progress = |done: u64, total: u64| {
            if let Some(cb) = &progress {
                Python::attach(|py| {
                    if let Err(e) = cb.call1(py, (done, total)) {
                        let mut slot = callback_error.lock().unwrap_or_else(|p| p.into_inner());
                        slot.get_or_insert(e);
                    }
                });
            }
        };
        let runs = call.spec.run(shard, false, &mut notes, &mut on_progress)?;
        let text = coincide_run::study::shard_text(&runs)?;
        Ok::<_, coincide_run::Error>((runs, text))
    });
    if let Some(e) = callback_error
        .into_inner()
        .unwrap_or_else(|p| p.into_inner())
    {
        return Err(e);
    }
    let (runs, text) = raise(py, result.map_err(Failure::from))?;
    study_out(py, &runs, text)
}

/// `coincide study merge FILES`: the shard files of one study, merged.
#[pyfunction]
fn merge<'py>(py: Python<'py>, paths: Vec<PathBuf>) -> PyResult<StudyOut<'py>> {
    let runs = raise(
        py,
        py.detach(|| coincide_run::study::merge(&paths))
            .map_err(Failure::from),
    )?;
    study_out(py, &runs, String::new())
}

/// A sensor's settings file read and checked (`None`: the reference sensor), as TOML
/// and JSON.
fn sensor_config(path: Option<&str>) -> Native<Option<coincide_sensor::SensorConfig>> {
    path.map(|p| {
        coincide_sensor::SensorConfig::from_toml_file(std::path::Path::new(p))
            .map_err(|e| Failure::from(coincide_run::Error::from(e)))
    })
    .transpose()
}

fn backend(name: &str) -> Native<coincide_run::Backend> {
    name.parse().map_err(|_| {
        Failure::bad_input(format!(
            "backend '{}': give reference, cpu, gpu or auto",
            coincide_arm::escape_text(name)
        ))
    })
}

/// The sensor's settings (JSON), checked and calibrated.
#[pyfunction]
#[pyo3(signature = (path=None))]
fn sensor_settings(py: Python<'_>, path: Option<String>) -> PyResult<String> {
    raise(
        py,
        sensor_config(path.as_deref()).and_then(|c| {
            let s = coincide_run::sensor_study::sensor(c.as_ref())?;
            json(s.config())
        }),
    )
}

/// `coincide sensor curve`: the study (JSON).
#[pyfunction]
#[pyo3(signature = (path, heights_mm, reflectance, backend_name))]
fn sensor_curve(
    py: Python<'_>,
    path: Option<String>,
    heights_mm: Vec<f64>,
    reflectance: f64,
    backend_name: String,
) -> PyResult<String> {
    let spec = raise(
        py,
        (|| {
            Ok(coincide_run::sensor_study::CurveSpec {
                reflectance,
                heights_mm,
                sensor: sensor_config(path.as_deref())?,
                backend: backend(&backend_name)?,
            })
        })(),
    )?;
    let r = py.detach(|| spec.run(false, &mut std::io::sink(), &mut |_, _| {}));
    raise(py, r.map_err(Failure::from).and_then(|s| json(&s)))
}

/// `coincide sensor edge`: the study (JSON).
#[pyfunction]
#[pyo3(signature = (path, positions_mm, height_mm, dark, light, edge_angle_deg, emitter, backend_name))]
#[allow(clippy::too_many_arguments)]
fn sensor_edge(
    py: Python<'_>,
    path: Option<String>,
    positions_mm: Vec<f64>,
    height_mm: f64,
    dark: f64,
    light: f64,
    edge_angle_deg: f64,
    emitter: String,
    backend_name: String,
) -> PyResult<String> {
    use coincide_run::sensor_study::{EdgeEmitter, EdgeSpec};
    let spec = raise(
        py,
        (|| {
            Ok(EdgeSpec {
                height_mm,
                dark,
                light,
                positions_mm,
                edge_angle_deg,
                emitter: match emitter.as_str() {
                    "light" => EdgeEmitter::Light,
                    "dark" => EdgeEmitter::Dark,
                    other => {
                        return Err(Failure::bad_input(format!(
                            "emitter '{}': give light or dark (the side the emitter is on)",
                            coincide_arm::escape_text(other)
                        )))
                    }
                },
                sensor: sensor_config(path.as_deref())?,
                backend: backend(&backend_name)?,
            })
        })(),
    )?;
    let r = py.detach(|| spec.run(false, &mut std::io::sink(), &mut |_, _| {}));
    raise(py, r.map_err(Failure::from).and_then(|s| json(&s)))
}

/// The sensor over a print, made ready once: `flux(poses)` then costs only the flux.
#[pyclass(module = "coincide._native")]
struct FluxScene {
    inner: Mutex<coincide_run::flux::SensorOver>,
    thresholds_v: [f64; 2],
    backend: String,
}

#[pymethods]
impl FluxScene {
    /// `path`: the sensor's settings (`None`: the reference sensor); `uniform`: a
    /// reflectance everywhere, else the artwork (`artwork`: a PNG placed by its
    /// placement file; `None`: the built-in target).
    #[new]
    #[pyo3(signature = (path, backend_name, uniform=None, artwork=None, placement=None, ink="carbon-black".to_string(), paper="paper".to_string(), surface=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        path: Option<String>,
        backend_name: String,
        uniform: Option<f64>,
        artwork: Option<PathBuf>,
        placement: Option<PathBuf>,
        ink: String,
        paper: String,
        surface: Option<f64>,
    ) -> PyResult<Self> {
        use coincide_run::flux::{Print, SensorOver};
        let made = (|| -> Native<SensorOver> {
            let config = sensor_config(path.as_deref())?;
            let print = match uniform {
                Some(r) => Print::Uniform(r),
                None => Print::Artwork {
                    artwork: artwork
                        .as_deref()
                        .map(|png| coincide_run::ArtworkFile::load(png, placement.as_deref(), None))
                        .transpose()?,
                    inks: None,
                    ink,
                    paper,
                    surface,
                },
            };
            let b = backend(&backend_name)?;
            Ok(py.detach(|| SensorOver::new(config.as_ref(), &print, b, &mut std::io::sink()))?)
        })();
        let s = raise(py, made)?;
        Ok(Self {
            thresholds_v: s.thresholds_v(),
            backend: s.backend().name.clone(),
            inner: Mutex::new(s),
        })
    }

    /// The flux (W) at each row of an (N, 4) array: x (mm), y (mm), h (mm), the
    /// baseline's azimuth (deg). The GIL is released; the cpu backend uses every core.
    fn flux<'py>(
        &self,
        py: Python<'py>,
        poses: PyReadonlyArray2<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let shape = poses.shape();
        if shape[1] != 4 {
            return Err(Failure::bad_input(format!(
                "poses: an array of shape ({}, {}); give shape (N, 4): x, y, h (mm), azimuth (deg)",
                shape[0], shape[1]
            ))
            .into_py(py));
        }
        let view = poses.as_array();
        let poses: Vec<coincide_sensor::SensorPose> = view
            .outer_iter()
            .map(|r| coincide_sensor::SensorPose {
                xy_mm: [r[0], r[1]],
                height_mm: r[2],
                baseline_rad: r[3].to_radians(),
            })
            .collect();
        let out = py.detach(|| {
            let mut s = self.inner.lock().unwrap_or_else(|p| p.into_inner());
            s.flux(&poses)
        });
        let flux = raise(py, out.map_err(Failure::from))?;
        Ok(PyArray1::from_vec(py, flux))
    }

    /// Seconds the flux at `n` of the benches' poses takes in Rust alone, each of
    /// `repeats` times (no conversion to or from numpy): the yardstick of the binding's
    /// own cost, measured in the same process as the calls from Python.
    fn time_rust_flux(&self, py: Python<'_>, n: usize, repeats: usize) -> PyResult<Vec<f64>> {
        let poses = raise(
            py,
            coincide_run::flux::poses_near_the_target(n).map_err(Failure::from),
        )?;
        let out = py.detach(|| {
            let mut s = self.inner.lock().unwrap_or_else(|p| p.into_inner());
            (0..repeats)
                .map(|_| {
                    let t0 = std::time::Instant::now();
                    s.flux(&poses).map(|_| t0.elapsed().as_secs_f64())
                })
                .collect::<Result<Vec<f64>, _>>()
        });
        raise(py, out.map_err(Failure::from))
    }

    /// The noiseless signal (V) of each flux (W).
    fn signal<'py>(&self, py: Python<'py>, flux_w: Vec<f64>) -> Bound<'py, PyArray1<f64>> {
        let s = self.inner.lock().unwrap_or_else(|p| p.into_inner());
        PyArray1::from_vec(py, flux_w.iter().map(|f| s.signal_v(*f)).collect())
    }

    /// The calibrated thresholds (V): on, off.
    #[getter]
    fn thresholds_v(&self) -> (f64, f64) {
        (self.thresholds_v[0], self.thresholds_v[1])
    }

    /// The backend in use (`cpu`, `gpu`, `reference`).
    #[getter]
    fn backend(&self) -> String {
        self.backend.clone()
    }
}

/// A recording: its header and result (JSON), whether it is complete, its events
/// (columns).
#[pyfunction]
fn recording<'py>(
    py: Python<'py>,
    path: PathBuf,
) -> PyResult<(String, Option<String>, bool, Bound<'py, PyDict>)> {
    let rec = raise(
        py,
        py.detach(|| coincide_record::Recording::open(&path))
            .map_err(|e| Failure::from(coincide_run::Error::from(e))),
    )?;
    let header = raise(py, json(&rec.header))?;
    let result = rec
        .result
        .as_ref()
        .map(|r| raise(py, json(r)))
        .transpose()?;
    Ok((
        header,
        result,
        rec.complete,
        event_columns(py, &rec.events)?,
    ))
}

/// `coincide replay FILE`: the replay (JSON).
#[pyfunction]
#[pyo3(signature = (path, tolerance_deg=1e-9))]
fn replay(py: Python<'_>, path: PathBuf, tolerance_deg: f64) -> PyResult<String> {
    let r = py.detach(|| {
        let rec = coincide_record::Recording::open(&path)?;
        coincide_run::replay_recorded(&rec, tolerance_deg)
    });
    raise(py, r.map_err(Failure::from).and_then(|r| json(&r)))
}

/// `n` poses near the built-in target's outline, as an (n, 4) array (x, y, h in mm,
/// azimuth in deg): the poses the Rust bench `backends/flux_per_pose` times.
#[pyfunction]
fn poses_near_the_target<'py>(py: Python<'py>, n: usize) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let poses = raise(
        py,
        coincide_run::flux::poses_near_the_target(n).map_err(Failure::from),
    )?;
    let rows: Vec<Vec<f64>> = poses
        .iter()
        .map(|p| {
            vec![
                p.xy_mm[0],
                p.xy_mm[1],
                p.height_mm,
                p.baseline_rad.to_degrees(),
            ]
        })
        .collect();
    if rows.is_empty() {
        return Ok(PyArray2::zeros(py, [0, 4], false));
    }
    PyArray2::from_vec2(py, &rows).map_err(|e| Failure::bad_input(e).into_py(py))
}

/// The version of the library, as `coincide --version` prints it.
#[pyfunction]
fn version() -> &'static str {
    env!("CARGO_PKG_VERSION")
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(init, m)?)?;
    m.add_function(wrap_pyfunction!(study, m)?)?;
    m.add_function(wrap_pyfunction!(merge, m)?)?;
    m.add_function(wrap_pyfunction!(sensor_settings, m)?)?;
    m.add_function(wrap_pyfunction!(sensor_curve, m)?)?;
    m.add_function(wrap_pyfunction!(sensor_edge, m)?)?;
    m.add_function(wrap_pyfunction!(recording, m)?)?;
    m.add_function(wrap_pyfunction!(replay, m)?)?;
    m.add_function(wrap_pyfunction!(version, m)?)?;
    m.add_function(wrap_pyfunction!(poses_near_the_target, m)?)?;
    m.add_class::<FluxScene>()?;
    m.add("EVENT_FIELDS", EVENT_FIELDS)?;
    Ok(())
}
