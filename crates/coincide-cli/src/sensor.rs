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
    /// Trigger height vs paper reflectance (0.05 to 0.95) and vs sensor tilt.
    TriggerHeight(StudyArgs),
    /// Flux and trigger state along a straight path over printed artwork (a PNG from
    /// `coincide target render`, or the built-in target rendered at 300 dpi).
    Scan(ScanArgs),
    /// Fit the optical model to a measured distance curve (a datasheet's collector
    /// current against the distance from the front face to a white card) and write the
    /// fitted sensor as settings (TOML): prints the residual at each point, every
    /// parameter with its standard error, the correlations, and the parameters the
    /// curve cannot determine (held at their given values).
    Fit(FitArgs),
}

/// `coincide sensor fit`.
#[derive(Debug, Args)]
pub struct FitArgs {
    /// The measured curve (CSV): a header with a distance column d_mm (mm from the
    /// package's front face to the card) and a current column, rel_ic (relative) or
    /// ic_mA (milliamperes); other columns are ignored, lines starting with # are
    /// comments. Distances must increase; currents must be finite and ≥ 0.
    #[arg(long, value_name = "FILE.csv")]
    pub curve: PathBuf,
    /// Diffuse reflectance of the card the curve was measured over (a Kodak white test
    /// card: 0.9).
    #[arg(long, value_name = "R", default_value_t = 0.9)]
    #[arg(allow_negative_numbers = true)]
    pub card: f64,
    /// The parameters to fit, comma-separated, from: emitter-exponent, emitter-cutoff,
    /// receiver-exponent, receiver-acceptance, separation, crossing, recess, gain (the
    /// gain, the scale from flux to the curve's unit, is always fitted). The others are
    /// held at the starting sensor's values.
    #[arg(
        long,
        value_name = "NAMES",
        default_value = "emitter-exponent,receiver-exponent,separation,crossing,recess,gain"
    )]
    pub free: String,
    /// For a relative curve: the collector current (mA) at the curve's peak, which sets
    /// the responsivity (a relative curve has no absolute level) [default: the starting
    /// sensor's responsivity is kept].
    #[arg(long, value_name = "MA", allow_negative_numbers = true)]
    pub peak_current: Option<f64>,
    /// Jacobian evaluations at most before the fit is refused as not converging.
    #[arg(long, value_name = "N", default_value_t = 200)]
    pub max_iterations: usize,
    /// The starting sensor (TOML; the reference sensor by default): free parameters
    /// start from its values, held and undetermined ones keep them; its leading comment
    /// lines (what was assumed) are copied into the output's header.
    #[command(flatten)]
    pub file: SensorFile,
    /// Output format of the report on standard output (csv: the points).
    #[arg(long, value_enum, default_value = "text")]
    pub format: Format,
    /// Where to write the fitted sensor settings (TOML, for --sensor-file).
    #[arg(long, value_name = "FILE.toml")]
    pub out: Option<PathBuf>,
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
    /// Sensor settings (TOML, e.g. a preset in sensors/); keys left out keep the
    /// reference sensor's values.
    #[arg(long, value_name = "FILE")]
    pub sensor_file: Option<PathBuf>,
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
            .sensor_file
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
    // Counted in f64 first: a cast of 2e299 to an integer saturates (and + 1 wraps).
    let count = ((to - from) / step + 1e-9).floor() + 1.0;
    if !(count.is_finite() && count <= 100_000.0) {
        return Err(bad(&format!(
            "{} values is more than 100,000",
            coincide_arm::display_number(count)
        )));
    }
    Ok((0..count as usize)
        .map(|i| from + step * i as f64)
        .collect())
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
        SensorCommand::Fit(a) => {
            if let Some(p) = &a.out {
                crate::output::check_output_file(p)?;
            }
            None
        }
        SensorCommand::Curve(a) => Some(&a.study),
        SensorCommand::Edge(a) => Some(&a.study),
        SensorCommand::TriggerHeight(a) => Some(a),
        SensorCommand::Scan(a) => Some(&a.study),
    };
    if let Some(dir) = study.and_then(|a| a.out.as_deref()) {
        crate::output::check_output_dir(dir)?;
    }
    match cmd {
        SensorCommand::Fit(a) => fit(a, out, err),
        SensorCommand::Config(f) => {
            let s = sensor_study::sensor(f.config()?.as_ref())?;
            let c = s.config();
            write!(
                out,
                "# coincide: the active sensor configuration. Lengths mm, angles deg, W, V, A, ohm.\n\
                 # Emitter half-intensity angle: {:.2} deg. Calibrated thresholds: V_on = {:.6} V, V_off = {:.6} V.\n\
                 # Save this to a file, edit any value, and pass it back with --sensor-file FILE.\n\n{}",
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
                        ArtworkFile::load(png, a.placement.as_deref(), None).map_err(|e| {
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

/// Curve files larger than this are refused (a datasheet curve is a few hundred bytes).
const MAX_CURVE_BYTES: u64 = 4 << 20;

fn fit(a: &FitArgs, out: &mut dyn Write, err: &mut dyn Write) -> Result<(), CliError> {
    use coincide_sensor::{fit_curve, CurveFitSpec, DistanceCurve, FitOptions, ModelParameter};
    let name = a.curve.display().to_string();
    let bytes = coincide_arm::read_input_file(&a.curve, MAX_CURVE_BYTES)
        .map_err(|e| CliError::bad_input(format!("--curve {name}: {e}")))?;
    let text = String::from_utf8(bytes)
        .map_err(|_| CliError::bad_input(format!("--curve {name}: not UTF-8 text")))?;
    let curve = DistanceCurve::parse(&text)
        .map_err(|e| CliError::bad_input(format!("--curve {name}: {e}")))?;
    if !(a.card.is_finite() && a.card > 0.0 && a.card <= 1.0) {
        return Err(CliError::bad_input(format!(
            "--card {}: the card's reflectance must lie in (0, 1]",
            a.card
        )));
    }
    let mut free = Vec::new();
    for n in a.free.split(',').map(str::trim).filter(|n| !n.is_empty()) {
        let p = ModelParameter::parse(n).ok_or_else(|| {
            let all: Vec<&str> = ModelParameter::ALL.iter().map(|p| p.name()).collect();
            CliError::bad_input(format!(
                "--free {n}: not a parameter; choose from {}",
                all.join(", ")
            ))
        })?;
        free.push(p);
    }
    if !free.contains(&ModelParameter::Gain) {
        free.push(ModelParameter::Gain);
    }
    if a.max_iterations == 0 {
        return Err(CliError::bad_input(
            "--max-iterations 0: must be at least 1",
        ));
    }
    let start = a.file.config()?.unwrap_or_default();
    let assumed = match &a.file.sensor_file {
        Some(p) => {
            let t = coincide_arm::read_input_file(p, MAX_CURVE_BYTES)
                .map(|b| String::from_utf8_lossy(&b).into_owned())
                .unwrap_or_default();
            leading_comments(&t)
        }
        None => String::new(),
    };
    if let Some(ma) = a.peak_current {
        if !(ma.is_finite() && ma > 0.0 && ma <= 1000.0) {
            return Err(CliError::bad_input(format!(
                "--peak-current {ma}: must be a current in (0, 1000] mA"
            )));
        }
    }
    let spec = CurveFitSpec {
        relative_peak_current_a: a.peak_current.map(|ma| ma * 1e-3),
        start,
        card: a.card,
        free: free.clone(),
        quadrature: Default::default(),
        options: FitOptions {
            max_iterations: a.max_iterations,
            ..FitOptions::default()
        },
    };
    let f = fit_curve(&curve, &spec)
        .map_err(|e| CliError::bad_input(format!("--curve {name}: {e}")))?;
    let stdout = CliError::io("standard output");
    match a.format {
        Format::Text => write!(out, "{f}").map_err(stdout)?,
        Format::Json => write_json(out, &f)?,
        Format::Csv => {
            let mut csv = String::from("line,d_mm,measured,model,relative_error\n");
            for p in &f.points {
                csv += &format!(
                    "{},{},{},{},{}\n",
                    p.line, p.distance_mm, p.measured, p.model, p.relative_error
                );
            }
            out.write_all(csv.as_bytes()).map_err(stdout)?;
        }
    }
    if let Some(path) = &a.out {
        let body = format!(
            "{assumed}{}\n{}",
            f.header(&name, &free),
            f.config.to_toml()
        );
        crate::output::write_atomically(path, body.as_bytes())?;
        writeln!(err, "wrote {}", path.display()).map_err(CliError::io("standard error"))?;
    }
    Ok(())
}

/// The comment lines a settings file starts with (what its author assumed).
fn leading_comments(text: &str) -> String {
    text.lines()
        .take_while(|l| l.starts_with('#'))
        .map(|l| format!("{l}\n"))
        .collect()
}
