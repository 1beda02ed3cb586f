//! `coincide calibrate` (issue 22): on a robot whose sensor is not the configured model,
//! the calibration brings the initialization's bias from over 100 µm to within the bar,
//! simulated and over the live protocol; and what it refuses.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use coincide_arm::ArmConfig;
use coincide_engine::SteppedRig;
use coincide_live::{pty, Emulator, EmulatorReport, Faults, Hostile, LiveConfig};
use coincide_run::RunSpec;
use coincide_sensor::SensorConfig;
use coincide_tests::{coincide, coincide_json, json, scratch_dir};

/// The reference sensor with a narrower emitter (exponent 26, not 20): its line-B release
/// at the trigger height lies 0.17 mm nearer the line than the model's.
fn narrow_emitter() -> SensorConfig {
    let mut c = SensorConfig::default();
    c.emitter.exponent = 26.0;
    c
}

fn write_sensor(dir: &std::path::Path, c: &SensorConfig) -> String {
    let p = dir.join("true-sensor.toml");
    std::fs::write(&p, c.to_toml()).unwrap();
    p.to_str().unwrap().to_string()
}

fn error_um(report: &serde_json::Value) -> (f64, f64) {
    (
        report["error_um"]["x"].as_f64().unwrap(),
        report["error_um"]["y"].as_f64().unwrap(),
    )
}

#[test]
fn calibrating_a_robot_whose_emitter_is_not_the_model_brings_its_bias_within_30_um() {
    let dir = scratch_dir("calibrate-sim");
    let truth = write_sensor(&dir, &narrow_emitter());
    let file = dir.join("cal.toml");
    let f = file.to_str().unwrap();
    let (code, out, err) = coincide(&[
        "calibrate",
        "--true-sensor",
        &truth,
        "--out",
        f,
        "--format",
        "json",
    ]);
    assert_eq!(code, 0, "{err}");
    let cal = json(&out);
    // The printed calibration reads back as its type.
    let _: coincide_run::calibrate::Calibration =
        crate::roundtrip::round_trips("calibrate", cal.clone());
    // The plan came first, on stderr, and its motion is within two minutes.
    assert!(
        err.contains("calibration plan (before anything moves)"),
        "{err}"
    );
    let motion = cal["plan"]["motion_s"].as_f64().unwrap();
    assert!(motion > 10.0 && motion <= 120.0, "{motion} s");
    // The plan holds what was carried out, to 10 %.
    let moved =
        cal["half_steps_moved"].as_f64().unwrap() + cal["init_half_steps_moved"].as_f64().unwrap();
    let speed = cal["plan"]["half_steps_per_s"].as_f64().unwrap();
    assert!(
        moved / speed <= 1.1 * motion,
        "moved {moved} half-steps, planned {motion} s"
    );
    // The ink is the carbon black (0.05) on the paper (0.85), the dark level small.
    let ratio = cal["ink_to_paper"].as_f64().unwrap();
    assert!((ratio - 0.05 / 0.85).abs() < 0.01, "ink/paper {ratio}");
    // Every scan fitted the lines within the floor; the mount offset along the arm's
    // plane is named undetermined (the footprint's asymmetry is not separable from it).
    assert!(cal["residual_rms_um"].as_f64().unwrap() < 5.0, "{out}");
    assert_eq!(
        cal["fit"]["undetermined"],
        serde_json::json!(["mount_offset_x_um"])
    );
    let text = std::fs::read_to_string(&file).unwrap();
    assert!(text.starts_with("format_version = 1"), "{text}");
    assert!(text.contains("source = \"calibrate\""), "{text}");

    let run = |compensation: &str| {
        coincide_json(&[
            "init",
            "--rig",
            "sim",
            "--true-sensor",
            &truth,
            "--compensation",
            compensation,
            "--format",
            "json",
        ])
    };
    // The model alone misplaces line B's release: the bias is well over 100 µm.
    let (mx, _) = error_um(&run("model"));
    assert!(mx.abs() > 100.0, "model-only x error {mx} µm");
    let (x, y) = error_um(&run(f));
    assert!(
        x.abs() <= 30.0 && y.abs() <= 30.0,
        "calibrated error ({x}, {y}) µm"
    );
    // The same, from another start in the region: the calibration is the sensor's, not
    // the run's.
    let other = coincide_json(&[
        "init",
        "--rig",
        "sim",
        "--true-sensor",
        &truth,
        "--compensation",
        f,
        "--start",
        "waist=-6,shoulder=39,elbow=276",
        "--format",
        "json",
    ]);
    let (x, y) = error_um(&other);
    assert!(
        x.abs() <= 30.0 && y.abs() <= 30.0,
        "calibrated error ({x}, {y}) µm from another start"
    );
}

#[test]
fn calibrate_refuses_what_it_cannot_measure_with_exit_2() {
    let dir = scratch_dir("calibrate-refusals");
    let out = dir.join("cal.toml");
    let o = out.to_str().unwrap();
    // The analytic rig has neither the signal nor the roll.
    let (code, _, err) = coincide(&["calibrate", "--rig", "analytic", "--out", o]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("analog signal"), "{err}");
    // The trigger bit alone.
    let (code, _, err) = coincide(&["calibrate", "--signal", "bit", "--out", o]);
    assert_eq!(code, 2, "{err}");
    // Missed steps: the scans do not agree on one line, named by scan.
    let (code, _, err) = coincide(&["calibrate", "--missed-steps", "0.01", "--out", o]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("does not fit") && err.contains("scan at a face height"),
        "{err}"
    );
    assert!(!out.exists(), "a refused calibration writes no file");
    // A live robot needs the sensor board.
    let (code, _, err) = coincide(&[
        "calibrate",
        "--rig",
        "live",
        "--port",
        "/dev/null",
        "--out",
        o,
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--sensor-port"), "{err}");
}

/// An emulator of `rig` serving on a pty pair (controller and board) until stopped.
struct Served {
    port: String,
    board: String,
    stop: Arc<AtomicBool>,
    server: std::thread::JoinHandle<EmulatorReport>,
    _slaves: (
        Box<dyn serialport::SerialPort>,
        Box<dyn serialport::SerialPort>,
    ),
}

impl Served {
    fn new(rig: SteppedRig, faults: Faults) -> Self {
        let line = pty().unwrap();
        let board = pty().unwrap();
        let stop = Arc::new(AtomicBool::new(false));
        let emulator = Emulator::new(ArmConfig::teachmover(), LiveConfig::default(), rig, faults);
        let (port, board_path) = (line.path.clone(), board.path.clone());
        let s = stop.clone();
        let (m, bm) = (line.master, board.master);
        let server = std::thread::spawn(move || emulator.serve(m, Some(bm), s));
        Self {
            port,
            board: board_path,
            stop,
            server,
            _slaves: (line.slave, board.slave),
        }
    }

    fn end(self) -> EmulatorReport {
        self.stop.store(true, Ordering::SeqCst);
        self.server.join().unwrap()
    }
}

/// The emulated robot: the default simulated arm with `sensor` as its true sensor, and
/// the live settings with its board's own thresholds (as `coincide emulate` prints them).
fn robot(sensor: SensorConfig, dir: &std::path::Path) -> (SteppedRig, String) {
    let spec = RunSpec {
        true_sensor_config: Some(sensor),
        ..RunSpec::default()
    };
    let (rig, _, s) = coincide_run::stepped_rig(&spec, false, &mut std::io::sink()).unwrap();
    let [on, off] = s.engine.edge_model.signal_thresholds_v.unwrap();
    let live = dir.join("live.toml");
    std::fs::write(&live, format!("board_v_on = {on}\nboard_v_off = {off}\n")).unwrap();
    (rig, live.to_str().unwrap().to_string())
}

#[test]
fn calibrate_then_init_over_the_live_protocol_ends_within_50_um_of_the_true_wrist() {
    let dir = scratch_dir("calibrate-live");
    let (rig, live) = robot(narrow_emitter(), &dir);
    let served = Served::new(rig, Faults::default());
    let file = dir.join("cal.toml");
    let f = file.to_str().unwrap();
    let ports = [
        "--port",
        served.port.as_str(),
        "--sensor-port",
        served.board.as_str(),
    ];
    let mut args = vec![
        "calibrate",
        "--rig",
        "live",
        "--live-settings",
        live.as_str(),
        "--out",
        f,
    ];
    args.extend(ports);
    let (code, _, err) = coincide(&args);
    assert_eq!(code, 0, "{err}");
    let mut args = vec![
        "init",
        "--rig",
        "live",
        "--live-settings",
        live.as_str(),
        "--compensation",
        f,
        "--format",
        "json",
    ];
    args.extend(ports);
    let (code, out, err) = coincide(&args);
    assert_eq!(code, 0, "{err}");
    let report = served.end();
    let arm = ArmConfig::teachmover();
    let truth = arm.wrist(&report.truth);
    let j = json(&out);
    let reported = &j["fixed_point"]["wrist_mm"];
    let dx = 1000.0 * (truth.radial_mm - reported["x"].as_f64().unwrap());
    let dy = 1000.0 * (truth.height_mm - reported["y"].as_f64().unwrap());
    eprintln!("live, calibrated: true − reported ({dx:+.1}, {dy:+.1}) µm");
    assert!(
        dx.abs() <= 50.0 && dy.abs() <= 50.0,
        "live: true − reported ({dx:+.1}, {dy:+.1}) µm"
    );
}

#[test]
fn a_wrist_that_does_not_roll_as_commanded_is_refused_with_exit_2() {
    let dir = scratch_dir("calibrate-stuck-wrist");
    let (rig, live) = robot(SensorConfig::default(), &dir);
    let faults = Faults {
        hostile: Some(Hostile::WristStuck),
        ..Faults::default()
    };
    let served = Served::new(rig, faults);
    let o = dir.join("cal.toml");
    let args = [
        "calibrate",
        "--rig",
        "live",
        "--live-settings",
        live.as_str(),
        "--port",
        served.port.as_str(),
        "--sensor-port",
        served.board.as_str(),
        "--out",
        o.to_str().unwrap(),
    ];
    let (code, _, err) = coincide(&args);
    let report = served.end();
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("does not roll as commanded"), "{err}");
    assert!(!o.exists());
    assert_eq!(
        report.steps_after_lie, 0,
        "no motion after the wrist was found stuck"
    );
}
