//! Replay: the recorded observations fed to an engine, its requests compared with the
//! recorded ones.

use coincide_arm::{ArmConfig, Joint, Joints};
use coincide_engine::{
    Action, Engine, EngineError, Observation, Outcome, Phase, Request, SeekOutcome, Until,
};

use crate::EventRow;

/// Where the engine's requests part from a recording's.
#[derive(Debug, Clone, PartialEq)]
pub struct Divergence {
    /// The request's number in the run.
    pub index: usize,
    /// The recorded phase and request there (`None`: the recording has no more).
    pub recorded: Option<(Phase, Request)>,
    /// The engine's (`None`: it finished or stopped instead).
    pub new: Option<(Phase, Request)>,
    /// The engine's pose estimate then (work-space angles).
    pub estimate: Option<Joints>,
    pub why: String,
}

/// How the engine's run ended under the replay.
#[derive(Debug, Clone, PartialEq)]
pub enum ReplayEnd {
    /// It finished with every recorded request matched.
    Finished(Outcome),
    /// It stopped with an error after the last recorded request.
    Failed(EngineError),
    /// It still had requests when the recording ended (an incomplete recording).
    RecordingEnded { next: (Phase, Request) },
    /// It parted from the recording.
    Diverged(Divergence),
}

/// The replay of a recording.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayReport {
    /// Requests that matched the recorded ones, in order from the first.
    pub matched: usize,
    pub recorded: usize,
    pub end: ReplayEnd,
}

/// Whether two requests agree: the same kind, joint and state, rotations within
/// `tolerance_rad`.
fn same(a: &Request, b: &Request, tolerance_rad: f64) -> bool {
    match (a, b) {
        (Request::Read, Request::Read) => true,
        (
            Request::Move {
                joint: ja,
                delta_rad: da,
            },
            Request::Move {
                joint: jb,
                delta_rad: db,
            },
        ) => ja == jb && (da - db).abs() <= tolerance_rad,
        (Request::Roll { delta_rad: da }, Request::Roll { delta_rad: db }) => {
            (da - db).abs() <= tolerance_rad
        }
        (Request::Seek(a), Request::Seek(b)) => {
            a.joint == b.joint
                && a.until == b.until
                && (a.delta_rad - b.delta_rad).abs() <= tolerance_rad
        }
        _ => false,
    }
}

/// Whether a row's observation follows from the previous one and its request: the
/// half-step fields are the registers rounded on `arm`; a read moves nothing; a move or
/// a seek turns only its joint, by its rotation (a move, an exhausted seek) or its
/// signed travel (a found seek) to within a half-step; a seek starts from the other
/// sensor state than the one it waits for and ends in the state its outcome says; a
/// read does not change the sensor state. `Err` says what does not follow.
pub(crate) fn follows(
    row: &EventRow,
    obs: &Observation,
    request: &Request,
    previous: Option<&Observation>,
    arm: &ArmConfig,
) -> Result<(), String> {
    let steps = arm.to_half_steps(&obs.registers);
    for (j, name, recorded) in [
        (
            Joint::Waist,
            "reg_waist_half_steps",
            row.reg_waist_half_steps,
        ),
        (
            Joint::Shoulder,
            "reg_shoulder_half_steps",
            row.reg_shoulder_half_steps,
        ),
        (
            Joint::Elbow,
            "reg_elbow_half_steps",
            row.reg_elbow_half_steps,
        ),
    ] {
        if steps.get(j) != recorded {
            return Err(format!(
                "{name} = {recorded}, but the registers in rad round to {} on the recorded arm",
                steps.get(j)
            ));
        }
    }
    let Some(prev) = previous else {
        return Ok(());
    };
    let (moved, by) = match *request {
        Request::Read | Request::Roll { .. } => (None, 0.0),
        Request::Move { joint, delta_rad } => (Some(joint), delta_rad),
        Request::Seek(seek) => (
            Some(seek.joint),
            match obs.seek {
                Some(SeekOutcome::Found { travel_rad }) => travel_rad.copysign(seek.delta_rad),
                _ => seek.delta_rad,
            },
        ),
    };
    for j in Joint::ALL {
        let change = obs.registers.get(j) - prev.registers.get(j);
        let (want, slack) = if moved == Some(j) {
            (by, 1.0 / arm.half_steps_per_rad.get(j) + 1e-9)
        } else {
            (0.0, 1e-12 + 1e-15 * prev.registers.get(j).abs())
        };
        let off = (change - want).abs();
        if off.is_nan() || off > slack {
            return Err(format!(
                "the {} register moved {change:+.9} rad, but the request turns it {want:+.9} rad: the recorded registers do not follow from the request",
                j.name()
            ));
        }
    }
    // The roll register: a roll turns it by its rotation within a roll half-step;
    // nothing else turns it. (A rig without a roll records none.)
    if let (Some(now), Some(before)) = (obs.roll_rad, prev.roll_rad) {
        let change = now - before;
        let (want, slack) = match *request {
            Request::Roll { delta_rad } => {
                (delta_rad, 1.0 / arm.wrist.roll_half_steps_per_rad() + 1e-9)
            }
            _ => (0.0, 1e-12 + 1e-15 * before.abs()),
        };
        let off = (change - want).abs();
        if off.is_nan() || off > slack {
            return Err(format!(
                "the roll register moved {change:+.9} rad, but the request turns it {want:+.9} rad: the recorded registers do not follow from the request"
            ));
        }
    } else if matches!(request, Request::Roll { .. }) {
        return Err("a roll's row and the one before need the roll register (reg_roll_rad)".into());
    }
    match *request {
        Request::Read if obs.fired != prev.fired => {
            Err("the sensor state changed on a read (nothing moved)".into())
        }
        Request::Seek(seek) => {
            let wanted = seek.until == Until::Fired;
            if prev.fired == wanted {
                return Err(format!(
                    "a seek until {} starts from that state already",
                    if wanted { "fired" } else { "released" }
                ));
            }
            let found = matches!(obs.seek, Some(SeekOutcome::Found { .. }));
            if obs.fired != (wanted == found) {
                return Err(format!(
                    "fired = {} after a seek until {} that {}",
                    u8::from(obs.fired),
                    if wanted { "fired" } else { "released" },
                    if found {
                        "found its edge"
                    } else {
                        "passed its whole travel"
                    }
                ));
            }
            Ok(())
        }
        _ => Ok(()),
    }
}

/// Feeds `events`' observations to `engine` (new, not yet started) and compares each of
/// its requests with the recorded one, rotations within `tolerance_rad`; each recorded
/// observation must also follow from its request (see the schema's *Replay*), or the
/// replay parts from the recording there.
pub fn replay(
    engine: &mut Engine,
    events: &[EventRow],
    arm: &ArmConfig,
    tolerance_rad: f64,
) -> ReplayReport {
    let mut observation = None;
    let mut i = 0;
    let diverged = |i: usize,
                    recorded: Option<(Phase, Request)>,
                    new: Option<(Phase, Request)>,
                    estimate: Option<Joints>,
                    why: String| ReplayReport {
        matched: i,
        recorded: events.len(),
        end: ReplayEnd::Diverged(Divergence {
            index: i,
            recorded,
            new,
            estimate,
            why,
        }),
    };
    loop {
        let recorded = events
            .get(i)
            .and_then(|r| Some((r.phase().ok()?, r.request().ok()?)));
        match engine.next(observation.as_ref()) {
            Err(e) => {
                if recorded.is_some() {
                    return diverged(
                        i,
                        recorded,
                        None,
                        engine.estimate(),
                        format!("the engine stopped: {e}"),
                    );
                }
                return ReplayReport {
                    matched: i,
                    recorded: events.len(),
                    end: ReplayEnd::Failed(e),
                };
            }
            Ok(Action::Done(outcome)) => {
                if recorded.is_some() {
                    return diverged(
                        i,
                        recorded,
                        None,
                        engine.estimate(),
                        "the engine finished, the recording goes on".into(),
                    );
                }
                return ReplayReport {
                    matched: i,
                    recorded: events.len(),
                    end: ReplayEnd::Finished(outcome),
                };
            }
            Ok(Action::Request { request, phase }) => {
                let Some(row) = events.get(i) else {
                    return ReplayReport {
                        matched: i,
                        recorded: events.len(),
                        end: ReplayEnd::RecordingEnded {
                            next: (phase, request),
                        },
                    };
                };
                let Some((rp, rr)) = recorded else {
                    return diverged(
                        i,
                        None,
                        Some((phase, request)),
                        engine.estimate(),
                        "the recorded row does not decode".into(),
                    );
                };
                if rp != phase || !same(&rr, &request, tolerance_rad) {
                    let why = if rp != phase {
                        "another phase".to_string()
                    } else {
                        "another request".to_string()
                    };
                    return diverged(
                        i,
                        Some((rp, rr)),
                        Some((phase, request)),
                        engine.estimate(),
                        why,
                    );
                }
                let checked = row
                    .observation()
                    .and_then(|o| follows(row, &o, &rr, observation.as_ref(), arm).map(|()| o));
                match checked {
                    Ok(o) => observation = Some(o),
                    Err(why) => {
                        return diverged(
                            i,
                            Some((rp, rr)),
                            Some((phase, request)),
                            engine.estimate(),
                            why,
                        )
                    }
                }
                i += 1;
            }
        }
    }
}
