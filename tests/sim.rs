//! The simulated rig with the physical sensor: the calibrated trigger height over white,
//! a whole initialization, and determinism.

use std::sync::Arc;

use coincide_arm::{ArmConfig, Joint, Joints};
use coincide_artwork::{ArtworkSurface, Raster};
use coincide_engine::{Actuators, Request, Rig, Seek, SeekOutcome, SteppedRig, Until};
use coincide_render::FluxBackend;
use coincide_sensor::{Sensor, SensorConfig};
use coincide_sim::PhysicalSensor;
use coincide_tests::{coincide, coincide_json, gpu_renderer};

/// A sheet of plain paper (ρ 0.85) under the whole reach of the arm.
fn white_sheet() -> Arc<ArtworkSurface> {
    let raster = Raster {
        width: 4,
        height: 4,
        top_left_mm: [-400.0, 400.0],
        mm_per_px: 200.0,
        grey: vec![255; 16],
    };
    Arc::new(ArtworkSurface::new(raster, 0.05, 0.85, 0.85).unwrap())
}

#[test]
fn over_white_the_physical_sensor_fires_at_the_calibrated_height_within_a_half_step() {
    let arm = ArmConfig::teachmover();
    let sensor = Sensor::new(SensorConfig::default()).unwrap();
    let phys = PhysicalSensor::new(sensor, FluxBackend::Reference, white_sheet(), 0.0).unwrap();
    let start = Joints::from_deg(-8.0, 38.0, 280.0);
    let mut rig =
        SteppedRig::with_sensor(arm.clone(), Box::new(phys), Actuators::default(), start).unwrap();
    let before = arm.sensor_face(&rig.truth_pose()).height_mm;
    let seek = Request::Seek(Seek {
        joint: Joint::Shoulder,
        // Down to about 5 mm (within the uniform table's heights; a sampled seek
        // evaluates its whole first block, here the whole path).
        delta_rad: -6f64.to_radians(),
        until: Until::Fired,
    });
    let obs = rig.execute(&seek).unwrap();
    assert!(obs.fired, "{obs:?}");
    assert!(
        matches!(obs.seek, Some(SeekOutcome::Found { .. })),
        "{obs:?}"
    );
    let pose = rig.truth_pose();
    let at = arm.sensor_face(&pose).height_mm;
    // One half-step of the shoulder lowers the face by this much here.
    let mut up = pose;
    up.shoulder_rad += 1.0 / arm.half_steps_per_rad.shoulder;
    let step = arm.sensor_face(&up).height_mm - at;
    eprintln!("fired at {at:.4} mm (from {before:.2} mm; a half-step is {step:.4} mm)");
    assert!(
        step > 0.0 && at <= 8.0 && at > 8.0 - step,
        "fired at {at} mm, half-step {step} mm"
    );
    // Every pose over the white sheet came from the uniform table: no batch besides it.
    let stats = rig.stats().unwrap();
    assert_eq!(stats.sensor_evaluations, 0, "{stats:?}");
}

fn sim_json(extra: &[&str]) -> serde_json::Value {
    let mut args = vec![
        "init",
        "--rig",
        "sim",
        "--backend",
        "gpu",
        "--format",
        "json",
    ];
    args.extend_from_slice(extra);
    coincide_json(&args)
}

#[test]
fn a_physical_initialization_is_repeatable_bit_for_bit_and_reports_its_costs() {
    if gpu_renderer("physical initialization").is_none() {
        return;
    }
    let extra = [
        "--seed",
        "7",
        "--backlash",
        "2",
        "--missed-steps",
        "0.002",
        "--compensation",
        "none",
    ];
    let mut a = sim_json(&extra);
    let mut b = sim_json(&extra);
    for k in [
        "seeks",
        "sensor_evaluations",
        "sensor_dispatches",
        "half_steps_moved",
    ] {
        assert!(a[k].as_u64().is_some_and(|v| v > 0), "{k}: {}", a[k]);
    }
    assert!(a["wall_time_s"].as_f64().is_some_and(|t| t > 0.0));
    assert_eq!(a["sensor"]["kind"], "physical");
    assert_eq!(a["sensor"]["backend"]["name"], "gpu");
    a["wall_time_s"] = 0.into();
    b["wall_time_s"] = 0.into();
    assert_eq!(a, b, "same seed, same run");
    // The physical sensor finds line B before its centre reaches it (the edge offset of
    // `sensor edge`): the hand ends outside the fixed point by about a millimetre or two,
    // and the cycles still settle, to the half-step (0.27 mm at the elbow).
    let x = a["error_um"]["x"].as_f64().unwrap();
    assert!((300.0..3000.0).contains(&x), "x error {x} µm");
    let ys: Vec<f64> = a["cycle_wrist_heights_mm"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    let last = ys[ys.len() - 1];
    assert!((ys[ys.len() - 2] - last).abs() < 0.6, "{ys:?}");
    // With the edge model (the default) the same run ends where the engine says, to a
    // fraction of the offset: the mean over runs is the repeatability study's.
    let mut compensated = extra.to_vec();
    compensated.truncate(extra.len() - 2);
    let m = sim_json(&compensated);
    let xm = m["error_um"]["x"].as_f64().unwrap();
    let ym = m["error_um"]["y"].as_f64().unwrap();
    assert!(
        xm.abs() < 250.0 && ym.abs() < 120.0,
        "compensated: {xm}, {ym} µm"
    );
    assert_eq!(m["engine"]["edge_model"]["source"], "model");
    // Another seed misses other steps: the registers end elsewhere.
    let c = sim_json(&["--seed", "8", "--backlash", "2", "--missed-steps", "0.02"]);
    let d = sim_json(&["--seed", "9", "--backlash", "2", "--missed-steps", "0.02"]);
    assert_ne!(c["registers"], d["registers"]);
}

#[test]
fn the_analytic_rig_refuses_the_physical_sensor() {
    let (code, _, err) = coincide(&["init", "--sensor", "physical"]);
    assert_eq!(code, 2);
    assert!(err.contains("--rig sim"), "{err}");
}

#[test]
fn the_repeatability_study_reports_its_statistics_and_repeats_itself() {
    let dir = coincide_tests::scratch_dir("repeatability");
    let d = dir.display().to_string();
    let args = [
        "study",
        "repeatability",
        "--runs",
        "40",
        "--seed",
        "3",
        "--sensor",
        "ideal",
        "--backlash",
        "3",
        "--format",
        "json",
        "--out",
        &d,
    ];
    let (code, out, err) = coincide(&args);
    assert_eq!(code, 0, "{err}");
    let j: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(j["runs"], 40);
    for axis in ["x", "y"] {
        let s = &j["error_um"][axis];
        let (mean, std, min, max) = (
            s["mean"].as_f64().unwrap(),
            s["std"].as_f64().unwrap(),
            s["min"].as_f64().unwrap(),
            s["max"].as_f64().unwrap(),
        );
        assert!(
            min <= mean && mean <= max && std >= 0.0 && std <= max - min,
            "{s}"
        );
    }
    // The ideal sensor on half-steps: within a few half-steps of the fixed point.
    for joint in ["waist", "shoulder", "elbow"] {
        let s = &j["joint_error_half_steps"][joint];
        assert!(
            s["max"].as_f64().unwrap().abs() <= 5.0 && s["min"].as_f64().unwrap().abs() <= 5.0,
            "{joint}: {s}"
        );
    }
    // The backlash shows: starts from either side give different ends.
    assert!(j["error_um"]["x"]["std"].as_f64().unwrap() > 0.0);
    assert_eq!(j["config"]["sim"]["backlash_half_steps"], 3);
    assert_eq!(
        (j["succeeded"].as_u64(), j["failed"].as_u64()),
        (Some(40), Some(0))
    );
    assert!(j["error_um"]["x"]["median"].is_f64());
    for f in [
        "repeatability.csv",
        "repeatability.json",
        "repeatability-x.png",
        "repeatability-y.png",
    ] {
        assert!(dir.join(f).is_file(), "{f}");
    }
    let csv = std::fs::read_to_string(dir.join("repeatability.csv")).unwrap();
    assert_eq!(csv.lines().count(), 41);
    // Same seed, same study.
    let (_, again, _) = coincide(&args);
    let mut a = j.clone();
    let mut b: serde_json::Value = serde_json::from_str(&again).unwrap();
    a["wall_time_s"] = 0.into();
    b["wall_time_s"] = 0.into();
    assert_eq!(a, b);
}

#[test]
fn a_study_with_no_runs_is_refused() {
    let (code, _, err) = coincide(&["study", "repeatability", "--runs", "0"]);
    assert_eq!(code, 2);
    assert!(err.contains("--runs"), "{err}");
}

#[test]
fn a_start_whose_step_2_would_take_the_sensor_below_its_window_is_refused() {
    // 11.8° from vertical: inside the report's B_o (17.25°) and the 1 mm clearance's
    // (16.1°), but step 2 would bring the face to 4.25 mm, below the physical sensor's
    // detection window (4.48 mm): white would read dark there, a false line B.
    let (code, _, err) = coincide(&[
        "init",
        "--rig",
        "sim",
        "--backend",
        "cpu",
        "--start",
        "elbow=281.8",
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("sensing floor") && err.contains("B_o = 11.0"),
        "{err}"
    );
    // The ideal sensor sees white at any height below h: the same start runs.
    let (code, _, err) = coincide(&[
        "init",
        "--rig",
        "sim",
        "--sensor",
        "ideal",
        "--start",
        "elbow=281.8",
    ]);
    assert_eq!(code, 0, "{err}");
}

#[test]
fn a_sweep_reports_each_value_beside_the_ideal_model() {
    let dir = coincide_tests::scratch_dir("sweep");
    let d = dir.display().to_string();
    let (code, out, err) = coincide(&[
        "study",
        "sweep",
        "--param",
        "trigger-height",
        "--values",
        "6:10:2",
        "--runs",
        "6",
        "--sensor",
        "ideal",
        "--format",
        "json",
        "--out",
        &d,
    ]);
    assert_eq!(code, 0, "{err}");
    let j: serde_json::Value = serde_json::from_str(&out).unwrap();
    let points = j["points"].as_array().unwrap();
    assert_eq!(points.len(), 3);
    for p in points {
        assert_eq!(p["runs"], 6, "{p}");
        // The analytic model converges to micrometres; the half-step rig does not.
        let model = p["model_error_um"]["x"].as_f64().unwrap();
        assert!(model.abs() < 1.0, "{p}");
        assert!(p["error_um"]["x"]["std"].as_f64().unwrap() > 0.0, "{p}");
    }
    for f in ["sweep.csv", "sweep.json", "sweep-x.png", "sweep-y.png"] {
        assert!(dir.join(f).is_file(), "{f}");
    }
    let (code, _, err) = coincide(&["study", "sweep", "--param", "k", "--values", "150:140:1"]);
    assert_eq!(code, 2);
    assert!(err.contains("--values"), "{err}");
}

/// One initialization with the physical sensor on the GPU, seeks sampled every
/// `stride` half-steps: the true end pose and the flux evaluations it took.
fn physical_init(r: coincide_render::FluxRenderer, stride: usize) -> (Joints, u64) {
    use coincide_engine::{run, Engine, EngineConfig};
    let arm = ArmConfig::teachmover();
    let target = coincide_target::TargetDescriptor::teachmover_t();
    let raster = coincide_artwork::render(&target, 300.0).unwrap();
    let art = Arc::new(ArtworkSurface::new(raster, 0.05, 0.85, 0.85).unwrap());
    let sensor = Sensor::new(SensorConfig::default()).unwrap();
    let mut phys = PhysicalSensor::new(sensor, FluxBackend::Gpu(Box::new(r)), art, 0.0).unwrap();
    phys.set_stride(stride);
    let start = Joints::from_deg(-8.0, 38.0, 278.0);
    let actuators = Actuators {
        backlash_half_steps: [2, 2, 2],
        ..Default::default()
    };
    let mut rig = SteppedRig::with_sensor(arm.clone(), Box::new(phys), actuators, start).unwrap();
    let config = EngineConfig {
        sensing_floor_mm: 4.73,
        ..Default::default()
    };
    let mut engine = Engine::new(arm, &target, config, start).unwrap();
    run(&mut engine, &mut rig, |_| {}).unwrap();
    (rig.truth_pose(), rig.stats().unwrap().sensor_evaluations)
}

#[test]
fn sampled_seeks_end_exactly_where_dense_seeks_do() {
    let (Some(a), Some(b)) = (gpu_renderer("sampled seeks"), gpu_renderer("sampled seeks")) else {
        return;
    };
    let (dense, dense_evals) = physical_init(a, 1);
    let (sampled, sampled_evals) = physical_init(b, coincide_sim::DEFAULT_STRIDE);
    assert_eq!(dense, sampled, "the same half-step, every joint");
    eprintln!("flux evaluations: dense {dense_evals}, sampled {sampled_evals}");
    assert!(
        sampled_evals * 2 < dense_evals,
        "{sampled_evals} vs {dense_evals}"
    );
}

#[test]
fn a_dead_sensor_from_the_lowest_start_of_the_region_stops_above_the_surface() {
    // The engine told the start region's box (its centre, uncertain by its half-widths);
    // the arm really at the region's lowest start (6° off line A, 10 mm up, 5 mm beyond
    // line B); the sensor dead. The trigger bit alone would read its silence as "still
    // high" and descend into the surface; the signal, which does not rise, stops it.
    let common = [
        "init",
        "--rig",
        "sim",
        "--start",
        "waist=-6,shoulder=41.72,elbow=274.89",
        "--start-uncertainty",
        "waist=4.25,shoulder=8.08,elbow=5.36",
        "--true-start",
        "waist=-6,shoulder=34.93,elbow=270",
        "--format",
        "json",
    ];
    let mut dead = common.to_vec();
    dead.push("--dead-sensor");
    let (code, out, err) = coincide(&dead);
    assert_eq!(code, 1, "{out}{err}");
    let j: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert!(
        j["error"].as_str().unwrap().contains("signal did not rise"),
        "{j}"
    );
    let p = &j["pose"];
    let pose = coincide_arm::Joints::from_deg(
        p["waist_deg"].as_f64().unwrap(),
        p["shoulder_deg"].as_f64().unwrap(),
        p["elbow_deg"].as_f64().unwrap(),
    );
    let face = coincide_arm::ArmConfig::teachmover()
        .sensor_face(&pose)
        .height_mm;
    assert!(face > 1.0, "the face stopped {face} mm up");
    // A working sensor from the same start finds the coincidence.
    let (code, out, err) = coincide(&common);
    assert_eq!(code, 0, "{out}{err}");
}
