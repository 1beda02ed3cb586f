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
    // The driver models the robot's sensor as the configured physical one; these
    // emulators mostly have the ideal sensor, which it cannot know: no compensation,
    // unless a test asks for it.
    if !extra.contains(&"--compensation") {
        args.extend(["--compensation", "none"]);
    }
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
        "init",
        "--rig",
        "sim",
        "--sensor",
        "ideal",
        "--compensation",
        "none",
        "--format",
        "json",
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
    // The emulator's sensor is the ideal one, which the driver cannot know: no
    // compensation on either side.
    let (code, out, err, _) = against_emulator(
        ideal_rig(),
        true,
        &["--format", "json", "--compensation", "none"],
    );
    assert_eq!(code, 0, "{err}");
    let j = json(&out);
    assert!(j["sensor"]["readout"]
        .as_str()
        .unwrap()
        .starts_with("sensor board on"));
    let sim = coincide_json(&[
        "init",
        "--rig",
        "sim",
        "--sensor",
        "ideal",
        "--compensation",
        "none",
        "--format",
        "json",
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
    // The driver's edge model is computed for the configured sensor on the same
    // backend as the simulation's: the same compensation, the same run.
    let (code, out, err, _) = against_emulator(
        cli,
        true,
        &[
            "--engine",
            engine.to_str().unwrap(),
            "--backend",
            "gpu",
            "--compensation",
            "model",
            // Told the start, as the simulation is: the line-A offset is applied at
            // the estimate's radius and face height, which an uncertain start moves.
            "--start",
            "waist=-8",
            "--format",
            "json",
        ],
    );
    assert_eq!(code, 0, "{err}");
    let live = json(&out);
    assert_eq!(live["engine"]["edge_model"], sim["engine"]["edge_model"]);
    assert_eq!(live["engine"]["edge_model"]["source"], "model");
    assert_eq!(live["registers"], sim["registers"]);
    // The board reports the signal to 1 µV (6 decimals), which the engine interpolates
    // each switch from: the fixed point agrees to far below a half-step (0.05°).
    let (l, s) = (&live["fixed_point"], &sim["fixed_point"]);
    for joint in ["waist_deg", "shoulder_deg", "elbow_deg"] {
        let d = l["pose"][joint].as_f64().unwrap() - s["pose"][joint].as_f64().unwrap();
        assert!(d.abs() < 1e-5, "{joint}: {l} vs {s}");
    }
    for axis in ["x", "y"] {
        let d = l["wrist_mm"][axis].as_f64().unwrap() - s["wrist_mm"][axis].as_f64().unwrap();
        assert!(d.abs() < 1e-4, "{axis}: {l} vs {s}");
    }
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

/// What a scripted controller saw: the `@STEP` lines, and those after its first lie.
#[derive(Debug, Default)]
struct PeerReport {
    steps: usize,
    steps_after_lie: usize,
    lied_at_command: Option<usize>,
}

/// A scripted controller: the answer to each command line and its index.
type Script = dyn FnMut(&str, usize) -> Answer + Send;

/// How a scripted controller answers one command line.
enum Answer {
    /// Honest bytes.
    Honest(String),
    /// A lie: from here on, no `@STEP` may come.
    Lie(String),
    /// A lie that never ends: a stream of line ends instead of any reply, for ever.
    Flood,
}

/// A controller on the emulator's end of a real pseudo-terminal, answering each
/// CR-ended command with `answer(command, index)`; ends when `stop` is set.
fn scripted_peer(
    mut port: Box<dyn serialport::SerialPort>,
    stop: Arc<AtomicBool>,
    mut answer: impl FnMut(&str, usize) -> Answer,
) -> PeerReport {
    // Short waits for commands, so that a flood never pauses for long.
    port.set_timeout(std::time::Duration::from_millis(1))
        .unwrap();
    let mut report = PeerReport::default();
    let mut pending: Vec<u8> = Vec::new();
    let mut commands = 0usize;
    let mut flooding = false;
    let flood = [b'\r'; 1024];
    while !stop.load(Ordering::SeqCst) {
        // Until the line is full (a write times out), so that the flood never pauses
        // while this end waits for a command; a full line is no reason to stop it.
        for _ in 0..64 {
            if !flooding || !matches!(port.write(&flood), Ok(n) if n > 0) {
                break;
            }
        }
        let mut chunk = [0u8; 256];
        match port.read(&mut chunk) {
            Ok(0) => break,
            Ok(n) => pending.extend_from_slice(&chunk[..n]),
            Err(e) if e.kind() == std::io::ErrorKind::TimedOut => continue,
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => continue,
            Err(_) => break,
        }
        while let Some(end) = pending.iter().position(|b| *b == b'\r') {
            let line: Vec<u8> = pending.drain(..=end).collect();
            let text = String::from_utf8_lossy(&line[..end]).trim().to_string();
            if text.is_empty() {
                continue;
            }
            commands += 1;
            if text.starts_with("@STEP") {
                report.steps += 1;
                if report.lied_at_command.is_some_and(|at| at < commands) {
                    report.steps_after_lie += 1;
                }
            }
            if flooding {
                continue;
            }
            let reply = match answer(&text, commands) {
                Answer::Honest(r) => r,
                Answer::Lie(r) => {
                    report.lied_at_command.get_or_insert(commands);
                    r
                }
                Answer::Flood => {
                    report.lied_at_command.get_or_insert(commands);
                    flooding = true;
                    continue;
                }
            };
            if port
                .write_all(reply.as_bytes())
                .and_then(|()| port.flush())
                .is_err()
            {
                return report;
            }
        }
    }
    report
}

/// Runs `coincide init --rig live --port <pty> extra...` against the scripted
/// controller `answer`, giving up after `bound` (a hang is a failure, not a stuck
/// test); returns the exit code, stderr, the run's wall time and what the peer saw.
fn against_scripted_peer(
    answer: impl FnMut(&str, usize) -> Answer + Send + 'static,
    extra: &[&str],
    bound: std::time::Duration,
) -> (u8, String, std::time::Duration, PeerReport) {
    let line = pty().unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let s = stop.clone();
    let master = line.master;
    let peer = std::thread::spawn(move || scripted_peer(master, s, answer));
    let mut args: Vec<String> = ["init", "--rig", "live", "--port", &line.path]
        .iter()
        .map(|a| a.to_string())
        .collect();
    args.extend(extra.iter().map(|a| a.to_string()));
    let (tx, rx) = std::sync::mpsc::channel();
    let clock = std::time::Instant::now();
    std::thread::spawn(move || {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let (code, _, err) = coincide(&args);
        let _ = tx.send((code, err));
    });
    let got = rx.recv_timeout(bound);
    let elapsed = clock.elapsed();
    stop.store(true, Ordering::SeqCst);
    let report = peer.join().unwrap();
    let Ok((code, err)) = got else {
        panic!(
            "the live run did not end within {bound:?} (the peer got {} @STEP, {} after its first lie)",
            report.steps, report.steps_after_lie
        );
    };
    drop(line.slave);
    (code, err, elapsed, report)
}

/// An honest controller's reply to `cmd` with the registers at `counts` (the sensor never
/// fires).
fn honest_reply(counts: &mut [i64; 6], cmd: &str) -> String {
    if let Some(args) = cmd.strip_prefix("@STEP ") {
        let v: Vec<i64> = args.split(',').map(|x| x.parse().unwrap()).collect();
        for m in 0..6 {
            counts[m] += v[1 + m];
        }
        "0\r".into()
    } else {
        let c = counts.map(|c| c.to_string()).join(",");
        registers_reply(&format!("{c},0"))
    }
}

/// `0` then a register line.
fn registers_reply(counts: &str) -> String {
    format!("0\r{counts}\r")
}

#[test]
fn registers_that_do_not_move_as_commanded_stop_the_run_before_its_next_step() {
    // The issue's peer: every @STEP answered `0`, the registers never change (the lie
    // is the first @STEP's acknowledgement); then registers that move twice what was
    // commanded.
    let stuck = |cmd: &str, _| match cmd.split(' ').next() {
        Some("@STEP") => Answer::Lie("0\r".into()),
        _ => Answer::Honest(registers_reply("0,0,0,0,0,0,0")),
    };
    let mut doubled = [0i64; 6];
    let doubling = move |cmd: &str, _| {
        if let Some(args) = cmd.strip_prefix("@STEP ") {
            let v: Vec<i64> = args.split(',').map(|x| x.parse().unwrap()).collect();
            for m in 0..6 {
                doubled[m] += 2 * v[1 + m];
            }
            Answer::Lie("0\r".into())
        } else {
            let c = doubled.map(|c| c.to_string()).join(",");
            Answer::Honest(registers_reply(&format!("{c},0")))
        }
    };
    let peers: [(&str, Box<Script>); 2] =
        [("stuck", Box::new(stuck)), ("doubled", Box::new(doubling))];
    for (name, peer) in peers {
        let (code, err, elapsed, report) = against_scripted_peer(
            peer,
            &["--start", "waist=-8"],
            std::time::Duration::from_secs(30),
        );
        assert_eq!(code, 1, "{name}: {err}");
        assert_eq!(report.steps, 1, "{name}: {report:?}\n{err}");
        assert_eq!(report.steps_after_lie, 0, "{name}: {report:?}\n{err}");
        // The message names what was commanded and what the registers read.
        assert!(
            err.contains("did not move as commanded") && err.contains("@STEP"),
            "{name}: {err}"
        );
        assert!(err.contains("no further motion is sent"), "{name}: {err}");
        assert!(elapsed < std::time::Duration::from_secs(10), "{name}");
    }
}

#[test]
fn impossible_register_readings_stop_the_run_and_nothing_moves_after_them() {
    let absurd = format!(
        "{},{},{},{},0,{},0",
        i64::MAX,
        i64::MIN,
        i64::MAX,
        i64::MIN,
        i64::MAX
    );
    // Absurd from the first @READ (nothing may move at all), and from the first @READ
    // after a motion.
    for honest_reads in [0usize, 1] {
        let absurd = absurd.clone();
        let mut reads = 0usize;
        let peer = move |cmd: &str, _| match cmd.split(' ').next() {
            Some("@STEP") => Answer::Honest("0\r".into()),
            _ if reads >= honest_reads => {
                reads += 1;
                Answer::Lie(registers_reply(&absurd))
            }
            _ => {
                reads += 1;
                Answer::Honest(registers_reply("0,0,0,0,0,0,0"))
            }
        };
        let (code, err, _, report) = against_scripted_peer(
            peer,
            &["--start", "waist=-8"],
            std::time::Duration::from_secs(30),
        );
        assert_eq!(code, 1, "{err}");
        assert_eq!(report.steps_after_lie, 0, "{report:?}\n{err}");
        assert!(report.lied_at_command.is_some(), "{report:?}");
        // Named: the command and the reading.
        assert!(
            err.contains("impossible answer to '@READ'")
                && err.contains(&i64::MAX.to_string())
                && err.contains("register_limit_half_steps"),
            "{err}"
        );
    }
}

#[test]
fn a_stream_of_newlines_ends_in_a_clear_error_within_seconds() {
    // Honest for the connection and a few motions, then line ends for ever.
    let mut counts = [0i64; 6];
    let peer = move |cmd: &str, n: usize| {
        if n > 6 {
            return Answer::Flood;
        }
        Answer::Honest(honest_reply(&mut counts, cmd))
    };
    let (code, err, elapsed, report) = against_scripted_peer(
        peer,
        &["--start", "waist=-8"],
        std::time::Duration::from_secs(30),
    );
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("did not fall silent"), "{err}");
    assert!(err.contains("no further motion is sent"), "{err}");
    assert_eq!(report.steps_after_lie, 0, "{report:?}");
    assert!(elapsed < std::time::Duration::from_secs(10), "{elapsed:?}");
}

#[test]
fn a_port_that_is_not_a_terminal_is_bad_input() {
    let dir = scratch_dir("live-not-a-terminal");
    let file = dir.join("regular-file");
    std::fs::write(&file, "").unwrap();
    let fifo = dir.join("fifo");
    let made = std::process::Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .unwrap();
    assert!(made.success());
    for (path, what) in [
        ("/dev/null", "not a terminal"),
        (file.to_str().unwrap(), "a regular file"),
        (dir.to_str().unwrap(), "a directory"),
        (fifo.to_str().unwrap(), "a FIFO"),
    ] {
        let (code, _, err) = coincide(&["init", "--rig", "live", "--port", path]);
        assert_eq!(code, 2, "{path}: {err}");
        assert!(err.contains(path) && err.contains(what), "{path}: {err}");
        // The sensor board's port is checked the same way.
        let line = pty().unwrap();
        let (code, _, err) = coincide(&[
            "init",
            "--rig",
            "live",
            "--port",
            &line.path,
            "--sensor-port",
            path,
        ]);
        assert_eq!(code, 2, "{path}: {err}");
        assert!(err.contains("--sensor-port"), "{path}: {err}");
    }
}

#[test]
fn a_hostile_sensor_board_stops_init_before_the_next_motion_and_its_text_is_escaped() {
    use coincide_live::HostileBoard;
    // The issue's stale second line after 300 good answers; the others after 40. Through
    // the CLI, with the thresholds `init` takes from the configured sensor.
    for hostile in HostileBoard::ALL {
        let after = if hostile == HostileBoard::StaleSecondLine {
            300
        } else {
            40
        };
        let faults = Faults {
            hostile_board: Some(hostile),
            hostile_board_after: after,
            ..Faults::default()
        };
        let (code, out, err, report) =
            against_faulty_emulator(ideal_rig(), true, faults, &["--format", "json"]);
        assert_eq!(code, 1, "{hostile:?}: {err}{out}");
        assert!(report.first_board_lie_at.is_some(), "{hostile:?}: {err}");
        let most = u64::from(hostile == HostileBoard::StuckSignal);
        assert!(
            report.steps_after_board_lie <= most,
            "{hostile:?}: {} motions after the board's first lie: {err}",
            report.steps_after_board_lie
        );
        let says = match hostile {
            HostileBoard::EscapeSequences => "garbled reply",
            _ => "the sensor board cannot be trusted",
        };
        assert!(err.contains(says), "{hostile:?}: {err}");
        assert!(
            !err.bytes().any(|b| (b < 0x20 && b != b'\n') || b == 0x7f),
            "{hostile:?}: a control byte reaches the terminal: {err:?}"
        );
    }
    // A controller's escape sequences reach the terminal escaped too.
    let faults = Faults {
        hostile: Some(coincide_live::Hostile::EscapeSequences),
        hostile_after: 9,
        ..Faults::default()
    };
    let (code, _, err, report) = against_faulty_emulator(ideal_rig(), false, faults, &[]);
    assert_eq!(code, 1, "{err}");
    assert!(
        err.contains("garbled reply") && err.contains("\\x1b]0;pwned\\x07"),
        "{err}"
    );
    assert!(
        !err.bytes().any(|b| (b < 0x20 && b != b'\n') || b == 0x7f),
        "{err:?}"
    );
    assert_eq!(report.steps_after_lie, 0, "{err}");
}
