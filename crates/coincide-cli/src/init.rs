//! `coincide init`: the procedure against a rig.

use std::io::Write;
use std::path::PathBuf;

use clap::Args;
use coincide_engine::Event;
use coincide_run::{execute, FailureReport, RigKind, RunOptions, RunSpec, RunText};

use crate::output::{write_json, Ui};
use crate::{parse_start, CliError, Format, SimArgs};

#[derive(Debug, Args)]
pub struct InitArgs {
    /// Which rig answers the engine's requests.
    #[arg(long, value_enum, default_value = "analytic")]
    pub rig: RigKind,
    /// Start pose estimate in degrees, any of waist=DEG,shoulder=DEG,elbow=DEG; omitted
    /// joints keep the default start (waist -8, shoulder 38, elbow 277: the sensor about
    /// 20 mm above white paper, beyond line B, on the free side of line A). With --rig
    /// live and no --start: somewhere in the default start region (see the README), the
    /// engine uncertain by its extent.
    #[arg(long, value_name = "waist=DEG,shoulder=DEG,elbow=DEG")]
    pub start: Option<String>,
    /// With --rig sim or analytic: where the simulated arm really starts (deg, any of
    /// waist=,shoulder=,elbow=; omitted joints keep the --start estimate's). The engine
    /// is told only --start; the truth scores the run.
    #[arg(long, value_name = "waist=DEG,shoulder=DEG,elbow=DEG")]
    pub true_start: Option<String>,
    /// Simulate a target misplaced by this offset of line A from the waist axis (mm):
    /// the rig's target has it, the engine still assumes the descriptor's e.
    #[arg(
        long,
        value_name = "MM",
        default_value_t = 0.0,
        allow_negative_numbers = true
    )]
    pub misplace_e: f64,
    #[command(flatten)]
    pub sim: SimArgs,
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
    pub live_settings: Option<PathBuf>,
    /// Record the run to this HDF5 file (schema: docs/recording-schema.md): the
    /// configuration, every request and observation, the result. Never overwrites a file.
    #[arg(long, value_name = "FILE.h5")]
    pub record: Option<PathBuf>,
    /// Output format.
    #[arg(long, value_enum, default_value = "text")]
    pub format: Format,
}

impl InitArgs {
    /// The run these options describe.
    pub fn spec(&self) -> Result<RunSpec, CliError> {
        let start = parse_start("--start", self.start.as_deref())?;
        let options = coincide_run::InitOptions {
            rig: self.rig,
            start_deg: self.start.is_some().then_some(start),
            true_start_deg: match &self.true_start {
                Some(t) => Some(crate::parse_start_over("--true-start", start, t)?),
                None => None,
            },
            misplace_e_mm: self.misplace_e,
            sim: self.sim.options()?,
            port: self.port.clone(),
            sensor_port: self.sensor_port.clone(),
            live_settings: self.live_settings.clone(),
        };
        Ok(options.spec()?)
    }
}

pub fn run(
    args: &InitArgs,
    ui: Ui,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<(), CliError> {
    if args.format == Format::Csv {
        return Err(CliError::bad_input(
            "--format csv is not available for init; use text or json",
        ));
    }
    let spec = args.spec()?;
    if let Some(path) = &args.record {
        crate::output::check_output_file(path)?;
    }
    let options = RunOptions {
        record: args.record.as_deref(),
        verbose: ui.verbose,
        stop: (spec.rig == RigKind::Live).then(crate::stop_flag),
    };
    let arm = spec.settings.arm.clone();
    let err = crate::output::Shared::new(err);
    let mut on_event = |ev: &Event| {
        if ui.verbose {
            let face = ev.truth.map_or(f64::NAN, |t| arm.sensor_face(&t).height_mm);
            let _ = writeln!(
                &err,
                "[{:3}] {:<58} fired={:<5} sensor {:8.3} mm  {}",
                ev.index,
                ev.phase.to_string(),
                ev.observation.fired,
                face,
                ev.request
            );
        }
    };
    let result = execute(&spec, &options, &mut &err, &mut on_event);
    match result {
        Ok(report) => {
            match args.format {
                Format::Json => write_json(out, &report)?,
                Format::Text | Format::Csv => {
                    let text = RunText {
                        spec: &spec,
                        report: &report,
                    };
                    write!(out, "{text}").map_err(CliError::io("standard output"))?;
                    if let Some(p) = &args.record {
                        writeln!(
                            out,
                            "recorded     {} events to {}",
                            report.requests,
                            p.display()
                        )
                        .map_err(CliError::io("standard output"))?;
                    }
                }
            }
            Ok(())
        }
        Err(e) => {
            if args.format == Format::Json {
                write_json(out, &FailureReport::of(&e))?;
            }
            Err(e.into())
        }
    }
}
