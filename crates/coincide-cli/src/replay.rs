//! `coincide replay`: a recording fed back to the current engine, or re-simulated.

use std::io::Write;
use std::path::PathBuf;

use clap::{Args, ValueEnum};
use coincide_record::Recording;
use coincide_run::{replay_recorded, resimulate, Backend, ReplayStatus, ResimulationTolerance};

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
    /// Internal: only open and check the file (the child process of an isolated read).
    #[arg(long, hide = true)]
    pub check_only: bool,
}

/// How long the isolated read of a recording may take.
const ISOLATED_READ_LIMIT: std::time::Duration = std::time::Duration::from_secs(30);

/// Opens `path` once in a child process (this binary, `replay --check-only`), so that
/// a damaged file that crashes libhdf5 inside the library (a version-1 file has no
/// checksums) ends in a clear refusal instead of taking this process down.
pub(crate) fn isolated_check(path: &std::path::Path) -> Result<(), CliError> {
    let exe = std::env::current_exe()
        .map_err(|e| CliError::failed(format!("cannot find the coincide binary: {e}")))?;
    let mut child = std::process::Command::new(exe)
        .arg("replay")
        .arg("--check-only")
        .arg(path)
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .map_err(|e| CliError::failed(format!("cannot start the isolated read: {e}")))?;
    let started = std::time::Instant::now();
    let status = loop {
        match child.try_wait() {
            Ok(Some(status)) => break status,
            Ok(None) if started.elapsed() > ISOLATED_READ_LIMIT => {
                let _ = child.kill();
                let _ = child.wait();
                return Err(CliError::bad_input(format!(
                    "{}: reading it took more than {} s; the file is damaged",
                    path.display(),
                    ISOLATED_READ_LIMIT.as_secs()
                )));
            }
            Ok(None) => std::thread::sleep(std::time::Duration::from_millis(5)),
            Err(e) => return Err(CliError::failed(format!("the isolated read: {e}"))),
        }
    };
    let mut text = String::new();
    if let Some(mut e) = child.stderr.take() {
        use std::io::Read;
        let _ = (&mut e).take(64 * 1024).read_to_string(&mut text);
    }
    if status.success() {
        return Ok(());
    }
    use std::os::unix::process::ExitStatusExt;
    if let Some(signal) = status.signal() {
        return Err(CliError::bad_input(format!(
            "{}: reading it crashed the HDF5 library (signal {signal}); the file is damaged (a version-1 recording has no checksums), and nothing was replayed",
            path.display()
        )));
    }
    let message = text
        .lines()
        .next()
        .unwrap_or("the file cannot be read")
        .trim_start_matches("error: ")
        .to_string();
    Err(if status.code() == Some(1) {
        CliError::failed(message)
    } else {
        CliError::bad_input(message)
    })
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
    if args.check_only {
        return Recording::open(&args.file)
            .map(|_| ())
            .map_err(CliError::bad_input);
    }
    if crate::isolated_reads() {
        isolated_check(&args.file)?;
    }
    let rec = Recording::open(&args.file).map_err(CliError::bad_input)?;
    let name = rec.path.display().to_string();
    let (ok, text) = match args.rig {
        ReplayRig::Recorded => {
            let r = replay_recorded(&rec, args.tolerance)?;
            let text = r.to_string();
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
                    r.differences
                        .iter()
                        .map(ToString::to_string)
                        .collect::<Vec<_>>()
                        .join("\n  ")
                )
            };
            (ok, text)
        }
    };
    if args.format == Format::Text {
        // The report quotes the recording (its error, its requests, its path): escaped.
        writeln!(out, "{}", crate::escape_lines(&text)).map_err(CliError::io("standard output"))?;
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
