//! The sensor of a simulated run: the report's ideal one, or the physical sensor over
//! printed artwork on a flux backend, calibrated, with the sensing floor it implies.

use std::io::Write;
use std::sync::Arc;

use coincide_artwork::{render, ArtworkSurface, Inks, Raster};
use coincide_render::{AdapterSummary, FluxBackend, Scene};
use coincide_sensor::{Sensor, SensorConfig, SensorPose};
use serde::{Deserialize, Serialize};

use crate::artwork::ArtworkFile;
use crate::settings::Settings;
use crate::Error;
use coincide_render::Backend;

/// Margin above the near end of the detection window that step 2 keeps (mm).
pub const SENSING_MARGIN_MM: f64 = 0.25;

/// What the physical sensor is made from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PhysicalSpec {
    /// The sensor's settings (`None`: the reference sensor).
    pub sensor_config: Option<SensorConfig>,
    /// Resolution the built-in artwork is rendered at (dpi); unused with `artwork`.
    pub dpi: f64,
    /// The ink's name in `inks`.
    pub ink: String,
    /// Reflectances by name, `paper` included (`None`: the defaults).
    pub inks: Option<Inks>,
    /// Artwork from a file instead of the rendered target.
    pub artwork: Option<ArtworkFile>,
    /// Angle from the arm's plane to the sensor's baseline (deg).
    pub baseline_deg: f64,
    pub backend: Backend,
    /// The paper's reflectance, where it is not the standard white the sensor was
    /// calibrated on (a study's background sweep).
    pub paper_reflectance: Option<f64>,
    /// The ink's reflectance, instead of the named ink's.
    pub ink_reflectance: Option<f64>,
    /// A tilt of the package (deg, about and across the baseline), with the thresholds
    /// of the untilted calibration.
    pub tilt_deg: Option<[f64; 2]>,
    /// Where the engine's edge model comes from.
    #[serde(default = "crate::kinds::Compensation::absent")]
    pub compensation: crate::kinds::Compensation,
    /// What the engine reads of the sensor: the bit, or the analog signal at the edges.
    #[serde(default = "crate::kinds::SignalUse::absent")]
    pub signal: crate::kinds::SignalUse,
}

/// The flux backend as reports name it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BackendReport {
    /// `reference`, `cpu` or `gpu`.
    pub name: String,
    /// The GPU adapter, with `gpu`.
    pub adapter: Option<AdapterSummary>,
    /// How it evaluated the sensor over the artwork, in words (the fast method names
    /// where it handed the scene to the reference, and why).
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub method: String,
}

impl BackendReport {
    pub fn of(b: &FluxBackend) -> Self {
        Self {
            name: b.name().into(),
            adapter: b.adapter().cloned(),
            method: String::new(),
        }
    }
}

/// The sensor of a run as its report describes it (`"kind"` tells which).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum SensorReport {
    /// The report's ideal sensor.
    Ideal {
        trigger_height_mm: f64,
        /// D = L3 + h (mm).
        d_mm: f64,
    },
    /// The physical sensor over artwork.
    Physical(Box<PhysicalReport>),
    /// The sensor of a live robot.
    Live {
        trigger_height_mm: f64,
        d_mm: f64,
        port: String,
        sensor_port: Option<String>,
        /// How the trigger is read, in words.
        readout: String,
        live: Box<coincide_live::LiveConfig>,
    },
}

/// The physical sensor's calibration, artwork and backend.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PhysicalReport {
    pub trigger_height_mm: f64,
    pub d_mm: f64,
    /// The calibrated thresholds (V).
    pub v_on: f64,
    pub v_off: f64,
    /// The artwork's resolution (dpi).
    pub artwork_dpi: f64,
    /// The artwork file, where it is not the rendered target.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub artwork_file: Option<std::path::PathBuf>,
    pub ink: String,
    pub ink_reflectance: f64,
    pub paper_reflectance: f64,
    pub baseline_deg: f64,
    /// The detection window over the paper (mm): the heights at which it fires.
    pub window_mm: [f64; 2],
    /// The lowest face height at which white still reads white (mm).
    pub sensing_floor_mm: f64,
    pub backend: BackendReport,
    pub config: SensorConfig,
    /// SHA-256 of the raster the sensor saw (size, scale and grey levels).
    pub artwork_sha256: String,
}

impl SensorReport {
    /// The ideal sensor of `s`.
    pub fn ideal(s: &Settings) -> Self {
        SensorReport::Ideal {
            trigger_height_mm: s.engine.trigger_height_mm,
            d_mm: s.arm.l3_mm + s.engine.trigger_height_mm,
        }
    }

    /// `ideal`, `physical` or `live`.
    pub fn kind(&self) -> &'static str {
        match self {
            SensorReport::Ideal { .. } => "ideal",
            SensorReport::Physical(_) => "physical",
            SensorReport::Live { .. } => "live",
        }
    }

    /// The artwork hash, empty where the sensor sees no artwork.
    pub fn artwork_sha256(&self) -> &str {
        match self {
            SensorReport::Physical(p) => &p.artwork_sha256,
            _ => "",
        }
    }
}

/// Opens `backend`, writing to `notes` once where `auto` fell back to the CPU, and the
/// adapter with `verbose`.
pub fn open_backend(
    backend: Backend,
    verbose: bool,
    notes: &mut dyn Write,
) -> Result<FluxBackend, Error> {
    let (b, note) = FluxBackend::open(backend)?;
    if let Some(note) = note {
        let _ = writeln!(notes, "{note}");
    }
    if verbose {
        let _ = match (&b, b.adapter()) {
            (_, Some(a)) => writeln!(notes, "backend: gpu on {a}"),
            (FluxBackend::Reference, _) => {
                writeln!(notes, "backend: reference (the f64 integrator)")
            }
            _ => writeln!(notes, "backend: cpu (the edge-integral flux)"),
        };
    }
    Ok(b)
}

/// SHA-256 of `bytes`, in hex.
pub fn sha256_hex(bytes: &[u8]) -> String {
    use sha2::Digest;
    sha2::Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// SHA-256 of a raster: its size, scale and grey levels.
pub fn raster_sha256(raster: &Raster) -> String {
    let mut hashed = Vec::with_capacity(raster.grey.len() + 32);
    hashed.extend_from_slice(&raster.width.to_le_bytes());
    hashed.extend_from_slice(&raster.height.to_le_bytes());
    hashed.extend_from_slice(&raster.mm_per_px.to_le_bytes());
    hashed.extend_from_slice(&raster.grey);
    sha256_hex(&hashed)
}

/// A physical sensor ready for a stepped rig, with its description and the sensing
/// floor (mm) the engine must keep step 2 above.
#[derive(Debug)]
pub struct BuiltSensor {
    pub sensor: coincide_sim::PhysicalSensor,
    pub report: PhysicalReport,
    pub sensing_floor_mm: f64,
}

/// The configured sensor's trigger thresholds (V_on, V_off), calibrated as
/// [`physical_sensor`] calibrates them (to fire at the engine's trigger height over the
/// standard paper), without its artwork: what a live sensor board's bit is checked
/// against.
pub(crate) fn trigger_thresholds(spec: &PhysicalSpec, s: &Settings) -> Result<(f64, f64), Error> {
    let mut config = spec.sensor_config.clone().unwrap_or_default();
    let inks = spec.inks.clone().unwrap_or_default();
    config.calibration.trigger_height_mm = s.engine.trigger_height_mm;
    config.calibration.paper_reflectance = inks.get("paper")?;
    let sensor = Sensor::new(config)?;
    Ok((sensor.v_on(), sensor.v_off()))
}

/// The physical sensor of `spec` over `target`'s artwork (or the artwork file),
/// calibrated to fire at the engine's trigger height over the standard paper.
pub fn physical_sensor(
    spec: &PhysicalSpec,
    s: &Settings,
    target: &coincide_target::TargetDescriptor,
    verbose: bool,
    notes: &mut dyn Write,
) -> Result<BuiltSensor, Error> {
    let mut config = spec.sensor_config.clone().unwrap_or_default();
    let inks = spec.inks.clone().unwrap_or_default();
    let ink = match spec.ink_reflectance {
        Some(r) => r,
        None => inks.get(&spec.ink)?,
    };
    let standard = inks.get("paper")?;
    let paper = spec.paper_reflectance.unwrap_or(standard);
    config.calibration.trigger_height_mm = s.engine.trigger_height_mm;
    config.calibration.paper_reflectance = standard;
    let mut sensor = Sensor::new(config)?;
    if let Some(tilt) = spec.tilt_deg {
        let mut c = sensor.config().clone();
        c.optics.tilt_deg = tilt;
        c.electronics.v_on = Some(sensor.v_on());
        c.electronics.v_off = Some(sensor.v_off());
        sensor = Sensor::new(c)?;
    }
    let (raster, dpi) = match &spec.artwork {
        Some(f) => (Raster::read_png(&f.png, f.top_left_mm, f.dpi)?, f.dpi),
        None => (render(target, spec.dpi)?, spec.dpi),
    };
    let artwork_sha256 = raster_sha256(&raster);
    // The target is printed on a sheet larger than the arm's reach: paper beyond it too.
    let art = ArtworkSurface::new(raster, ink, paper, paper)?;
    let mut backend = open_backend(spec.backend, verbose, notes)?;
    let backend_report = BackendReport::of(&backend);
    // The near end of the detection window over the paper: below it white reads dark.
    let uniform = backend.prepare(Scene::Uniform(paper))?;
    let width = backend.batch_width();
    let window = sensor
        .window_over(&SensorPose::at_height(0.0), width, |p| {
            backend.flux(sensor.config(), &uniform, p)
        })?
        .ok_or(Error::SensorBlind {
            paper_reflectance: paper,
        })?;
    let floor = window.0 + SENSING_MARGIN_MM;
    let art = Arc::new(art);
    let scene = backend.prepare(Scene::Artwork(art.clone()))?;
    let mut backend_report = backend_report;
    backend_report.method = backend.method(sensor.config(), &scene);
    if backend.name() == "cpu" && !backend_report.method.starts_with("edge integrals") {
        let _ = writeln!(notes, "backend cpu: {}", backend_report.method);
    }
    let report = PhysicalReport {
        trigger_height_mm: s.engine.trigger_height_mm,
        d_mm: s.arm.l3_mm + s.engine.trigger_height_mm,
        v_on: sensor.v_on(),
        v_off: sensor.v_off(),
        artwork_dpi: dpi,
        artwork_file: spec.artwork.as_ref().map(|f| f.png.clone()),
        ink: spec.ink.clone(),
        ink_reflectance: ink,
        paper_reflectance: paper,
        baseline_deg: spec.baseline_deg,
        window_mm: [window.0, window.1],
        sensing_floor_mm: floor,
        backend: backend_report,
        config: sensor.config().clone(),
        artwork_sha256,
    };
    let sensor = coincide_sim::PhysicalSensor::with_scene(
        sensor,
        backend,
        art,
        scene,
        spec.baseline_deg.to_radians(),
    )?;
    Ok(BuiltSensor {
        sensor,
        report,
        sensing_floor_mm: floor,
    })
}
