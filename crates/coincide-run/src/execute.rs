//! A run: a [`RunSpec`] checked, its rig and engine built, the procedure run with an
//! optional recording, and the [`RunReport`].

use std::io::Write;
use std::path::Path;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use coincide_arm::Joints;
use coincide_engine::{
    run as run_engine, Actuators, AnalyticRig, Engine, Event, IdealSensor, Phase, Rig, SteppedRig,
};

use crate::error::check_probability;
use crate::recording::{json, RunRecording};
use crate::report::{offsets, pose_steps, FailureReport, FixedPoint, PlaneMm, RunReport};
use crate::sensor::{physical_sensor, SensorReport};
use crate::settings::Settings;
use crate::spec::{RigKind, RunSpec, SensorKind};
use crate::Error;

/// How a run is carried out (none of it changes what the run is).
#[derive(Debug, Default)]
pub struct RunOptions<'a> {
    /// Record the run to this HDF5 file (never overwritten).
    pub record: Option<&'a Path>,
    /// Name the GPU adapter in the notes.
    pub verbose: bool,
    /// Set by the caller (Ctrl-C) to stop a live rig's motion.
    pub stop: Option<Arc<AtomicBool>>,
}

/// A rig built from a specification, with what the engine needs to know of it.
pub struct BuiltRig {
    pub rig: Box<dyn Rig>,
    pub sensor: SensorReport,
    /// The settings the engine runs with (the sensing floor raised to the physical
    /// sensor's).
    pub settings: Settings,
    /// Where the simulated sensor or print is not the configured one: what differs, and
    /// the configured sensor.
    pub truth: Option<crate::TruthReport>,
}

impl std::fmt::Debug for BuiltRig {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BuiltRig")
            .field("sensor", &self.sensor)
            .finish_non_exhaustive()
    }
}

/// Checks everything in `spec` that can be checked without building anything.
pub fn check(spec: &RunSpec) -> Result<(), Error> {
    spec.settings.validate_engine()?;
    if !spec.start().is_finite() {
        return Err(Error::out_of_range(
            "start pose",
            format!("{:?} deg", spec.start_deg),
            "every angle must be a finite number",
        ));
    }
    if !spec.true_start().is_finite() {
        return Err(Error::out_of_range(
            "--true-start",
            format!("{:?} deg", spec.true_start_deg),
            "every angle must be a finite number",
        ));
    }
    if spec.true_sensor_config.is_some() || spec.true_inks.is_some() {
        let given = match (spec.true_sensor_config.is_some(), spec.true_inks.is_some()) {
            (true, true) => "--true-sensor and --true-inks",
            (true, false) => "--true-sensor",
            _ => "--true-inks",
        };
        match (spec.rig, spec.sensor) {
            (RigKind::Live, _) => {
                return Err(Error::Conflict(format!(
                    "{given} is for the simulated rig: a robot's sensor and print are what they are, unknown to coincide (give the emulator its own with `coincide emulate {given}`)"
                )))
            }
            (RigKind::Analytic, _) => {
                return Err(Error::Conflict(format!(
                    "{given} needs the simulated rig with the physical sensor: the analytic rig has the report's ideal sensor only; add --rig sim"
                )))
            }
            (RigKind::Sim, SensorKind::Ideal) => {
                return Err(Error::Conflict(format!(
                    "{given} needs the physical sensor: the ideal sensor has no optics or print to differ; leave out --sensor ideal"
                )))
            }
            (RigKind::Sim, SensorKind::Physical) => {}
        }
    }
    if let Some([dx, dy]) = spec.true_mount_offset_mm {
        if !(dx.is_finite() && dy.is_finite() && dx.hypot(dy) <= coincide_arm::MAX_MOUNT_OFFSET_MM)
        {
            return Err(Error::out_of_range(
                "--mount-offset",
                format!("[{dx}, {dy}] mm"),
                format!(
                    "two finite lengths (mm) within {} mm of the roll axis",
                    coincide_arm::MAX_MOUNT_OFFSET_MM
                ),
            ));
        }
        if spec.rig == RigKind::Live {
            return Err(Error::Conflict(
                "--mount-offset is for a simulated rig: a robot's true mount offset is unknown (give the emulator its own with `coincide emulate --mount-offset`)".into(),
            ));
        }
    }
    if spec.rig == RigKind::Live && spec.true_start_deg.is_some() {
        return Err(Error::Conflict(
            "--true-start is for a simulated rig: a robot's true start is unknown (give the emulator its own with `coincide emulate --true-start`)".into(),
        ));
    }
    if spec.rig != RigKind::Live {
        // The simulated arm starts where a real one can be: within its joint stops.
        if let Err(limit) = spec.settings.arm.check_limits(&spec.true_start()) {
            return Err(Error::out_of_range(
                if spec.true_start_deg.is_some() {
                    "--true-start"
                } else {
                    "start pose"
                },
                format!("{:?} deg", spec.true_start_deg.unwrap_or(spec.start_deg)),
                format!("the arm cannot be there: {limit}"),
            ));
        }
    }
    if !spec.baseline_deg.is_finite() {
        return Err(Error::out_of_range(
            "--baseline",
            spec.baseline_deg,
            "must be a finite angle in degrees",
        ));
    }
    check_probability("--missed-steps", spec.missed_steps)?;
    if spec.backlash_half_steps > 10_000 {
        return Err(Error::out_of_range(
            "--backlash",
            spec.backlash_half_steps,
            "must lie in [0, 10000] half-steps",
        ));
    }
    match spec.rig {
        RigKind::Analytic if spec.backlash_half_steps > 0 || spec.missed_steps > 0.0 => {
            Err(Error::Conflict(
                "--backlash and --missed-steps need a stepped rig: add --rig sim".into(),
            ))
        }
        RigKind::Analytic if spec.sensor == SensorKind::Physical => Err(Error::Conflict(
            "--sensor physical needs the simulated rig: add --rig sim (the analytic rig has the ideal sensor only)".into(),
        )),
        RigKind::Live if spec.live.is_none() => Err(Error::Conflict(
            "--rig live needs --port PATH: the TeachMover's serial port (or the path `coincide emulate` prints)".into(),
        )),
        _ => Ok(()),
    }
}

/// The rig's own target: the nominal one with line A misplaced by `misplace_e_mm`.
fn rig_target(spec: &RunSpec) -> Result<coincide_target::TargetDescriptor, Error> {
    let mut t = spec.settings.target.clone();
    t.line_a.e_mm += spec.misplace_e_mm;
    t.validate().map_err(|x| match x {
        coincide_arm::ConfigError::OutOfRange { value, valid, .. } => Error::OutOfRange {
            name: "--misplace-e".into(),
            value,
            expected: valid,
        },
        other => Error::Config(other),
    })?;
    Ok(t)
}

/// Builds the rig `spec` describes (checked first). `notes` gets the backend's notes.
pub fn build_rig(
    spec: &RunSpec,
    options: &RunOptions<'_>,
    notes: &mut dyn Write,
) -> Result<BuiltRig, Error> {
    check(spec)?;
    let mut truth = None;
    let (rig, sensor, settings): (Box<dyn Rig>, SensorReport, Settings) = match spec.rig {
        RigKind::Analytic => {
            let mut s = spec.settings.clone();
            let target = rig_target(spec)?;
            // Continuous seeks, no play, the ideal sensor: the model is all zero.
            crate::compensation::apply(spec.compensation, None, &mut s, &target, 0.0)?;
            let ideal = IdealSensor::new(s.engine.trigger_height_mm);
            let rig = AnalyticRig::new(s.arm.clone(), target, ideal, spec.true_start())
                .with_mount_offset(spec.true_mount_offset());
            (Box::new(rig), SensorReport::ideal(&s), s)
        }
        RigKind::Sim => {
            let (rig, report, s, t) = stepped_rig_with_truth(spec, options.verbose, notes)?;
            truth = t;
            (Box::new(rig), report, s)
        }
        RigKind::Live => {
            let live = spec
                .live
                .as_ref()
                .ok_or_else(|| Error::Conflict("--rig live needs --port PATH".into()))?;
            let mut s = spec.settings.clone();
            if spec.compensation == crate::Compensation::Model {
                // The robot's sensor is modelled by the configured one (the reference
                // sensor unless --sensor-file), over the nominal target's artwork.
                let target = s.target.clone();
                let physical = crate::compensation::model_spec(&spec.physical());
                let mut model = physical_sensor(&physical, &s, &target, options.verbose, notes)?;
                let step = f64::from(live.config.seek_step_half_steps);
                crate::compensation::apply(
                    spec.compensation,
                    Some(&mut model.sensor),
                    &mut s,
                    &target,
                    step,
                )?;
                let _ = writeln!(
                    notes,
                    "--compensation model: the edge model of the configured sensor over the nominal target (trigger height {:+.3} mm over its paper, line B {:+.3} mm at the trigger height); --compensation none turns it off",
                    s.engine.edge_model.trigger_height_offset_mm,
                    s.engine.edge_model.line_b_at(s.engine.trigger_height_mm)
                );
            } else {
                // A file's edge model (or none) with this robot's seek step and take-up.
                let target = s.target.clone();
                let step = f64::from(live.config.seek_step_half_steps);
                crate::compensation::apply(spec.compensation, None, &mut s, &target, step)?;
            }
            let stop = options.stop.clone().unwrap_or_default();
            let mut live = live.clone();
            if live.sensor_port.is_some() && live.config.board_v_on.is_none() {
                // The board's bit is checked against the configured sensor's trigger.
                let (on, off) = crate::sensor::trigger_thresholds(&spec.physical(), &s)?;
                live.config.board_v_on = Some(on);
                live.config.board_v_off = Some(live.config.board_v_off.unwrap_or(off).min(on));
            }
            if live.sensor_port.is_some() {
                // The board's thresholds: the bit's switch located by its signal.
                let t = live.config.board_v_on.zip(live.config.board_v_off);
                crate::compensation::use_signal(&mut s, spec.signal, t);
            }
            let (rig, report) = crate::live::live_rig(&live, &s, spec.start(), stop)?;
            (rig, report, s)
        }
    };
    Ok(BuiltRig {
        rig,
        sensor,
        settings,
        truth,
    })
}

/// Runs `spec`: builds its rig, runs the engine from the start estimate, records it
/// with `options.record`, calls `on_event` with every request and its answer, and
/// returns the report. A run that stops is [`Error::Run`], with the recording (if any)
/// finished and marked with the error.
pub fn execute(
    spec: &RunSpec,
    options: &RunOptions<'_>,
    notes: &mut dyn Write,
    on_event: &mut dyn FnMut(&Event),
) -> Result<RunReport, Error> {
    // The recording's path is taken before any work: a second run recording to it is
    // refused here, not after calibrating or moving.
    let lock = RunRecording::lock(options.record)?;
    let BuiltRig {
        mut rig,
        sensor,
        settings: s,
        truth: truth_report,
    } = build_rig(spec, options, notes)?;
    let start = spec.start();
    let mut engine =
        Engine::new(s.arm.clone(), &s.target, s.engine.clone(), start).map_err(Error::Refused)?;
    let mut recorder = match lock {
        Some(lock) => Some(RunRecording::create(lock, spec, &s, &sensor)?),
        None => None,
    };
    let mut events: Vec<Event> = Vec::new();
    let clock = std::time::Instant::now();
    let result = run_engine(&mut engine, rig.as_mut(), |ev| {
        if let Some(r) = recorder.as_mut() {
            r.record(ev);
        }
        on_event(ev);
        events.push(ev.clone());
    });
    if let Some(r) = recorder.as_mut() {
        r.check()?;
    }
    let outcome = match result {
        Ok(o) => o,
        Err(source) => {
            let e = Error::Run {
                source,
                pose: events.last().and_then(|ev| ev.truth),
            };
            if let Some(r) = recorder {
                let summary = FailureReport::of(&e);
                r.finish("error", &summary.error, "{}", &json(&summary))?;
            }
            return Err(e);
        }
    };
    let wall_time_s = clock.elapsed().as_secs_f64();
    let stats = rig.stats();
    // A robot does not know its true pose: the engine's estimate stands in for it.
    let truth_known = rig.truth().is_some();
    let truth = rig.truth().unwrap_or(outcome.pose);
    // Half-steps commanded, from the registers' changes between observations.
    let mut half_steps_moved: i64 = 0;
    let mut previous = s.arm.to_half_steps(&Joints::default());
    for ev in &events {
        let now = s.arm.to_half_steps(&ev.observation.registers);
        let d = now - previous;
        half_steps_moved += d.waist.abs() + d.shoulder.abs() + d.elbow.abs();
        previous = now;
    }
    let wrist = s.arm.wrist(&truth);
    let report = RunReport {
        status: crate::report::RunStatus::Ok,
        rig: spec.rig,
        half_steps_moved: stats.map_or(half_steps_moved, |x| x.half_steps_moved as i64),
        sensor,
        sensor_evaluations: stats.map(|x| x.sensor_evaluations),
        sensor_dispatches: stats.map(|x| x.sensor_dispatches),
        wall_time_s,
        seed: spec.seed,
        start: (&start).into(),
        true_start: spec.true_start_deg.map(|_| (&spec.true_start()).into()),
        final_pose: (&truth).into(),
        wrist_mm: PlaneMm {
            x: wrist.radial_mm,
            y: wrist.height_mm,
        },
        fixed_point: FixedPoint {
            pose: (&outcome.pose).into(),
            wrist_mm: PlaneMm {
                x: outcome.wrist.radial_mm,
                y: outcome.wrist.height_mm,
            },
        },
        error_um: truth_known.then_some(PlaneMm {
            x: 1000.0 * (wrist.radial_mm - outcome.wrist.radial_mm),
            y: 1000.0 * (wrist.height_mm - outcome.wrist.height_mm),
        }),
        truth_known,
        offsets: offsets(&s.arm, &outcome),
        registers: pose_steps(&s.arm, &outcome.registers),
        cycles: outcome.cycles,
        cycle_wrist_heights_mm: events
            .iter()
            .filter(|ev| matches!(ev.phase, Phase::Step2(_)))
            .filter_map(|ev| ev.truth.map(|t| s.arm.wrist(&t).height_mm))
            .collect(),
        line_b_radial_mm: outcome.line_b_radial_mm,
        requests: outcome.requests,
        seeks: outcome.seeks,
        edges: outcome.edges.clone(),
        engine: s.engine.clone(),
        target: s.target.name.clone(),
        misplace_e_mm: spec.misplace_e_mm,
        truth: truth_report,
    };
    if let Some(r) = recorder {
        r.finish("ok", "", &json(&outcome), &json(&report))?;
    }
    Ok(report)
}

/// A rig's failure before the first request (the sensor at the start pose).
fn start_error(e: coincide_engine::RigError) -> Error {
    Error::Run {
        source: coincide_engine::RunError::Rig {
            phase: Phase::ReadStart,
            source: e,
        },
        pose: None,
    }
}

/// The stepped rig of a simulated `spec` (its rig kind aside): at the start, with the
/// ideal or the physical sensor, the settings' sensing floor raised to the sensor's.
/// With `--true-sensor` or `--true-inks` the rig's sensor is the true one; the engine's
/// settings (sensing floor, edge model) are the configured sensor's.
pub fn stepped_rig(
    spec: &RunSpec,
    verbose: bool,
    notes: &mut dyn Write,
) -> Result<(SteppedRig, SensorReport, Settings), Error> {
    stepped_rig_with_truth(spec, verbose, notes).map(|(rig, report, s, _)| (rig, report, s))
}

/// A stepped rig, its sensor's description, the engine's settings, and what of the
/// simulated sensor differs from the configured one.
type SteppedParts = (
    SteppedRig,
    SensorReport,
    Settings,
    Option<crate::TruthReport>,
);

/// [`stepped_rig`], with what of the simulated sensor differs from the configured one.
fn stepped_rig_with_truth(
    spec: &RunSpec,
    verbose: bool,
    notes: &mut dyn Write,
) -> Result<SteppedParts, Error> {
    let mut s = spec.settings.clone();
    let target = rig_target(spec)?;
    let start = spec.true_start();
    let b = i64::from(spec.backlash_half_steps);
    let actuators = Actuators {
        backlash_half_steps: [b, b, b],
        roll_backlash_half_steps: b,
        missed_step_probability: spec.missed_steps,
        seed: spec.seed,
    };
    Ok(match spec.sensor {
        SensorKind::Ideal => {
            let ideal = IdealSensor::new(s.engine.trigger_height_mm);
            crate::compensation::apply(spec.compensation, None, &mut s, &target, 1.0)?;
            let report = SensorReport::ideal(&s);
            let rig = SteppedRig::new(s.arm.clone(), target, ideal, actuators, start)
                .with_mount_offset(spec.true_mount_offset())
                .map_err(start_error)?;
            (rig, report, s, None)
        }
        SensorKind::Physical => {
            // The configured sensor: the engine's sensing floor and edge model are its.
            let physical = spec.physical();
            let mut configured = physical_sensor(&physical, &s, &target, verbose, notes)?;
            s.engine.sensing_floor_mm = s.engine.sensing_floor_mm.max(configured.sensing_floor_mm);
            // The model is of the sensor as configured, before any fault.
            crate::compensation::apply_physical(
                spec.compensation,
                &physical,
                &mut configured.sensor,
                &mut s,
                &target,
                1.0,
            )?;
            // The simulated sensor: the true one where it is not the configured one,
            // calibrated as an operator would, over its own (true) paper at h.
            let (mut built, truth) = match spec.truth_physical() {
                None => (configured, None),
                Some(t) => {
                    let built = true_sensor(&t, &s, &target)?;
                    let report = crate::TruthReport {
                        differences: crate::truth_differences(&physical, &t),
                        configured: configured.report,
                    };
                    (built, Some(report))
                }
            };
            built.sensor.set_dead(spec.dead_sensor);
            // The engine reads the rig's own trigger: the thresholds set on it.
            let t = built.sensor.sensor();
            crate::compensation::use_signal(&mut s, spec.signal, Some((t.v_on(), t.v_off())));
            let rig =
                SteppedRig::with_sensor(s.arm.clone(), Box::new(built.sensor), actuators, start)
                    .and_then(|r| r.with_mount_offset(spec.true_mount_offset()))
                    .map_err(start_error)?;
            (
                rig,
                SensorReport::Physical(Box::new(built.report)),
                s,
                truth,
            )
        }
    })
}

/// The simulation's true sensor of `truth` over `target`: calibrated to fire at the
/// engine's trigger height over the true paper (what an operator setting the threshold
/// over the robot's own paper does); an error names the true sensor's options.
pub(crate) fn true_sensor(
    truth: &crate::PhysicalSpec,
    s: &Settings,
    target: &coincide_target::TargetDescriptor,
) -> Result<crate::BuiltSensor, Error> {
    physical_sensor(truth, s, target, false, &mut std::io::sink()).map_err(|e| match e {
        Error::SensorBlind { paper_reflectance } => Error::Conflict(format!(
            "the true sensor (--true-sensor, --true-inks) never fires over the true paper (ρ = {paper_reflectance}) at the trigger height {} mm: check the true sensor's and inks' files",
            s.engine.trigger_height_mm
        )),
        other => other,
    })
}
