//! Rigs: what answers the engine's requests, and the loop that connects the two.

use coincide_arm::{ArmConfig, Joint, Joints};
use coincide_target::TargetDescriptor;

use crate::engine::{
    Action, Engine, EngineError, Observation, Outcome, Phase, Request, Seek, SeekOutcome, Until,
};

/// A rig's failure: the arm could not do what was asked.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum RigError {
    #[error("the sensor face hit the work surface ({height_mm:.3} mm) during {request}")]
    Collision { height_mm: f64, request: String },
    #[error("the arm reached a joint stop: {0}")]
    Limit(coincide_arm::LimitError),
    /// A roll past the wrist's range (the stepped rig stops at the last half-step inside).
    #[error("refusing {request}: {source}")]
    RollLimit {
        request: String,
        source: coincide_arm::RollLimitError,
    },
    /// A roll asked of a rig that has none (a recording, say); nothing moved.
    #[error("invalid request: {request}: {rig} has no wrist roll")]
    NoRoll { request: String, rig: String },
    /// A rotation that is not a finite number; nothing moved.
    #[error("invalid request: {request}: the rotation must be a finite number of degrees")]
    NotFinite { request: String },
    /// A motion the rig refuses by its own estimate of the pose: the sensor face would
    /// go below `floor_mm`; nothing moved.
    #[error("invalid request: refusing to move the {joint} by {half_steps} half-steps: by the rig's own estimate the sensor face would go to {face_mm:.2} mm, below live.hard_floor_mm = {floor_mm} mm")]
    BelowFloor {
        joint: Joint,
        half_steps: i64,
        face_mm: f64,
        floor_mm: f64,
    },
    /// The sensor could not be evaluated (a GPU error, say); the arm did not move.
    #[error("the sensor failed: {message}")]
    Sensor { message: String },
    /// The link to a robot failed, or the rig stopped it (`halted`: no further motion is
    /// sent); `arm` says where the arm was left.
    #[error("{why}{}{arm}", if *.halted { "; no further motion is sent; " } else if .arm.is_empty() { "" } else { "; " })]
    Robot {
        why: String,
        halted: bool,
        arm: String,
    },
}

/// Something that carries out the engine's requests: a model, a simulation, a
/// recording or a robot.
pub trait Rig {
    /// Carries out one request and reports the registers and the sensor state after it.
    fn execute(&mut self, request: &Request) -> Result<Observation, RigError>;

    /// What the engine now believes before its next request: its estimate and the
    /// half-widths of the box of poses still consistent (rad). A rig that checks motions
    /// itself (the live robot's backstop) checks them against this, never a stale start.
    fn believe(&mut self, _estimate: Joints, _spread: Joints) {}

    /// The true pose in work-space angles, where the rig knows it (a simulation).
    fn truth(&self) -> Option<Joints> {
        None
    }

    /// The true wrist roll (rad), where the rig knows it (a simulation with a roll).
    fn truth_roll(&self) -> Option<f64> {
        None
    }

    /// What the rig counted, where it counts (a simulation).
    fn stats(&self) -> Option<RigStats> {
        None
    }

    /// The sensor's analog signal (V) at the last pose it was evaluated at, where the
    /// rig has one (a physical sensor).
    fn signal_v(&self) -> Option<f64> {
        None
    }
}

/// A simulated rig's counts of one run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub struct RigStats {
    pub half_steps_moved: u64,
    pub seeks: u64,
    /// Sensor evaluations (flux computations for a physical sensor).
    pub sensor_evaluations: u64,
    /// Batches handed to the sensor's flux backend.
    pub sensor_dispatches: u64,
}

/// One request and its answer, as the run loop passes them on.
#[derive(Debug, Clone, PartialEq)]
pub struct Event {
    pub index: u32,
    pub phase: Phase,
    pub request: Request,
    pub observation: Observation,
    /// The rig's true pose after the request, where it knows it.
    pub truth: Option<Joints>,
    /// The rig's true wrist roll after the request (rad), where it knows it.
    pub truth_roll_rad: Option<f64>,
    /// The sensor's analog signal after the request (V), where the rig has one.
    pub signal_v: Option<f64>,
}

/// Why a run stopped.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Engine(#[from] EngineError),
    #[error("{phase}: {source}")]
    Rig { phase: Phase, source: RigError },
}

/// Runs `engine` against `rig` to the end, passing every request and its answer to
/// `on_event`.
pub fn run<R: Rig + ?Sized>(
    engine: &mut Engine,
    rig: &mut R,
    mut on_event: impl FnMut(&Event),
) -> Result<Outcome, RunError> {
    let mut observation: Option<Observation> = None;
    let mut index = 0;
    loop {
        match engine.next(observation.as_ref())? {
            Action::Done(outcome) => return Ok(outcome),
            Action::Request { request, phase } => {
                if let Some((estimate, spread)) = engine.consistent() {
                    rig.believe(estimate, spread);
                }
                let obs = rig
                    .execute(&request)
                    .map_err(|source| RunError::Rig { phase, source })?;
                on_event(&Event {
                    index,
                    phase,
                    request,
                    observation: obs,
                    truth: rig.truth(),
                    truth_roll_rad: rig.truth_roll(),
                    signal_v: rig.signal_v(),
                });
                index += 1;
                observation = Some(obs);
            }
        }
    }
}

/// The report's ideal sensor: it senses the single point straight below the face, fires
/// exactly when the face comes down to the trigger height over white, and releases
/// exactly over black, or when the face rises `hysteresis_mm` above the trigger height.
///
/// The hysteresis matters: the report's model lets W end a step 2 above D (by 0.13 mm in
/// cycle 1 from B_1 = 285°), where a sensor without it would release over white paper and
/// report a false line B.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IdealSensor {
    pub trigger_height_mm: f64,
    pub hysteresis_mm: f64,
}

impl IdealSensor {
    /// The default hysteresis (mm), well above the rises the model predicts.
    pub const DEFAULT_HYSTERESIS_MM: f64 = 0.5;

    /// An ideal sensor firing at `trigger_height_mm`, with the default hysteresis.
    pub fn new(trigger_height_mm: f64) -> Self {
        Self {
            trigger_height_mm,
            hysteresis_mm: Self::DEFAULT_HYSTERESIS_MM,
        }
    }

    /// The trigger output with the face centre at world `face` over `target`, for a
    /// sensor that was `fired` just before.
    pub fn next_state(&self, fired: bool, face: [f64; 3], target: &TargetDescriptor) -> bool {
        let [x, y, z] = face;
        let limit = if fired {
            self.trigger_height_mm + self.hysteresis_mm
        } else {
            self.trigger_height_mm
        };
        z <= limit && !target.is_dark([x, y])
    }
}

/// The analytic rig: continuous joints, the ideal sensor, crossings found to double
/// precision by bisection on the motion. Its registers count from the start pose, as a
/// TeachMover's count from power-on.
#[derive(Debug, Clone)]
pub struct AnalyticRig {
    arm: ArmConfig,
    target: TargetDescriptor,
    sensor: IdealSensor,
    pose: Joints,
    register_zero: Joints,
    /// The wrist roll (rad; its register zero is the start's 0).
    roll_rad: f64,
    /// Where the sensor package's centre truly sits off the roll axis (mm, the package
    /// frame at roll 0): the point the ideal sensor senses.
    mount_offset_mm: [f64; 2],
    /// The trigger output (it has a state: the hysteresis).
    fired: bool,
}

impl AnalyticRig {
    /// Samples per radian of a seek's scan before bisection: at most 0.2 mm of hand
    /// motion between samples, so no feature of the target larger than that is missed.
    const SAMPLES_PER_RAD: f64 = 2000.0;

    pub fn new(
        arm: ArmConfig,
        target: TargetDescriptor,
        sensor: IdealSensor,
        start: Joints,
    ) -> Self {
        let mut rig = Self {
            arm,
            target,
            sensor,
            pose: start,
            register_zero: start,
            roll_rad: 0.0,
            mount_offset_mm: [0.0, 0.0],
            fired: false,
        };
        rig.fired = rig.next_state(false, &start);
        rig
    }

    /// The same rig with the sensor package's centre truly `mount_offset_mm` off the
    /// roll axis (the simulation's truth; the engine's arm settings hold its belief).
    pub fn with_mount_offset(mut self, mount_offset_mm: [f64; 2]) -> Self {
        self.mount_offset_mm = mount_offset_mm;
        self.fired = self.next_state(false, &self.pose);
        self
    }

    /// The true wrist roll (rad).
    pub fn truth_roll_rad(&self) -> f64 {
        self.roll_rad
    }

    /// The true pose (work-space angles).
    pub fn truth_pose(&self) -> Joints {
        self.pose
    }

    /// The trigger output at `pose` for a sensor that was `fired` just before.
    pub fn next_state(&self, fired: bool, pose: &Joints) -> bool {
        self.next_state_rolled(fired, pose, self.roll_rad)
    }

    fn next_state_rolled(&self, fired: bool, pose: &Joints, roll_rad: f64) -> bool {
        let face = self
            .arm
            .package_pose(pose, roll_rad, self.mount_offset_mm)
            .centre_mm;
        self.sensor.next_state(fired, face, &self.target)
    }

    fn observe(&self, seek: Option<SeekOutcome>) -> Observation {
        Observation {
            signal_v: None,
            registers: self.pose - self.register_zero,
            signal_held_v: None,
            roll_rad: Some(self.roll_rad),
            fired: self.fired,
            seek,
        }
    }

    /// Samples along a single-joint path of `delta_rad` from the current pose.
    fn samples(delta_rad: f64) -> usize {
        ((delta_rad.abs() * Self::SAMPLES_PER_RAD).ceil() as usize).max(1)
    }

    /// Checks a single-joint path from the current pose: the joint stops, and the
    /// surface (a real arm would crash into it).
    fn check_path(&self, joint: Joint, delta_rad: f64, request: &Request) -> Result<(), RigError> {
        let end = self.pose.moved(joint, delta_rad);
        self.arm.check_limits(&end).map_err(RigError::Limit)?;
        let lowest = self.arm.lowest_face_mm(&self.pose, joint, delta_rad);
        if lowest < 0.0 {
            return Err(RigError::Collision {
                height_mm: lowest,
                request: format!("{request:?}"),
            });
        }
        Ok(())
    }

    fn seek(&mut self, s: &Seek, request: &Request) -> Result<Observation, RigError> {
        let wanted = s.until == Until::Fired;
        if self.fired == wanted {
            return Ok(self.observe(Some(SeekOutcome::Found { travel_rad: 0.0 })));
        }
        let start = self.pose;
        let at = |t: f64| start.moved(s.joint, t);
        // Until it changes, the output keeps its state: the first change is the stop.
        let holds = |t: f64| self.next_state(!wanted, &at(t)) == wanted;
        let n = Self::samples(s.delta_rad);
        let mut lo = 0.0;
        let mut hit = None;
        for i in 1..=n {
            let t = s.delta_rad * (i as f64 / n as f64);
            if holds(t) {
                hit = Some(t);
                break;
            }
            lo = t;
        }
        let Some(mut hi) = hit else {
            self.check_path(s.joint, s.delta_rad, request)?;
            self.pose = at(s.delta_rad);
            self.fired = !wanted;
            return Ok(self.observe(Some(SeekOutcome::Exhausted)));
        };
        // Bisect to adjacent doubles: `hi` is the first position found in the wanted state.
        loop {
            let mid = 0.5 * (lo + hi);
            if mid == lo || mid == hi {
                break;
            }
            if holds(mid) {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        self.check_path(s.joint, hi, request)?;
        self.pose = at(hi);
        self.fired = wanted;
        Ok(self.observe(Some(SeekOutcome::Found {
            travel_rad: hi.abs(),
        })))
    }
}

impl Rig for AnalyticRig {
    fn execute(&mut self, request: &Request) -> Result<Observation, RigError> {
        match request {
            Request::Read => Ok(self.observe(None)),
            Request::Move { joint, delta_rad } => {
                if !delta_rad.is_finite() {
                    return Err(RigError::NotFinite {
                        request: request.to_string(),
                    });
                }
                self.check_path(*joint, *delta_rad, request)?;
                // Follow the trigger output along the path (it has hysteresis).
                let start = self.pose;
                let n = Self::samples(*delta_rad);
                for i in 1..=n {
                    let p = start.moved(*joint, delta_rad * (i as f64 / n as f64));
                    self.fired = self.next_state(self.fired, &p);
                }
                self.pose = start.moved(*joint, *delta_rad);
                Ok(self.observe(None))
            }
            Request::Roll { delta_rad } => {
                if !delta_rad.is_finite() {
                    return Err(RigError::NotFinite {
                        request: request.to_string(),
                    });
                }
                let end = self.roll_rad + delta_rad;
                self.arm
                    .check_roll_limits(end)
                    .map_err(|source| RigError::RollLimit {
                        request: request.to_string(),
                        source,
                    })?;
                // The face keeps its height; with a mount offset its centre swings on a
                // circle, so the trigger is followed along the roll.
                let (start, pose) = (self.roll_rad, self.pose);
                let n = Self::samples(*delta_rad);
                for i in 1..=n {
                    let r = start + delta_rad * (i as f64 / n as f64);
                    self.fired = self.next_state_rolled(self.fired, &pose, r);
                }
                self.roll_rad = end;
                Ok(self.observe(None))
            }
            Request::Seek(s) => {
                if !s.delta_rad.is_finite() {
                    return Err(RigError::NotFinite {
                        request: request.to_string(),
                    });
                }
                self.seek(s, request)
            }
        }
    }

    fn truth(&self) -> Option<Joints> {
        Some(self.pose)
    }

    fn truth_roll(&self) -> Option<f64> {
        Some(self.roll_rad)
    }
}
