//! `coincide replay`: a recording fed back to the current engine, or re-simulated.

use std::io::Write;
use std::path::PathBuf;

use clap::{Args, ValueEnum};
use coincide_arm::{ArmConfig, Joints};
use coincide_engine::{Engine, EngineConfig, Phase, Request};
use coincide_record::{replay as replay_events, Recording, ReplayEnd};
use coincide_target::TargetDescriptor;
use serde_json::{json, Value};

use crate::init::{execute, RunSpec};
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
    pub backend: Option<crate::sensor::Backend>,
    /// Output format.
    #[arg(long, value_enum, default_value = "text")]
    pub format: Format,
}

fn parse<T: serde::de::DeserializeOwned>(
    r: &Recording,
    name: &str,
    text: &str,
) -> Result<T, CliError> {
    serde_json::from_str(text).map_err(|e| {
        CliError::bad_input(format!(
            "{}: '/config' attribute '{name}' is not a valid description: {e}",
            r.path.display()
        ))
    })
}

fn request_text(p: &Option<(Phase, Request)>) -> String {
    match p {
        Some((phase, request)) => format!("{phase}: {request}"),
        None => "nothing".into(),
    }
}

fn pose_deg(j: &Joints) -> Value {
    json!({"waist_deg": j.waist_rad.to_degrees(), "shoulder_deg": j.shoulder_rad.to_degrees(),
           "elbow_deg": j.elbow_rad.to_degrees()})
}

pub fn run(
    args: &ReplayArgs,
    verbose: bool,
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
    match args.rig {
        ReplayRig::Recorded => recorded(args, &rec, out),
        ReplayRig::Sim => resimulate(args, &rec, verbose, out, err),
    }
}

/// Writes `j` as JSON, or `text` as lines.
fn report(args: &ReplayArgs, out: &mut dyn Write, j: &Value, text: &str) -> Result<(), CliError> {
    let r = if args.format == Format::Json {
        writeln!(
            out,
            "{}",
            serde_json::to_string_pretty(j).unwrap_or_default()
        )
    } else {
        writeln!(out, "{text}")
    };
    r.map_err(CliError::io("standard output"))
}

fn recorded(args: &ReplayArgs, rec: &Recording, out: &mut dyn Write) -> Result<(), CliError> {
    let arm: ArmConfig = parse(rec, "arm_json", &rec.header.arm_json)?;
    let target: TargetDescriptor = parse(rec, "target_json", &rec.header.target_json)?;
    let engine: EngineConfig = parse(rec, "engine_json", &rec.header.engine_json)?;
    let s = rec.header.start_deg;
    let start = Joints::from_deg(s[0], s[1], s[2]);
    let mut engine = Engine::new(arm, &target, engine, start).map_err(|e| {
        CliError::bad_input(format!(
            "{}: the recorded configuration is refused: {e}",
            rec.path.display()
        ))
    })?;
    let tol = args.tolerance.to_radians();
    let rep = replay_events(&mut engine, &rec.events, tol);
    let name = rec.path.display();
    let incomplete = if rec.complete {
        ""
    } else {
        " (the recording is incomplete: its writer stopped before the run ended)"
    };
    let base = json!({"file": rec.path, "software": rec.software, "complete": rec.complete,
                      "recorded_requests": rep.recorded, "matched": rep.matched});
    let with = |mut j: Value, extra: Value| {
        if let (Some(o), Some(e)) = (j.as_object_mut(), extra.as_object()) {
            o.extend(e.clone());
        }
        j
    };
    let recorded_status = rec.result.as_ref().map(|r| r.status.as_str());
    let (ok, j, text) = match &rep.end {
        ReplayEnd::Diverged(d) => (
            false,
            with(
                base,
                json!({"status": "diverged", "index": d.index, "why": d.why,
                       "recorded": d.recorded.map(|(p, r)| json!({"phase": p, "request": r})),
                       "new": d.new.map(|(p, r)| json!({"phase": p, "request": r})),
                       "estimate": d.estimate.as_ref().map(pose_deg)}),
            ),
            format!(
                "{name}: diverges at request {}: {}\n  recorded: {}\n  engine:   {}\n  engine estimate: {}",
                d.index,
                d.why,
                request_text(&d.recorded),
                request_text(&d.new),
                d.estimate
                    .map(|e| format!(
                        "waist {:.4}°  shoulder {:.4}°  elbow {:.4}°",
                        e.waist_rad.to_degrees(),
                        e.shoulder_rad.to_degrees(),
                        e.elbow_rad.to_degrees()
                    ))
                    .unwrap_or_else(|| "none yet".into())
            ),
        ),
        ReplayEnd::RecordingEnded { next } => {
            // A complete recording that ran out: the run stopped on a rig error (its
            // failed request has no observation), or the recording lost rows.
            let rig_error = rec
                .result
                .as_ref()
                .filter(|r| r.status == "error")
                .map(|r| r.error.clone());
            let ok = !rec.complete || rig_error.is_some();
            let why = if !rec.complete {
                format!("matches: {} requests{incomplete}; the engine's next request would be {}", rep.matched, request_text(&Some(*next)))
            } else if let Some(e) = &rig_error {
                format!("matches: {} requests; the recorded run stopped there with an error of the rig ({e}) while answering {}", rep.matched, request_text(&Some(*next)))
            } else {
                format!("{name}: diverges at request {}: the recording ends, marked complete, but the engine goes on with {}", rep.matched, request_text(&Some(*next)))
            };
            (
                ok,
                with(
                    base,
                    json!({"status": if ok { "matches" } else { "diverged" },
                           "next": {"phase": next.0, "request": next.1}, "recorded_error": rig_error}),
                ),
                why,
            )
        }
        ReplayEnd::Failed(e) => {
            let recorded_error = rec.result.as_ref().map(|r| r.error.as_str());
            let ok = recorded_error.is_none_or(|r| r == e.to_string());
            let text = if ok {
                format!(
                    "matches: {} requests; the engine stops as recorded: {e}{incomplete}",
                    rep.matched
                )
            } else {
                format!(
                    "{name}: the requests match ({}) but the engine now stops with: {e}\n  recorded: {}",
                    rep.matched,
                    recorded_error.unwrap_or("")
                )
            };
            (
                ok,
                with(
                    base,
                    json!({"status": if ok { "matches" } else { "diverged" }, "error": e.to_string(),
                           "recorded_error": recorded_error}),
                ),
                text,
            )
        }
        ReplayEnd::Finished(outcome) => {
            let recorded: Option<Value> = rec
                .result
                .as_ref()
                .and_then(|r| serde_json::from_str(&r.outcome_json).ok());
            let differs = compare_outcome(recorded.as_ref(), outcome, tol);
            let ok = differs.is_empty() && recorded_status != Some("error");
            let text = if ok {
                format!(
                    "matches: {} requests; the result agrees (pose and offsets within {}°){incomplete}",
                    rep.matched, args.tolerance
                )
            } else if recorded_status == Some("error") {
                format!(
                    "{name}: the requests match ({}) but the engine now finishes; the recorded run stopped with: {}",
                    rep.matched,
                    rec.result.as_ref().map_or("", |r| r.error.as_str())
                )
            } else {
                format!(
                    "{name}: the requests match ({}) but the result differs: {}",
                    rep.matched,
                    differs.join("; ")
                )
            };
            (
                ok,
                with(
                    base,
                    json!({"status": if ok { "matches" } else { "diverged" }, "differences": differs,
                           "pose": pose_deg(&outcome.pose), "offsets": pose_deg(&outcome.offsets)}),
                ),
                text,
            )
        }
    };
    report(args, out, &j, &text)?;
    if ok {
        Ok(())
    } else {
        Err(CliError::failed(format!(
            "{name} does not replay: see the report above"
        )))
    }
}

/// The differences between a recorded outcome (JSON) and a new one, beyond `tol` (rad).
fn compare_outcome(
    recorded: Option<&Value>,
    outcome: &coincide_engine::Outcome,
    tol: f64,
) -> Vec<String> {
    let Some(r) = recorded else {
        return vec!["the recording has no outcome to compare with".into()];
    };
    let mut differs = Vec::new();
    for (name, new) in [("pose", &outcome.pose), ("offsets", &outcome.offsets)] {
        for (key, v) in [
            ("waist_rad", new.waist_rad),
            ("shoulder_rad", new.shoulder_rad),
            ("elbow_rad", new.elbow_rad),
        ] {
            match r[name][key].as_f64() {
                Some(x) if (x - v).abs() <= tol => {}
                Some(x) => differs.push(format!("{name}.{key}: recorded {x:.12}, now {v:.12} rad")),
                None => differs.push(format!("{name}.{key}: not in the recorded outcome")),
            }
        }
    }
    differs
}

fn resimulate(
    args: &ReplayArgs,
    rec: &Recording,
    verbose: bool,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<(), CliError> {
    if rec.header.run_json.trim().is_empty() || rec.header.run_json.trim() == "{}" {
        return Err(CliError::bad_input(format!(
            "{}: the recording has no run description ('/config' attribute 'run_json'), so it cannot be simulated again; replay its observations instead (without --rig)",
            rec.path.display()
        )));
    }
    let mut spec: RunSpec = parse(rec, "run_json", &rec.header.run_json)?;
    if spec.rig == crate::init::RigKind::Live {
        return Err(CliError::bad_input(format!(
            "{}: a run on a robot cannot be simulated again from its configuration (the true start pose is unknown); replay its observations instead (without --rig)",
            rec.path.display()
        )));
    }
    if let Some(b) = args.backend {
        spec.backend = b;
    }
    let recorded: Value = rec
        .result
        .as_ref()
        .and_then(|r| serde_json::from_str(&r.summary_json).ok())
        .ok_or_else(|| {
            CliError::bad_input(format!(
                "{}: the recording has no result to compare with (it is incomplete, or has no '/result' summary_json)",
                rec.path.display()
            ))
        })?;
    let mut sink = Vec::new();
    let new = match execute(&spec, Format::Json, None, verbose, &mut sink, err) {
        Ok(j) => j,
        Err(e) => json!({"status": "error", "error": e.to_string()}),
    };
    let mut differs = Vec::new();
    if recorded["status"] != new["status"] {
        differs.push(format!(
            "status: recorded {}, now {} {}",
            recorded["status"], new["status"], new["error"]
        ));
    } else if recorded["status"] == "ok" {
        for j in ["waist", "shoulder", "elbow"] {
            let (a, b) = (
                &recorded["registers"]["half_steps"][j],
                &new["registers"]["half_steps"][j],
            );
            if a != b {
                differs.push(format!(
                    "final {j} register: recorded {a}, now {b} half-steps"
                ));
            }
            let key = format!("{j}_deg");
            if let (Some(a), Some(b)) = (
                recorded["final_pose"][&key].as_f64(),
                new["final_pose"][&key].as_f64(),
            ) {
                if (a - b).abs() > args.tolerance {
                    differs.push(format!("final pose {j}: recorded {a:.9}°, now {b:.9}°"));
                }
            }
        }
        for axis in ["x", "y"] {
            if let (Some(a), Some(b)) = (
                recorded["error_um"][axis].as_f64(),
                new["error_um"][axis].as_f64(),
            ) {
                if (a - b).abs() > args.tolerance_um {
                    differs.push(format!(
                        "wrist residual {axis}: recorded {a:+.3} µm, now {b:+.3} µm"
                    ));
                }
            }
        }
    } else if recorded["error"] != new["error"] {
        differs.push(format!(
            "error: recorded {}, now {}",
            recorded["error"], new["error"]
        ));
    }
    let ok = differs.is_empty();
    let j = json!({"file": rec.path, "rig": "sim", "status": if ok { "matches" } else { "differs" },
                   "differences": differs, "tolerance_deg": args.tolerance,
                   "tolerance_um": args.tolerance_um, "recorded": recorded, "new": new});
    let text = if ok {
        format!(
            "matches: the simulation of the recorded configuration ends as recorded (registers to the half-step, pose within {}°, wrist within {} µm)",
            args.tolerance, args.tolerance_um
        )
    } else {
        format!(
            "{}: the simulation differs from the recording:\n  {}",
            rec.path.display(),
            differs.join("\n  ")
        )
    };
    report(args, out, &j, &text)?;
    if ok {
        Ok(())
    } else {
        Err(CliError::failed(format!(
            "{} does not re-simulate as recorded",
            rec.path.display()
        )))
    }
}
