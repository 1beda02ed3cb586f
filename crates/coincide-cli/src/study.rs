//! `coincide study`: Monte Carlo studies of the simulated initialization, whole or in
//! shards, and the merge of shards.

use std::io::Write;
use std::path::{Path, PathBuf};

use clap::{Args, Subcommand};
use coincide_plot::{Figure, Series};
use coincide_run::study::repeatability::{RepeatabilitySpec, RepeatabilitySummary};
use coincide_run::study::sweep::{SweepParam, SweepSpec, SweepSummary};
use coincide_run::study::{
    merge, runs_csv, write_shard_file, Shard, SimStudy, StudyRuns, StudySpec, Summary,
};

use crate::output::{write_json, write_outputs, Ui};
use crate::{parse_start, CliError, Format, SimArgs};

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
    /// Merge the shard files of one study (from `--shard`) into the summary, CSV, JSON
    /// and plots the unsharded study gives; refuses shards of different studies, and
    /// missing or repeated shards (exit 2).
    Merge(MergeArgs),
}

/// What every study takes besides its own parameters.
#[derive(Debug, Args)]
pub struct StudyRunArgs {
    /// The nominal start pose (deg).
    #[arg(long, value_name = "waist=DEG,shoulder=DEG,elbow=DEG")]
    pub start: Option<String>,
    /// Before each run every joint travels a random distance within ± this to reach its
    /// start (deg), so that the backlash is taken up from either side.
    #[arg(long, value_name = "DEG", default_value_t = 3.0)]
    pub travel: f64,
    #[command(flatten)]
    pub sim: SimArgs,
    /// Compute only shard I of N (I from 0) of the study's runs and write them to
    /// --out as STUDY-shard-I-of-N.jsonl, for `study merge`; `slurm` takes I and N from
    /// SLURM_ARRAY_TASK_ID (less SLURM_ARRAY_TASK_MIN) and SLURM_ARRAY_TASK_COUNT.
    #[arg(long, value_name = "I/N|slurm")]
    pub shard: Option<String>,
    /// Output format on standard output.
    #[arg(long, value_enum, default_value = "text")]
    pub format: Format,
    /// Folder for the plots (PNG), the data (CSV of every run, JSON summary) and the
    /// runs' file (JSON Lines); with --shard, the shard's file only.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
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
    pub study: StudyRunArgs,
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
    pub study: StudyRunArgs,
}

#[derive(Debug, Args)]
pub struct MergeArgs {
    /// Shard files, or folders holding them (*.jsonl).
    #[arg(value_name = "DIR|FILE", required = true)]
    pub shards: Vec<PathBuf>,
    /// Output format on standard output.
    #[arg(long, value_enum, default_value = "text")]
    pub format: Format,
    /// Folder for the merged study's plots and data.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
}

pub fn run(
    cmd: &StudyCommand,
    ui: Ui,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<(), CliError> {
    let (spec, a) = match cmd {
        StudyCommand::Merge(m) => {
            let runs = merge(&m.shards)?;
            return report(&runs, m.format, m.out.as_deref(), out, err);
        }
        StudyCommand::Repeatability(r) => (
            StudySpec::Repeatability(RepeatabilitySpec {
                sim: sim_study(&r.study, r.spread)?,
                runs: r.runs,
            }),
            &r.study,
        ),
        StudyCommand::Sweep(s) => (
            StudySpec::Sweep(SweepSpec {
                sim: sim_study(&s.study, s.spread)?,
                param: s.param,
                values: crate::sensor::parse_range("--values", &s.values)?,
                runs_per_value: s.runs,
            }),
            &s.study,
        ),
    };
    let shard = match &a.shard {
        Some(text) => Some(parse_shard(text)?),
        None => None,
    };
    if shard.is_some() && a.out.is_none() {
        return Err(CliError::bad_input(
            "--shard needs --out DIR: the folder the shard's runs are written to",
        ));
    }
    spec.validate()?;
    let progress = ui.progress(&format!("study {}", spec.name()));
    let runs = spec.run(shard.unwrap_or(Shard::ALL), ui.verbose, err, &mut |d, n| {
        progress.set(d, n)
    })?;
    drop(progress);
    match (shard, &a.out) {
        (Some(shard), Some(dir)) => {
            let file = write_shard_file(&runs, dir)?;
            let failed = runs.rows.iter().filter(|r| r.error_um().is_none()).count();
            writeln!(
                out,
                "study {} shard {shard}: {} runs ({failed} failed) in {:.1} s; wrote {}",
                spec.name(),
                runs.rows.len(),
                runs.wall_time_s,
                file.display()
            )
            .map_err(CliError::io("standard output"))
        }
        _ => {
            if let Some(dir) = &a.out {
                let file = write_shard_file(&runs, dir)?;
                writeln!(err, "wrote {}", file.display())
                    .map_err(CliError::io("standard error"))?;
            }
            report(&runs, a.format, a.out.as_deref(), out, err)
        }
    }
}

fn sim_study(a: &StudyRunArgs, spread_deg: f64) -> Result<SimStudy, CliError> {
    let spec = a.sim.spec(parse_start("--start", a.start.as_deref())?)?;
    Ok(SimStudy {
        physical: spec.physical(),
        sensor: spec.sensor,
        start_deg: spec.start_deg,
        spread_deg,
        travel_deg: a.travel,
        backlash_half_steps: spec.backlash_half_steps,
        missed_step_probability: spec.missed_steps,
        seed: spec.seed,
        settings: spec.settings,
    })
}

/// `I/N`, or `slurm` (from the array job's environment).
fn parse_shard(text: &str) -> Result<Shard, CliError> {
    let num = |name: &str, v: &str| {
        v.trim().parse::<u32>().map_err(|_| {
            CliError::bad_input(format!(
                "--shard {text}: {name} = '{v}' is not a whole number; use --shard I/N (I from 0) or --shard slurm"
            ))
        })
    };
    let shard = if text.trim() == "slurm" {
        let var = |name: &str| {
            std::env::var(name).map_err(|_| {
                CliError::bad_input(format!(
                    "--shard slurm: {name} is not set; run inside a Slurm array job (sbatch --array), or give --shard I/N"
                ))
            })
        };
        let id = num("SLURM_ARRAY_TASK_ID", &var("SLURM_ARRAY_TASK_ID")?)?;
        let min = match std::env::var("SLURM_ARRAY_TASK_MIN") {
            Ok(v) => num("SLURM_ARRAY_TASK_MIN", &v)?,
            Err(_) => 0,
        };
        Shard {
            index: id.checked_sub(min).ok_or_else(|| {
                CliError::bad_input(format!(
                    "--shard slurm: SLURM_ARRAY_TASK_ID {id} < SLURM_ARRAY_TASK_MIN {min}"
                ))
            })?,
            count: num("SLURM_ARRAY_TASK_COUNT", &var("SLURM_ARRAY_TASK_COUNT")?)?,
        }
    } else {
        let (i, n) = text.split_once('/').ok_or_else(|| {
            CliError::bad_input(format!(
                "--shard {text}: use --shard I/N (shard I of N, I from 0), or --shard slurm"
            ))
        })?;
        Shard {
            index: num("I", i)?,
            count: num("N", n)?,
        }
    };
    shard.check()?;
    Ok(shard)
}

/// Renders a whole (or merged) study's summary, and writes its files to `dir`.
fn report(
    runs: &StudyRuns,
    format: Format,
    dir: Option<&Path>,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<(), CliError> {
    let csv = runs_csv(&runs.rows);
    let (text, json, figures, stem) = match &runs.spec {
        StudySpec::Repeatability(_) => {
            let s = coincide_run::study::repeatability::summarize(runs)?;
            let figures = repeatability_figures(runs, s.succeeded);
            (
                repeatability_text(&s),
                serde_json::to_value(&s),
                figures,
                "repeatability",
            )
        }
        StudySpec::Sweep(_) => {
            let s = coincide_run::study::sweep::summarize(runs)?;
            (
                sweep_text(&s),
                serde_json::to_value(&s),
                sweep_figures(&s),
                "sweep",
            )
        }
    };
    let json = json.map_err(|e| CliError::failed(format!("cannot render the summary: {e}")))?;
    match format {
        Format::Json => write_json(out, &json)?,
        Format::Text => out
            .write_all(text.as_bytes())
            .map_err(CliError::io("standard output"))?,
        Format::Csv => out
            .write_all(csv.as_bytes())
            .map_err(CliError::io("standard output"))?,
    }
    if let Some(dir) = dir {
        for p in write_outputs(dir, stem, &figures, &csv, &json)? {
            writeln!(err, "wrote {}", p.display()).map_err(CliError::io("standard error"))?;
        }
    }
    Ok(())
}

fn stats_line(name: &str, v: Option<&Summary>, unit: &str) -> String {
    match v {
        Some(v) => format!(
            "  {name:<16} mean {:>+10.1}  std {:>9.1}  median {:>+10.1}  min {:>+10.1}  max {:>+10.1}  range {:>9.1} {unit}\n",
            v.mean, v.std, v.median, v.min, v.max, v.range
        ),
        None => format!("  {name:<16} no run finished\n"),
    }
}

fn repeatability_text(s: &RepeatabilitySummary) -> String {
    let c = &s.config.sim;
    let mut text = format!(
        "study repeatability: {} runs ({} failed) of `init --rig sim`, {} sensor, backlash {} half-steps, missed steps p = {}, starts within ±{}° of ({}°, {}°, {}°), travel ±{}°, seed {}; {:.1} s\n\nfinal wrist − fixed point:\n",
        s.runs, s.failed, c.sensor.name(), c.backlash_half_steps, c.missed_step_probability,
        c.spread_deg, c.start_deg[0], c.start_deg[1], c.start_deg[2], c.travel_deg, c.seed,
        s.wall_time_s
    );
    text.push_str(&stats_line("x (radial)", s.error_um.x.as_ref(), "µm"));
    text.push_str(&stats_line("y (height)", s.error_um.y.as_ref(), "µm"));
    text.push_str("true joints − fixed-point pose:\n");
    let j = &s.joint_error_half_steps;
    for (k, v) in [
        ("waist", &j.waist),
        ("shoulder", &j.shoulder),
        ("elbow", &j.elbow),
    ] {
        text.push_str(&stats_line(k, v.as_ref(), "half-steps"));
    }
    for f in s.failures.iter().take(5) {
        text.push_str(&format!("failed: {f}\n"));
    }
    if s.failures.len() > 5 {
        text.push_str(&format!(
            "… and {} more failures (see --format json)\n",
            s.failures.len() - 5
        ));
    }
    text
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

fn repeatability_figures(runs: &StudyRuns, n: usize) -> Vec<Figure> {
    if n == 0 {
        return Vec::new();
    }
    let e: Vec<[f64; 2]> = runs.rows.iter().filter_map(|r| r.error_um()).collect();
    let col = |k: usize| e.iter().map(|x| x[k]).collect::<Vec<f64>>();
    vec![
        histogram(
            "repeatability-x",
            format!("Final wrist error x, {n} runs"),
            "x error (µm)",
            &col(0),
        ),
        histogram(
            "repeatability-y",
            format!("Final wrist error y, {n} runs"),
            "y error (µm)",
            &col(1),
        ),
    ]
}

fn sweep_text(s: &SweepSummary) -> String {
    let c = &s.config;
    let mut text = format!(
        "study sweep of {}: {} runs a value ({} sensor, backlash {}), beside the ideal model (analytic rig)\n\n{:>12}  {:>5}  {:>6}  {:>22}  {:>22}  {:>12}  {:>12}\n",
        s.param, c.runs_per_value, c.sim.sensor.name(), c.sim.backlash_half_steps, "value", "runs", "failed", "x error (µm) mean ± sd", "y error (µm) mean ± sd", "model x (µm)", "model y (µm)"
    );
    for p in &s.points {
        let ms = |v: &Option<Summary>| {
            v.map_or("—".into(), |v| {
                format!("{:+10.1} ± {:<9.1}", v.mean, v.std)
            })
        };
        let model = |f: fn(&coincide_run::study::sweep::ModelError) -> f64| {
            p.model_error_um
                .as_ref()
                .map_or("—".into(), |m| format!("{:+.4}", f(m)))
        };
        text.push_str(&format!(
            "{:>12}  {:>5}  {:>6}  {:>22}  {:>22}  {:>12}  {:>12}\n",
            p.value,
            p.runs,
            p.failed,
            ms(&p.error_um.x),
            ms(&p.error_um.y),
            model(|m| m.x),
            model(|m| m.y)
        ));
        if let Some(f) = p.failures.first() {
            text.push_str(&format!("{:>12}  first failure: {f}\n", ""));
        }
    }
    text
}

fn sweep_figures(s: &SweepSummary) -> Vec<Figure> {
    let sensor = s.config.sim.sensor.name();
    let figure = |id, axis: usize| {
        let pick = |v: &Option<Summary>| v.map(|v| v.mean);
        let name = ["x", "y"][axis];
        Figure {
            id,
            title: format!("Final wrist error {name} vs {}", s.param),
            x_label: s.param,
            y_label: "wrist error (µm)",
            series: vec![
                Series {
                    name: format!("simulated ({sensor} sensor, half-steps), mean"),
                    points: s
                        .points
                        .iter()
                        .map(|p| (p.value, pick([&p.error_um.x, &p.error_um.y][axis])))
                        .collect(),
                },
                Series {
                    name: "ideal model (analytic rig)".into(),
                    points: s
                        .points
                        .iter()
                        .map(|p| (p.value, p.model_error_um.map(|m| [m.x, m.y][axis])))
                        .collect(),
                },
            ],
            reference_lines: vec![],
            caption: String::new(),
        }
    };
    vec![figure("sweep-x", 0), figure("sweep-y", 1)]
}
