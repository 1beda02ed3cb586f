//! What passes between the engine and a rig: requests, observations, phases, the outcome.

use coincide_arm::{Joint, Joints};
use serde::{Deserialize, Serialize};

/// What the engine asks a rig to do.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Request {
    /// Report the registers and the sensor state.
    Read,
    /// A pure rotation of one joint by `delta_rad`.
    Move { joint: Joint, delta_rad: f64 },
    /// Move as in `Move`, stopping at the first position where the sensor is in the
    /// state `until`, or at the end of the travel.
    Seek(Seek),
    /// A roll of the wrist by `delta_rad` (counter-clockwise seen from above), the
    /// joints and the pitch held: it turns the sensor package about the hand's vertical
    /// axis. The initialization never sends one; a calibration does. A rig without a
    /// roll refuses it ([`RigError::NoRoll`](crate::RigError::NoRoll)).
    Roll { delta_rad: f64 },
}

impl std::fmt::Display for Request {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Request::Read => write!(f, "read"),
            Request::Move { joint, delta_rad } => {
                write!(f, "move {joint} by {:+.4}°", delta_rad.to_degrees())
            }
            Request::Roll { delta_rad } => {
                write!(f, "roll the wrist by {:+.4}°", delta_rad.to_degrees())
            }
            Request::Seek(s) => write!(
                f,
                "seek {} at most {:+.4}° until {}",
                s.joint,
                s.delta_rad.to_degrees(),
                match s.until {
                    Until::Fired => "fired",
                    Until::Released => "released",
                }
            ),
        }
    }
}

/// A motion that stops when the sensor changes state.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Seek {
    pub joint: Joint,
    /// Signed travel bound.
    pub delta_rad: f64,
    pub until: Until,
}

/// The sensor state a seek stops at.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Until {
    /// The trigger output turns on (white surface within range).
    Fired,
    /// The trigger output turns off (a dark edge, or out of range).
    Released,
}

/// How a seek ended.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum SeekOutcome {
    /// The sensor reached the wanted state after `travel_rad` (unsigned).
    Found { travel_rad: f64 },
    /// The whole travel passed without it; the arm is at the end of the travel.
    Exhausted,
}

/// A rig's answer to a request.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Observation {
    /// Joint registers (rad), relative to the rig's register zero.
    pub registers: Joints,
    /// The sensor's trigger output.
    pub fired: bool,
    /// For a seek: how it ended.
    pub seek: Option<SeekOutcome>,
    /// The sensor's analog signal (V), where the rig reads one (a simulation, the
    /// sensor board).
    #[serde(default)]
    pub signal_v: Option<f64>,
    /// For a seek that found its state, where the rig reads the analog signal: the
    /// signal (V) at the half-step before the switch, the last position that held. With
    /// `signal_v` (the signal at the switch) it brackets where the signal crossed the
    /// trigger's threshold, which the engine locates between the two half-steps.
    #[serde(default)]
    pub signal_held_v: Option<f64>,
    /// The wrist roll's register (rad, from the rig's register zero), where the rig has
    /// a wrist roll.
    #[serde(default)]
    pub roll_rad: Option<f64>,
}

/// Which part of the procedure a request belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "phase", content = "cycle", rename_all = "snake_case")]
pub enum Phase {
    ReadStart,
    PreciseShoulderDown,
    PreciseElbowToHead,
    PreciseShoulderBack,
    PreciseElbowBack,
    /// Shoulder up before the waist's shoulder-down, if the precise procedure left the
    /// sensor fired.
    PreciseLift,
    WaistShoulderDown,
    WaistFindLineA,
    WaistOffset,
    /// Shoulder up (by at least A_r) before a step 1 that would otherwise start fired
    /// or too close to the trigger height.
    Lift(u32),
    Step1(u32),
    Step2(u32),
    BackShoulder(u32),
    BackElbow(u32),
    /// The signal guard's first look, with an uncertain start: the shoulder lifts the
    /// face a little and the signal is read again (a rise: the face is too low).
    ProbeUp,
    /// Backing off from an edge before reading it again (the number: the reading to
    /// come, from 2), when `edge_samples` > 1.
    Retreat(u32),
    /// Seeking the same edge again, from the same side (the number: the reading).
    Reread(u32),
}

impl std::fmt::Display for Phase {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Phase::ReadStart => write!(f, "reading the start pose"),
            Phase::PreciseShoulderDown => write!(f, "precise waist: shoulder down"),
            Phase::PreciseElbowToHead => write!(f, "precise waist: elbow to the head"),
            Phase::PreciseShoulderBack => write!(f, "precise waist: shoulder back"),
            Phase::PreciseElbowBack => write!(f, "precise waist: elbow back"),
            Phase::PreciseLift => write!(f, "precise waist: lifting the sensor clear"),
            Phase::WaistShoulderDown => write!(f, "waist: shoulder down until the sensor fires"),
            Phase::WaistFindLineA => write!(f, "waist: turning until line A"),
            Phase::WaistOffset => write!(f, "waist: offset back into the quadrant"),
            Phase::Lift(c) => write!(f, "cycle {c}: lifting the sensor clear before step 1"),
            Phase::Step1(c) => write!(f, "cycle {c}, step 1: shoulder down until the sensor fires"),
            Phase::Step2(c) => write!(f, "cycle {c}, step 2: elbow until line B"),
            Phase::BackShoulder(c) => write!(f, "cycle {c}, step 3: shoulder back rotation A_r"),
            Phase::BackElbow(c) => write!(f, "cycle {c}, step 3: elbow back rotation B_r"),
            Phase::ProbeUp => write!(f, "lifting the face a little to read the signal's trend"),
            Phase::Retreat(n) => write!(f, "backing off the edge before reading {n}"),
            Phase::Reread(n) => write!(f, "reading {n} of the edge"),
        }
    }
}

/// What the engine does next.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    Request { request: Request, phase: Phase },
    Done(Outcome),
}

/// The result of a completed initialization.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Outcome {
    /// Cycles after the first step 2.
    pub cycles: u32,
    /// The coincidence pose in work-space angles: the model's fixed point at the line B
    /// distance the waist offset gives.
    pub pose: Joints,
    /// W at that pose (X on line B, Y = Y_Wg^(∞)).
    pub wrist: coincide_arm::PlanePoint,
    /// The registers at the end.
    pub registers: Joints,
    /// What to add to the registers to get work-space angles.
    pub offsets: Joints,
    /// Line B's distance along the arm's plane, K / cos δ.
    pub line_b_radial_mm: f64,
    /// Requests sent, and of those the seeks.
    pub requests: u32,
    pub seeks: u32,
    /// Every edge the procedure read, in order, with its readings' spread.
    pub edges: Vec<EdgeReport>,
}

/// How one edge was read.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EdgeReport {
    /// The seek that found the edge.
    pub phase: Phase,
    pub joint: Joint,
    /// Readings taken, retries included.
    pub readings: u32,
    /// The spread (max − min) of the readings used (0 for one reading).
    pub spread_deg: f64,
}
