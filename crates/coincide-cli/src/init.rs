//! `coincide init`: the procedure against a rig.

use std::io::Write;
use std::path::PathBuf;

use clap::Args;
use coincide_engine::{Event, Geometry};
use coincide_run::{
    execute, FailureReport, LiveSpec, RigKind, RunOptions, RunReport, RunSpec, SensorKind,
    SensorReport,
};

use crate::output::{write_json, Ui};
use crate::{parse_start, CliError, Format, SimArgs};

#[derive(Debug, Args)]
pub struct InitArgs {
    /// Which rig answers the engine's requests.
    #[arg(long, value_enum, default_value = "analytic")]
    pub rig: RigKind,
    /// Start pose in degrees, any of waist=DEG,shoulder=DEG,elbow=DEG; omitted joints
    /// keep the default start (waist -8, shoulder 38, elbow 277: the sensor about 20 mm
    /// above white paper, beyond line B, on the free side of line A).
    #[arg(long, value_name = "waist=DEG,shoulder=DEG,elbow=DEG")]
    pub start: Option<String>,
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
        let mut spec = self
            .sim
            .spec(parse_start("--start", self.start.as_deref())?)?;
        spec.rig = self.rig;
        spec.misplace_e_mm = self.misplace_e;
        if self.rig == RigKind::Analytic {
            // The analytic rig has continuous joints and the ideal sensor only.
            spec.backlash_half_steps = self.sim.backlash.unwrap_or(0);
            spec.sensor = self.sim.sensor.unwrap_or(SensorKind::Ideal);
        }
        spec.live = match (self.rig, &self.port) {
            (RigKind::Live, Some(port)) => Some(LiveSpec {
                port: port.clone(),
                sensor_port: self.sensor_port.clone(),
                config: match &self.live_settings {
                    Some(p) => coincide_live::LiveConfig::from_toml_file(p)?,
                    None => coincide_live::LiveConfig::default(),
                },
            }),
            (RigKind::Live, None) => None,
            _ if self.port.is_some() || self.sensor_port.is_some() => {
                return Err(CliError::bad_input(
                    "--port and --sensor-port are for --rig live",
                ))
            }
            _ => None,
        };
        Ok(spec)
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
                    write_text(out, &spec, &report).map_err(CliError::io("standard output"))?;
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

fn write_text(out: &mut dyn Write, spec: &RunSpec, r: &RunReport) -> std::io::Result<()> {
    let s = &spec.settings;
    let h = r.engine.trigger_height_mm;
    let d = s.arm.l3_mm + h;
    let fixed = Geometry::new(&s.arm, r.line_b_radial_mm, d)
        .fixed_point(r.engine.back_rotation_elbow_deg.to_radians());
    let sensor_text = match &r.sensor {
        SensorReport::Physical(p) => format!(
            "physical sensor over the artwork ({} dpi, {} on paper ρ {}), calibrated to fire at h = {h} mm, {} backend",
            p.artwork_dpi, p.ink, p.paper_reflectance, p.backend.name
        ),
        SensorReport::Live { readout, .. } => format!("the robot's sensor ({readout}), h = {h} mm"),
        SensorReport::Ideal { .. } => format!("ideal sensor (fires at h = {h} mm, D = L3 + h = {d} mm)"),
    };
    writeln!(
        out,
        "coincide init: {}, {sensor_text}, target {}",
        spec.rig.describe(),
        r.target
    )?;
    writeln!(
        out,
        "start        {}   sensor {:.2} mm above the surface",
        r.start,
        s.arm.sensor_face(&spec.start()).height_mm
    )?;
    for (i, y) in r.cycle_wrist_heights_mm.iter().enumerate() {
        let e = fixed
            .as_ref()
            .map(|f| format!("{:+12.4} µm from Y∞", 1000.0 * (y - f.y_g_mm)))
            .unwrap_or_default();
        writeln!(
            out,
            "  cycle {i}    step 2 ends on line B with W at Y = {y:.6} mm  {e}"
        )?;
    }
    writeln!(out, "final pose   {}", r.final_pose)?;
    writeln!(
        out,
        "wrist W      X = {:.4} mm   Y = {:.4} mm",
        r.wrist_mm.x, r.wrist_mm.y
    )?;
    writeln!(
        out,
        "fixed point  X = {:.4} mm   Y = {:.4} mm   (line B at K / cos δ = {:.4} mm; the estimate the engine reports)",
        r.fixed_point.wrist_mm.x, r.fixed_point.wrist_mm.y, r.line_b_radial_mm
    )?;
    match r.error_um {
        Some(e) => writeln!(
            out,
            "residual     x = {:+.4} µm   y = {:+.4} µm   (true wrist − fixed point, after {} cycles)",
            e.x, e.y, r.cycles
        )?,
        None => writeln!(
            out,
            "residual     unknown: a robot does not know its true pose (the final pose above is the engine's estimate)"
        )?,
    }
    writeln!(out, "offsets      {}   (registers + offsets = work-space angles; the registers count from power-on)", r.offsets.pose)?;
    let o = r.offsets.half_steps;
    writeln!(
        out,
        "             half-steps: waist {:+}  shoulder {:+}  elbow {:+}",
        o.waist, o.shoulder, o.elbow
    )?;
    writeln!(
        out,
        "engine       {} requests, {} seeks",
        r.requests, r.seeks
    )?;
    if let (Some(evaluations), Some(dispatches)) = (r.sensor_evaluations, r.sensor_dispatches) {
        let (what, batches) = if spec.rig == RigKind::Live {
            ("sensor reads", "serial round trips")
        } else {
            ("sensor evaluations", "batches")
        };
        writeln!(
            out,
            "rig          {} half-steps moved, {evaluations} {what} in {dispatches} {batches}, {:.3} s",
            r.half_steps_moved, r.wall_time_s
        )?;
    }
    Ok(())
}
