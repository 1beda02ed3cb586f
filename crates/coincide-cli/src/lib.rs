//! The `coincide` command line: a shell over `coincide-run`. It parses options into the
//! library's typed specifications, calls it, maps its errors to exit codes, and renders
//! its typed results as text, CSV or JSON. [`main_with`] runs it with given arguments
//! and output streams, so tests drive it in-process as well as through the binary.

use std::ffi::OsString;
use std::io::Write;
use std::path::PathBuf;

use clap::{Args, Parser, Subcommand, ValueEnum};
use coincide_run::{Backend, ConfigPaths, Error, RunSpec, SensorKind, Settings, DEFAULT_START_DEG};

pub mod bindings;
mod calibrate;
mod emulate;
mod error;
mod init;
mod output;
mod paper;
mod replay;

static ISOLATED_READS: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Makes `replay` open each recording first in a child process of this binary (the
/// `coincide` executable calls it; in-process callers such as tests do not, since
/// their executable is not `coincide`).
pub fn isolate_file_reads() {
    ISOLATED_READS.store(true, std::sync::atomic::Ordering::Relaxed);
}

fn isolated_reads() -> bool {
    ISOLATED_READS.load(std::sync::atomic::Ordering::Relaxed)
}
mod sensor;
mod study;
mod target;
mod view;

pub use error::CliError;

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
    after_help = "Start with:  coincide init --rig sim  (a simulated initialization with the rendered sensor)\n             \
                  coincide paper table     (the report's Table 2-1 from its model)"
)]
pub struct Cli {
    /// Print every request the engine makes and what the rig answered, and the GPU
    /// adapter in use (to stderr).
    #[arg(long, short, global = true)]
    pub verbose: bool,
    /// No progress bars on long studies (they are off anyway when stderr is not a
    /// terminal).
    #[arg(long, short, global = true)]
    pub quiet: bool,
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run the initialization procedure from a start pose and report the coincidence pose.
    Init(init::InitArgs),
    /// Measure on the target what the sensor's model cannot know (where it fires over
    /// this paper, where it switches at lines A and B, the roll's half-differences) and
    /// write a calibration file for `--compensation FILE`. Needs the analog signal and
    /// the wrist roll: --rig sim, or --rig live with --sensor-port.
    #[command(long_about = calibrate::LONG_ABOUT)]
    Calibrate(calibrate::CalibrateArgs),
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
    /// Monte Carlo studies of the simulated initialization (repeatability, sweeps),
    /// shardable onto many machines (--shard, then `study merge`).
    #[command(subcommand)]
    Study(study::StudyCommand),
    /// Target artwork: render a descriptor to PNG (and SVG) for printing and for the sensor.
    #[command(subcommand)]
    Target(target::TargetCommand),
    /// Print the active configuration (arm, target, engine) as TOML.
    Config(ConfigArgs),
    /// Write a page (DIR/index.html, self-contained, opens from file://) that shows a
    /// recorded run as it happened, its replay (--replay), or a study's distributions,
    /// failures and curves.
    #[command(long_about = view::LONG_ABOUT)]
    View(view::ViewArgs),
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

impl ConfigFiles {
    fn load(&self) -> Result<Settings, Error> {
        Settings::load(&ConfigPaths {
            arm: self.arm.clone(),
            target: self.target.clone(),
            engine: self.engine.clone(),
        })
    }
}

/// The engine's settings that options can change (over the engine file's).
#[derive(Debug, Clone, Args)]
pub struct EngineArgs {
    /// Shoulder/elbow cycles after the first step 2 [default: 3, or the engine file's].
    #[arg(long, value_name = "N")]
    pub cycles: Option<u32>,
    /// Sensor face height at which the sensor fires, h (mm), measured from the sensor's
    /// front face [default: 8, or with --sensor-file, where that sensor cannot fire at 8,
    /// the nearest height it can work at]; D = L3 + h. A height the physical sensor cannot fire at is refused.
    #[arg(long, value_name = "MM", allow_negative_numbers = true)]
    pub trigger_height: Option<f64>,
    /// Step 3's shoulder back rotation A_r (deg) [default: 2].
    #[arg(long, value_name = "DEG", allow_negative_numbers = true)]
    pub back_rotation_shoulder: Option<f64>,
    /// Step 3's elbow back rotation B_r (deg) [default: 5].
    #[arg(long, value_name = "DEG", allow_negative_numbers = true)]
    pub back_rotation_elbow: Option<f64>,
    /// Waist offset δ back into the start quadrant after line A (deg) [default: 5].
    #[arg(long, value_name = "DEG", allow_negative_numbers = true)]
    pub waist_offset: Option<f64>,
    /// Run the report's precise waist procedure (section 4) before the waist search.
    #[arg(long)]
    pub precise_waist: bool,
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
    /// How far the true start may be from --start, per joint (deg): every check then
    /// holds for every such pose [default: 0, the estimate exact].
    #[arg(long, value_name = "waist=DEG,shoulder=DEG,elbow=DEG")]
    pub start_uncertainty: Option<String>,
    #[command(flatten)]
    pub files: ConfigFiles,
}

impl EngineArgs {
    /// These options as the library takes them.
    pub fn options(&self) -> Result<coincide_run::EngineOptions, Error> {
        Ok(coincide_run::EngineOptions {
            arm: self.files.arm.clone(),
            target: self.files.target.clone(),
            engine: self.files.engine.clone(),
            cycles: self.cycles,
            trigger_height_mm: self.trigger_height,
            back_rotation_shoulder_deg: self.back_rotation_shoulder,
            back_rotation_elbow_deg: self.back_rotation_elbow,
            waist_offset_deg: self.waist_offset,
            precise_waist: self.precise_waist,
            edge_samples: self.edge_samples,
            edge_tolerance_deg: self.edge_tolerance,
            edge_retries: self.edge_retries,
            edge_retreat_deg: self.edge_retreat,
            start_uncertainty_deg: match &self.start_uncertainty {
                Some(t) => Some(
                    parse_start_over("--start-uncertainty", [0.0; 3], t)
                        .map_err(|x| Error::Conflict(x.to_string()))?,
                ),
                None => None,
            },
        })
    }

    /// The settings files with these options over them, checked.
    pub fn settings(&self) -> Result<Settings, Error> {
        self.options()?.settings()
    }
}

/// The simulated arm and its sensor: the options `init`, `study` and `emulate` share,
/// with one set of defaults.
#[derive(Debug, Clone, Args)]
pub struct SimArgs {
    /// The sensor [default: physical; the analytic rig has only the ideal one].
    #[arg(long, value_enum)]
    pub sensor: Option<SensorKind>,
    /// Flux backend of the physical sensor: reference (the f64 adaptive integrator,
    /// seconds per run), cpu (edge integrals of tabulated kernels, within 0.1 % of the
    /// reference's peak flux, milliseconds per run; cells over greyscale artwork), gpu (the
    /// wgpu renderer: the same edge integrals in f32, cells over greyscale or specular
    /// print; lavapipe where there is no GPU; a study's runs share it in lockstep), auto
    /// (the fastest: cpu).
    #[arg(long, value_enum, default_value = "auto")]
    pub backend: Backend,
    /// Play between each motor and its joint (half-steps) [default: 2 on a stepped rig].
    #[arg(long, value_name = "HALF-STEPS")]
    pub backlash: Option<u32>,
    /// Probability that a commanded half-step is lost (the register still counts it),
    /// in [0, 1).
    #[arg(long, value_name = "P", default_value_t = 0.0)]
    pub missed_steps: f64,
    /// Seed of the missed steps and the sensor noise (same seed, same run, bit for bit);
    /// a study's seed, from which every run's own is derived.
    #[arg(long, value_name = "N", default_value_t = 1)]
    pub seed: u64,
    /// Physical sensor settings (TOML, see `coincide sensor config`; presets in
    /// sensors/); its calibration height is set to the trigger height h, which (without
    /// --trigger-height) follows the sensor: 8 mm where it can fire there, else the
    /// nearest height it can work at.
    #[arg(long, value_name = "FILE")]
    pub sensor_file: Option<PathBuf>,
    /// Resolution the built-in target artwork is rendered at for the physical sensor (dpi).
    #[arg(long, value_name = "DPI", default_value_t = 300.0)]
    pub dpi: f64,
    /// Your own printed or scanned target instead: a grey-level PNG (0 = ink, 255 =
    /// paper), placed on the work surface by FILE.placement.toml beside it (as
    /// `coincide target render` writes it) or by --placement.
    #[arg(long, value_name = "FILE.png")]
    pub artwork: Option<PathBuf>,
    /// Placement of --artwork (TOML with top_left_mm = [x, y] and dpi).
    #[arg(long, value_name = "FILE", requires = "artwork")]
    pub placement: Option<PathBuf>,
    /// Ink the target is printed with (a name of --inks).
    #[arg(long, value_name = "NAME", default_value = "carbon-black")]
    pub ink: String,
    /// Infrared reflectances, TOML `name = reflectance`, paper included (added to or
    /// replacing the defaults: paper 0.85, carbon-black 0.05, dye-black 0.5, cmy-black
    /// 0.8). A grey level g maps to ρ_ink + (ρ_paper − ρ_ink)·g/255.
    #[arg(long, value_name = "FILE")]
    pub inks: Option<PathBuf>,
    /// Angle from the arm's plane (radially outward) to the sensor's baseline, emitter
    /// side (deg).
    #[arg(
        long,
        value_name = "DEG",
        default_value_t = 0.0,
        allow_negative_numbers = true
    )]
    pub baseline: f64,
    /// The simulated sensor's true settings (TOML, as --sensor-file takes; presets in
    /// sensors/), where the robot's sensor is not the one configured: the simulation's
    /// sensor is built from this file, calibrated as an operator would (to fire at the
    /// trigger height h over the true paper), while the engine, its edge model
    /// (--compensation model) and the procedure's heights keep the configured sensor
    /// (--sensor-file, or the reference sensor). Only the simulation knows it, and only
    /// to score the run. Simulated rigs with the physical sensor only.
    #[arg(long, value_name = "FILE")]
    pub true_sensor: Option<PathBuf>,
    /// The simulated print's true infrared reflectances (TOML as --inks takes: `name =
    /// reflectance`, paper included, over the defaults), where they are not the
    /// configured ones (--inks): the simulation's paper and ink, over which its sensor's
    /// threshold is set; the engine and its model keep the configured ones. Simulated
    /// rigs with the physical sensor only.
    #[arg(long, value_name = "FILE")]
    pub true_inks: Option<PathBuf>,
    /// Fault, for drills: the physical sensor sees no light (dead or unplugged); with an
    /// uncertain start the engine stops when the signal does not rise.
    #[arg(long)]
    pub dead_sensor: bool,
    /// Simulation truth: the sensor package's centre sits this far off the wrist's roll
    /// axis (mm, X along the arm's plane away from the waist, Y across it, at roll 0;
    /// within 5 mm of the axis). The engine is not told (it believes the arm file's
    /// wrist.mount_offset_mm, 0,0); only a roll of the wrist shows it.
    #[arg(long, value_name = "X,Y", allow_hyphen_values = true)]
    pub mount_offset: Option<String>,
    /// Edge compensation: where the physical sensor switches relative to the report's
    /// ideal sensor (its trigger height over this paper, its release before line A and
    /// line B), applied by the engine at each fix and in the final pose. `model`: computed
    /// from the sensor model for this sensor, artwork and paper (milliseconds on the cpu
    /// backend); `none`: the ideal sensor assumed (the uncompensated procedure); or a
    /// FILE (TOML) with an `[edge_model]` table, the fields of `engine.edge_model` in
    /// `init --format json`, or a calibration file (`coincide calibrate` writes it:
    /// format_version, the sensor and target it was measured for, the edge model and
    /// the measurements), refused (exit 2) where it was measured for another sensor
    /// (--sensor-file) or target (--target), or by a newer coincide. With the physical
    /// sensor and a compensation other than `none`, `study repeatability` and `study
    /// sweep` also run every draw without it, and with a FILE with `model` too, and show
    /// them side by side.
    #[arg(long, value_name = "model|none|FILE", default_value = "model")]
    pub compensation: String,
    /// What the engine reads of the sensor. `edges`: where the rig reads the analog
    /// signal (the simulated physical sensor; a live robot with `--sensor-port`), each
    /// seek's switch is located between the two half-steps that bracket it, where the
    /// signal crossed the trigger's threshold (V), instead of half a step back; a single
    /// run is then finer than the joints' half-step. `bit`: the trigger bit alone, as the
    /// report. Applies with a compensation other than `none` (which is the report's
    /// procedure throughout).
    #[arg(long, value_name = "edges|bit", default_value = "edges", value_parser = parse_signal)]
    pub signal: coincide_run::SignalUse,
    #[command(flatten)]
    pub engine: EngineArgs,
}

impl SimArgs {
    /// The configured sensor in words, as a calibration file's identity names it.
    pub fn sensor_text(&self) -> String {
        match &self.sensor_file {
            Some(f) => format!("the sensor of {}", f.display()),
            None => "the reference sensor".to_string(),
        }
    }

    /// These options as the library takes them.
    pub fn options(&self) -> Result<coincide_run::SimOptions, Error> {
        Ok(coincide_run::SimOptions {
            sensor: self.sensor,
            backend: self.backend,
            backlash_half_steps: self.backlash,
            missed_steps: self.missed_steps,
            seed: self.seed,
            sensor_file: self.sensor_file.clone(),
            dpi: self.dpi,
            artwork: self.artwork.clone(),
            placement: self.placement.clone(),
            ink: self.ink.clone(),
            inks: self.inks.clone(),
            baseline_deg: self.baseline,
            true_sensor: self.true_sensor.clone(),
            true_inks: self.true_inks.clone(),
            dead_sensor: self.dead_sensor,
            mount_offset_mm: self
                .mount_offset
                .as_deref()
                .map(parse_mount_offset)
                .transpose()?,
            compensation: coincide_run::CompensationChoice::parse(&self.compensation),
            signal: self.signal,
            engine: self.engine.options()?,
        })
    }

    /// A run specification of these options on the simulated rig from `start_deg`.
    pub fn spec(&self, start_deg: [f64; 3]) -> Result<RunSpec, Error> {
        self.options()?.spec(start_deg)
    }
}

/// `--signal edges|bit`.
fn parse_signal(s: &str) -> Result<coincide_run::SignalUse, String> {
    match s {
        "edges" => Ok(coincide_run::SignalUse::Edges),
        "bit" => Ok(coincide_run::SignalUse::Bit),
        other => Err(format!(
            "'{other}': give edges (the analog signal locates each switch between half-steps) or bit (the trigger bit alone)"
        )),
    }
}

/// `--mount-offset X,Y` (mm): two finite numbers within
/// [`coincide_arm::MAX_MOUNT_OFFSET_MM`] of the roll axis.
pub fn parse_mount_offset(text: &str) -> Result<[f64; 2], Error> {
    let bad = |why: &str| {
        Error::out_of_range(
            "--mount-offset",
            coincide_arm::escape_text(text),
            format!("{why}; give X,Y in mm, e.g. --mount-offset 0.5,-0.25"),
        )
    };
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    let [x, y] = parts[..] else {
        return Err(bad("two numbers, X and Y, separated by a comma"));
    };
    let num = |v: &str| v.parse::<f64>().ok().filter(|n| n.is_finite());
    let (Some(x), Some(y)) = (num(x), num(y)) else {
        return Err(bad("X and Y must be finite numbers (mm)"));
    };
    coincide_run::options::check_mount_offset([x, y], text)
}

/// Parses `waist=DEG,shoulder=DEG,elbow=DEG` (any subset) over the default start.
pub fn parse_start(option: &str, text: Option<&str>) -> Result<[f64; 3], CliError> {
    match text {
        Some(t) => parse_start_over(option, DEFAULT_START_DEG, t),
        None => Ok(DEFAULT_START_DEG),
    }
}

/// Parses `waist=DEG,shoulder=DEG,elbow=DEG` (any subset) over `base`.
pub fn parse_start_over(option: &str, base: [f64; 3], text: &str) -> Result<[f64; 3], CliError> {
    let mut deg = base;
    if text.trim().is_empty() {
        return Err(CliError::bad_input(format!(
            "{option}: no joint given; use e.g. {option} waist=-8,shoulder=38,elbow=277 (or leave the option out)"
        )));
    }
    let mut seen = [false; 3];
    for part in text.split(',').map(str::trim) {
        if part.is_empty() {
            return Err(CliError::bad_input(format!(
                "{option}: '{text}' has an empty item; use e.g. {option} waist=-8,shoulder=38,elbow=277"
            )));
        }
        let (key, value) = part.split_once('=').ok_or_else(|| {
            CliError::bad_input(format!(
                "{option}: '{part}' is not KEY=DEG; use e.g. {option} waist=-8,shoulder=38,elbow=277"
            ))
        })?;
        let index = match key.trim() {
            "waist" => 0,
            "shoulder" => 1,
            "elbow" => 2,
            other => {
                return Err(CliError::bad_input(format!(
                    "{option}: unknown joint '{other}'; the joints are waist, shoulder and elbow"
                )))
            }
        };
        let v: f64 = value.trim().parse().map_err(|_| {
            CliError::bad_input(format!(
                "{option}: {key} = '{value}' is not a number of degrees"
            ))
        })?;
        if !v.is_finite() {
            return Err(CliError::bad_input(format!(
                "{option}: {key} = {v}: must be a finite angle in degrees"
            )));
        }
        if std::mem::replace(&mut seen[index], true) {
            return Err(CliError::bad_input(format!(
                "{option}: {} is given twice; give each joint once",
                key.trim()
            )));
        }
        deg[index] = v;
    }
    Ok(deg)
}

#[derive(Debug, Args)]
pub struct ConfigArgs {
    #[command(flatten)]
    pub files: ConfigFiles,
    /// Physical sensor settings (TOML, e.g. sensors/cny70.toml): the engine's trigger
    /// height and clearances then follow the sensor, and a trigger height it cannot fire
    /// at is refused (exit 2), naming the heights where it can.
    #[arg(long, value_name = "FILE")]
    pub sensor_file: Option<PathBuf>,
    /// Sensor face height at which the sensor fires, h (mm) [default: 8, or with
    /// --sensor-file, where that sensor cannot fire at 8, the nearest it can work at].
    #[arg(long, value_name = "MM", allow_negative_numbers = true)]
    pub trigger_height: Option<f64>,
}

/// Output format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Format {
    Text,
    Csv,
    Json,
}

/// Set by Ctrl-C (or SIGTERM) during a live run or an emulator: no further motion is
/// sent, and the command ends by its own path.
static STOP: std::sync::OnceLock<std::sync::Arc<std::sync::atomic::AtomicBool>> =
    std::sync::OnceLock::new();
/// Whether a signal is the command's to handle ([`stop_flag`] was asked for: a live run
/// or an emulator halts the arm first); otherwise the process exits at once.
static GRACEFUL: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);
/// The exit status after SIGINT, SIGTERM or SIGHUP ends a command (128 + SIGINT).
pub const EXIT_INTERRUPTED: i32 = 130;

fn stop() -> &'static std::sync::Arc<std::sync::atomic::AtomicBool> {
    STOP.get_or_init(|| std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false)))
}

/// The binary's signal handler (SIGINT, SIGTERM, SIGHUP), installed once at start: in a
/// live run or an emulator it sets the stop flag; in every other command it removes the
/// temporary files still alive (`.partial`, `.tmp`, a recording's lock) and exits with
/// [`EXIT_INTERRUPTED`], so an interrupted command leaves only the files it finished.
pub fn install_signal_handler() {
    let flag = stop().clone();
    let _ = ctrlc::set_handler(move || {
        if GRACEFUL.load(std::sync::atomic::Ordering::SeqCst) {
            flag.store(true, std::sync::atomic::Ordering::SeqCst);
        } else {
            coincide_arm::remove_temp_files();
            std::process::exit(EXIT_INTERRUPTED);
        }
    });
}

/// The flag Ctrl-C sets, for a command that halts by its own path (a live run, an
/// emulator). In-process (tests), where the binary's handler is not installed, a
/// handler that only sets the flag is (where the harness has none of its own).
pub fn stop_flag() -> std::sync::Arc<std::sync::atomic::AtomicBool> {
    GRACEFUL.store(true, std::sync::atomic::Ordering::SeqCst);
    let flag = stop().clone();
    let f = flag.clone();
    // Fails where a handler exists already (the binary's, or a test harness's): that
    // one keeps its meaning.
    let _ = ctrlc::set_handler(move || f.store(true, std::sync::atomic::Ordering::SeqCst));
    flag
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
            // An error quotes what it refuses (a file's text, a device's reply): shown with
            // its control characters escaped, so that none reaches the terminal.
            // Not when a signal is ending the process: the failure is its doing.
            if !coincide_arm::process_ending() {
                let _ = writeln!(err, "error: {}", escape_lines(&e.to_string()));
            }
            e.exit_code()
        }
    }
}

/// Text for the terminal, line by line through [`coincide_arm::escape_controls`]: the
/// line breaks stay, every other control character (ESC, BEL, CR, an OSC's parts, C1
/// codes, direction overrides) is shown as an escape; device text the message already
/// quotes escaped is not escaped twice.
pub(crate) fn escape_lines(text: &str) -> String {
    text.split('\n')
        .map(coincide_arm::escape_controls)
        .collect::<Vec<_>>()
        .join("\n")
}

/// Runs a parsed command line.
pub fn run(cli: &Cli, out: &mut dyn Write, err: &mut dyn Write) -> Result<(), CliError> {
    let ui = output::Ui {
        verbose: cli.verbose,
        quiet: cli.quiet,
    };
    match &cli.command {
        Command::Init(args) => init::run(args, ui, out, err),
        Command::Calibrate(args) => calibrate::run(args, ui, out, err),
        Command::Paper(cmd) => paper::run(cmd, out, err),
        Command::Sensor(cmd) => sensor::run(cmd, ui, out, err),
        Command::Study(cmd) => study::run(cmd, ui, out, err),
        Command::Replay(args) => replay::run(args, ui, out, err),
        Command::Emulate(args) => emulate::run(args, ui, out, err),
        Command::Target(cmd) => target::run(cmd, out, err),
        Command::View(args) => view::run(args, out, err),
        Command::Config(args) => {
            let mut s = args.files.load()?;
            if let Some(h) = args.trigger_height {
                s.engine.trigger_height_mm = h;
                s.validate_engine()?;
            }
            let head = match &args.sensor_file {
                Some(f) => {
                    let c = coincide_sensor::SensorConfig::from_toml_file(f)?;
                    let p = coincide_run::procedure::follow_the_sensor(
                        &mut s,
                        Some(&c),
                        Some(f),
                        args.trigger_height,
                        None,
                        "carbon-black",
                    )?;
                    format!(
                        "# The sensor of {}: its signal over paper peaks at {:.2} mm; it can fire \
                         between {:.2} and {:.2} mm over paper {}-{} without risking the ink; \
                         trigger height {} mm, motions no lower than {} mm, start with the \
                         face {}-{:.1} mm up and the forearm within {:.2} deg of vertical.\n",
                        f.display(),
                        p.peak_mm,
                        p.fires_mm[0],
                        p.fires_mm[1],
                        coincide_run::procedure::PAPER_RANGE[0],
                        coincide_run::procedure::PAPER_RANGE[1],
                        s.engine.trigger_height_mm,
                        s.engine.min_clearance_mm,
                        s.engine.start_region.face_height_mm[0],
                        s.engine.start_region.face_height_mm[1],
                        s.engine.start_region.forearm_from_vertical_deg
                    )
                }
                None => String::new(),
            };
            write!(out, "{head}{}", s.to_toml()).map_err(CliError::io("standard output"))
        }
    }
}
