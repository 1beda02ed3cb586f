//! The backends side by side, in one run (the README's performance table):
//!
//! - flux per pose over the 300 dpi T artwork, poses spread along its outline (within
//!   3 mm of it, 4 to 12 mm up, any azimuth): `reference` (the f64 integrator, all
//!   cores), `cpu` (edge integrals, all cores), `gpu` (the backend as `--backend gpu`
//!   runs it) and the renderer's cell method (64² cells a pose);
//! - one physical initialization on the stepped rig (the sensor made once, as a study
//!   does), on `cpu` and on `gpu`;
//! - a whole 1,000-run physical repeatability study on `cpu` (its set-up included:
//!   artwork, calibration, tables), as `coincide study repeatability --runs 1000` runs it.
//!
//! `cargo bench --bench backends` runs the full sizes; under `cargo test --benches` each
//! routine runs once at small sizes.

use std::hint::black_box;
use std::sync::Arc;

use coincide_artwork::{render, ArtworkSurface, Inks};
use coincide_engine::{run, Actuators, Engine, EngineConfig, PathSensor, SteppedRig};
use coincide_render::{Backend, FluxBackend, FluxRenderer, GpuContext, Print, Scene};
use coincide_run::study::repeatability::RepeatabilitySpec;
use coincide_run::study::{Shard, SimStudy, StudySpec};
use coincide_run::RunSpec;
use coincide_sensor::{Sensor, SensorConfig, SensorPose};
use coincide_sim::PhysicalSensor;
use coincide_target::TargetDescriptor;
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};

fn full_run() -> bool {
    std::env::args().any(|a| a == "--bench")
}

fn artwork() -> Arc<ArtworkSurface> {
    let inks = Inks::default();
    let get = |n: &str| inks.get(n).unwrap_or_else(|e| panic!("{e}"));
    let raster = render(&TargetDescriptor::teachmover_t(), 300.0).unwrap_or_else(|e| panic!("{e}"));
    Arc::new(
        ArtworkSurface::new(raster, get("carbon-black"), get("paper"), get("paper"))
            .unwrap_or_else(|e| panic!("{e}")),
    )
}

fn poses(art: &ArtworkSurface, n: usize) -> Vec<SensorPose> {
    coincide_benches::near_the_outline(&art.raster.ink_outline(), n)
}

fn gpu() -> Option<FluxBackend> {
    match FluxBackend::open(Backend::Gpu) {
        Ok((b, _)) => Some(b),
        Err(e) => {
            eprintln!("\n*** backends bench: no GPU adapter ({e}); GPU rows skipped ***\n");
            None
        }
    }
}

fn flux_per_pose(c: &mut Criterion) {
    let config = SensorConfig::default();
    let art = artwork();
    let mut g = c.benchmark_group("backends/flux_per_pose");
    g.sample_size(10);
    let (reference_n, fast_n, cells_n) = if full_run() {
        (16, vec![4096, 65_536], 4096)
    } else {
        (1, vec![16], 4)
    };
    let mut runs: Vec<(&str, FluxBackend, Vec<usize>)> = vec![
        ("reference", FluxBackend::Reference, vec![reference_n]),
        ("cpu", FluxBackend::Cpu(Default::default()), fast_n.clone()),
    ];
    if let Some(b) = gpu() {
        runs.push(("gpu", b, fast_n));
    }
    for (name, mut b, sizes) in runs {
        let scene = b
            .prepare(Scene::Artwork(art.clone()))
            .unwrap_or_else(|e| panic!("{e}"));
        // Tables, outlines and pipelines are made before the measurement.
        let warm = poses(&art, 64);
        let _ = b.flux(&config, &scene, &warm);
        for n in sizes {
            let p = poses(&art, n);
            g.throughput(Throughput::Elements(n as u64));
            g.bench_with_input(BenchmarkId::new(name, n), &p, |bch, p| {
                bch.iter(|| {
                    b.flux(&config, &scene, black_box(p))
                        .unwrap_or_else(|e| panic!("{e}"))
                })
            });
        }
    }
    // The renderer's cell method, as it answers greyscale artwork.
    if let Ok(mut r) = GpuContext::new().and_then(FluxRenderer::new) {
        let a = &art.raster;
        let texture = r
            .upload(a.width, a.height, &a.grey, a.top_left_mm, a.mm_per_px)
            .unwrap_or_else(|e| panic!("{e}"));
        let print = Print {
            ink: art.ink,
            paper: art.paper,
            outside: art.outside,
        };
        let p = poses(&art, cells_n);
        g.throughput(Throughput::Elements(cells_n as u64));
        g.bench_with_input(BenchmarkId::new("gpu cells", cells_n), &p, |bch, p| {
            bch.iter(|| {
                r.flux(&config, &texture, print, black_box(p))
                    .unwrap_or_else(|e| panic!("{e}"))
            })
        });
    }
    g.finish();
}

/// One initialization with `sensor`; returns the sensor for the next run.
fn init(sensor: Box<dyn PathSensor>) -> Box<dyn PathSensor> {
    let arm = coincide_arm::ArmConfig::teachmover();
    let target = TargetDescriptor::teachmover_t();
    let start = coincide_benches::default_start();
    let mut rig = SteppedRig::with_sensor(arm.clone(), sensor, Actuators::default(), start)
        .unwrap_or_else(|e| panic!("{e}"));
    let mut engine =
        Engine::new(arm, &target, EngineConfig::default(), start).unwrap_or_else(|e| panic!("{e}"));
    run(&mut engine, &mut rig, |_| {}).unwrap_or_else(|e| panic!("{e}"));
    rig.into_sensor()
}

fn physical_init(c: &mut Criterion) {
    let art = artwork();
    let mut g = c.benchmark_group("backends/physical_init");
    g.sample_size(10);
    let mut backends = vec![("cpu", FluxBackend::Cpu(Default::default()))];
    if let Some(b) = gpu() {
        backends.push(("gpu", b));
    }
    for (name, b) in backends {
        let sensor = Sensor::new(SensorConfig::default()).unwrap_or_else(|e| panic!("{e}"));
        let phys =
            PhysicalSensor::new(sensor, b, art.clone(), 0.0).unwrap_or_else(|e| panic!("{e}"));
        // The first run builds the tables its heights need: before the measurement.
        let mut phys: Option<Box<dyn PathSensor>> = Some(init(Box::new(phys)));
        g.bench_function(name, |bch| bch.iter(|| phys = phys.take().map(init)));
    }
    g.finish();
}

fn study(c: &mut Criterion) {
    let runs = if full_run() { 1000 } else { 2 };
    let spec = RunSpec {
        backend: Backend::Cpu,
        ..RunSpec::default()
    };
    let study = StudySpec::Repeatability(RepeatabilitySpec {
        sim: SimStudy {
            physical: spec.physical(),
            sensor: spec.sensor,
            start_deg: spec.start_deg,
            spread_deg: 2.0,
            travel_deg: 3.0,
            backlash_half_steps: spec.backlash_half_steps,
            missed_step_probability: 0.0,
            seed: 4,
            settings: spec.settings,
            true_physical: None,
            true_mount_offset_mm: None,
        },
        runs,
    });
    let mut g = c.benchmark_group("backends/study");
    g.sample_size(10);
    g.bench_function(
        BenchmarkId::new("repeatability, physical, cpu", runs),
        |bch| {
            bch.iter(|| {
                study
                    .run(Shard::ALL, false, &mut std::io::sink(), &mut |_, _| {})
                    .unwrap_or_else(|e| panic!("{e}"))
            })
        },
    );
    g.finish();
}

criterion_group!(benches, flux_per_pose, physical_init, study);
criterion_main!(benches);
