//! `coincide study`: Monte Carlo studies of the simulated initialization.

use std::io::Write;
use std::path::PathBuf;

use clap::{Args, Subcommand};
use coincide_arm::{Joint, Joints};
use coincide_engine::{
    run as run_engine, Actuators, Engine, IdealPathSensor, IdealSensor, PathSensor, Request, Rig,
    SteppedRig,
};
use coincide_plot::{Figure, Series};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::json;

use crate::init::{SensorKind, DEFAULT_START_DEG};
use crate::output::{create_dir, write_atomically, write_png};
use crate::settings::Settings;
use crate::{CliError, ConfigFiles, Format};

#[derive(Debug, Subcommand)]
pub enum StudyCommand {
    /// N initializations on the simulated rig from random start poses, each after a
    /// random travel (so that backlash shows): the spread of the final wrist error and
    /// of the joint error, with histograms.
    Repeatability(RepeatabilityArgs),
}

#[derive(Debug, Args)]
pub struct RepeatabilityArgs {
    /// Initializations to run.
    #[arg(long, value_name = "N", default_value_t = 100)]
    pub runs: u32,
    /// Seed of the study: start poses, travels, missed steps and sensor noise.
    #[arg(long, value_name = "S", default_value_t = 1)]
    pub seed: u64,
    /// Start poses are drawn uniformly within ± this of the default start
    /// (waist -8°, shoulder 38°, elbow 280°), per joint (deg).
    #[arg(long, value_name = "DEG", default_value_t = 2.0)]
    pub spread: f64,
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
    pub files: ConfigFiles,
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
    for (name, v, max) in [("--spread", a.spread, 10.0), ("--travel", a.travel, 30.0)] {
        if !(v.is_finite() && (0.0..=max).contains(&v)) {
            return Err(CliError::bad_input(format!(
                "{name} = {v}: must lie in [0, {max}] degrees"
            )));
        }
    }
    if !(0.0..1.0).contains(&a.missed_steps) {
        return Err(CliError::bad_input(format!(
            "--missed-steps = {}: a probability in [0, 1)",
            a.missed_steps
        )));
    }
    let s = Settings::load(&a.files)?;
    let (mut sensor, sensor_json): (Box<dyn PathSensor>, serde_json::Value) = match a.sensor {
        SensorKind::Ideal => (
            Box::new(IdealPathSensor::new(
                IdealSensor::new(s.engine.trigger_height_mm),
                s.target.clone(),
            )),
            json!({"kind": "ideal", "trigger_height_mm": s.engine.trigger_height_mm}),
        ),
        SensorKind::Physical => {
            let (p, j) = crate::init::physical_sensor(
                &crate::init::PhysicalArgs::defaults(a.backend),
                &s,
                &s.target,
                verbose,
                err,
            )?;
            (Box::new(p), j)
        }
    };
    let mut master = ChaCha8Rng::seed_from_u64(a.seed);
    let nominal = Joints::from_deg(
        DEFAULT_START_DEG[0],
        DEFAULT_START_DEG[1],
        DEFAULT_START_DEG[2],
    );
    let b = i64::from(a.backlash);
    let clock = std::time::Instant::now();
    let mut results: Vec<RunResult> = Vec::with_capacity(a.runs as usize);
    let mut failures: Vec<String> = Vec::new();
    for i in 0..a.runs {
        let mut start = nominal;
        let mut travel = [0.0; 3];
        for (k, joint) in [Joint::Waist, Joint::Shoulder, Joint::Elbow]
            .iter()
            .enumerate()
        {
            let d: f64 = master.random_range(-1.0..=1.0) * a.spread;
            start.set(*joint, start.get(*joint) + d.to_radians());
            travel[k] = (master.random_range(-1.0..=1.0) * a.travel).to_radians();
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
            missed_step_probability: a.missed_steps,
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
        let outcome = match pre {
            Err(e) => Err(format!("run {i}: travel to the start: {e}")),
            Ok(()) => Engine::new(s.arm.clone(), &s.target, s.engine.clone(), start)
                .map_err(|e| format!("run {i}: {e}"))
                .and_then(|mut engine| {
                    run_engine(&mut engine, &mut rig, |_| {}).map_err(|e| format!("run {i}: {e}"))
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
        crate::sensor::progress(err, "study repeatability", i as usize, a.runs as usize);
    }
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
        "spread_deg": a.spread, "travel_deg": a.travel, "backlash_half_steps": a.backlash,
        "missed_step_probability": a.missed_steps, "seed": a.seed,
        "start_deg": DEFAULT_START_DEG, "sensor": sensor_json, "engine": s.engine,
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
        a.backlash, a.missed_steps, a.spread, DEFAULT_START_DEG[0], DEFAULT_START_DEG[1],
        DEFAULT_START_DEG[2], a.travel, a.seed, wall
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
        create_dir(dir)?;
        let csv = runs_csv(&results);
        let mut written = vec![
            write_atomically(&dir.join("repeatability.csv"), csv.as_bytes())?,
            write_atomically(
                &dir.join("repeatability.json"),
                serde_json::to_string_pretty(&j)
                    .unwrap_or_default()
                    .as_bytes(),
            )?,
        ];
        for f in [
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
        ] {
            written.push(write_png(&f, dir)?);
        }
        for p in written {
            writeln!(err, "wrote {}", p.display()).map_err(CliError::io("standard error"))?;
        }
    }
    Ok(())
}
