//! The soak of the live mode (issue 16, item 5): whole initializations through the
//! emulator on real pseudo-terminals, each with a random mix of faults (delays, jitter,
//! lost and garbled bytes, withheld replies, silence, a disconnect, missed steps, and
//! one run in ten a hostile controller, and one in ten a hostile sensor board: a stale
//! second line, impossible voltages, a flood, a contradicting bit, a stuck signal,
//! escape sequences). Every run must end in success or a clear error within
//! [`RUN_BOUND`]; none may lose or double a step (the emulator's registers, the motors'
//! true positions in commanded half-steps, against what the driver believes), none may
//! send a motion after its error or after a hostile controller's answer, none more than
//! one after a hostile board's first impossible or contradictory answer, and a run that
//! succeeds must end at the pose it reports (the emulated arm's wrist within 0.5 mm of
//! the engine's fixed point) unless the motors missed steps.
//!
//! `cargo test -p coincide-live --test soak` runs the smoke soak (20 runs).
//! The full soak: `COINCIDE_SOAK_RUNS=1000 cargo test --release -p coincide-live --test
//! soak -- --ignored --nocapture` (prints the counts and the wall time; 8 runs at a
//! time, `COINCIDE_SOAK_THREADS`; `COINCIDE_SOAK_VERBOSE=1` prints every run).

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use coincide_arm::{ArmConfig, Joint, Joints};
use coincide_engine::{
    run, Actuators, Engine, EngineConfig, IdealSensor, Request, Rig, SteppedRig,
};
use coincide_live::{
    pty, Emulator, EmulatorReport, Faults, Hostile, HostileBoard, LiveConfig, LiveRig, Readout,
    SensorBoard, TeachMover,
};
use coincide_target::TargetDescriptor;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The longest a run may take, success or error. The link's settings below allow a
/// failing command at most (retries + 1) × (50 ms + a drain + a read back of
/// (retries + 2) × (2 × 50 ms + a drain)), about 4 s with quiet drains and 12 s with
/// flooding ones (each drain is bounded at 1 s); a run ends at its first failing
/// command, after at most a few seconds of honest traffic.
const RUN_BOUND: Duration = Duration::from_secs(30);

fn start() -> Joints {
    Joints::from_deg(-8.0, 38.0, 280.0)
}

fn config() -> LiveConfig {
    LiveConfig {
        reply_timeout_ms: 50,
        retries: 4,
        // The emulator's ideal-sensor board reads at most 0.4 V released, 4.5 V fired.
        board_v_on: Some(1.0),
        board_v_off: Some(0.9),
        ..LiveConfig::default()
    }
}

/// One run's faults, actuators and whether it reads the sensor board, drawn from `seed`.
fn draw(seed: u64) -> (Faults, Actuators, bool) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut faults = Faults::mixed(seed);
    // Delays slow the soak more than they test it: at most a few ms a reply.
    faults.delay_ms = faults.delay_ms.min(2);
    faults.jitter_ms = faults.jitter_ms.min(3);
    if rng.random_bool(0.1) {
        faults.hostile = Some(
            [
                Hostile::StuckRegisters,
                Hostile::AbsurdRegisters,
                Hostile::DoubledRegisters,
                Hostile::NewlineFlood,
            ][rng.random_range(0..4)],
        );
        faults.hostile_after = rng.random_range(0..300);
    }
    // One run in ten a hostile sensor board (and an honest controller that makes every
    // step, so that a success's pose can be checked against the emulated arm's).
    let mut board = rng.random_bool(0.1);
    if rng.random_bool(0.1) {
        board = true;
        faults.hostile = None;
        faults.missed_step_probability = 0.0;
        faults.hostile_board =
            Some(HostileBoard::ALL[rng.random_range(0..HostileBoard::ALL.len())]);
        faults.hostile_board_after = rng.random_range(0..300);
    }
    let b = rng.random_range(0..=3);
    let actuators = Actuators {
        backlash_half_steps: [b, b, b],
        roll_backlash_half_steps: b,
        missed_step_probability: 0.0,
        seed,
    };
    (faults, actuators, board)
}

/// How one run ended.
#[derive(Debug)]
struct Run {
    seed: u64,
    faults: Faults,
    result: Result<(), String>,
    elapsed: Duration,
    emulator: EmulatorReport,
    /// The driver's belief at the end: the registers its acknowledged steps put them at,
    /// and a step whose outcome it does not know.
    belief: (Option<[i64; 6]>, Option<[i64; 6]>),
    /// `@STEP`s the driver sent by its error, and after a further motion was asked of it.
    steps_sent: (u64, u64),
    /// The registers the rig last read, on success.
    read: Option<[i64; 6]>,
    /// Whether the trigger came from the sensor board.
    board: bool,
    /// On success: how far the emulated arm's wrist ended from the engine's fixed point
    /// (mm), and its waist from the engine's (degrees).
    pose_error: Option<(f64, f64)>,
}

fn soak_run(seed: u64) -> Run {
    soak_run_with(seed, None)
}

/// One run from `seed`, its board made hostile with `force` where given.
fn soak_run_with(seed: u64, force: Option<HostileBoard>) -> Run {
    let (mut faults, actuators, mut board) = draw(seed);
    if let Some(h) = force {
        board = true;
        faults.hostile = None;
        faults.missed_step_probability = 0.0;
        faults.hostile_board = Some(h);
        faults.hostile_board_after = seed % 200;
    }
    let arm = ArmConfig::teachmover();
    let line = pty().unwrap();
    let board_line = board.then(|| pty().unwrap());
    let rig = SteppedRig::new(
        arm.clone(),
        TargetDescriptor::teachmover_t(),
        IdealSensor::new(8.0),
        actuators,
        start(),
    );
    let emulator = Emulator::new(arm.clone(), config(), rig, faults.clone());
    let stop = Arc::new(AtomicBool::new(false));
    let (master, path) = (line.master, line.path.clone());
    let s = stop.clone();
    let board_path = board_line.as_ref().map(|b| b.path.clone());
    let (board_master, board_slave) = match board_line {
        Some(b) => (Some(b.master), Some(b.slave)),
        None => (None, None),
    };
    let server = std::thread::spawn(move || emulator.serve(master, board_master, s));
    let clock = Instant::now();
    let mut belief = (None, None);
    let mut steps_sent = (0, 0);
    let mut read = None;
    let mut outcome = None;
    let result = (|| {
        let robot = TeachMover::open(&path, config()).map_err(|e| e.to_string())?;
        let readout = match &board_path {
            Some(p) => Readout::Board(SensorBoard::open(p, config()).map_err(|e| e.to_string())?),
            None => Readout::InputBit,
        };
        let mut rig = LiveRig::connect(
            arm.clone(),
            config(),
            robot,
            readout,
            start(),
            Arc::new(AtomicBool::new(false)),
        )
        .map_err(|e| e.to_string())?;
        let mut engine = Engine::new(
            arm.clone(),
            &TargetDescriptor::teachmover_t(),
            EngineConfig::default(),
            start(),
        )
        .unwrap();
        let result = run(&mut engine, &mut rig, |_| {});
        belief = rig.belief();
        steps_sent.0 = rig.steps_sent();
        match result {
            Ok(o) => {
                outcome = Some(o);
                read = Some(rig.motor_counts());
                steps_sent.1 = steps_sent.0;
                Ok(())
            }
            Err(e) => {
                // Asked for more after its error, the rig sends nothing.
                let again = rig.execute(&Request::Move {
                    joint: Joint::Shoulder,
                    delta_rad: 1f64.to_radians(),
                });
                assert!(again.is_err(), "seed {seed}: a motion after an error");
                steps_sent.1 = rig.steps_sent();
                Err(e.to_string())
            }
        }
    })();
    let elapsed = clock.elapsed();
    // Whatever is still on its way reaches the emulator before it is stopped.
    std::thread::sleep(Duration::from_millis(10));
    stop.store(true, Ordering::SeqCst);
    let emulator = server.join().unwrap();
    drop((line.slave, board_slave));
    let pose_error = outcome.map(|o| {
        let w = arm.wrist(&emulator.truth);
        (
            (w.radial_mm - o.wrist.radial_mm).hypot(w.height_mm - o.wrist.height_mm),
            (emulator.truth.waist_rad - o.pose.waist_rad)
                .to_degrees()
                .abs(),
        )
    });
    Run {
        seed,
        faults,
        result,
        elapsed,
        emulator,
        belief,
        steps_sent,
        read,
        board,
        pose_error,
    }
}

/// Checks one run; returns the kind of its end, for the tally.
fn check(r: &Run) -> String {
    let what = format!("seed {} ({})", r.seed, r.faults.kinds());
    assert!(
        r.elapsed < RUN_BOUND,
        "{what}: {:?} past the bound {RUN_BOUND:?}",
        r.elapsed
    );
    // Nothing sent after an error; nothing the emulator got that the driver did not send.
    assert_eq!(
        r.steps_sent.0, r.steps_sent.1,
        "{what}: a step after the error"
    );
    assert!(
        r.emulator.steps <= r.steps_sent.0,
        "{what}: the emulator got {} @STEP, the driver sent {}",
        r.emulator.steps,
        r.steps_sent.0
    );
    assert_eq!(
        r.emulator.steps_after_lie, 0,
        "{what}: a @STEP after a hostile answer"
    );
    // A hostile board's lie is caught at the answer, except a stuck signal, which the
    // motion contradicts (on the driver's estimate of the height against the truth).
    assert!(
        r.emulator.steps_after_board_lie <= 1,
        "{what}: {} @STEPs after the board's first impossible or contradictory answer: {:?}",
        r.emulator.steps_after_board_lie,
        r.result
    );
    assert!(r.board || r.faults.hostile_board.is_none(), "{what}");
    let hostile = r.faults.hostile.is_some() && r.emulator.first_lie_at.is_some();
    let truth = r.emulator.counts;
    let (expected, in_flight) = r.belief;
    match &r.result {
        Ok(()) => {
            assert!(!hostile, "{what}: a run believed a hostile controller");
            assert!(
                r.emulator.first_board_lie_at.is_none(),
                "{what}: a run believed a hostile board"
            );
            if r.faults.missed_step_probability == 0.0 {
                // Success only with the pose it reports.
                let (mm, deg) = r.pose_error.unwrap();
                assert!(
                    mm < 0.5 && deg < 0.5,
                    "{what}: exit 0 with the arm {mm:.3} mm and {deg:.3}° from the pose reported"
                );
            }
            // Exactly the steps the driver believes made: none lost, none doubled.
            assert_eq!(Some(truth), expected, "{what}: registers");
            assert_eq!(Some(truth), r.read, "{what}: registers read");
            assert_eq!(in_flight, None, "{what}");
            assert_eq!(truth[5], truth[2], "{what}: the gripper follows the elbow");
            "success".into()
        }
        Err(e) => {
            assert!(!e.trim().is_empty(), "{what}: an empty error");
            if !hostile && expected.is_some() {
                // The emulator made what the driver believes, or also the one step
                // whose reply was lost when the link failed.
                assert!(
                    Some(truth) == expected || Some(truth) == in_flight,
                    "{what}: the emulator is at {truth:?}, the driver believes {expected:?} (in flight {in_flight:?}): {e}"
                );
            }
            let kind = [
                (
                    "sensor board cannot be trusted",
                    "error: the sensor board cannot be trusted",
                ),
                // At the connection, before the rig's own words.
                (
                    "protocol violation",
                    "error: the sensor board cannot be trusted",
                ),
                (
                    "impossible answer from the sensor board",
                    "error: the sensor board cannot be trusted",
                ),
                (
                    "cannot be trusted",
                    "error: the controller cannot be trusted",
                ),
                ("did not fall silent", "error: a flooding line"),
                ("no well-formed reply", "error: no well-formed reply"),
                ("disconnected", "error: disconnected"),
                (
                    "after a lost reply",
                    "error: a lost reply, the registers neither",
                ),
                ("answered '@STEP", "error: a status the controller reports"),
            ]
            .iter()
            .find(|(k, _)| e.contains(k))
            .map_or("error: the engine's (no sign of a link fault)", |(_, v)| v);
            assert!(
                !kind.starts_with("error: the engine") || r.faults.missed_step_probability > 0.0,
                "{what}: an engine error without missed steps: {e}"
            );
            kind.into()
        }
    }
}

/// `runs` runs from `first_seed` on, `threads` at a time (each on its own pty: the runs
/// wait on the line far more than they compute).
fn soak(runs: u64, first_seed: u64, threads: u64) -> (BTreeMap<String, u64>, Duration, Duration) {
    let clock = Instant::now();
    let mut tally: BTreeMap<String, u64> = BTreeMap::new();
    let mut faults: BTreeMap<String, u64> = BTreeMap::new();
    let mut longest = Duration::ZERO;
    let next = std::sync::atomic::AtomicU64::new(first_seed);
    let (tx, rx) = std::sync::mpsc::channel::<Run>();
    std::thread::scope(|scope| {
        for _ in 0..threads.max(1) {
            let (tx, next) = (tx.clone(), &next);
            scope.spawn(move || loop {
                let seed = next.fetch_add(1, Ordering::SeqCst);
                if seed >= first_seed + runs {
                    break;
                }
                if tx.send(soak_run(seed)).is_err() {
                    break;
                }
            });
        }
        drop(tx);
        for r in rx {
            let kind = check(&r);
            if std::env::var_os("COINCIDE_SOAK_VERBOSE").is_some() {
                eprintln!(
                    "seed {}: {:.2?} {}{} {} commands: {kind}",
                    r.seed,
                    r.elapsed,
                    r.faults.kinds(),
                    if r.board { " (board)" } else { "" },
                    r.emulator.commands
                );
                if let Err(e) = &r.result {
                    eprintln!("    {e}");
                }
            }
            *tally.entry(kind).or_default() += 1;
            for k in r.faults.kinds().split('+') {
                *faults.entry(k.to_string()).or_default() += 1;
            }
            if let Some(h) = r.faults.hostile_board {
                *faults.entry(format!("board {h:?}")).or_default() += 1;
            }
            if r.board {
                *faults.entry("board".into()).or_default() += 1;
            }
            longest = longest.max(r.elapsed);
        }
    });
    let wall = clock.elapsed();
    eprintln!("soak: {runs} runs in {wall:.1?}, the longest {longest:.2?} (bound {RUN_BOUND:?})");
    eprintln!("  faults (runs with each on): {faults:?}");
    for (k, n) in &tally {
        eprintln!("  {n:5}  {k}");
    }
    (tally, wall, longest)
}

#[test]
fn a_smoke_soak_of_20_faulty_live_runs_loses_no_step_and_moves_nothing_after_an_error() {
    let (tally, wall, _) = soak(20, 1_000_000, 4);
    assert_eq!(tally.values().sum::<u64>(), 20);
    assert!(tally.contains_key("success"), "{tally:?}");
    assert!(wall < Duration::from_secs(60), "{wall:?}");
}

#[test]
fn every_hostile_board_in_a_short_soak_stops_with_at_most_one_motion_after_its_lie() {
    // Each mode once, at a random point of a faulty run (the full soak draws them).
    for (i, h) in HostileBoard::ALL.into_iter().enumerate() {
        let r = soak_run_with(2_000_000 + i as u64 * 37, Some(h));
        let kind = check(&r);
        if r.emulator.first_board_lie_at.is_some() {
            assert!(kind.starts_with("error"), "{h:?}: {kind}");
        }
    }
}

#[test]
#[ignore = "the full soak: COINCIDE_SOAK_RUNS=1000 (minutes)"]
fn the_full_soak_of_faulty_live_runs() {
    let runs = std::env::var("COINCIDE_SOAK_RUNS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1000);
    let threads = std::env::var("COINCIDE_SOAK_THREADS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(8);
    let first = std::env::var("COINCIDE_SOAK_FIRST_SEED")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(0);
    let (tally, _, _) = soak(runs, first, threads);
    assert_eq!(tally.values().sum::<u64>(), runs);
}
