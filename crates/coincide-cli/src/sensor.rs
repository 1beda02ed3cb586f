//! `coincide sensor`: the physical sensor's configuration and studies, computed by
//! [`coincide_run::sensor_study`]; here are their options and their text, CSV, JSON
//! and plots.

use std::io::Write;
use std::path::PathBuf;

use clap::{Args, Subcommand};
use coincide_plot::{Figure, Series};
use coincide_run::sensor_study::{
    self, CurveSpec, CurveStudy, EdgeSpec, EdgeStudy, ScanSpec, ScanStudy, TriggerHeightSpec,
    TriggerHeightStudy,
};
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
    /// Flux backend: cpu = the reference integrator (f64, adaptive, all cores); gpu =
    /// the wgpu renderer (f32, batched; lavapipe where there is no GPU), within 0.5 % of
    /// the peak flux of the reference; auto = the GPU where an adapter exists.
    #[arg(long, value_enum, default_value = "cpu")]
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
    /// Package-centre positions along the emitter-to-receiver baseline (mm, dark side
    /// negative), FROM:TO:STEP.
    #[arg(long, value_name = "FROM:TO:STEP", default_value = "-8:8:0.2")]
    #[arg(allow_hyphen_values = true)]
    pub positions: String,
    /// Angle of the edge from perpendicular to the baseline (deg).
    #[arg(long, value_name = "DEG", default_value_t = 0.0)]
    #[arg(allow_negative_numbers = true)]
    pub edge_angle: f64,
    #[command(flatten)]
    pub study: StudyArgs,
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

/// `yes` or `no`.
fn yes(b: bool) -> &'static str {
    ["no", "yes"][usize::from(b)]
}

/// A signal-vs-something plot with the trigger thresholds drawn in.
fn signal_figure(
    id: &'static str,
    title: String,
    x_label: &'static str,
    points: Vec<(f64, Option<f64>)>,
    (v_on, v_off): (f64, f64),
) -> Figure {
    Figure {
        id,
        title,
        x_label,
        y_label: "signal (V)",
        series: vec![Series {
            name: "signal".into(),
            points,
        }],
        reference_lines: vec![
            (format!("V_on = {v_on:.3} V"), v_on),
            (format!("V_off = {v_off:.3} V"), v_off),
        ],
        caption: String::new(),
    }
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

/// A study's text, CSV and figures, besides its JSON (the study itself).
struct Rendered {
    text: String,
    csv: String,
    figures: Vec<Figure>,
}

/// Prints `study` in the chosen format; with `--out`, writes its files as `stem`.
fn emit(
    a: &StudyArgs,
    out: &mut dyn Write,
    err: &mut dyn Write,
    stem: &str,
    study: &impl serde::Serialize,
    r: Rendered,
) -> Result<(), CliError> {
    let stdout = CliError::io("standard output");
    match a.format {
        Format::Text => out.write_all(r.text.as_bytes()).map_err(stdout)?,
        Format::Csv => out.write_all(r.csv.as_bytes()).map_err(stdout)?,
        Format::Json => write_json(out, study)?,
    }
    if let Some(dir) = &a.out {
        for p in write_outputs(dir, stem, &r.figures, &r.csv, study)? {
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
            emit(&a.study, out, err, "sensor-curve", &c, curve(&c))
        }
        SensorCommand::Edge(a) => {
            let spec = EdgeSpec {
                height_mm: a.height,
                dark: a.dark,
                light: a.light,
                positions_mm: parse_range("--positions", &a.positions)?,
                edge_angle_deg: a.edge_angle,
                sensor: a.study.file.config()?,
                backend: a.study.backend,
            };
            let e = with_progress(ui, "sensor edge", |p| spec.run(ui.verbose, err, p))?;
            emit(&a.study, out, err, "sensor-edge", &e, edge(&e))
        }
        SensorCommand::TriggerHeight(a) => {
            let spec = TriggerHeightSpec::standard(a.file.config()?, a.backend);
            let t = with_progress(ui, "sensor trigger-height", |p| {
                spec.run(ui.verbose, err, p)
            })?;
            emit(a, out, err, "trigger-height", &t, trigger_height(&t))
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
                sensor: a.study.file.config()?,
                backend: a.study.backend,
            };
            let s = with_progress(ui, "sensor scan", |p| spec.run(ui.verbose, err, p))?;
            emit(&a.study, out, err, "sensor-scan", &s, scan(&s))
        }
    }
}

fn curve(c: &CurveStudy) -> Rendered {
    let rho = c.reflectance;
    let mut csv = String::from("height_mm,flux_w,signal_v,fired\n");
    let mut text = format!("sensor curve over a uniform surface, ρ = {rho}; V_on = {:.4} V, V_off = {:.4} V (fired: coming down from above; noiseless signal; {} backend)\n\n  height (mm)     flux (nW)   signal (V)  fired\n", c.v_on, c.v_off, c.backend.name);
    for p in &c.points {
        let (h, f, v) = (p.height_mm, p.flux_w, p.signal_v);
        csv.push_str(&format!("{h},{f},{v},{}\n", p.fired));
        text.push_str(&format!(
            "  {h:>11.3} {:>13.2} {v:>12.5}  {}\n",
            f * 1e9,
            yes(p.fired)
        ));
    }
    text.push_str(&match c.window_mm {
        Some([n, f]) => format!("\ndetection window: {n:.3} mm to {f:.3} mm (the sensor fires at {f:.3} mm coming down; below {n:.3} mm this surface reads dark)\n"),
        None => "\ndetection window: none (this surface never fires the sensor)\n".to_string(),
    });
    let fig = signal_figure(
        "sensor-curve",
        format!("Sensor signal vs height, uniform ρ = {rho}"),
        "sensor face height (mm)",
        c.points
            .iter()
            .map(|p| (p.height_mm, Some(p.signal_v)))
            .collect(),
        (c.v_on, c.v_off),
    );
    Rendered {
        text,
        csv,
        figures: vec![fig],
    }
}

fn edge(e: &EdgeStudy) -> Rendered {
    let (dark, light) = (e.dark, e.light);
    let mut csv = String::from("position_mm,flux_w,signal_v,fired,fired_light_to_dark\n");
    let mut text = format!(
        "sensor edge at height {} mm, dark ρ = {dark}, light ρ = {light}, edge {}° from perpendicular to the baseline\n\
         positions along the baseline, dark side negative; fired: travelling dark to light; noiseless signal\n\n  position (mm)     flux (nW)  fired  fired (light to dark)\n",
        e.height_mm, e.edge_angle_deg
    );
    for p in &e.points {
        let (x, f) = (p.position_mm, p.flux_w);
        let (r, d) = (p.fired, p.fired_light_to_dark);
        csv.push_str(&format!("{x},{f},{},{r},{d}\n", p.signal_v));
        text.push_str(&format!(
            "  {x:>13.3} {:>13.2}  {:<5}  {}\n",
            f * 1e9,
            yes(r),
            yes(d)
        ));
    }
    let (on, off) = (e.switch_mm.dark_to_light, e.switch_mm.light_to_dark);
    let fmt = |v: Option<f64>| v.map_or("never".to_string(), |p| format!("{p:+.4} mm"));
    text.push_str(&format!(
        "\nswitch positions: dark to light turns on at {}; light to dark turns off at {}\n",
        fmt(on),
        fmt(off)
    ));
    if let (Some(on), Some(off)) = (on, off) {
        text.push_str(&format!("hysteresis in position: {:.4} mm\n", on - off));
    }
    let fig = signal_figure(
        "sensor-edge",
        format!("Edge response at {} mm, ρ {dark} / {light}", e.height_mm),
        "position along the baseline (mm, dark side negative)",
        e.points
            .iter()
            .map(|p| (p.position_mm, Some(p.signal_v)))
            .collect(),
        (e.v_on, e.v_off),
    );
    Rendered {
        text,
        csv,
        figures: vec![fig],
    }
}

fn trigger_height(t: &TriggerHeightStudy) -> Rendered {
    let (background, calibrated) = (
        t.calibration.background_reflectance,
        t.calibration.trigger_height_mm,
    );
    let cell = |h: Option<f64>| h.map_or(String::new(), |v| format!("{v}"));
    let show = |h: Option<f64>| h.map_or("never fires".to_string(), |v| format!("{v:.3}"));
    let mut csv = String::from("study,x,trigger_height_mm,trigger_height_across_mm\n");
    let mut text = format!(
        "trigger height (mm) of the sensor calibrated to fire at {calibrated} mm over ρ = {background}\n\n  background ρ   trigger height (mm)\n"
    );
    for r in &t.vs_reflectance {
        let (x, h) = (r.reflectance, r.trigger_height_mm);
        csv.push_str(&format!("reflectance,{x},{},\n", cell(h)));
        text.push_str(&format!("  {x:>12.2}   {}\n", show(h)));
    }
    text.push_str(&format!(
        "\n  tilt (deg)   about the baseline   across the baseline   (over ρ = {background})\n"
    ));
    for r in &t.vs_tilt {
        let (x, a, c) = (r.tilt_deg, r.about_baseline_mm, r.across_baseline_mm);
        csv.push_str(&format!("tilt,{x},{},{}\n", cell(a), cell(c)));
        text.push_str(&format!(
            "  {x:>10.1}   {:>18}   {:>19}\n",
            show(a),
            show(c)
        ));
    }
    let figure = |id, title, x_label, series: Vec<Series>| Figure {
        id,
        title,
        x_label,
        y_label: "trigger height (mm)",
        series,
        reference_lines: vec![("calibrated height".into(), calibrated)],
        caption: String::new(),
    };
    let tilt = |name: &str, h: fn(&sensor_study::ByTilt) -> Option<f64>| Series {
        name: name.into(),
        points: t.vs_tilt.iter().map(|r| (r.tilt_deg, h(r))).collect(),
    };
    let figures = vec![
        figure(
            "trigger-height-vs-reflectance",
            "Trigger height vs background reflectance (no point: never fires)".into(),
            "background reflectance ρ",
            vec![Series {
                name: "fires coming down at".into(),
                points: (t.vs_reflectance.iter())
                    .map(|r| (r.reflectance, r.trigger_height_mm))
                    .collect(),
            }],
        ),
        figure(
            "trigger-height-vs-tilt",
            format!("Trigger height vs sensor tilt, ρ = {background}"),
            "tilt (deg)",
            vec![
                tilt("about the baseline", |r| r.about_baseline_mm),
                tilt("across the baseline", |r| r.across_baseline_mm),
            ],
        ),
    ];
    Rendered { text, csv, figures }
}

fn scan(s: &ScanStudy) -> Rendered {
    let mut csv = String::from("distance_mm,x_mm,y_mm,flux_w,signal_v,fired\n");
    let mut text = format!("sensor scan over artwork at {} mm ({} ρ = {}, {} ρ = {}); baseline along the path\n\n  distance (mm)        x (mm)        y (mm)     flux (nW)  fired\n", s.height_mm, s.ink, s.ink_reflectance, s.paper, s.paper_reflectance);
    for p in &s.points {
        let (d, x, y, f) = (p.distance_mm, p.x_mm, p.y_mm, p.flux_w);
        csv.push_str(&format!("{d},{x},{y},{f},{},{}\n", p.signal_v, p.fired));
        text.push_str(&format!(
            "  {d:>13.3} {x:>13.3} {y:>13.3} {:>13.2}  {}\n",
            f * 1e9,
            yes(p.fired)
        ));
    }
    let fig = signal_figure(
        "sensor-scan",
        format!("Scan over artwork at {} mm", s.height_mm),
        "distance along the path (mm)",
        s.points
            .iter()
            .map(|p| (p.distance_mm, Some(p.signal_v)))
            .collect(),
        (s.v_on, s.v_off),
    );
    Rendered {
        text,
        csv,
        figures: vec![fig],
    }
}
