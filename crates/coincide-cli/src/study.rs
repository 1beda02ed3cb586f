//! `coincide study`: Monte Carlo studies of the simulated initialization.

use std::io::Write;
use std::path::PathBuf;

use clap::{Args, Subcommand};
use coincide_arm::Joint;
use coincide_engine::{
    run as run_engine, Actuators, Engine, IdealPathSensor, IdealSensor, PathSensor, Request, Rig,
    SteppedRig,
};
use coincide_plot::{Figure, Series};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::json;

use crate::init::SensorKind;
use crate::sensor::write_outputs;
use crate::settings::Settings;
use crate::{CliError, ConfigFiles, Format};

#[derive(Debug, Subcommand)]
pub enum StudyCommand {
    /// N initializations on the simulated rig from random start poses, each after a
    /// random travel (so that backlash shows): the spread of the final wrist error and
    /// of the joint error, with histograms.
    Repeatability(RepeatabilityArgs),
    /// The final wrist error vs one parameter, a few simulated runs per value, beside
    /// the ideal model's (the analytic rig): the report's Figures 7 to 10 redone with a
    /// physical sensor and quantized actuators.
    Sweep(SweepArgs),
}

/// What `study sweep` varies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum SweepParam {
    /// Step 3's elbow back rotation B_r (deg).
    BackRotation,
    /// Line B's distance from the waist axis, K (mm); the artwork is redrawn.
    K,
    /// The trigger height h (mm); the sensor is recalibrated to it.
    TriggerHeight,
    /// The paper's reflectance (the sensor stays calibrated on 0.85 white).
    Background,
    /// The ink's reflectance.
    Ink,
    /// The package's tilt about its baseline (deg), thresholds of the untilted sensor.
    Tilt,
    /// The start elbow angle B_1 (deg; 270 = forearm vertical).
    StartElbow,
}

impl SweepParam {
    fn label(self) -> &'static str {
        match self {
            SweepParam::BackRotation => "elbow back rotation B_r (deg)",
            SweepParam::K => "line B distance K (mm)",
            SweepParam::TriggerHeight => "trigger height h (mm)",
            SweepParam::Background => "paper reflectance",
            SweepParam::Ink => "ink reflectance",
            SweepParam::Tilt => "sensor tilt about the baseline (deg)",
            SweepParam::StartElbow => "start elbow angle B_1 (deg)",
        }
    }
}

#[derive(Debug, Args)]
pub struct SweepArgs {
    /// The parameter to vary.
    #[arg(long, value_enum)]
    pub param: SweepParam,
    /// Its values, FROM:TO:STEP (in the parameter's unit, see --param).
    #[arg(long, value_name = "FROM:TO:STEP", allow_hyphen_values = true)]
    pub values: String,
    /// Simulated runs per value (start poses within --spread of the start).
    #[arg(long, value_name = "N", default_value_t = 5)]
    pub runs: u32,
    /// Spread of the start poses around the nominal start, per joint (deg).
    #[arg(long, value_name = "DEG", default_value_t = 1.0)]
    pub spread: f64,
    #[command(flatten)]
    pub sim: SimRunArgs,
    #[arg(long, value_enum, default_value = "text")]
    pub format: Format,
    /// Folder for the plots (PNG) and the data (CSV, JSON).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
}

/// How the simulated runs of a study are made.
#[derive(Debug, Args)]
pub struct SimRunArgs {
    /// Seed of the study: start poses, travels, missed steps and sensor noise.
    #[arg(long, value_name = "S", default_value_t = 1)]
    pub seed: u64,
    /// The nominal start pose (deg): the forearm 7° from vertical, inside the physical
    /// sensor's tolerance (11° with the reference sensor; `init` says it when refused).
    #[arg(
        long,
        value_name = "waist=DEG,shoulder=DEG,elbow=DEG",
        default_value = "waist=-8,shoulder=38,elbow=277"
    )]
    pub start: String,
    /// Before each run every joint travels a random distance within ± this to reach its
    /// start (deg), so that the backlash is taken up from either side.
    #[arg(long, value_name = "DEG", default_value_t = 3.0)]
    pub travel: f64,
    /// The sensor: physical (over the artwork, on --backend) or the report's ideal one.
    #[arg(long, value_enum, default_value = "physical")]
    pub sensor: SensorKind,
    /// Flux backend of the physical sensor.
    #[arg(long, value_enum, default_value = "auto")]
    pub backend: crate::sensor::Backend,
    /// Play between each motor and its joint (half-steps).
    #[arg(long, value_name = "HALF-STEPS", default_value_t = 2)]
    pub backlash: u32,
    /// Probability that a commanded half-step is lost, in [0, 1).
    #[arg(long, value_name = "P", default_value_t = 0.0)]
    pub missed_steps: f64,
    #[command(flatten)]
    pub edges: crate::EdgeArgs,
    #[command(flatten)]
    pub files: ConfigFiles,
}

#[derive(Debug, Args)]
pub struct RepeatabilityArgs {
    /// Initializations to run.
    #[arg(long, value_name = "N", default_value_t = 100)]
    pub runs: u32,
    /// Start poses are drawn uniformly within ± this of the nominal start, per joint (deg).
    #[arg(long, value_name = "DEG", default_value_t = 2.0)]
    pub spread: f64,
    #[command(flatten)]
    pub sim: SimRunArgs,
    /// Output format on standard output.
    #[arg(long, value_enum, default_value = "text")]
    pub format: Format,
    /// Folder for the histograms (PNG) and the data (CSV of every run, JSON).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
}

pub fn run(
    cmd: &StudyCommand,
    verbose: bool,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<(), CliError> {
    match cmd {
        StudyCommand::Repeatability(a) => repeatability(a, verbose, out, err),
        StudyCommand::Sweep(a) => sweep(a, verbose, out, err),
    }
}

/// Mean, standard deviation (n − 1), min, max and range of `v`.
fn stats(v: &[f64]) -> serde_json::Value {
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = if v.len() > 1 {
        v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)
    } else {
        0.0
    };
    let min = v.iter().copied().fold(f64::INFINITY, f64::min);
    let max = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    json!({"mean": mean, "std": var.sqrt(), "min": min, "max": max, "range": max - min})
}

/// A histogram of `v` in 20 bins, as a figure: the staircase outline of the bars.
fn histogram(id: &'static str, title: String, x_label: &'static str, v: &[f64]) -> Figure {
    let bins = 20usize;
    let min = v.iter().copied().fold(f64::INFINITY, f64::min);
    let max = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let width = ((max - min) / bins as f64).max(1e-9);
    let mut counts = vec![0u32; bins];
    for x in v {
        let i = (((x - min) / width) as usize).min(bins - 1);
        counts[i] += 1;
    }
    Figure {
        id,
        title,
        x_label,
        y_label: "runs",
        series: vec![Series {
            name: format!("runs per bin ({width:.3} wide)"),
            points: std::iter::once((min, Some(0.0)))
                .chain(counts.iter().enumerate().flat_map(|(i, c)| {
                    let c = Some(f64::from(*c));
                    [
                        (min + width * i as f64, c),
                        (min + width * (i + 1) as f64, c),
                    ]
                }))
                .chain(std::iter::once((min + width * bins as f64, Some(0.0))))
                .collect(),
        }],
        reference_lines: vec![],
        caption: String::new(),
    }
}

/// One run's result: wrist error (µm) and joint error (half-steps) against the fixed
/// point, or why it stopped.
struct RunResult {
    error_um: [f64; 2],
    joint_half_steps: [i64; 3],
}

/// How the runs of a study start: a nominal pose, the spread of the draws around it,
/// the travel before each run, the actuators and the seed.
struct Draws {
    nominal: coincide_arm::Joints,
    spread_deg: f64,
    travel_deg: f64,
    backlash: u32,
    missed_steps: f64,
    seed: u64,
}

/// What a batch of runs gives: the results of the runs that finished, why the others
/// stopped, and the sensor back.
type Batch = (Vec<RunResult>, Vec<String>, Box<dyn PathSensor>);

/// `runs` initializations on the stepped rig with `sensor` (handed back at the end):
/// the results of those that finished, and why the others stopped.
fn run_batch(
    s: &Settings,
    mut sensor: Box<dyn PathSensor>,
    d: &Draws,
    runs: u32,
    err: &mut dyn Write,
    label: &str,
) -> Result<Batch, CliError> {
    let mut master = ChaCha8Rng::seed_from_u64(d.seed);
    let nominal = d.nominal;
    let b = i64::from(d.backlash);
    let mut results: Vec<RunResult> = Vec::with_capacity(runs as usize);
    let mut failures: Vec<String> = Vec::new();
    for i in 0..runs {
        let mut start = nominal;
        let mut travel = [0.0; 3];
        for (k, joint) in [Joint::Waist, Joint::Shoulder, Joint::Elbow]
            .iter()
            .enumerate()
        {
            let offset: f64 = master.random_range(-1.0..=1.0) * d.spread_deg;
            start.set(*joint, start.get(*joint) + offset.to_radians());
            travel[k] = (master.random_range(-1.0..=1.0) * d.travel_deg).to_radians();
        }
        let run_seed: u64 = master.random();
        sensor.reseed(run_seed);
        // The rig starts `travel` before the start pose and moves there.
        let mut before = start;
        for (k, joint) in [Joint::Waist, Joint::Shoulder, Joint::Elbow]
            .iter()
            .enumerate()
        {
            before.set(*joint, before.get(*joint) - travel[k]);
        }
        let actuators = Actuators {
            backlash_half_steps: [b, b, b],
            missed_step_probability: d.missed_steps,
            seed: run_seed,
        };
        let mut rig = SteppedRig::with_sensor(s.arm.clone(), sensor, actuators, before)
            .map_err(CliError::failed)?;
        let mut pre = Ok(());
        for (k, joint) in [Joint::Waist, Joint::Shoulder, Joint::Elbow]
            .iter()
            .enumerate()
        {
            if pre.is_ok() {
                pre = rig
                    .execute(&Request::Move {
                        joint: *joint,
                        delta_rad: travel[k],
                    })
                    .map(|_| ());
            }
        }
        let what = format!(
            "run {i} (start waist={:.3},shoulder={:.3},elbow={:.3}, travel {:+.3}°/{:+.3}°/{:+.3}°, seed {run_seed})",
            start.waist_rad.to_degrees(),
            start.shoulder_rad.to_degrees(),
            start.elbow_rad.to_degrees(),
            travel[0].to_degrees(),
            travel[1].to_degrees(),
            travel[2].to_degrees(),
        );
        let outcome = match pre {
            Err(e) => Err(format!("{what}: travel to the start: {e}")),
            Ok(()) => Engine::new(s.arm.clone(), &s.target, s.engine.clone(), start)
                .map_err(|e| format!("{what}: {e}"))
                .and_then(|mut engine| {
                    run_engine(&mut engine, &mut rig, |_| {}).map_err(|e| format!("{what}: {e}"))
                }),
        };
        let truth = rig.truth_pose();
        match outcome {
            Ok(o) => {
                let w = s.arm.wrist(&truth);
                let d = s.arm.to_half_steps(&truth) - s.arm.to_half_steps(&o.pose);
                results.push(RunResult {
                    error_um: [
                        1000.0 * (w.radial_mm - o.wrist.radial_mm),
                        1000.0 * (w.height_mm - o.wrist.height_mm),
                    ],
                    joint_half_steps: [d.waist, d.shoulder, d.elbow],
                });
            }
            Err(e) => failures.push(e),
        }
        sensor = rig.into_sensor();
        crate::sensor::progress(err, label, i as usize, runs as usize);
    }
    Ok((results, failures, sensor))
}

/// Every run as a CSV row.
fn runs_csv(results: &[RunResult]) -> String {
    let mut c = String::from(
        "run,error_x_um,error_y_um,waist_half_steps,shoulder_half_steps,elbow_half_steps\n",
    );
    for (i, r) in results.iter().enumerate() {
        let [x, y] = r.error_um;
        let [w, s, e] = r.joint_half_steps;
        c.push_str(&format!("{i},{x},{y},{w},{s},{e}\n"));
    }
    c
}

fn repeatability(
    a: &RepeatabilityArgs,
    verbose: bool,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<(), CliError> {
    if a.runs == 0 || a.runs > 1_000_000 {
        return Err(CliError::bad_input(format!(
            "--runs = {}: must lie in [1, 1000000]",
            a.runs
        )));
    }
    for (name, v, max) in [
        ("--spread", a.spread, 10.0),
        ("--travel", a.sim.travel, 30.0),
    ] {
        if !(v.is_finite() && (0.0..=max).contains(&v)) {
            return Err(CliError::bad_input(format!(
                "{name} = {v}: must lie in [0, {max}] degrees"
            )));
        }
    }
    if !(0.0..1.0).contains(&a.sim.missed_steps) {
        return Err(CliError::bad_input(format!(
            "--missed-steps = {}: a probability in [0, 1)",
            a.sim.missed_steps
        )));
    }
    let mut s = Settings::load(&a.sim.files)?;
    a.sim.edges.apply(&mut s.engine)?;
    let (sensor, sensor_json): (Box<dyn PathSensor>, serde_json::Value) = match a.sim.sensor {
        SensorKind::Ideal => (
            Box::new(IdealPathSensor::new(
                IdealSensor::new(s.engine.trigger_height_mm),
                s.target.clone(),
            )),
            json!({"kind": "ideal", "trigger_height_mm": s.engine.trigger_height_mm}),
        ),
        SensorKind::Physical => {
            let (p, j, floor) = crate::init::physical_sensor(
                &crate::init::PhysicalArgs::defaults(a.sim.backend),
                &s,
                &s.target,
                verbose,
                err,
            )?;
            s.engine.sensing_floor_mm = s.engine.sensing_floor_mm.max(floor);
            (Box::new(p), j)
        }
    };
    let nominal = crate::init::parse_start(Some(&a.sim.start))?;
    let nominal_deg = [
        nominal.waist_rad.to_degrees(),
        nominal.shoulder_rad.to_degrees(),
        coincide_arm::wrap_360_deg(nominal.elbow_rad.to_degrees()),
    ];
    let draws = Draws {
        nominal,
        spread_deg: a.spread,
        travel_deg: a.sim.travel,
        backlash: a.sim.backlash,
        missed_steps: a.sim.missed_steps,
        seed: a.sim.seed,
    };
    let clock = std::time::Instant::now();
    let (results, failures, _) = run_batch(&s, sensor, &draws, a.runs, err, "study repeatability")?;
    let wall = clock.elapsed().as_secs_f64();
    if results.is_empty() {
        return Err(CliError::failed(format!(
            "no run finished; the first failure: {}",
            failures.first().map_or("", |f| f.as_str())
        )));
    }
    let col = |f: &dyn Fn(&RunResult) -> f64| results.iter().map(f).collect::<Vec<f64>>();
    let ex = col(&|r| r.error_um[0]);
    let ey = col(&|r| r.error_um[1]);
    let joint = |k: usize| stats(&col(&|r| r.joint_half_steps[k] as f64));
    let config = json!({
        "spread_deg": a.spread, "travel_deg": a.sim.travel, "backlash_half_steps": a.sim.backlash,
        "missed_step_probability": a.sim.missed_steps, "seed": a.sim.seed,
        "start_deg": nominal_deg, "sensor": sensor_json, "engine": s.engine,
        "arm": s.arm, "target": s.target.name,
    });
    let j = json!({
        "runs": results.len(),
        "failed": failures.len(),
        "failures": failures.iter().take(20).collect::<Vec<_>>(),
        "error_um": {"x": stats(&ex), "y": stats(&ey)},
        "joint_error_half_steps": {"waist": joint(0), "shoulder": joint(1), "elbow": joint(2)},
        "wall_time_s": wall,
        "config": config,
    });
    let line = |name: &str, v: &serde_json::Value, unit: &str| {
        format!(
            "  {name:<16} mean {:>+10.1}  std {:>9.1}  min {:>+10.1}  max {:>+10.1}  range {:>9.1} {unit}\n",
            v["mean"].as_f64().unwrap_or(f64::NAN),
            v["std"].as_f64().unwrap_or(f64::NAN),
            v["min"].as_f64().unwrap_or(f64::NAN),
            v["max"].as_f64().unwrap_or(f64::NAN),
            v["range"].as_f64().unwrap_or(f64::NAN),
        )
    };
    let mut text = format!(
        "study repeatability: {} runs ({} failed) of `init --rig sim`, {} sensor, backlash {} half-steps, missed steps p = {}, starts within ±{}° of ({}°, {}°, {}°), travel ±{}°, seed {}; {:.1} s\n\nfinal wrist − fixed point:\n",
        results.len(), failures.len(), sensor_json["kind"].as_str().unwrap_or(""),
        a.sim.backlash, a.sim.missed_steps, a.spread, nominal_deg[0], nominal_deg[1],
        nominal_deg[2], a.sim.travel, a.sim.seed, wall
    );
    text.push_str(&line("x (radial)", &j["error_um"]["x"], "µm"));
    text.push_str(&line("y (height)", &j["error_um"]["y"], "µm"));
    text.push_str("true joints − fixed-point pose:\n");
    for k in ["waist", "shoulder", "elbow"] {
        text.push_str(&line(k, &j["joint_error_half_steps"][k], "half-steps"));
    }
    if let Some(f) = failures.first() {
        text.push_str(&format!("first failure: {f}\n"));
    }
    let body = match a.format {
        Format::Json => format!("{}\n", serde_json::to_string_pretty(&j).unwrap_or_default()),
        Format::Text => text,
        Format::Csv => runs_csv(&results),
    };
    out.write_all(body.as_bytes())
        .map_err(CliError::io("standard output"))?;
    if let Some(dir) = &a.out {
        let figures = [
            histogram(
                "repeatability-x",
                format!("Final wrist error x, {} runs", results.len()),
                "x error (µm)",
                &ex,
            ),
            histogram(
                "repeatability-y",
                format!("Final wrist error y, {} runs", results.len()),
                "y error (µm)",
                &ey,
            ),
        ];
        let written = write_outputs(dir, "repeatability", &figures, &runs_csv(&results), &j)?;
        for p in written {
            writeln!(err, "wrote {}", p.display()).map_err(CliError::io("standard error"))?;
        }
    }
    Ok(())
}

/// The analytic rig's final wrist error (µm) from `start` with the settings `s`: the
/// ideal model's answer for the same parameters.
fn model_error_um(s: &Settings, start: coincide_arm::Joints) -> Option<[f64; 2]> {
    let mut rig = coincide_engine::AnalyticRig::new(
        s.arm.clone(),
        s.target.clone(),
        IdealSensor::new(s.engine.trigger_height_mm),
        start,
    );
    let mut engine = Engine::new(s.arm.clone(), &s.target, s.engine.clone(), start).ok()?;
    let o = run_engine(&mut engine, &mut rig, |_| {}).ok()?;
    let w = s.arm.wrist(&rig.truth()?);
    Some([
        1000.0 * (w.radial_mm - o.wrist.radial_mm),
        1000.0 * (w.height_mm - o.wrist.height_mm),
    ])
}

fn sweep(
    a: &SweepArgs,
    verbose: bool,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<(), CliError> {
    let values = crate::sensor::parse_range("--values", &a.values)?;
    if values.len() > 200 {
        return Err(CliError::bad_input(format!(
            "--values {}: {} values; a sweep takes at most 200",
            a.values,
            values.len()
        )));
    }
    if a.runs == 0 || a.runs > 10_000 {
        return Err(CliError::bad_input(format!(
            "--runs = {}: must lie in [1, 10000]",
            a.runs
        )));
    }
    let mut base = Settings::load(&a.sim.files)?;
    a.sim.edges.apply(&mut base.engine)?;
    let nominal = crate::init::parse_start(Some(&a.sim.start))?;
    let clock = std::time::Instant::now();
    let mut points = Vec::new();
    let mut rows = String::from(
        "value,runs,failed,x_mean_um,x_std_um,y_mean_um,y_std_um,model_x_um,model_y_um\n",
    );
    let mut series = [Vec::new(), Vec::new(), Vec::new(), Vec::new()];
    for (n, v) in values.iter().enumerate() {
        let mut s = base.clone();
        let mut start = nominal;
        let mut phys = crate::init::PhysicalArgs::defaults(a.sim.backend);
        match a.param {
            SweepParam::BackRotation => s.engine.back_rotation_elbow_deg = *v,
            SweepParam::K => s.target.line_b.k_mm = *v,
            SweepParam::TriggerHeight => s.engine.trigger_height_mm = *v,
            SweepParam::Background => phys.paper_reflectance = Some(*v),
            SweepParam::Ink => phys.ink_reflectance = Some(*v),
            SweepParam::Tilt => phys.tilt_deg = Some([*v, 0.0]),
            SweepParam::StartElbow => start.elbow_rad = v.to_radians(),
        }
        let checked = s
            .engine
            .validate()
            .map_err(|e| e.to_string())
            .and_then(|_| s.target.validate().map_err(|e| e.to_string()));
        let mut failures: Vec<String> = Vec::new();
        let mut results = Vec::new();
        if let Err(e) = checked {
            failures.push(format!("{} = {v}: {e}", a.param.label()));
        } else {
            let sensor: Result<Box<dyn PathSensor>, CliError> = match a.sim.sensor {
                SensorKind::Ideal => Ok(Box::new(IdealPathSensor::new(
                    IdealSensor::new(s.engine.trigger_height_mm),
                    s.target.clone(),
                ))),
                SensorKind::Physical => {
                    crate::init::physical_sensor(&phys, &s, &s.target, verbose && n == 0, err).map(
                        |(p, _, floor)| {
                            s.engine.sensing_floor_mm = s.engine.sensing_floor_mm.max(floor);
                            Box::new(p) as Box<dyn PathSensor>
                        },
                    )
                }
            };
            match sensor {
                Err(e) => failures.push(format!("{} = {v}: {e}", a.param.label())),
                Ok(sensor) => {
                    let draws = Draws {
                        nominal: start,
                        spread_deg: a.spread,
                        travel_deg: a.sim.travel,
                        backlash: a.sim.backlash,
                        missed_steps: a.sim.missed_steps,
                        seed: a.sim.seed,
                    };
                    let (r, f, _) =
                        run_batch(&s, sensor, &draws, a.runs, &mut std::io::sink(), "")?;
                    results = r;
                    failures.extend(f);
                }
            }
        }
        let model = model_error_um(&s, start);
        let ex: Vec<f64> = results.iter().map(|r| r.error_um[0]).collect();
        let ey: Vec<f64> = results.iter().map(|r| r.error_um[1]).collect();
        let (sx, sy) = if results.is_empty() {
            (serde_json::Value::Null, serde_json::Value::Null)
        } else {
            (stats(&ex), stats(&ey))
        };
        let num = |j: &serde_json::Value, k: &str| j[k].as_f64();
        let cell = |x: Option<f64>| x.map_or(String::new(), |x| format!("{x}"));
        rows.push_str(&format!(
            "{v},{},{},{},{},{},{},{},{}\n",
            results.len(),
            failures.len(),
            cell(num(&sx, "mean")),
            cell(num(&sx, "std")),
            cell(num(&sy, "mean")),
            cell(num(&sy, "std")),
            cell(model.map(|m| m[0])),
            cell(model.map(|m| m[1]))
        ));
        series[0].push((*v, num(&sx, "mean")));
        series[1].push((*v, model.map(|m| m[0])));
        series[2].push((*v, num(&sy, "mean")));
        series[3].push((*v, model.map(|m| m[1])));
        points.push(
            json!({"value": v, "runs": results.len(), "failed": failures.len(),
                           "failures": failures.iter().take(5).collect::<Vec<_>>(),
                           "error_um": {"x": sx, "y": sy},
                           "model_error_um": model.map(|m| json!({"x": m[0], "y": m[1]}))}),
        );
        crate::sensor::progress(err, "study sweep", n, values.len());
    }
    let sensor_kind = match a.sim.sensor {
        SensorKind::Ideal => "ideal",
        SensorKind::Physical => "physical",
    };
    let j = json!({
        "param": a.param.label(), "points": points, "wall_time_s": clock.elapsed().as_secs_f64(),
        "config": {"runs_per_value": a.runs, "seed": a.sim.seed, "start": a.sim.start, "spread_deg": a.spread,
                   "travel_deg": a.sim.travel, "sensor": sensor_kind, "backlash_half_steps": a.sim.backlash,
                   "missed_step_probability": a.sim.missed_steps, "engine": base.engine, "arm": base.arm,
                   "target": base.target.name},
    });
    let mut text = format!(
        "study sweep of {}: {} runs a value ({sensor_kind} sensor, backlash {}), beside the ideal model (analytic rig)\n\n{:>12}  {:>5}  {:>6}  {:>22}  {:>22}  {:>12}  {:>12}\n",
        a.param.label(), a.runs, a.sim.backlash, "value", "runs", "failed", "x error (µm) mean ± sd", "y error (µm) mean ± sd", "model x (µm)", "model y (µm)"
    );
    for p in &points {
        let ms = |axis: &str| {
            let s = &p["error_um"][axis];
            match (s["mean"].as_f64(), s["std"].as_f64()) {
                (Some(m), Some(d)) => format!("{m:+10.1} ± {d:<9.1}"),
                _ => "—".into(),
            }
        };
        let model = |axis: &str| {
            p["model_error_um"][axis]
                .as_f64()
                .map_or("—".into(), |m| format!("{m:+.4}"))
        };
        text.push_str(&format!(
            "{:>12}  {:>5}  {:>6}  {:>22}  {:>22}  {:>12}  {:>12}\n",
            p["value"].to_string(),
            p["runs"].to_string(),
            p["failed"].to_string(),
            ms("x"),
            ms("y"),
            model("x"),
            model("y")
        ));
    }
    let body = match a.format {
        Format::Json => format!("{}\n", serde_json::to_string_pretty(&j).unwrap_or_default()),
        Format::Text => text,
        Format::Csv => rows.clone(),
    };
    out.write_all(body.as_bytes())
        .map_err(CliError::io("standard output"))?;
    if let Some(dir) = &a.out {
        let [sim_x, model_x, sim_y, model_y] = series;
        let figure =
            |id, axis: &str, sim: Vec<(f64, Option<f64>)>, model: Vec<(f64, Option<f64>)>| Figure {
                id,
                title: format!("Final wrist error {axis} vs {}", a.param.label()),
                x_label: a.param.label(),
                y_label: "wrist error (µm)",
                series: vec![
                    Series {
                        name: format!("simulated ({sensor_kind} sensor, half-steps), mean"),
                        points: sim,
                    },
                    Series {
                        name: "ideal model (analytic rig)".into(),
                        points: model,
                    },
                ],
                reference_lines: vec![],
                caption: String::new(),
            };
        let figures = [
            figure("sweep-x", "x", sim_x, model_x),
            figure("sweep-y", "y", sim_y, model_y),
        ];
        let written = write_outputs(dir, "sweep", &figures, &rows, &j)?;
        for p in written {
            writeln!(err, "wrote {}", p.display()).map_err(CliError::io("standard error"))?;
        }
    }
    Ok(())
}
