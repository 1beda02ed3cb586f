//! `coincide emulate`: a TeachMover emulator on a pseudo-terminal.

use std::io::Write;
use std::sync::atomic::Ordering;

use clap::Args;
use coincide_engine::{Actuators, SteppedRig};
use coincide_live::{pty, Emulator, Faults, LiveConfig};

use crate::init::{parse_start, physical_sensor, PhysicalArgs, SensorKind};
use crate::settings::Settings;
use crate::{CliError, ConfigFiles};

#[derive(Debug, Args)]
pub struct EmulateArgs {
    /// The sensor the emulated arm carries: physical (over the target artwork, on
    /// --backend) or the report's ideal one.
    #[arg(long, value_enum, default_value = "physical")]
    pub sensor: SensorKind,
    /// Flux backend of the physical sensor.
    #[arg(long, value_enum, default_value = "auto")]
    pub backend: crate::sensor::Backend,
    /// The arm's true pose at power-on (deg): where its registers read 0.
    #[arg(long, value_name = "waist=DEG,shoulder=DEG,elbow=DEG")]
    pub start: Option<String>,
    /// Play between each motor and its joint (half-steps).
    #[arg(long, value_name = "HALF-STEPS", default_value_t = 0)]
    pub backlash: u32,
    /// Probability that a commanded half-step is lost (the registers still count it).
    #[arg(long, value_name = "P", default_value_t = 0.0)]
    pub missed_steps: f64,
    /// Seed of the missed steps, the sensor noise and the byte faults.
    #[arg(long, value_name = "N", default_value_t = 1)]
    pub seed: u64,
    /// The signs, sensor bit and polarity the emulated controller uses (TOML, as for
    /// `init --live-settings`).
    #[arg(long, value_name = "FILE")]
    pub live_settings: Option<std::path::PathBuf>,
    /// Also emulate the external sensor board, on a second pseudo-terminal.
    #[arg(long)]
    pub sensor_board: bool,
    /// Fault: delay every reply by this much (ms).
    #[arg(long, value_name = "MS", default_value_t = 0)]
    pub delay_ms: u64,
    /// Fault: probability that each reply byte is lost.
    #[arg(long, value_name = "P", default_value_t = 0.0)]
    pub drop_bytes: f64,
    /// Fault: probability that each reply byte is garbled.
    #[arg(long, value_name = "P", default_value_t = 0.0)]
    pub garble_bytes: f64,
    /// Fault: stop answering after this many commands (a silent line).
    #[arg(long, value_name = "N")]
    pub silent_after: Option<u64>,
    /// Fault: close the line after this many commands (a disconnect).
    #[arg(long, value_name = "N")]
    pub disconnect_after: Option<u64>,
    #[command(flatten)]
    pub files: ConfigFiles,
}

/// The arm an emulator serves: a stepped rig at `start` with the ideal or the physical
/// sensor (over the target artwork, on `backend`), as `coincide emulate` makes it.
pub fn emulated_rig(
    s: &Settings,
    sensor: SensorKind,
    backend: crate::sensor::Backend,
    actuators: Actuators,
    start: coincide_arm::Joints,
    verbose: bool,
    err: &mut dyn Write,
) -> Result<SteppedRig, CliError> {
    Ok(match sensor {
        SensorKind::Ideal => SteppedRig::new(
            s.arm.clone(),
            s.target.clone(),
            coincide_engine::IdealSensor::new(s.engine.trigger_height_mm),
            actuators,
            start,
        ),
        SensorKind::Physical => {
            let p = PhysicalArgs::defaults(backend);
            let (phys, _, _) = physical_sensor(&p, s, &s.target, verbose, err)?;
            SteppedRig::with_sensor(s.arm.clone(), Box::new(phys), actuators, start)
                .map_err(CliError::failed)?
        }
    })
}

pub fn run(
    args: &EmulateArgs,
    verbose: bool,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<(), CliError> {
    for (name, p) in [
        ("--missed-steps", args.missed_steps),
        ("--drop-bytes", args.drop_bytes),
        ("--garble-bytes", args.garble_bytes),
    ] {
        if !(0.0..1.0).contains(&p) {
            return Err(CliError::bad_input(format!(
                "{name} = {p}: a probability in [0, 1)"
            )));
        }
    }
    let s = Settings::load(&args.files)?;
    let config = match &args.live_settings {
        Some(p) => LiveConfig::from_toml_file(p)?,
        None => LiveConfig::default(),
    };
    let start = parse_start(args.start.as_deref())?;
    let b = i64::from(args.backlash);
    let actuators = Actuators {
        backlash_half_steps: [b, b, b],
        missed_step_probability: args.missed_steps,
        seed: args.seed,
    };
    let rig = emulated_rig(
        &s,
        args.sensor,
        args.backend,
        actuators,
        start,
        verbose,
        err,
    )?;
    let faults = Faults {
        delay_ms: args.delay_ms,
        drop_probability: args.drop_bytes,
        garble_probability: args.garble_bytes,
        silent_after: args.silent_after,
        disconnect_after: args.disconnect_after,
        seed: args.seed,
    };
    let line = pty().map_err(CliError::failed)?;
    let board = if args.sensor_board {
        Some(pty().map_err(CliError::failed)?)
    } else {
        None
    };
    writeln!(
        out,
        "coincide emulate: TeachMover on {} ({} 8N1; Ctrl-C to stop)",
        line.path, config.baud
    )
    .map_err(CliError::io("standard output"))?;
    if let Some(b) = &board {
        writeln!(out, "sensor board on {}", b.path).map_err(CliError::io("standard output"))?;
    }
    out.flush().map_err(CliError::io("standard output"))?;
    let stop = crate::init::stop_flag();
    stop.store(false, Ordering::SeqCst);
    let emulator = Emulator::new(s.arm.clone(), config, rig, faults);
    let (board_master, board_slave) = match board {
        Some(b) => (Some(b.master), Some(b.slave)),
        None => (None, None),
    };
    let report = emulator.serve(line.master, board_master, stop);
    drop((line.slave, board_slave));
    let t = report.truth;
    writeln!(
        out,
        "emulator stopped ({}) after {} commands; the arm at waist {:.3}°, shoulder {:.3}°, elbow {:.3}°, registers {:?}",
        report.why,
        report.commands,
        t.waist_rad.to_degrees(),
        t.shoulder_rad.to_degrees(),
        t.elbow_rad.to_degrees(),
        report.counts
    )
    .map_err(CliError::io("standard output"))?;
    Ok(())
}
