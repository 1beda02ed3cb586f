//! `coincide sensor`: the physical sensor's configuration and studies.

use std::io::Write;
use std::path::PathBuf;

use clap::{Args, Subcommand};
use coincide_plot::{Figure, Series};
use coincide_render::{FluxBackend, PreparedScene, RenderError, Scene};
use coincide_run::Backend;
use coincide_sensor::{EdgeSurface, Sensor, SensorConfig, SensorPose};
use serde_json::json;

use crate::output::{write_outputs, Progress, Ui};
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
    #[arg(
        long,
        value_name = "R",
        default_value_t = 0.5,
        allow_negative_numbers = true
    )]
    pub surface: f64,
    /// Start of the path, world X,Y (mm).
    #[arg(
        long,
        value_name = "X,Y",
        default_value = "170,-12",
        allow_hyphen_values = true
    )]
    pub from: String,
    /// End of the path, world X,Y (mm).
    #[arg(
        long,
        value_name = "X,Y",
        default_value = "130,-12",
        allow_hyphen_values = true
    )]
    pub to: String,
    /// Distance between samples along the path (mm).
    #[arg(
        long,
        value_name = "MM",
        default_value_t = 0.5,
        allow_negative_numbers = true
    )]
    pub step: f64,
    /// Face height above the surface (mm).
    #[arg(
        long,
        value_name = "MM",
        default_value_t = 7.0,
        allow_negative_numbers = true
    )]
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

#[derive(Debug, serde::Deserialize)]
struct Placement {
    top_left_mm: [f64; 2],
    dpi: f64,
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

/// Opens the flux backend (its notes on stderr).
fn open(b: Backend, ui: Ui, err: &mut dyn Write) -> Result<FluxBackend, CliError> {
    Ok(coincide_run::open_backend(b, ui.verbose, err)?)
}

/// The backend as JSON output records it.
fn backend_json(b: &FluxBackend) -> serde_json::Value {
    serde_json::to_value(coincide_run::BackendReport::of(b)).unwrap_or_default()
}

/// A renderer error as the command reports it: artwork it cannot take is bad input.
fn render_error(e: RenderError) -> CliError {
    coincide_run::Error::Render(e).into()
}

#[derive(Debug, Args)]
pub struct CurveArgs {
    /// Diffuse infrared reflectance of the uniform surface, in [0, 1].
    #[arg(
        long,
        value_name = "R",
        default_value_t = 0.85,
        allow_negative_numbers = true
    )]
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
    #[arg(
        long,
        value_name = "MM",
        default_value_t = 7.0,
        allow_negative_numbers = true
    )]
    pub height: f64,
    /// Reflectance of the dark side, in [0, 1].
    #[arg(
        long,
        value_name = "R",
        default_value_t = 0.05,
        allow_negative_numbers = true
    )]
    pub dark: f64,
    /// Reflectance of the light side, in [0, 1].
    #[arg(
        long,
        value_name = "R",
        default_value_t = 0.85,
        allow_negative_numbers = true
    )]
    pub light: f64,
    /// Package-centre positions along the emitter-to-receiver baseline (mm, dark side
    /// negative), FROM:TO:STEP.
    #[arg(
        long,
        value_name = "FROM:TO:STEP",
        default_value = "-8:8:0.2",
        allow_hyphen_values = true
    )]
    pub positions: String,
    /// Angle of the edge from perpendicular to the baseline (deg).
    #[arg(
        long,
        value_name = "DEG",
        default_value_t = 0.0,
        allow_negative_numbers = true
    )]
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

fn reflectance(option: &str, v: f64) -> Result<f64, CliError> {
    coincide_artwork::check_reflectance(option, v).map_err(CliError::bad_input)?;
    Ok(v)
}

fn load(file: &SensorFile) -> Result<Sensor, CliError> {
    let config = match &file.sensor {
        Some(p) => SensorConfig::from_toml_file(p)?,
        None => SensorConfig::default(),
    };
    Sensor::new(config).map_err(CliError::bad_input)
}

/// A signal-vs-something plot with the trigger thresholds drawn in.
fn signal_figure(
    id: &'static str,
    title: String,
    x_label: &'static str,
    points: Vec<(f64, Option<f64>)>,
    s: &Sensor,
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
            (format!("V_on = {:.3} V", s.v_on()), s.v_on()),
            (format!("V_off = {:.3} V", s.v_off()), s.v_off()),
        ],
        caption: String::new(),
    }
}

/// What a study produced, in every format.
struct StudyOutput<'a> {
    stem: &'a str,
    text: String,
    csv: String,
    json: serde_json::Value,
    figures: Vec<Figure>,
}

fn emit(
    study: &StudyArgs,
    out: &mut dyn Write,
    err: &mut dyn Write,
    o: StudyOutput,
) -> Result<(), CliError> {
    let body = match study.format {
        Format::Text => o.text.clone(),
        Format::Csv => o.csv.clone(),
        Format::Json => format!(
            "{}\n",
            serde_json::to_string_pretty(&o.json).unwrap_or_default()
        ),
    };
    out.write_all(body.as_bytes())
        .map_err(CliError::io("standard output"))?;
    if let Some(dir) = &study.out {
        for p in write_outputs(dir, o.stem, &o.figures, &o.csv, &o.json)? {
            writeln!(err, "wrote {}", p.display()).map_err(CliError::io("standard error"))?;
        }
    }
    Ok(())
}

/// The flux at every pose on the backend, in blocks so that progress can be shown.
fn fluxes(
    b: &mut FluxBackend,
    s: &Sensor,
    poses: &[SensorPose],
    scene: &PreparedScene,
    progress: &Progress,
) -> Result<Vec<f64>, CliError> {
    let block = if b.name() == "gpu" { 4096 } else { 32 };
    let mut out = Vec::with_capacity(poses.len());
    for chunk in poses.chunks(block) {
        out.extend(b.flux(s.config(), scene, chunk).map_err(render_error)?);
        progress.set(out.len() as u64, poses.len() as u64);
    }
    Ok(out)
}

pub fn run(
    cmd: &SensorCommand,
    ui: Ui,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<(), CliError> {
    match cmd {
        SensorCommand::Config(f) => {
            let s = load(f)?;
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
        SensorCommand::Curve(a) => curve(a, ui, out, err),
        SensorCommand::Edge(a) => edge(a, ui, out, err),
        SensorCommand::TriggerHeight(a) => trigger_height(a, ui, out, err),
        SensorCommand::Scan(a) => scan(a, ui, out, err),
    }
}

fn curve(a: &CurveArgs, ui: Ui, out: &mut dyn Write, err: &mut dyn Write) -> Result<(), CliError> {
    let rho = reflectance("--reflectance", a.reflectance)?;
    let heights = parse_range("--heights", &a.heights)?;
    if heights[0] <= 0.0 {
        return Err(CliError::bad_input(format!(
            "--heights {}: heights must be > 0 mm",
            a.heights
        )));
    }
    let s = load(&a.study.file)?;
    let mut b = open(a.study.backend, ui, err)?;
    let scene = b.prepare(Scene::Uniform(rho)).map_err(render_error)?;
    let poses: Vec<SensorPose> = heights.iter().map(|h| SensorPose::at_height(*h)).collect();
    let flux = fluxes(&mut b, &s, &poses, &scene, &ui.progress("sensor curve"))?;
    // The trigger state coming down from above, as in step 1.
    let mut trig = s.trigger();
    let mut fired = vec![false; heights.len()];
    for i in (0..heights.len()).rev() {
        fired[i] = trig.update(s.signal_v(flux[i]));
    }
    let width = b.batch_width();
    let window = s
        .window_over(&SensorPose::at_height(0.0), width, |p| {
            b.flux(s.config(), &scene, p)
        })
        .map_err(render_error)?;
    let points: Vec<_> = heights
        .iter()
        .zip(&flux)
        .zip(&fired)
        .map(|((h, f), b)| json!({"height_mm": h, "flux_w": f, "signal_v": s.signal_v(*f), "fired": b}))
        .collect();
    let j = json!({"reflectance": rho, "v_on": s.v_on(), "v_off": s.v_off(), "points": points,
                   "window_mm": window.map(|(n, f)| vec![n, f]), "sensor": s.config(),
                   "backend": backend_json(&b)});
    let mut csv = String::from("height_mm,flux_w,signal_v,fired\n");
    let mut text = format!("sensor curve over a uniform surface, ρ = {rho}; V_on = {:.4} V, V_off = {:.4} V (fired: coming down from above; noiseless signal; {} backend)\n\n  height (mm)     flux (nW)   signal (V)  fired\n", s.v_on(), s.v_off(), b.name());
    for ((h, f), b) in heights.iter().zip(&flux).zip(&fired) {
        csv.push_str(&format!("{h},{f},{},{b}\n", s.signal_v(*f)));
        text.push_str(&format!(
            "  {h:>11.3} {:>13.2} {:>12.5}  {}\n",
            f * 1e9,
            s.signal_v(*f),
            if *b { "yes" } else { "no" }
        ));
    }
    text.push_str(&match window {
        Some((n, f)) => format!("\ndetection window: {n:.3} mm to {f:.3} mm (the sensor fires at {f:.3} mm coming down; below {n:.3} mm this surface reads dark)\n"),
        None => "\ndetection window: none (this surface never fires the sensor)\n".to_string(),
    });
    let fig = signal_figure(
        "sensor-curve",
        format!("Sensor signal vs height, uniform ρ = {rho}"),
        "sensor face height (mm)",
        heights
            .iter()
            .zip(&flux)
            .map(|(h, f)| (*h, Some(s.signal_v(*f))))
            .collect(),
        &s,
    );
    emit(
        &a.study,
        out,
        err,
        StudyOutput {
            stem: "sensor-curve",
            text,
            csv,
            json: j,
            figures: vec![fig],
        },
    )
}

fn edge(a: &EdgeArgs, ui: Ui, out: &mut dyn Write, err: &mut dyn Write) -> Result<(), CliError> {
    let dark = reflectance("--dark", a.dark)?;
    let light = reflectance("--light", a.light)?;
    if !(a.height.is_finite() && a.height > 0.0) {
        return Err(CliError::bad_input(format!(
            "--height = {}: must be a finite height > 0 mm",
            a.height
        )));
    }
    if !(a.edge_angle.is_finite() && a.edge_angle.abs() < 90.0) {
        return Err(CliError::bad_input(format!(
            "--edge-angle = {}: must lie in (-90, 90) degrees",
            a.edge_angle
        )));
    }
    let positions = parse_range("--positions", &a.positions)?;
    let s = load(&a.study.file)?;
    let surface = EdgeSurface {
        point: [0.0, 0.0],
        normal_deg: a.edge_angle,
        dark,
        light,
    };
    let pose = |p: f64| SensorPose {
        xy_mm: [p, 0.0],
        height_mm: a.height,
        baseline_rad: 0.0,
    };
    let mut b = open(a.study.backend, ui, err)?;
    let scene = b.prepare(Scene::Edge(surface)).map_err(render_error)?;
    let poses: Vec<SensorPose> = positions.iter().map(|p| pose(*p)).collect();
    let flux = fluxes(&mut b, &s, &poses, &scene, &ui.progress("sensor edge"))?;
    let (mut rising, mut falling) = (vec![false; positions.len()], vec![false; positions.len()]);
    let mut t = s.trigger();
    for i in 0..positions.len() {
        rising[i] = t.update(s.signal_v(flux[i]));
    }
    let mut t = s.trigger();
    t.fired = rising.last().copied().unwrap_or(false);
    for i in (0..positions.len()).rev() {
        falling[i] = t.update(s.signal_v(flux[i]));
    }
    // Switch points, refined by bisection between the grid positions that bracket them.
    let mut refine = |i: usize, threshold: f64| -> Result<f64, CliError> {
        let (mut lo, mut hi) = (positions[i - 1], positions[i]);
        let mut above = |p: f64| -> Result<bool, CliError> {
            let f = b
                .flux(s.config(), &scene, &[pose(p)])
                .map_err(render_error)?;
            Ok(f.first().is_some_and(|f| s.signal_v(*f) >= threshold))
        };
        let lo_above = above(lo)?;
        for _ in 0..30 {
            let mid = 0.5 * (lo + hi);
            if above(mid)? == lo_above {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        Ok(0.5 * (lo + hi))
    };
    let on = (1..positions.len())
        .find(|&i| rising[i] && !rising[i - 1])
        .map(|i| refine(i, s.v_on()))
        .transpose()?;
    let off = (1..positions.len())
        .rev()
        .find(|&i| falling[i] && !falling[i - 1])
        .map(|i| refine(i, s.v_off()))
        .transpose()?;
    let points: Vec<_> = positions
        .iter()
        .zip(&flux)
        .zip(rising.iter().zip(&falling))
        .map(|((p, f), (r, d))| json!({"position_mm": p, "flux_w": f, "fired": r, "fired_light_to_dark": d}))
        .collect();
    let j = json!({"height_mm": a.height, "dark": dark, "light": light, "edge_angle_deg": a.edge_angle,
                   "v_on": s.v_on(), "v_off": s.v_off(), "points": points,
                   "switch_mm": {"dark_to_light": on, "light_to_dark": off}, "sensor": s.config(),
                   "backend": backend_json(&b)});
    let mut csv = String::from("position_mm,flux_w,signal_v,fired,fired_light_to_dark\n");
    let mut text = format!(
        "sensor edge at height {} mm, dark ρ = {dark}, light ρ = {light}, edge {}° from perpendicular to the baseline\n\
         positions along the baseline, dark side negative; fired: travelling dark to light; noiseless signal\n\n  position (mm)     flux (nW)  fired  fired (light to dark)\n",
        a.height, a.edge_angle
    );
    for (((p, f), r), d) in positions.iter().zip(&flux).zip(&rising).zip(&falling) {
        csv.push_str(&format!("{p},{f},{},{r},{d}\n", s.signal_v(*f)));
        text.push_str(&format!(
            "  {p:>13.3} {:>13.2}  {:<5}  {}\n",
            f * 1e9,
            if *r { "yes" } else { "no" },
            if *d { "yes" } else { "no" }
        ));
    }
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
        format!("Edge response at {} mm, ρ {dark} / {light}", a.height),
        "position along the baseline (mm, dark side negative)",
        positions
            .iter()
            .zip(&flux)
            .map(|(p, f)| (*p, Some(s.signal_v(*f))))
            .collect(),
        &s,
    );
    emit(
        &a.study,
        out,
        err,
        StudyOutput {
            stem: "sensor-edge",
            text,
            csv,
            json: j,
            figures: vec![fig],
        },
    )
}

fn trigger_height(
    a: &StudyArgs,
    ui: Ui,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<(), CliError> {
    let s = load(&a.file)?;
    let rhos: Vec<f64> = (1..=19).map(|i| f64::from(i) / 20.0).collect();
    let tilts: Vec<f64> = (0..=20).map(f64::from).collect();
    // 61 searches, each a few batches on the backend.
    let background = s.config().calibration.background_reflectance;
    let mut jobs: Vec<(Option<usize>, f64)> = rhos.iter().map(|r| (None, *r)).collect();
    for axis in 0..2 {
        jobs.extend(tilts.iter().map(|t| (Some(axis), *t)));
    }
    let mut b = open(a.backend, ui, err)?;
    let width = b.batch_width();
    let progress = ui.progress("sensor trigger-height");
    let mut results: Vec<Option<f64>> = Vec::with_capacity(jobs.len());
    for (i, (axis, x)) in jobs.iter().enumerate() {
        let (sensor, rho) = match axis {
            None => (s.clone(), *x),
            Some(axis) => {
                let mut c = s.config().clone();
                c.optics.tilt_deg[*axis] = *x;
                // The same thresholds: the sensor was calibrated untilted.
                c.electronics.v_on = Some(s.v_on());
                c.electronics.v_off = Some(s.v_off());
                (Sensor::new(c).map_err(CliError::bad_input)?, background)
            }
        };
        let scene = b.prepare(Scene::Uniform(rho)).map_err(render_error)?;
        let h = sensor
            .trigger_height_over(&SensorPose::at_height(0.0), width, |p| {
                b.flux(sensor.config(), &scene, p)
            })
            .map_err(render_error)?;
        results.push(h);
        progress.set(i as u64 + 1, jobs.len() as u64);
    }
    let by_rho = results[..rhos.len()].to_vec();
    let by_tilt = [
        results[rhos.len()..rhos.len() + tilts.len()].to_vec(),
        results[rhos.len() + tilts.len()..].to_vec(),
    ];
    let j = json!({
        "calibration": s.config().calibration,
        "backend": backend_json(&b),
        "vs_reflectance": rhos.iter().zip(&by_rho).map(|(r, h)| json!({"reflectance": r, "trigger_height_mm": h})).collect::<Vec<_>>(),
        "vs_tilt": tilts.iter().enumerate().map(|(i, t)| json!({"tilt_deg": t, "about_baseline_mm": by_tilt[0][i], "across_baseline_mm": by_tilt[1][i]})).collect::<Vec<_>>(),
    });
    let cell = |h: &Option<f64>| h.map_or(String::new(), |v| format!("{v}"));
    let mut csv = String::from("study,x,trigger_height_mm,trigger_height_across_mm\n");
    let show = |h: &Option<f64>| h.map_or("never fires".to_string(), |v| format!("{v:.3}"));
    let mut text = format!(
        "trigger height (mm) of the sensor calibrated to fire at {} mm over ρ = {background}\n\n  background ρ   trigger height (mm)\n",
        s.config().calibration.trigger_height_mm
    );
    for (r, h) in rhos.iter().zip(&by_rho) {
        csv.push_str(&format!("reflectance,{r},{},\n", cell(h)));
        text.push_str(&format!("  {r:>12.2}   {}\n", show(h)));
    }
    text.push_str(&format!(
        "\n  tilt (deg)   about the baseline   across the baseline   (over ρ = {background})\n"
    ));
    for (i, t) in tilts.iter().enumerate() {
        csv.push_str(&format!(
            "tilt,{t},{},{}\n",
            cell(&by_tilt[0][i]),
            cell(&by_tilt[1][i])
        ));
        text.push_str(&format!(
            "  {t:>10.1}   {:>18}   {:>19}\n",
            show(&by_tilt[0][i]),
            show(&by_tilt[1][i])
        ));
    }
    let figs = [
        Figure {
            id: "trigger-height-vs-reflectance",
            title: "Trigger height vs background reflectance (no point: never fires)".into(),
            x_label: "background reflectance ρ",
            y_label: "trigger height (mm)",
            series: vec![Series {
                name: "fires coming down at".into(),
                points: rhos.iter().zip(&by_rho).map(|(r, h)| (*r, *h)).collect(),
            }],
            reference_lines: vec![(
                "calibrated height".into(),
                s.config().calibration.trigger_height_mm,
            )],
            caption: String::new(),
        },
        Figure {
            id: "trigger-height-vs-tilt",
            title: format!("Trigger height vs sensor tilt, ρ = {background}"),
            x_label: "tilt (deg)",
            y_label: "trigger height (mm)",
            series: vec![
                Series {
                    name: "about the baseline".into(),
                    points: tilts
                        .iter()
                        .zip(&by_tilt[0])
                        .map(|(t, h)| (*t, *h))
                        .collect(),
                },
                Series {
                    name: "across the baseline".into(),
                    points: tilts
                        .iter()
                        .zip(&by_tilt[1])
                        .map(|(t, h)| (*t, *h))
                        .collect(),
                },
            ],
            reference_lines: vec![(
                "calibrated height".into(),
                s.config().calibration.trigger_height_mm,
            )],
            caption: String::new(),
        },
    ];
    emit(
        a,
        out,
        err,
        StudyOutput {
            stem: "trigger-height",
            text,
            csv,
            json: j,
            figures: figs.to_vec(),
        },
    )
}

fn scan(a: &ScanArgs, ui: Ui, out: &mut dyn Write, err: &mut dyn Write) -> Result<(), CliError> {
    use coincide_artwork::{ArtworkSurface, Inks, Raster};
    let inks = match &a.inks {
        Some(p) => Inks::with_file(p).map_err(CliError::bad_input)?,
        None => Inks::default(),
    };
    let ink = inks
        .get(&a.ink)
        .map_err(|e| CliError::bad_input(format!("--ink: {e}")))?;
    let paper = inks
        .get(&a.paper)
        .map_err(|e| CliError::bad_input(format!("--paper: {e}")))?;
    let surface_rho = reflectance("--surface", a.surface)?;
    let (from, to) = (parse_xy("--from", &a.from)?, parse_xy("--to", &a.to)?);
    if !(a.step.is_finite() && a.step > 0.0 && a.height.is_finite() && a.height > 0.0) {
        return Err(CliError::bad_input(format!(
            "--step = {}, --height = {}: both must be finite and > 0 mm",
            a.step, a.height
        )));
    }
    let raster = match &a.artwork {
        Some(png) => {
            let placement_path = a
                .placement
                .clone()
                .unwrap_or_else(|| png.with_extension("placement.toml"));
            let p: Placement =
                coincide_arm::ConfigError::load_toml(&placement_path, "artwork placement")
                    .map_err(|e| {
                        CliError::bad_input(format!(
                    "{e} (write one with `coincide target render`, or name it with --placement)"
                ))
                    })?;
            Raster::read_png(png, p.top_left_mm, p.dpi).map_err(CliError::bad_input)?
        }
        None => coincide_artwork::render(&coincide_target::TargetDescriptor::teachmover_t(), 300.0)
            .map_err(CliError::failed)?,
    };
    let art = ArtworkSurface::new(raster, ink, paper, surface_rho).map_err(CliError::bad_input)?;
    let s = load(&a.study.file)?;
    let length = (to[0] - from[0]).hypot(to[1] - from[1]);
    let n = (length / a.step).floor() as usize + 1;
    if n > 100_000 {
        return Err(CliError::bad_input(format!(
            "--step {}: {n} samples is more than 100,000",
            a.step
        )));
    }
    let dir = [
        (to[0] - from[0]) / length.max(1e-12),
        (to[1] - from[1]) / length.max(1e-12),
    ];
    let baseline = dir[1].atan2(dir[0]);
    let points: Vec<(f64, [f64; 2])> = (0..n)
        .map(|i| {
            let d = a.step * i as f64;
            (d, [from[0] + d * dir[0], from[1] + d * dir[1]])
        })
        .collect();
    let poses: Vec<SensorPose> = points
        .iter()
        .map(|(_, xy)| SensorPose {
            xy_mm: *xy,
            height_mm: a.height,
            baseline_rad: baseline,
        })
        .collect();
    let mut b = open(a.study.backend, ui, err)?;
    let art = std::sync::Arc::new(art);
    let scene = b
        .prepare(Scene::Artwork(art.clone()))
        .map_err(render_error)?;
    let flux = fluxes(&mut b, &s, &poses, &scene, &ui.progress("sensor scan"))?;
    let mut trig = s.trigger();
    let rows: Vec<(f64, [f64; 2], f64, bool)> = points
        .iter()
        .zip(&flux)
        .map(|((d, xy), f)| (*d, *xy, *f, trig.update(s.signal_v(*f))))
        .collect();
    let j = json!({"height_mm": a.height, "ink": a.ink, "ink_reflectance": ink, "paper": a.paper, "paper_reflectance": paper, "backend": backend_json(&b),
                   "points": rows.iter().map(|(d, xy, f, b)| json!({"distance_mm": d, "x_mm": xy[0], "y_mm": xy[1], "flux_w": f, "signal_v": s.signal_v(*f), "fired": b})).collect::<Vec<_>>()});
    let mut csv = String::from("distance_mm,x_mm,y_mm,flux_w,signal_v,fired\n");
    let mut text = format!("sensor scan over artwork at {} mm ({} ρ = {ink}, {} ρ = {paper}); baseline along the path\n\n  distance (mm)        x (mm)        y (mm)     flux (nW)  fired\n", a.height, a.ink, a.paper);
    for (d, xy, f, b) in &rows {
        csv.push_str(&format!(
            "{d},{},{},{f},{},{b}\n",
            xy[0],
            xy[1],
            s.signal_v(*f)
        ));
        text.push_str(&format!(
            "  {d:>13.3} {:>13.3} {:>13.3} {:>13.2}  {}\n",
            xy[0],
            xy[1],
            f * 1e9,
            if *b { "yes" } else { "no" }
        ));
    }
    let fig = signal_figure(
        "sensor-scan",
        format!("Scan over artwork at {} mm", a.height),
        "distance along the path (mm)",
        rows.iter()
            .map(|(d, _, f, _)| (*d, Some(s.signal_v(*f))))
            .collect(),
        &s,
    );
    emit(
        &a.study,
        out,
        err,
        StudyOutput {
            stem: "sensor-scan",
            text,
            csv,
            json: j,
            figures: vec![fig],
        },
    )
}
