//! The wrist roll on a real pseudo-terminal: the live rig rolls motors 4 and 5 as a
//! differential against the emulator, reads the roll back, and refuses a wrist that does
//! not roll as commanded (stuck motors, a pitch that creeps) before its next motion.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use coincide_arm::{ArmConfig, Joint, Joints};
use coincide_engine::{Actuators, IdealSensor, Observation, Request, Rig, SteppedRig};
use coincide_live::{
    pty, Emulator, EmulatorReport, Faults, Hostile, LiveConfig, LiveRig, Readout, TeachMover,
};
use coincide_target::TargetDescriptor;

fn start() -> Joints {
    Joints::from_deg(-7.0, 38.0, 280.0)
}

/// What the rig answered to each request, its motor counts after each, and the
/// emulator's end.
struct Session {
    answers: Vec<Result<Observation, String>>,
    counts: Vec<[i64; 6]>,
    report: EmulatorReport,
}

/// `requests` sent one after the other (all of them, whatever the answers) by a live rig
/// against an emulator with `faults`, both with `config`.
fn session(
    requests: &[Request],
    faults: Faults,
    config: LiveConfig,
    actuators: Actuators,
) -> Session {
    let line = pty().unwrap();
    let rig = SteppedRig::new(
        ArmConfig::teachmover(),
        TargetDescriptor::teachmover_t(),
        IdealSensor::new(8.0),
        actuators,
        start(),
    );
    let emulator = Emulator::new(ArmConfig::teachmover(), config.clone(), rig, faults);
    let stop = Arc::new(AtomicBool::new(false));
    let (master, path) = (line.master, line.path.clone());
    let s = stop.clone();
    let server = std::thread::spawn(move || emulator.serve(master, None, s));
    let robot = TeachMover::open(&path, config.clone()).unwrap();
    let mut rig = LiveRig::connect(
        ArmConfig::teachmover(),
        config,
        robot,
        Readout::InputBit,
        start(),
        Arc::new(AtomicBool::new(false)),
    )
    .unwrap();
    let mut answers = Vec::new();
    let mut counts = Vec::new();
    for r in requests {
        answers.push(rig.execute(r).map_err(|e| e.to_string()));
        counts.push(rig.motor_counts());
    }
    std::thread::sleep(Duration::from_millis(20));
    stop.store(true, Ordering::SeqCst);
    let report = server.join().unwrap();
    drop(line.slave);
    Session {
        answers,
        counts,
        report,
    }
}

fn roll_deg(deg: f64) -> Request {
    Request::Roll {
        delta_rad: deg.to_radians(),
    }
}

#[test]
fn the_live_rig_rolls_motors_4_and_5_as_a_differential_and_reads_the_roll_back() {
    // 30° at 4.27 half-steps per degree: 128.1, so 128 roll half-steps.
    let roll = 128.0 / 4.27;
    for sign in [1i8, -1] {
        let config = LiveConfig {
            roll_sign: sign,
            ..LiveConfig::default()
        };
        let requests = [
            roll_deg(30.0),
            Request::Move {
                joint: Joint::Waist,
                delta_rad: 1f64.to_radians(),
            },
            roll_deg(-10.0),
            Request::Read,
        ];
        let s = session(&requests, Faults::default(), config, Actuators::default());
        let obs: Vec<Observation> = s.answers.into_iter().map(|a| a.unwrap()).collect();
        // The register read back: 128 half-steps, then −43 more (−42.7).
        let back = obs[0].roll_rad.unwrap().to_degrees();
        assert!((back - roll).abs() < 1e-9, "sign {sign}: {back}");
        // The motors: roll r is −sign·r on motor 4 and sign·r on motor 5 (the pitch held).
        let s64 = i64::from(sign);
        assert_eq!(s.counts[0][3..5], [-s64 * 128, s64 * 128], "sign {sign}");
        assert_eq!(s.counts[0][..3], [0, 0, 0]);
        // A waist move leaves the roll, a roll the joints.
        assert_eq!(obs[1].roll_rad, obs[0].roll_rad);
        assert_eq!(obs[0].registers, Joints::default());
        assert_eq!(s.counts[2][3..5], [-s64 * 85, s64 * 85]);
        let end = (128.0 - 43.0) / 4.27;
        let last = obs[3].roll_rad.unwrap().to_degrees();
        assert!((last - end).abs() < 1e-9, "{last}");
        // The emulated arm rolled that far (its own scale is the arm's, also 4.27).
        assert!(
            (s.report.truth_roll_rad.to_degrees() - end).abs() < 1e-9,
            "{:?}",
            s.report.truth_roll_rad.to_degrees()
        );
        assert!((s.report.truth.waist_rad - (start().waist_rad + 20.0 / 1125.0)).abs() < 1e-12);
    }
}

#[test]
fn a_live_roll_past_the_wrist_range_is_refused_before_anything_moves() {
    let s = session(
        &[roll_deg(300.0), roll_deg(100.0)],
        Faults::default(),
        LiveConfig::default(),
        Actuators::default(),
    );
    assert!(s.answers[0].is_ok());
    let e = s.answers[1].as_ref().unwrap_err();
    assert!(e.contains("arm.wrist.roll_limits_deg"), "{e}");
    assert_eq!(s.counts[1], s.counts[0], "nothing was sent");
    assert_eq!(s.report.steps, 1);
}

#[test]
fn a_wrist_that_does_not_roll_as_commanded_stops_the_rig_naming_motors_4_and_5() {
    // Stuck wrist motors: the registers do not count the roll. The cross-check on every
    // motor (slack 0) catches it at the read after the step, and the message says what
    // it means for the wrist.
    let s = session(
        &[roll_deg(10.0), roll_deg(10.0)],
        Faults {
            hostile: Some(Hostile::WristStuck),
            ..Faults::default()
        },
        LiveConfig::default(),
        Actuators::default(),
    );
    let e = s.answers[0].as_ref().unwrap_err();
    for words in [
        "did not move as commanded",
        "motors 4 and 5 read 0 and 0",
        "the steps commanded put them at -43 and 43",
        "the roll 0 half-steps where 43 were commanded",
        "no further motion is sent",
    ] {
        assert!(e.contains(words), "{words}: {e}");
    }
    assert!(s.answers[1]
        .as_ref()
        .unwrap_err()
        .contains("halted earlier"));
    assert_eq!(s.report.first_lie_at, Some(2), "{:?}", s.report);
    assert_eq!(s.report.steps_after_lie, 0);
    assert_eq!(s.report.truth_roll_rad, 0.0, "the stuck wrist did not roll");
}

#[test]
fn a_pitch_that_creeps_within_each_motors_slack_is_caught_on_the_sum() {
    // Both wrist registers count one half-step more, the same way: with a slack of one
    // half-step each motor passes the per-motor check, but the pitch (m4 + m5)/2 moved.
    let config = LiveConfig {
        register_slack_half_steps: 1,
        ..LiveConfig::default()
    };
    let s = session(
        &[roll_deg(10.0), roll_deg(10.0)],
        Faults {
            hostile: Some(Hostile::PitchCreeps),
            ..Faults::default()
        },
        config,
        Actuators::default(),
    );
    let e = s.answers[0].as_ref().unwrap_err();
    for words in [
        "the wrist's motors 4 and 5 read -42 and 44 (from 0 and 0 at connection)",
        "the pitch (m4 + m5)/2 moved +1 half-steps",
        "the wrist did not move as commanded",
        "no further motion is sent",
    ] {
        assert!(e.contains(words), "{words}: {e}");
    }
    assert_eq!(s.report.steps_after_lie, 0, "{:?}", s.report);
    // Without the slack the per-motor check names the same creep.
    let s = session(
        &[roll_deg(10.0)],
        Faults {
            hostile: Some(Hostile::PitchCreeps),
            ..Faults::default()
        },
        LiveConfig::default(),
        Actuators::default(),
    );
    let e = s.answers[0].as_ref().unwrap_err();
    assert!(
        e.contains("the pitch (m4 + m5)/2 is 1 half-steps from its value at connection"),
        "{e}"
    );
}

#[test]
fn the_emulated_roll_has_its_backlash() {
    // Roll play of 3 half-steps: +43, then −43, leave the arm's roll 3 half-steps
    // short of where the registers say (0).
    let s = session(
        &[roll_deg(10.0), roll_deg(-10.0)],
        Faults::default(),
        LiveConfig::default(),
        Actuators {
            roll_backlash_half_steps: 3,
            ..Actuators::default()
        },
    );
    let obs: Vec<Observation> = s.answers.into_iter().map(|a| a.unwrap()).collect();
    assert_eq!(obs[1].roll_rad, Some(0.0));
    let truth = s.report.truth_roll_rad.to_degrees() * 4.27;
    assert!((truth - 0.0).abs() < 1e-9, "{truth}");
    // Out and back the other way round: the play shows.
    let s = session(
        &[roll_deg(-10.0), roll_deg(10.0)],
        Faults::default(),
        LiveConfig::default(),
        Actuators {
            roll_backlash_half_steps: 3,
            ..Actuators::default()
        },
    );
    let truth = s.report.truth_roll_rad.to_degrees() * 4.27;
    assert!((truth + 3.0).abs() < 1e-9, "{truth}");
}
