//! `coincide calibrate`: the scans of `coincide_run::calibrate`, their plan printed
//! first, the fit and the calibration file.

use std::io::Write;
use std::path::PathBuf;

use clap::Args;
use coincide_run::calibrate::{Calibration, Line, Plan};
use coincide_run::{RigKind, RunOptions};

use crate::init::InitArgs;
use crate::output::{write_json, Ui};
use crate::{CliError, Format, SimArgs};

pub const LONG_ABOUT: &str = "\
Measure on the target what the sensor's model cannot know, and write it as a calibration \
file for `init`, `study` and `emulate` (--compensation FILE).

It runs an initialization first (which locates the target to about a millimetre), then \
scans line A with the waist and line B with the elbow, half-step by half-step, reading the \
analog signal, at face heights around the trigger height and up to 17 mm above it, with \
the sensor package at roll 0° and at 180°. The mean of the two rolls' half-level crossings \
is where W is over each line, whatever the optics and the print; line B's crossings at \
many heights give the arm's absolute pose by least squares (hence every face height), and \
the bit's switches relative to the lines give the edge model the engine uses. The plan and \
its motion time are printed before anything moves.

Needs the analog signal and the wrist roll: --rig sim (the physical sensor; --true-sensor, \
--true-inks and --mount-offset make the simulated robot differ from the configured model), \
or --rig live --port PATH --sensor-port PATH. Exit 0: written; 1: the rig failed; 2: bad \
input, or the measurements refused (a fit that does not converge, a residual beyond the \
noise, a wrist that does not roll as commanded).";

#[derive(Debug, Args)]
pub struct CalibrateArgs {
    /// Which rig: sim (the stepped arm with the physical sensor) or live.
    #[arg(long, value_enum, default_value = "sim")]
    pub rig: RigKind,
    /// Where to write the calibration file (TOML; never overwritten).
    #[arg(long, value_name = "FILE.toml")]
    pub out: PathBuf,
    /// Start pose estimate (deg), as for `init`.
    #[arg(long, value_name = "waist=DEG,shoulder=DEG,elbow=DEG")]
    pub start: Option<String>,
    /// With --rig sim: where the simulated arm really starts, as for `init`.
    #[arg(long, value_name = "waist=DEG,shoulder=DEG,elbow=DEG")]
    pub true_start: Option<String>,
    #[command(flatten)]
    pub sim: SimArgs,
    /// With --rig live: the TeachMover's serial port.
    #[arg(long, value_name = "PATH")]
    pub port: Option<String>,
    /// With --rig live: the sensor board's serial port (the analog signal; required).
    #[arg(long, value_name = "PATH")]
    pub sensor_port: Option<String>,
    /// With --rig live: the link's settings (TOML), as for `init`.
    #[arg(long, value_name = "FILE")]
    pub live_settings: Option<PathBuf>,
    /// Output format of the report on standard output.
    #[arg(long, value_enum, default_value = "text")]
    pub format: Format,
}

pub fn run(
    args: &CalibrateArgs,
    ui: Ui,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<(), CliError> {
    if args.format == Format::Csv {
        return Err(CliError::bad_input(
            "--format csv is not available for calibrate; use text or json",
        ));
    }
    if args.rig == RigKind::Analytic {
        return Err(CliError::bad_input(
            "calibrate needs the analog signal and the wrist roll: --rig sim, or --rig live with --sensor-port",
        ));
    }
    if args.rig == RigKind::Live && args.sensor_port.is_none() {
        return Err(CliError::bad_input(
            "calibrate --rig live reads the analog signal: add --sensor-port PATH (the sensor board; see the README)",
        ));
    }
    crate::output::check_output_file(&args.out)?;
    let init = InitArgs {
        rig: args.rig,
        start: args.start.clone(),
        true_start: args.true_start.clone(),
        misplace_e: 0.0,
        sim: args.sim.clone(),
        port: args.port.clone(),
        sensor_port: args.sensor_port.clone(),
        live_settings: args.live_settings.clone(),
        record: None,
        format: args.format,
    };
    let spec = init.spec()?;
    let options = RunOptions {
        record: None,
        verbose: ui.verbose,
        stop: (spec.rig == RigKind::Live).then(crate::stop_flag),
    };
    let shared = crate::output::Shared::new(err);
    let mut on_plan = |plan: &Plan| {
        let _ = write!(&shared, "{}", PlanText(plan));
    };
    let sensor_text = args.sim.sensor_text();
    let cal = coincide_run::calibrate::calibrate(
        &spec,
        &sensor_text,
        &options,
        &mut &shared,
        &mut on_plan,
    )?;
    cal.file.write(&args.out)?;
    match args.format {
        Format::Json => write_json(out, &cal)?,
        Format::Text | Format::Csv => {
            write!(out, "{}", CalibrationText(&cal)).map_err(CliError::io("standard output"))?;
            writeln!(out, "written      {}", args.out.display())
                .map_err(CliError::io("standard output"))?;
        }
    }
    Ok(())
}

struct PlanText<'a>(&'a Plan);

impl std::fmt::Display for PlanText<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let p = self.0;
        let count = |line: Line| p.scans.iter().filter(|s| s.line == line).count();
        writeln!(f, "calibration plan (before anything moves):")?;
        writeln!(
            f,
            "  1. an initialization, and at the end the way back to the start: about {} half-steps",
            p.init_half_steps
        )?;
        writeln!(
            f,
            "  2. {} scans of line A (the waist) and {} of line B (the elbow), at roll 0° and 180°, face heights {}",
            count(Line::A),
            count(Line::B),
            heights(p)
        )?;
        writeln!(
            f,
            "  motion: about {} half-steps, {} readings of the signal; {:.0} s at {} half-steps/s (the link's time per reading comes on top)",
            p.init_half_steps + p.scan_half_steps,
            p.readings,
            p.motion_s,
            p.half_steps_per_s
        )
    }
}

fn heights(p: &Plan) -> String {
    let mut h: Vec<f64> = p.scans.iter().map(|s| s.face_mm).collect();
    h.sort_by(f64::total_cmp);
    h.dedup_by(|a, b| (*a - *b).abs() < 1e-6);
    let v: Vec<String> = h.iter().map(|x| format!("{x:.1}")).collect();
    format!("{} mm", v.join(", "))
}

struct CalibrationText<'a>(&'a Calibration);

impl std::fmt::Display for CalibrationText<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let c = self.0;
        let m = &c.file.edge_model;
        writeln!(
            f,
            "moved        {} half-steps and {} readings of the signal in the scans, {} half-steps in the initialization ({:.0} s of motion at {} half-steps/s; planned {:.0} s)",
            c.half_steps_moved,
            c.readings,
            c.init_half_steps_moved,
            (c.half_steps_moved + c.init_half_steps_moved) as f64 / c.plan.half_steps_per_s,
            c.plan.half_steps_per_s,
            c.plan.motion_s
        )?;
        writeln!(
            f,
            "measured     face height   W from the line at the release   rolls' half-difference"
        )?;
        for p in &c.points {
            writeln!(
                f,
                "  line {:?}     {:8.3} mm   {:+12.4} mm {:<16} {:+10.4} mm",
                p.line,
                p.face_mm,
                p.release_mm,
                match p.line {
                    Line::A => "short of it",
                    Line::B => "outside it",
                },
                p.half_difference_mm
            )?;
        }
        writeln!(
            f,
            "fit          {} residuals, RMS {:.2} µm (refused beyond {:.1} µm; the signal's noise {:.3} mV RMS explains {:.2} µm), {} iterations",
            c.fit.residuals.len(),
            c.residual_rms_um,
            c.residual_limit_um,
            1000.0 * c.noise_v,
            c.noise_um,
            c.fit.iterations
        )?;
        for p in &c.fit.parameters {
            let status = match p.status {
                coincide_fit::Status::Fitted => String::new(),
                coincide_fit::Status::AtBound => " (on its bound)".into(),
                coincide_fit::Status::Held => " (held)".into(),
                coincide_fit::Status::Undetermined => {
                    " (undetermined by the scans: held at 0)".into()
                }
            };
            match p.std_error {
                Some(se) if p.status == coincide_fit::Status::Fitted => {
                    writeln!(f, "  {:<30} {:+12.3} ± {:.3}{status}", p.name, p.value, se)?
                }
                _ => writeln!(f, "  {:<30} {:+12.3}{status}", p.name, p.value)?,
            }
        }
        if !c.fit.undetermined.is_empty() {
            writeln!(
                f,
                "undetermined {} (the two rolls give the mount offset plus the footprint's asymmetry along the baseline, not each)",
                c.fit.undetermined.join(", ")
            )?;
        }
        writeln!(
            f,
            "fires at     the trigger height {:+.4} mm, as the configured model says: set the threshold over this paper at the trigger height (the README's setup); the scans give no model-free absolute height",
            c.trigger_height_offset_mm
        )?;
        writeln!(
            f,
            "ink/paper    {:.4} (the signal over the ink over the signal over the paper at the same height)",
            c.ink_to_paper
        )?;
        writeln!(
            f,
            "edge model   face height   line A (mm short)   line B (mm outside)"
        )?;
        for i in 0..m.face_heights_mm.len() {
            writeln!(
                f,
                "             {:8.3} mm   {:+14.4}   {:+16.4}",
                m.face_heights_mm[i], m.line_a_mm[i], m.line_b_mm[i]
            )?;
        }
        Ok(())
    }
}
