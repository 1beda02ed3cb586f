//! Ctrl-C (the rig's stop flag) ends every wait for the controller within a second: a
//! controller that has gone silent while the link allows it a minute a reply.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc};
use std::time::{Duration, Instant};

use coincide_arm::{ArmConfig, Joint, Joints};
use coincide_engine::{Actuators, IdealSensor, Request, Rig, SteppedRig};
use coincide_live::{pty, Emulator, Faults, LiveConfig, LiveRig, Readout, TeachMover};
use coincide_target::TargetDescriptor;

fn start() -> Joints {
    Joints::from_deg(-8.0, 38.0, 280.0)
}

/// Connects a live rig to an emulator that answers `answered` commands, then falls
/// silent; with `motion`, asks the rig for it. The stop flag is set 300 ms in; returns
/// how long after that the rig gave up, and its error.
fn stopped_while_waiting(answered: u64, motion: Option<Request>) -> (Duration, String) {
    let line = pty().unwrap();
    let config = LiveConfig {
        reply_timeout_ms: 60_000,
        retries: 3,
        ..LiveConfig::default()
    };
    let rig = SteppedRig::new(
        ArmConfig::teachmover(),
        TargetDescriptor::teachmover_t(),
        IdealSensor::new(8.0),
        Actuators::default(),
        start(),
    );
    let faults = Faults {
        silent_after: Some(answered),
        ..Faults::default()
    };
    let emulator = Emulator::new(ArmConfig::teachmover(), config.clone(), rig, faults);
    let serving = Arc::new(AtomicBool::new(false));
    let (master, path) = (line.master, line.path.clone());
    let s = serving.clone();
    let server = std::thread::spawn(move || emulator.serve(master, None, s));

    let stop = Arc::new(AtomicBool::new(false));
    let (tx, rx) = mpsc::channel();
    let flag = stop.clone();
    std::thread::spawn(move || {
        let result = (|| {
            let robot = TeachMover::open(&path, config.clone()).map_err(|e| e.to_string())?;
            let mut rig = LiveRig::connect(
                ArmConfig::teachmover(),
                config,
                robot,
                Readout::InputBit,
                start(),
                flag,
            )
            .map_err(|e| e.to_string())?;
            match motion {
                Some(m) => rig.execute(&m).map(|_| ()).map_err(|e| e.to_string()),
                None => Ok(()),
            }
        })();
        let _ = tx.send(result);
    });
    std::thread::sleep(Duration::from_millis(300));
    stop.store(true, Ordering::SeqCst);
    let clock = Instant::now();
    let got = rx.recv_timeout(Duration::from_secs(3));
    let waited = clock.elapsed();
    serving.store(true, Ordering::SeqCst);
    let _ = server.join();
    drop(line.slave);
    match got {
        Ok(Err(e)) => (waited, e),
        Ok(Ok(())) => panic!("the rig should have been stopped"),
        Err(_) => panic!("Ctrl-C was not honoured within 3 s of a wait for the controller"),
    }
}

#[test]
fn ctrl_c_ends_every_wait_for_the_controller_within_a_second() {
    let up = Request::Move {
        joint: Joint::Shoulder,
        delta_rad: 2f64.to_radians(),
    };
    for (state, answered, motion) in [
        ("the connection's @READ", 0, None),
        ("a @STEP's status", 1, Some(up)),
        ("the @READ after a step", 2, Some(up)),
    ] {
        let (waited, e) = stopped_while_waiting(answered, motion);
        assert!(waited < Duration::from_secs(1), "{state}: {waited:?}");
        assert!(
            e.contains("stopped by the operator (Ctrl-C)"),
            "{state}: {e}"
        );
    }
}
