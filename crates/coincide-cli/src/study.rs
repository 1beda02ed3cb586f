//! `coincide study`: Monte Carlo studies of the simulated initialization, whole or in
//! shards, and the merge of shards.

use std::io::Write;
use std::path::{Path, PathBuf};

use clap::{Args, Subcommand};
use coincide_run::study::repeatability::RepeatabilitySpec;
use coincide_run::study::sweep::{SweepParam, SweepSpec};
use coincide_run::study::tolerance::{RegionDim, Spread, ToleranceSpec};
use coincide_run::study::{
    merge, runs_csv, write_shard_file, Shard, SimStudy, StudyRuns, StudySpec, StudySummary,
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
    /// Initializations from true starts over the start region (a person's hand set by
    /// eye), the engine told only the region (engine.start_region): success rate, failures with their
    /// true start, contacts with the surface, the lowest face height, and (--grid) a map
    /// of success over two of the region's dimensions.
    Tolerance(ToleranceArgs),
    /// Sensors side by side (e.g. --sensors sensors/*.toml): for each, its datasheet
    /// fit, the trigger heights it can fire at, the trigger height used and where it
    /// fires over paper 0.75 to 0.95, its detection window, the line A and line B switch
    /// offsets, the start region it allows, and a tolerance study over that region
    /// (success, contacts, the lowest face, the final wrist error with compensation:
    /// mean and σ). With --out: the table as CSV and JSON, a figure of the curves over
    /// their datasheet points and one of the accuracy.
    Sensors(SensorsArgs),
    /// Merge the shard files of one study (from `--shard`) into the summary, CSV, JSON
    /// and plots the unsharded study gives; refuses shards of different studies, and
    /// missing or repeated shards (exit 2).
    Merge(MergeArgs),
}

/// `coincide study sensors`.
#[derive(Debug, Args)]
pub struct SensorsArgs {
    /// Sensor settings files (TOML; presets in sensors/). A file fitted by `sensor fit`
    /// names its curve in its header; that curve is drawn under the model's.
    #[arg(long, value_name = "FILE", num_args = 1.., required = true)]
    pub sensors: Vec<PathBuf>,
    /// Tolerance-study runs per sensor, drawn over its own start region.
    #[arg(long, value_name = "N", default_value_t = 1000)]
    pub runs: u32,
    /// Seed of the tolerance studies.
    #[arg(long, value_name = "N", default_value_t = 1)]
    pub seed: u64,
    /// Output format on standard output (text: a Markdown table).
    #[arg(long, value_enum, default_value = "text")]
    pub format: Format,
    /// Folder for the figures (PNG), the table (CSV, JSON); created if missing.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
}

/// The tolerance options alone, to read a sensor's study from the same flags (and
/// defaults) as `study tolerance`.
#[derive(Debug, clap::Parser)]
struct ToleranceOnly {
    #[command(flatten)]
    t: ToleranceArgs,
}

/// The curve a fitted sensor file names in its header (`sensor fit` writes it): the
/// path as written, else from the file's folder or the folder above it (a preset in
/// sensors/ names sensors/curves/NAME.csv from the project's root).
fn fitted_curve(file: &Path, text: &str) -> Option<coincide_sensor::DistanceCurve> {
    let line = text
        .lines()
        .take_while(|l| l.starts_with('#'))
        .find_map(|l| l.strip_prefix("# Fitted by `coincide sensor fit` to "))?;
    let path = Path::new(line.split(" (card").next()?);
    let dir = file.parent().unwrap_or(Path::new("."));
    let up = dir.parent().unwrap_or(Path::new("."));
    [path.to_path_buf(), dir.join(path), up.join(path)]
        .iter()
        .find_map(|p| coincide_arm::read_input_file(p, 4 << 20).ok())
        .and_then(|b| coincide_sensor::DistanceCurve::parse(&String::from_utf8_lossy(&b)).ok())
}

fn sensors(
    a: &SensorsArgs,
    ui: Ui,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<(), CliError> {
    use clap::Parser;
    use coincide_run::study::sensors::{SensorRow, SensorsStudy};
    if let Some(dir) = &a.out {
        crate::output::check_output_dir(dir)?;
    }
    if a.runs == 0 {
        return Err(CliError::bad_input(
            "--runs 0: a study needs at least one run",
        ));
    }
    let t0 = std::time::Instant::now();
    let mut rows = Vec::new();
    for file in &a.sensors {
        let f = file.display().to_string();
        let (runs, seed) = (a.runs.to_string(), a.seed.to_string());
        let parsed = ToleranceOnly::try_parse_from([
            "tolerance",
            "--runs",
            &runs,
            "--seed",
            &seed,
            "--sensor-file",
            &f,
        ])
        .map_err(|e| CliError::bad_input(format!("--sensors {f}: {e}")))?;
        let t = &parsed.t;
        let sim = sim_study(&t.study, 0.0)?;
        let spec = StudySpec::Tolerance(ToleranceSpec {
            region: sim.settings.engine.start_region,
            sim: sim.clone(),
            true_region: None,
            spread: Spread::Uniform { runs: t.runs },
        });
        spec.validate()?;
        let progress = ui.progress(&format!("study sensors: {f}"));
        let done = spec.run(Shard::ALL, ui.verbose, err, &mut |d, n| progress.set(d, n))?;
        drop(progress);
        let summary = coincide_run::study::tolerance::summarize(&done)?;
        let text = coincide_arm::read_input_file(file, 4 << 20)
            .map(|b| String::from_utf8_lossy(&b).into_owned())
            .unwrap_or_default();
        let name = file
            .file_stem()
            .map_or(f.clone(), |s| s.to_string_lossy().into_owned());
        rows.push(SensorRow::new(
            name,
            &sim,
            &summary,
            fitted_curve(file, &text),
            err,
        )?);
    }
    let study = SensorsStudy {
        rows,
        wall_time_s: t0.elapsed().as_secs_f64(),
    };
    let stdout = CliError::io("standard output");
    let csv = study.to_csv();
    match a.format {
        Format::Text => write!(out, "{study}").map_err(stdout)?,
        Format::Csv => out.write_all(csv.as_bytes()).map_err(stdout)?,
        Format::Json => write_json(out, &study)?,
    }
    if let Some(dir) = &a.out {
        for p in write_outputs(dir, "sensors", &study.figures(), &csv, &study)? {
            writeln!(err, "wrote {}", p.display()).map_err(CliError::io("standard error"))?;
        }
    }
    Ok(())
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
pub struct ToleranceArgs {
    /// True starts drawn uniformly over the region.
    #[arg(long, value_name = "N", default_value_t = 100, conflicts_with = "grid")]
    pub runs: u32,
    /// Instead, an N × N grid over two dimensions of the region (--grid-x, --grid-y),
    /// the third at its middle; with --out, tolerance-map.png.
    #[arg(long, value_name = "N")]
    pub grid: Option<u32>,
    /// The grid's horizontal dimension.
    #[arg(long, value_enum, default_value = "beyond")]
    pub grid_x: RegionDim,
    /// The grid's vertical dimension.
    #[arg(long, value_enum, default_value = "height")]
    pub grid_y: RegionDim,
    /// The start region (TOML: waist_off_line_a_deg = [lo, hi], face_height_mm = [lo,
    /// hi], beyond_line_b_mm = [lo, hi], forearm_from_vertical_deg; keys left out keep
    /// the defaults: 2-10°, 10-50 mm, 5-40 mm, 10°) [default: the engine settings'
    /// start_region].
    #[arg(long, value_name = "FILE")]
    pub region: Option<PathBuf>,
    /// Draw the true starts from this region instead (TOML as --region), the engine
    /// still told --region's: starts outside what it was told.
    #[arg(long, value_name = "FILE")]
    pub true_region: Option<PathBuf>,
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
        StudyCommand::Sensors(a) => return sensors(a, ui, out, err),
        StudyCommand::Merge(m) => {
            if let Some(dir) = &m.out {
                crate::output::check_output_dir(dir)?;
            }
            let runs = merge(&m.shards)?;
            return report(&runs, m.format, m.out.as_deref(), out, err);
        }
        other => study_spec(other)?,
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
    if let Some(dir) = &a.out {
        crate::output::check_output_dir(dir)?;
    }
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

/// The study a `study repeatability | sweep | tolerance` command line describes, with
/// the options every study shares (shard, output).
pub(crate) fn study_spec(cmd: &StudyCommand) -> Result<(StudySpec, &StudyRunArgs), CliError> {
    Ok(match cmd {
        StudyCommand::Sensors(_) | StudyCommand::Merge(_) => {
            return Err(CliError::bad_input(
                "study sensors and study merge are not a study of runs",
            ))
        }
        StudyCommand::Repeatability(r) => (
            StudySpec::Repeatability(RepeatabilitySpec {
                sim: sim_study(&r.study, r.spread)?,
                runs: r.runs,
            }),
            &r.study,
        ),
        StudyCommand::Tolerance(t) => {
            let sim = sim_study(&t.study, 0.0)?;
            let region = match &t.region {
                Some(p) => coincide_arm::ConfigError::load_toml(p, "start region")?,
                None => sim.settings.engine.start_region,
            };
            (
                StudySpec::Tolerance(ToleranceSpec {
                    sim,
                    region,
                    true_region: match &t.true_region {
                        Some(p) => Some(coincide_arm::ConfigError::load_toml(p, "start region")?),
                        None => None,
                    },
                    spread: match t.grid {
                        Some(n) => Spread::Grid {
                            x: t.grid_x,
                            y: t.grid_y,
                            n,
                        },
                        None => Spread::Uniform { runs: t.runs },
                    },
                }),
                &t.study,
            )
        }
        StudyCommand::Sweep(s) => (
            StudySpec::Sweep(SweepSpec {
                sim: sim_study(&s.study, s.spread)?,
                param: s.param,
                values: crate::sensor::parse_range("--values", &s.values)?,
                runs_per_value: s.runs,
            }),
            &s.study,
        ),
    })
}

fn sim_study(a: &StudyRunArgs, spread_deg: f64) -> Result<SimStudy, CliError> {
    let spec = a.sim.spec(parse_start("--start", a.start.as_deref())?)?;
    Ok(SimStudy {
        true_physical: spec.truth_physical(),
        true_mount_offset_mm: spec.true_mount_offset_mm,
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
pub(crate) fn parse_shard(text: &str) -> Result<Shard, CliError> {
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
    let summary = runs.summary()?;
    let stem = runs.spec.name();
    let (figures, histograms) = match &summary {
        StudySummary::Repeatability(_) => (
            Vec::new(),
            coincide_run::study::repeatability::histograms(runs),
        ),
        StudySummary::Tolerance(_) => (
            coincide_run::study::tolerance::success_map(runs)
                .into_iter()
                .collect(),
            Vec::new(),
        ),
        StudySummary::Sweep(s) => (s.figures(), Vec::new()),
    };
    match format {
        Format::Json => write_json(out, &summary)?,
        Format::Text => out
            .write_all(summary.to_string().as_bytes())
            .map_err(CliError::io("standard output"))?,
        Format::Csv => out
            .write_all(csv.as_bytes())
            .map_err(CliError::io("standard output"))?,
    }
    if let Some(dir) = dir {
        let mut written = write_outputs(dir, stem, &figures, &csv, &summary)?;
        for h in &histograms {
            written.push(crate::output::write_histogram(h, dir)?);
        }
        for p in written {
            writeln!(err, "wrote {}", p.display()).map_err(CliError::io("standard error"))?;
        }
    }
    Ok(())
}
