//! The offscreen wgpu renderer: the physical sensor of `coincide-sensor` evaluated over
//! printed artwork on the GPU, in f32, many poses per dispatch, by one of two methods.
//!
//! **Edge integrals** ([`EdgeFlux`], `shaders/edge_flux.wgsl`): over two-toned print,
//! uniform planes and straight edges with Lambertian print, the GPU runs the fast CPU
//! method ([`coincide_sensor::FastFlux`]) in f32, one invocation per pose: the CPU's own
//! kernel tables (G = ∫K du per height, package frame) and prepared ink (tiles of
//! clipped outline edges) uploaded band by band as storage buffers, the pose's edges
//! into the package frame, C(v) right of each table's box and 12 Gauss-Legendre nodes
//! inside it, at four tables, Lagrange in ln h, times the uniform flux (Catmull-Rom in
//! ln h). The host finds each pose's tables in f64; poses beyond the tables' heights go
//! to the CPU reference, as on the `cpu` backend. Tested within 1e-4 of the peak flux of
//! the CPU's f64 answer (measured 7e-7 over the T target), and so within the CPU
//! method's bound of the reference (0.1 % of the peak typically, 0.5 % anywhere).
//!
//! **Cells** ([`FluxRenderer`], `shaders/flux.wgsl`), for greyscale artwork and
//! specular print: a compute quadrature over the emitter's footprint (ARCHITECTURE.md
//! says why not a rasterization from the receiver's viewpoint): each pose's footprint
//! box is split into `cells × cells` cells; the kernel is taken at each cell's centre
//! and the reflectance is the cell's exact mean over the artwork's texels. The geometry
//! of each pose comes from [`coincide_sensor::PreparedPose`], the same code the CPU
//! reference uses. Error bound (tested against the CPU reference): within 0.5 % of the
//! peak flux on uniform planes from 2 to 30 mm, across straight edges and over the T
//! target artwork, at the default 64 × 64 cells; trigger heights within 0.01 mm.
//!
//! [`FluxBackend`] chooses between the CPU reference, the fast CPU method and the GPU
//! (`--backend reference|cpu|gpu|auto`); on the GPU, [`FluxBackend::method`] says which
//! method a scene gets.
#![warn(unreachable_pub)]

mod adapter;
mod backend;
mod client;
#[cfg(feature = "gpu")]
mod context;
#[cfg(feature = "gpu")]
mod edge;
mod fast_cpu;
#[cfg(feature = "gpu")]
mod gpu_scene;
mod lockstep;
#[cfg(feature = "gpu")]
mod renderer;
mod scene;

pub use adapter::AdapterSummary;
pub use backend::{Backend, FastCpu, FluxBackend, PreparedScene, Scene, FAST_HEIGHTS_MM};
pub use client::LockstepClient;
#[cfg(feature = "gpu")]
pub use context::GpuContext;
#[cfg(feature = "gpu")]
pub use edge::{EdgeFlux, EDGE_FLUX_WGSL};
pub use lockstep::Lockstep;
#[cfg(feature = "gpu")]
pub use renderer::{FluxRenderer, GpuArtwork, Print, RenderSettings, FLUX_WGSL};

/// What went wrong on the GPU side.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// No adapter (or none matching the request): the CPU reference still works.
    #[error("no GPU adapter: {why} (use --backend cpu or --backend reference on the CPU; on a machine without a GPU, install Mesa's Vulkan driver, mesa-vulkan-drivers, for lavapipe)")]
    NoAdapter {
        /// The adapter asked for by `WGPU_ADAPTER_NAME`, if any.
        wanted: Option<String>,
        /// The adapters found.
        found: Vec<String>,
        why: String,
    },
    /// The flux shader did not compile or validate.
    #[error("the flux shader failed to compile: {message}")]
    Shader { message: String },
    /// Artwork the GPU cannot take: its size, and the largest texture the adapter has.
    #[error("artwork cannot go to the GPU: {width_px} × {height_px} texels{}", bad_artwork_text(.bytes, .max_texture_px, .mm_per_px, .width_px, .height_px))]
    BadArtwork {
        width_px: u32,
        height_px: u32,
        /// Bytes of grey given (must be width × height).
        bytes: usize,
        max_texture_px: u32,
        mm_per_px: f64,
    },
    /// The device was lost or hung; nothing it returned is used.
    #[error("the GPU device was lost {during}: {why}")]
    DeviceLost { during: String, why: String },
    /// Any other error the device reported.
    #[error("GPU error {during}: {message}")]
    Gpu { during: String, message: String },
    /// A backend this build left out (a Cargo feature turned off).
    #[error("--backend {backend}: this coincide was built without its `{feature}` feature; rebuild with it (cargo build --features {feature}), or use --backend cpu")]
    NotBuilt {
        backend: &'static str,
        feature: &'static str,
    },
}

fn bad_artwork_text(bytes: &usize, max: &u32, mm_per_px: &f64, w: &u32, h: &u32) -> String {
    let (w, h) = (*w, *h);
    if w == 0 || h == 0 || *bytes != w as usize * h as usize {
        format!(" with {bytes} bytes of grey")
    } else if !(mm_per_px.is_finite() && *mm_per_px > 0.0) {
        format!(": texel size {mm_per_px} mm must be > 0")
    } else {
        format!(
            " is larger than this adapter's largest texture ({max} × {max}); render the artwork at a lower dpi (at most {:.0} dpi for it)",
            25.4 / mm_per_px * f64::from(*max) / f64::from(w.max(h))
        )
    }
}
