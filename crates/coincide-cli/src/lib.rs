//! The `coincide` command line. [`main_with`] runs it with given arguments and output
//! streams, so tests drive it in-process as well as through the binary.

use std::ffi::OsString;
use std::io::Write;
use std::path::PathBuf;

use clap::{Args, Parser, Subcommand, ValueEnum};

mod emulate;
mod error;
mod init;
mod output;
mod paper;
mod replay;
mod sensor;
mod settings;
mod study;
mod target;

pub use error::CliError;
pub use init::SensorKind;
pub use sensor::Backend;

/// The arm `coincide emulate` serves with the default settings, at `start` with ideal
/// actuators (for tests that run an emulator in-process).
pub fn emulated_rig(
    sensor: SensorKind,
    backend: Backend,
    start: coincide_arm::Joints,
) -> Result<coincide_engine::SteppedRig, CliError> {
    let s = settings::Settings::load(&ConfigFiles {
        arm: None,
        target: None,
        engine: None,
    })?;
    emulate::emulated_rig(
        &s,
        sensor,
        backend,
        coincide_engine::Actuators::default(),
        start,
        false,
        &mut std::io::sink(),
    )
}

/// Exit status for a run that failed (a refused motion, a rig error, an I/O error).
pub const EXIT_FAILED: u8 = 1;
/// Exit status for bad input: an unknown option, a malformed file, a value out of range.
pub const EXIT_BAD_INPUT: u8 = 2;

#[derive(Debug, Parser)]
#[command(
    name = "coincide",
    version,
    about = "Automatic robot initialization with a planar T target and a reflection sensor \
             (Yang & Siegel, CMU-RI-TR-87-9, 1987)",
    long_about = "Automatic robot initialization with a planar T target and a reflection sensor \
                  (Yang & Siegel, CMU-RI-TR-87-9, 1987).\n\n\
                  Units: lengths in millimetres, angles in degrees on the command line and in \
                  files. Joint angles follow the report: shoulder = angle of link L1 above the \
                  horizontal (A), elbow = absolute angle of link L2 from the forward horizontal \
                  (B, 270° = forearm straight down), waist = azimuth from line A's direction.\n\n\
                  Exit status: 0 success, 1 the run failed, 2 bad input.",
    after_help = "Start with:  coincide init        (a full initialization on the analytic rig)\n             \
                  coincide paper table (the report's Table 2-1 from its model)"
)]
pub struct Cli {
    /// Print every request the engine makes and what the rig answered, and the GPU
    /// adapter in use (to stderr).
    #[arg(long, short, global = true)]
    pub verbose: bool,
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run the initialization procedure from a start pose and report the coincidence pose.
    Init(init::InitArgs),
    /// Reproduce the report: Table 2-1, its figures, and a page of its claims vs the model.
    #[command(subcommand)]
    Paper(paper::PaperCommand),
    /// The physical sensor: its configuration, and studies of height, edges and reflectance.
    #[command(subcommand)]
    Sensor(sensor::SensorCommand),
    /// Replay a recorded run (from `init --record`): its observations fed to the current
    /// engine, its requests compared; or its configuration simulated again (--rig sim).
    /// Exit 0 when it matches, 1 at the first divergence, 2 for a file that is not a
    /// readable recording.
    Replay(replay::ReplayArgs),
    /// Emulate a TeachMover on a pseudo-terminal (it prints the device path): the arm in
    /// half-steps with the physical or ideal sensor, the protocol byte for byte, faults
    /// on demand. Run `coincide init --rig live --port PATH` against it.
    Emulate(emulate::EmulateArgs),
    /// Monte Carlo studies of the simulated initialization (repeatability).
    #[command(subcommand)]
    Study(study::StudyCommand),
    /// Target artwork: render a descriptor to PNG (and SVG) for printing and for the sensor.
    #[command(subcommand)]
    Target(target::TargetCommand),
    /// Print the active configuration (arm, target, engine) as TOML.
    Config(ConfigArgs),
}

/// Where the arm, target and engine settings come from.
#[derive(Debug, Clone, Args)]
pub struct ConfigFiles {
    /// Arm settings (TOML; keys left out keep the TeachMover defaults). See `coincide config`.
    #[arg(long, value_name = "FILE")]
    pub arm: Option<PathBuf>,
    /// Target descriptor (TOML), e.g. targets/teachmover-t.toml (the built-in default).
    #[arg(long, value_name = "FILE")]
    pub target: Option<PathBuf>,
    /// Engine settings (TOML; keys left out keep their defaults). See `coincide config`.
    #[arg(long, value_name = "FILE")]
    pub engine: Option<PathBuf>,
}

/// Repeated readings of every edge (the engine's `edge_*` settings).
#[derive(Debug, Args)]
pub struct EdgeArgs {
    /// Readings of every edge the seeks find: with more than 1 the joint backs off and
    /// seeks the edge again from the same side, and the mean of the last N readings is
    /// used once they agree within --edge-tolerance [default: 1, or the engine file's].
    #[arg(long, value_name = "N")]
    pub edge_samples: Option<u32>,
    /// Largest spread (max − min) of the last N readings accepted (deg) [default: 0.2].
    #[arg(long, value_name = "DEG")]
    pub edge_tolerance: Option<f64>,
    /// Extra readings allowed while the spread exceeds the tolerance; a reading that
    /// makes the spread grow stops the run at once [default: 3].
    #[arg(long, value_name = "N")]
    pub edge_retries: Option<u32>,
    /// How far the joint backs off before reading an edge again (deg) [default: 1].
    #[arg(long, value_name = "DEG")]
    pub edge_retreat: Option<f64>,
}

impl EdgeArgs {
    /// Sets the engine settings given on the command line, then checks them all.
    pub fn apply(&self, e: &mut coincide_engine::EngineConfig) -> Result<(), error::CliError> {
        if let Some(v) = self.edge_samples {
            e.edge_samples = v;
        }
        if let Some(v) = self.edge_tolerance {
            e.edge_tolerance_deg = v;
        }
        if let Some(v) = self.edge_retries {
            e.edge_retries = v;
        }
        if let Some(v) = self.edge_retreat {
            e.edge_retreat_deg = v;
        }
        // Name the option rather than the file key where the value came from an option.
        e.validate().map_err(|x| {
            error::CliError::bad_input(x.to_string().replace("engine.", "engine setting "))
        })
    }
}

#[derive(Debug, Args)]
pub struct ConfigArgs {
    #[command(flatten)]
    pub files: ConfigFiles,
}

/// Output format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Format {
    Text,
    Csv,
    Json,
}

/// Runs the command line; returns the exit status.
pub fn main_with<I, T>(args: I, out: &mut dyn Write, err: &mut dyn Write) -> u8
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    let cli = match Cli::try_parse_from(args) {
        Ok(cli) => cli,
        Err(e) => {
            let text = e.render().to_string();
            return if e.use_stderr() {
                let _ = write!(err, "{text}");
                EXIT_BAD_INPUT
            } else {
                let _ = write!(out, "{text}");
                0
            };
        }
    };
    match run(&cli, out, err) {
        Ok(()) => 0,
        Err(e) => {
            let _ = writeln!(err, "error: {e}");
            e.exit_code()
        }
    }
}

/// Runs a parsed command line.
pub fn run(cli: &Cli, out: &mut dyn Write, err: &mut dyn Write) -> Result<(), CliError> {
    match &cli.command {
        Command::Init(args) => init::run(args, cli.verbose, out, err),
        Command::Paper(cmd) => paper::run(cmd, out, err),
        Command::Sensor(cmd) => sensor::run(cmd, cli.verbose, out, err),
        Command::Study(cmd) => study::run(cmd, cli.verbose, out, err),
        Command::Replay(args) => replay::run(args, cli.verbose, out, err),
        Command::Emulate(args) => emulate::run(args, cli.verbose, out, err),
        Command::Target(cmd) => target::run(cmd, out, err),
        Command::Config(args) => {
            let s = settings::Settings::load(&args.files)?;
            write!(out, "{}", s.to_toml()).map_err(CliError::io("standard output"))
        }
    }
}
