//! What a backend evaluates the sensor over, and the scene as the fast CPU method
//! sees it: a uniform plane, the dark half-plane of an edge, two-toned print traced to
//! its ink's outline, or greyscale artwork for the cell method.

use std::sync::{Arc, Mutex};

use coincide_artwork::{ArtworkSurface, SummedArtwork};
use coincide_sensor::{
    flux_many, EdgeSurface, FastFlux, InkOutline, PreparedInk, SensorConfig, SensorPose, Surface,
    Uniform,
};

use crate::fast_cpu::KEPT_CONFIGURATIONS;

/// What a backend evaluates the sensor over.
#[derive(Debug, Clone)]
pub enum Scene {
    Uniform(f64),
    Edge(EdgeSurface),
    Artwork(Arc<ArtworkSurface>),
}

/// Poses at or above which the fast method spreads a batch over the cores.
const PARALLEL_BATCH: usize = 1024;

/// A scene as the fast CPU method sees it.
#[derive(Debug)]
pub(crate) enum CpuScene {
    Uniform(f64),
    /// The dark half-plane of an edge, as one large square (unprepared).
    Edge {
        dark_side: InkOutline,
        dark: f64,
        light: f64,
    },
    /// Greyscale artwork (not two-toned): the cell method over its summed-area table.
    Cells(SummedArtwork),
    /// Two-toned artwork: its outline, and the outline prepared per sensor's tables.
    Print {
        outline: InkOutline,
        ink: f64,
        paper: f64,
        prepared: Mutex<Vec<(Arc<FastFlux>, Arc<PreparedInk>)>>,
    },
}

/// Half the side of the square that stands for an edge's dark half-plane (mm).
const HALF_PLANE_MM: f64 = 1.0e4;

pub(crate) enum CpuSurface<'a> {
    Uniform(Uniform),
    Edge(EdgeSurface),
    Artwork(&'a ArtworkSurface),
}

impl CpuSurface<'_> {
    pub(crate) fn as_surface(&self) -> &(dyn Surface + Sync) {
        match self {
            CpuSurface::Uniform(u) => u,
            CpuSurface::Edge(e) => e,
            CpuSurface::Artwork(a) => *a,
        }
    }
}

impl CpuScene {
    pub(crate) fn of(scene: &Scene) -> Self {
        match scene {
            Scene::Uniform(rho) => CpuScene::Uniform(*rho),
            Scene::Edge(e) => {
                // The dark side x < 0 of the edge's frame, counter-clockwise in the world.
                let (s, c) = e.normal_deg.to_radians().sin_cos();
                let at = |x: f64, y: f64| [e.point[0] + c * x - s * y, e.point[1] + s * x + c * y];
                let l = HALF_PLANE_MM;
                CpuScene::Edge {
                    dark_side: InkOutline {
                        loops: vec![vec![
                            at(-2.0 * l, -l),
                            at(0.0, -l),
                            at(0.0, l),
                            at(-2.0 * l, l),
                        ]],
                    },
                    dark: e.dark,
                    light: e.light,
                }
            }
            Scene::Artwork(a) => {
                // Two-toned print on a sheet that reaches beyond it: edge integrals; any
                // other artwork: the cell method.
                if a.outside != a.paper || !a.raster.is_two_toned() {
                    CpuScene::Cells(SummedArtwork::new(a))
                } else {
                    CpuScene::Print {
                        outline: a.raster.ink_outline(),
                        ink: a.ink,
                        paper: a.paper,
                        prepared: Mutex::new(Vec::new()),
                    }
                }
            }
        }
    }

    /// The outline prepared for `tables` (made once per tables).
    pub(crate) fn prepared(&self, tables: &Arc<FastFlux>) -> Option<Arc<PreparedInk>> {
        let CpuScene::Print {
            outline, prepared, ..
        } = self
        else {
            return None;
        };
        let mut kept = prepared.lock().unwrap_or_else(|e| e.into_inner());
        if let Some((_, p)) = kept.iter().find(|(t, _)| Arc::ptr_eq(t, tables)) {
            return Some(p.clone());
        }
        let p = Arc::new(tables.prepare(outline));
        if kept.len() == KEPT_CONFIGURATIONS {
            kept.remove(0);
        }
        kept.push((tables.clone(), p.clone()));
        Some(p)
    }

    /// The flux at every pose: the fast method within its tables' heights, the
    /// reference (over `surface`, the same scene) beyond them; big batches on all cores.
    pub(crate) fn flux(
        &self,
        config: &SensorConfig,
        tables: &Arc<FastFlux>,
        poses: &[SensorPose],
        surface: &(dyn Surface + Sync),
    ) -> Vec<f64> {
        let prepared = self.prepared(tables);
        let one = |p: &SensorPose| -> Option<f64> {
            match self {
                CpuScene::Uniform(rho) => Some(tables.uniform_w(p.height_mm)? * rho),
                CpuScene::Edge {
                    dark_side,
                    dark,
                    light,
                } => {
                    let f = tables.ink_fraction_of(p, dark_side)?;
                    Some(tables.uniform_w(p.height_mm)? * (light + (dark - light) * f))
                }
                CpuScene::Print { ink, paper, .. } => {
                    tables.flux_w(p, prepared.as_deref()?, *ink, *paper)
                }
                CpuScene::Cells(summed) => tables.flux_over_cells(p, summed),
            }
        };
        let mut out: Vec<Option<f64>> = vec![None; poses.len()];
        let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
        if poses.len() >= PARALLEL_BATCH && threads > 1 {
            let chunk = poses.len().div_ceil(threads);
            std::thread::scope(|scope| {
                for (o, p) in out.chunks_mut(chunk).zip(poses.chunks(chunk)) {
                    let one = &one;
                    scope.spawn(move || {
                        for (o, p) in o.iter_mut().zip(p) {
                            *o = one(p);
                        }
                    });
                }
            });
        } else {
            for (o, p) in out.iter_mut().zip(poses) {
                *o = one(p);
            }
        }
        // Beyond the tables' heights: the reference, in one batch.
        let beyond: Vec<SensorPose> = poses
            .iter()
            .zip(&out)
            .filter(|(_, o)| o.is_none())
            .map(|(p, _)| *p)
            .collect();
        let mut rest = flux_many(config, &beyond, surface).into_iter();
        out.into_iter()
            .map(|o| o.unwrap_or_else(|| rest.next().unwrap_or(0.0)))
            .collect()
    }
}

impl Scene {
    /// The scene as the CPU reference reads it.
    pub(crate) fn surface(&self) -> CpuSurface<'_> {
        match self {
            Scene::Uniform(r) => CpuSurface::Uniform(Uniform(*r)),
            Scene::Edge(e) => CpuSurface::Edge(*e),
            Scene::Artwork(a) => CpuSurface::Artwork(a),
        }
    }
}
