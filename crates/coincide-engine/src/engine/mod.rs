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

use crate::model::{from_vertical_rad, Geometry};

mod belief;
mod config;
mod edge;
mod error;
mod protocol;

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
            let reading = self.at_switch(seek.joint)?;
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
        let joint = self
            .edge
            .as_ref()
            .ok_or(EngineError::Protocol("a reread outside an edge reading"))?
            .seek
            .joint;
        let reading = self.at_switch(joint)?;
        let tolerance = self.config.edge_tolerance_deg.to_radians();
        let retries = self.config.edge_retries;
        let edge = self
            .edge
            .as_mut()
            .ok_or(EngineError::Protocol("a reread outside an edge reading"))?;
        edge.readings.push(reading);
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
        let h = self.fires_at_mm();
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
        // The end itself, then (with an uncertain start) every corner of the box around
        // it: the limits are linear in the angles, so the corners bound the box.
        let uncertain = self.uncertain() || self.spread.waist_rad > 0.0;
        let corners = if uncertain {
            self.corners(&end)
        } else {
            Vec::new()
        };
        for at in std::iter::once(end).chain(corners) {
            self.arm
                .check_limits(&at)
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
        let clear_face = self.fires_at_mm() + self.config.lift_clearance_mm;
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

    /// The first shoulder-down, after the start's checks (and the guard's probe).
    fn first_descent(&mut self) -> Result<Action, EngineError> {
        if self.config.precise_waist {
            self.step1(Phase::PreciseShoulderDown)
        } else {
            self.step1(Phase::WaistShoulderDown)
        }
    }

    fn after_step1(&mut self, phase: Phase) -> Result<(), EngineError> {
        self.found(phase)?;
        self.fired_once = true;
        self.guard_v = None;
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
            self.fired_face_mm = Some(self.fires_at_mm() - m);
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
        let mut g = self.geometry_at(&pose);
        let mut b = g
            .step2(pose.shoulder_rad)
            .map_err(|source| EngineError::Model { phase, source })?;
        if !self.config.edge_model.line_b_mm.is_empty() {
            // Line B's offset at the face height where W is on it: twice, from the
            // estimate's height (it moves by the offset's slope times the change).
            for _ in 0..2 {
                let at = Joints {
                    elbow_rad: b,
                    ..pose
                };
                g = self.geometry_at(&at);
                b = g
                    .step2(pose.shoulder_rad)
                    .map_err(|source| EngineError::Model { phase, source })?;
            }
        }
        if self.uncertain() {
            // Line B's crossing from every consistent shoulder angle, and 2 mm of the
            // sensor's edge offset along the arm's plane.
            let edge = 2.0 / (self.arm.l2_mm * b.sin().abs().max(0.1));
            let crossing = [
                pose.shoulder_rad - self.spread.shoulder_rad,
                pose.shoulder_rad + self.spread.shoulder_rad,
            ]
            .into_iter()
            .filter_map(|a| g.step2(a).ok())
            .fold(0.0_f64, |m, x| m.max((x - b).abs()));
            self.spread.elbow_rad = crossing + edge;
        }
        self.fix(Joint::Elbow, b)
    }

    fn finish(&mut self) -> Result<Action, EngineError> {
        let registers = self.last()?.registers;
        let pose_now = self.pose()?;
        let model_error = |source| EngineError::Model {
            phase: Phase::Step2(self.config.cycles),
            source,
        };
        // A compensating engine on a stepped rig reports its fixes, which are the
        // model's fixed point to within the cycles' convergence and include what the
        // last seeks overshot their switch points; otherwise the report's fixed point.
        let (pose, g) = if self.config.edge_model.seek_step_half_steps > 0.0 {
            (pose_now, self.geometry_at(&pose_now))
        } else {
            let mut g = self.geometry_at(&pose_now);
            let mut fixed = g.fixed_point(self.b_r()).map_err(model_error)?;
            if !self.config.edge_model.line_b_mm.is_empty() {
                // Line B where the sensor releases at the fixed point's own face height.
                for _ in 0..3 {
                    let face = fixed.y_g_mm - self.arm.l3_mm;
                    g = self.geometry_with_face(&pose_now, face);
                    fixed = g.fixed_point(self.b_r()).map_err(model_error)?;
                }
            }
            (
                Joints::new(pose_now.waist_rad, fixed.a_m_rad, fixed.b_g_rad),
                g,
            )
        };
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
