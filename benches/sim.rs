//! One full simulated initialization (waist, 3 cycles) on the stepped rig: with the
//! ideal sensor, and with the physical sensor over the 300 dpi T artwork on the fast
//! CPU method and on the GPU renderer (lavapipe where there is no GPU). The sensor
//! (artwork, tables, pipeline) is made once and handed from run to run, as a study does.

use std::sync::Arc;

use coincide_arm::ArmConfig;
use coincide_artwork::{render, ArtworkSurface, Inks};
use coincide_benches::default_start;
use coincide_engine::{
    run, Actuators, Engine, EngineConfig, IdealSensor, PathSensor, Rig, SteppedRig,
};
use coincide_render::{FluxBackend, FluxRenderer, GpuContext};
use coincide_sensor::{Sensor, SensorConfig};
use coincide_sim::PhysicalSensor;
use coincide_target::TargetDescriptor;
use criterion::{criterion_group, criterion_main, Criterion};

/// One initialization with `sensor`; returns the sensor for the next run.
fn init(sensor: Box<dyn PathSensor>) -> Box<dyn PathSensor> {
    let arm = ArmConfig::teachmover();
    let target = TargetDescriptor::teachmover_t();
    let start = default_start();
    let mut rig = SteppedRig::with_sensor(arm.clone(), sensor, Actuators::default(), start)
        .unwrap_or_else(|e| panic!("{e}"));
    let mut engine =
        Engine::new(arm, &target, EngineConfig::default(), start).unwrap_or_else(|e| panic!("{e}"));
    run(&mut engine, &mut rig, |_| {}).unwrap_or_else(|e| panic!("{e}"));
    assert!(rig.stats().is_some());
    rig.into_sensor()
}

fn sim(c: &mut Criterion) {
    let mut g = c.benchmark_group("sim/full_init_3_cycles");
    g.sample_size(10);
    let target = TargetDescriptor::teachmover_t();
    let mut ideal: Option<Box<dyn PathSensor>> = Some(Box::new(
        coincide_engine::IdealPathSensor::new(IdealSensor::new(8.0), target.clone()),
    ));
    g.bench_function("ideal sensor", |b| {
        b.iter(|| ideal = ideal.take().map(init))
    });
    let inks = Inks::default();
    let get = |n: &str| inks.get(n).unwrap_or_else(|e| panic!("{e}"));
    let raster = render(&target, 300.0).unwrap_or_else(|e| panic!("{e}"));
    let art = Arc::new(
        ArtworkSurface::new(raster, get("carbon-black"), get("paper"), get("paper"))
            .unwrap_or_else(|e| panic!("{e}")),
    );
    let physical = |backend: FluxBackend| -> Option<Box<dyn PathSensor>> {
        let sensor = Sensor::new(SensorConfig::default()).unwrap_or_else(|e| panic!("{e}"));
        let phys = PhysicalSensor::new(sensor, backend, art.clone(), 0.0)
            .unwrap_or_else(|e| panic!("{e}"));
        Some(Box::new(phys))
    };
    let mut phys = physical(FluxBackend::Cpu(Default::default()));
    g.bench_function("physical sensor, cpu (edge integrals)", |b| {
        b.iter(|| phys = phys.take().map(init))
    });
    match GpuContext::new().and_then(FluxRenderer::new) {
        Ok(r) => {
            let mut phys = physical(FluxBackend::Gpu(Box::new(r)));
            g.bench_function("physical sensor, gpu renderer", |b| {
                b.iter(|| phys = phys.take().map(init))
            });
        }
        Err(e) => {
            eprintln!("\n*** sim bench: no GPU adapter ({e}); physical-sensor bench skipped ***\n")
        }
    }
    g.finish();
}

/// `--compensation model`: the edge model of the physical sensor on the cpu backend
/// (step 1, then lines A and B at 25 face heights each, bracketed in rounds of 16 poses),
/// the tables warm, as a study's second value or a run after the first finds them.
fn edge_model(c: &mut Criterion) {
    let mut g = c.benchmark_group("sim/edge_model");
    g.sample_size(10);
    let target = TargetDescriptor::teachmover_t();
    let inks = Inks::default();
    let get = |n: &str| inks.get(n).unwrap_or_else(|e| panic!("{e}"));
    let raster = render(&target, 300.0).unwrap_or_else(|e| panic!("{e}"));
    let art = Arc::new(
        ArtworkSurface::new(raster, get("carbon-black"), get("paper"), get("paper"))
            .unwrap_or_else(|e| panic!("{e}")),
    );
    let sensor = Sensor::new(SensorConfig::default()).unwrap_or_else(|e| panic!("{e}"));
    let mut phys = PhysicalSensor::new(sensor, FluxBackend::Cpu(Default::default()), art, 0.0)
        .unwrap_or_else(|e| panic!("{e}"));
    let settings = coincide_run::Settings::default();
    g.bench_function("model, cpu", |b| {
        b.iter(|| {
            coincide_run::compensation::model_edge_model(&mut phys, &settings, &target)
                .unwrap_or_else(|e| panic!("{e}"))
        })
    });
    g.finish();
}

criterion_group!(benches, sim, edge_model);
criterion_main!(benches);
