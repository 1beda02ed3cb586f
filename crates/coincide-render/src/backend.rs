//! The flux backend a command runs on: the CPU reference or the GPU renderer.

use std::sync::Arc;

use coincide_artwork::ArtworkSurface;
use coincide_sensor::{flux_many, EdgeSurface, SensorConfig, SensorPose, Surface, Uniform};

use crate::{AdapterSummary, FluxRenderer, GpuArtwork, GpuContext, Print, RenderError};

/// `--backend cpu|gpu|auto`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BackendChoice {
    /// The CPU reference integrator (double precision, adaptive) on all cores.
    Cpu,
    /// The GPU renderer; fails when there is no adapter.
    Gpu,
    /// The GPU where an adapter exists, otherwise the CPU reference.
    Auto,
}

/// What a backend evaluates the sensor over.
#[derive(Debug, Clone)]
pub enum Scene {
    Uniform(f64),
    Edge(EdgeSurface),
    Artwork(Arc<ArtworkSurface>),
}

/// Heights a GPU refinement round evaluates in one dispatch.
const GPU_WIDTH: usize = 63;
/// Half the side of the texels that stand for the two half-planes of an edge (mm).
const EDGE_TEXEL_MM: f64 = 1000.0;

/// A scene made ready for a backend: on the GPU, its artwork uploaded once.
#[derive(Debug)]
pub struct PreparedScene {
    scene: Scene,
    gpu: Option<GpuScene>,
}

#[derive(Debug)]
struct GpuScene {
    artwork: GpuArtwork,
    print: Print,
    /// For an edge: the point on it and its normal's azimuth; poses are taken into the
    /// frame where the edge is the line x = 0 with the light side toward +x.
    edge_frame: Option<([f64; 2], f64)>,
}

impl PreparedScene {
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    fn surface(&self) -> CpuSurface<'_> {
        match &self.scene {
            Scene::Uniform(r) => CpuSurface::Uniform(Uniform(*r)),
            Scene::Edge(e) => CpuSurface::Edge(*e),
            Scene::Artwork(a) => CpuSurface::Artwork(a),
        }
    }
}

enum CpuSurface<'a> {
    Uniform(Uniform),
    Edge(EdgeSurface),
    Artwork(&'a ArtworkSurface),
}

impl CpuSurface<'_> {
    fn as_surface(&self) -> &(dyn Surface + Sync) {
        match self {
            CpuSurface::Uniform(u) => u,
            CpuSurface::Edge(e) => e,
            CpuSurface::Artwork(a) => *a,
        }
    }
}

/// The flux of many poses at once, on the backend chosen.
#[derive(Debug)]
pub enum FluxBackend {
    Cpu,
    Gpu(Box<FluxRenderer>),
}

impl FluxBackend {
    /// Opens the backend `choice` names. `auto` without an adapter falls back to the CPU
    /// reference; the second value is then the line to tell the user (once).
    pub fn open(choice: BackendChoice) -> Result<(Self, Option<String>), RenderError> {
        match choice {
            BackendChoice::Cpu => Ok((FluxBackend::Cpu, None)),
            BackendChoice::Gpu => Ok((Self::gpu()?, None)),
            BackendChoice::Auto => match Self::gpu() {
                Ok(b) => Ok((b, None)),
                Err(e) => Ok((
                    FluxBackend::Cpu,
                    Some(format!("--backend auto: using the CPU reference ({e})")),
                )),
            },
        }
    }

    fn gpu() -> Result<Self, RenderError> {
        Ok(FluxBackend::Gpu(Box::new(FluxRenderer::new(
            GpuContext::new()?,
        )?)))
    }

    /// `"cpu"` or `"gpu"`.
    pub fn name(&self) -> &'static str {
        match self {
            FluxBackend::Cpu => "cpu",
            FluxBackend::Gpu(_) => "gpu",
        }
    }

    /// The adapter in use, on the GPU.
    pub fn adapter(&self) -> Option<&AdapterSummary> {
        match self {
            FluxBackend::Cpu => None,
            FluxBackend::Gpu(r) => Some(&r.context().adapter),
        }
    }

    /// How many poses a search round should evaluate at once: one per core on the CPU,
    /// a dispatch's worth on the GPU.
    pub fn batch_width(&self) -> usize {
        match self {
            FluxBackend::Cpu => std::thread::available_parallelism().map_or(1, |n| n.get()),
            FluxBackend::Gpu(_) => GPU_WIDTH,
        }
    }

    /// Makes `scene` ready: on the GPU, uploads its artwork.
    pub fn prepare(&self, scene: Scene) -> Result<PreparedScene, RenderError> {
        let FluxBackend::Gpu(r) = self else {
            return Ok(PreparedScene { scene, gpu: None });
        };
        let gpu = match &scene {
            Scene::Uniform(rho) => GpuScene {
                artwork: r.blank()?,
                print: Print::uniform(*rho),
                edge_frame: None,
            },
            Scene::Edge(e) => GpuScene {
                // Two columns of huge texels: dark for x < 0, light for x ≥ 0, exactly
                // as the edge surface reads (light on the line itself).
                artwork: r.upload(
                    2,
                    2,
                    &[0, 255, 0, 255],
                    [-EDGE_TEXEL_MM, EDGE_TEXEL_MM],
                    EDGE_TEXEL_MM,
                )?,
                print: Print {
                    ink: e.dark,
                    paper: e.light,
                    outside: e.light,
                },
                edge_frame: Some((e.point, e.normal_deg.to_radians())),
            },
            Scene::Artwork(a) => GpuScene {
                artwork: r.upload(
                    a.raster.width,
                    a.raster.height,
                    &a.raster.grey,
                    a.raster.top_left_mm,
                    a.raster.mm_per_px,
                )?,
                print: Print {
                    ink: a.ink,
                    paper: a.paper,
                    outside: a.outside,
                },
                edge_frame: None,
            },
        };
        Ok(PreparedScene {
            scene,
            gpu: Some(gpu),
        })
    }

    /// The flux (W) at every pose over `scene`, in order.
    pub fn flux(
        &mut self,
        config: &SensorConfig,
        scene: &PreparedScene,
        poses: &[SensorPose],
    ) -> Result<Vec<f64>, RenderError> {
        match (self, &scene.gpu) {
            (FluxBackend::Gpu(r), Some(g)) => match g.edge_frame {
                None => r.flux(config, &g.artwork, g.print, poses),
                Some((point, normal)) => {
                    let (s, c) = normal.sin_cos();
                    let moved: Vec<SensorPose> = poses
                        .iter()
                        .map(|p| {
                            let (dx, dy) = (p.xy_mm[0] - point[0], p.xy_mm[1] - point[1]);
                            SensorPose {
                                xy_mm: [c * dx + s * dy, -s * dx + c * dy],
                                height_mm: p.height_mm,
                                baseline_rad: p.baseline_rad - normal,
                            }
                        })
                        .collect();
                    r.flux(config, &g.artwork, g.print, &moved)
                }
            },
            (FluxBackend::Gpu(_), None) => Err(RenderError::Gpu {
                during: "a batch".into(),
                message: "the scene was prepared for another backend".into(),
            }),
            (FluxBackend::Cpu, _) => Ok(flux_many(config, poses, scene.surface().as_surface())),
        }
    }
}
