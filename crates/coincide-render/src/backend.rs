//! The flux backend a command runs on: the CPU reference, the fast CPU method, or the
//! GPU (the edge-integral method where the fast method holds, the cell renderer
//! elsewhere; only with the `gpu` feature).

use std::sync::Arc;

use coincide_sensor::{flux_many, FastFlux, SensorConfig, SensorPose};

pub use crate::fast_cpu::{FastCpu, FAST_HEIGHTS_MM};
#[cfg(feature = "gpu")]
use crate::gpu_scene::GpuScene;
pub use crate::scene::Scene;
use crate::scene::{CpuScene, CpuSurface};
#[cfg(feature = "gpu")]
use crate::FluxRenderer;
use crate::{AdapterSummary, LockstepClient, RenderError};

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
    /// peak flux. Fails when there is no adapter, or when coincide was built without
    /// its `gpu` feature.
    Gpu,
    /// The fastest available: today `cpu` (faster per pose than the renderer on lavapipe,
    /// and in the engine's batches of a few hundred poses on a GPU).
    Auto,
}

impl Backend {
    /// Every backend, in the order `--backend` lists them.
    pub const ALL: [Self; 4] = [Self::Reference, Self::Cpu, Self::Gpu, Self::Auto];

    /// The name `--backend`, the TOML and JSON files give it.
    pub fn name(self) -> &'static str {
        match self {
            Self::Reference => "reference",
            Self::Cpu => "cpu",
            Self::Gpu => "gpu",
            Self::Auto => "auto",
        }
    }
}

impl std::str::FromStr for Backend {
    type Err = String;

    /// A backend by its name; the error says which names there are.
    fn from_str(name: &str) -> Result<Self, String> {
        Self::ALL
            .into_iter()
            .find(|b| b.name() == name)
            .ok_or_else(|| format!("backend '{name}': give reference, cpu, gpu or auto"))
    }
}

/// Heights a GPU refinement round evaluates in one dispatch.
const GPU_WIDTH: usize = 63;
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

/// Without the `gpu` feature no scene is on a GPU.
#[cfg(not(feature = "gpu"))]
#[derive(Debug)]
enum GpuScene {}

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
        self.scene.surface()
    }
}

/// The flux of many poses at once, on the backend chosen.
#[derive(Debug)]
pub enum FluxBackend {
    Reference,
    Cpu(FastCpu),
    #[cfg(feature = "gpu")]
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
            #[cfg(feature = "gpu")]
            Backend::Gpu => Ok((
                FluxBackend::Gpu(Box::new(FluxRenderer::new(crate::GpuContext::new()?)?)),
                None,
            )),
            #[cfg(not(feature = "gpu"))]
            Backend::Gpu => Err(RenderError::NotBuilt {
                backend: "gpu",
                feature: "gpu",
            }),
            Backend::Auto => Ok((
                FluxBackend::Cpu(FastCpu::default()),
                Some("--backend auto: cpu (the edge-integral flux on the CPU)".into()),
            )),
        }
    }

    /// A copy for another thread (the fast method's tables shared); `None` on the GPU.
    pub fn try_clone(&self) -> Option<Self> {
        match self {
            FluxBackend::Reference => Some(FluxBackend::Reference),
            FluxBackend::Cpu(fast) => Some(FluxBackend::Cpu(fast.clone())),
            #[cfg(feature = "gpu")]
            FluxBackend::Gpu(_) => None,
            FluxBackend::Lockstep(_) => None,
        }
    }

    /// `"reference"`, `"cpu"` or `"gpu"`.
    pub fn name(&self) -> &'static str {
        match self {
            FluxBackend::Reference => "reference",
            FluxBackend::Cpu(_) => "cpu",
            #[cfg(feature = "gpu")]
            FluxBackend::Gpu(_) => "gpu",
            FluxBackend::Lockstep(c) => c.name,
        }
    }

    /// Whether this is the GPU itself (not a lockstep handle on it): the backend many
    /// threads share in lockstep.
    pub fn is_gpu(&self) -> bool {
        #[cfg(feature = "gpu")]
        if let FluxBackend::Gpu(_) = self {
            return true;
        }
        false
    }

    /// The adapter in use, on the GPU.
    pub fn adapter(&self) -> Option<&AdapterSummary> {
        match self {
            FluxBackend::Reference | FluxBackend::Cpu(_) => None,
            #[cfg(feature = "gpu")]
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
            #[cfg(feature = "gpu")]
            FluxBackend::Gpu(_) => GPU_WIDTH,
            FluxBackend::Lockstep(_) => GPU_WIDTH,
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
        match self {
            #[cfg(feature = "gpu")]
            FluxBackend::Gpu(r) => Ok(PreparedScene {
                gpu: Some(GpuScene::prepare(r, &scene)?),
                scene,
                cpu: None,
                lockstep: None,
            }),
            FluxBackend::Lockstep(_) => Err(RenderError::Gpu {
                during: "preparing a scene".into(),
                message: "a lockstep backend takes its scenes when it is made".into(),
            }),
            _ => Ok(PreparedScene {
                scene,
                gpu: None,
                cpu: None,
                lockstep: None,
            }),
        }
    }

    /// The flux (W) at every pose over `scene`, in order.
    pub fn flux(
        &mut self,
        config: &SensorConfig,
        scene: &PreparedScene,
        poses: &[SensorPose],
    ) -> Result<Vec<f64>, RenderError> {
        match (self, &scene.gpu) {
            #[cfg(feature = "gpu")]
            (FluxBackend::Gpu(r), Some(g)) => g.flux(r, config, &scene.scene, poses),
            #[cfg(feature = "gpu")]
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
            #[cfg(feature = "gpu")]
            FluxBackend::Gpu(r) => GpuScene::method(r, config, scene.gpu.as_ref()),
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

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn backends_read_back_from_their_names_as_in_json() {
        for b in Backend::ALL {
            assert_eq!(b.name().parse::<Backend>(), Ok(b));
            assert_eq!(
                serde_json::to_string(&b).ok(),
                Some(format!("\"{}\"", b.name()))
            );
        }
        let e = "fast".parse::<Backend>().unwrap_err();
        assert_eq!(e, "backend 'fast': give reference, cpu, gpu or auto");
    }

    /// The fast method against the reference integrator over uniform paper and across
    /// an edge, within 0.1 % of the peak flux (the bound the fast method is built to).
    #[test]
    fn the_fast_method_agrees_with_the_reference() {
        let config = SensorConfig::default();
        let poses: Vec<SensorPose> = [3.0, 6.0, 8.0, 12.0, 20.0]
            .iter()
            .flat_map(|h| {
                [-2.0, 0.0, 1.5].map(|x| SensorPose {
                    xy_mm: [x, 0.3],
                    ..SensorPose::at_height(*h)
                })
            })
            .collect();
        let edge = coincide_sensor::EdgeSurface {
            point: [0.0, 0.0],
            normal_deg: 30.0,
            dark: 0.05,
            light: 0.85,
        };
        for scene in [Scene::Uniform(0.85), Scene::Edge(edge)] {
            let flux = |choice: Backend| {
                let (mut b, _) = FluxBackend::open(choice).unwrap();
                let prepared = b.prepare(scene.clone()).unwrap();
                b.flux(&config, &prepared, &poses).unwrap()
            };
            let (fast, reference) = (flux(Backend::Cpu), flux(Backend::Reference));
            let peak = reference.iter().cloned().fold(0.0, f64::max);
            assert!(peak > 0.0);
            for (f, r) in fast.iter().zip(&reference) {
                assert!((f - r).abs() <= 1e-3 * peak, "{scene:?}: {f} vs {r}");
            }
        }
    }

    /// Without the `gpu` feature, `--backend gpu` is refused by name and says how to get
    /// it; `auto` is the CPU's.
    #[cfg(not(feature = "gpu"))]
    #[test]
    fn without_the_gpu_feature_the_gpu_backend_is_refused_by_name() {
        let e = FluxBackend::open(Backend::Gpu).unwrap_err();
        assert!(matches!(e, RenderError::NotBuilt { feature: "gpu", .. }));
        assert!(e.to_string().contains("--features gpu"), "{e}");
        assert_eq!(FluxBackend::open(Backend::Auto).unwrap().0.name(), "cpu");
    }
}
