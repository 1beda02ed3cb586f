//! The initialization procedure as a state machine that does no I/O.
//!
//! Split by concern: `config` (the settings and their validation), `protocol` (requests,
//! observations, phases, the outcome), `error`, `belief` (the box of poses still
//! consistent with an uncertain start), and here the procedure itself.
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

use coincide_arm::{wrap_pi, ArmConfig, ConfigError, Joint, Joints};
use coincide_target::{Side, TargetDescriptor};

use crate::model::Geometry;

mod belief;
mod config;
mod edge;
mod edge_seek;
mod error;
mod motion;
mod protocol;
mod steps;

pub use belief::{Guard, GUARD, SIGNAL_RISE};
pub use config::EngineConfig;
pub use edge::EdgeModel;
pub use error::{ConfigErrorText, EngineError};
pub use protocol::{
    Action, EdgeReport, Observation, Outcome, Phase, Request, Seek, SeekOutcome, Until,
};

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
    /// The signal guard of an uncertain start (see `belief::SignalGuard`): the last
    /// signal read while the face's height is still unknown, until the sensor first
    /// fires.
    guard_v: Option<f64>,
    /// Whether the sensor has fired at a step 1 yet (the face's height then known).
    fired_once: bool,
    /// The forward half of a take-up still to come (the edge model's): the joint and
    /// its motion (rad).
    takeup: Option<(Joint, f64)>,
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
        let d = arm.l3_mm + config.trigger_height_mm + config.edge_model.trigger_height_offset_mm;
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
            guard_v: None,
            fired_once: false,
            takeup: None,
        })
    }

    pub fn config(&self) -> &EngineConfig {
        &self.config
    }

    /// The wrist height at which the sensor fires, D = L3 + h, with the edge model's
    /// trigger-height offset (zero for the ideal sensor).
    pub fn d_mm(&self) -> f64 {
        self.arm.l3_mm + self.fires_at_mm()
    }

    /// The face height at which the sensor fires over the work surface: the trigger
    /// height h, with the edge model's offset.
    pub fn fires_at_mm(&self) -> f64 {
        self.config.trigger_height_mm + self.config.edge_model.trigger_height_offset_mm
    }

    /// The tolerance B_o on the forearm's angle from vertical (rad), with the clearance.
    pub fn tolerance_rad(&self) -> f64 {
        Geometry::elbow_tolerance_rad(self.arm.l2_mm, self.fires_at_mm() - self.step2_floor_mm())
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

    /// The model geometry at the arm's current waist angle, with line B where the
    /// sensor releases at the face height of `pose` (the edge model's offset; zero for
    /// the ideal sensor).
    fn geometry_at(&self, pose: &Joints) -> Geometry {
        let face = self.arm.sensor_face(pose).height_mm;
        self.geometry_with_face(pose, face)
    }

    /// [`Engine::geometry_at`] with line B's offset taken at the face height `face_mm`.
    fn geometry_with_face(&self, pose: &Joints, face_mm: f64) -> Geometry {
        let k = self.k_mm / self.waist_from_line_a(pose.waist_rad).cos()
            + self.config.edge_model.line_b_at(face_mm);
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
            _ => self.at_switch(joint)?,
        };
        self.offset.set(joint, ws_rad - reg);
        Ok(())
    }

    /// The register of `joint` where the sensor switched during the last seek, if that
    /// seek moved `joint`; else the register now. A stepped seek stops at the first step
    /// past the switch: with the analog signal the switch lies where the signal crossed
    /// the threshold between that step and the one before, without it half a step back
    /// on average (the edge model says how fine a step is and gives the thresholds).
    fn at_switch(&self, joint: Joint) -> Result<f64, EngineError> {
        let last = self.last()?;
        let reg = last.registers.get(joint);
        let step = self.config.edge_model.seek_step_half_steps;
        Ok(match self.last_seek {
            Some(seek) if step > 0.0 && seek.joint == joint => {
                let back = self.config.edge_model.switch_back(
                    seek.until == Until::Fired,
                    last.signal_held_v,
                    last.signal_v,
                );
                reg - seek.delta_rad.signum() * back * step / self.arm.half_steps_per_rad.get(joint)
            }
            _ => reg,
        })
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
            self.check_signal_not_fallen(phase)?;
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
                if let Some(action) = self.probe_up()? {
                    return Ok(action);
                }
                self.first_descent()
            }
            Phase::ProbeUp => {
                self.check_probe_up(phase)?;
                self.first_descent()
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
                self.back_with_takeup(Phase::PreciseElbowBack, Joint::Elbow, self.b_r())
            }
            Phase::PreciseElbowBack if self.takeup.is_some() => self.takeup_forward(phase),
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
                // A real sensor releases before W reaches the line (the edge model).
                let face = self.arm.sensor_face(&pose).height_mm;
                let short = self.config.edge_model.line_a_at(face) / radius;
                self.fix(Joint::Waist, azimuth - self.side.sign() * short)?;
                self.spread.waist_rad = 0.0;
                let delta = -self.side.sign() * self.config.waist_offset_deg.to_radians();
                self.back_with_takeup(Phase::WaistOffset, Joint::Waist, delta)
            }
            Phase::WaistOffset | Phase::BackElbow(_) if self.takeup.is_some() => {
                self.takeup_forward(phase)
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
            Phase::BackShoulder(c) => {
                self.back_with_takeup(Phase::BackElbow(c), Joint::Elbow, self.b_r())
            }
            Phase::BackElbow(c) => self.lift_then(Phase::Lift(c), Phase::Step1(c)),
            Phase::Retreat(n) => self.reread(n),
            Phase::Reread(_) => Err(EngineError::Protocol("a reread outside an edge reading")),
        }
    }

    /// A motion back (against the way `joint` was fixed) by `back_rad`, and the
    /// edge model's take-up beyond it, to come forward again over the take-up next.
    fn back_with_takeup(
        &mut self,
        phase: Phase,
        joint: Joint,
        back_rad: f64,
    ) -> Result<Action, EngineError> {
        let takeup = back_rad.signum() * self.config.edge_model.takeup_deg.to_radians();
        self.takeup = (takeup != 0.0).then_some((joint, -takeup));
        self.motion(phase, joint, back_rad + takeup)
    }

    /// Forward again over the take-up, the way the joint was fixed.
    fn takeup_forward(&mut self, phase: Phase) -> Result<Action, EngineError> {
        match self.takeup.take() {
            Some((joint, forward)) => self.motion(phase, joint, forward),
            None => Err(EngineError::Protocol("a take-up with none pending")),
        }
    }

    fn a_r(&self) -> f64 {
        self.config.back_rotation_shoulder_deg.to_radians()
    }

    fn b_r(&self) -> f64 {
        self.config.back_rotation_elbow_deg.to_radians()
    }
}
