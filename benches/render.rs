//! The backends side by side: throughput vs batch size over the T target artwork for
//! the fast CPU method (`cpu_fast`, all cores), the GPU backend (`gpu`: over two-toned
//! artwork, the edge-integral method), the GPU's cell method (`gpu_cells`, the
//! renderer the GPU backend keeps for greyscale artwork), the CPU reference on all
//! cores at its default and at the GPU's accuracy, and one seek path end to end (flux
//! and trigger state per pose) on each.
//!
//! `cargo bench --bench render` runs the full sizes (1, 64, 4096, 65,536 poses; the
//! cells to 4096: on lavapipe one dispatch of 65,536 poses of cells takes about a
//! minute, past the device's 60 s timeout, and from 1024 poses on each pose is one
//! workgroup already, so the time per pose no longer changes with the batch); under
//! `cargo test --benches` (no `--bench` flag) each routine runs once at small sizes.

use std::hint::black_box;

use coincide_artwork::{render, ArtworkSurface, Inks};
use coincide_render::{FluxBackend, FluxRenderer, GpuContext, Print, Scene};
use coincide_sensor::{flux_many_with, IntegratorSettings, Sensor, SensorConfig, SensorPose};
use coincide_target::TargetDescriptor;
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};

fn full_run() -> bool {
    std::env::args().any(|a| a == "--bench")
}

fn artwork() -> ArtworkSurface {
    let inks = Inks::default();
    let get = |n: &str| inks.get(n).unwrap_or_else(|e| panic!("{e}"));
    let raster = render(&TargetDescriptor::teachmover_t(), 300.0).unwrap_or_else(|e| panic!("{e}"));
    ArtworkSurface::new(raster, get("carbon-black"), get("paper"), get("paper"))
        .unwrap_or_else(|e| panic!("{e}"))
}

/// `n` poses at 7 mm sweeping across line A's edge of the target body, as a waist seek
/// does: the path of one seek, cut as finely as `n` asks.
fn seek_path(n: usize) -> Vec<SensorPose> {
    (0..n)
        .map(|i| {
            let f = i as f64 / n.max(2) as f64;
            SensorPose {
                xy_mm: [150.0, -20.0 + 40.0 * f],
                height_mm: 7.0,
                baseline_rad: std::f64::consts::FRAC_PI_2,
            }
        })
        .collect()
}

fn renderer() -> Option<FluxRenderer> {
    match GpuContext::new().and_then(FluxRenderer::new) {
        Ok(r) => Some(r),
        Err(e) => {
            eprintln!("\n*** render benches: no GPU adapter ({e}); GPU benches skipped ***\n");
            None
        }
    }
}

fn gpu() -> Option<FluxBackend> {
    renderer().map(|r| FluxBackend::Gpu(Box::new(r)))
}

fn throughput(c: &mut Criterion) {
    let config = SensorConfig::default();
    let art = std::sync::Arc::new(artwork());
    let sizes: &[usize] = if full_run() {
        &[1, 64, 4096, 65_536]
    } else {
        &[1, 64]
    };
    if let Some(mut b) = gpu() {
        if let Some(a) = b.adapter() {
            eprintln!("render benches: GPU adapter {a}");
        }
        let scene = b
            .prepare(Scene::Artwork(art.clone()))
            .unwrap_or_else(|e| panic!("{e}"));
        eprintln!("render/gpu: {}", b.method(&config, &scene));
        // The tables are built and uploaded at the first batch: not measured.
        let _ = b.flux(&config, &scene, &seek_path(1));
        let mut g = c.benchmark_group("render/gpu");
        g.sample_size(10);
        for &n in sizes {
            let poses = seek_path(n);
            g.throughput(Throughput::Elements(n as u64));
            g.bench_with_input(BenchmarkId::new("flux, T artwork", n), &poses, |bch, p| {
                bch.iter(|| {
                    b.flux(&config, &scene, black_box(p))
                        .unwrap_or_else(|e| panic!("{e}"))
                })
            });
        }
        g.finish();
    }
    if let Some(mut r) = renderer() {
        // The cell method itself (64 × 64 cells per pose, exact texel means), as the
        // GPU backend runs it over greyscale artwork.
        let a = &art.raster;
        let texture = r
            .upload(a.width, a.height, &a.grey, a.top_left_mm, a.mm_per_px)
            .unwrap_or_else(|e| panic!("{e}"));
        let print = Print {
            ink: art.ink,
            paper: art.paper,
            outside: art.outside,
        };
        let mut g = c.benchmark_group("render/gpu_cells");
        g.sample_size(10);
        for &n in sizes.iter().filter(|&&n| n <= 4096) {
            let poses = seek_path(n);
            g.throughput(Throughput::Elements(n as u64));
            g.bench_with_input(BenchmarkId::new("flux, T artwork", n), &poses, |bch, p| {
                bch.iter(|| {
                    r.flux(&config, &texture, print, black_box(p))
                        .unwrap_or_else(|e| panic!("{e}"))
                })
            });
        }
        g.finish();
    }
    let mut b = FluxBackend::Cpu(Default::default());
    let scene = b
        .prepare(Scene::Artwork(art.clone()))
        .unwrap_or_else(|e| panic!("{e}"));
    // The tables are built at the first batch: not part of the measurement.
    let _ = b.flux(&config, &scene, &seek_path(1));
    let mut g = c.benchmark_group("render/cpu_fast");
    g.sample_size(10);
    for &n in sizes {
        let poses = seek_path(n);
        g.throughput(Throughput::Elements(n as u64));
        g.bench_with_input(BenchmarkId::new("flux, T artwork", n), &poses, |bch, p| {
            bch.iter(|| {
                b.flux(&config, &scene, black_box(p))
                    .unwrap_or_else(|e| panic!("{e}"))
            })
        });
    }
    g.finish();
    let mut g = c.benchmark_group("render/cpu_reference_all_cores");
    g.sample_size(10);
    let n = if full_run() { 64 } else { 2 };
    let poses = seek_path(n);
    g.throughput(Throughput::Elements(n as u64));
    for (name, settings) in [
        ("default settings", IntegratorSettings::default()),
        ("at the GPU's accuracy", IntegratorSettings::coarse()),
    ] {
        g.bench_with_input(BenchmarkId::new(name, n), &poses, |bch, p| {
            bch.iter(|| flux_many_with(&config, black_box(p), &*art, &settings))
        });
    }
    g.finish();
}

/// One seek end to end: the flux along a 200-pose path and the trigger state at each
/// pose, as the simulated rig answers a seek.
fn seek(c: &mut Criterion) {
    let config = SensorConfig::default();
    let sensor = Sensor::new(config.clone()).unwrap_or_else(|e| panic!("{e}"));
    let art = std::sync::Arc::new(artwork());
    let poses = seek_path(if full_run() { 200 } else { 8 });
    let first_fired = |flux: &[f64]| {
        let mut t = sensor.trigger();
        flux.iter().position(|f| t.update(sensor.signal_v(*f)))
    };
    let mut g = c.benchmark_group("render/seek_path_200_poses");
    g.sample_size(10);
    for (name, backend) in [
        ("reference", Some(FluxBackend::Reference)),
        ("cpu", Some(FluxBackend::Cpu(Default::default()))),
        ("gpu", gpu()),
    ] {
        let Some(mut b) = backend else { continue };
        let scene = b
            .prepare(Scene::Artwork(art.clone()))
            .unwrap_or_else(|e| panic!("{e}"));
        let _ = b.flux(&config, &scene, &seek_path(1));
        g.bench_function(name, |bch| {
            bch.iter(|| {
                let f = b
                    .flux(&config, &scene, black_box(&poses))
                    .unwrap_or_else(|e| panic!("{e}"));
                first_fired(&f)
            })
        });
    }
    g.finish();
}

criterion_group!(benches, throughput, seek);
criterion_main!(benches);
