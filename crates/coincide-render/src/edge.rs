//! The edge-integral flux on the GPU: [`FastFlux`]'s method (edge integrals of
//! tabulated kernels over two-toned print) in WGSL, one invocation per pose.
//!
//! The tables are the CPU's own (`FastFlux::band_tables`), uploaded band by band into
//! one f32 storage buffer per sensor configuration the first time a pose needs them; a
//! print's ink goes up the same way, band by band (its tiles and their clipped edges).
//! The host finds each pose's tables in f64 (`FastFlux::tables_at_height`), so that a
//! pose reads only what has been uploaded; the shader does the rest in f32: the tile
//! lookup, the edges into the package frame, the strip test, C(v) right of the box and
//! 12 Gauss-Legendre nodes inside it, at four tables, Lagrange in ln h, and the uniform
//! flux, Catmull-Rom in ln h.

use std::sync::{mpsc, Arc};

use coincide_sensor::{EdgeSurface, FastFlux, InkTile, PreparedInk, SensorConfig, SensorPose};

use crate::fast_cpu::FastCpu;
use crate::{GpuContext, RenderError};

/// The WGSL source of the edge-integral shader.
pub const EDGE_FLUX_WGSL: &str = include_str!("shaders/edge_flux.wgsl");

/// Floats in a table's header (see the shader).
const HEADER: usize = 12;
/// Floats per pose (2 × vec4).
const POSE_FLOATS: usize = 8;
/// Invocations per workgroup.
const WORKGROUP: usize = 64;
/// Workgroups along x in one dispatch (the rest along y).
const DISPATCH_X: usize = 2048;
/// Poses per dispatch.
const CHUNK: usize = 1 << 18;
/// Gauss-Legendre nodes per edge piece: the shader's `NODES` (FastFlux's rule).
const NODES: usize = 12;
/// Tables kept on the device for this many sensor configurations at once.
const KEPT_CONFIGURATIONS: usize = 4;

/// What the edge method evaluates a batch over.
pub(crate) enum EdgeScene<'a> {
    Uniform(f64),
    Edge(EdgeSurface),
    Print {
        ink: &'a PreparedInk,
        gpu: &'a mut GpuInk,
        ink_reflectance: f64,
        paper_reflectance: f64,
    },
}

/// The edge-integral pipeline, with the tables of the sensor configurations it has
/// been asked about.
pub struct EdgeFlux {
    pipeline: wgpu::ComputePipeline,
    layout: wgpu::BindGroupLayout,
    fast: FastCpu,
    tables: Vec<(Arc<FastFlux>, GpuTables)>,
    /// The edge scene's dark half-plane: four edges, written per batch.
    square: wgpu::Buffer,
    /// Stands for the bindings a scene does not read.
    empty: wgpu::Buffer,
    batch: Option<Batch>,
}

impl std::fmt::Debug for EdgeFlux {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("EdgeFlux")
            .field("configurations", &self.tables.len())
            .finish()
    }
}

/// One configuration's tables on the device.
struct GpuTables {
    buffer: wgpu::Buffer,
    /// Per table: uploaded yet.
    written: Vec<bool>,
    /// Per band: its reach (mm), once uploaded.
    reach: Vec<Option<f64>>,
    nodes: u32,
    uniform_base: u32,
    uniform_len: u32,
    table_base: u32,
    stride: u32,
}

/// A print's ink on the device for one configuration's tables: the bands uploaded so
/// far, concatenated.
#[derive(Default)]
pub(crate) struct GpuInk {
    /// Per band: its slot in `bands`.
    slot: Vec<Option<u32>>,
    bands: Vec<u32>,
    tiles: Vec<u32>,
    edges: Vec<f32>,
    buffers: Option<[wgpu::Buffer; 3]>,
}

impl std::fmt::Debug for GpuInk {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GpuInk")
            .field("bands", &(self.bands.len() / 8))
            .field("edges", &(self.edges.len() / 4))
            .finish()
    }
}

/// Buffers reused from batch to batch, grown when a batch needs more.
struct Batch {
    globals: wgpu::Buffer,
    poses: wgpu::Buffer,
    output: wgpu::Buffer,
    readback: wgpu::Buffer,
    capacity: usize,
}

fn bytes_f32(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn bytes_u32(v: &[u32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn storage(ctx: &GpuContext, label: &str, bytes: &[u8]) -> wgpu::Buffer {
    // A binding may not be empty: at least one element of the largest kind (a band).
    let size = bytes.len().max(32).next_multiple_of(16);
    let buffer = ctx.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size: size as u64,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    if !bytes.is_empty() {
        ctx.queue.write_buffer(&buffer, 0, bytes);
    }
    buffer
}

impl EdgeFlux {
    /// Compiles the edge-integral pipeline on `ctx`'s device.
    pub fn new(ctx: &GpuContext) -> Result<Self, RenderError> {
        Self::with_source(ctx, EDGE_FLUX_WGSL)
    }

    /// [`EdgeFlux::new`] from another WGSL source (a compile failure is an error).
    pub fn with_source(ctx: &GpuContext, wgsl: &str) -> Result<Self, RenderError> {
        let entry = |binding, ty| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty,
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        };
        let read = wgpu::BufferBindingType::Storage { read_only: true };
        let (pipeline, layout) = ctx.compute_pipeline(
            "edge-integral",
            wgsl,
            "edge_flux_main",
            &[
                entry(0, wgpu::BufferBindingType::Uniform),
                entry(1, read),
                entry(2, read),
                entry(3, read),
                entry(4, read),
                entry(5, read),
                entry(6, wgpu::BufferBindingType::Storage { read_only: false }),
            ],
        )?;
        Ok(Self {
            pipeline,
            layout,
            fast: FastCpu::default(),
            tables: Vec::new(),
            square: storage(ctx, "edge square", &[0; 64]),
            empty: storage(ctx, "empty", &[]),
            batch: None,
        })
    }

    /// The CPU tables for `config`; `None` where the method does not hold for it (a
    /// specular lobe).
    pub(crate) fn tables(&mut self, config: &SensorConfig) -> Option<Arc<FastFlux>> {
        self.fast.tables(config)
    }

    /// The device's copy of `fast`'s tables (made empty the first time).
    fn gpu_tables(&mut self, ctx: &GpuContext, fast: &Arc<FastFlux>) -> Result<usize, RenderError> {
        if let Some(i) = self.tables.iter().position(|(t, _)| Arc::ptr_eq(t, fast)) {
            return Ok(i);
        }
        let layout = fast.layout();
        if layout.rule.len() != NODES {
            return Err(RenderError::Gpu {
                during: "uploading the kernel tables".into(),
                message: format!(
                    "the edge-integral shader takes {NODES} nodes per edge; these tables use {}",
                    layout.rule.len()
                ),
            });
        }
        let n = layout.cells;
        let stride = HEADER + (n + 2) * (n + 1) + 2 * (n + 2);
        let uniform_base = 2 * layout.rule.len();
        let table_base = (uniform_base + layout.uniform.len()).next_multiple_of(4);
        let floats = table_base + stride * layout.tables;
        let max = ctx.limits.max_storage_buffer_binding_size as usize;
        if 4 * floats > max {
            return Err(RenderError::Gpu {
                during: "uploading the kernel tables".into(),
                message: format!(
                    "the tables need a {}-byte buffer; this adapter binds at most {max} bytes",
                    4 * floats
                ),
            });
        }
        let mut head: Vec<f32> = layout
            .rule
            .iter()
            .flat_map(|&(x, w)| [x as f32, w as f32])
            .collect();
        head.extend(layout.uniform.iter().map(|&u| u as f32));
        head.resize(table_base, 0.0);
        let buffer = ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("kernel tables"),
            size: 4 * floats as u64,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        ctx.queue.write_buffer(&buffer, 0, &bytes_f32(&head));
        // Every table starts absent: a header no edge reaches (the strip is empty).
        let absent = bytes_f32(&absent_header());
        for k in 0..layout.tables {
            let at = 4 * (table_base + k * stride) as u64;
            ctx.queue.write_buffer(&buffer, at, &absent);
        }
        if self.tables.len() == KEPT_CONFIGURATIONS {
            self.tables.remove(0);
        }
        self.tables.push((
            fast.clone(),
            GpuTables {
                buffer,
                written: vec![false; layout.tables],
                reach: vec![None; layout.bands],
                nodes: layout.rule.len() as u32,
                uniform_base: uniform_base as u32,
                uniform_len: layout.uniform.len() as u32,
                table_base: table_base as u32,
                stride: stride as u32,
            },
        ));
        Ok(self.tables.len() - 1)
    }

    /// The flux (W) at every pose over `scene`, `None` where a pose is beyond the
    /// tables' heights (the caller asks the reference).
    pub(crate) fn flux(
        &mut self,
        ctx: &GpuContext,
        fast: &Arc<FastFlux>,
        mut scene: EdgeScene<'_>,
        poses: &[SensorPose],
    ) -> Result<Vec<Option<f64>>, RenderError> {
        ctx.check("before a batch")?;
        let slot = self.gpu_tables(ctx, fast)?;
        let layout = fast.layout();
        // Each pose's tables, found in f64; the bands they read, uploaded.
        let at: Vec<_> = poses
            .iter()
            .map(|p| fast.tables_at_height(p.height_mm))
            .collect();
        let mut needed = vec![false; layout.bands];
        for a in at.iter().flatten() {
            needed[a.band] = true;
        }
        let mut reach: f64 = 0.0;
        for b in (0..layout.bands).filter(|&b| needed[b]) {
            reach = reach.max(self.upload_band(ctx, slot, fast, b));
            if let EdgeScene::Print { ink, gpu, .. } = &mut scene {
                gpu.add_band(fast, ink, b);
            }
        }
        let (mode, rho, edge_range) = match &mut scene {
            EdgeScene::Uniform(rho) => (0u32, [*rho, *rho], [0u32, 0]),
            EdgeScene::Edge(e) => {
                // The dark half-plane x < 0 of the edge's frame, as a square that holds
                // every box from a face centre within 2 reaches of the edge (the
                // poses are moved into the frame, to y = 0, and to at most 2 reaches
                // from the edge: beyond, the answer is all dark or all light anyway).
                let l = (4.0 * reach).max(1.0) as f32;
                let square = [[-2.0 * l, -l], [0.0, -l], [0.0, l], [-2.0 * l, l]];
                let mut v = Vec::with_capacity(16);
                for k in 0..4 {
                    v.extend(square[k]);
                    v.extend(square[(k + 1) % 4]);
                }
                ctx.queue.write_buffer(&self.square, 0, &bytes_f32(&v));
                (1, [e.dark, e.light], [0, 4])
            }
            EdgeScene::Print {
                gpu,
                ink_reflectance,
                paper_reflectance,
                ..
            } => {
                gpu.upload(ctx);
                (2, [*ink_reflectance, *paper_reflectance], [0, 0])
            }
        };

        // The poses: face centre, sin and cos of −baseline, abscissae, first table, slot.
        let edge_frame = match &scene {
            EdgeScene::Edge(e) => Some(*e),
            _ => None,
        };
        let band_slot = |b: usize| -> u32 {
            match &scene {
                EdgeScene::Print { gpu, .. } => gpu.slot[b].unwrap_or(0),
                _ => 0,
            }
        };
        let mut data: Vec<f32> = Vec::with_capacity(poses.len() * POSE_FLOATS);
        for (p, a) in poses.iter().zip(&at) {
            let Some(a) = a else {
                continue;
            };
            let (xy, baseline) = match edge_frame {
                None => (p.xy_mm, p.baseline_rad),
                Some(e) => {
                    let normal = e.normal_deg.to_radians();
                    let (s, c) = normal.sin_cos();
                    let d = (p.xy_mm[0] - e.point[0]) * c + (p.xy_mm[1] - e.point[1]) * s;
                    (
                        [d.clamp(-2.0 * reach, 2.0 * reach), 0.0],
                        p.baseline_rad - normal,
                    )
                }
            };
            let (s, c) = (-baseline).sin_cos();
            let ut = (p.height_mm / layout.h0).ln() / layout.uniform_log_ratio;
            data.extend([
                xy[0] as f32,
                xy[1] as f32,
                s as f32,
                c as f32,
                a.local as f32,
                ut as f32,
                f32::from_bits(a.first as u32),
                f32::from_bits(band_slot(a.band)),
            ]);
        }
        let n = data.len() / POSE_FLOATS;
        if n == 0 {
            return Ok(vec![None; poses.len()]);
        }
        let mut flux = Vec::with_capacity(n);
        let t = &self.tables[slot].1;
        let ink_buffers = match &scene {
            EdgeScene::Print { gpu, .. } => gpu.buffers.as_ref(),
            _ => None,
        };
        let [bands, tiles, edges] = match (ink_buffers, mode) {
            (Some([b, t, e]), _) => [b, t, e],
            (None, 1) => [&self.empty, &self.empty, &self.square],
            (None, _) => [&self.empty, &self.empty, &self.empty],
        };
        let mut globals = bytes_f32(&[rho[0] as f32, rho[1] as f32, 0.0, 0.0]);
        let chunks: Vec<&[f32]> = data.chunks(CHUNK * POSE_FLOATS).collect();
        let batch_poses = n.min(CHUNK);
        ensure_batch(&mut self.batch, ctx, batch_poses)?;
        let Some(batch) = &self.batch else {
            return Ok(Vec::new());
        };
        for chunk in chunks {
            let count = chunk.len() / POSE_FLOATS;
            let groups = count.div_ceil(WORKGROUP);
            let groups_x = groups.min(DISPATCH_X);
            let groups_y = groups.div_ceil(groups_x);
            globals.truncate(16);
            globals.extend(bytes_u32(&[
                count as u32,
                groups_x as u32,
                t.nodes,
                mode,
                t.uniform_base,
                t.uniform_len,
                t.table_base,
                t.stride,
                edge_range[0],
                edge_range[1],
                0,
                0,
            ]));
            flux.extend(run_chunk(
                ctx,
                &self.pipeline,
                &self.layout,
                batch,
                &globals,
                chunk,
                [&t.buffer, bands, tiles, edges],
                [groups_x as u32, groups_y as u32],
            )?);
        }
        let mut flux = flux.into_iter();
        Ok(at
            .iter()
            .map(|a| a.and_then(|_| flux.next()).map(f64::from))
            .collect())
    }

    /// Band `b`'s tables on the device (built on the CPU the first time); its reach.
    fn upload_band(&mut self, ctx: &GpuContext, slot: usize, fast: &FastFlux, b: usize) -> f64 {
        let t = &mut self.tables[slot].1;
        if let Some(r) = t.reach[b] {
            return r;
        }
        let (tables, reach) = fast.band_tables(b);
        for table in tables {
            if t.written[table.index] {
                continue;
            }
            let [u0, u1, v0, v1] = table.bounds;
            let mut v: Vec<f32> = vec![
                u0 as f32,
                u1 as f32,
                v0 as f32,
                v1 as f32,
                table.du as f32,
                table.dv as f32,
                (1.0 / table.du) as f32,
                (1.0 / table.dv) as f32,
                table.mass as f32,
                f32::from_bits(table.cells as u32),
                0.0,
                0.0,
            ];
            v.extend_from_slice(table.g);
            v.extend(table.rows.iter().map(|&r| r as f32));
            v.extend(table.cumulative.iter().map(|&c| c as f32));
            let at = 4 * (t.table_base as usize + table.index * t.stride as usize) as u64;
            ctx.queue.write_buffer(&t.buffer, at, &bytes_f32(&v));
            t.written[table.index] = true;
        }
        t.reach[b] = Some(reach);
        reach
    }
}

/// A table that no edge reaches: its strip of rows is empty, its mass zero.
fn absent_header() -> [f32; HEADER] {
    [
        0.0,
        0.0,
        1.0e30,
        -1.0e30,
        1.0,
        1.0,
        1.0e30,
        1.0e30,
        0.0,
        f32::from_bits(1),
        0.0,
        0.0,
    ]
}

impl GpuInk {
    /// Band `b` of `ink` added (on the host; [`GpuInk::upload`] sends it).
    fn add_band(&mut self, fast: &FastFlux, ink: &PreparedInk, b: usize) {
        if self.slot.len() <= b {
            self.slot.resize(b + 1, None);
        }
        if self.slot[b].is_some() {
            return;
        }
        let band = fast.ink_band(ink, b);
        let slot = (self.bands.len() / 8) as u32;
        let tile_base = (self.tiles.len() / 2) as u32;
        let edge_base = (self.edges.len() / 4) as u32;
        self.bands.extend([
            (band.origin[0] as f32).to_bits(),
            (band.origin[1] as f32).to_bits(),
            ((1.0 / band.tile_mm) as f32).to_bits(),
            0,
            band.cols as u32,
            band.rows as u32,
            tile_base,
            0,
        ]);
        for t in &band.tiles {
            self.tiles.extend(match *t {
                InkTile::Paper => [0, 0],
                InkTile::Ink => [1, 0],
                InkTile::Edges { start, end } => [edge_base + start, edge_base + end],
            });
        }
        for [a, e] in band.edges {
            self.edges
                .extend([a[0] as f32, a[1] as f32, e[0] as f32, e[1] as f32]);
        }
        self.slot[b] = Some(slot);
        self.buffers = None;
    }

    /// The bands added so far on the device (again, after a band was added).
    fn upload(&mut self, ctx: &GpuContext) {
        if self.buffers.is_none() {
            self.buffers = Some([
                storage(ctx, "ink bands", &bytes_u32(&self.bands)),
                storage(ctx, "ink tiles", &bytes_u32(&self.tiles)),
                storage(ctx, "ink edges", &bytes_f32(&self.edges)),
            ]);
        }
    }
}

fn ensure_batch(
    batch: &mut Option<Batch>,
    ctx: &GpuContext,
    poses: usize,
) -> Result<(), RenderError> {
    if batch.as_ref().is_some_and(|b| b.capacity >= poses) {
        return Ok(());
    }
    let capacity = poses.next_power_of_two().max(64);
    let max = ctx.limits.max_storage_buffer_binding_size as usize;
    if capacity * POSE_FLOATS * 4 > max {
        return Err(RenderError::Gpu {
            during: "preparing a batch".into(),
            message: format!(
                "a batch needs a {}-byte pose buffer; this adapter binds at most {max} bytes",
                capacity * POSE_FLOATS * 4
            ),
        });
    }
    let make = |label, size: usize, usage| {
        ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: size as u64,
            usage,
            mapped_at_creation: false,
        })
    };
    use wgpu::BufferUsages as U;
    *batch = Some(Batch {
        globals: make("edge globals", 64, U::UNIFORM | U::COPY_DST),
        poses: make(
            "edge poses",
            capacity * POSE_FLOATS * 4,
            U::STORAGE | U::COPY_DST,
        ),
        output: make("edge flux", capacity * 4, U::STORAGE | U::COPY_SRC),
        readback: make("edge readback", capacity * 4, U::MAP_READ | U::COPY_DST),
        capacity,
    });
    Ok(())
}

/// One dispatch: `poses` (packed) in, one f32 flux per pose out.
#[allow(clippy::too_many_arguments)]
fn run_chunk(
    ctx: &GpuContext,
    pipeline: &wgpu::ComputePipeline,
    layout: &wgpu::BindGroupLayout,
    b: &Batch,
    globals: &[u8],
    poses: &[f32],
    [tables, bands, tiles, edges]: [&wgpu::Buffer; 4],
    [groups_x, groups_y]: [u32; 2],
) -> Result<Vec<f32>, RenderError> {
    let count = poses.len() / POSE_FLOATS;
    let device = &ctx.device;
    let queue = &ctx.queue;
    queue.write_buffer(&b.globals, 0, globals);
    queue.write_buffer(&b.poses, 0, &bytes_f32(poses));
    let out_bytes = count as u64 * 4;
    let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
    fn whole(binding: u32, buffer: &wgpu::Buffer) -> wgpu::BindGroupEntry<'_> {
        wgpu::BindGroupEntry {
            binding,
            resource: buffer.as_entire_binding(),
        }
    }
    let bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("edge flux"),
        layout,
        entries: &[
            whole(0, &b.globals),
            wgpu::BindGroupEntry {
                binding: 1,
                resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                    buffer: &b.poses,
                    offset: 0,
                    size: wgpu::BufferSize::new(out_bytes * POSE_FLOATS as u64),
                }),
            },
            whole(2, tables),
            whole(3, bands),
            whole(4, tiles),
            whole(5, edges),
            wgpu::BindGroupEntry {
                binding: 6,
                resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                    buffer: &b.output,
                    offset: 0,
                    size: wgpu::BufferSize::new(out_bytes),
                }),
            },
        ],
    });
    let mut encoder = device.create_command_encoder(&Default::default());
    {
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("edge flux"),
            timestamp_writes: None,
        });
        pass.set_pipeline(pipeline);
        pass.set_bind_group(0, &bind, &[]);
        pass.dispatch_workgroups(groups_x, groups_y, 1);
    }
    encoder.copy_buffer_to_buffer(&b.output, 0, &b.readback, 0, out_bytes);
    let submission = queue.submit([encoder.finish()]);
    if let Some(e) = pollster::block_on(scope.pop()) {
        return Err(RenderError::Gpu {
            during: "submitting an edge-integral batch".into(),
            message: e.to_string(),
        });
    }
    let slice = b.readback.slice(0..out_bytes);
    let (tx, rx) = mpsc::channel();
    slice.map_async(wgpu::MapMode::Read, move |r| {
        let _ = tx.send(r);
    });
    let polled = device.poll(wgpu::PollType::Wait {
        submission_index: Some(submission),
        timeout: Some(ctx.timeout),
    });
    if let Err(e) = polled {
        ctx.check("waiting for a batch")?;
        return Err(RenderError::DeviceLost {
            during: format!("running a batch of {count} poses"),
            why: format!("it did not finish within {} s: {e}", ctx.timeout.as_secs()),
        });
    }
    match rx.try_recv() {
        Ok(Ok(())) => {}
        Ok(Err(e)) => {
            ctx.check("reading a batch back")?;
            return Err(RenderError::DeviceLost {
                during: "reading a batch back".into(),
                why: e.to_string(),
            });
        }
        Err(_) => {
            ctx.check("reading a batch back")?;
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
    let out: Vec<f32> = mapped
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    drop(mapped);
    b.readback.unmap();
    ctx.check("an edge-integral batch")?;
    Ok(out)
}
