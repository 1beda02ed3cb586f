//! The flux backend a command runs on: the CPU reference, the fast CPU method, or the
//! GPU (the edge-integral method where the fast method holds, the cell renderer
//! elsewhere).

use std::sync::{Arc, Mutex};

use coincide_artwork::{ArtworkSurface, SummedArtwork};
use coincide_sensor::{
    flux_many, EdgeSurface, FastFlux, InkOutline, PreparedInk, SensorConfig, SensorPose, Surface,
    Uniform,
};

use crate::edge::{EdgeScene, GpuInk};
use crate::fast_cpu::KEPT_CONFIGURATIONS;
pub use crate::fast_cpu::{FastCpu, FAST_HEIGHTS_MM};
use crate::{
    AdapterSummary, FluxRenderer, GpuArtwork, GpuContext, LockstepClient, Print, RenderError,
};

/// The physical sensor's flux backend (`--backend reference|cpu|gpu|auto`): the one
/// enum the renderer opens, runs specify and reports name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum Backend {
    /// The reference integrator (f64, adaptive, all cores): accuracy first, slow.
    Reference,
    /// The fast method on the CPU: edge integrals of kernels tabulated per height over
    /// the ink's outline (f64), within 0.1 % of the reference's peak flux typically; the
    /// reference where it does not hold (a specular lobe); the cell method over greyscale
    /// artwork.
    Cpu,
    /// The wgpu renderer (lavapipe where there is no GPU): the same edge integrals in f32,
    /// the cell method over greyscale or specular print; within 0.5 % of the reference's
    /// peak flux. Fails when there is no adapter.
    Gpu,
    /// The fastest available: today `cpu` (faster per pose than the renderer on lavapipe,
    /// and in the engine's batches of a few hundred poses on a GPU).
    Auto,
}

/// Poses at or above which the fast method spreads a batch over the cores.
const PARALLEL_BATCH: usize = 1024;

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

/// A scene made ready for a backend: on the GPU, its artwork uploaded once; for the
/// fast CPU method, its ink outline traced once.
#[derive(Debug)]
pub struct PreparedScene {
    scene: Scene,
    gpu: Option<GpuScene>,
    cpu: Option<Arc<CpuScene>>,
    /// Its index in a [`crate::Lockstep`] backend's scenes.
    lockstep: Option<usize>,
}

/// A scene as the fast CPU method sees it.
#[derive(Debug)]
enum CpuScene {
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

#[derive(Debug)]
struct GpuScene {
    artwork: GpuArtwork,
    print: Print,
    /// For an edge: the point on it and its normal's azimuth; poses are taken into the
    /// frame where the edge is the line x = 0 with the light side toward +x.
    edge_frame: Option<([f64; 2], f64)>,
    /// The scene as the fast method sees it: the edge-integral method where it holds,
    /// the cells where it says the reference (why).
    fast: CpuScene,
    /// The print's ink on the device, per prepared outline (per sensor's tables).
    inks: Mutex<Vec<(Arc<PreparedInk>, GpuInk)>>,
}

impl PreparedScene {
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// A copy for another thread, sharing the traced outline; `None` on the GPU (the
    /// artwork lives on its device).
    pub fn try_clone(&self) -> Option<Self> {
        self.gpu.is_none().then(|| Self {
            scene: self.scene.clone(),
            gpu: None,
            cpu: self.cpu.clone(),
            lockstep: self.lockstep,
        })
    }

    /// Scene `index` of a [`crate::Lockstep`] backend (`scene` as it was prepared).
    pub fn in_lockstep(index: usize, scene: Scene) -> Self {
        Self {
            scene,
            gpu: None,
            cpu: None,
            lockstep: Some(index),
        }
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
    Reference,
    Cpu(FastCpu),
    Gpu(Box<FluxRenderer>),
    /// A handle on a backend shared by a study's threads in lockstep.
    Lockstep(LockstepClient),
}

impl FluxBackend {
    /// Opens the backend `choice` names; the second value is a line to tell the user
    /// (once) about the choice `auto` made.
    pub fn open(choice: Backend) -> Result<(Self, Option<String>), RenderError> {
        match choice {
            Backend::Reference => Ok((FluxBackend::Reference, None)),
            Backend::Cpu => Ok((FluxBackend::Cpu(FastCpu::default()), None)),
            Backend::Gpu => Ok((Self::gpu()?, None)),
            Backend::Auto => Ok((
                FluxBackend::Cpu(FastCpu::default()),
                Some("--backend auto: cpu (the edge-integral flux on the CPU)".into()),
            )),
        }
    }

    fn gpu() -> Result<Self, RenderError> {
        Ok(FluxBackend::Gpu(Box::new(FluxRenderer::new(
            GpuContext::new()?,
        )?)))
    }

    /// A copy for another thread (the fast method's tables shared); `None` on the GPU.
    pub fn try_clone(&self) -> Option<Self> {
        match self {
            FluxBackend::Reference => Some(FluxBackend::Reference),
            FluxBackend::Cpu(fast) => Some(FluxBackend::Cpu(fast.clone())),
            FluxBackend::Gpu(_) | FluxBackend::Lockstep(_) => None,
        }
    }

    /// `"reference"`, `"cpu"` or `"gpu"`.
    pub fn name(&self) -> &'static str {
        match self {
            FluxBackend::Reference => "reference",
            FluxBackend::Cpu(_) => "cpu",
            FluxBackend::Gpu(_) => "gpu",
            FluxBackend::Lockstep(c) => c.name,
        }
    }

    /// The adapter in use, on the GPU.
    pub fn adapter(&self) -> Option<&AdapterSummary> {
        match self {
            FluxBackend::Reference | FluxBackend::Cpu(_) => None,
            FluxBackend::Gpu(r) => Some(&r.context().adapter),
            FluxBackend::Lockstep(c) => c.adapter.as_ref(),
        }
    }

    /// How many poses a search round should evaluate at once: one per core for the
    /// reference, a dispatch's worth on the GPU, a few dozen for the fast method.
    pub fn batch_width(&self) -> usize {
        match self {
            FluxBackend::Reference => std::thread::available_parallelism().map_or(1, |n| n.get()),
            FluxBackend::Cpu(_) => 32,
            FluxBackend::Gpu(_) | FluxBackend::Lockstep(_) => GPU_WIDTH,
        }
    }

    /// Makes `scene` ready: on the GPU, uploads its artwork; for the fast CPU method,
    /// traces its ink outline (or, for greyscale artwork, sums it for the cell method).
    pub fn prepare(&self, scene: Scene) -> Result<PreparedScene, RenderError> {
        if let FluxBackend::Cpu(_) = self {
            let cpu = Some(Arc::new(CpuScene::of(&scene)));
            return Ok(PreparedScene {
                scene,
                gpu: None,
                cpu,
                lockstep: None,
            });
        }
        let FluxBackend::Gpu(r) = self else {
            if let FluxBackend::Lockstep(_) = self {
                return Err(RenderError::Gpu {
                    during: "preparing a scene".into(),
                    message: "a lockstep backend takes its scenes when it is made".into(),
                });
            }
            return Ok(PreparedScene {
                scene,
                gpu: None,
                cpu: None,
                lockstep: None,
            });
        };
        let fast = CpuScene::of(&scene);
        let inks = Mutex::new(Vec::new());
        let gpu = match &scene {
            Scene::Uniform(rho) => GpuScene {
                artwork: r.blank()?,
                print: Print::uniform(*rho),
                edge_frame: None,
                fast,
                inks,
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
                fast,
                inks,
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
                fast,
                inks,
            },
        };
        Ok(PreparedScene {
            scene,
            gpu: Some(gpu),
            cpu: None,
            lockstep: None,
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
            (FluxBackend::Gpu(r), Some(g)) => {
                if let Some(flux) = g.edge_flux(r, config, scene, poses)? {
                    return Ok(flux);
                }
                g.cell_flux(r, config, poses)
            }
            (FluxBackend::Gpu(_), None) => Err(RenderError::Gpu {
                during: "a batch".into(),
                message: "the scene was prepared for another backend".into(),
            }),
            (FluxBackend::Cpu(fast), _) => {
                let Some(cpu) = scene.cpu.as_deref() else {
                    return Err(RenderError::Gpu {
                        during: "a batch".into(),
                        message: "the scene was prepared for another backend".into(),
                    });
                };
                let Some(tables) = fast.tables(config) else {
                    return Ok(flux_many(config, poses, scene.surface().as_surface()));
                };
                Ok(cpu.flux(config, &tables, poses, scene.surface().as_surface()))
            }
            (FluxBackend::Reference, _) => {
                Ok(flux_many(config, poses, scene.surface().as_surface()))
            }
            (FluxBackend::Lockstep(c), _) => match scene.lockstep {
                Some(index) => c.flux(index, config, poses),
                None => Err(RenderError::Gpu {
                    during: "a batch".into(),
                    message: "the scene was prepared for another backend".into(),
                }),
            },
        }
    }

    /// How this backend evaluates `scene` for `config`, in words (for reports).
    pub fn method(&mut self, config: &SensorConfig, scene: &PreparedScene) -> String {
        match self {
            FluxBackend::Reference => "the reference integrator (f64, adaptive)".into(),
            FluxBackend::Gpu(r) => {
                let cells = |why: &str| format!("the wgpu renderer (f32 cells: {why})");
                match scene.gpu.as_ref().map(|g| &g.fast) {
                    None => "the wgpu renderer (f32 cells)".into(),
                    Some(CpuScene::Cells(_)) => {
                        cells("the artwork is not two-toned print on its paper")
                    }
                    Some(_) => match r.edge_method() {
                        Err(e) => cells(&e.to_string()),
                        Ok((_, edge)) => match edge.tables(config) {
                            Some(_) => {
                                "edge integrals of tabulated kernels (f32, on the GPU)".into()
                            }
                            None => cells(
                                &FastFlux::new(config, FAST_HEIGHTS_MM.0, FAST_HEIGHTS_MM.1)
                                    .err()
                                    .map_or_else(String::new, |e| e.to_string()),
                            ),
                        },
                    },
                }
            }
            FluxBackend::Lockstep(c) => c.method(config, scene.lockstep.unwrap_or(usize::MAX)),
            FluxBackend::Cpu(fast) => match (scene.cpu.as_deref(), fast.tables(config)) {
                (_, None) => format!(
                    "the reference integrator ({})",
                    FastFlux::new(config, FAST_HEIGHTS_MM.0, FAST_HEIGHTS_MM.1)
                        .err()
                        .map_or_else(String::new, |e| e.to_string())
                ),
                (Some(CpuScene::Cells(_)), _) => {
                    "the cell method over the artwork's summed-area table (it is not two-toned print on its paper)".into()
                }
                _ => "edge integrals of tabulated kernels (f64)".into(),
            },
        }
    }
}

impl GpuScene {
    /// The cell renderer's flux (an edge's poses moved into its frame).
    fn cell_flux(
        &self,
        r: &mut FluxRenderer,
        config: &SensorConfig,
        poses: &[SensorPose],
    ) -> Result<Vec<f64>, RenderError> {
        match self.edge_frame {
            None => r.flux(config, &self.artwork, self.print, poses),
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
                r.flux(config, &self.artwork, self.print, &moved)
            }
        }
    }

    /// The edge-integral method's flux, the reference beyond its tables' heights;
    /// `None` where the method does not hold (the cells answer).
    fn edge_flux(
        &self,
        r: &mut FluxRenderer,
        config: &SensorConfig,
        scene: &PreparedScene,
        poses: &[SensorPose],
    ) -> Result<Option<Vec<f64>>, RenderError> {
        if let CpuScene::Cells(_) = self.fast {
            return Ok(None);
        }
        let (ctx, edge) = r.edge_method()?;
        let Some(tables) = edge.tables(config) else {
            return Ok(None);
        };
        let got = match (&self.fast, &scene.scene) {
            (CpuScene::Uniform(rho), _) => {
                edge.flux(ctx, &tables, EdgeScene::Uniform(*rho), poses)?
            }
            (CpuScene::Edge { .. }, Scene::Edge(e)) => {
                edge.flux(ctx, &tables, EdgeScene::Edge(*e), poses)?
            }
            (CpuScene::Print { ink, paper, .. }, _) => {
                let Some(prepared) = self.fast.prepared(&tables) else {
                    return Ok(None);
                };
                let mut inks = self.inks.lock().unwrap_or_else(|e| e.into_inner());
                let i = match inks.iter().position(|(p, _)| Arc::ptr_eq(p, &prepared)) {
                    Some(i) => i,
                    None => {
                        if inks.len() == KEPT_CONFIGURATIONS {
                            inks.remove(0);
                        }
                        inks.push((prepared.clone(), GpuInk::default()));
                        inks.len() - 1
                    }
                };
                let print = EdgeScene::Print {
                    ink: &prepared,
                    gpu: &mut inks[i].1,
                    rho_ink: *ink,
                    rho_paper: *paper,
                };
                edge.flux(ctx, &tables, print, poses)?
            }
            _ => return Ok(None),
        };
        // Beyond the tables' heights: the reference, in one batch.
        let beyond: Vec<SensorPose> = poses
            .iter()
            .zip(&got)
            .filter(|(_, o)| o.is_none())
            .map(|(p, _)| *p)
            .collect();
        let mut rest = flux_many(config, &beyond, scene.surface().as_surface()).into_iter();
        Ok(Some(
            got.into_iter()
                .map(|o| o.unwrap_or_else(|| rest.next().unwrap_or(0.0)))
                .collect(),
        ))
    }
}

impl CpuScene {
    fn of(scene: &Scene) -> Self {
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
    fn prepared(&self, tables: &Arc<FastFlux>) -> Option<Arc<PreparedInk>> {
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
    fn flux(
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
