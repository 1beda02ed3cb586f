//! `coincide sensor`: the physical sensor's configuration and studies, computed and
//! rendered (text, CSV, figures) by [`coincide_run::sensor_study`]; here are their
//! options and the writing of their output.

use std::io::Write;
use std::path::PathBuf;

use clap::{Args, Subcommand};
use coincide_plot::Figure;
use coincide_run::sensor_study::{self, CurveSpec, EdgeSpec, ScanSpec, TriggerHeightSpec};
use coincide_run::{ArtworkFile, Backend};
use coincide_sensor::SensorConfig;

use crate::output::{write_json, write_outputs, Ui};
use crate::{CliError, Format};

#[derive(Debug, Subcommand)]
pub enum SensorCommand {
    /// Print the active sensor configuration as TOML (the reference sensor by default).
    Config(SensorFile),
    /// Flux, signal and trigger state vs height over a uniform surface; the detection window.
    Curve(CurveArgs),
    /// Flux and trigger state as the package crosses a straight dark/light edge.
    Edge(EdgeArgs),
    /// Trigger height vs background reflectance (0.05 to 0.95) and vs sensor tilt.
    TriggerHeight(StudyArgs),
    /// Flux and trigger state along a straight path over printed artwork (a PNG from
    /// `coincide target render`, or the built-in target rendered at 300 dpi).
    Scan(ScanArgs),
}

#[derive(Debug, Args)]
pub struct ScanArgs {
    /// Artwork PNG; its placement is read from FILE.placement.toml beside it (as
    /// `coincide target render` writes it) unless --placement names another.
    #[arg(long, value_name = "FILE.png")]
    pub artwork: Option<PathBuf>,
    /// Placement of the artwork (TOML with top_left_mm = [x, y] and dpi).
    #[arg(long, value_name = "FILE")]
    pub placement: Option<PathBuf>,
    /// Ink the artwork is printed with (see --inks): grey 0 has its reflectance.
    #[arg(long, value_name = "NAME", default_value = "carbon-black")]
    pub ink: String,
    /// Paper the artwork is printed on: grey 255 has its reflectance.
    #[arg(long, value_name = "NAME", default_value = "paper")]
    pub paper: String,
    /// Extra or replacement inks, TOML `name = reflectance` (defaults: paper 0.85,
    /// carbon-black 0.05, dye-black 0.5, cmy-black 0.8).
    #[arg(long, value_name = "FILE")]
    pub inks: Option<PathBuf>,
    /// Reflectance of the work surface beyond the artwork.
    #[arg(long, value_name = "R", default_value_t = 0.5)]
    #[arg(allow_negative_numbers = true)]
    pub surface: f64,
    /// Start of the path, world X,Y (mm).
    #[arg(long, value_name = "X,Y", default_value = "170,-12")]
    #[arg(allow_hyphen_values = true)]
    pub from: String,
    /// End of the path, world X,Y (mm).
    #[arg(long, value_name = "X,Y", default_value = "130,-12")]
    #[arg(allow_hyphen_values = true)]
    pub to: String,
    /// Distance between samples along the path (mm).
    #[arg(long, value_name = "MM", default_value_t = 0.5)]
    #[arg(allow_negative_numbers = true)]
    pub step: f64,
    /// Face height above the surface (mm).
    #[arg(long, value_name = "MM", default_value_t = 7.0)]
    #[arg(allow_negative_numbers = true)]
    pub height: f64,
    /// Where the emitter is along the path: ahead of the receiver, or behind it (the
    /// simulation's orientation for a scan inward across line B: its emitter points
    /// radially outward).
    #[arg(long, value_enum, default_value = "ahead")]
    pub emitter: ScanEmitterArg,
    #[command(flatten)]
    pub study: StudyArgs,
}

fn parse_xy(option: &str, text: &str) -> Result<[f64; 2], CliError> {
    let v: Vec<Option<f64>> = text
        .split(',')
        .map(|p| p.trim().parse::<f64>().ok().filter(|v| v.is_finite()))
        .collect();
    match v.as_slice() {
        [Some(x), Some(y)] => Ok([*x, *y]),
        _ => Err(CliError::bad_input(format!(
            "{option} {text}: must be X,Y in mm, e.g. 170,-12"
        ))),
    }
}

#[derive(Debug, Clone, Args)]
pub struct SensorFile {
    /// Sensor settings (TOML); keys left out keep the reference sensor's values.
    #[arg(long, value_name = "FILE")]
    pub sensor: Option<PathBuf>,
}

#[derive(Debug, Clone, Args)]
pub struct StudyArgs {
    #[command(flatten)]
    pub file: SensorFile,
    /// Output format on standard output.
    #[arg(long, value_enum, default_value = "text")]
    pub format: Format,
    /// Folder for the plot (PNG) and the data (CSV, JSON); created if missing.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Flux backend: reference = the f64 adaptive integrator on all cores (accuracy
    /// first); cpu = edge integrals of tabulated kernels (within 0.1 % of the
    /// reference's peak flux; cells over greyscale artwork; the reference for a specular
    /// lobe); gpu = the wgpu renderer (the same edge integrals in f32, cells over
    /// greyscale or specular print; lavapipe where there is no GPU), within 0.5 %; auto =
    /// the fastest (cpu).
    #[arg(long, value_enum, default_value = "reference")]
    pub backend: Backend,
}

impl SensorFile {
    /// The settings the file holds (`None`: the reference sensor).
    fn config(&self) -> Result<Option<SensorConfig>, CliError> {
        Ok(self
            .sensor
            .as_deref()
            .map(SensorConfig::from_toml_file)
            .transpose()?)
    }
}

#[derive(Debug, Args)]
pub struct CurveArgs {
    /// Diffuse infrared reflectance of the uniform surface, in [0, 1].
    #[arg(long, value_name = "R", default_value_t = 0.85)]
    #[arg(allow_negative_numbers = true)]
    pub reflectance: f64,
    /// Face heights in mm, FROM:TO:STEP.
    #[arg(long, value_name = "FROM:TO:STEP", default_value = "0.5:30:0.5")]
    pub heights: String,
    #[command(flatten)]
    pub study: StudyArgs,
}

#[derive(Debug, Args)]
pub struct EdgeArgs {
    /// Face height above the surface (mm); inside the detection window by default.
    #[arg(long, value_name = "MM", default_value_t = 7.0)]
    #[arg(allow_negative_numbers = true)]
    pub height: f64,
    /// Reflectance of the dark side, in [0, 1].
    #[arg(long, value_name = "R", default_value_t = 0.05)]
    #[arg(allow_negative_numbers = true)]
    pub dark: f64,
    /// Reflectance of the light side, in [0, 1].
    #[arg(long, value_name = "R", default_value_t = 0.85)]
    #[arg(allow_negative_numbers = true)]
    pub light: f64,
    /// Package-centre positions along the baseline, from the receiver towards the
    /// emitter (mm; the edge at 0, the dark side negative), FROM:TO:STEP.
    #[arg(long, value_name = "FROM:TO:STEP", default_value = "-8:8:0.2")]
    #[arg(allow_hyphen_values = true)]
    pub positions: String,
    /// Angle of the edge from perpendicular to the baseline (deg).
    #[arg(long, value_name = "DEG", default_value_t = 0.0)]
    #[arg(allow_negative_numbers = true)]
    pub edge_angle: f64,
    /// The side of the edge the emitter is on: light (it leads dark to light and
    /// trails light to dark, as in the simulation's step 2 onto line B) or dark.
    #[arg(long, value_enum, default_value = "light")]
    pub emitter: EdgeEmitterArg,
    #[command(flatten)]
    pub study: StudyArgs,
}

/// `sensor edge --emitter`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum EdgeEmitterArg {
    /// On the light side.
    Light,
    /// On the dark side.
    Dark,
}

/// `sensor scan --emitter`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ScanEmitterArg {
    /// Ahead of the receiver along the path.
    Ahead,
    /// Behind it (the simulation's orientation scanning inward across line B).
    Behind,
}

/// Parses FROM:TO:STEP into the values it names (at most 100,000).
pub fn parse_range(option: &str, text: &str) -> Result<Vec<f64>, CliError> {
    let bad = |why: &str| {
        CliError::bad_input(format!(
            "{option} {text}: {why}; use FROM:TO:STEP, e.g. 1:20:0.5"
        ))
    };
    let parts: Vec<&str> = text.split(':').collect();
    let [from, to, step] = parts.as_slice() else {
        return Err(bad("needs three numbers"));
    };
    let num = |s: &str| s.trim().parse::<f64>().ok().filter(|v| v.is_finite());
    let (Some(from), Some(to), Some(step)) = (num(from), num(to), num(step)) else {
        return Err(bad("each of FROM, TO and STEP must be a finite number"));
    };
    if step <= 0.0 || to < from {
        return Err(bad("STEP must be > 0 and TO ≥ FROM"));
    }
    let n = ((to - from) / step + 1e-9).floor() as usize + 1;
    if n > 100_000 {
        return Err(bad(&format!("{n} values is more than 100,000")));
    }
    Ok((0..n).map(|i| from + step * i as f64).collect())
}

/// Runs a study with a progress bar for `what`.
fn with_progress<T>(
    ui: Ui,
    what: &str,
    run: impl FnOnce(&mut dyn FnMut(u64, u64)) -> Result<T, coincide_run::Error>,
) -> Result<T, CliError> {
    let progress = ui.progress(what);
    Ok(run(&mut |done, of| progress.set(done, of))?)
}

/// Prints `study` in the chosen format; with `--out`, writes its files as `stem`.
fn emit(
    a: &StudyArgs,
    out: &mut dyn Write,
    err: &mut dyn Write,
    stem: &str,
    study: &(impl serde::Serialize + std::fmt::Display),
    csv: String,
    figures: Vec<Figure>,
) -> Result<(), CliError> {
    let stdout = CliError::io("standard output");
    match a.format {
        Format::Text => write!(out, "{study}").map_err(stdout)?,
        Format::Csv => out.write_all(csv.as_bytes()).map_err(stdout)?,
        Format::Json => write_json(out, study)?,
    }
    if let Some(dir) = &a.out {
        for p in write_outputs(dir, stem, &figures, &csv, study)? {
            writeln!(err, "wrote {}", p.display()).map_err(CliError::io("standard error"))?;
        }
    }
    Ok(())
}

pub fn run(
    cmd: &SensorCommand,
    ui: Ui,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<(), CliError> {
    // The output folder is checked before the work, not after it.
    let study = match cmd {
        SensorCommand::Config(_) => None,
        SensorCommand::Curve(a) => Some(&a.study),
        SensorCommand::Edge(a) => Some(&a.study),
        SensorCommand::TriggerHeight(a) => Some(a),
        SensorCommand::Scan(a) => Some(&a.study),
    };
    if let Some(dir) = study.and_then(|a| a.out.as_deref()) {
        crate::output::check_output_dir(dir)?;
    }
    match cmd {
        SensorCommand::Config(f) => {
            let s = sensor_study::sensor(f.config()?.as_ref())?;
            let c = s.config();
            write!(
                out,
                "# coincide: the active sensor configuration. Lengths mm, angles deg, W, V, A, ohm.\n\
                 # Emitter half-intensity angle: {:.2} deg. Calibrated thresholds: V_on = {:.6} V, V_off = {:.6} V.\n\
                 # Save this to a file, edit any value, and pass it back with --sensor FILE.\n\n{}",
                c.emitter_half_angle_deg(),
                s.v_on(),
                s.v_off(),
                c.to_toml()
            )
            .map_err(CliError::io("standard output"))
        }
        SensorCommand::Curve(a) => {
            let spec = CurveSpec {
                reflectance: a.reflectance,
                heights_mm: parse_range("--heights", &a.heights)?,
                sensor: a.study.file.config()?,
                backend: a.study.backend,
            };
            let c = with_progress(ui, "sensor curve", |p| spec.run(ui.verbose, err, p))?;
            emit(
                &a.study,
                out,
                err,
                "sensor-curve",
                &c,
                c.to_csv(),
                c.figures(),
            )
        }
        SensorCommand::Edge(a) => {
            let spec = EdgeSpec {
                height_mm: a.height,
                dark: a.dark,
                light: a.light,
                positions_mm: parse_range("--positions", &a.positions)?,
                edge_angle_deg: a.edge_angle,
                emitter: match a.emitter {
                    EdgeEmitterArg::Light => coincide_run::sensor_study::EdgeEmitter::Light,
                    EdgeEmitterArg::Dark => coincide_run::sensor_study::EdgeEmitter::Dark,
                },
                sensor: a.study.file.config()?,
                backend: a.study.backend,
            };
            let e = with_progress(ui, "sensor edge", |p| spec.run(ui.verbose, err, p))?;
            emit(
                &a.study,
                out,
                err,
                "sensor-edge",
                &e,
                e.to_csv(),
                e.figures(),
            )
        }
        SensorCommand::TriggerHeight(a) => {
            let spec = TriggerHeightSpec::standard(a.file.config()?, a.backend);
            let t = with_progress(ui, "sensor trigger-height", |p| {
                spec.run(ui.verbose, err, p)
            })?;
            emit(a, out, err, "trigger-height", &t, t.to_csv(), t.figures())
        }
        SensorCommand::Scan(a) => {
            let spec = ScanSpec {
                artwork: a
                    .artwork
                    .as_deref()
                    .map(|png| {
                        ArtworkFile::load(png, a.placement.as_deref()).map_err(|e| {
                            CliError::bad_input(format!("{e} (write one with `coincide target render`, or name it with --placement)"))
                        })
                    })
                    .transpose()?,
                inks: a
                    .inks
                    .as_deref()
                    .map(coincide_artwork::Inks::with_file)
                    .transpose()
                    .map_err(coincide_run::Error::from)?,
                ink: a.ink.clone(),
                paper: a.paper.clone(),
                surface: a.surface,
                from_mm: parse_xy("--from", &a.from)?,
                to_mm: parse_xy("--to", &a.to)?,
                step_mm: a.step,
                height_mm: a.height,
                emitter: match a.emitter {
                    ScanEmitterArg::Ahead => coincide_run::sensor_study::ScanEmitter::Ahead,
                    ScanEmitterArg::Behind => coincide_run::sensor_study::ScanEmitter::Behind,
                },
                sensor: a.study.file.config()?,
                backend: a.study.backend,
            };
            let s = with_progress(ui, "sensor scan", |p| spec.run(ui.verbose, err, p))?;
            emit(
                &a.study,
                out,
                err,
                "sensor-scan",
                &s,
                s.to_csv(),
                s.figures(),
            )
        }
    }
}
