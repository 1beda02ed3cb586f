//! The live mode end to end, in-process: `coincide init --rig live` against the
//! emulator on a real pseudo-terminal.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use coincide_arm::ArmConfig;
use coincide_engine::SteppedRig;
use coincide_live::{pty, Emulator, EmulatorReport, Faults, LiveConfig};
use coincide_run::{Backend, RunSpec, SensorKind};
use coincide_tests::{coincide, coincide_json, gpu_renderer, json, scratch_dir};

/// Runs `coincide init --rig live --port <emulator> extra...` against an emulator of
/// `rig` (with the sensor board when `board`), and returns the exit code, stdout,
/// stderr and how the emulator ended.
fn against_emulator(
    rig: SteppedRig,
    board: bool,
    extra: &[&str],
) -> (u8, String, String, EmulatorReport) {
    against_faulty_emulator(rig, board, Faults::default(), extra)
}

fn against_faulty_emulator(
    rig: SteppedRig,
    board: bool,
    faults: Faults,
    extra: &[&str],
) -> (u8, String, String, EmulatorReport) {
    let line = pty().unwrap();
    let board_line = board.then(|| pty().unwrap());
    let stop = Arc::new(AtomicBool::new(false));
    let emulator = Emulator::new(ArmConfig::teachmover(), LiveConfig::default(), rig, faults);
    let path = line.path.clone();
    let board_path = board_line.as_ref().map(|b| b.path.clone());
    let (s, master) = (stop.clone(), line.master);
    let (board_master, board_slave) = match board_line {
        Some(b) => (Some(b.master), Some(b.slave)),
        None => (None, None),
    };
    let server = std::thread::spawn(move || emulator.serve(master, board_master, s));
    let mut args = vec!["init", "--rig", "live", "--port", &path];
    if let Some(p) = &board_path {
        args.extend(["--sensor-port", p.as_str()]);
    }
    args.extend(extra);
    let (code, out, err) = coincide(&args);
    stop.store(true, Ordering::SeqCst);
    let report = server.join().unwrap();
    drop((line.slave, board_slave));
    (code, out, err, report)
}

/// The stepped rig `init --rig sim` makes with its defaults, with `sensor` on `backend`.
fn default_sim_rig(sensor: SensorKind, backend: Backend) -> SteppedRig {
    let spec = RunSpec {
        sensor,
        backend,
        ..RunSpec::default()
    };
    coincide_run::stepped_rig(&spec, false, &mut std::io::sink())
        .unwrap()
        .0
}

fn ideal_rig() -> SteppedRig {
    default_sim_rig(SensorKind::Ideal, Backend::Cpu)
}

#[test]
fn a_live_initialization_on_the_emulator_ends_where_the_simulated_rig_ends() {
    // Told the start the simulated rig starts from (the default), as `init --rig sim` is.
    let (code, out, err, report) = against_emulator(
        ideal_rig(),
        false,
        &["--start", "waist=-8", "--format", "json"],
    );
    assert_eq!(code, 0, "{err}");
    let live = json(&out);
    let sim = coincide_json(&[
        "init", "--rig", "sim", "--sensor", "ideal", "--format", "json",
    ]);
    assert_eq!(live["registers"], sim["registers"]);
    assert_eq!(live["fixed_point"], sim["fixed_point"]);
    assert_eq!(live["requests"], sim["requests"]);
    assert_eq!(live["truth_known"], false);
    assert!(live["error_um"].is_null(), "a robot's residual is unknown");
    // The emulated arm is where the simulated one ended.
    let t = report.truth;
    for (k, v) in [
        ("waist_deg", t.waist_rad.to_degrees()),
        ("shoulder_deg", t.shoulder_rad.to_degrees()),
    ] {
        assert!(
            (sim["final_pose"][k].as_f64().unwrap() - v).abs() < 1e-9,
            "{k}"
        );
    }
    assert_eq!(live["sensor"]["kind"], "live");
}

#[test]
fn the_sensor_board_port_and_the_rendered_sensor_on_the_emulator() {
    // The board's protocol: the same run, the trigger read from the board.
    let (code, out, err, _) = against_emulator(ideal_rig(), true, &["--format", "json"]);
    assert_eq!(code, 0, "{err}");
    let j = json(&out);
    assert!(j["sensor"]["readout"]
        .as_str()
        .unwrap()
        .starts_with("sensor board on"));
    let sim = coincide_json(&[
        "init", "--rig", "sim", "--sensor", "ideal", "--format", "json",
    ]);
    assert_eq!(j["registers"], sim["registers"]);

    // The physical sensor on the renderer, behind the emulator: the simulated rig's end.
    let Some(renderer) = gpu_renderer("live: the rendered sensor on the emulator") else {
        return;
    };
    drop(renderer);
    let sim = coincide_json(&[
        "init",
        "--rig",
        "sim",
        "--backend",
        "gpu",
        "--format",
        "json",
    ]);
    let floor = sim["engine"]["sensing_floor_mm"]
        .as_f64()
        .unwrap()
        .to_string();
    let dir = scratch_dir("live-physical");
    let engine = dir.join("engine.toml");
    std::fs::write(&engine, format!("sensing_floor_mm = {floor}\n")).unwrap();
    let cli = coincide_cli_physical_rig();
    let (code, out, err, _) = against_emulator(
        cli,
        true,
        &["--engine", engine.to_str().unwrap(), "--format", "json"],
    );
    assert_eq!(code, 0, "{err}");
    let live = json(&out);
    assert_eq!(live["registers"], sim["registers"]);
    assert_eq!(live["fixed_point"], sim["fixed_point"]);
}

/// The stepped rig with the physical sensor as `init --rig sim --backend gpu` makes it.
fn coincide_cli_physical_rig() -> SteppedRig {
    default_sim_rig(SensorKind::Physical, Backend::Gpu)
}

#[test]
fn a_live_recording_replays_and_is_not_simulated_again() {
    let dir = scratch_dir("live-record");
    let f = dir.join("live.h5");
    let (code, out, err, _) =
        against_emulator(ideal_rig(), false, &["--record", f.to_str().unwrap()]);
    assert_eq!(code, 0, "{out}{err}");
    assert!(out.contains("residual     unknown"), "{out}");
    let (code, out, err) = coincide(&["replay", f.to_str().unwrap()]);
    assert_eq!(code, 0, "{out}{err}");
    // Without --start the engine starts from the region: more step-1 seeks than the
    // 19 requests of a known start.
    assert!(out.starts_with("matches: 21 requests"), "{out}");
    let (code, _, err) = coincide(&["replay", f.to_str().unwrap(), "--rig", "sim"]);
    assert_eq!(code, 2);
    assert!(err.contains("cannot be simulated again"), "{err}");
}

#[test]
fn live_options_are_checked_before_anything_moves() {
    let (code, _, err) = coincide(&["init", "--rig", "live"]);
    assert_eq!(code, 2);
    assert!(err.contains("needs --port"), "{err}");
    let (code, _, err) = coincide(&["init", "--port", "/dev/null"]);
    assert_eq!(code, 2);
    assert!(err.contains("for --rig live"), "{err}");
    let (code, _, err) = coincide(&[
        "init",
        "--rig",
        "live",
        "--port",
        "/dev/coincide-no-such-port",
    ]);
    assert_eq!(code, 1);
    assert!(
        err.contains("cannot open /dev/coincide-no-such-port"),
        "{err}"
    );
    let dir = scratch_dir("live-settings");
    let bad = dir.join("live.toml");
    std::fs::write(&bad, "motor_sign = [1, 2, -1]\n").unwrap();
    let (code, _, err) = coincide(&[
        "init",
        "--rig",
        "live",
        "--port",
        "/dev/null",
        "--live-settings",
        bad.to_str().unwrap(),
    ]);
    assert_eq!(code, 2);
    assert!(err.contains("live.motor_sign[1]"), "{err}");
}

#[test]
fn a_fault_mid_run_is_a_clear_error_and_the_recording_is_kept() {
    let dir = scratch_dir("live-fault");
    let settings = dir.join("live.toml");
    std::fs::write(&settings, "reply_timeout_ms = 100\nretries = 1\n").unwrap();
    for (name, faults) in [
        (
            "silent",
            Faults {
                silent_after: Some(60),
                ..Faults::default()
            },
        ),
        (
            "disconnect",
            Faults {
                disconnect_after: Some(60),
                ..Faults::default()
            },
        ),
    ] {
        let clock = std::time::Instant::now();
        let (code, _, err, report, status) = recorded_fault_run(&dir, &settings, name, faults);
        assert_eq!(code, 1, "{name}: {err}");
        assert!(err.contains("no further motion is sent"), "{name}: {err}");
        assert!(
            clock.elapsed() < std::time::Duration::from_secs(15),
            "{name}"
        );
        assert!(report.commands >= 60, "{name}");
        assert_eq!(status, "error", "{name}");
    }
}

#[test]
fn recovered_faults_end_as_the_clean_run_with_the_recording_complete() {
    let dir = scratch_dir("live-recovered");
    let settings = dir.join("live.toml");
    std::fs::write(&settings, "reply_timeout_ms = 60\nretries = 5\n").unwrap();
    let (_, clean, _, _) = against_emulator(ideal_rig(), false, &["--format", "json"]);
    let clean = json(&clean);
    for (name, faults) in [
        (
            "delay",
            Faults {
                delay_ms: 2,
                ..Faults::default()
            },
        ),
        (
            "drop",
            Faults {
                drop_probability: 0.01,
                seed: 5,
                ..Faults::default()
            },
        ),
        (
            "garble",
            Faults {
                garble_probability: 0.01,
                seed: 6,
                ..Faults::default()
            },
        ),
    ] {
        let (code, out, err, _, status) = recorded_fault_run(&dir, &settings, name, faults);
        assert_eq!(code, 0, "{name}: {err}");
        let j = json(&out);
        assert_eq!(
            j["registers"], clean["registers"],
            "{name}: no step lost or doubled"
        );
        assert_eq!(j["fixed_point"], clean["fixed_point"], "{name}");
        assert_eq!(status, "ok", "{name}");
    }
}

/// A live run against an emulator with `faults`, recorded to `dir/name.h5` with the link
/// settings `settings`; checks that the recording is complete and replays, and returns
/// the run's exit code, stdout, stderr, the emulator's end and the recording's status.
fn recorded_fault_run(
    dir: &std::path::Path,
    settings: &std::path::Path,
    name: &str,
    faults: Faults,
) -> (u8, String, String, EmulatorReport, String) {
    let f = dir.join(format!("{name}.h5"));
    let (code, out, err, report) = against_faulty_emulator(
        ideal_rig(),
        false,
        faults,
        &[
            "--live-settings",
            settings.to_str().unwrap(),
            "--record",
            f.to_str().unwrap(),
            "--format",
            "json",
        ],
    );
    let rec = coincide_record::Recording::open(&f).unwrap();
    assert!(rec.complete && !rec.events.is_empty(), "{name}");
    let (replayed, text, _) = coincide(&["replay", f.to_str().unwrap()]);
    assert_eq!(replayed, 0, "{name}: {text}");
    (code, out, err, report, rec.result.unwrap().status)
}

#[test]
fn live_runs_without_a_start_succeed_from_50_hidden_starts_in_the_region() {
    // The emulated arm starts somewhere in the default start region; `init` is not told
    // where (no --start): it starts from the region and must find the coincidence.
    use coincide_run::study::tolerance::StartRegion;
    let region = StartRegion::default();
    let arm = ArmConfig::teachmover();
    let target = coincide_target::TargetDescriptor::teachmover_t();
    for seed in 0..50 {
        let (point, start) = region.draw_seeded(&arm, &target, seed).unwrap();
        let spec = RunSpec {
            sensor: SensorKind::Ideal,
            backend: Backend::Cpu,
            start_deg: [
                start.waist_rad.to_degrees(),
                start.shoulder_rad.to_degrees(),
                start.elbow_rad.to_degrees(),
            ],
            ..RunSpec::default()
        };
        let rig = coincide_run::stepped_rig(&spec, false, &mut std::io::sink())
            .unwrap()
            .0;
        let (code, out, err, report) = against_emulator(rig, false, &["--format", "json"]);
        assert_eq!(code, 0, "seed {seed}, region point {point:?}: {err}{out}");
        let j = json(&out);
        // The engine's coincidence pose is where the arm really is, within half-steps
        // and the backlash: its wrist within 0.5 mm of the emulated arm's.
        let truth = arm.wrist(&report.truth);
        let (x, y) = (
            j["fixed_point"]["wrist_mm"]["x"].as_f64().unwrap(),
            j["fixed_point"]["wrist_mm"]["y"].as_f64().unwrap(),
        );
        assert!(
            (truth.radial_mm - x).abs() < 0.5 && (truth.height_mm - y).abs() < 0.5,
            "seed {seed}: true wrist ({}, {}) mm, engine ({x}, {y}) mm",
            truth.radial_mm,
            truth.height_mm
        );
    }
}
