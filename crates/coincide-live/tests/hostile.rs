//! The emulator's hostile controllers and sensor boards against the live rig on real
//! pseudo-terminals: each lie stops the rig before its next motion, device text reaches
//! the error escaped, and the slack on the registers is a bound on their running total,
//! not on each step.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use coincide_arm::{ArmConfig, Joint, Joints};
use coincide_engine::{Actuators, IdealSensor, Request, Rig, Seek, SeekOutcome, SteppedRig, Until};
use coincide_live::{
    pty, Emulator, EmulatorReport, Faults, Hostile, HostileBoard, LiveConfig, LiveRig, Readout,
    SensorBoard, TeachMover,
};
use coincide_target::TargetDescriptor;

fn start() -> Joints {
    Joints::from_deg(-7.0, 38.0, 280.0)
}

/// A seek of the shoulder 2° up (it never fires: the sensor is high above the paper)
/// against an emulator telling `hostile` after `after` commands; the rig's error, the
/// @STEPs it sent, the emulator's end and the time it took.
fn seek_against(
    hostile: Hostile,
    after: u64,
    config: LiveConfig,
) -> (Result<(), String>, u64, EmulatorReport, Duration) {
    let line = pty().unwrap();
    let rig = SteppedRig::new(
        ArmConfig::teachmover(),
        TargetDescriptor::teachmover_t(),
        IdealSensor::new(8.0),
        Actuators::default(),
        start(),
    );
    let faults = Faults {
        hostile: Some(hostile),
        hostile_after: after,
        ..Faults::default()
    };
    let emulator = Emulator::new(ArmConfig::teachmover(), config.clone(), rig, faults);
    let stop = Arc::new(AtomicBool::new(false));
    let (master, path) = (line.master, line.path.clone());
    let s = stop.clone();
    let server = std::thread::spawn(move || emulator.serve(master, None, s));
    let clock = Instant::now();
    let mut sent = 0;
    let result = (|| {
        let robot = TeachMover::open(&path, config.clone()).map_err(|e| e.to_string())?;
        let mut rig = LiveRig::connect(
            ArmConfig::teachmover(),
            config,
            robot,
            Readout::InputBit,
            start(),
            Arc::new(AtomicBool::new(false)),
        )
        .map_err(|e| e.to_string())?;
        let seek = Request::Seek(Seek {
            joint: Joint::Shoulder,
            delta_rad: 2f64.to_radians(),
            until: Until::Fired,
        });
        let r = rig.execute(&seek).map(|_| ()).map_err(|e| e.to_string());
        sent = rig.steps_sent();
        r
    })();
    let elapsed = clock.elapsed();
    std::thread::sleep(Duration::from_millis(20));
    stop.store(true, Ordering::SeqCst);
    let report = server.join().unwrap();
    drop(line.slave);
    (result, sent, report, elapsed)
}

#[test]
fn every_hostile_controller_is_stopped_before_the_next_motion() {
    for (hostile, words) in [
        (Hostile::StuckRegisters, "did not move as commanded"),
        (Hostile::DoubledRegisters, "did not move as commanded"),
        (Hostile::AbsurdRegisters, "impossible answer to '@READ'"),
        (Hostile::NewlineFlood, "did not fall silent"),
    ] {
        // Honest for the connection and four steps (each a @STEP and a @READ).
        let (result, _, report, elapsed) = seek_against(hostile, 9, LiveConfig::default());
        let e = result.expect_err("the seek must stop");
        assert!(e.contains(words), "{hostile:?}: {e}");
        assert!(e.contains("no further motion is sent"), "{hostile:?}: {e}");
        assert!(report.first_lie_at.is_some(), "{hostile:?}");
        assert_eq!(report.steps_after_lie, 0, "{hostile:?}: {report:?}");
        assert!(
            elapsed < Duration::from_secs(10),
            "{hostile:?}: {elapsed:?}"
        );
    }
}

#[test]
fn the_register_slack_bounds_the_running_total_of_a_lagging_register() {
    // Registers that count each 1-half-step @STEP twice drift by one a step: with a
    // slack of s they pass s steps, and the (s+1)-th stops the rig, whatever s is.
    for slack in [0u32, 3, 7] {
        let config = LiveConfig {
            register_slack_half_steps: slack,
            ..LiveConfig::default()
        };
        let (result, sent, report, _) = seek_against(Hostile::DoubledRegisters, 1, config);
        let e = result.expect_err("the seek must stop");
        assert!(e.contains(&format!("slack ±{slack} half-steps")), "{e}");
        assert_eq!(sent, u64::from(slack) + 1, "slack {slack}: {e}");
        assert_eq!(report.steps, sent);
    }
}

/// The thresholds the board tests check the bit against (the emulator's ideal-sensor
/// board reads up to 0.4 V released and 4.5 V or more fired).
fn board_config() -> LiveConfig {
    LiveConfig {
        board_v_on: Some(1.0),
        board_v_off: Some(0.9),
        ..LiveConfig::default()
    }
}

/// How a seek against a (hostile) board ended.
struct BoardRun {
    result: Result<SeekOutcome, String>,
    sent: u64,
    report: EmulatorReport,
    elapsed: Duration,
    queries: u64,
}

/// A seek of the shoulder `delta_deg` (negative: down, towards the paper, until the
/// sensor fires) with the trigger read from the sensor board, against an emulator whose
/// controller tells `hostile` (if any) after 9 commands and whose board tells
/// `hostile_board` after `after` answers.
fn board_seek(
    hostile_board: Option<HostileBoard>,
    after: u64,
    hostile: Option<Hostile>,
    delta_deg: f64,
    config: LiveConfig,
) -> BoardRun {
    let (line, board_line) = (pty().unwrap(), pty().unwrap());
    let rig = SteppedRig::new(
        ArmConfig::teachmover(),
        TargetDescriptor::teachmover_t(),
        IdealSensor::new(8.0),
        Actuators::default(),
        start(),
    );
    let faults = Faults {
        hostile,
        hostile_after: 9,
        hostile_board,
        hostile_board_after: after,
        ..Faults::default()
    };
    let emulator = Emulator::new(ArmConfig::teachmover(), config.clone(), rig, faults);
    let stop = Arc::new(AtomicBool::new(false));
    let (master, path) = (line.master, line.path.clone());
    let (board_master, board_path) = (board_line.master, board_line.path.clone());
    let s = stop.clone();
    let server = std::thread::spawn(move || emulator.serve(master, Some(board_master), s));
    let clock = Instant::now();
    let (mut sent, mut queries) = (0, 0);
    let result = (|| {
        let robot = TeachMover::open(&path, config.clone()).map_err(|e| e.to_string())?;
        let board = SensorBoard::open(&board_path, config.clone()).map_err(|e| e.to_string())?;
        let mut rig = LiveRig::connect(
            ArmConfig::teachmover(),
            config,
            robot,
            Readout::Board(board),
            start(),
            Arc::new(AtomicBool::new(false)),
        )
        .map_err(|e| e.to_string())?;
        let seek = Request::Seek(Seek {
            joint: Joint::Shoulder,
            delta_rad: delta_deg.to_radians(),
            until: Until::Fired,
        });
        let r = rig
            .execute(&seek)
            .map(|o| o.seek.unwrap())
            .map_err(|e| e.to_string());
        sent = rig.steps_sent();
        queries = rig.stats().map_or(0, |s| s.sensor_evaluations);
        if r.is_err() {
            // Asked for more after its error, the rig sends nothing.
            let again = rig.execute(&Request::Move {
                joint: Joint::Shoulder,
                delta_rad: 1f64.to_radians(),
            });
            assert!(again.is_err(), "{r:?}");
            assert_eq!(rig.steps_sent(), sent, "a motion after the error");
        }
        r
    })();
    let elapsed = clock.elapsed();
    std::thread::sleep(Duration::from_millis(20));
    stop.store(true, Ordering::SeqCst);
    let report = server.join().unwrap();
    drop((line.slave, board_line.slave));
    BoardRun {
        result,
        sent,
        report,
        elapsed,
        queries,
    }
}

/// Runs `hostile` after `after` honest answers and checks that the seek stops with
/// `words`, the lie seen by the emulator, and no motion sent after it.
fn refused(hostile: HostileBoard, after: u64, delta_deg: f64, words: &[&str]) -> String {
    let r = board_seek(Some(hostile), after, None, delta_deg, board_config());
    let e = r.result.expect_err("the seek must stop");
    for w in words {
        assert!(e.contains(w), "{hostile:?}: no '{w}' in: {e}");
    }
    assert!(e.contains("no further motion is sent"), "{hostile:?}: {e}");
    assert!(r.report.first_board_lie_at.is_some(), "{hostile:?}");
    // A stuck signal is contradicted by the motion, on the driver's estimate of the
    // height against the emulator's truth: one motion may separate them.
    let most = u64::from(hostile == HostileBoard::StuckSignal);
    assert!(
        r.report.steps_after_board_lie <= most,
        "{hostile:?}: {} motions after the board's first lie: {e}",
        r.report.steps_after_board_lie
    );
    assert!(r.elapsed < Duration::from_secs(10), "{hostile:?}");
    assert!(r.sent > 0 || after == 0, "{hostile:?}: {e}");
    e
}

#[test]
fn an_honest_board_passes_every_check_and_a_descent_finds_the_paper() {
    let r = board_seek(None, 0, None, -7.0, board_config());
    match r.result {
        Ok(SeekOutcome::Found { .. }) => {}
        other => panic!("{other:?}"),
    }
    assert!(r.sent > 10, "{}", r.sent);
    assert_eq!(r.report.first_board_lie_at, None);
}

#[test]
fn a_stale_second_board_line_stops_the_run_before_the_next_motion() {
    // The issue's: a second line with the bit flipped after each answer, after 300 good
    // ones (this seek makes fewer: after 30).
    refused(
        HostileBoard::StaleSecondLine,
        30,
        -7.0,
        &[
            "sensor board cannot be trusted",
            "protocol violation",
            "after its answer",
        ],
    );
}

#[test]
fn an_impossible_board_voltage_is_refused() {
    for (hostile, shown) in [
        (HostileBoard::NegativeVoltage, "-5"),
        (HostileBoard::HugeVoltage, "1e308"),
    ] {
        refused(
            hostile,
            12,
            -7.0,
            &["outside the board's declared range [0, 5] V", shown],
        );
    }
    // The range is the settings': a board declared to read -10 to 10 V may say -5.
    let wide = LiveConfig {
        board_signal_min_v: -10.0,
        board_signal_max_v: 10.0,
        board_v_on: Some(-4.0),
        board_v_off: Some(-4.5),
        ..LiveConfig::default()
    };
    let r = board_seek(Some(HostileBoard::NegativeVoltage), 12, None, 2.0, wide);
    let e = r
        .result
        .expect_err("-5 V with the bit released is below V_off, not V_on");
    assert!(!e.contains("declared range"), "{e}");
}

#[test]
fn a_board_flood_is_a_protocol_violation() {
    let e = refused(
        HostileBoard::Flood,
        20,
        -7.0,
        &["protocol violation", "sent unasked"],
    );
    assert!(e.len() < 2000, "the message quotes a bounded part: {e}");
}

#[test]
fn a_bit_that_contradicts_its_signal_is_refused() {
    refused(
        HostileBoard::ContradictingBit,
        15,
        -7.0,
        &["the bit contradicts its signal", "V_off 0.9 V"],
    );
}

#[test]
fn a_stuck_signal_is_a_dead_sensor() {
    // Stuck from the first answer: the descent shows it (2 mm without a change).
    refused(
        HostileBoard::StuckSignal,
        0,
        -7.0,
        &["dead or stuck", "board_stuck_descent_mm"],
    );
    // Stuck while the bit toggles: a bit that changes without its signal.
    let r = board_seek(
        Some(HostileBoard::StuckSignal),
        0,
        None,
        -7.0,
        LiveConfig {
            board_stuck_descent_mm: 1000.0,
            // No thresholds: the stuck rule holds whatever the bit's thresholds.
            ..LiveConfig::default()
        },
    );
    let e = r.result.expect_err("a toggling bit on a stuck signal");
    assert!(
        e.contains("the bit changed to fired while the signal stayed"),
        "{e}"
    );
    assert_eq!(r.report.steps_after_board_lie, 0, "{e}");
}

/// No byte below 0x20 and no DEL in `text`, and the escape shown as `\x1b`.
fn printable(text: &str) -> bool {
    !text.bytes().any(|b| b < 0x20 || b == 0x7f) && text.contains("\\x1b")
}

#[test]
fn device_text_is_printed_escaped() {
    // The board's reply with ESC ]0; ... BEL and colour codes.
    let r = board_seek(
        Some(HostileBoard::EscapeSequences),
        5,
        None,
        -7.0,
        board_config(),
    );
    let e = r.result.expect_err("garbled replies");
    assert!(e.contains("garbled reply"), "{e}");
    assert!(printable(&e), "{e:?}");
    // The controller's.
    let (result, _, report, _) = seek_against(Hostile::EscapeSequences, 9, LiveConfig::default());
    let e = result.expect_err("garbled replies");
    assert!(e.contains("garbled reply"), "{e}");
    assert!(printable(&e), "{e:?}");
    assert_eq!(report.steps_after_lie, 0, "{e}");
}

#[test]
fn the_board_checks_cost_little_time_per_query() {
    // The same descent with the quiet window off and at its default: the difference per
    // query is the window (2 ms) and the checks.
    let time = |quiet_ms: u64| {
        let r = board_seek(
            None,
            0,
            None,
            -7.0,
            LiveConfig {
                board_quiet_ms: quiet_ms,
                ..board_config()
            },
        );
        assert!(r.result.is_ok());
        (r.elapsed.as_secs_f64() / r.queries as f64, r.queries)
    };
    let (without, n) = time(0);
    let (with, _) = time(LiveConfig::default().board_quiet_ms);
    eprintln!(
        "board query: {:.2} ms without the quiet window, {:.2} ms with it ({n} queries): {:+.2} ms each",
        without * 1e3,
        with * 1e3,
        (with - without) * 1e3
    );
    assert!(
        with - without < 0.010,
        "{with} s against {without} s a query"
    );
}
