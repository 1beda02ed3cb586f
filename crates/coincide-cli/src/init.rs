//! `coincide init`: the procedure against a rig.

use std::io::Write;

use clap::{Args, ValueEnum};
use coincide_arm::{wrap_360_deg, ArmConfig, HalfSteps, Joints};
use coincide_engine::{
    run as run_engine, Actuators, AnalyticRig, Engine, Event, Geometry, IdealSensor, Phase, Rig,
    RunError, SteppedRig,
};
use coincide_sensor::{Sensor, SensorConfig};
use serde::{Deserialize, Serialize};
use serde_json::json;

use crate::settings::Settings;
use crate::{CliError, ConfigFiles, Format};

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RigKind {
    /// The report's model: continuous joints, the ideal sensor, exact crossings.
    Analytic,
    /// A simulated TeachMover: joints in integer half-steps (with --backlash and
    /// --missed-steps), the physical sensor over the target artwork (or --sensor ideal).
    Sim,
    /// A real TeachMover on the serial port --port (or `coincide emulate`'s), the sensor
    /// on an input bit or on the board at --sensor-port.
    Live,
}

/// `--sensor`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SensorKind {
    /// The report's ideal sensor: fires at h over white, releases over black.
    Ideal,
    /// The physical IR sensor (coincide-sensor) over the target artwork rendered at
    /// --dpi, calibrated to fire at h over the paper.
    Physical,
}

impl RigKind {
    fn name(self) -> &'static str {
        match self {
            RigKind::Analytic => "analytic",
            RigKind::Sim => "sim",
            RigKind::Live => "live",
        }
    }

    fn describe(self) -> &'static str {
        match self {
            RigKind::Analytic => "analytic rig (continuous joints)",
            RigKind::Sim => "simulated rig (half-steps)",
            RigKind::Live => "live TeachMover",
        }
    }
}

#[derive(Debug, Args)]
pub struct InitArgs {
    /// Which rig answers the engine's requests.
    #[arg(long, value_enum, default_value = "analytic")]
    pub rig: RigKind,
    /// Start pose in degrees, any of waist=DEG,shoulder=DEG,elbow=DEG; omitted joints
    /// keep the default start (waist -8, shoulder 38, elbow 280: the sensor 20 mm above
    /// white paper, beyond line B, on the free side of line A).
    #[arg(long, value_name = "waist=DEG,shoulder=DEG,elbow=DEG")]
    pub start: Option<String>,
    #[command(flatten)]
    pub files: ConfigFiles,
    /// Shoulder/elbow cycles after the first step 2 [default: 3, or the engine file's].
    #[arg(long, value_name = "N")]
    pub cycles: Option<u32>,
    /// Sensor face height at which the sensor fires, h (mm) [default: 8]; D = L3 + h.
    #[arg(long, value_name = "MM", allow_negative_numbers = true)]
    pub trigger_height: Option<f64>,
    /// Step 3's shoulder back rotation A_r (deg) [default: 2].
    #[arg(long, value_name = "DEG", allow_negative_numbers = true)]
    pub back_rotation_shoulder: Option<f64>,
    /// Step 3's elbow back rotation B_r (deg) [default: 5].
    #[arg(long, value_name = "DEG", allow_negative_numbers = true)]
    pub back_rotation_elbow: Option<f64>,
    /// Waist offset δ back into the start quadrant after line A (deg) [default: 5].
    #[arg(long, value_name = "DEG", allow_negative_numbers = true)]
    pub waist_offset: Option<f64>,
    /// Run the report's precise waist procedure (section 4) before the waist search.
    #[arg(long)]
    pub precise_waist: bool,
    #[command(flatten)]
    pub edges: crate::EdgeArgs,
    /// Simulate a target misplaced by this offset of line A from the waist axis (mm):
    /// the rig's target has it, the engine still assumes the descriptor's e.
    #[arg(
        long,
        value_name = "MM",
        default_value_t = 0.0,
        allow_negative_numbers = true,
        allow_negative_numbers = true
    )]
    pub misplace_e: f64,
    /// With --rig sim: play between each motor and its joint (half-steps).
    #[arg(long, value_name = "HALF-STEPS", default_value_t = 0)]
    pub backlash: u32,
    /// With --rig sim: probability that a commanded half-step is lost (the register
    /// still counts it), in [0, 1).
    #[arg(long, value_name = "P", default_value_t = 0.0)]
    pub missed_steps: f64,
    /// With --rig sim: seed of the missed-step generator and the sensor noise (same
    /// seed, same run, bit for bit).
    #[arg(long, value_name = "N", default_value_t = 1)]
    pub seed: u64,
    /// The sensor [default: physical with --rig sim; the analytic rig has only ideal].
    #[arg(long, value_enum)]
    pub sensor: Option<SensorKind>,
    /// Flux backend of the physical sensor: cpu (reference integrator), gpu (wgpu
    /// renderer), auto (the GPU where an adapter exists).
    #[arg(long, value_enum, default_value = "auto")]
    pub backend: crate::sensor::Backend,
    /// Physical sensor settings (TOML, see `coincide sensor config`); its calibration
    /// height is set to the trigger height h.
    #[arg(long, value_name = "FILE")]
    pub sensor_file: Option<std::path::PathBuf>,
    /// Resolution the target artwork is rendered at for the physical sensor (dpi).
    #[arg(long, value_name = "DPI", default_value_t = 300.0)]
    pub dpi: f64,
    /// Ink the target is printed with (see `coincide sensor scan --help`).
    #[arg(long, value_name = "NAME", default_value = "carbon-black")]
    pub ink: String,
    /// Angle from the arm's plane (radially outward) to the sensor's baseline, emitter
    /// side (deg).
    #[arg(
        long,
        value_name = "DEG",
        default_value_t = 0.0,
        allow_negative_numbers = true
    )]
    pub baseline: f64,
    /// With --rig live: the TeachMover's serial port (e.g. /dev/ttyUSB0, or the path
    /// `coincide emulate` prints).
    #[arg(long, value_name = "PATH")]
    pub port: Option<String>,
    /// With --rig live: the external sensor board's serial port (its protocol in the
    /// README); without it the trigger is read from the @READ input bit.
    #[arg(long, value_name = "PATH")]
    pub sensor_port: Option<String>,
    /// With --rig live: the link's settings (TOML: baud, timeouts, retries, speed,
    /// motor signs, sensor bit and polarity, seek step; see the README).
    #[arg(long, value_name = "FILE")]
    pub live_settings: Option<std::path::PathBuf>,
    /// Record the run to this HDF5 file (schema: docs/recording-schema.md): the
    /// configuration, every request and observation, the result. Never overwrites a file.
    #[arg(long, value_name = "FILE.h5")]
    pub record: Option<std::path::PathBuf>,
    /// Output format.
    #[arg(long, value_enum, default_value = "text")]
    pub format: Format,
}

/// The default start: sensor 20 mm above white paper beyond line B, 8° off line A.
pub const DEFAULT_START_DEG: [f64; 3] = [-8.0, 38.0, 280.0];

/// Parses `waist=DEG,shoulder=DEG,elbow=DEG` (any subset) over the default start.
pub fn parse_start(text: Option<&str>) -> Result<Joints, CliError> {
    let mut deg = DEFAULT_START_DEG;
    for part in text
        .unwrap_or("")
        .split(',')
        .map(str::trim)
        .filter(|p| !p.is_empty())
    {
        let (key, value) = part.split_once('=').ok_or_else(|| {
            CliError::bad_input(format!(
                "--start: '{part}' is not KEY=DEG; use e.g. --start waist=-8,shoulder=38,elbow=280"
            ))
        })?;
        let index = match key.trim() {
            "waist" => 0,
            "shoulder" => 1,
            "elbow" => 2,
            other => {
                return Err(CliError::bad_input(format!(
                    "--start: unknown joint '{other}'; the joints are waist, shoulder and elbow"
                )))
            }
        };
        let v: f64 = value.trim().parse().map_err(|_| {
            CliError::bad_input(format!(
                "--start: {key} = '{value}' is not a number of degrees"
            ))
        })?;
        if !v.is_finite() {
            return Err(CliError::bad_input(format!(
                "--start: {key} = {v}: must be a finite angle in degrees"
            )));
        }
        deg[index] = v;
    }
    Ok(Joints::from_deg(deg[0], deg[1], deg[2]))
}

fn pose_json(j: &Joints) -> serde_json::Value {
    json!({
        "waist_deg": j.waist_rad.to_degrees(),
        "shoulder_deg": j.shoulder_rad.to_degrees(),
        "elbow_deg": wrap_360_deg(j.elbow_rad.to_degrees()),
    })
}

fn steps_json(s: &HalfSteps) -> serde_json::Value {
    json!({"waist": s.waist, "shoulder": s.shoulder, "elbow": s.elbow})
}

fn pose_text(j: &Joints) -> String {
    format!(
        "waist {:8.3}°  shoulder {:8.3}°  elbow {:8.3}°",
        j.waist_rad.to_degrees(),
        j.shoulder_rad.to_degrees(),
        wrap_360_deg(j.elbow_rad.to_degrees())
    )
}

pub fn run(
    args: &InitArgs,
    verbose: bool,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<(), CliError> {
    let spec = RunSpec::from_args(args)?;
    execute(
        &spec,
        args.format,
        args.record.as_deref(),
        verbose,
        out,
        err,
    )
    .map(|_| ())
}

/// Everything a run of `init` is made from, resolved from the options and files: what
/// `--record` keeps (the recording's `run_json`) and `replay --rig sim` runs again.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSpec {
    pub rig: RigKind,
    pub sensor: SensorKind,
    pub backend: crate::sensor::Backend,
    /// The operator's start estimate, and the rig's true start (deg).
    pub start_deg: [f64; 3],
    pub misplace_e_mm: f64,
    pub backlash_half_steps: u32,
    pub missed_steps: f64,
    pub seed: u64,
    pub dpi: f64,
    pub ink: String,
    pub baseline_deg: f64,
    /// The physical sensor's settings (`--sensor-file`'s contents; `None`: defaults).
    pub sensor_config: Option<SensorConfig>,
    /// The live link, with --rig live.
    pub live: Option<LiveSpec>,
    pub settings: Settings,
}

/// The live rig's ports and settings.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LiveSpec {
    pub port: String,
    pub sensor_port: Option<String>,
    pub config: coincide_live::LiveConfig,
}

impl RunSpec {
    /// The run `init`'s options describe, checked.
    pub fn from_args(args: &InitArgs) -> Result<Self, CliError> {
        let mut s = Settings::load(&args.files)?;
        let e = &mut s.engine;
        if let Some(v) = args.cycles {
            e.cycles = v;
        }
        if let Some(v) = args.trigger_height {
            e.trigger_height_mm = v;
        }
        if let Some(v) = args.back_rotation_shoulder {
            e.back_rotation_shoulder_deg = v;
        }
        if let Some(v) = args.back_rotation_elbow {
            e.back_rotation_elbow_deg = v;
        }
        if let Some(v) = args.waist_offset {
            e.waist_offset_deg = v;
        }
        e.precise_waist |= args.precise_waist;
        args.edges.apply(e)?;
        let start = parse_start(args.start.as_deref())?;
        let sensor_config = match &args.sensor_file {
            Some(p) => Some(SensorConfig::from_toml_file(p)?),
            None => None,
        };
        let sensor = args.sensor.unwrap_or(match args.rig {
            RigKind::Analytic => SensorKind::Ideal,
            RigKind::Sim | RigKind::Live => SensorKind::Physical,
        });
        let live = match (args.rig, &args.port) {
            (RigKind::Live, Some(port)) => Some(LiveSpec {
                port: port.clone(),
                sensor_port: args.sensor_port.clone(),
                config: match &args.live_settings {
                    Some(p) => coincide_live::LiveConfig::from_toml_file(p)?,
                    None => coincide_live::LiveConfig::default(),
                },
            }),
            (RigKind::Live, None) => {
                return Err(CliError::bad_input(
                    "--rig live needs --port PATH: the TeachMover's serial port (or the path `coincide emulate` prints)",
                ))
            }
            _ if args.port.is_some() || args.sensor_port.is_some() => {
                return Err(CliError::bad_input(
                    "--port and --sensor-port are for --rig live",
                ))
            }
            _ => None,
        };
        Ok(Self {
            rig: args.rig,
            sensor,
            backend: args.backend,
            start_deg: [
                start.waist_rad.to_degrees(),
                start.shoulder_rad.to_degrees(),
                start.elbow_rad.to_degrees(),
            ],
            misplace_e_mm: args.misplace_e,
            backlash_half_steps: args.backlash,
            missed_steps: args.missed_steps,
            seed: args.seed,
            dpi: args.dpi,
            ink: args.ink.clone(),
            baseline_deg: args.baseline,
            sensor_config,
            live,
            settings: s,
        })
    }
}

/// Runs `spec` (recording it to `record` if given), writes its report in `format`, and
/// returns the report as JSON (what `--format json` prints).
pub fn execute(
    spec: &RunSpec,
    format: Format,
    record: Option<&std::path::Path>,
    verbose: bool,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<serde_json::Value, CliError> {
    if format == Format::Csv {
        return Err(CliError::bad_input(
            "--format csv is not available for init; use text or json",
        ));
    }
    let mut s = spec.settings.clone();
    s.engine
        .validate()
        .map_err(|x| CliError::bad_input(x.to_string().replace("engine.", "engine setting ")))?;
    let start = Joints::from_deg(spec.start_deg[0], spec.start_deg[1], spec.start_deg[2]);
    if !start.is_finite() {
        return Err(CliError::bad_input(format!(
            "start pose = {:?} deg: every angle must be a finite number",
            spec.start_deg
        )));
    }
    let mut rig_target = s.target.clone();
    rig_target.line_a.e_mm += spec.misplace_e_mm;
    rig_target
        .validate()
        .map_err(|x| CliError::bad_input(format!("--misplace-e: {x}")))?;
    let sensor = IdealSensor::new(s.engine.trigger_height_mm);
    if !(0.0..1.0).contains(&spec.missed_steps) {
        return Err(CliError::bad_input(format!(
            "--missed-steps = {}: a probability in [0, 1)",
            spec.missed_steps
        )));
    }
    if spec.backlash_half_steps > 10_000 {
        return Err(CliError::bad_input(format!(
            "--backlash = {}: must lie in [0, 10000] half-steps",
            spec.backlash_half_steps
        )));
    }
    if spec.rig == RigKind::Analytic && (spec.backlash_half_steps > 0 || spec.missed_steps > 0.0) {
        return Err(CliError::bad_input(
            "--backlash and --missed-steps need a stepped rig: add --rig sim",
        ));
    }
    let kind = spec.sensor;
    if spec.rig == RigKind::Analytic && kind == SensorKind::Physical {
        return Err(CliError::bad_input(
            "--sensor physical needs the simulated rig: add --rig sim (the analytic rig has the ideal sensor only)",
        ));
    }
    let mut sensor_json = json!({"kind": "ideal", "trigger_height_mm": s.engine.trigger_height_mm,
                                 "d_mm": s.arm.l3_mm + s.engine.trigger_height_mm});
    let mut rig: Box<dyn Rig> = match spec.rig {
        RigKind::Analytic => Box::new(AnalyticRig::new(s.arm.clone(), rig_target, sensor, start)),
        RigKind::Sim => {
            let b = i64::from(spec.backlash_half_steps);
            let actuators = Actuators {
                backlash_half_steps: [b, b, b],
                missed_step_probability: spec.missed_steps,
                seed: spec.seed,
            };
            match kind {
                SensorKind::Ideal => Box::new(SteppedRig::new(
                    s.arm.clone(),
                    rig_target,
                    sensor,
                    actuators,
                    start,
                )),
                SensorKind::Physical => {
                    let p = PhysicalArgs {
                        sensor_file: None,
                        sensor_config: spec.sensor_config.clone(),
                        dpi: spec.dpi,
                        ink: spec.ink.clone(),
                        baseline: spec.baseline_deg,
                        backend: spec.backend,
                        paper_reflectance: None,
                        ink_reflectance: None,
                        tilt_deg: None,
                    };
                    let (phys, j, floor) = physical_sensor(&p, &s, &rig_target, verbose, err)?;
                    sensor_json = j;
                    s.engine.sensing_floor_mm = s.engine.sensing_floor_mm.max(floor);
                    Box::new(
                        SteppedRig::with_sensor(s.arm.clone(), Box::new(phys), actuators, start)
                            .map_err(CliError::failed)?,
                    )
                }
            }
        }
        RigKind::Live => {
            let live = spec
                .live
                .as_ref()
                .ok_or_else(|| CliError::bad_input("--rig live needs --port PATH"))?;
            let (rig, j) = live_rig(live, &s, start)?;
            sensor_json = j;
            Box::new(rig)
        }
    };
    let mut engine = Engine::new(s.arm.clone(), &s.target, s.engine.clone(), start)
        .map_err(CliError::bad_input)?;

    let mut recorder = match record {
        Some(path) => Some(
            coincide_record::Recorder::create(path, &record_header(spec, &s, &sensor_json), &s.arm)
                .map_err(|e| CliError::bad_input(format!("--record: {e}")))?,
        ),
        None => None,
    };
    let mut record_error: Option<coincide_record::RecordError> = None;

    let mut events: Vec<Event> = Vec::new();
    let arm = s.arm.clone();
    let clock = std::time::Instant::now();
    let result = run_engine(&mut engine, rig.as_mut(), |ev| {
        if let (Some(r), None) = (recorder.as_mut(), &record_error) {
            record_error = r.record(ev).err();
        }
        if verbose {
            let face = ev
                .truth
                .map(|t| arm.sensor_face(&t).height_mm)
                .unwrap_or(f64::NAN);
            let _ = writeln!(
                err,
                "[{:3}] {:<58} fired={:<5} sensor {:8.3} mm  {}",
                ev.index,
                ev.phase.to_string(),
                ev.observation.fired,
                face,
                ev.request
            );
        }
        events.push(ev.clone());
    });
    if let Some(e) = record_error {
        return Err(CliError::failed(format!(
            "{e}\n  the run was stopped from being recorded further; the file holds the events before"
        )));
    }
    let outcome = match result {
        Ok(o) => o,
        Err(e) => {
            let bad = matches!(&e, RunError::Engine(x) if x.is_bad_input());
            let where_ = events.last().and_then(|ev| ev.truth).map(|t| pose_text(&t));
            let j = json!({"status": "error", "error": e.to_string(), "bad_input": bad,
                           "pose": events.last().and_then(|ev| ev.truth).map(|t| pose_json(&t))});
            if let Some(r) = recorder {
                r.finish(&coincide_record::RunResult {
                    status: "error".into(),
                    error: e.to_string(),
                    outcome_json: "{}".into(),
                    summary_json: j.to_string(),
                })
                .map_err(CliError::failed)?;
            }
            if format == Format::Json {
                let _ = writeln!(
                    out,
                    "{}",
                    serde_json::to_string_pretty(&j).unwrap_or_default()
                );
            }
            let msg = match where_ {
                Some(p) if !bad => format!("{e}\n  the arm is at {p}"),
                _ => e.to_string(),
            };
            return Err(if bad {
                CliError::bad_input(msg)
            } else {
                CliError::failed(msg)
            });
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
    let err_um = (
        1000.0 * (wrist.radial_mm - outcome.wrist.radial_mm),
        1000.0 * (wrist.height_mm - outcome.wrist.height_mm),
    );
    let cycle_heights: Vec<f64> = events
        .iter()
        .filter(|ev| matches!(ev.phase, Phase::Step2(_)))
        .filter_map(|ev| ev.truth.map(|t| s.arm.wrist(&t).height_mm))
        .collect();
    let offsets_steps =
        s.arm.to_half_steps(&outcome.pose) - s.arm.to_half_steps(&outcome.registers);

    let j = json!({
        "status": "ok",
        "rig": spec.rig.name(),
        "half_steps_moved": stats.map_or(half_steps_moved, |x| x.half_steps_moved as i64),
        "sensor": sensor_json,
        "sensor_evaluations": stats.map(|x| x.sensor_evaluations),
        "sensor_dispatches": stats.map(|x| x.sensor_dispatches),
        "wall_time_s": wall_time_s,
        "seed": spec.seed,
        "start": pose_json(&start),
        "final_pose": pose_json(&truth),
        "wrist_mm": {"x": wrist.radial_mm, "y": wrist.height_mm},
        "fixed_point": {"pose": pose_json(&outcome.pose),
                        "wrist_mm": {"x": outcome.wrist.radial_mm, "y": outcome.wrist.height_mm}},
        "error_um": if truth_known { json!({"x": err_um.0, "y": err_um.1}) } else { json!(null) },
        "truth_known": truth_known,
        "offsets": {"pose": pose_json(&outcome.offsets), "half_steps": steps_json(&offsets_steps)},
        "registers": {"pose": pose_json(&outcome.registers),
                      "half_steps": steps_json(&s.arm.to_half_steps(&outcome.registers))},
        "cycles": outcome.cycles,
        "cycle_wrist_heights_mm": cycle_heights,
        "line_b_radial_mm": outcome.line_b_radial_mm,
        "requests": outcome.requests,
        "seeks": outcome.seeks,
        "edges": outcome.edges,
        "engine": s.engine,
        "target": s.target.name,
        "misplace_e_mm": spec.misplace_e_mm,
    });
    if let Some(r) = recorder {
        r.finish(&coincide_record::RunResult {
            status: "ok".into(),
            error: String::new(),
            outcome_json: serde_json::to_string(&outcome).unwrap_or_default(),
            summary_json: j.to_string(),
        })
        .map_err(CliError::failed)?;
    }
    match format {
        Format::Json => {
            writeln!(
                out,
                "{}",
                serde_json::to_string_pretty(&j).unwrap_or_default()
            )
            .map_err(CliError::io("standard output"))?;
        }
        Format::Text | Format::Csv => {
            write_text(
                out,
                &s.arm,
                &s,
                &start,
                &truth,
                &outcome,
                &cycle_heights,
                err_um,
                offsets_steps,
                spec.rig,
                &sensor_json,
            )
            .map_err(CliError::io("standard output"))?;
            if let Some(x) = stats {
                let (evaluations, dispatches) = if spec.rig == RigKind::Live {
                    ("sensor reads", "serial round trips")
                } else {
                    ("sensor evaluations", "batches")
                };
                writeln!(
                    out,
                    "rig          {} half-steps moved, {} {evaluations} in {} {dispatches}, {:.3} s",
                    x.half_steps_moved, x.sensor_evaluations, x.sensor_dispatches, wall_time_s
                )
                .map_err(CliError::io("standard output"))?;
            }
            if let Some(p) = record {
                writeln!(
                    out,
                    "recorded     {} events to {}",
                    events.len(),
                    p.display()
                )
                .map_err(CliError::io("standard output"))?;
            }
        }
    }
    Ok(j)
}

/// The recording's header of a run.
fn record_header(
    spec: &RunSpec,
    s: &Settings,
    sensor_json: &serde_json::Value,
) -> coincide_record::Header {
    let target_json = serde_json::to_string(&s.target).unwrap_or_default();
    coincide_record::Header {
        software: format!("coincide {}", env!("CARGO_PKG_VERSION")),
        rig: spec.rig.name().into(),
        sensor: match spec.sensor {
            SensorKind::Ideal => "ideal".into(),
            SensorKind::Physical => "physical".into(),
        },
        seed: spec.seed,
        start_deg: spec.start_deg,
        arm_json: serde_json::to_string(&s.arm).unwrap_or_default(),
        target_sha256: sha256_hex(target_json.as_bytes()),
        target_json,
        engine_json: serde_json::to_string(&s.engine).unwrap_or_default(),
        sensor_json: sensor_json.to_string(),
        run_json: serde_json::to_string(spec).unwrap_or_default(),
        artwork_sha256: sensor_json["artwork_sha256"]
            .as_str()
            .unwrap_or_default()
            .to_owned(),
    }
}

/// SHA-256 of `bytes`, in hex.
pub fn sha256_hex(bytes: &[u8]) -> String {
    use sha2::Digest;
    sha2::Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

#[allow(clippy::too_many_arguments)]
fn write_text(
    out: &mut dyn Write,
    arm: &ArmConfig,
    s: &Settings,
    start: &Joints,
    truth: &Joints,
    o: &coincide_engine::Outcome,
    heights: &[f64],
    err_um: (f64, f64),
    offsets_steps: HalfSteps,
    rig: RigKind,
    sensor: &serde_json::Value,
) -> std::io::Result<()> {
    let h = s.engine.trigger_height_mm;
    let d = arm.l3_mm + h;
    let fixed = Geometry::new(arm, o.line_b_radial_mm, d)
        .fixed_point(s.engine.back_rotation_elbow_deg.to_radians());
    let sensor_text = if sensor["kind"] == "physical" {
        format!(
            "physical sensor over the artwork ({} dpi, {} on paper ρ {}), calibrated to fire at h = {h} mm, {} backend",
            sensor["artwork_dpi"], sensor["ink"].as_str().unwrap_or(""), sensor["paper_reflectance"],
            sensor["backend"]["name"].as_str().unwrap_or("")
        )
    } else {
        format!("ideal sensor (fires at h = {h} mm, D = L3 + h = {d} mm)")
    };
    writeln!(
        out,
        "coincide init: {}, {sensor_text}, target {}",
        rig.describe(),
        s.target.name
    )?;
    writeln!(
        out,
        "start        {}   sensor {:.2} mm above the surface",
        pose_text(start),
        arm.sensor_face(start).height_mm
    )?;
    for (i, y) in heights.iter().enumerate() {
        let e = fixed
            .as_ref()
            .map(|f| format!("{:+12.4} µm from Y∞", 1000.0 * (y - f.y_g_mm)))
            .unwrap_or_default();
        writeln!(
            out,
            "  cycle {i}    step 2 ends on line B with W at Y = {y:.6} mm  {e}"
        )?;
    }
    writeln!(out, "final pose   {}", pose_text(truth))?;
    let w = arm.wrist(truth);
    writeln!(
        out,
        "wrist W      X = {:.4} mm   Y = {:.4} mm",
        w.radial_mm, w.height_mm
    )?;
    writeln!(
        out,
        "fixed point  X = {:.4} mm   Y = {:.4} mm   (line B at K / cos δ = {:.4} mm; the estimate the engine reports)",
        o.wrist.radial_mm, o.wrist.height_mm, o.line_b_radial_mm
    )?;
    if rig == RigKind::Live {
        writeln!(
            out,
            "residual     unknown: a robot does not know its true pose (the final pose above is the engine's estimate)"
        )?;
    } else {
        writeln!(
            out,
            "residual     x = {:+.4} µm   y = {:+.4} µm   (true wrist − fixed point, after {} cycles)",
            err_um.0, err_um.1, o.cycles
        )?;
    }
    writeln!(out, "offsets      {}   (registers + offsets = work-space angles; the registers count from power-on)", pose_text(&o.offsets))?;
    writeln!(
        out,
        "             half-steps: waist {:+}  shoulder {:+}  elbow {:+}",
        offsets_steps.waist, offsets_steps.shoulder, offsets_steps.elbow
    )?;
    writeln!(
        out,
        "engine       {} requests, {} seeks",
        o.requests, o.seeks
    )?;
    Ok(())
}

/// What the physical sensor is made from.
#[derive(Debug, Clone)]
pub struct PhysicalArgs {
    pub sensor_file: Option<std::path::PathBuf>,
    /// The sensor's settings, instead of reading `sensor_file`.
    pub sensor_config: Option<SensorConfig>,
    pub dpi: f64,
    pub ink: String,
    pub baseline: f64,
    pub backend: crate::sensor::Backend,
    /// The paper's reflectance, where it is not the standard white the sensor was
    /// calibrated on (a study's background sweep).
    pub paper_reflectance: Option<f64>,
    /// The ink's reflectance, instead of the named ink's.
    pub ink_reflectance: Option<f64>,
    /// A tilt of the package (deg, about and across the baseline), with the thresholds
    /// of the untilted calibration.
    pub tilt_deg: Option<[f64; 2]>,
}

impl PhysicalArgs {
    /// The defaults of `init`'s options, on `backend`.
    pub fn defaults(backend: crate::sensor::Backend) -> Self {
        Self {
            sensor_file: None,
            sensor_config: None,
            dpi: 300.0,
            ink: "carbon-black".into(),
            baseline: 0.0,
            backend,
            paper_reflectance: None,
            ink_reflectance: None,
            tilt_deg: None,
        }
    }
}

/// The physical sensor over the rig's target artwork, and its JSON description.
pub fn physical_sensor(
    args: &PhysicalArgs,
    s: &Settings,
    target: &coincide_target::TargetDescriptor,
    verbose: bool,
    err: &mut dyn Write,
) -> Result<(coincide_sim::PhysicalSensor, serde_json::Value, f64), CliError> {
    use coincide_artwork::{render, ArtworkSurface, Inks};
    let mut config = match (&args.sensor_config, &args.sensor_file) {
        (Some(c), _) => c.clone(),
        (None, Some(p)) => SensorConfig::from_toml_file(p)?,
        (None, None) => SensorConfig::default(),
    };
    let inks = Inks::default();
    let ink = match args.ink_reflectance {
        Some(r) => r,
        None => inks
            .get(&args.ink)
            .map_err(|e| CliError::bad_input(format!("--ink: {e}")))?,
    };
    let standard = inks.get("paper").map_err(CliError::bad_input)?;
    let paper = args.paper_reflectance.unwrap_or(standard);
    config.calibration.trigger_height_mm = s.engine.trigger_height_mm;
    config.calibration.background_reflectance = standard;
    let mut sensor = Sensor::new(config).map_err(CliError::bad_input)?;
    if let Some(tilt) = args.tilt_deg {
        let mut c = sensor.config().clone();
        c.optics.tilt_deg = tilt;
        c.electronics.v_on = Some(sensor.v_on());
        c.electronics.v_off = Some(sensor.v_off());
        sensor = Sensor::new(c).map_err(CliError::bad_input)?;
    }
    let raster = render(target, args.dpi).map_err(CliError::bad_input)?;
    let mut hashed = Vec::with_capacity(raster.grey.len() + 32);
    hashed.extend_from_slice(&raster.width.to_le_bytes());
    hashed.extend_from_slice(&raster.height.to_le_bytes());
    hashed.extend_from_slice(&raster.mm_per_px.to_le_bytes());
    hashed.extend_from_slice(&raster.grey);
    let artwork_sha256 = sha256_hex(&hashed);
    // The target is printed on a sheet larger than the arm's reach: paper beyond it too.
    let art = ArtworkSurface::new(raster, ink, paper, paper).map_err(CliError::bad_input)?;
    let mut backend = args.backend.open(verbose, err)?;
    let backend_json = crate::sensor::backend_json(&backend);
    // The near end of the detection window over the paper: below it white reads dark.
    let uniform = backend
        .prepare(coincide_render::Scene::Uniform(paper))
        .map_err(crate::sensor::render_error)?;
    let width = backend.batch_width();
    let window = sensor
        .window_over(&coincide_sensor::SensorPose::at_height(0.0), width, |p| {
            backend.flux(sensor.config(), &uniform, p)
        })
        .map_err(crate::sensor::render_error)?
        .ok_or_else(|| {
            CliError::bad_input(format!(
                "the sensor never fires over the paper (ρ = {paper}): check --sensor-file"
            ))
        })?;
    let floor = window.0 + SENSING_MARGIN_MM;
    let j = json!({"kind": "physical", "trigger_height_mm": s.engine.trigger_height_mm,
                   "d_mm": s.arm.l3_mm + s.engine.trigger_height_mm,
                   "v_on": sensor.v_on(), "v_off": sensor.v_off(),
                   "artwork_dpi": args.dpi, "ink": args.ink, "ink_reflectance": ink,
                   "paper_reflectance": paper, "baseline_deg": args.baseline,
                   "window_mm": [window.0, window.1], "sensing_floor_mm": floor,
                   "backend": backend_json, "config": sensor.config(),
                   "artwork_sha256": artwork_sha256});
    let phys = coincide_sim::PhysicalSensor::new(
        sensor,
        backend,
        std::sync::Arc::new(art),
        args.baseline.to_radians(),
    )
    .map_err(crate::sensor::render_error)?;
    Ok((phys, j, floor))
}

/// Margin above the near end of the detection window that step 2 keeps (mm).
pub const SENSING_MARGIN_MM: f64 = 0.25;
/// Set by Ctrl-C during a live run: the rig sends no further motion.
static STOP: std::sync::OnceLock<std::sync::Arc<std::sync::atomic::AtomicBool>> =
    std::sync::OnceLock::new();

/// The flag Ctrl-C sets (the handler is installed once per process).
pub fn stop_flag() -> std::sync::Arc<std::sync::atomic::AtomicBool> {
    STOP.get_or_init(|| {
        let flag = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let f = flag.clone();
        // Where a handler exists already (a test harness), Ctrl-C keeps its own meaning.
        let _ = ctrlc::set_handler(move || f.store(true, std::sync::atomic::Ordering::SeqCst));
        flag
    })
    .clone()
}

/// The live rig on its ports: connected (the registers and the sensor read before any
/// motion), and its description.
fn live_rig(
    live: &LiveSpec,
    s: &Settings,
    start: Joints,
) -> Result<(coincide_live::LiveRig, serde_json::Value), CliError> {
    use coincide_live::{LiveRig, Readout, SensorBoard, TeachMover};
    live.config
        .validate()
        .map_err(|x| CliError::bad_input(x.to_string()))?;
    let hint = "check the port path, that nothing else holds it, and the wiring";
    let robot = TeachMover::open(&live.port, live.config.clone())
        .map_err(|e| CliError::failed(format!("--port: {e}; {hint}")))?;
    let readout = match &live.sensor_port {
        Some(p) => Readout::Board(
            SensorBoard::open(p, live.config.clone())
                .map_err(|e| CliError::failed(format!("--sensor-port: {e}; {hint}")))?,
        ),
        None => Readout::InputBit,
    };
    let j = json!({"kind": "live", "trigger_height_mm": s.engine.trigger_height_mm,
                   "d_mm": s.arm.l3_mm + s.engine.trigger_height_mm,
                   "port": live.port, "sensor_port": live.sensor_port,
                   "readout": match &live.sensor_port {
                       Some(p) => format!("sensor board on {p}"),
                       None => format!("@READ input bit {} ({})", live.config.sensor_bit,
                                       if live.config.sensor_active_high { "high = fired" } else { "low = fired" }),
                   },
                   "live": live.config});
    let rig = LiveRig::connect(
        s.arm.clone(),
        live.config.clone(),
        robot,
        readout,
        start,
        stop_flag(),
    )
    .map_err(|e| {
        CliError::failed(format!(
            "connecting to the TeachMover on {}: {e}; nothing was moved",
            live.port
        ))
    })?;
    Ok((rig, j))
}
