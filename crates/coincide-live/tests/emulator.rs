//! The live rig against the emulator over a real pseudo-terminal: a full initialization
//! that ends where the simulated rig ends, and every injected fault ending in recovery
//! or a clear error within a bounded time.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use coincide_arm::{ArmConfig, Joints};
use coincide_engine::{
    run, Actuators, Engine, EngineConfig, Event, IdealSensor, Outcome, Rig, RunError, SteppedRig,
};
use coincide_live::{
    pty, Emulator, EmulatorReport, Faults, LiveConfig, LiveRig, Readout, TeachMover,
};
use coincide_target::TargetDescriptor;

fn start() -> Joints {
    Joints::from_deg(-8.0, 38.0, 280.0)
}

fn stepped(actuators: Actuators) -> SteppedRig {
    SteppedRig::new(
        ArmConfig::teachmover(),
        TargetDescriptor::teachmover_t(),
        IdealSensor::new(8.0),
        actuators,
        start(),
    )
}

fn engine() -> Engine {
    Engine::new(
        ArmConfig::teachmover(),
        &TargetDescriptor::teachmover_t(),
        EngineConfig::default(),
        start(),
    )
    .unwrap()
}

struct Live {
    result: Result<Outcome, RunError>,
    events: Vec<Event>,
    emulator: EmulatorReport,
    elapsed: Duration,
}

/// A whole initialization through the emulator on a pseudo-terminal.
fn live_run(actuators: Actuators, faults: Faults, config: LiveConfig) -> Live {
    let line = pty().unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let emulator = Emulator::new(
        ArmConfig::teachmover(),
        config.clone(),
        stepped(actuators),
        faults,
    );
    let (master, path) = (line.master, line.path.clone());
    let s = stop.clone();
    let server = std::thread::spawn(move || emulator.serve(master, None, s));
    let clock = Instant::now();
    let mut events = Vec::new();
    let result = (|| {
        let robot = TeachMover::open(&path, config.clone()).map_err(|e| RunError::Rig {
            phase: coincide_engine::Phase::ReadStart,
            source: coincide_engine::RigError::Robot {
                why: e.to_string(),
                halted: false,
                arm: String::new(),
            },
        })?;
        let mut rig = LiveRig::connect(
            ArmConfig::teachmover(),
            config.clone(),
            robot,
            Readout::InputBit,
            start(),
            Arc::new(AtomicBool::new(false)),
        )
        .map_err(|e| RunError::Rig {
            phase: coincide_engine::Phase::ReadStart,
            source: coincide_engine::RigError::Robot {
                why: e.to_string(),
                halted: false,
                arm: String::new(),
            },
        })?;
        run(&mut engine(), &mut rig, |e| events.push(e.clone()))
    })();
    let elapsed = clock.elapsed();
    stop.store(true, Ordering::SeqCst);
    let emulator = server.join().unwrap();
    drop(line.slave);
    Live {
        result,
        events,
        emulator,
        elapsed,
    }
}

#[test]
fn a_live_initialization_on_the_emulator_ends_where_the_simulated_rig_ends() {
    for actuators in [
        Actuators::default(),
        Actuators {
            backlash_half_steps: [2, 2, 2],
            ..Default::default()
        },
    ] {
        let live = live_run(actuators, Faults::default(), LiveConfig::default());
        let outcome = live.result.unwrap();

        let mut sim = stepped(actuators);
        let mut sim_events = Vec::new();
        let sim_outcome = run(&mut engine(), &mut sim, |e| sim_events.push(e.clone())).unwrap();

        // The same requests and observations, one for one, and the same end.
        assert_eq!(live.events.len(), sim_events.len());
        for (l, s) in live.events.iter().zip(&sim_events) {
            assert_eq!((l.phase, l.request), (s.phase, s.request));
            assert_eq!(l.observation, s.observation, "{}", l.phase);
            assert_eq!(l.truth, None, "a robot does not know its true pose");
        }
        assert_eq!(outcome.pose, sim_outcome.pose);
        assert_eq!(outcome.registers, sim_outcome.registers);
        assert_eq!(Some(live.emulator.truth), sim.truth());
    }
}

#[test]
fn short_delays_and_lost_bytes_are_recovered() {
    let config = LiveConfig {
        reply_timeout_ms: 60,
        retries: 5,
        ..LiveConfig::default()
    };
    let clean = live_run(Actuators::default(), Faults::default(), config.clone());
    let clean = clean.result.unwrap();
    for faults in [
        Faults {
            delay_ms: 2,
            ..Faults::default()
        },
        Faults {
            drop_probability: 0.01,
            seed: 3,
            ..Faults::default()
        },
        Faults {
            garble_probability: 0.01,
            seed: 4,
            ..Faults::default()
        },
    ] {
        let live = live_run(Actuators::default(), faults.clone(), config.clone());
        let outcome = live.result.unwrap_or_else(|e| panic!("{faults:?}: {e}"));
        // Recovery is exact: no step lost or doubled.
        assert_eq!(outcome.registers, clean.registers, "{faults:?}");
        assert_eq!(outcome.pose, clean.pose, "{faults:?}");
        assert!(
            live.elapsed < Duration::from_secs(120),
            "{faults:?}: {:?}",
            live.elapsed
        );
    }
}

fn failure(faults: Faults) -> (String, Live) {
    let config = LiveConfig {
        reply_timeout_ms: 100,
        retries: 2,
        ..LiveConfig::default()
    };
    let live = live_run(Actuators::default(), faults, config);
    let Err(e) = &live.result else {
        panic!("the run should fail: {:?}", live.result)
    };
    (e.to_string(), live)
}

#[test]
fn a_silent_line_is_a_clear_error_with_the_arm_left_where_it_is() {
    let (e, live) = failure(Faults {
        silent_after: Some(40),
        ..Faults::default()
    });
    assert!(
        e.contains("no well-formed reply") && e.contains("no further motion"),
        "{e}"
    );
    assert!(e.contains("the registers read"), "{e}");
    // Bounded: 3 attempts of 100 ms, a few times over, not a hang.
    assert!(live.elapsed < Duration::from_secs(10), "{:?}", live.elapsed);
    assert!(!live.events.is_empty());
}

#[test]
fn a_long_delay_on_every_reply_is_a_clear_error() {
    let (e, live) = failure(Faults {
        delay_ms: 400,
        ..Faults::default()
    });
    assert!(
        e.contains("no well-formed reply") && e.contains("timed out"),
        "{e}"
    );
    assert!(live.elapsed < Duration::from_secs(20), "{:?}", live.elapsed);
}

#[test]
fn a_disconnect_is_a_clear_error() {
    let (e, live) = failure(Faults {
        disconnect_after: Some(30),
        ..Faults::default()
    });
    assert!(
        e.contains("disconnected") || e.contains("no well-formed reply"),
        "{e}"
    );
    assert!(e.contains("no further motion"), "{e}");
    assert!(live.elapsed < Duration::from_secs(10), "{:?}", live.elapsed);
}

#[test]
fn missed_steps_go_unseen_by_the_registers_but_the_run_completes() {
    let actuators = Actuators {
        missed_step_probability: 0.01,
        seed: 9,
        ..Default::default()
    };
    let live = live_run(actuators, Faults::default(), LiveConfig::default());
    let outcome = live.result.unwrap();
    let arm = ArmConfig::teachmover();
    // The registers count what was commanded; the true pose lost steps.
    let commanded = arm.to_half_steps(&outcome.registers);
    let truth = arm.to_half_steps(&(live.emulator.truth - start()));
    assert_ne!(commanded, truth);
    assert_eq!(live.emulator.counts[0], commanded.waist);
}

#[test]
fn the_rig_refuses_motions_outside_the_limits_or_below_its_floor_and_sends_nothing() {
    use coincide_arm::Joint;
    use coincide_engine::RigError;
    let line = pty().unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let config = LiveConfig::default();
    let emulator = Emulator::new(
        ArmConfig::teachmover(),
        config.clone(),
        stepped(Actuators::default()),
        Faults::default(),
    );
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
    // The waist to 100°, past its 90° stop.
    let beyond = rig.execute(&coincide_engine::Request::Move {
        joint: Joint::Waist,
        delta_rad: 108f64.to_radians(),
    });
    assert!(matches!(beyond, Err(RigError::Limit(_))), "{beyond:?}");
    // The shoulder 30° down: the sensor face would go through the surface.
    let through = rig.execute(&coincide_engine::Request::Move {
        joint: Joint::Shoulder,
        delta_rad: -30f64.to_radians(),
    });
    let Err(RigError::BelowFloor { joint, face_mm, .. }) = through else {
        panic!("{through:?}")
    };
    assert_eq!(joint, Joint::Shoulder);
    assert!(face_mm < 0.0, "{face_mm}");
    assert!(through.unwrap_err().to_string().contains("hard_floor_mm"));
    stop.store(true, Ordering::SeqCst);
    let report = server.join().unwrap();
    drop(line.slave);
    // Only the connection's @READ reached the controller: nothing moved.
    assert_eq!(report.counts, [0; 6]);
    assert_eq!(report.commands, 1);
    assert_eq!(report.truth, start());
}
