//! The CPU reference integrator: one flux evaluation over a uniform plane and across an
//! edge, and a trigger-height search (a calibration); the fast flux's tables and its
//! flux per pose over the T.

use std::hint::black_box;

use coincide_sensor::{flux, EdgeSurface, FastFlux, Sensor, SensorConfig, SensorPose, Uniform};
use criterion::{criterion_group, criterion_main, Criterion};

fn reference(c: &mut Criterion) {
    let config = SensorConfig::default();
    let pose = SensorPose::at_height(8.0);
    let mut g = c.benchmark_group("sensor/cpu_reference");
    g.sample_size(20);
    g.bench_function("flux, uniform plane, 8 mm, disk aperture", |b| {
        b.iter(|| flux(&config, black_box(&pose), &Uniform(0.85)))
    });
    let edge = EdgeSurface {
        point: [0.5, 0.0],
        normal_deg: 0.0,
        dark: 0.05,
        light: 0.85,
    };
    g.bench_function("flux, straight edge, 8 mm, disk aperture", |b| {
        b.iter(|| flux(&config, black_box(&pose), &edge))
    });
    let sensor = Sensor::new(config.clone()).unwrap_or_else(|e| panic!("{e}"));
    g.bench_function("trigger height over white (scan + bisection)", |b| {
        b.iter(|| sensor.trigger_height_mm(black_box(0.85)))
    });
    g.finish();
}

/// The fast flux (edge integrals of tabulated kernels) over the rendered T's outline:
/// building the tables once, and the flux of a batch of 4,096 poses near the T's edges
/// (one thread), so the time per pose is the batch's time / 4,096.
fn fast(c: &mut Criterion) {
    let config = SensorConfig::default();
    let raster =
        coincide_artwork::render(&coincide_target::TargetDescriptor::teachmover_t(), 300.0)
            .unwrap_or_else(|e| panic!("{e}"));
    let outline = raster.ink_outline();
    let mut g = c.benchmark_group("sensor/fast");
    g.sample_size(10);
    g.bench_function("tables, 2 to 16 mm", |b| {
        b.iter(|| FastFlux::new(black_box(&config), 2.0, 16.0))
    });
    let fast = FastFlux::new(&config, 2.0, 16.0).unwrap_or_else(|e| panic!("{e}"));
    let prepared = fast.prepare(&outline);
    // Poses near the T's edges: points spread evenly along its outline (by length),
    // moved up to 3 mm off it either way, 4 to 12 mm up, at any azimuth.
    let poses = coincide_benches::near_the_outline(&outline, 4096);
    g.throughput(criterion::Throughput::Elements(poses.len() as u64));
    g.bench_function("flux of 4096 poses near the T's edges, 1 thread", |b| {
        b.iter(|| {
            poses
                .iter()
                .map(|p| fast.flux_w(p, &prepared, 0.05, 0.85).unwrap_or(0.0))
                .sum::<f64>()
        })
    });
    g.finish();
}

criterion_group!(benches, reference, fast);
criterion_main!(benches);
