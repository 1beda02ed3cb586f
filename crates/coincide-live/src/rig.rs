//! The live rig: the engine's requests carried out on a TeachMover.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use coincide_arm::{ArmConfig, Joint, Joints};
use coincide_engine::{Observation, Request, Rig, RigError, RigStats, SeekOutcome, Until};

use crate::protocol::{LinkError, Reading, SensorBoard, TeachMover, STUCK_EPSILON_V};
use crate::LiveConfig;

/// Where the trigger state comes from.
#[derive(Debug)]
pub enum Readout {
    /// A bit of the `@READ` input word (`LiveConfig::sensor_bit`, `sensor_active_high`).
    InputBit,
    /// The external sensor board (signal and trigger state).
    Board(SensorBoard),
}

/// The engine's rig on a TeachMover. Moves and seeks are sent as `@STEP`s of the joint's
/// motor (with the gripper compensation on the elbow); a roll as motors 4 and 5 turned
/// opposite ways (`roll_sign`, `roll_half_steps_per_deg`), the pitch held; a seek steps
/// `seek_step_half_steps` at a time, reading the sensor after each, always in the
/// direction the engine asked. Before each motion the rig checks it itself, against the
/// joint limits and `hard_floor_mm`, from the operator's start estimate and the
/// registers. After any error, or Ctrl-C (`stop`), it sends no further motion.
#[derive(Debug)]
pub struct LiveRig {
    arm: ArmConfig,
    config: LiveConfig,
    robot: TeachMover,
    readout: Readout,
    /// The operator's start estimate (work-space angles) at the counts `base`.
    start: Joints,
    base: [i64; 6],
    counts: [i64; 6],
    /// Roll half-steps commanded since connection.
    roll_commanded: i64,
    fired: bool,
    signal_v: Option<f64>,
    halted: Option<String>,
    stop: Arc<AtomicBool>,
    /// Over a descent: the board's signal when it last moved, and how far (mm) the
    /// motions since have lowered the sensor face.
    still_since: Option<(f64, f64)>,
    stats: RigStats,
    /// Half-widths of the box of poses the engine still holds possible (rad): the start
    /// region before the first fix, then the engine's own (`believe`).
    spread: Joints,
}

fn motor(joint: Joint) -> usize {
    match joint {
        Joint::Waist => 0,
        Joint::Shoulder => 1,
        Joint::Elbow => 2,
    }
}

impl LiveRig {
    /// Connects: reads the registers and the sensor before anything moves.
    pub fn connect(
        arm: ArmConfig,
        config: LiveConfig,
        mut robot: TeachMover,
        readout: Readout,
        start: Joints,
        stop: Arc<AtomicBool>,
    ) -> Result<Self, LinkError> {
        let mut readout = readout;
        robot.set_stop(stop.clone());
        if let Readout::Board(board) = &mut readout {
            board.set_stop(stop.clone());
        }
        let reading = robot.read()?;
        let mut rig = Self {
            arm,
            config,
            robot,
            readout,
            start,
            base: reading.counts,
            counts: reading.counts,
            roll_commanded: 0,
            fired: false,
            signal_v: None,
            halted: None,
            stop,
            still_since: None,
            stats: RigStats::default(),
            spread: Joints::default(),
        };
        rig.fired = rig.sense(&reading)?;
        Ok(rig)
    }

    /// The registers as joint angles from the counts at connection (rad).
    pub fn registers(&self) -> Joints {
        let mut j = Joints::default();
        for joint in Joint::ALL {
            let m = motor(joint);
            let steps = i64::from(self.config.motor_sign[m]) * (self.counts[m] - self.base[m]);
            j.set(joint, self.arm.half_steps_to_angle(joint, steps));
        }
        j
    }

    /// The wrist's roll and pitch from motors 4 and 5 since connection, in half-steps
    /// (halves where m5 − m4 or m4 + m5 is odd): roll = `roll_sign` · Δ(m5 − m4) / 2,
    /// pitch = Δ(m4 + m5) / 2.
    pub fn wrist_half_steps(&self) -> (f64, f64) {
        let d = |m: usize| (self.counts[m] - self.base[m]) as f64;
        let sign = f64::from(self.config.roll_sign);
        (sign * (d(4) - d(3)) / 2.0, (d(3) + d(4)) / 2.0)
    }

    /// The roll register (rad, from the roll at connection).
    pub fn roll_rad(&self) -> f64 {
        self.wrist_half_steps().0 / self.config.roll_half_steps_per_rad()
    }

    /// Where the arm was left, for messages.
    pub fn whereabouts(&self) -> String {
        let e = self.start + self.registers();
        format!(
            "the registers read waist {}, shoulder {}, elbow {}, wrist {} and {} (motor counts); by the start estimate the arm is at waist {:.3}°, shoulder {:.3}°, elbow {:.3}°, roll {:.3}°",
            self.counts[0],
            self.counts[1],
            self.counts[2],
            self.counts[3],
            self.counts[4],
            e.waist_rad.to_degrees(),
            e.shoulder_rad.to_degrees(),
            e.elbow_rad.to_degrees(),
            self.roll_rad().to_degrees()
        )
    }

    /// What a register disagreement on motors 4 and 5 means for the wrist: the pitch
    /// moved, or the roll did not follow its command (`None` where both agree).
    fn wrist_reading(&self, expected: &[i64; 6], read: &[i64; 6]) -> Option<String> {
        if expected[3..5] == read[3..5] {
            return None;
        }
        let sign = self.config.roll_sign as i64;
        let pitch = |c: &[i64; 6]| c[3] + c[4] - self.base[3] - self.base[4];
        let roll = |c: &[i64; 6]| sign * (c[4] - c[3] - self.base[4] + self.base[3]);
        Some(format!(
            "the wrist's motors 4 and 5 read {} and {}, the steps commanded put them at {} and {}: the pitch (m4 + m5)/2 is {} half-steps from its value at connection (never commanded), the roll {} half-steps where {} were commanded",
            read[3],
            read[4],
            expected[3],
            expected[4],
            pitch(read) as f64 / 2.0,
            roll(read) as f64 / 2.0,
            roll(expected) as f64 / 2.0
        ))
    }

    /// The wrist's registers against the driver's own commands: the pitch
    /// (m4 + m5)/2 must not move (the driver never commands it) and the roll must follow
    /// the roll commanded, each within `register_slack_half_steps`. The per-motor check
    /// of the protocol allows each motor its slack; this one holds the sum and the
    /// difference to it too (two motors creeping the same way are a pitch that moved).
    fn check_wrist(&mut self) -> Result<(), RigError> {
        let slack = f64::from(self.config.register_slack_half_steps);
        let (roll, pitch) = self.wrist_half_steps();
        let commanded = self.roll_commanded as f64;
        let why = if (2.0 * pitch).abs() > slack {
            Some(format!("the pitch (m4 + m5)/2 moved {pitch:+} half-steps"))
        } else if (2.0 * (roll - commanded)).abs() > slack {
            Some(format!(
                "the roll reads {roll:+} half-steps where {commanded:+} were commanded"
            ))
        } else {
            None
        };
        match why {
            None => Ok(()),
            Some(why) => Err(self.halt(format!(
                "the TeachMover cannot be trusted: the wrist's motors 4 and 5 read {} and {} (from {} and {} at connection): {why}, beyond `register_slack_half_steps` ({slack}): the wrist did not move as commanded",
                self.counts[3], self.counts[4], self.base[3], self.base[4]
            ))),
        }
    }

    fn sense(&mut self, reading: &Reading) -> Result<bool, LinkError> {
        self.stats.sensor_evaluations += 1;
        match &mut self.readout {
            Readout::InputBit => {
                let bit = (reading.input >> self.config.sensor_bit) & 1 == 1;
                Ok(bit == self.config.sensor_active_high)
            }
            Readout::Board(board) => {
                let (v, fired) = board.query()?;
                self.signal_v = Some(v);
                Ok(fired)
            }
        }
    }

    /// The sensor face's height (mm) by the start estimate and the registers.
    fn face_mm(&self) -> f64 {
        self.arm
            .sensor_face(&(self.start + self.registers()))
            .height_mm
    }

    /// The dead-sensor rule over a descent: a board signal that stays within
    /// [`STUCK_EPSILON_V`] while the sensor face comes down `board_stuck_descent_mm` in
    /// all (the sum of what each motion lowered it, by the estimate at that motion) is a
    /// stuck or dead sensor, except at the ends of the declared range, where an honest
    /// converter saturates. A motion that raises the face, or a signal that moves,
    /// starts the count again. `lowered_mm`: what the last motion lowered the face.
    fn check_descent(&mut self, lowered_mm: f64) -> Result<(), LinkError> {
        let (Readout::Board(board), Some(v)) = (&self.readout, self.signal_v) else {
            return Ok(());
        };
        let c = board.config();
        let saturated = v <= c.board_signal_min_v || v >= c.board_signal_max_v;
        match self.still_since {
            Some((v0, down))
                if !saturated && (v - v0).abs() < STUCK_EPSILON_V && lowered_mm >= 0.0 =>
            {
                let down = down + lowered_mm;
                self.still_since = Some((v0, down));
                if down >= c.board_stuck_descent_mm {
                    return Err(LinkError::BoardImpossible {
                        port: board.name().to_string(),
                        reading: format!("{v}"),
                        why: format!(
                            "the signal stayed at {v} V (within {STUCK_EPSILON_V} V) while the sensor face came down {down:.2} mm, at least `board_stuck_descent_mm` ({} mm): the sensor is dead or stuck",
                            c.board_stuck_descent_mm
                        ),
                    });
                }
            }
            _ => self.still_since = Some((v, 0.0)),
        }
        Ok(())
    }

    /// Refuses a motion while the board has said something unasked.
    fn check_board_quiet(&mut self) -> Result<(), LinkError> {
        match &mut self.readout {
            Readout::InputBit => Ok(()),
            Readout::Board(board) => board.check_quiet("before the next motion"),
        }
    }

    /// Stops the rig for good, with `why` and where the arm is.
    fn halt(&mut self, why: String) -> RigError {
        let e = RigError::Robot {
            why,
            halted: true,
            arm: self.whereabouts(),
        };
        self.halted = Some(e.to_string());
        e
    }

    fn link(&mut self, e: LinkError) -> RigError {
        match e {
            LinkError::Stopped { .. } => self.halt(e.to_string()),
            LinkError::Disagree {
                ref expected,
                ref read,
                ..
            } => match self.wrist_reading(expected, read) {
                Some(wrist) => self.halt(format!("the TeachMover cannot be trusted: {e}; {wrist}")),
                None => self.halt(format!("the TeachMover cannot be trusted: {e}")),
            },
            LinkError::Impossible { .. } => {
                self.halt(format!("the TeachMover cannot be trusted: {e}"))
            }
            LinkError::BoardImpossible { .. } | LinkError::Violation { .. } => {
                self.halt(format!("the sensor board cannot be trusted: {e}"))
            }
            _ => self.halt(format!("the TeachMover link failed: {e}")),
        }
    }

    /// The motor registers as last read.
    pub fn motor_counts(&self) -> [i64; 6] {
        self.counts
    }

    /// The driver's belief: the registers the acknowledged steps put them at, and a step
    /// whose outcome is unknown (see [`TeachMover::belief`]).
    pub fn belief(&self) -> (Option<[i64; 6]>, Option<[i64; 6]>) {
        self.robot.belief()
    }

    /// `@STEP` commands sent so far (repeats included).
    pub fn steps_sent(&self) -> u64 {
        self.robot.steps_sent
    }

    /// How far the true start may be from the start estimate (rad, per joint): the
    /// backstop then holds for every such pose until the engine says more (`believe`).
    pub fn set_start_uncertainty(&mut self, spread: Joints) {
        self.spread = spread;
    }

    /// Refuses a motion of `half_steps` of `joint` that would leave the joint limits or
    /// take the sensor face below the hard floor, for any pose the engine still holds
    /// possible (its latest estimate and box, or the start's before the first request).
    fn check(&self, joint: Joint, half_steps: i64) -> Result<(), RigError> {
        let now = self.start + self.registers();
        let end = now.moved(joint, self.arm.half_steps_to_angle(joint, half_steps));
        self.arm.check_limits(&end).map_err(RigError::Limit)?;
        let h = self.arm.lowest_face_over_box_mm(
            &now,
            &self.spread,
            joint,
            self.arm.half_steps_to_angle(joint, half_steps),
        );
        if h < self.config.hard_floor_mm {
            return Err(RigError::BelowFloor {
                joint,
                half_steps,
                face_mm: h,
                floor_mm: self.config.hard_floor_mm,
            });
        }
        Ok(())
    }

    /// One `@STEP` of `half_steps` of `joint`, then a read of the registers and sensor.
    fn step(&mut self, joint: Joint, half_steps: i64) -> Result<(), RigError> {
        let m = motor(joint);
        let mut counts = [0i64; 6];
        counts[m] = i64::from(self.config.motor_sign[m]) * half_steps;
        if joint == Joint::Elbow && self.config.gripper_follows_elbow {
            counts[5] = counts[2];
        }
        self.send_step(counts, half_steps)
    }

    /// One `@STEP` rolling the wrist by `half_steps` (motors 4 and 5 opposite ways),
    /// then a read, and the wrist's registers checked against the roll commanded.
    fn roll_step(&mut self, half_steps: i64) -> Result<(), RigError> {
        let sign = i64::from(self.config.roll_sign);
        let mut counts = [0i64; 6];
        counts[3] = -sign * half_steps;
        counts[4] = sign * half_steps;
        self.roll_commanded += half_steps;
        self.send_step(counts, half_steps)
    }

    /// `@STEP` of `counts`, then a read; the wrist's registers checked after it.
    fn send_step(&mut self, counts: [i64; 6], half_steps: i64) -> Result<(), RigError> {
        if self.stop.load(Ordering::SeqCst) {
            return Err(self.halt("stopped by the operator (Ctrl-C) before the next motion".into()));
        }
        if let Err(e) = self.check_board_quiet() {
            return Err(self.link(e));
        }
        let before_mm = self.face_mm();
        if let Err(e) = self.robot.step(counts) {
            return Err(self.link(e));
        }
        self.stats.half_steps_moved += half_steps.unsigned_abs();
        self.read()?;
        self.check_wrist()?;
        let lowered_mm = before_mm - self.face_mm();
        if let Err(e) = self.check_descent(lowered_mm) {
            return Err(self.link(e));
        }
        Ok(())
    }

    /// `@READ`, then the sensor: the registers and the trigger state now.
    fn read(&mut self) -> Result<(), RigError> {
        let sensed = self
            .robot
            .read()
            .and_then(|reading| Ok((reading.counts, self.sense(&reading)?)));
        match sensed {
            Ok((counts, fired)) => {
                self.counts = counts;
                self.fired = fired;
                Ok(())
            }
            Err(e) => Err(self.link(e)),
        }
    }

    fn observe(&self, seek: Option<SeekOutcome>) -> Observation {
        Observation {
            signal_v: self.signal_v,
            signal_held_v: None,
            roll_rad: Some(self.roll_rad()),
            registers: self.registers(),
            fired: self.fired,
            seek,
        }
    }
}

impl Rig for LiveRig {
    fn believe(&mut self, estimate: Joints, spread: Joints) {
        // The estimate is in work-space angles at the current registers.
        self.start = estimate - self.registers();
        self.spread = spread;
    }

    fn execute(&mut self, request: &Request) -> Result<Observation, RigError> {
        if let Some(why) = &self.halted {
            return Err(RigError::Robot {
                why: format!("halted earlier: {why}"),
                halted: false,
                arm: String::new(),
            });
        }
        match *request {
            Request::Read => {
                self.read()?;
                self.check_wrist()?;
                Ok(self.observe(None))
            }
            Request::Roll { delta_rad } => {
                if !delta_rad.is_finite() {
                    return Err(RigError::NotFinite {
                        request: request.to_string(),
                    });
                }
                let n = (delta_rad * self.config.roll_half_steps_per_rad()).round() as i64;
                let end = (self.roll_commanded + n) as f64 / self.config.roll_half_steps_per_rad();
                self.arm
                    .check_roll_limits(end)
                    .map_err(|source| RigError::RollLimit {
                        request: request.to_string(),
                        source,
                    })?;
                if n != 0 {
                    self.roll_step(n)?;
                }
                Ok(self.observe(None))
            }
            Request::Move { joint, delta_rad } => {
                if !delta_rad.is_finite() {
                    return Err(RigError::NotFinite {
                        request: request.to_string(),
                    });
                }
                let n = self.arm.angle_to_half_steps(joint, delta_rad);
                self.check(joint, n)?;
                if n != 0 {
                    self.step(joint, n)?;
                }
                Ok(self.observe(None))
            }
            Request::Seek(seek) => {
                if !seek.delta_rad.is_finite() {
                    return Err(RigError::NotFinite {
                        request: request.to_string(),
                    });
                }
                self.stats.seeks += 1;
                let total = self.arm.angle_to_half_steps(seek.joint, seek.delta_rad);
                self.check(seek.joint, total)?;
                let want = seek.until == Until::Fired;
                let dir = total.signum();
                let stride = i64::from(self.config.seek_step_half_steps);
                let mut moved = 0i64;
                // The signal a full stride before the switch, where the board reads one:
                // with the signal at the switch it brackets the threshold crossing.
                let mut held = None;
                while self.fired != want && moved < total.abs() {
                    let n = stride.min(total.abs() - moved);
                    held = self.signal_v.filter(|_| n == stride);
                    self.step(seek.joint, dir * n)?;
                    moved += n;
                }
                let outcome = if self.fired == want {
                    SeekOutcome::Found {
                        travel_rad: self.arm.half_steps_to_angle(seek.joint, moved).abs(),
                    }
                } else {
                    held = None;
                    SeekOutcome::Exhausted
                };
                Ok(Observation {
                    signal_held_v: held.filter(|_| moved > 0),
                    ..self.observe(Some(outcome))
                })
            }
        }
    }

    fn stats(&self) -> Option<RigStats> {
        Some(RigStats {
            sensor_dispatches: self.robot.round_trips,
            ..self.stats
        })
    }

    fn signal_v(&self) -> Option<f64> {
        self.signal_v
    }
}
