//! Replay: the recorded observations fed to an engine, its requests compared with the
//! recorded ones.

use coincide_arm::Joints;
use coincide_engine::{Action, Engine, EngineError, Outcome, Phase, Request};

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
        (Request::Seek(a), Request::Seek(b)) => {
            a.joint == b.joint
                && a.until == b.until
                && (a.delta_rad - b.delta_rad).abs() <= tolerance_rad
        }
        _ => false,
    }
}

/// Feeds `events`' observations to `engine` (new, not yet started) and compares each of
/// its requests with the recorded one, rotations within `tolerance_rad`.
pub fn replay(engine: &mut Engine, events: &[EventRow], tolerance_rad: f64) -> ReplayReport {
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
                match row.observation() {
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
