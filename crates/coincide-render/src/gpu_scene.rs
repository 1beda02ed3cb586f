//! A scene on the GPU (the `gpu` feature): its artwork uploaded to the renderer's
//! device, and the choice between the edge-integral shader and the cell renderer.

use std::sync::{Arc, Mutex};

use coincide_sensor::{flux_many, FastFlux, PreparedInk, SensorConfig, SensorPose};

use crate::edge::{EdgeScene, GpuInk};
use crate::fast_cpu::{FAST_HEIGHTS_MM, KEPT_CONFIGURATIONS};
use crate::renderer::{FluxRenderer, GpuArtwork, Print};
use crate::scene::{CpuScene, Scene};
use crate::RenderError;

/// Half the side of the texels that stand for the two half-planes of an edge (mm).
const EDGE_TEXEL_MM: f64 = 1000.0;

#[derive(Debug)]
pub(crate) struct GpuScene {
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

impl GpuScene {
    /// `scene` on the renderer's device: its artwork uploaded once.
    pub(crate) fn prepare(r: &FluxRenderer, scene: &Scene) -> Result<Self, RenderError> {
        let fast = CpuScene::of(scene);
        let inks = Mutex::new(Vec::new());
        Ok(match scene {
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
        })
    }

    /// The flux (W) at every pose: the edge-integral method where it holds, the cells
    /// elsewhere.
    pub(crate) fn flux(
        &self,
        r: &mut FluxRenderer,
        config: &SensorConfig,
        scene: &Scene,
        poses: &[SensorPose],
    ) -> Result<Vec<f64>, RenderError> {
        if let Some(flux) = self.edge_flux(r, config, scene, poses)? {
            return Ok(flux);
        }
        self.cell_flux(r, config, poses)
    }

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
        scene: &Scene,
        poses: &[SensorPose],
    ) -> Result<Option<Vec<f64>>, RenderError> {
        if let CpuScene::Cells(_) = self.fast {
            return Ok(None);
        }
        let (ctx, edge) = r.edge_method()?;
        let Some(tables) = edge.tables(config) else {
            return Ok(None);
        };
        let got = match (&self.fast, scene) {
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
                    ink_reflectance: *ink,
                    paper_reflectance: *paper,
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

    /// How the renderer evaluates a scene prepared as `gpu` for `config`, in words.
    pub(crate) fn method(
        r: &mut FluxRenderer,
        config: &SensorConfig,
        gpu: Option<&Self>,
    ) -> String {
        let cells = |why: &str| format!("the wgpu renderer (f32 cells: {why})");
        match gpu.map(|g| &g.fast) {
            None => "the wgpu renderer (f32 cells)".into(),
            Some(CpuScene::Cells(_)) => cells("the artwork is not two-toned print on its paper"),
            Some(_) => match r.edge_method() {
                Err(e) => cells(&e.to_string()),
                Ok((_, edge)) => match edge.tables(config) {
                    Some(_) => "edge integrals of tabulated kernels (f32, on the GPU)".into(),
                    None => cells(
                        &FastFlux::new(config, FAST_HEIGHTS_MM.0, FAST_HEIGHTS_MM.1)
                            .err()
                            .map_or_else(String::new, |e| e.to_string()),
                    ),
                },
            },
        }
    }
}
