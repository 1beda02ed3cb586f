//! The physical sensor over a scene, made ready once, for the flux at any number of
//! poses: what a caller that brings its own poses needs (the Python package's
//! `Sensor.flux`). The backend, the kernel tables and the artwork's outline are built
//! when it is made; each call then costs only the flux.

use std::sync::Arc;

use coincide_artwork::{ArtworkSurface, Inks, Raster};
use coincide_render::{FluxBackend, PreparedScene, Scene};
use coincide_sensor::{Sensor, SensorConfig, SensorPose};

use crate::sensor::BackendReport;
use crate::spec::{ArtworkFile, Backend};
use crate::Error;

/// The print a [`SensorOver`] looks at.
#[derive(Debug, Clone, PartialEq)]
pub enum Print {
    /// One reflectance everywhere, in [0, 1].
    Uniform(f64),
    /// Artwork (`None`: the built-in target rendered at
    /// [`crate::sensor_study::SCAN_TARGET_DPI`]), grey 0 printed in `ink`, grey 255 the
    /// `paper`, the work surface beyond it of reflectance `surface` (`None`: the paper's).
    Artwork {
        artwork: Option<ArtworkFile>,
        inks: Option<Inks>,
        ink: String,
        paper: String,
        surface: Option<f64>,
    },
}

impl Default for Print {
    /// The built-in target in carbon black on the default paper, the surface the paper.
    fn default() -> Self {
        Print::Artwork {
            artwork: None,
            inks: None,
            ink: "carbon-black".into(),
            paper: "paper".into(),
            surface: None,
        }
    }
}

/// A calibrated sensor over a prepared scene on one backend.
#[derive(Debug)]
pub struct SensorOver {
    sensor: Sensor,
    backend: FluxBackend,
    scene: PreparedScene,
}

impl SensorOver {
    /// `config` (`None`: the reference sensor), calibrated as every run calibrates it,
    /// over `print`, on `backend`. Notes on the backend chosen go to `notes`.
    pub fn new(
        config: Option<&SensorConfig>,
        print: &Print,
        backend: Backend,
        notes: &mut dyn std::io::Write,
    ) -> Result<Self, Error> {
        let sensor = crate::sensor_study::sensor(config)?;
        let scene = match print {
            Print::Uniform(r) => {
                coincide_artwork::check_reflectance("reflectance", *r)?;
                Scene::Uniform(*r)
            }
            Print::Artwork {
                artwork,
                inks,
                ink,
                paper,
                surface,
            } => {
                let inks = inks.clone().unwrap_or_default();
                let get = |option: &str, name: &str| {
                    inks.get(name)
                        .map_err(|e| Error::out_of_range(option, name, e.to_string()))
                };
                let (ink, paper) = (get("ink", ink)?, get("paper", paper)?);
                let surface = surface.unwrap_or(paper);
                coincide_artwork::check_reflectance("surface", surface)?;
                let raster = match artwork {
                    Some(f) => Raster::read_png(&f.png, f.top_left_mm, f.dpi)?,
                    None => coincide_artwork::render(
                        &coincide_target::TargetDescriptor::teachmover_t(),
                        crate::sensor_study::SCAN_TARGET_DPI,
                    )?,
                };
                Scene::Artwork(Arc::new(ArtworkSurface::new(raster, ink, paper, surface)?))
            }
        };
        let backend = crate::sensor::open_backend(backend, false, notes)?;
        let scene = backend.prepare(scene)?;
        Ok(Self {
            sensor,
            backend,
            scene,
        })
    }

    /// The flux (W) at every pose, in order. Poses are checked first: finite, the face
    /// above the surface.
    pub fn flux(&mut self, poses: &[SensorPose]) -> Result<Vec<f64>, Error> {
        if let Some((i, p)) = poses.iter().enumerate().find(|(_, p)| {
            !(p.xy_mm.iter().all(|v| v.is_finite())
                && p.height_mm.is_finite()
                && p.height_mm > 0.0
                && p.baseline_rad.is_finite())
        }) {
            return Err(Error::out_of_range(
                format!("poses[{i}]"),
                format!(
                    "x {} y {} h {} azimuth {}",
                    p.xy_mm[0],
                    p.xy_mm[1],
                    p.height_mm,
                    p.baseline_rad.to_degrees()
                ),
                "a pose is finite, with the face above the surface (h > 0 mm)",
            ));
        }
        Ok(self
            .backend
            .flux(self.sensor.config(), &self.scene, poses)?)
    }

    /// The noiseless signal (V) of a flux (W).
    pub fn signal_v(&self, flux_w: f64) -> f64 {
        self.sensor.signal_v(flux_w)
    }

    /// The calibrated thresholds (V): on, off.
    pub fn thresholds_v(&self) -> [f64; 2] {
        [self.sensor.v_on(), self.sensor.v_off()]
    }

    /// The backend as reports name it.
    pub fn backend(&self) -> BackendReport {
        BackendReport::of(&self.backend)
    }
}

/// `n` poses near the built-in target's outline (rendered at
/// [`crate::sensor_study::SCAN_TARGET_DPI`]): the poses the `backends` bench times the
/// flux at ([`coincide_sensor::poses_near_the_outline`]).
pub fn poses_near_the_target(n: usize) -> Result<Vec<SensorPose>, Error> {
    let raster = coincide_artwork::render(
        &coincide_target::TargetDescriptor::teachmover_t(),
        crate::sensor_study::SCAN_TARGET_DPI,
    )?;
    Ok(coincide_sensor::poses_near_the_outline(
        &raster.ink_outline(),
        n,
    ))
}
