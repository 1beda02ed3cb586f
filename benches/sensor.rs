//! The CPU reference integrator: one flux evaluation over a uniform plane and across an
//! edge, and a trigger-height search (a calibration).

use std::hint::black_box;

use coincide_sensor::{flux, EdgeSurface, Sensor, SensorConfig, SensorPose, Uniform};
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

criterion_group!(benches, reference);
criterion_main!(benches);
