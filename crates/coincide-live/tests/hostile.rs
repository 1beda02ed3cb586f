//! The emulator's hostile controllers against the live rig on a real pseudo-terminal:
//! each lie stops the rig before its next motion, and the slack on the registers is a
//! bound on their running total, not on each step.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use coincide_arm::{ArmConfig, Joint, Joints};
use coincide_engine::{Actuators, IdealSensor, Request, Rig, Seek, SteppedRig, Until};
use coincide_live::{
    pty, Emulator, EmulatorReport, Faults, Hostile, LiveConfig, LiveRig, Readout, TeachMover,
};
use coincide_target::TargetDescriptor;

fn start() -> Joints {
    Joints::from_deg(-8.0, 38.0, 280.0)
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
