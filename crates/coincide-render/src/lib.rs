//! The offscreen wgpu renderer: the physical sensor of `coincide-sensor` evaluated over
//! printed artwork on the GPU, in f32, many poses per dispatch.
//!
//! A compute quadrature over the emitter's footprint (ARCHITECTURE.md says why not a
//! rasterization from the receiver's viewpoint): each pose's footprint box is split into
//! `cells × cells` cells; the kernel is taken at each cell's centre and the reflectance
//! is the cell's exact mean over the artwork's texels. The geometry of each pose comes
//! from [`coincide_sensor::PreparedPose`], the same code the CPU reference uses.
//!
//! Error bound (tested on every run against the CPU reference): within 0.5 % of the
//! peak flux on uniform planes from 2 to 30 mm, across straight edges and over the T
//! target artwork, at the default 64 × 64 cells; trigger heights within 0.01 mm.
//!
//! [`FluxBackend`] chooses between this renderer and the CPU reference
//! (`--backend cpu|gpu|auto`).
#![warn(unreachable_pub)]

mod backend;
mod context;
mod renderer;

pub use backend::{BackendChoice, FluxBackend, PreparedScene, Scene};
pub use context::{AdapterSummary, GpuContext};
pub use renderer::{FluxRenderer, GpuArtwork, Print, RenderSettings, FLUX_WGSL};

/// What went wrong on the GPU side.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// No adapter (or none matching the request): the CPU reference still works.
    #[error("no GPU adapter: {0} (use --backend cpu for the CPU reference; on a machine without a GPU, install Mesa's Vulkan driver, mesa-vulkan-drivers, for lavapipe)")]
    NoAdapter(String),
    /// The flux shader did not compile or validate.
    #[error("the flux shader failed to compile: {0}")]
    Shader(String),
    /// Artwork the GPU cannot take.
    #[error("artwork cannot go to the GPU: {0}")]
    BadArtwork(String),
    /// The device was lost or hung; nothing it returned is used.
    #[error("the GPU device was lost: {0}")]
    DeviceLost(String),
    /// Any other error the device reported.
    #[error("GPU error: {0}")]
    Gpu(String),
}
