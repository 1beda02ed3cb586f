//! The flux renderer: the compute pipeline, artwork textures, and batched evaluation.

use std::sync::mpsc;

use coincide_sensor::{PreparedPose, SensorConfig, SensorPose};

use crate::{EdgeFlux, GpuContext, RenderError};

/// The WGSL source of the flux shader.
pub const FLUX_WGSL: &str = include_str!("shaders/flux.wgsl");

/// Floats per pose in the pose buffer (11 × vec4).
const POSE_FLOATS: usize = 44;
/// Workgroups a dispatch aims for, so that one pose still fills a GPU: a pose is split
/// into row tiles when a batch is small.
const TARGET_WORKGROUPS: usize = 1024;
/// Cells one dispatch evaluates at most (poses × cells²).
const CELLS_PER_DISPATCH: usize = 1 << 24;
/// Workgroups along x in one dispatch (the rest along y).
const DISPATCH_X: u32 = 32_768;

/// How finely the renderer integrates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RenderSettings {
    /// Cells along each side of the emitter's footprint box.
    pub cells: u32,
}

impl Default for RenderSettings {
    fn default() -> Self {
        Self { cells: 64 }
    }
}

/// Printed artwork on the GPU: a grey texture (0 = ink, 255 = paper) at a physical
/// scale, nearest-texel as the CPU's raster surface reads it.
#[derive(Debug)]
pub struct GpuArtwork {
    view: wgpu::TextureView,
    width: u32,
    height: u32,
    top_left_mm: [f64; 2],
    mm_per_px: f64,
}

impl GpuArtwork {
    pub fn size_px(&self) -> [u32; 2] {
        [self.width, self.height]
    }
}

/// The reflectances the artwork is printed with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Print {
    /// ρ of grey 0.
    pub ink: f64,
    /// ρ of grey 255.
    pub paper: f64,
    /// ρ of the work surface beyond the artwork.
    pub outside: f64,
}

impl Print {
    pub fn uniform(rho: f64) -> Self {
        Self {
            ink: rho,
            paper: rho,
            outside: rho,
        }
    }
}

/// The sensor's flux on the GPU: the pipeline is compiled once, artwork uploaded once,
/// and each call evaluates a whole batch of poses.
#[derive(Debug)]
pub struct FluxRenderer {
    ctx: GpuContext,
    pipeline: wgpu::ComputePipeline,
    layout: wgpu::BindGroupLayout,
    settings: RenderSettings,
    buffers: Option<Buffers>,
    /// The edge-integral method on the same device, compiled the first time it is used.
    edge: Option<EdgeFlux>,
}

/// Buffers reused from batch to batch, grown when a batch needs more.
#[derive(Debug)]
struct Buffers {
    globals: wgpu::Buffer,
    poses: wgpu::Buffer,
    output: wgpu::Buffer,
    readback: wgpu::Buffer,
    pose_capacity: usize,
    output_capacity: usize,
}

fn push4(v: &mut Vec<f32>, a: [f64; 3], w: f64) {
    v.extend([a[0] as f32, a[1] as f32, a[2] as f32, w as f32]);
}

fn bytes_f32(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

impl FluxRenderer {
    /// Compiles the flux pipeline on `ctx`'s device.
    pub fn new(ctx: GpuContext) -> Result<Self, RenderError> {
        Self::with_source(ctx, FLUX_WGSL)
    }

    /// [`FluxRenderer::new`] from another WGSL source (tests use it to see a compile
    /// failure reported, not panicked).
    pub fn with_source(ctx: GpuContext, wgsl: &str) -> Result<Self, RenderError> {
        let entry = |binding, ty| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty,
            count: None,
        };
        let buffer = |ty| wgpu::BindingType::Buffer {
            ty,
            has_dynamic_offset: false,
            min_binding_size: None,
        };
        let (pipeline, layout) = ctx.compute_pipeline(
            "flux",
            wgsl,
            "flux_main",
            &[
                entry(0, buffer(wgpu::BufferBindingType::Uniform)),
                entry(
                    1,
                    buffer(wgpu::BufferBindingType::Storage { read_only: true }),
                ),
                entry(
                    2,
                    buffer(wgpu::BufferBindingType::Storage { read_only: false }),
                ),
                entry(
                    3,
                    wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: false },
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                ),
            ],
        )?;
        Ok(Self {
            ctx,
            pipeline,
            layout,
            settings: RenderSettings::default(),
            buffers: None,
            edge: None,
        })
    }

    pub fn context(&self) -> &GpuContext {
        &self.ctx
    }

    /// The edge-integral method on this renderer's device (compiled the first time),
    /// with the device.
    pub fn edge_method(&mut self) -> Result<(&GpuContext, &mut EdgeFlux), RenderError> {
        if self.edge.is_none() {
            self.edge = Some(EdgeFlux::new(&self.ctx)?);
        }
        match &mut self.edge {
            Some(e) => Ok((&self.ctx, e)),
            None => Err(RenderError::Gpu {
                during: "compiling the edge-integral shader".into(),
                message: "the pipeline was not created".into(),
            }),
        }
    }

    pub fn settings(&self) -> RenderSettings {
        self.settings
    }

    pub fn set_settings(&mut self, settings: RenderSettings) {
        self.settings = RenderSettings {
            cells: settings.cells.clamp(4, 4096),
        };
    }

    /// Uploads grey artwork (`width × height` bytes, row-major from the top-left corner
    /// at `top_left_mm`, `mm_per_px` per texel). Artwork wider or taller than the
    /// adapter's largest texture is refused with the limit and what to do.
    pub fn upload(
        &self,
        width: u32,
        height: u32,
        grey: &[u8],
        top_left_mm: [f64; 2],
        mm_per_px: f64,
    ) -> Result<GpuArtwork, RenderError> {
        let max = self.ctx.limits.max_texture_dimension_2d;
        let bad = width == 0
            || height == 0
            || grey.len() != width as usize * height as usize
            || width > max
            || height > max
            || !(mm_per_px.is_finite() && mm_per_px > 0.0);
        if bad {
            return Err(RenderError::BadArtwork {
                width_px: width,
                height_px: height,
                bytes: grey.len(),
                max_texture_px: max,
                mm_per_px,
            });
        }
        let size = wgpu::Extent3d {
            width,
            height,
            depth_or_array_layers: 1,
        };
        let texture = self.ctx.device.create_texture(&wgpu::TextureDescriptor {
            label: Some("artwork"),
            size,
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::R8Unorm,
            usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
            view_formats: &[],
        });
        self.ctx.queue.write_texture(
            wgpu::TexelCopyTextureInfo {
                texture: &texture,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            grey,
            wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(width),
                rows_per_image: Some(height),
            },
            size,
        );
        self.ctx.check("uploading artwork")?;
        Ok(GpuArtwork {
            view: texture.create_view(&Default::default()),
            width,
            height,
            top_left_mm,
            mm_per_px,
        })
    }

    /// A 1 × 1 texel artwork: with [`Print::uniform`], a uniform surface.
    pub fn blank(&self) -> Result<GpuArtwork, RenderError> {
        self.upload(1, 1, &[255], [-1.0e3, 1.0e3], 2.0e3)
    }

    /// The flux (W) at every pose over `artwork` printed with `print`, in the order of
    /// `poses`: one dispatch per 2^24 cells (4,096 poses at the default
    /// 64 × 64 cells, 65,536 at 16 × 16), so that no dispatch runs into the device's
    /// timeout on a slow adapter (65,536 poses of 64² cells take 68 s on lavapipe).
    pub fn flux(
        &mut self,
        config: &SensorConfig,
        artwork: &GpuArtwork,
        print: Print,
        poses: &[SensorPose],
    ) -> Result<Vec<f64>, RenderError> {
        let mut out = Vec::with_capacity(poses.len());
        let cells = (self.settings.cells as usize).max(1);
        let per_dispatch = (CELLS_PER_DISPATCH / (cells * cells)).clamp(1, 65_536);
        for chunk in poses.chunks(per_dispatch) {
            out.extend(self.flux_chunk(config, artwork, print, chunk)?);
        }
        Ok(out)
    }

    fn flux_chunk(
        &mut self,
        config: &SensorConfig,
        artwork: &GpuArtwork,
        print: Print,
        poses: &[SensorPose],
    ) -> Result<Vec<f64>, RenderError> {
        if poses.is_empty() {
            return Ok(Vec::new());
        }
        self.ctx.check("before a batch")?;
        let n = self.settings.cells;
        let tiles = (TARGET_WORKGROUPS / poses.len()).clamp(1, n as usize / 4) as u32;
        let items = poses.len() * tiles as usize;
        let apertures = match config.receiver.aperture {
            coincide_sensor::Aperture::Point { .. } => 1u32,
            coincide_sensor::Aperture::Disk { .. } => 7u32,
        };

        // Poses, prepared by the sensor crate (one definition of the geometry).
        let mut data: Vec<f32> = Vec::with_capacity(poses.len() * POSE_FLOATS);
        let mut live = Vec::with_capacity(poses.len());
        for pose in poses {
            let p = PreparedPose::new(config, pose);
            let c = [pose.xy_mm[0], pose.xy_mm[1], 0.0];
            let rel = |v: glam::DVec3| [v.x - c[0], v.y - c[1], v.z];
            let arr = |v: glam::DVec3| [v.x, v.y, v.z];
            let [x0, x1, y0, y1] = p
                .footprint_mm
                .unwrap_or([c[0], c[0] + 1.0, c[1], c[1] + 1.0]);
            live.push(p.footprint_mm.is_some());
            let (dx, dy) = ((x1 - x0) / f64::from(n), (y1 - y0) / f64::from(n));
            push4(&mut data, rel(p.package.emitter), x0 - c[0]);
            push4(&mut data, arr(p.package.emitter_axis), y0 - c[1]);
            push4(&mut data, arr(p.package.receiver_axis), dx);
            push4(
                &mut data,
                [
                    c[0] - artwork.top_left_mm[0],
                    artwork.top_left_mm[1] - c[1],
                    dy,
                ],
                0.0,
            );
            for k in 0..7 {
                match p.apertures.get(k) {
                    Some((a, w)) => push4(&mut data, rel(*a), *w),
                    None => push4(&mut data, [0.0, 0.0, -1.0], 0.0),
                }
            }
        }

        let groups_x = (items as u32).min(DISPATCH_X);
        let groups_y = (items as u32).div_ceil(groups_x);
        let e = &config.emitter;
        let r = &config.receiver;
        let s = &config.optics.specular;
        let mut globals: Vec<u8> = bytes_f32(&[
            e.cutoff_deg.to_radians().cos() as f32,
            r.acceptance_deg.to_radians().cos() as f32,
            e.exponent as f32,
            r.exponent as f32,
            s.reflectance as f32,
            s.exponent as f32,
            e.intensity_w_per_sr as f32,
            r.aperture.area_mm2() as f32,
            print.ink as f32,
            print.paper as f32,
            print.outside as f32,
            artwork.mm_per_px as f32,
        ]);
        for u in [
            n,
            apertures,
            artwork.width,
            artwork.height,
            items as u32,
            tiles,
            groups_x,
            0,
        ] {
            globals.extend(u.to_le_bytes());
        }

        let pose_bytes = bytes_f32(&data);
        self.ensure_buffers(pose_bytes.len(), items * 4)?;
        let Some(b) = &self.buffers else {
            return Err(RenderError::Gpu {
                during: "preparing a batch".into(),
                message: "buffers were not created".into(),
            });
        };
        let device = &self.ctx.device;
        let queue = &self.ctx.queue;
        queue.write_buffer(&b.globals, 0, &globals);
        queue.write_buffer(&b.poses, 0, &pose_bytes);

        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("flux"),
            layout: &self.layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: b.globals.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                        buffer: &b.poses,
                        offset: 0,
                        size: wgpu::BufferSize::new(pose_bytes.len() as u64),
                    }),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                        buffer: &b.output,
                        offset: 0,
                        size: wgpu::BufferSize::new(items as u64 * 4),
                    }),
                },
                wgpu::BindGroupEntry {
                    binding: 3,
                    resource: wgpu::BindingResource::TextureView(&artwork.view),
                },
            ],
        });
        let mut encoder = device.create_command_encoder(&Default::default());
        {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("flux"),
                timestamp_writes: None,
            });
            pass.set_pipeline(&self.pipeline);
            pass.set_bind_group(0, &bind, &[]);
            pass.dispatch_workgroups(groups_x, groups_y, 1);
        }
        encoder.copy_buffer_to_buffer(&b.output, 0, &b.readback, 0, items as u64 * 4);
        let submission = queue.submit([encoder.finish()]);
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(RenderError::Gpu {
                during: "submitting a batch".into(),
                message: e.to_string(),
            });
        }

        let slice = b.readback.slice(0..items as u64 * 4);
        let (tx, rx) = mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        let polled = device.poll(wgpu::PollType::Wait {
            submission_index: Some(submission),
            timeout: Some(self.ctx.timeout),
        });
        if let Err(e) = polled {
            self.ctx.check("waiting for a batch")?;
            return Err(RenderError::DeviceLost {
                during: format!("running a batch of {} poses", poses.len()),
                why: format!(
                    "it did not finish within {} s: {e}",
                    self.ctx.timeout.as_secs()
                ),
            });
        }
        match rx.try_recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => {
                self.ctx.check("reading a batch back")?;
                return Err(RenderError::DeviceLost {
                    during: "reading a batch back".into(),
                    why: e.to_string(),
                });
            }
            Err(_) => {
                self.ctx.check("reading a batch back")?;
                return Err(RenderError::DeviceLost {
                    during: "reading a batch back".into(),
                    why: "the batch finished but its results never arrived".into(),
                });
            }
        }
        let mapped = slice.get_mapped_range().map_err(|e| RenderError::Gpu {
            during: "reading a batch back".into(),
            message: e.to_string(),
        })?;
        let partial: Vec<f32> = mapped
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        drop(mapped);
        b.readback.unmap();
        self.ctx.check("a batch")?;
        Ok(partial
            .chunks_exact(tiles as usize)
            .zip(&live)
            .map(|(t, live)| {
                if *live {
                    t.iter().map(|v| f64::from(*v)).sum()
                } else {
                    0.0
                }
            })
            .collect())
    }

    fn ensure_buffers(
        &mut self,
        pose_bytes: usize,
        output_bytes: usize,
    ) -> Result<(), RenderError> {
        let fits = self
            .buffers
            .as_ref()
            .is_some_and(|b| b.pose_capacity >= pose_bytes && b.output_capacity >= output_bytes);
        if fits {
            return Ok(());
        }
        let max = self.ctx.limits.max_storage_buffer_binding_size as usize;
        if pose_bytes > max {
            return Err(RenderError::Gpu {
                during: "preparing a batch".into(),
                message: format!(
                    "a batch needs a {pose_bytes}-byte pose buffer; this adapter binds at most {max} bytes"
                ),
            });
        }
        let pose_capacity = pose_bytes.next_power_of_two().min(max).max(pose_bytes);
        let output_capacity = output_bytes.next_power_of_two().max(256);
        let device = &self.ctx.device;
        let make = |label, size: usize, usage| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: size as u64,
                usage,
                mapped_at_creation: false,
            })
        };
        use wgpu::BufferUsages as U;
        self.buffers = Some(Buffers {
            globals: make("globals", 80, U::UNIFORM | U::COPY_DST),
            poses: make("poses", pose_capacity, U::STORAGE | U::COPY_DST),
            output: make("partial flux", output_capacity, U::STORAGE | U::COPY_SRC),
            readback: make("readback", output_capacity, U::MAP_READ | U::COPY_DST),
            pose_capacity,
            output_capacity,
        });
        Ok(())
    }
}
