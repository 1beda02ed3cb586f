//! A simulated sensor and print that are not the configured ones (`--true-sensor`,
//! `--true-inks`, the `true-*` sweeps), the versioned calibration file
//! (`--compensation FILE`) and its refusals, and the three-way studies (calibrated,
//! model-only, none).

use coincide_tests::{coincide, coincide_json, json, scratch_dir};
use serde_json::Value;

/// The other package: 4.2 mm separation, a 12 mm crossing, exponents 14 and 8
/// (the reference sensor: 5 mm, 10 mm, 20 and 10).
const OTHER_PACKAGE: &str = "[geometry]\nseparation_mm = 4.2\ncrossing_distance_mm = 12.0\n[emitter]\nexponent = 14.0\n[receiver]\nexponent = 8.0\n";

fn write(dir: &std::path::Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.to_str().unwrap().to_owned()
}

fn init_json(extra: &[&str]) -> Value {
    let mut args = vec![
        "init",
        "--rig",
        "sim",
        "--backend",
        "cpu",
        "--format",
        "json",
    ];
    args.extend_from_slice(extra);
    coincide_json(&args)
}

/// The engine's settings less the trigger's thresholds, which are the rig's own
/// electronics (the operator set them on the robot's sensor; the engine reads its switches
/// through them: `--signal edges`), checked to be the simulated sensor's.
fn engine_told(run: &Value) -> Value {
    let mut engine = run["engine"].clone();
    let thresholds = engine["edge_model"]["signal_thresholds_v"].take();
    assert_eq!(
        thresholds[0], run["sensor"]["v_on"],
        "the rig's own threshold"
    );
    assert_eq!(
        thresholds[1], run["sensor"]["v_off"],
        "the rig's own threshold"
    );
    engine
}

fn error_x(v: &Value) -> f64 {
    v["error_um"]["x"].as_f64().unwrap()
}

/// The true sensor moves where the simulated arm stops and so the final error; the
/// engine's settings (edge model, sensing floor, trigger height, margins) are those of
/// the run without `--true-sensor`, key for key, and not those of a run configured with
/// that sensor. The report says what differs, and describes both sensors.
#[test]
fn a_true_sensor_moves_the_error_and_the_engine_keeps_the_configured_one() {
    let dir = scratch_dir("truth-sensor");
    let other = write(&dir, "other.toml", OTHER_PACKAGE);
    let matched = init_json(&[]);
    let truth = init_json(&["--true-sensor", &other]);
    let configured = init_json(&["--sensor-file", &other]);
    // The engine is told the configured sensor only.
    assert_eq!(engine_told(&truth), engine_told(&matched));
    assert_ne!(
        configured["engine"]["edge_model"],
        matched["engine"]["edge_model"]
    );
    // The simulation's sensor is the true one, calibrated over its paper at h.
    assert_eq!(truth["sensor"]["config"]["emitter"]["exponent"], 14.0);
    assert_eq!(truth["sensor"]["config"], configured["sensor"]["config"]);
    assert_eq!(truth["sensor"]["v_on"], configured["sensor"]["v_on"]);
    assert_eq!(
        truth["truth"]["configured"]["config"],
        matched["sensor"]["config"]
    );
    assert!(matched.get("truth").is_none(), "{}", matched["truth"]);
    let d: Vec<&str> = truth["truth"]["differences"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    assert_eq!(
        d,
        [
            "emitter exponent 14 (configured 20)",
            "receiver exponent 8 (configured 10)",
            "separation (mm) 4.2 (configured 5)",
            "crossing distance (mm) 12 (configured 10)"
        ]
    );
    // The edges move: the reported pose is not where the hand is by more than the
    // matched run's error and two half-steps of hand motion (2 × 0.27 mm).
    let (xm, xt, xc) = (error_x(&matched), error_x(&truth), error_x(&configured));
    assert!(
        (xt - xm).abs() > 100.0 && xc.abs() < 250.0,
        "x error: matched {xm}, true sensor {xt}, configured with it {xc} µm"
    );
    // The text report says so.
    let (code, text, err) = coincide(&[
        "init",
        "--rig",
        "sim",
        "--backend",
        "cpu",
        "--true-sensor",
        &other,
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(
        text.contains("truth        the simulated sensor is not the configured one")
            && text.contains("emitter exponent 14 (configured 20)"),
        "{text}"
    );
}

/// True inks: the simulated print's paper and ink, the threshold set over that paper
/// (the sensor fires at h over it: no trigger-height offset for the engine to miss),
/// the engine still the configured paper's.
#[test]
fn true_inks_are_the_simulations_and_its_threshold_is_set_over_its_paper() {
    let dir = scratch_dir("truth-inks");
    let inks = write(&dir, "inks.toml", "paper = 0.75\ncarbon-black = 0.12\n");
    let matched = init_json(&[]);
    let truth = init_json(&["--true-inks", &inks]);
    assert_eq!(engine_told(&truth), engine_told(&matched));
    assert_eq!(truth["sensor"]["paper_reflectance"], 0.75);
    assert_eq!(truth["sensor"]["ink_reflectance"], 0.12);
    assert_eq!(truth["truth"]["configured"]["paper_reflectance"], 0.85);
    // V_on is the signal at h over the paper it is set over, R·(r·(ρ·G(h) + crosstalk)
    // + dark): the two thresholds' ratio is the papers' to within the small offsets
    // (1.3e-5 for the reference sensor), not the 1 of a threshold set over one card.
    let (vt, vc) = (
        truth["sensor"]["v_on"].as_f64().unwrap(),
        truth["truth"]["configured"]["v_on"].as_f64().unwrap(),
    );
    assert!(
        ((vt / vc) / (0.75 / 0.85) - 1.0).abs() < 1e-3,
        "{vt} / {vc}"
    );
    // Set over its own paper, the sensor fires at h: y within the half-steps' spread,
    // where a threshold set over 0.85 and used over 0.75 leaves −0.9 mm (README).
    let y = truth["error_um"]["y"].as_f64().unwrap();
    assert!(y.abs() < 150.0, "y {y} µm");
}

/// `--true-*` is refused, exit 2 and saying why, with the analytic rig, the ideal
/// sensor and the live rig.
#[test]
fn true_sensor_and_inks_are_refused_where_there_is_no_simulated_physical_sensor() {
    let dir = scratch_dir("truth-refused");
    let other = write(&dir, "other.toml", OTHER_PACKAGE);
    let inks = write(&dir, "inks.toml", "paper = 0.8\n");
    for (args, says) in [
        (vec!["init", "--true-sensor", &other], "analytic rig"),
        (
            vec!["init", "--rig", "analytic", "--true-inks", &inks],
            "analytic rig",
        ),
        (
            vec![
                "init",
                "--rig",
                "sim",
                "--sensor",
                "ideal",
                "--true-sensor",
                &other,
            ],
            "ideal sensor",
        ),
        (
            vec![
                "init",
                "--rig",
                "live",
                "--port",
                "/dev/null",
                "--true-inks",
                &inks,
            ],
            "--true-inks is for a simulated rig",
        ),
    ] {
        let (code, _, err) = coincide(&args);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(err.contains(says), "{args:?}: {err}");
    }
}

/// The model's edge model, and a calibration file for the reference sensor on the
/// default target holding it.
fn calibration(dir: &std::path::Path) -> (Value, coincide_run::CalibrationFile) {
    use coincide_run::calibration::{
        CalibrationFile, CalibrationIdentity, Measured, Measurement, Measurement2,
    };
    let model = init_json(&[]);
    let mut edge: coincide_engine::EdgeModel =
        serde_json::from_value(model["engine"]["edge_model"].clone()).unwrap();
    edge.source = "calibration".into();
    let mut file = CalibrationFile::new(
        CalibrationIdentity::of(
            None,
            "the reference sensor",
            &coincide_target::TargetDescriptor::teachmover_t(),
        ),
        edge,
        Measured {
            paper_reflectance: Some(Measurement {
                value: 0.851,
                standard_error: 0.002,
            }),
            ink_reflectance: Some(Measurement {
                value: 0.05,
                standard_error: 0.004,
            }),
            trigger_height_offset_mm: Some(Measurement {
                value: 0.01,
                standard_error: 0.02,
            }),
            mount_offset_mm: Some(Measurement2 {
                value: [0.0, 0.0],
                standard_error: [0.03, 0.03],
            }),
            residual_rms_v: Some(0.003),
            ..Measured::default()
        },
    );
    file.comment = "written by a test".into();
    let _ = dir;
    (model, file)
}

/// A calibration file written and read back through the command line is the edge model
/// it holds, the same run as the model; files for another sensor, another target or
/// from a future version are refused by `init`, `study` and `emulate` with exit 2,
/// naming the mismatch; a plain `[edge_model]` file still reads.
#[test]
fn a_calibration_file_round_trips_and_other_sensors_targets_and_versions_are_refused() {
    let dir = scratch_dir("truth-calibration");
    let (model, file) = calibration(&dir);
    let path = dir.join("cal.toml");
    file.write(&path).unwrap();
    assert_eq!(coincide_run::CalibrationFile::read(&path).unwrap(), file);
    let cal = path.to_str().unwrap();
    let given = init_json(&["--compensation", cal]);
    assert_eq!(
        given["engine"]["edge_model"]["source"],
        format!("file {cal}")
    );
    assert_eq!(given["registers"], model["registers"]);
    assert_eq!(given["fixed_point"], model["fixed_point"]);
    // The identity is of the configured sensor: the same sensor from a file (the
    // preset of the reference sensor, with its comments) passes.
    let reference = concat!(env!("CARGO_MANIFEST_DIR"), "/../sensors/reference.toml");
    init_json(&["--compensation", cal, "--sensor-file", reference]);

    let other = write(&dir, "other.toml", OTHER_PACKAGE);
    let mut target = coincide_target::TargetDescriptor::teachmover_t();
    target.line_b.k_mm += 2.0;
    let target = write(&dir, "target.toml", &target.to_toml());
    let future = write(
        &dir,
        "future.toml",
        &(file
            .to_toml()
            .unwrap()
            .replace("format_version = 1", "format_version = 2")
            + "\n[something_new]\nkey = 1\n"),
    );
    for (extra, says) in [
        (
            vec!["--compensation", cal, "--sensor-file", &other],
            "another sensor",
        ),
        (
            vec!["--compensation", cal, "--target", &target],
            "another target",
        ),
        (vec!["--compensation", &future], "format_version = 2"),
    ] {
        for command in [
            vec!["init", "--rig", "sim"],
            vec!["study", "repeatability", "--runs", "1"],
            vec!["emulate"],
        ] {
            let args: Vec<&str> = command.iter().chain(&extra).copied().collect();
            let (code, out, err) = coincide(&args);
            assert_eq!(code, 2, "{args:?}: {out}{err}");
            assert!(
                err.contains(says) && err.contains("--compensation"),
                "{args:?}: {err}"
            );
        }
    }
    // A plain [edge_model] file has no identity: accepted with any sensor, as before.
    let plain = coincide_run::compensation::EdgeModelFile {
        comment: String::new(),
        edge_model: file.edge_model.clone(),
    };
    let plain = write(&dir, "plain.toml", &plain.to_toml().unwrap());
    init_json(&["--compensation", &plain, "--sensor-file", &other]);
}

/// With a calibration file, a repeatability study runs each draw three ways: its rows'
/// `model_only` results are the study run with `--compensation model`, its
/// `uncompensated` the study with `none`, row for row; the summary, CSV and JSON show
/// the three; shards carry the column through `study merge`, and shard files without
/// it (older ones) still merge.
#[test]
fn a_three_way_study_shows_calibrated_model_only_and_none_side_by_side() {
    let dir = scratch_dir("truth-three-way");
    let (_, file) = calibration(&dir);
    let path = dir.join("cal.toml");
    file.write(&path).unwrap();
    let cal = path.to_str().unwrap();
    let other = write(&dir, "other.toml", OTHER_PACKAGE);
    let study = |compensation: &str, out: Option<&str>, shard: Option<&str>| {
        let mut args = vec![
            "study",
            "repeatability",
            "--runs",
            "6",
            "--backend",
            "cpu",
            "--seed",
            "5",
            "--true-sensor",
            &other,
            "--compensation",
            compensation,
            "--format",
            "json",
        ];
        if let Some(o) = out {
            args.extend(["--out", o]);
        }
        if let Some(s) = shard {
            args.extend(["--shard", s]);
        }
        let (code, out, err) = coincide(&args);
        assert_eq!(code, 0, "{args:?}: {err}");
        out
    };
    let whole_dir = dir.join("whole");
    let three = json(&study(cal, Some(whole_dir.to_str().unwrap()), None));
    let model = json(&study("model", None, None));
    let none = json(&study("none", None, None));
    for key in ["error_um", "joint_error_half_steps"] {
        assert_eq!(three["model_only"][key], model[key], "{key}");
        assert_eq!(three["uncompensated"][key], none[key], "{key}");
    }
    // The file holds the model of the configured sensor: calibrated and model-only
    // agree here, and both differ from none.
    assert_eq!(three["error_um"], three["model_only"]["error_um"]);
    assert_ne!(three["error_um"], three["uncompensated"]["error_um"]);
    assert!(model.get("model_only").is_none());
    // The CSV has the three, the model-only columns filled.
    let csv = std::fs::read_to_string(whole_dir.join("repeatability.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (ms, mx, ux) = (
        col("model_only_status"),
        col("model_only_error_x_um"),
        col("uncompensated_error_x_um"),
    );
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 6);
    for r in &rows {
        assert_eq!(r[ms], "ok", "{r:?}");
        assert!(
            r[mx].parse::<f64>().is_ok() && r[ux].parse::<f64>().is_ok(),
            "{r:?}"
        );
    }
    // The text shows the three.
    let (code, text, err) = coincide(&[
        "study",
        "repeatability",
        "--runs",
        "2",
        "--backend",
        "cpu",
        "--compensation",
        cal,
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(
        text.contains("compensation file")
            && text.contains("with compensation model")
            && text.contains("without compensation"),
        "{text}"
    );
    // Shards carry the column; the merge is the whole study.
    let shards = dir.join("shards");
    for s in ["0/2", "1/2"] {
        study(cal, Some(shards.to_str().unwrap()), Some(s));
    }
    let merged = coincide_json(&[
        "study",
        "merge",
        shards.to_str().unwrap(),
        "--format",
        "json",
    ]);
    for key in ["error_um", "model_only", "uncompensated"] {
        assert_eq!(merged[key], three[key], "{key}");
    }
    // Shard files without the column (written before it) merge, without it.
    for entry in std::fs::read_dir(&shards).unwrap() {
        let p = entry.unwrap().path();
        let text = std::fs::read_to_string(&p).unwrap();
        let old: Vec<String> = text
            .lines()
            .map(|l| {
                let mut v: Value = serde_json::from_str(l).unwrap();
                if let Some(o) = v.as_object_mut() {
                    o.remove("model_only");
                }
                v.to_string()
            })
            .collect();
        std::fs::write(&p, old.join("\n") + "\n").unwrap();
    }
    let merged = coincide_json(&[
        "study",
        "merge",
        shards.to_str().unwrap(),
        "--format",
        "json",
    ]);
    assert_eq!(merged["error_um"], three["error_um"]);
    assert!(merged.get("model_only").is_none());
    assert_eq!(merged["uncompensated"], three["uncompensated"]);
}

/// A `true-*` sweep changes only the simulation: at the configured value its runs are
/// those of a sweep that changes nothing (B_r at its default 5°), draw for draw; at
/// another value the errors move; the text says the value is the simulation's only.
#[test]
fn a_true_sweep_at_the_configured_value_changes_nothing() {
    let sweep = |param: &str, values: &str| {
        coincide_json(&[
            "study",
            "sweep",
            "--param",
            param,
            "--values",
            values,
            "--runs",
            "3",
            "--backend",
            "cpu",
            "--compensation",
            "none",
            "--format",
            "json",
        ])
    };
    let same = sweep("back-rotation", "5:5:1");
    // 3 mm moves the uncompensated release by about 0.13 mm: more than the half-steps
    // hide in three runs (4 mm, 0.09 mm, can land every run on the same half-steps).
    let truth = sweep("true-separation", "3:5:2");
    let (p0, p1) = (&truth["points"][0], &truth["points"][1]);
    assert_eq!(p1["value"], 5.0);
    assert_eq!(p1["error_um"], same["points"][0]["error_um"]);
    assert_ne!(p0["error_um"], p1["error_um"]);
    assert_eq!(truth["param"], "true separation (mm, simulation only)");
    let (code, text, err) = coincide(&[
        "study",
        "sweep",
        "--param",
        "true-paper",
        "--values",
        "0.75:0.95:0.2",
        "--runs",
        "1",
        "--backend",
        "cpu",
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(text.contains("changes only the simulated sensor"), "{text}");
    let (code, help, _) = coincide(&["study", "sweep", "--help"]);
    assert_eq!(code, 0);
    assert!(
        help.contains("true-emitter-exponent") && help.contains("simulation only"),
        "{help}"
    );
}

/// A run with a true sensor and inks records its specification (version 5) with both:
/// replayed, the engine makes the same requests; simulated again, the true sensor gives
/// the same final wrist (`replay --rig sim`), which a run without it would not.
#[test]
fn a_recorded_run_with_a_true_sensor_replays_and_resimulates() {
    let dir = scratch_dir("truth-record");
    let other = write(&dir, "other.toml", OTHER_PACKAGE);
    let inks = write(&dir, "inks.toml", "paper = 0.8\n");
    let rec = dir.join("run.h5");
    let rec = rec.to_str().unwrap();
    let run = init_json(&[
        "--true-sensor",
        &other,
        "--true-inks",
        &inks,
        "--record",
        rec,
    ]);
    assert_eq!(run["sensor"]["paper_reflectance"], 0.8);
    let recording = coincide_record::Recording::open(std::path::Path::new(rec)).unwrap();
    let spec: Value = json(&recording.header.run_json);
    assert_eq!(spec["spec_version"], coincide_run::RUN_SPEC_VERSION);
    assert_eq!(spec["true_sensor_config"]["emitter"]["exponent"], 14.0);
    assert_eq!(spec["true_inks"]["paper"], 0.8);
    for args in [vec!["replay", rec], vec!["replay", rec, "--rig", "sim"]] {
        let (code, out, err) = coincide(&args);
        assert_eq!(code, 0, "{args:?}: {out}{err}");
    }
}
