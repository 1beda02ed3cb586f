//! The scans' readings and profiles, and the rig that takes them.

use coincide_arm::{ArmConfig, Joint, Joints};
use coincide_engine::{Observation, Request, Rig, RigError};
use serde::{Deserialize, Serialize};

use super::{Scan, FLAT_ENDS, POSE_MARGIN_MM, TAKEUP_HALF_STEPS};
use crate::Error;

/// One reading of a scan: the registers (rad) and the signal (V).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Reading {
    pub registers: Joints,
    pub signal_v: f64,
}

/// The registers where the signal passes `level` between two readings (linear).
fn between(a: &Reading, b: &Reading, level: f64) -> Joints {
    let t = (level - a.signal_v) / (b.signal_v - a.signal_v);
    a.registers + (b.registers - a.registers) * t
}

/// Where the signal first falls through `level` along the readings.
fn falling_crossing(readings: &[Reading], level: f64) -> Option<Joints> {
    readings.windows(2).find_map(|w| {
        (w[0].signal_v >= level && w[1].signal_v < level).then(|| between(&w[0], &w[1], level))
    })
}

/// A scan as measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Profile {
    pub scan: Scan,
    pub readings: Vec<Reading>,
    /// The signal over paper and over ink (V): the first two and the last two readings.
    pub paper_v: f64,
    pub ink_v: f64,
    /// The registers where the signal crossed half-way between the two levels.
    pub half_level: Joints,
    /// Where it fell through the trigger's off threshold: the bit's release.
    pub release: Option<Joints>,
}

impl Profile {
    pub(super) fn of(scan: Scan, readings: Vec<Reading>, off_v: f64) -> Result<Self, Error> {
        let n = readings.len();
        let name = || {
            format!(
                "the line {:?} scan at a face height of {:.1} mm, roll {}°",
                scan.line, scan.face_mm, scan.roll_deg
            )
        };
        if n < 8 {
            return Err(Error::Calibration(format!("{}: only {n} readings", name())));
        }
        let paper_v = 0.5 * (readings[0].signal_v + readings[1].signal_v);
        let ink_v = 0.5 * (readings[n - 1].signal_v + readings[n - 2].signal_v);
        let contrast = paper_v - ink_v;
        if contrast.is_nan() || contrast <= 0.0 {
            return Err(Error::Calibration(format!(
                "{}: the signal over the ink ({ink_v:.4} V) is not below the paper's ({paper_v:.4} V); is the target under the sensor, and the ink darker than the paper in the infrared?",
                name()
            )));
        }
        let ends = [
            (readings[0].signal_v - readings[2].signal_v).abs(),
            (readings[n - 1].signal_v - readings[n - 3].signal_v).abs(),
        ];
        if ends.iter().any(|d| *d > FLAT_ENDS * contrast) {
            return Err(Error::Calibration(format!(
                "{}: the signal still changes at the ends of the scan ({:.2} % and {:.2} % of the contrast): the footprint is wider than the scan, or another edge is under it",
                name(),
                100.0 * ends[0] / contrast,
                100.0 * ends[1] / contrast
            )));
        }
        let half_level = falling_crossing(&readings, 0.5 * (paper_v + ink_v)).ok_or_else(|| {
            Error::Calibration(format!(
                "{}: the signal never falls through its half level",
                name()
            ))
        })?;
        let release = falling_crossing(&readings, off_v);
        Ok(Self {
            scan,
            readings,
            paper_v,
            ink_v,
            half_level,
            release,
        })
    }
}

/// The scans' rig: the registers' work-space offsets as the initialization left them,
/// every motion checked against the limits and the surface.
pub(super) struct Scanner<'a> {
    pub(super) rig: &'a mut dyn Rig,
    pub(super) arm: &'a ArmConfig,
    /// Work-space angles = registers + offsets (the initialization's estimate).
    pub(super) offsets: Joints,
    pub(super) registers: Joints,
    pub(super) roll_rad: f64,
    /// The last observation's signal.
    pub(super) signal_v: Option<f64>,
    pub(super) clearance_mm: f64,
    pub(super) half_steps: u64,
    pub(super) readings: u64,
}

impl Scanner<'_> {
    fn work(&self) -> Joints {
        self.registers + self.offsets
    }

    fn face_mm(&self) -> f64 {
        self.arm.sensor_face(&self.work()).height_mm
    }

    pub(super) fn observe(&mut self, request: Request) -> Result<Observation, Error> {
        let o = self
            .rig
            .execute(&request)
            .map_err(|e| rig_error(e, &request))?;
        let d = self.arm.to_half_steps(&o.registers) - self.arm.to_half_steps(&self.registers);
        self.half_steps += (d.waist.abs() + d.shoulder.abs() + d.elbow.abs()) as u64;
        self.registers = o.registers;
        self.signal_v = o.signal_v;
        Ok(o)
    }

    /// Turns `joint` by `delta_rad`, refused where the estimate (less its margin) would
    /// bring the face near the surface or a joint past its limits.
    fn turn(&mut self, joint: Joint, delta_rad: f64) -> Result<(), Error> {
        let from = self.work();
        let lowest = self.arm.lowest_face_mm(&from, joint, delta_rad) - POSE_MARGIN_MM;
        let mut to = from;
        match joint {
            Joint::Waist => to.waist_rad += delta_rad,
            Joint::Shoulder => to.shoulder_rad += delta_rad,
            Joint::Elbow => to.elbow_rad += delta_rad,
        }
        if lowest < self.clearance_mm {
            return Err(Error::Calibration(format!(
                "refused: turning the {joint} by {:+.3}° would bring the sensor face within {:.1} mm of the surface, allowing for the pose's uncertainty of {POSE_MARGIN_MM} mm",
                delta_rad.to_degrees(),
                lowest + POSE_MARGIN_MM
            )));
        }
        self.arm.check_limits(&to).map_err(|e| {
            Error::Calibration(format!(
                "refused: turning the {joint} by {:+.3}° would pass a joint limit ({e})",
                delta_rad.to_degrees()
            ))
        })?;
        self.observe(Request::Move { joint, delta_rad }).map(|_| ())
    }

    /// Turns `joint` by `n` half-steps.
    fn steps(&mut self, joint: Joint, n: i64) -> Result<(), Error> {
        self.turn(joint, n as f64 / self.arm.half_steps_per_rad.get(joint))
    }

    /// Moves to the work-space pose `to`: the shoulder up first (the face 3 mm above the
    /// higher of here and there), the waist (its last motion toward the body, as line A's
    /// seek), the elbow, and the shoulder down last (as step 1, so the shoulder's play is
    /// taken up alike at every reading).
    pub(super) fn go_to(&mut self, to: Joints, toward_body: f64) -> Result<(), Error> {
        let face_now = self.face_mm();
        let face_to = self.arm.sensor_face(&to).height_mm;
        let lift = (face_now.max(face_to) + 3.0 - face_now).max(3.0);
        let per_mm = 1.0 / (self.arm.l1_mm * self.work().shoulder_rad.cos()).max(20.0);
        self.turn(Joint::Shoulder, lift * per_mm)?;
        let d = to.waist_rad - self.work().waist_rad;
        let back = TAKEUP_HALF_STEPS as f64 / self.arm.half_steps_per_rad.get(Joint::Waist);
        if d * toward_body < 0.0 {
            // Past it away from the body, and back.
            self.turn(Joint::Waist, d - toward_body * back)?;
            self.turn(Joint::Waist, toward_body * back)?;
        } else if d.abs() > 1e-12 {
            self.turn(Joint::Waist, d)?;
        }
        let d = to.elbow_rad - self.work().elbow_rad;
        if d.abs() > 1e-12 {
            self.turn(Joint::Elbow, d)?;
        }
        let d = to.shoulder_rad - self.work().shoulder_rad;
        self.turn(Joint::Shoulder, d)
    }

    pub(super) fn roll(&mut self, delta_deg: f64) -> Result<(), Error> {
        let delta_rad = delta_deg.to_radians();
        let request = Request::Roll { delta_rad };
        let before = self.roll_rad;
        let o = self
            .rig
            .execute(&request)
            .map_err(|e| roll_error(e, delta_deg))?;
        let step = 1.0 / self.arm.wrist.roll_half_steps_per_rad();
        self.half_steps += (delta_rad.abs() / step).round() as u64;
        let now = o.roll_rad.ok_or_else(|| {
            Error::Calibration("the rig reports no wrist roll register: calibrate needs the roll (motors 4 and 5 on the TeachMover)".into())
        })?;
        if ((now - before) - delta_rad).abs() > 1.01 * step {
            return Err(Error::Calibration(format!(
                "the wrist does not roll as commanded: asked {delta_deg:+.2}°, its register moved {:+.2}°; check the wrist's motors 4 and 5 and the live settings roll_sign and roll_half_steps_per_deg",
                (now - before).to_degrees()
            )));
        }
        self.roll_rad = now;
        self.registers = o.registers;
        Ok(())
    }

    /// The registers and the signal now.
    pub(super) fn reading(&mut self) -> Result<Reading, Error> {
        let signal_v = self.signal_v.filter(|v| v.is_finite()).ok_or_else(|| {
            Error::Calibration("the rig reports no analog signal: calibrate needs it (--rig sim with the physical sensor, or --rig live with --sensor-port)".into())
        })?;
        self.readings += 1;
        Ok(Reading {
            registers: self.registers,
            signal_v,
        })
    }

    /// `n` strides of `stride` half-steps of `joint` in direction `dir`, a reading before
    /// the first and after each. With `level_mm`, the shoulder keeps the face at that
    /// height after each stride, to within half its half-step (a correction upward goes
    /// past and comes back down, so the shoulder's play stays taken up downward), and
    /// each reading is brought to that height by the signal's slope over height, measured
    /// first over the paper with two half-steps of the shoulder down.
    pub(super) fn scan(
        &mut self,
        joint: Joint,
        dir: i64,
        n: usize,
        stride: i64,
        level_mm: Option<f64>,
    ) -> Result<Vec<Reading>, Error> {
        self.observe(Request::Read)?;
        let slope = match level_mm {
            Some(_) => Some(self.log_slope()?),
            None => None,
        };
        let mut out = vec![self.level_reading(level_mm, slope)?];
        for _ in 0..n {
            self.steps(joint, dir * stride)?;
            if let Some(aim) = level_mm {
                let k = ((self.face_mm() - aim) / self.face_per_shoulder_step()).round() as i64;
                if k > 0 {
                    self.steps(Joint::Shoulder, -k)?;
                } else if k < 0 {
                    self.steps(Joint::Shoulder, -k + TAKEUP_HALF_STEPS)?;
                    self.steps(Joint::Shoulder, -TAKEUP_HALF_STEPS)?;
                }
            }
            out.push(self.level_reading(level_mm, slope)?);
        }
        Ok(out)
    }

    /// The face's rise for a half-step of the shoulder here (mm).
    fn face_per_shoulder_step(&self) -> f64 {
        self.arm.l1_mm * self.work().shoulder_rad.cos()
            / self.arm.half_steps_per_rad.get(Joint::Shoulder)
    }

    /// The signal's logarithmic slope over the face's height here (1/mm): readings two
    /// half-steps of the shoulder apart, down, then back up past and down again.
    fn log_slope(&mut self) -> Result<f64, Error> {
        let top = self.reading()?;
        let h_top = self.face_mm();
        self.steps(Joint::Shoulder, -2)?;
        let low = self.reading()?;
        let h_low = self.face_mm();
        self.steps(Joint::Shoulder, 2 + TAKEUP_HALF_STEPS)?;
        self.steps(Joint::Shoulder, -TAKEUP_HALF_STEPS)?;
        let k = (top.signal_v / low.signal_v).ln() / (h_top - h_low);
        if !(k.is_finite() && top.signal_v > 0.0 && low.signal_v > 0.0) {
            return Err(Error::Calibration(format!(
                "the signal over the paper ({:.4} V and {:.4} V at {h_top:.2} and {h_low:.2} mm) gives no slope over height",
                top.signal_v, low.signal_v
            )));
        }
        Ok(k)
    }

    /// A reading, brought to the face height `level_mm` by the slope where given.
    fn level_reading(
        &mut self,
        level_mm: Option<f64>,
        slope: Option<f64>,
    ) -> Result<Reading, Error> {
        let mut r = self.reading()?;
        if let (Some(aim), Some(k)) = (level_mm, slope) {
            r.signal_v *= (-k * (self.face_mm() - aim)).exp();
        }
        Ok(r)
    }
}

fn rig_error(e: RigError, request: &Request) -> Error {
    Error::CalibrationFailed(format!("the rig failed on '{request}': {e}"))
}

fn roll_error(e: RigError, delta_deg: f64) -> Error {
    Error::Calibration(format!(
        "the wrist does not roll as commanded ({delta_deg:+.1}°): {e}; check the wrist's motors 4 and 5 and the live settings roll_sign and roll_half_steps_per_deg"
    ))
}

/// The shoulder and forearm angles (rad) that put W at radial `r_mm` and height `y_mm`,
/// the elbow above, the forearm's angle as the registers count it (continuous with the
/// default start's 277°); `None` out of reach.
pub(super) fn arm_pose(arm: &ArmConfig, r_mm: f64, y_mm: f64) -> Option<(f64, f64)> {
    let dy = y_mm - arm.h_mm;
    let d = r_mm.hypot(dy);
    let c = (arm.l1_mm * arm.l1_mm + d * d - arm.l2_mm * arm.l2_mm) / (2.0 * arm.l1_mm * d);
    if !(-1.0..=1.0).contains(&c) {
        return None;
    }
    let a = dy.atan2(r_mm) + c.acos();
    let fore = (dy - arm.l1_mm * a.sin()).atan2(r_mm - arm.l1_mm * a.cos());
    Some((a, fore.rem_euclid(std::f64::consts::TAU)))
}

/// The forearm angle (rad) that puts W at radius `r_mm` with the upper arm at `a_rad`,
/// the forearm pointing down from the elbow.
pub(super) fn forearm_for_radius(arm: &ArmConfig, a_rad: f64, r_mm: f64) -> Option<f64> {
    let c = (r_mm - arm.l1_mm * a_rad.cos()) / arm.l2_mm;
    (-1.0..=1.0)
        .contains(&c)
        .then(|| std::f64::consts::TAU - c.acos())
}
