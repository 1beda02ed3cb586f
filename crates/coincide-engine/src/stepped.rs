//! The stepped rig: the arm in integer half-steps, as a TeachMover moves, with optional
//! backlash and missed steps. Each motion is planned half-step by half-step (limits,
//! collisions); the sensor ([`PathSensor`]) is asked about the whole path at once: the
//! first state change along it, or its final state.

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
    /// Play between the wrist's motors and the roll (roll half-steps).
    pub roll_backlash_half_steps: i64,
    /// Probability that a commanded half-step does not move the motor (the register
    /// counts it anyway: a stepper slipping without notice).
    pub missed_step_probability: f64,
    pub seed: u64,
}

impl Default for Actuators {
    fn default() -> Self {
        Self {
            backlash_half_steps: [0; 3],
            roll_backlash_half_steps: 0,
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

/// Where the sensor face is after a half-step: the centre of the package's face in
/// world coordinates (mm; with the wrist's mount offset, see
/// [`ArmConfig::package_pose`]), the azimuth of the arm's plane (rad), and the azimuth
/// of the package's baseline (rad): the plane's turned by the wrist roll.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FacePose {
    pub world_mm: [f64; 3],
    pub azimuth_rad: f64,
    pub baseline_rad: f64,
}

impl FacePose {
    /// A face at `world_mm` with the wrist at roll 0: the baseline along the arm's plane
    /// at `azimuth_rad`.
    pub fn unrolled(world_mm: [f64; 3], azimuth_rad: f64) -> Self {
        Self {
            world_mm,
            azimuth_rad,
            baseline_rad: azimuth_rad,
        }
    }
}

/// The sensor as a stepped rig sees it: the trigger output along a path of face poses,
/// evaluated a whole path at a time (one batch for a physical sensor on the GPU).
pub trait PathSensor: std::fmt::Debug + Send {
    /// The index of the first pose in `path` at which a sensor that was `fired` just
    /// before the path changes state; `None` if it holds its state to the end.
    fn first_change(&mut self, fired: bool, path: &[FacePose]) -> Result<Option<usize>, RigError>;

    /// The trigger output after the whole path.
    fn final_state(&mut self, mut fired: bool, mut path: &[FacePose]) -> Result<bool, RigError> {
        while let Some(i) = self.first_change(fired, path)? {
            fired = !fired;
            path = &path[i + 1..];
        }
        Ok(fired)
    }

    /// Sensor evaluations so far (flux computations for a physical sensor).
    fn evaluations(&self) -> u64;

    /// Sensor dispatches so far (batches handed to a flux backend).
    fn dispatches(&self) -> u64 {
        0
    }

    /// Restarts the sensor's noise from `seed`, for the next run of a study.
    fn reseed(&mut self, _seed: u64) {}

    /// The analog signal (V) at the last pose evaluated, where the sensor has one.
    fn signal_v(&self) -> Option<f64> {
        None
    }

    /// Where the last `first_change` found a change and the sensor has an analog
    /// signal: the signal (V) at the pose before the change (the last that held; for a
    /// change at the path's first pose, the pose the path started from). With
    /// `signal_v` it brackets the threshold crossing.
    fn held_signal_v(&self) -> Option<f64> {
        None
    }

    /// A copy that answers as this one does, for another thread's runs (a study spreads
    /// its runs over the cores); `None` where the sensor cannot be copied (a GPU device).
    fn try_clone(&self) -> Option<Box<dyn PathSensor>> {
        None
    }

    /// `clients` sensors that answer as this one does, for as many threads, sharing one
    /// evaluation in lockstep (a GPU answering every thread's pending batch in one
    /// dispatch); this sensor back where it cannot be shared.
    fn lockstep(
        self: Box<Self>,
        clients: usize,
    ) -> Result<Vec<Box<dyn PathSensor>>, Box<dyn PathSensor>>;
}

/// The report's ideal sensor over a target, as a [`PathSensor`].
#[derive(Debug, Clone)]
pub struct IdealPathSensor {
    pub sensor: IdealSensor,
    pub target: TargetDescriptor,
    evaluations: u64,
}

impl IdealPathSensor {
    pub fn new(sensor: IdealSensor, target: TargetDescriptor) -> Self {
        Self {
            sensor,
            target,
            evaluations: 0,
        }
    }
}

impl PathSensor for IdealPathSensor {
    fn first_change(&mut self, fired: bool, path: &[FacePose]) -> Result<Option<usize>, RigError> {
        for (i, p) in path.iter().enumerate() {
            self.evaluations += 1;
            if self.sensor.next_state(fired, p.world_mm, &self.target) != fired {
                return Ok(Some(i));
            }
        }
        Ok(None)
    }

    fn evaluations(&self) -> u64 {
        self.evaluations
    }

    fn try_clone(&self) -> Option<Box<dyn PathSensor>> {
        Some(Box::new(self.clone()))
    }

    fn lockstep(
        self: Box<Self>,
        _clients: usize,
    ) -> Result<Vec<Box<dyn PathSensor>>, Box<dyn PathSensor>> {
        Err(self)
    }
}

/// The rig's state after one half-step of a planned path.
#[derive(Debug, Clone)]
struct Step {
    registers: HalfSteps,
    motor: HalfSteps,
    joint: HalfSteps,
    roll: Roll,
    rng: ChaCha8Rng,
    face: FacePose,
}

/// The wrist roll in half-steps: its register, its motors (the differential's roll),
/// and the roll itself, which follows the motors through the play.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
struct Roll {
    register: i64,
    motor: i64,
    joint: i64,
}

/// A simulated arm that moves in half-steps. Registers count commanded half-steps from
/// the start pose; each joint follows its motor through a backlash gap (the play
/// operator: the joint stays within `[motor − b, motor]`). A move or a seek is planned
/// half-step by half-step (limits and collisions checked at each), then the sensor is
/// asked about the whole path at once.
#[derive(Debug)]
pub struct SteppedRig {
    arm: ArmConfig,
    sensor: Box<dyn PathSensor>,
    actuators: Actuators,
    /// The true pose at register zero.
    start: Joints,
    registers: HalfSteps,
    motor: HalfSteps,
    joint: HalfSteps,
    roll: Roll,
    /// Where the sensor package's centre truly sits off the roll axis (mm, the package
    /// frame at roll 0): the simulation's truth ([`with_mount_offset`](Self::with_mount_offset)).
    mount_offset_mm: [f64; 2],
    fired: bool,
    rng: ChaCha8Rng,
    /// Half-steps commanded so far (all joints).
    pub half_steps_moved: u64,
    /// Seeks answered so far.
    pub seeks: u64,
}

impl SteppedRig {
    /// The stepped rig with the report's ideal sensor over `target`.
    pub fn new(
        arm: ArmConfig,
        target: TargetDescriptor,
        sensor: IdealSensor,
        actuators: Actuators,
        start: Joints,
    ) -> Self {
        Self::with_sensor(
            arm,
            Box::new(IdealPathSensor::new(sensor, target)),
            actuators,
            start,
        )
        .unwrap_or_else(|_| unreachable!("the ideal sensor cannot fail"))
    }

    /// The stepped rig with any sensor (a physical one from `coincide-sim`).
    pub fn with_sensor(
        arm: ArmConfig,
        mut sensor: Box<dyn PathSensor>,
        actuators: Actuators,
        start: Joints,
    ) -> Result<Self, RigError> {
        let face = face_pose(&arm, &start, 0.0, [0.0, 0.0]);
        let fired = sensor.final_state(false, &[face])?;
        Ok(Self {
            rng: ChaCha8Rng::seed_from_u64(actuators.seed),
            arm,
            sensor,
            actuators,
            start,
            registers: HalfSteps::default(),
            motor: HalfSteps::default(),
            joint: HalfSteps::default(),
            roll: Roll::default(),
            mount_offset_mm: [0.0, 0.0],
            fired,
            half_steps_moved: 0,
            seeks: 0,
        })
    }

    /// The same rig with the sensor package's centre truly `mount_offset_mm` off the
    /// roll axis (mm, in the package frame at roll 0): a simulation option, the truth
    /// the engine does not know (its arm settings hold its belief). Call it before the
    /// first request: the sensor's state at the start is evaluated again.
    pub fn with_mount_offset(mut self, mount_offset_mm: [f64; 2]) -> Result<Self, RigError> {
        self.mount_offset_mm = mount_offset_mm;
        let face = self.face_at(&self.joint, self.roll.joint);
        self.fired = self.sensor.final_state(false, &[face])?;
        Ok(self)
    }

    /// The true pose: the start plus the joints' half-steps.
    pub fn truth_pose(&self) -> Joints {
        self.start + self.arm.from_half_steps(&self.joint)
    }

    /// The true wrist roll (rad): its half-steps from the start's roll 0.
    pub fn truth_roll_rad(&self) -> f64 {
        self.arm.wrist.roll_half_steps_to_rad(self.roll.joint)
    }

    /// The face at joint half-steps `joints` and roll half-steps `roll`.
    fn face_at(&self, joints: &HalfSteps, roll: i64) -> FacePose {
        let pose = self.start + self.arm.from_half_steps(joints);
        face_pose(
            &self.arm,
            &pose,
            self.arm.wrist.roll_half_steps_to_rad(roll),
            self.mount_offset_mm,
        )
    }

    /// Ends the rig and hands its sensor back (a study reuses it: its artwork and tables
    /// are made once).
    pub fn into_sensor(self) -> Box<dyn PathSensor> {
        self.sensor
    }

    /// The sensor's evaluations and dispatches so far.
    pub fn sensor_counts(&self) -> (u64, u64) {
        (self.sensor.evaluations(), self.sensor.dispatches())
    }

    fn observe(&self, seek: Option<SeekOutcome>) -> Observation {
        let found = matches!(seek, Some(SeekOutcome::Found { travel_rad }) if travel_rad > 0.0);
        Observation {
            signal_v: self.sensor.signal_v(),
            signal_held_v: if found {
                self.sensor.held_signal_v()
            } else {
                None
            },
            roll_rad: Some(self.arm.wrist.roll_half_steps_to_rad(self.roll.register)),
            registers: self.arm.from_half_steps(&self.registers),
            fired: self.fired,
            seek,
        }
    }

    /// Plans `n` half-steps of `joint` in direction `dir` (±1) from the present state:
    /// the state after each, up to the first that a joint stop or the surface refuses
    /// (that error comes second).
    fn plan(
        &self,
        joint: Joint,
        dir: i64,
        n: i64,
        request: &Request,
    ) -> (Vec<Step>, Option<RigError>) {
        let i = index(joint);
        let b = self.actuators.backlash_half_steps[i].max(0);
        let p = self.actuators.missed_step_probability;
        let (mut registers, mut motor, mut joints, mut rng) =
            (self.registers, self.motor, self.joint, self.rng.clone());
        let mut steps = Vec::with_capacity(n.unsigned_abs() as usize);
        for _ in 0..n {
            registers.set(joint, registers.get(joint) + dir);
            let missed = p > 0.0 && rng.random::<f64>() < p;
            if !missed {
                let m = motor.get(joint) + dir;
                motor.set(joint, m);
                joints.set(joint, joints.get(joint).clamp(m - b, m));
            }
            let pose = self.start + self.arm.from_half_steps(&joints);
            if let Err(e) = self.arm.check_limits(&pose) {
                return (steps, Some(RigError::Limit(e)));
            }
            let face = face_pose(
                &self.arm,
                &pose,
                self.arm.wrist.roll_half_steps_to_rad(self.roll.joint),
                self.mount_offset_mm,
            );
            if face.world_mm[2] < 0.0 {
                return (
                    steps,
                    Some(RigError::Collision {
                        height_mm: face.world_mm[2],
                        request: format!("{request:?}"),
                    }),
                );
            }
            steps.push(Step {
                registers,
                motor,
                joint: joints,
                roll: self.roll,
                rng: rng.clone(),
                face,
            });
        }
        (steps, None)
    }

    /// Plans `n` roll half-steps in direction `dir` (±1): the roll follows its motors
    /// through its own play (`roll_backlash_half_steps`), each half-step may be missed,
    /// and the first past `wrist.roll_limits_deg` refuses the rest.
    fn plan_roll(&self, dir: i64, n: i64, request: &Request) -> (Vec<Step>, Option<RigError>) {
        let b = self.actuators.roll_backlash_half_steps.max(0);
        let p = self.actuators.missed_step_probability;
        let (mut roll, mut rng) = (self.roll, self.rng.clone());
        let mut steps = Vec::with_capacity(n.unsigned_abs() as usize);
        for _ in 0..n {
            roll.register += dir;
            let missed = p > 0.0 && rng.random::<f64>() < p;
            if !missed {
                roll.motor += dir;
                roll.joint = roll.joint.clamp(roll.motor - b, roll.motor);
            }
            let rad = self.arm.wrist.roll_half_steps_to_rad(roll.joint);
            if let Err(source) = self.arm.check_roll_limits(rad) {
                return (
                    steps,
                    Some(RigError::RollLimit {
                        request: request.to_string(),
                        source,
                    }),
                );
            }
            steps.push(Step {
                registers: self.registers,
                motor: self.motor,
                joint: self.joint,
                roll,
                rng: rng.clone(),
                face: self.face_at(&self.joint, roll.joint),
            });
        }
        (steps, None)
    }

    /// Takes the rig to the state after `step` (`taken` half-steps commanded).
    fn commit(&mut self, step: &Step, taken: usize) {
        self.registers = step.registers;
        self.motor = step.motor;
        self.joint = step.joint;
        self.roll = step.roll;
        self.rng = step.rng.clone();
        self.half_steps_moved += taken as u64;
    }

    /// Takes the rig to the end of a planned path that the sensor did not stop: the
    /// refusal that cut it short (its half-step was commanded too), or `seek` observed.
    fn finish_path(
        &mut self,
        steps: &[Step],
        error: Option<RigError>,
        seek: Option<SeekOutcome>,
    ) -> Result<Observation, RigError> {
        if let Some(last) = steps.last() {
            self.commit(last, steps.len());
        }
        match error {
            Some(e) => {
                self.half_steps_moved += 1;
                Err(e)
            }
            None => Ok(self.observe(seek)),
        }
    }

    fn half_steps(&self, joint: Joint, delta_rad: f64, request: &Request) -> Result<i64, RigError> {
        if !delta_rad.is_finite() {
            return Err(RigError::NotFinite {
                request: request.to_string(),
            });
        }
        Ok(self.arm.angle_to_half_steps(joint, delta_rad))
    }
}

fn face_pose(arm: &ArmConfig, pose: &Joints, roll_rad: f64, mount_offset_mm: [f64; 2]) -> FacePose {
    let p = arm.package_pose(pose, roll_rad, mount_offset_mm);
    FacePose {
        world_mm: p.centre_mm,
        azimuth_rad: pose.waist_rad,
        baseline_rad: p.baseline_rad,
    }
}

impl Rig for SteppedRig {
    fn execute(&mut self, request: &Request) -> Result<Observation, RigError> {
        match request {
            Request::Read => Ok(self.observe(None)),
            Request::Move { joint, delta_rad } => {
                let n = self.half_steps(*joint, *delta_rad, request)?;
                let (steps, error) = self.plan(*joint, n.signum(), n.abs(), request);
                let faces: Vec<FacePose> = steps.iter().map(|s| s.face).collect();
                self.fired = self.sensor.final_state(self.fired, &faces)?;
                self.finish_path(&steps, error, None)
            }
            Request::Roll { delta_rad } => {
                if !delta_rad.is_finite() {
                    return Err(RigError::NotFinite {
                        request: request.to_string(),
                    });
                }
                let n = self.arm.wrist.roll_to_half_steps(*delta_rad);
                let (steps, error) = self.plan_roll(n.signum(), n.abs(), request);
                let faces: Vec<FacePose> = steps.iter().map(|s| s.face).collect();
                self.fired = self.sensor.final_state(self.fired, &faces)?;
                self.finish_path(&steps, error, None)
            }
            Request::Seek(s) => {
                self.seeks += 1;
                let wanted = s.until == Until::Fired;
                let spr = self.arm.half_steps_per_rad.get(s.joint);
                if self.fired == wanted {
                    return Ok(self.observe(Some(SeekOutcome::Found { travel_rad: 0.0 })));
                }
                let n = self.half_steps(s.joint, s.delta_rad, request)?;
                let (steps, error) = self.plan(s.joint, n.signum(), n.abs(), request);
                let faces: Vec<FacePose> = steps.iter().map(|s| s.face).collect();
                match self.sensor.first_change(self.fired, &faces)? {
                    Some(k) => {
                        self.commit(&steps[k], k + 1);
                        self.fired = wanted;
                        Ok(self.observe(Some(SeekOutcome::Found {
                            travel_rad: (k + 1) as f64 / spr,
                        })))
                    }
                    None => self.finish_path(&steps, error, Some(SeekOutcome::Exhausted)),
                }
            }
        }
    }

    fn signal_v(&self) -> Option<f64> {
        self.sensor.signal_v()
    }

    fn truth(&self) -> Option<Joints> {
        Some(self.truth_pose())
    }

    fn truth_roll(&self) -> Option<f64> {
        Some(self.truth_roll_rad())
    }

    fn stats(&self) -> Option<crate::RigStats> {
        Some(crate::RigStats {
            half_steps_moved: self.half_steps_moved,
            seeks: self.seeks,
            sensor_evaluations: self.sensor.evaluations(),
            sensor_dispatches: self.sensor.dispatches(),
        })
    }
}
