//! Edge compensation: the edge model the run library computes for the physical sensor,
//! against switch points found independently (the f64 reference integrator over an
//! exact half-plane, bisection), and what it does to a run.

use coincide_render::{FluxBackend, Scene};
use coincide_run::{Backend, RunSpec};
use coincide_sensor::{EdgeSurface, Sensor, SensorConfig, SensorPose};

use coincide_tests::{coincide, coincide_json, scratch_dir};

/// The reference sensor calibrated as the run library calibrates it: to fire at 8 mm
/// over the standard paper 0.85.
fn reference_sensor() -> Sensor {
    let mut c = SensorConfig::default();
    c.calibration.trigger_height_mm = 8.0;
    c.calibration.paper_reflectance = 0.85;
    Sensor::new(c).unwrap()
}

/// Where a fired sensor moving along `pose(s)` from `s0` to `s1` releases, by
/// bisection on the reference integrator (to 0.1 µm).
fn release(
    backend: &mut FluxBackend,
    sensor: &Sensor,
    scene: &coincide_render::PreparedScene,
    pose: &dyn Fn(f64) -> SensorPose,
    s0: f64,
    s1: f64,
) -> f64 {
    let mut held = |s: f64| {
        let f = backend.flux(sensor.config(), scene, &[pose(s)]).unwrap()[0];
        sensor.signal_v(f) >= sensor.v_off()
    };
    assert!(held(s0) && !held(s1), "no release between {s0} and {s1}");
    let (mut lo, mut hi) = (s0, s1);
    while (hi - lo).abs() > 1e-4 {
        let mid = 0.5 * (lo + hi);
        if held(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

#[test]
fn the_edge_model_matches_switch_points_found_independently_within_20_um() {
    // The model, as `init --rig sim` computes it (cpu backend, the T rendered at 300 dpi).
    let spec = RunSpec {
        backend: Backend::Cpu,
        ..RunSpec::default()
    };
    let (_, _, settings) = coincide_run::stepped_rig(&spec, false, &mut std::io::sink()).unwrap();
    let m = &settings.engine.edge_model;
    assert_eq!(m.source, "model");
    let sensor = reference_sensor();
    let mut backend = FluxBackend::Reference;
    // Over uniform paper the model's sensor fires at the calibrated height.
    assert!(
        m.trigger_height_offset_mm.abs() < 0.005,
        "{}",
        m.trigger_height_offset_mm
    );
    let (k, delta) = (140.0_f64, 5f64.to_radians());
    for face in [7.0, 7.999_023_437_5] {
        let i = m
            .face_heights_mm
            .iter()
            .position(|h| (h - face).abs() < 0.07)
            .unwrap();
        let face = m.face_heights_mm[i];
        // In the arm's plane (x radially out, the baseline along it) line A runs at
        // σδ from x through the waist axis (e = 0), the body on its σ side.
        let side = settings.target.line_a.body_side.sign();
        let alpha = side * delta;
        // Line B: p·(cos α, sin α) = K, the ink inside it; the elbow moves W inward.
        let line_b = backend
            .prepare(Scene::Edge(EdgeSurface {
                point: [k * alpha.cos(), k * alpha.sin()],
                normal_deg: alpha.to_degrees(),
                dark: 0.05,
                light: 0.85,
            }))
            .unwrap();
        let k_eff = k / delta.cos();
        let at = |s: f64| SensorPose {
            xy_mm: [k_eff + s, 0.0],
            height_mm: face,
            baseline_rad: 0.0,
        };
        let b = release(&mut backend, &sensor, &line_b, &at, 4.0, -4.0);
        // Line A, turned to the x axis: the body where σy > 0; the waist moves W toward
        // it on the arc of radius r, s short of the line on the free side.
        let line_a = backend
            .prepare(Scene::Edge(EdgeSurface {
                point: [0.0, 0.0],
                normal_deg: -90.0 * side,
                dark: 0.05,
                light: 0.85,
            }))
            .unwrap();
        let r = k_eff + 20.0;
        let along = |s: f64| {
            let theta = -side * s / r;
            SensorPose {
                xy_mm: [r * theta.cos(), r * theta.sin()],
                height_mm: face,
                baseline_rad: theta,
            }
        };
        let a = release(&mut backend, &sensor, &line_a, &along, 4.0, -4.0);
        eprintln!(
            "face {face:.4} mm: line A {:.4} (model {:.4}), line B {:.4} (model {:.4}) mm",
            a, m.line_a_mm[i], b, m.line_b_mm[i]
        );
        assert!(
            (m.line_b_mm[i] - b).abs() < 0.02,
            "line B {} vs {b}",
            m.line_b_mm[i]
        );
        assert!(
            (m.line_a_mm[i] - a).abs() < 0.02,
            "line A {} vs {a}",
            m.line_a_mm[i]
        );
    }
}

#[test]
fn compensation_none_model_and_a_file_are_what_the_engine_runs_with() {
    let run = |c: &str| {
        coincide_json(&[
            "init",
            "--rig",
            "sim",
            "--backend",
            "cpu",
            "--compensation",
            c,
            "--format",
            "json",
        ])
    };
    let none = run("none");
    let model = run("model");
    assert_eq!(none["engine"]["edge_model"]["source"], "none");
    assert_eq!(model["engine"]["edge_model"]["source"], "model");
    let (xn, xm) = (
        none["error_um"]["x"].as_f64().unwrap(),
        model["error_um"]["x"].as_f64().unwrap(),
    );
    // The uncompensated hand ends outside line B by the sensor's offset; compensated,
    // where the engine says, to the half-steps' spread.
    assert!(
        xn > 1000.0 && xm.abs() < 250.0,
        "x: none {xn}, model {xm} µm"
    );
    // The model written to a file and read back is the same model, the same run.
    let dir = scratch_dir("compensation-file");
    let file = dir.join("edge.toml");
    let written = coincide_run::compensation::EdgeModelFile {
        comment: "the model, written out".into(),
        edge_model: serde_json::from_value(model["engine"]["edge_model"].clone()).unwrap(),
    };
    std::fs::write(&file, written.to_toml().unwrap()).unwrap();
    let given = run(file.to_str().unwrap());
    let mut from_file = given["engine"]["edge_model"].clone();
    assert!(from_file["source"].as_str().unwrap().starts_with("file "));
    from_file["source"] = "model".into();
    assert_eq!(from_file, model["engine"]["edge_model"]);
    assert_eq!(given["registers"], model["registers"]);
    assert_eq!(given["fixed_point"], model["fixed_point"]);
    // A file that is not one is refused, naming it.
    std::fs::write(&file, "edge_model = 3\n").unwrap();
    let (code, _, err) = coincide(&[
        "init",
        "--rig",
        "sim",
        "--compensation",
        file.to_str().unwrap(),
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("edge.toml") && err.contains("edge_model"),
        "{err}"
    );
}

/// A study's uncompensated column is the study run with `--compensation none`, draw for
/// draw (same seeds, same noise and missed steps), and its compensated column is better.
#[test]
fn a_studys_side_by_side_runs_are_the_studies_run_each_way() {
    use coincide_run::study::repeatability::{self, RepeatabilitySpec};
    use coincide_run::study::{Shard, SimStudy, StudySpec};
    let study = |compensation| {
        let spec = RunSpec {
            backend: Backend::Cpu,
            compensation,
            ..RunSpec::default()
        };
        StudySpec::Repeatability(RepeatabilitySpec {
            sim: SimStudy {
                physical: spec.physical(),
                sensor: spec.sensor,
                start_deg: spec.start_deg,
                spread_deg: 2.0,
                travel_deg: 3.0,
                backlash_half_steps: 2,
                missed_step_probability: 0.002,
                seed: 21,
                settings: spec.settings,
                true_physical: None,
                true_mount_offset_mm: None,
            },
            runs: 12,
        })
        .run(Shard::ALL, false, &mut std::io::sink(), &mut |_, _| {})
        .unwrap()
    };
    let both = study(coincide_run::Compensation::Model);
    let none = study(coincide_run::Compensation::None);
    assert_eq!(both.rows.len(), 12);
    for (b, n) in both.rows.iter().zip(&none.rows) {
        assert_eq!(b.uncompensated.as_ref(), Some(&n.result), "run {}", b.index);
        assert!(n.uncompensated.is_none());
    }
    let s = repeatability::summarize(&both).unwrap();
    let (with, without) = (
        s.error_um.x.unwrap(),
        s.uncompensated.unwrap().error_um.x.unwrap(),
    );
    assert!(
        with.mean.abs() < 100.0 && without.mean > 1000.0,
        "{with:?} {without:?}"
    );
    let text = s.to_string();
    assert!(
        text.contains("compensation model") && text.contains("without compensation"),
        "{text}"
    );
}

/// The analog signal at each seek's switch (`--signal edges`) locates the switch between
/// the two half-steps that bracket it: the scatter of the final pose falls well below
/// what the half-step allows the bit alone (issue 22's bar: σ ≤ 25 µm in x and in y),
/// draw for draw on the same seeds.
#[test]
fn the_signal_locates_each_switch_between_half_steps() {
    use coincide_run::study::repeatability::{self, RepeatabilitySpec};
    use coincide_run::study::{Shard, SimStudy, StudySpec};
    let study = |signal| {
        let spec = RunSpec {
            backend: Backend::Cpu,
            signal,
            ..RunSpec::default()
        };
        let runs = StudySpec::Repeatability(RepeatabilitySpec {
            sim: SimStudy {
                physical: spec.physical(),
                sensor: spec.sensor,
                start_deg: spec.start_deg,
                spread_deg: 2.0,
                travel_deg: 3.0,
                backlash_half_steps: 2,
                missed_step_probability: 0.0,
                seed: 5,
                true_physical: None,
                true_mount_offset_mm: None,
                settings: spec.settings,
            },
            runs: 80,
        })
        .run(Shard::ALL, false, &mut std::io::sink(), &mut |_, _| {})
        .unwrap();
        repeatability::summarize(&runs).unwrap()
    };
    let edges = study(coincide_run::SignalUse::Edges);
    let bit = study(coincide_run::SignalUse::Bit);
    assert_eq!((edges.succeeded, bit.succeeded), (80, 80));
    let (ex, ey) = (edges.error_um.x.unwrap(), edges.error_um.y.unwrap());
    let (bx, by) = (bit.error_um.x.unwrap(), bit.error_um.y.unwrap());
    eprintln!("edges: x {ex:?}\n       y {ey:?}\nbit:   x {bx:?}\n       y {by:?}");
    assert!(ex.std <= 25.0 && ey.std <= 25.0, "edges: {ex:?} {ey:?}");
    assert!(
        ex.mean.abs() <= 30.0 && ey.mean.abs() <= 30.0,
        "edges: {ex:?} {ey:?}"
    );
    // The bit alone scatters by the half-step (σ ≈ 85 µm in x over 10,000 runs).
    assert!(bx.std > 2.0 * ex.std, "bit {bx:?} vs edges {ex:?}");
}
