//! The stepped rig: the arm in integer half-steps, as a TeachMover moves, with optional
//! backlash and missed steps, and the ideal sensor evaluated after every half-step.

use coincide_arm::{ArmConfig, HalfSteps, Joint, Joints};
use coincide_target::TargetDescriptor;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::engine::{Observation, Request, SeekOutcome, Until};
use crate::rig::{IdealSensor, Rig, RigError};

/// The actuators' imperfections.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Actuators {
    /// Play between motor and joint, per joint (waist, shoulder, elbow), half-steps.
    pub backlash_half_steps: [i64; 3],
    /// Probability that a commanded half-step does not move the motor (the register
    /// counts it anyway: a stepper slipping without notice).
    pub missed_step_probability: f64,
    pub seed: u64,
}

impl Default for Actuators {
    fn default() -> Self {
        Self {
            backlash_half_steps: [0; 3],
            missed_step_probability: 0.0,
            seed: 1,
        }
    }
}

fn index(joint: Joint) -> usize {
    match joint {
        Joint::Waist => 0,
        Joint::Shoulder => 1,
        Joint::Elbow => 2,
    }
}

/// A simulated arm that moves in half-steps. Registers count commanded half-steps from
/// the start pose; each joint follows its motor through a backlash gap (the play
/// operator: the joint stays within `[motor − b, motor]`).
#[derive(Debug, Clone)]
pub struct SteppedRig {
    arm: ArmConfig,
    target: TargetDescriptor,
    sensor: IdealSensor,
    actuators: Actuators,
    /// The true pose at register zero.
    start: Joints,
    registers: HalfSteps,
    motor: HalfSteps,
    joint: HalfSteps,
    fired: bool,
    rng: ChaCha8Rng,
    /// Half-steps commanded so far (all joints).
    pub half_steps_moved: u64,
}

impl SteppedRig {
    pub fn new(
        arm: ArmConfig,
        target: TargetDescriptor,
        sensor: IdealSensor,
        actuators: Actuators,
        start: Joints,
    ) -> Self {
        let mut rig = Self {
            rng: ChaCha8Rng::seed_from_u64(actuators.seed),
            arm,
            target,
            sensor,
            actuators,
            start,
            registers: HalfSteps::default(),
            motor: HalfSteps::default(),
            joint: HalfSteps::default(),
            fired: false,
            half_steps_moved: 0,
        };
        rig.fired = rig
            .sensor
            .next_state(false, rig.arm.sensor_world(&start), &rig.target);
        rig
    }

    /// The true pose: the start plus the joints' half-steps.
    pub fn truth_pose(&self) -> Joints {
        self.start + self.arm.from_half_steps(&self.joint)
    }

    fn observe(&self, seek: Option<SeekOutcome>) -> Observation {
        Observation {
            registers: self.arm.from_half_steps(&self.registers),
            fired: self.fired,
            seek,
        }
    }

    /// One commanded half-step of `joint` in direction `dir` (±1).
    fn step(&mut self, joint: Joint, dir: i64, request: &Request) -> Result<(), RigError> {
        let i = index(joint);
        self.registers.set(joint, self.registers.get(joint) + dir);
        self.half_steps_moved += 1;
        let p = self.actuators.missed_step_probability;
        if p > 0.0 && self.rng.random::<f64>() < p {
            return Ok(());
        }
        let motor = self.motor.get(joint) + dir;
        self.motor.set(joint, motor);
        let b = self.actuators.backlash_half_steps[i].max(0);
        let out = self.joint.get(joint).clamp(motor - b, motor);
        let mut next = self.joint;
        next.set(joint, out);
        let pose = self.start + self.arm.from_half_steps(&next);
        self.arm.check_limits(&pose).map_err(RigError::Limit)?;
        let face = self.arm.sensor_world(&pose);
        if face[2] < 0.0 {
            return Err(RigError::Collision {
                height_mm: face[2],
                request: format!("{request:?}"),
            });
        }
        self.joint = next;
        self.fired = self.sensor.next_state(self.fired, face, &self.target);
        Ok(())
    }

    fn half_steps(&self, joint: Joint, delta_rad: f64, request: &Request) -> Result<i64, RigError> {
        if !delta_rad.is_finite() {
            return Err(RigError::InvalidRequest(format!("{request:?}")));
        }
        Ok(self.arm.angle_to_half_steps(joint, delta_rad))
    }
}

impl Rig for SteppedRig {
    fn execute(&mut self, request: &Request) -> Result<Observation, RigError> {
        match request {
            Request::Read => Ok(self.observe(None)),
            Request::Move { joint, delta_rad } => {
                let n = self.half_steps(*joint, *delta_rad, request)?;
                for _ in 0..n.abs() {
                    self.step(*joint, n.signum(), request)?;
                }
                Ok(self.observe(None))
            }
            Request::Seek(s) => {
                let wanted = s.until == Until::Fired;
                let n = self.half_steps(s.joint, s.delta_rad, request)?;
                let spr = self.arm.half_steps_per_rad.get(s.joint);
                for k in 0..=n.abs() {
                    if self.fired == wanted {
                        return Ok(self.observe(Some(SeekOutcome::Found {
                            travel_rad: k as f64 / spr,
                        })));
                    }
                    if k < n.abs() {
                        self.step(s.joint, n.signum(), request)?;
                    }
                }
                Ok(self.observe(Some(SeekOutcome::Exhausted)))
            }
        }
    }

    fn truth(&self) -> Option<Joints> {
        Some(self.truth_pose())
    }
}
