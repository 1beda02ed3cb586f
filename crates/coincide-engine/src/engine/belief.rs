//! The engine's belief with an uncertain start: the box of poses still consistent with
//! the observations around its estimate, the checks over it, and the step-1 descent it
//! makes safe.

use coincide_arm::{lowest_sin, Joint, Joints};

use super::{Action, Engine, EngineError, Phase, Until};
use crate::model::{from_vertical_rad, Geometry};

impl Engine {
    /// The start checks for every pose the start's uncertainty allows (the estimate's
    /// own passed): limits, the side of line A, the forearm's tolerance; and what the
    /// sensor says at the start. Each refusal names the dimension and its largest safe
    /// value.
    pub(super) fn check_start_region(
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
        let h = self.fires_at_mm();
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
    pub(super) fn uncertain(&self) -> bool {
        self.spread.shoulder_rad > 0.0 || self.spread.elbow_rad > 0.0
    }

    /// The 8 corners of the box of consistent poses around `pose`.
    pub(super) fn corners(&self, pose: &Joints) -> Vec<Joints> {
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
    pub(super) fn swept(
        &self,
        pose: &Joints,
        joint: Joint,
        moving: Joint,
        delta_rad: f64,
    ) -> (f64, f64) {
        let (c, w) = (pose.get(joint), self.spread.get(joint));
        let (lo, hi) = (c - w, c + w);
        if joint == moving {
            (lo.min(lo + delta_rad), hi.max(hi + delta_rad))
        } else {
            (lo, hi)
        }
    }

    /// The lowest face height over every pose of the consistent box along a motion.
    pub(super) fn box_lowest_face_mm(&self, pose: &Joints, joint: Joint, delta_rad: f64) -> f64 {
        self.arm
            .lowest_face_over_box_mm(pose, &self.spread, joint, delta_rad)
    }

    /// The lowest face height along a motion of `joint` by `delta_rad`, over every pose
    /// still consistent with the observations: the estimate's own where the start is
    /// certain; after a step 1 fired, an elbow motion from each consistent elbow angle
    /// with the shoulder tied to it by the height where it fired; else the box's.
    pub(super) fn lowest_face_over_consistent_mm(
        &self,
        pose: &Joints,
        joint: Joint,
        delta_rad: f64,
    ) -> f64 {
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
    pub(super) fn not_fired(&mut self, phase: Phase) -> Result<(), EngineError> {
        let pose = self.pose()?;
        let (b0, b1) = self.swept(&pose, Joint::Elbow, Joint::Elbow, 0.0);
        let highest_sin_b = -lowest_sin(b0 + std::f64::consts::PI, b1 + std::f64::consts::PI);
        let h = self.fires_at_mm() - self.config.trigger_margin_mm;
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

    /// A step-1 seek with an uncertain start: down until the sensor fires, at most until
    /// the lowest consistent pose reaches the clearance (the next seek goes on from
    /// there, the box narrowed by the sensor's silence).
    pub(super) fn descend(&mut self, phase: Phase, pose: &Joints) -> Result<Action, EngineError> {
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
        // With the signal guard, at most a probe's depth at a time (by the estimate).
        let travel = match self.guarding() {
            true => travel.max(-self.shoulder_for_drop(pose, GUARD.descent_probe_mm)),
            false => travel,
        };
        self.seek(phase, Joint::Shoulder, travel, Until::Fired)
    }

    /// Whether the signal guards the descent: an uncertain start, a rig that reads the
    /// analog signal (its thresholds given), and the face's height not yet known (the
    /// sensor has not fired at a step 1).
    pub(super) fn guarding(&self) -> bool {
        self.uncertain()
            && !self.fired_once
            && self.config.edge_model.signal_thresholds_v.is_some()
            && self.last.is_some_and(|o| o.signal_v.is_some())
    }

    /// The shoulder rotation (rad, > 0) that moves the face `drop_mm` vertically from
    /// `pose` (the forearm's absolute angle held, as a pure shoulder rotation does).
    fn shoulder_for_drop(&self, pose: &Joints, drop_mm: f64) -> f64 {
        let a = pose.shoulder_rad;
        let s = (a.sin() - drop_mm / self.arm.l1_mm).clamp(-1.0, 1.0);
        (a - s.asin()).abs().max(1e-6)
    }

    /// The guard's first look: before any descent, the shoulder lifts the face
    /// `start_probe_mm` (by the estimate) and the signal is read again. Lifting is
    /// always safe; `None` where the guard is off or the lift would leave the limits.
    pub(super) fn probe_up(&mut self) -> Result<Option<Action>, EngineError> {
        if !self.guarding() {
            return Ok(None);
        }
        self.guard_v = self.last()?.signal_v;
        let pose = self.pose()?;
        let up = self.shoulder_for_drop(&pose, -GUARD.start_probe_mm);
        if self
            .check_path(Phase::ProbeUp, Joint::Shoulder, up)
            .is_err()
        {
            return Ok(None);
        }
        self.motion(Phase::ProbeUp, Joint::Shoulder, up).map(Some)
    }

    /// After the probe: a signal that rose as the face went up means the face is below
    /// the height of the sensor's strongest response, whatever the surface's
    /// reflectance: nearer the surface than any start region, and than a descent could
    /// survive.
    pub(super) fn check_probe_up(&mut self, phase: Phase) -> Result<(), EngineError> {
        let (Some(v0), Some(v1)) = (self.guard_v, self.last()?.signal_v) else {
            return Ok(());
        };
        self.guard_v = Some(v1);
        if v1 > GUARD.rise_factor * v0 + GUARD.change_v {
            return Err(EngineError::Contradiction {
                phase,
                why: format!(
                    "the sensor's signal rose from {v0:.4} V to {v1:.4} V as the face went up {:.1} mm: the face is below the height of the sensor's strongest response, nearer the surface than the start region allows, and no descent from there is safe. Lift the hand into the start region; the arm is left {:.1} mm above its start",
                    GUARD.start_probe_mm, GUARD.start_probe_mm
                ),
            });
        }
        Ok(())
    }

    /// During a guarded descent: over any uniform surface the signal grows as the face
    /// comes down to the height of the sensor's strongest response, and falls below it.
    /// A signal that fell since the last probe means the face passed below that height,
    /// lower than the estimate allows: the descent stops there, before the surface.
    pub(super) fn check_signal_not_fallen(&mut self, phase: Phase) -> Result<(), EngineError> {
        if !self.guarding() {
            return Ok(());
        }
        let Some(v1) = self.last()?.signal_v else {
            return Ok(());
        };
        let before = self.guard_v.replace(v1);
        match before {
            Some(v0) if v1 * GUARD.rise_factor + GUARD.change_v < v0 => {
                Err(EngineError::Contradiction {
                    phase,
                    why: format!(
                        "the sensor's signal fell from {v0:.4} V to {v1:.4} V as the face came down {:.1} mm: the face has passed below the height of the sensor's strongest response, lower than the start region allows (over ink, or a start below the region); the descent stopped before the surface. Lift the hand into the start region",
                        GUARD.descent_probe_mm
                    ),
                })
            }
            _ => Ok(()),
        }
    }

    /// A sensor that stays silent as the face comes down could be a high start or a dead
    /// sensor: the trigger bit cannot tell, the analog signal can. Over any surface the
    /// reflected light grows as the face approaches (until the detection window), so
    /// once the face has come down 2 mm by the estimate the signal must have risen by 5 %
    /// and 1 mV; if not, the descent stops here, before a seek whose safety assumes the
    /// silence means "still above the trigger height".
    pub(super) fn check_signal_rose(&self, phase: Phase) -> Result<(), EngineError> {
        let (Some((v0, f0)), Some(v1)) = (self.descent_start, self.last()?.signal_v) else {
            return Ok(());
        };
        let f1 = self.arm.sensor_face(&self.pose()?).height_mm;
        let (over, ratio, volts) = SIGNAL_RISE;
        if f0 - f1 >= over && !(v1 >= ratio * v0 && v1 - v0 >= volts) {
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
}

/// The signal guard of an uncertain start's descent, where the rig reads the analog
/// signal. The trigger bit cannot tell a start below the region over ink (never fires)
/// from a high one; the signal's trend can, whatever the reflectance: it grows as the
/// face comes down to the height of the sensor's strongest response and falls below
/// it. So the descent probes: first the face goes up `start_probe_mm` (a rise means it
/// is below that height already), then down at most `descent_probe_mm` a seek, and a
/// fall stops it. Changes count beyond `rise_factor` and `change_v` (V).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Guard {
    pub start_probe_mm: f64,
    pub descent_probe_mm: f64,
    pub rise_factor: f64,
    pub change_v: f64,
}

pub const GUARD: Guard = Guard {
    start_probe_mm: 3.0,
    descent_probe_mm: 1.5,
    rise_factor: 1.02,
    change_v: 1e-3,
};

/// The dead-sensor check of a silent descent: once the face has come down this far (mm)
/// by the estimate, the signal must have grown by this factor and this many volts. A
/// start region must begin where a working sensor passes it (`coincide_run::procedure`).
pub const SIGNAL_RISE: (f64, f64, f64) = (2.0, 1.05, 1e-3);
