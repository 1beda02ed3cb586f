//! `coincide emulate`: a TeachMover emulator on a pseudo-terminal.

use std::io::Write;
use std::sync::atomic::Ordering;

use clap::Args;
use coincide_live::{pty, Emulator, Faults, LiveConfig};

use crate::output::Ui;
use crate::{parse_start, CliError, SimArgs};

#[derive(Debug, Args)]
pub struct EmulateArgs {
    /// The arm's true pose at power-on (deg, any of waist=,shoulder=,elbow=; the rest
    /// the default start's): where its registers read 0. `init --rig live` is not told.
    #[arg(
        long,
        visible_alias = "start",
        value_name = "waist=DEG,shoulder=DEG,elbow=DEG"
    )]
    pub true_start: Option<String>,
    /// Instead, a true start drawn uniformly over the start region (engine.start_region) from this
    /// seed (kept hidden: the emulator prints it only when it stops).
    #[arg(long, value_name = "SEED", conflicts_with = "true_start")]
    pub random_start: Option<u64>,
    #[command(flatten)]
    pub sim: SimArgs,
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
}

pub fn run(
    args: &EmulateArgs,
    ui: Ui,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<(), CliError> {
    for (name, p) in [
        ("--drop-bytes", args.drop_bytes),
        ("--garble-bytes", args.garble_bytes),
    ] {
        if !(0.0..1.0).contains(&p) {
            return Err(CliError::bad_input(format!(
                "{name} = {}: a probability in [0, 1)",
                coincide_arm::display_number(p)
            )));
        }
    }
    let spec = args
        .sim
        .spec(parse_start("--true-start", args.true_start.as_deref())?)?;
    coincide_run::check(&spec)?;
    let config = match &args.live_settings {
        Some(p) => LiveConfig::from_toml_file(p)?,
        None => LiveConfig::default(),
    };
    let (rig, _, settings) = coincide_run::stepped_rig(&spec, ui.verbose, err)?;
    let faults = Faults {
        delay_ms: args.delay_ms,
        drop_probability: args.drop_bytes,
        garble_probability: args.garble_bytes,
        silent_after: args.silent_after,
        disconnect_after: args.disconnect_after,
        seed: spec.seed,
        ..Faults::default()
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
        match settings.engine.edge_model.signal_thresholds_v {
            // The board's own trigger, as a real board's trimmers set it: a live run
            // needs these (board_v_on, board_v_off), not the configured sensor's.
            Some([on, off]) => writeln!(
                out,
                "sensor board on {}: its trigger's thresholds V_on = {on:.6} V, V_off = {off:.6} V (give them to init and calibrate as board_v_on and board_v_off in --live-settings)",
                b.path
            ),
            None => writeln!(out, "sensor board on {}", b.path),
        }
        .map_err(CliError::io("standard output"))?;
    }
    out.flush().map_err(CliError::io("standard output"))?;
    let stop = crate::stop_flag();
    stop.store(false, Ordering::SeqCst);
    let emulator = Emulator::new(settings.arm.clone(), config, rig, faults);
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
