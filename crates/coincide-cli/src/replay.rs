//! `coincide replay`: a recording fed back to the current engine, or re-simulated.

use std::io::Write;
use std::path::PathBuf;

use clap::{Args, ValueEnum};
use coincide_record::Recording;
use coincide_run::{
    replay_recorded, resimulate, Backend, Replay, ReplayDetail, ReplayStatus, ResimulationTolerance,
};

use crate::output::{write_json, Ui};
use crate::{CliError, Format};

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ReplayRig {
    /// Feed the recorded observations to the current engine and compare its requests
    /// with the recorded ones (any recording: simulated, live, or written by h5py).
    Recorded,
    /// Run the recorded configuration again on the simulator and compare the results
    /// (recordings made by `coincide init --rig analytic|sim`).
    Sim,
}

#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// The recording (HDF5, from `coincide init --record`).
    #[arg(value_name = "FILE.h5")]
    pub file: PathBuf,
    /// What answers the engine: the recorded observations, or a new simulation.
    #[arg(long, value_enum, default_value = "recorded")]
    pub rig: ReplayRig,
    /// Largest difference accepted between a recorded and a new rotation (request
    /// rotations, and the result's pose and offsets), in degrees.
    #[arg(long, value_name = "DEG", default_value_t = 1e-9)]
    pub tolerance: f64,
    /// With --rig sim: largest difference accepted in the true final wrist position (µm).
    #[arg(long, value_name = "UM", default_value_t = 1.0)]
    pub tolerance_um: f64,
    /// With --rig sim: the flux backend, instead of the recorded one (results may then
    /// differ within the backends' agreement).
    #[arg(long, value_enum)]
    pub backend: Option<Backend>,
    /// Output format.
    #[arg(long, value_enum, default_value = "text")]
    pub format: Format,
}

pub fn run(
    args: &ReplayArgs,
    ui: Ui,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<(), CliError> {
    if !(args.tolerance.is_finite() && args.tolerance >= 0.0) {
        return Err(CliError::bad_input(format!(
            "--tolerance = {}: a non-negative angle in degrees",
            args.tolerance
        )));
    }
    if args.format == Format::Csv {
        return Err(CliError::bad_input(
            "--format csv is not available for replay; use text or json",
        ));
    }
    let rec = Recording::open(&args.file).map_err(CliError::bad_input)?;
    let name = rec.path.display().to_string();
    let (ok, text) = match args.rig {
        ReplayRig::Recorded => {
            let r = replay_recorded(&rec, args.tolerance)?;
            let text = replay_text(&r, &name, args.tolerance);
            if args.format == Format::Json {
                write_json(out, &r)?;
            }
            (r.status == ReplayStatus::Matches, text)
        }
        ReplayRig::Sim => {
            let tol = ResimulationTolerance {
                pose_deg: args.tolerance,
                wrist_um: args.tolerance_um,
            };
            let r = resimulate(&rec, args.backend, tol, ui.verbose, err)?;
            if args.format == Format::Json {
                write_json(out, &r)?;
            }
            let ok = r.status == ReplayStatus::Matches;
            let text = if ok {
                format!(
                    "matches: the simulation of the recorded configuration ends as recorded (registers to the half-step, pose within {}°, wrist within {} µm)",
                    args.tolerance, args.tolerance_um
                )
            } else {
                format!(
                    "{name}: the simulation differs from the recording:\n  {}",
                    r.differences.join("\n  ")
                )
            };
            (ok, text)
        }
    };
    if args.format == Format::Text {
        writeln!(out, "{text}").map_err(CliError::io("standard output"))?;
    }
    match (ok, args.rig) {
        (true, _) => Ok(()),
        (false, ReplayRig::Recorded) => Err(CliError::failed(format!(
            "{name} does not replay: see the report above"
        ))),
        (false, ReplayRig::Sim) => Err(CliError::failed(format!(
            "{name} does not re-simulate as recorded"
        ))),
    }
}

fn replay_text(r: &Replay, name: &str, tolerance: f64) -> String {
    let incomplete = if r.complete {
        ""
    } else {
        " (the recording is incomplete: its writer stopped before the run ended)"
    };
    let request = |p: &Option<coincide_run::RequestAt>| {
        p.as_ref().map_or("nothing".into(), |p| p.to_string())
    };
    let ok = r.status == ReplayStatus::Matches;
    match &r.detail {
        ReplayDetail::Diverged {
            index,
            why,
            recorded,
            new,
            estimate,
        } => format!(
            "{name}: diverges at request {index}: {why}\n  recorded: {}\n  engine:   {}\n  engine estimate: {}",
            request(recorded),
            request(new),
            estimate.map_or("none yet".into(), |e| e.to_string())
        ),
        ReplayDetail::RecordingEnded {
            next,
            recorded_error,
        } => match recorded_error {
            _ if !r.complete => format!(
                "matches: {} requests{incomplete}; the engine's next request would be {next}",
                r.matched
            ),
            Some(e) => format!(
                "matches: {} requests; the recorded run stopped there with an error of the rig ({e}) while answering {next}",
                r.matched
            ),
            None => format!(
                "{name}: diverges at request {}: the recording ends, marked complete, but the engine goes on with {next}",
                r.matched
            ),
        },
        ReplayDetail::Stopped {
            error,
            recorded_error,
        } => {
            if ok {
                format!(
                    "matches: {} requests; the engine stops as recorded: {error}{incomplete}",
                    r.matched
                )
            } else {
                format!(
                    "{name}: the requests match ({}) but the engine now stops with: {error}\n  recorded: {}",
                    r.matched,
                    recorded_error.as_deref().unwrap_or("")
                )
            }
        }
        ReplayDetail::Finished {
            differences,
            recorded_error,
            ..
        } => match recorded_error {
            _ if ok => format!(
                "matches: {} requests; the result agrees (pose and offsets within {tolerance}°){incomplete}",
                r.matched
            ),
            Some(e) => format!(
                "{name}: the requests match ({}) but the engine now finishes; the recorded run stopped with: {e}",
                r.matched
            ),
            None => format!(
                "{name}: the requests match ({}) but the result differs: {}",
                r.matched,
                differences.join("; ")
            ),
        },
    }
}
