//! The initialization procedure as a state machine that does no I/O.
//!
//! Call [`Engine::next`] with `None` first, then with the [`Observation`] that answers
//! each [`Request`] it returns, until it returns [`Action::Done`]. Every request carries
//! the [`Phase`] it belongs to, for logs and recordings.
//!
//! The engine keeps an estimate of the arm's pose in work-space angles: the operator's
//! start estimate plus the register changes, corrected at each fix the sensor gives
//! (waist at line A, W at height D after step 1, W on line B after step 2). Every motion
//! is checked against that estimate before it is sent: joint limits, and the lowest
//! height the sensor face would reach.

use coincide_arm::{lowest_sin, wrap_pi, ArmConfig, ConfigError, Joint, Joints};
use coincide_target::{Side, TargetDescriptor};
use serde::{Deserialize, Serialize};

use crate::model::{from_vertical_rad, Geometry, ModelError};

/// The engine's settings. Angles in degrees (they come from files and the command line).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EngineConfig {
    /// Sensor face height above the standard background at which the sensor fires (h);
    /// the wrist is then at D = L3 + h.
    pub trigger_height_mm: f64,
    /// Shoulder/elbow cycles after the first step 2 (the report: two or three suffice).
    pub cycles: u32,
    /// Step 3's shoulder back rotation A_r (up, away from the surface).
    pub back_rotation_shoulder_deg: f64,
    /// Step 3's elbow back rotation B_r (outward, away from line B).
    pub back_rotation_elbow_deg: f64,
    /// Waist offset δ back into the start quadrant after line A is found.
    pub waist_offset_deg: f64,
    /// Run the report's precise waist procedure (section 4) before the waist search.
    pub precise_waist: bool,
    /// No motion may take the sensor face lower than this above the surface.
    pub min_clearance_mm: f64,
    /// The lowest face height at which the sensor still sees white: the near end of its
    /// detection window (a converging sensor reads white as dark closer than that; 0 for
    /// the report's ideal sensor). Step 2 must keep the face above it, or the sensor
    /// releases over white and reports a false line B: the start check and every step 2
    /// refuse a path below it.
    pub sensing_floor_mm: f64,
    /// Travel bound of the waist search for line A.
    pub waist_search_deg: f64,
    /// How far past the expected line B step 2 may travel before it gives up.
    pub line_b_overshoot_mm: f64,
    /// Highest sensor face height accepted at the start (the report: 1 to 5 cm).
    pub max_start_height_mm: f64,
    /// Before each step 1 the sensor face must be this far above the trigger height,
    /// or the shoulder lifts it there first (by at least A_r).
    pub lift_clearance_mm: f64,
    /// Readings of every edge the seeks find (1: the report's single seek). With more,
    /// the engine backs the joint off by `edge_retreat_deg`, seeks the edge again from
    /// the same side, and uses the mean once the last `edge_samples` readings agree
    /// within `edge_tolerance_deg`.
    pub edge_samples: u32,
    /// The largest spread (max − min) of the last `edge_samples` readings accepted.
    pub edge_tolerance_deg: f64,
    /// Extra readings allowed while the spread exceeds the tolerance. A reading that
    /// makes the spread grow stops the run at once: the edge (or the arm) is not holding.
    pub edge_retries: u32,
    /// How far the joint backs off from an edge before it reads it again; more than the
    /// sensor's hysteresis, so that it reads the near side again.
    pub edge_retreat_deg: f64,
    /// How far the true start may lie from the start estimate, per joint (waist,
    /// shoulder, elbow; deg). 0 (the default): the estimate is exact. Otherwise every
    /// check holds for every pose still consistent with what the sensor has said (a box
    /// around the estimate, narrowed at each fix), and step 1 descends in seeks each safe
    /// for the lowest such pose, until the sensor fires.
    pub start_uncertainty_deg: [f64; 3],
    /// Where a person sets the hand by eye (`init --rig live` without `--start` starts
    /// from it; `study tolerance` draws its true starts over it).
    pub start_region: crate::StartRegion,
    /// How far below the trigger height a working sensor may still not have fired, and
    /// how far above it may fire (mm): what "not fired" and "fired" tell the engine
    /// about the face's height, with an uncertain start.
    pub trigger_margin_mm: f64,
}

impl Default for EngineConfig {
    fn default() -> Self {
        Self {
            trigger_height_mm: 8.0,
            cycles: 3,
            back_rotation_shoulder_deg: 2.0,
            back_rotation_elbow_deg: 5.0,
            waist_offset_deg: 5.0,
            precise_waist: false,
            min_clearance_mm: 1.0,
            sensing_floor_mm: 0.0,
            waist_search_deg: 30.0,
            line_b_overshoot_mm: 10.0,
            max_start_height_mm: 60.0,
            lift_clearance_mm: 2.0,
            edge_samples: 1,
            edge_tolerance_deg: 0.2,
            edge_retries: 3,
            edge_retreat_deg: 1.0,
            start_uncertainty_deg: [0.0; 3],
            start_region: crate::StartRegion::default(),
            trigger_margin_mm: 0.3,
        }
    }
}

impl EngineConfig {
    /// Checks every value; the error names the parameter, its value and the valid range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let ranges: [(&str, f64, f64, f64); 19] = [
            (
                "engine.edge_samples",
                f64::from(self.edge_samples),
                1.0,
                20.0,
            ),
            (
                "engine.edge_tolerance_deg",
                self.edge_tolerance_deg,
                0.0,
                10.0,
            ),
            (
                "engine.edge_retries",
                f64::from(self.edge_retries),
                0.0,
                20.0,
            ),
            ("engine.edge_retreat_deg", self.edge_retreat_deg, 0.01, 10.0),
            (
                "engine.lift_clearance_mm",
                self.lift_clearance_mm,
                0.0,
                50.0,
            ),
            (
                "engine.trigger_height_mm",
                self.trigger_height_mm,
                0.5,
                100.0,
            ),
            (
                "engine.back_rotation_shoulder_deg",
                self.back_rotation_shoulder_deg,
                0.0,
                30.0,
            ),
            (
                "engine.back_rotation_elbow_deg",
                self.back_rotation_elbow_deg,
                0.0,
                30.0,
            ),
            ("engine.waist_offset_deg", self.waist_offset_deg, 0.1, 45.0),
            (
                "engine.min_clearance_mm",
                self.min_clearance_mm,
                -1000.0,
                self.trigger_height_mm,
            ),
            ("engine.waist_search_deg", self.waist_search_deg, 0.1, 180.0),
            (
                "engine.line_b_overshoot_mm",
                self.line_b_overshoot_mm,
                0.0,
                100.0,
            ),
            (
                "engine.max_start_height_mm",
                self.max_start_height_mm,
                self.trigger_height_mm,
                500.0,
            ),
            ("engine.cycles", f64::from(self.cycles), 0.0, 50.0),
            // After the trigger height, which bounds it.
            (
                "engine.sensing_floor_mm",
                self.sensing_floor_mm,
                0.0,
                self.trigger_height_mm,
            ),
            (
                "engine.start_uncertainty_deg[0]",
                self.start_uncertainty_deg[0],
                0.0,
                45.0,
            ),
            (
                "engine.start_uncertainty_deg[1]",
                self.start_uncertainty_deg[1],
                0.0,
                45.0,
            ),
            (
                "engine.start_uncertainty_deg[2]",
                self.start_uncertainty_deg[2],
                0.0,
                45.0,
            ),
            (
                "engine.trigger_margin_mm",
                self.trigger_margin_mm,
                0.0,
                self.trigger_height_mm,
            ),
        ];
        self.start_region.validate()?;
        for (name, value, lo, hi) in ranges {
            if !(value.is_finite() && (lo..=hi).contains(&value)) {
                let why = if name == "engine.min_clearance_mm" {
                    format!(
                        "must lie in [{lo}, {hi}] mm: below the trigger height \
                         (engine.trigger_height_mm = {hi} mm)"
                    )
                } else {
                    format!("must lie in [{lo}, {hi}]")
                };
                return Err(ConfigError::out_of_range(name, value, why));
            }
        }
        Ok(())
    }
}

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
}

impl std::fmt::Display for Request {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Request::Read => write!(f, "read"),
            Request::Move { joint, delta_rad } => {
                write!(f, "move {joint} by {:+.4}°", delta_rad.to_degrees())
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
#[derive(Debug, Clone, PartialEq, Serialize)]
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
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EdgeReport {
    /// The seek that found the edge.
    pub phase: Phase,
    pub joint: Joint,
    /// Readings taken, retries included.
    pub readings: u32,
    /// The spread (max − min) of the readings used (0 for one reading).
    pub spread_deg: f64,
}

/// Why the engine stopped. The `Start*` kinds are problems with the start pose or the
/// settings, found before any motion.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum EngineError {
    #[error(transparent)]
    Config(#[from] ConfigErrorText),
    #[error("start pose: {0}")]
    StartOutsideLimits(coincide_arm::LimitError),
    #[error("start pose: the sensor face is {height_mm:.2} mm above the surface; start between {min_mm} and {max_mm} mm (the report: one to five centimetres)")]
    StartHeight {
        height_mm: f64,
        min_mm: f64,
        max_mm: f64,
    },
    #[error("start pose: the forearm is {from_vertical_deg:.2}° from vertical; step 2 would take the sensor face to {predicted_height_mm:.2} mm (minimum {clearance_mm:.2} mm: the clearance, or the sensor's sensing floor). Start within B_o = {tolerance_deg:.2}° of vertical (cos⁻¹((L2 − h + clearance)/L2) for h = {h_mm} mm; the report's B_o, with no clearance, is {report_tolerance_deg:.2}°)")]
    StartOutsideTolerance {
        from_vertical_deg: f64,
        predicted_height_mm: f64,
        clearance_mm: f64,
        tolerance_deg: f64,
        h_mm: f64,
        report_tolerance_deg: f64,
    },
    #[error("start pose: the waist is at {waist_deg:.2}°, {side}; start over the white surface on the side of line A away from the target body, within {search_deg}°")]
    StartWrongSide {
        waist_deg: f64,
        side: &'static str,
        search_deg: f64,
    },
    #[error("start pose: after step 1 the hand would be {radial_mm:.1} mm from the waist axis, not beyond line B at {line_b_mm:.1} mm; start over the white surface beyond line B")]
    StartInsideLineB { radial_mm: f64, line_b_mm: f64 },
    #[error("start pose: {0}")]
    StartUnreachable(ModelError),
    #[error("the sensor was already fired before {phase}; lift the sensor clear (a larger A_r) before a seek")]
    AlreadyFired { phase: Phase },
    #[error(
        "{phase}: no trigger within the travel of {travel_deg:.2}°; the arm is left where it is"
    )]
    NoTrigger { phase: Phase, travel_deg: f64 },
    #[error("refusing {phase}: before line B it would take the sensor face to {predicted_height_mm:.2} mm, below its sensing floor {floor_mm:.2} mm (the near end of its detection window: there white reads dark, a false line B); the forearm is {from_vertical_deg:.2}° from vertical, tolerance B_o = {tolerance_deg:.2}°")]
    WouldLoseSight {
        phase: Phase,
        predicted_height_mm: f64,
        floor_mm: f64,
        from_vertical_deg: f64,
        tolerance_deg: f64,
    },
    #[error("refusing {phase}: it would take the sensor face to {predicted_height_mm:.2} mm above the surface (minimum {clearance_mm} mm); the forearm is {from_vertical_deg:.2}° from vertical, tolerance B_o = {tolerance_deg:.2}°")]
    WouldCollide {
        phase: Phase,
        predicted_height_mm: f64,
        clearance_mm: f64,
        from_vertical_deg: f64,
        tolerance_deg: f64,
    },
    #[error("refusing {phase}: {limit}")]
    WouldExceedLimits {
        phase: Phase,
        limit: coincide_arm::LimitError,
    },
    #[error("{phase}: after backing off {retreat_deg}° the sensor still reads the far side of the edge; raise engine.edge_retreat_deg above the sensor's hysteresis")]
    EdgeNotCleared { phase: Phase, retreat_deg: f64 },
    #[error("{phase}: the last {samples} readings of the edge spread over {spread_deg:.4}° (tolerance {tolerance_deg}°) after {readings} readings: {why}; the arm is left at the last reading")]
    EdgeUnrepeatable {
        phase: Phase,
        samples: u32,
        readings: u32,
        spread_deg: f64,
        tolerance_deg: f64,
        why: &'static str,
    },
    #[error("{phase}: the model has no answer: {source}")]
    Model { phase: Phase, source: ModelError },
    /// What the sensor said contradicts every pose the start allows.
    #[error("{phase}: {why}; the arm is left where it is")]
    Contradiction { phase: Phase, why: String },
    /// No motion is safe for every pose the start allows.
    #[error("start pose: {why}")]
    StartRegion { why: String },
    #[error("protocol error: {0}")]
    Protocol(&'static str),
}

impl EngineError {
    /// Whether the error is in the start pose or the settings (a user's input), not in
    /// what happened during the run.
    pub fn is_bad_input(&self) -> bool {
        matches!(
            self,
            EngineError::Config(_)
                | EngineError::StartOutsideLimits(_)
                | EngineError::StartHeight { .. }
                | EngineError::StartOutsideTolerance { .. }
                | EngineError::StartWrongSide { .. }
                | EngineError::StartInsideLineB { .. }
                | EngineError::StartUnreachable(_)
                | EngineError::StartRegion { .. }
        )
    }
}

/// A configuration error as text (so that [`EngineError`] stays `Clone + PartialEq`).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct ConfigErrorText(pub String);

impl From<ConfigError> for EngineError {
    fn from(e: ConfigError) -> Self {
        EngineError::Config(ConfigErrorText(e.to_string()))
    }
}

/// The initialization engine.
#[derive(Debug, Clone)]
pub struct Engine {
    arm: ArmConfig,
    config: EngineConfig,
    /// The nominal target, and from it line A's azimuth (rad), K and the body's side.
    target: TargetDescriptor,
    line_a_azimuth_rad: f64,
    k_mm: f64,
    side: Side,
    /// Work-space angles = registers + offset.
    offset: Joints,
    start_estimate: Joints,
    last: Option<Observation>,
    awaiting: Option<Phase>,
    finished: bool,
    requests: u32,
    seeks: u32,
    /// The last seek sent: its travel bound for the error message, its joint, direction
    /// and state for the rereads.
    last_seek: Option<Seek>,
    /// The edge being read again, when `edge_samples` > 1.
    edge: Option<EdgeReadings>,
    /// The accepted reading (mean register, rad) of the edge just read, for its fix.
    edge_register: Option<(Joint, f64)>,
    edges: Vec<EdgeReport>,
    /// Half-widths of the box of work-space poses still consistent with the
    /// observations, around the estimate (rad; 0: the estimate is exact).
    spread: Joints,
    /// Step-1 seeks sent in the current descent (an uncertain start descends in several).
    descents: u32,
    /// Since the last step 1 fired, with an uncertain start: the face's height there
    /// (its lowest, mm), which ties the shoulder to the elbow until the shoulder moves.
    fired_face_mm: Option<f64>,
    /// At the start of an uncertain descent: the signal (V) and the estimate's face
    /// height (mm), to tell a silent sensor from a high start.
    descent_start: Option<(f64, f64)>,
}

/// What an answer to an edge seek leads to.
#[derive(Debug)]
enum EdgeStep {
    /// The next request of the readings.
    Request(Action),
    /// The edge is read: go on as after this phase's seek.
    Done(Phase),
}

/// The readings of one edge so far.
#[derive(Debug, Clone)]
struct EdgeReadings {
    phase: Phase,
    seek: Seek,
    /// The joint's register at the edge, per reading (rad).
    readings: Vec<f64>,
    /// The spread of the previous window of readings, once there was one.
    last_spread: Option<f64>,
}

impl Engine {
    /// An engine for `arm` and the nominal `target`, starting from the operator's
    /// estimate of the pose (work-space angles).
    pub fn new(
        arm: ArmConfig,
        target: &TargetDescriptor,
        config: EngineConfig,
        start_estimate: Joints,
    ) -> Result<Self, EngineError> {
        arm.validate()?;
        target.validate()?;
        config.validate()?;
        // D and K must be within the arm's reach, or no step 1 / step 2 can end.
        let reach = arm.l1_mm + arm.l2_mm;
        let d = arm.l3_mm + config.trigger_height_mm;
        if (d - arm.h_mm).abs() >= reach {
            return Err(ConfigError::out_of_range(
                "engine.trigger_height_mm",
                config.trigger_height_mm,
                format!(
                    "the wrist must reach D = L3 + h = {d} mm: h in (0, {:.1}) mm",
                    arm.h_mm + reach - arm.l3_mm
                ),
            )
            .into());
        }
        let max_radial = (reach * reach - (d - arm.h_mm).powi(2)).sqrt();
        let k_eff = target.line_b.k_mm / config.waist_offset_deg.to_radians().cos();
        if k_eff >= max_radial {
            return Err(ConfigError::out_of_range(
                "target.line_b.k_mm",
                target.line_b.k_mm,
                format!(
                    "line B at K / cos δ = {k_eff:.1} mm must be within the arm's reach at wrist \
                     height D = {d} mm: K in (0, {:.1}) mm",
                    max_radial * config.waist_offset_deg.to_radians().cos()
                ),
            )
            .into());
        }
        if !start_estimate.is_finite() {
            return Err(EngineError::Config(ConfigErrorText(format!(
                "start pose = {start_estimate:?}: every angle must be a finite number"
            ))));
        }
        Ok(Self {
            arm,
            config,
            target: target.clone(),
            line_a_azimuth_rad: target.line_a.azimuth_deg.to_radians(),
            k_mm: target.line_b.k_mm,
            side: target.line_a.body_side,
            offset: Joints::default(),
            start_estimate,
            last: None,
            awaiting: None,
            finished: false,
            requests: 0,
            seeks: 0,
            last_seek: None,
            edge: None,
            edge_register: None,
            edges: Vec::new(),
            spread: Joints::default(),
            descents: 0,
            fired_face_mm: None,
            descent_start: None,
        })
    }

    pub fn config(&self) -> &EngineConfig {
        &self.config
    }

    /// The wrist height at which the sensor fires, D = L3 + h.
    pub fn d_mm(&self) -> f64 {
        self.arm.l3_mm + self.config.trigger_height_mm
    }

    /// The tolerance B_o on the forearm's angle from vertical (rad), with the clearance.
    pub fn tolerance_rad(&self) -> f64 {
        Geometry::elbow_tolerance_rad(
            self.arm.l2_mm,
            self.config.trigger_height_mm - self.step2_floor_mm(),
        )
    }

    /// The lowest face height step 2 may reach: the clearance, or the sensing floor
    /// where the sensor has one (0 = none).
    fn step2_floor_mm(&self) -> f64 {
        if self.config.sensing_floor_mm > 0.0 {
            self.config
                .min_clearance_mm
                .max(self.config.sensing_floor_mm)
        } else {
            self.config.min_clearance_mm
        }
    }

    /// The current pose estimate in work-space angles.
    pub fn estimate(&self) -> Option<Joints> {
        self.last.map(|o| o.registers + self.offset)
    }

    /// The estimate and the half-widths of the box of poses still consistent with the
    /// observations (rad; zero where the start is certain), once there is an estimate.
    pub fn consistent(&self) -> Option<(Joints, Joints)> {
        self.estimate().map(|e| (e, self.spread))
    }

    /// The waist offset δ (rad) of a waist angle from line A's direction.
    fn waist_from_line_a(&self, waist_rad: f64) -> f64 {
        wrap_pi(waist_rad - self.line_a_azimuth_rad)
    }

    /// The model geometry at the arm's current waist angle.
    fn geometry_at(&self, pose: &Joints) -> Geometry {
        let k = self.k_mm / self.waist_from_line_a(pose.waist_rad).cos();
        Geometry::new(&self.arm, k, self.d_mm())
    }

    /// Advances the procedure with the answer to the previous request (`None` at first).
    pub fn next(&mut self, observation: Option<&Observation>) -> Result<Action, EngineError> {
        if self.finished {
            return Err(EngineError::Protocol("the procedure has already finished"));
        }
        let phase = match (self.awaiting, observation) {
            (None, None) => return Ok(self.request(Request::Read, Phase::ReadStart)),
            (None, Some(_)) => return Err(EngineError::Protocol("observation before any request")),
            (Some(_), None) => {
                return Err(EngineError::Protocol(
                    "a request is awaiting its observation",
                ))
            }
            (Some(phase), Some(obs)) => {
                if !obs.registers.is_finite() {
                    return Err(EngineError::Protocol(
                        "the rig reported non-finite registers",
                    ));
                }
                self.last = Some(*obs);
                phase
            }
        };
        // The observation is now `self.last`.
        self.after(phase)
    }

    fn request(&mut self, request: Request, phase: Phase) -> Action {
        self.requests += 1;
        if matches!(request, Request::Seek(_)) {
            self.seeks += 1;
        }
        self.awaiting = Some(phase);
        Action::Request { request, phase }
    }

    fn last(&self) -> Result<Observation, EngineError> {
        self.last.ok_or(EngineError::Protocol("no observation yet"))
    }

    fn pose(&self) -> Result<Joints, EngineError> {
        Ok(self.last()?.registers + self.offset)
    }

    /// Sets the estimate of one joint to a known work-space angle: the angle at the
    /// accepted reading of the edge just read, or else at the current registers.
    fn fix(&mut self, joint: Joint, ws_rad: f64) -> Result<(), EngineError> {
        let reg = match self.edge_register.take() {
            Some((j, reading)) if j == joint => reading,
            _ => self.last()?.registers.get(joint),
        };
        self.offset.set(joint, ws_rad - reg);
        Ok(())
    }

    fn found(&self, phase: Phase) -> Result<(), EngineError> {
        match self.last()?.seek {
            Some(SeekOutcome::Found { .. }) => Ok(()),
            Some(SeekOutcome::Exhausted) => Err(EngineError::NoTrigger {
                phase,
                travel_deg: self
                    .last_seek
                    .map_or(0.0, |s| s.delta_rad.abs().to_degrees()),
            }),
            None => Err(EngineError::Protocol(
                "a seek was answered without a seek outcome",
            )),
        }
    }

    fn after(&mut self, phase: Phase) -> Result<Action, EngineError> {
        // With an uncertain start, a step 1 that ran out without firing narrowed the
        // poses the start allows (the face is still above the trigger height): descend on.
        let descent = matches!(
            phase,
            Phase::PreciseShoulderDown | Phase::WaistShoulderDown | Phase::Step1(_)
        );
        if descent && self.uncertain() && self.last()?.seek == Some(SeekOutcome::Exhausted) {
            self.check_signal_rose(phase)?;
            self.not_fired(phase)?;
            return self.step1(phase);
        }
        if descent {
            self.descents = 0;
            self.descent_start = None;
        }
        // An edge seek's answer goes through the edge readings first.
        let phase = match self.read_edge(phase)? {
            EdgeStep::Request(action) => return Ok(action),
            EdgeStep::Done(phase) => phase,
        };
        match phase {
            Phase::ReadStart => {
                self.offset = self.start_estimate - self.last()?.registers;
                let u = self.config.start_uncertainty_deg;
                self.spread = Joints::from_deg(u[0], u[1], u[2]);
                self.check_start()?;
                if self.config.precise_waist {
                    self.step1(Phase::PreciseShoulderDown)
                } else {
                    self.step1(Phase::WaistShoulderDown)
                }
            }
            Phase::PreciseShoulderDown => {
                self.after_step1(phase)?;
                self.step2(Phase::PreciseElbowToHead)
            }
            Phase::PreciseElbowToHead => {
                self.after_step2(phase)?;
                self.motion(Phase::PreciseShoulderBack, Joint::Shoulder, self.a_r())
            }
            Phase::PreciseShoulderBack => {
                self.motion(Phase::PreciseElbowBack, Joint::Elbow, self.b_r())
            }
            Phase::PreciseElbowBack => self.lift_then(Phase::PreciseLift, Phase::WaistShoulderDown),
            Phase::PreciseLift => self.step1(Phase::WaistShoulderDown),
            Phase::WaistShoulderDown => {
                self.after_step1(phase)?;
                let travel = self.side.sign() * self.config.waist_search_deg.to_radians();
                self.seek(Phase::WaistFindLineA, Joint::Waist, travel, Until::Released)
            }
            Phase::WaistFindLineA => {
                self.found(phase)?;
                // The sensor is on line A: at radius R, line A lies at azimuth
                // α + side·asin(e/R) (the report's Figure 5).
                let pose = self.pose()?;
                let radius = self.arm.wrist(&pose).radial_mm;
                // The target's validation keeps |e| < K/2 < R, so the crossing exists.
                let azimuth = self
                    .target
                    .line_a_azimuth_at_radius(radius)
                    .unwrap_or(self.line_a_azimuth_rad);
                self.fix(Joint::Waist, azimuth)?;
                self.spread.waist_rad = 0.0;
                let delta = -self.side.sign() * self.config.waist_offset_deg.to_radians();
                self.motion(Phase::WaistOffset, Joint::Waist, delta)
            }
            Phase::WaistOffset => self.lift_then(Phase::Lift(0), Phase::Step1(0)),
            Phase::Lift(c) => self.step1(Phase::Step1(c)),
            Phase::Step1(c) => {
                self.after_step1(phase)?;
                self.step2(Phase::Step2(c))
            }
            Phase::Step2(c) => {
                self.after_step2(phase)?;
                if c >= self.config.cycles {
                    return self.finish();
                }
                self.motion(Phase::BackShoulder(c + 1), Joint::Shoulder, self.a_r())
            }
            Phase::BackShoulder(c) => self.motion(Phase::BackElbow(c), Joint::Elbow, self.b_r()),
            Phase::BackElbow(c) => self.lift_then(Phase::Lift(c), Phase::Step1(c)),
            Phase::Retreat(n) => self.reread(n),
            Phase::Reread(_) => Err(EngineError::Protocol("a reread outside an edge reading")),
        }
    }

    /// The seeks that find an edge the procedure fixes a joint on.
    fn is_edge_seek(phase: Phase) -> bool {
        matches!(
            phase,
            Phase::PreciseShoulderDown
                | Phase::PreciseElbowToHead
                | Phase::WaistShoulderDown
                | Phase::WaistFindLineA
                | Phase::Step1(_)
                | Phase::Step2(_)
        )
    }

    /// Takes the answer to an edge seek or a reread: either the next request of the
    /// readings, or, once the edge is read, the seek's phase to go on from (the accepted
    /// reading waits in `edge_register` for the fix). Other phases pass through.
    fn read_edge(&mut self, phase: Phase) -> Result<EdgeStep, EngineError> {
        let samples = self.config.edge_samples.max(1);
        if Self::is_edge_seek(phase) {
            self.found(phase)?;
            let seek = self
                .last_seek
                .ok_or(EngineError::Protocol("an edge seek was never sent"))?;
            let reading = self.last()?.registers.get(seek.joint);
            if samples == 1 {
                self.edges.push(EdgeReport {
                    phase,
                    joint: seek.joint,
                    readings: 1,
                    spread_deg: 0.0,
                });
                return Ok(EdgeStep::Done(phase));
            }
            self.edge = Some(EdgeReadings {
                phase,
                seek,
                readings: vec![reading],
                last_spread: None,
            });
            return self.retreat(2).map(EdgeStep::Request);
        }
        let Phase::Reread(n) = phase else {
            return Ok(EdgeStep::Done(phase));
        };
        self.found(phase)?;
        let registers = self.last()?.registers;
        let tolerance = self.config.edge_tolerance_deg.to_radians();
        let retries = self.config.edge_retries;
        let edge = self
            .edge
            .as_mut()
            .ok_or(EngineError::Protocol("a reread outside an edge reading"))?;
        edge.readings.push(registers.get(edge.seek.joint));
        let count = edge.readings.len();
        if count < samples as usize {
            return self.retreat(n + 1).map(EdgeStep::Request);
        }
        let window = &edge.readings[count - samples as usize..];
        let (lo, hi) = window
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &r| {
                (lo.min(r), hi.max(r))
            });
        let spread = hi - lo;
        if spread <= tolerance + 1e-12 {
            let mean = window.iter().sum::<f64>() / f64::from(samples);
            let report = EdgeReport {
                phase: edge.phase,
                joint: edge.seek.joint,
                readings: n,
                spread_deg: spread.to_degrees(),
            };
            self.edge_register = Some((edge.seek.joint, mean));
            self.edge = None;
            self.edges.push(report);
            return Ok(EdgeStep::Done(report.phase));
        }
        let why = match edge.last_spread {
            Some(previous) if spread > previous + 1e-12 => {
                Some("the spread grew with the last retry")
            }
            _ if count >= (samples + retries) as usize => {
                Some("no retries left (engine.edge_retries)")
            }
            _ => None,
        };
        if let Some(why) = why {
            return Err(EngineError::EdgeUnrepeatable {
                phase: edge.phase,
                samples,
                readings: n,
                spread_deg: spread.to_degrees(),
                tolerance_deg: self.config.edge_tolerance_deg,
                why,
            });
        }
        edge.last_spread = Some(spread);
        self.retreat(n + 1).map(EdgeStep::Request)
    }

    /// Backs the joint of the edge being read off, against the seek's direction.
    fn retreat(&mut self, reading: u32) -> Result<Action, EngineError> {
        let seek = self
            .edge
            .as_ref()
            .ok_or(EngineError::Protocol("a retreat outside an edge reading"))?
            .seek;
        let back = -seek.delta_rad.signum() * self.config.edge_retreat_deg.to_radians();
        self.motion(Phase::Retreat(reading), seek.joint, back)
    }

    /// Seeks the edge being read again, from the side the first seek came from, at most
    /// twice the retreat.
    fn reread(&mut self, reading: u32) -> Result<Action, EngineError> {
        let (phase, seek) = {
            let edge = self
                .edge
                .as_ref()
                .ok_or(EngineError::Protocol("a reread outside an edge reading"))?;
            (edge.phase, edge.seek)
        };
        let fired = self.last()?.fired;
        if fired == (seek.until == Until::Fired) {
            return Err(EngineError::EdgeNotCleared {
                phase,
                retreat_deg: self.config.edge_retreat_deg,
            });
        }
        let travel = 2.0 * seek.delta_rad.signum() * self.config.edge_retreat_deg.to_radians();
        self.seek(Phase::Reread(reading), seek.joint, travel, seek.until)
    }

    fn a_r(&self) -> f64 {
        self.config.back_rotation_shoulder_deg.to_radians()
    }

    fn b_r(&self) -> f64 {
        self.config.back_rotation_elbow_deg.to_radians()
    }

    /// The start checks, before any motion: limits, height, side, tolerance.
    fn check_start(&self) -> Result<(), EngineError> {
        let pose = self.pose()?;
        self.arm
            .check_limits(&pose)
            .map_err(EngineError::StartOutsideLimits)?;
        let h = self.config.trigger_height_mm;
        let face = self.arm.sensor_face(&pose).height_mm;
        let in_range = (h..=self.config.max_start_height_mm).contains(&face);
        if in_range && self.last()?.fired && self.uncertain() {
            return Err(EngineError::Contradiction {
                phase: Phase::ReadStart,
                why: format!(
                    "the sensor fired before any motion: its face is below the trigger height ({h} mm) or over something it takes for white nearer than that; the start region allows {:.2} mm at the lowest. Lift the hand into the region (1 to 5 cm over white paper)",
                    self.box_lowest_face_mm(&pose, Joint::Waist, 0.0).max(0.0)
                ),
            });
        }
        if !in_range || self.last()?.fired {
            return Err(EngineError::StartHeight {
                height_mm: face,
                min_mm: h,
                max_mm: self.config.max_start_height_mm,
            });
        }
        let waist = self.waist_from_line_a(pose.waist_rad) * self.side.sign();
        if waist >= 0.0 || -waist > self.config.waist_search_deg.to_radians() {
            return Err(EngineError::StartWrongSide {
                waist_deg: pose.waist_rad.to_degrees(),
                side: if waist >= 0.0 {
                    "over the target body's side of line A"
                } else {
                    "too far from line A"
                },
                search_deg: self.config.waist_search_deg,
            });
        }
        // Predict the first step 2 at the waist offset the procedure will use.
        let offset = self.config.waist_offset_deg.to_radians();
        let g = Geometry::new(&self.arm, self.k_mm / offset.cos(), self.d_mm());
        let cycle = g
            .cycle(pose.elbow_rad)
            .map_err(EngineError::StartUnreachable)?;
        let lowest_face = cycle.step2_lowest_wrist_mm - self.arm.l3_mm;
        if lowest_face < self.step2_floor_mm() {
            return Err(EngineError::StartOutsideTolerance {
                from_vertical_deg: from_vertical_rad(pose.elbow_rad).to_degrees(),
                predicted_height_mm: lowest_face,
                clearance_mm: self.step2_floor_mm(),
                tolerance_deg: self.tolerance_rad().to_degrees(),
                h_mm: h,
                report_tolerance_deg: Geometry::elbow_tolerance_rad(self.arm.l2_mm, h).to_degrees(),
            });
        }
        let radial = self.arm.l1_mm * cycle.a_m_rad.cos() + self.arm.l2_mm * pose.elbow_rad.cos();
        if radial <= g.k_mm {
            return Err(EngineError::StartInsideLineB {
                radial_mm: radial,
                line_b_mm: g.k_mm,
            });
        }
        if self.uncertain() || self.spread.waist_rad > 0.0 {
            self.check_start_region(&pose, &g, waist)?;
        }
        Ok(())
    }

    /// The start checks for every pose the start's uncertainty allows (the estimate's
    /// own passed): limits, the side of line A, the forearm's tolerance; and what the
    /// sensor says at the start. Each refusal names the dimension and its largest safe
    /// value.
    fn check_start_region(
        &self,
        pose: &Joints,
        g: &Geometry,
        waist: f64,
    ) -> Result<(), EngineError> {
        let u = self.config.start_uncertainty_deg;
        for corner in self.corners(pose) {
            if let Err(limit) = self.arm.check_limits(&corner) {
                return Err(EngineError::StartRegion {
                    why: format!("with the start uncertainty (±{}°, ±{}°, ±{}°) the arm may be beyond a joint stop: {limit}; reduce engine.start_uncertainty_deg", u[0], u[1], u[2]),
                });
            }
        }
        let search = self.config.waist_search_deg.to_radians();
        if -waist - self.spread.waist_rad <= 0.0 || -waist + self.spread.waist_rad > search {
            return Err(EngineError::StartRegion {
                why: format!(
                    "the waist may be ±{}° off its estimate, {:.2}° from line A: it could start on the target body's side of line A, or beyond the {}° search; the largest safe waist uncertainty here is {:.2}°",
                    u[0],
                    (-waist).to_degrees(),
                    self.config.waist_search_deg,
                    (-waist).min(search + waist).to_degrees().max(0.0)
                ),
            });
        }
        let tolerance = self.tolerance_rad();
        for b in [
            pose.elbow_rad - self.spread.elbow_rad,
            pose.elbow_rad + self.spread.elbow_rad,
        ] {
            let lowest = g
                .cycle(b)
                .map(|c| c.step2_lowest_wrist_mm - self.arm.l3_mm)
                .unwrap_or(f64::NEG_INFINITY);
            if lowest < self.step2_floor_mm() {
                let margin = tolerance - from_vertical_rad(pose.elbow_rad).abs();
                return Err(EngineError::StartRegion {
                    why: format!(
                        "the elbow may be ±{}° off its estimate ({:.2}° from vertical): at {:.2}° from vertical step 2 would take the sensor face to {lowest:.2} mm (minimum {:.2} mm); the tolerance B_o is {:.2}°, so the largest safe elbow uncertainty here is {:.2}°",
                        u[2],
                        from_vertical_rad(pose.elbow_rad).to_degrees(),
                        from_vertical_rad(b).to_degrees(),
                        self.step2_floor_mm(),
                        tolerance.to_degrees(),
                        margin.to_degrees().max(0.0)
                    ),
                });
            }
        }
        let h = self.config.trigger_height_mm;
        if self.last()?.fired
            && self.box_lowest_face_mm(pose, Joint::Waist, 0.0) > h + self.config.trigger_margin_mm
        {
            return Err(EngineError::Contradiction {
                phase: Phase::ReadStart,
                why: format!(
                    "the sensor fired at the start, though every pose the start allows has its face more than {} mm above the surface: a start far lower than estimated, a sensor fired by something else, or its polarity reversed",
                    h + self.config.trigger_margin_mm
                ),
            });
        }
        Ok(())
    }

    /// Whether the start is uncertain in the joints that move the face's height.
    fn uncertain(&self) -> bool {
        self.spread.shoulder_rad > 0.0 || self.spread.elbow_rad > 0.0
    }

    /// The 8 corners of the box of consistent poses around `pose`.
    fn corners(&self, pose: &Joints) -> Vec<Joints> {
        let s = self.spread;
        let mut out = Vec::with_capacity(8);
        for w in [-1.0, 1.0] {
            for a in [-1.0, 1.0] {
                for b in [-1.0, 1.0] {
                    out.push(Joints::new(
                        pose.waist_rad + w * s.waist_rad,
                        pose.shoulder_rad + a * s.shoulder_rad,
                        pose.elbow_rad + b * s.elbow_rad,
                    ));
                }
            }
        }
        out
    }

    /// The range of `joint` over the box around `pose`, swept by a motion of
    /// `moving` by `delta_rad`.
    fn swept(&self, pose: &Joints, joint: Joint, moving: Joint, delta_rad: f64) -> (f64, f64) {
        let (c, w) = (pose.get(joint), self.spread.get(joint));
        let (lo, hi) = (c - w, c + w);
        if joint == moving {
            (lo.min(lo + delta_rad), hi.max(hi + delta_rad))
        } else {
            (lo, hi)
        }
    }

    /// The lowest face height over every pose of the consistent box along a motion.
    fn box_lowest_face_mm(&self, pose: &Joints, joint: Joint, delta_rad: f64) -> f64 {
        self.arm
            .lowest_face_over_box_mm(pose, &self.spread, joint, delta_rad)
    }

    /// The lowest face height along a motion of `joint` by `delta_rad`, over every pose
    /// still consistent with the observations: the estimate's own where the start is
    /// certain; after a step 1 fired, an elbow motion from each consistent elbow angle
    /// with the shoulder tied to it by the height where it fired; else the box's.
    fn lowest_face_over_consistent_mm(&self, pose: &Joints, joint: Joint, delta_rad: f64) -> f64 {
        if !self.uncertain() {
            return self.arm.lowest_face_mm(pose, joint, delta_rad);
        }
        match (joint, self.fired_face_mm) {
            (Joint::Elbow, Some(fired)) => {
                let (b0, b1) = (
                    pose.elbow_rad - self.spread.elbow_rad,
                    pose.elbow_rad + self.spread.elbow_rad,
                );
                (0..=32)
                    .map(|i| b0 + (b1 - b0) * f64::from(i) / 32.0)
                    .map(|b| fired + self.arm.l2_mm * (lowest_sin(b, b + delta_rad) - b.sin()))
                    .fold(f64::INFINITY, f64::min)
            }
            _ => self.box_lowest_face_mm(pose, joint, delta_rad),
        }
    }

    /// The sensor did not fire along a step-1 descent: every consistent pose has its face
    /// above the trigger height less the margin, which raises the box's lowest shoulder.
    fn not_fired(&mut self, phase: Phase) -> Result<(), EngineError> {
        let pose = self.pose()?;
        let (b0, b1) = self.swept(&pose, Joint::Elbow, Joint::Elbow, 0.0);
        let highest_sin_b = -lowest_sin(b0 + std::f64::consts::PI, b1 + std::f64::consts::PI);
        let h = self.config.trigger_height_mm - self.config.trigger_margin_mm;
        let c =
            (h + self.arm.l3_mm - self.arm.h_mm - self.arm.l2_mm * highest_sin_b) / self.arm.l1_mm;
        let (lo, hi) = (
            pose.shoulder_rad - self.spread.shoulder_rad,
            pose.shoulder_rad + self.spread.shoulder_rad,
        );
        let a_min = if c <= -1.0 {
            f64::NEG_INFINITY
        } else {
            c.min(1.0).asin()
        };
        if a_min > hi + 1e-12 || self.descents > 200 {
            return Err(EngineError::Contradiction {
                phase,
                why: format!(
                    "the sensor has not fired, though every pose the start allows now has its face below {h:.2} mm: a dead or unplugged sensor, or a start outside the stated region"
                ),
            });
        }
        let lo = lo.max(a_min);
        self.offset.shoulder_rad += 0.5 * (lo + hi) - pose.shoulder_rad;
        self.spread.shoulder_rad = 0.5 * (hi - lo);
        Ok(())
    }

    /// A pure joint motion, checked against the limits and the clearance first.
    fn motion(
        &mut self,
        phase: Phase,
        joint: Joint,
        delta_rad: f64,
    ) -> Result<Action, EngineError> {
        self.check_path(phase, joint, delta_rad)?;
        if joint == Joint::Shoulder {
            // The shoulder moves: the height where step 1 fired no longer ties it.
            self.fired_face_mm = None;
        }
        Ok(self.request(Request::Move { joint, delta_rad }, phase))
    }

    fn seek(
        &mut self,
        phase: Phase,
        joint: Joint,
        delta_rad: f64,
        until: Until,
    ) -> Result<Action, EngineError> {
        self.check_path(phase, joint, delta_rad)?;
        if joint == Joint::Shoulder {
            self.fired_face_mm = None;
        }
        let seek = Seek {
            joint,
            delta_rad,
            until,
        };
        self.last_seek = Some(seek);
        Ok(self.request(Request::Seek(seek), phase))
    }

    /// Refuses a motion whose end lies outside the joint limits (a single-joint path is
    /// monotone in every limited angle, so its ends bound it) or whose sensor face would
    /// pass below the clearance anywhere along it.
    fn check_path(&self, phase: Phase, joint: Joint, delta_rad: f64) -> Result<(), EngineError> {
        let pose = self.pose()?;
        let end = pose.moved(joint, delta_rad);
        self.arm
            .check_limits(&end)
            .map_err(|limit| EngineError::WouldExceedLimits { phase, limit })?;
        for corner in self.corners(&end) {
            self.arm
                .check_limits(&corner)
                .map_err(|limit| EngineError::WouldExceedLimits { phase, limit })?;
        }
        if joint == Joint::Waist {
            return Ok(());
        }
        let lowest_face = self.lowest_face_over_consistent_mm(&pose, joint, delta_rad);
        if lowest_face < self.config.min_clearance_mm {
            return Err(EngineError::WouldCollide {
                phase,
                predicted_height_mm: lowest_face,
                clearance_mm: self.config.min_clearance_mm,
                from_vertical_deg: from_vertical_rad(pose.elbow_rad).to_degrees(),
                tolerance_deg: self.tolerance_rad().to_degrees(),
            });
        }
        Ok(())
    }

    /// Lifts the sensor clear of the trigger height if it is not (the report's A_r does
    /// this in step 3; after the waist search the sensor is still at the trigger height),
    /// then the step-1 seek `step1`; `lift` names the lift if one is needed.
    fn lift_then(&mut self, lift: Phase, step1: Phase) -> Result<Action, EngineError> {
        let pose = self.pose()?;
        let clear_face = self.config.trigger_height_mm + self.config.lift_clearance_mm;
        let face = self.arm.sensor_face(&pose).height_mm;
        if !self.last()?.fired && face >= clear_face {
            return self.step1(step1);
        }
        let clear = Geometry {
            d_mm: self.arm.l3_mm + clear_face,
            ..self.geometry_at(&pose)
        };
        let needed = clear
            .step1(pose.elbow_rad)
            .map_err(|source| EngineError::Model {
                phase: lift,
                source,
            })?
            - pose.shoulder_rad;
        self.motion(lift, Joint::Shoulder, needed.max(self.a_r()))
    }

    /// Step 1 (or the waist's shoulder-down): shoulder down until the sensor fires, at
    /// most until the face would reach the clearance height.
    fn step1(&mut self, phase: Phase) -> Result<Action, EngineError> {
        let obs = self.last()?;
        if obs.fired {
            return Err(EngineError::AlreadyFired { phase });
        }
        let pose = self.pose()?;
        if self.uncertain() {
            return self.descend(phase, &pose);
        }
        let floor = Geometry {
            // A micrometre above the clearance, so that rounding never puts it below.
            d_mm: self.arm.l3_mm + self.config.min_clearance_mm + 1e-3,
            ..self.geometry_at(&pose)
        };
        // Just inside the stop, so that rounding never puts the bound past it.
        let shoulder_min = self.arm.limits.shoulder_deg[0].to_radians() + 1e-9;
        let lowest_a = floor
            .step1(pose.elbow_rad)
            .unwrap_or(shoulder_min)
            .max(shoulder_min);
        let travel = (lowest_a - pose.shoulder_rad).min(0.0);
        self.seek(phase, Joint::Shoulder, travel, Until::Fired)
    }

    /// A step-1 seek with an uncertain start: down until the sensor fires, at most until
    /// the lowest consistent pose reaches the clearance (the next seek goes on from
    /// there, the box narrowed by the sensor's silence).
    fn descend(&mut self, phase: Phase, pose: &Joints) -> Result<Action, EngineError> {
        let (b0, b1) = self.swept(pose, Joint::Elbow, Joint::Elbow, 0.0);
        let c = (self.config.min_clearance_mm + 1e-3 + self.arm.l3_mm
            - self.arm.h_mm
            - self.arm.l2_mm * lowest_sin(b0, b1))
            / self.arm.l1_mm;
        let a_lo = pose.shoulder_rad - self.spread.shoulder_rad;
        let shoulder_min = self.arm.limits.shoulder_deg[0].to_radians() + 1e-9;
        let a_clear = if c <= -1.0 {
            shoulder_min
        } else {
            c.min(1.0).asin().max(shoulder_min)
        };
        let travel = (a_clear - a_lo).min(0.0);
        if travel > -1e-6 {
            return Err(EngineError::Contradiction {
                phase,
                why: "no shoulder motion down is safe for every pose the start allows (the lowest is at the clearance already)".into(),
            });
        }
        if self.descents == 0 {
            let signal = self.last()?.signal_v;
            let face = self.arm.sensor_face(pose).height_mm;
            self.descent_start = signal.map(|v| (v, face));
        }
        self.descents += 1;
        self.seek(phase, Joint::Shoulder, travel, Until::Fired)
    }

    /// A sensor that stays silent as the face comes down could be a high start or a dead
    /// sensor: the trigger bit cannot tell, the analog signal can. Over any surface the
    /// reflected light grows as the face approaches (until the detection window), so
    /// once the face has come down 2 mm by the estimate the signal must have risen by 5 %
    /// and 1 mV; if not, the descent stops here, before a seek whose safety assumes the
    /// silence means "still above the trigger height".
    fn check_signal_rose(&self, phase: Phase) -> Result<(), EngineError> {
        let (Some((v0, f0)), Some(v1)) = (self.descent_start, self.last()?.signal_v) else {
            return Ok(());
        };
        let f1 = self.arm.sensor_face(&self.pose()?).height_mm;
        if f0 - f1 >= 2.0 && !(v1 >= 1.05 * v0 && v1 - v0 >= 1e-3) {
            return Err(EngineError::Contradiction {
                phase,
                why: format!(
                    "the sensor's signal did not rise ({:.4} V to {:.4} V) while the face came down {:.1} mm: a dead or unplugged sensor, or its light blocked",
                    v0,
                    v1,
                    f0 - f1
                ),
            });
        }
        Ok(())
    }

    fn after_step1(&mut self, phase: Phase) -> Result<(), EngineError> {
        self.found(phase)?;
        let pose = self.pose()?;
        let g = self.geometry_at(&pose);
        let a = g
            .step1(pose.elbow_rad)
            .map_err(|source| EngineError::Model { phase, source })?;
        if self.uncertain() {
            // W at D ± the margin, the elbow anywhere in its range: the shoulder's range.
            let (b0, b1) = self.swept(&pose, Joint::Elbow, Joint::Elbow, 0.0);
            let m = self.config.trigger_margin_mm;
            let mut spread: f64 = 0.0;
            let mut bs = vec![b0, b1];
            let down = 1.5 * std::f64::consts::PI;
            if (b0..=b1).contains(&down) {
                bs.push(down);
            }
            for b in bs {
                for d in [g.d_mm - m, g.d_mm + m] {
                    let at = Geometry { d_mm: d, ..g };
                    if let Ok(x) = at.step1(b) {
                        spread = spread.max((x - a).abs());
                    }
                }
            }
            self.spread.shoulder_rad = spread;
            // The face fired within the margin of the trigger height, whatever the elbow.
            self.fired_face_mm = Some(self.config.trigger_height_mm - m);
        }
        self.fix(Joint::Shoulder, a)
    }

    /// Step 2 (or the precise waist's elbow-to-head): elbow inward until the sensor sees
    /// the head, at most `line_b_overshoot_mm` past where the model expects line B.
    fn step2(&mut self, phase: Phase) -> Result<Action, EngineError> {
        let pose = self.pose()?;
        let g = self.geometry_at(&pose);
        let overshoot = Geometry {
            k_mm: g.k_mm - self.config.line_b_overshoot_mm,
            ..g
        };
        let mut b_end = overshoot
            .step2(pose.shoulder_rad)
            .map_err(|source| EngineError::Model { phase, source })?;
        if self.uncertain() {
            // Far enough to find line B from every consistent shoulder angle.
            for a in [
                pose.shoulder_rad - self.spread.shoulder_rad,
                pose.shoulder_rad + self.spread.shoulder_rad,
            ] {
                if let Ok(b) = overshoot.step2(a) {
                    b_end = b_end.min(b - self.spread.elbow_rad);
                }
            }
        }
        // Up to the expected line B the sensor must keep seeing white.
        if self.config.sensing_floor_mm > 0.0 {
            let b_line = g
                .step2(pose.shoulder_rad)
                .map_err(|source| EngineError::Model { phase, source })?;
            let lowest_face =
                self.lowest_face_over_consistent_mm(&pose, Joint::Elbow, b_line - pose.elbow_rad);
            if lowest_face < self.config.sensing_floor_mm {
                return Err(EngineError::WouldLoseSight {
                    phase,
                    predicted_height_mm: lowest_face,
                    floor_mm: self.config.sensing_floor_mm,
                    from_vertical_deg: from_vertical_rad(pose.elbow_rad).to_degrees(),
                    tolerance_deg: self.tolerance_rad().to_degrees(),
                });
            }
        }
        self.seek(
            phase,
            Joint::Elbow,
            (b_end - pose.elbow_rad).min(0.0),
            Until::Released,
        )
    }

    fn after_step2(&mut self, phase: Phase) -> Result<(), EngineError> {
        self.found(phase)?;
        let pose = self.pose()?;
        let g = self.geometry_at(&pose);
        let b = g
            .step2(pose.shoulder_rad)
            .map_err(|source| EngineError::Model { phase, source })?;
        if self.uncertain() {
            // Line B's crossing from every consistent shoulder angle, and 2 mm of the
            // sensor's edge offset along the arm's plane.
            let mut spread: f64 = 2.0 / (self.arm.l2_mm * b.sin().abs().max(0.1));
            for a in [
                pose.shoulder_rad - self.spread.shoulder_rad,
                pose.shoulder_rad + self.spread.shoulder_rad,
            ] {
                if let Ok(x) = g.step2(a) {
                    spread =
                        spread.max((x - b).abs() + 2.0 / (self.arm.l2_mm * b.sin().abs().max(0.1)));
                }
            }
            self.spread.elbow_rad = spread;
        }
        self.fix(Joint::Elbow, b)
    }

    fn finish(&mut self) -> Result<Action, EngineError> {
        let registers = self.last()?.registers;
        let pose_now = self.pose()?;
        let g = self.geometry_at(&pose_now);
        let fixed = g
            .fixed_point(self.b_r())
            .map_err(|source| EngineError::Model {
                phase: Phase::Step2(self.config.cycles),
                source,
            })?;
        let pose = Joints::new(pose_now.waist_rad, fixed.a_m_rad, fixed.b_g_rad);
        self.finished = true;
        self.awaiting = None;
        Ok(Action::Done(Outcome {
            cycles: self.config.cycles,
            pose,
            wrist: self.arm.wrist(&pose),
            registers,
            offsets: pose - registers,
            line_b_radial_mm: g.k_mm,
            requests: self.requests,
            seeks: self.seeks,
            edges: self.edges.clone(),
        }))
    }
}
