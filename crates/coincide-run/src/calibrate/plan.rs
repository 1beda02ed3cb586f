//! The calibration's plan: the scans, computed before anything moves.

use coincide_arm::Joint;
use serde::{Deserialize, Serialize};

use super::{
    span_mm, LINE_A_OUTSIDE_MM, NOISE_READINGS, POSE_MARGIN_MM, ROLL_TAKEUP_DEG, TABLE_HEIGHTS_MM,
    WAIST_STRIDE,
};
use crate::settings::Settings;

/// Which line a scan crosses, and with which joint.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Line {
    /// Line A, the waist turning toward the body.
    A,
    /// Line B, the elbow turning inward (the shoulder keeping the face's height).
    B,
}

/// One scan of the plan: a line crossed at one face height, at one roll.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Scan {
    pub line: Line,
    /// The face height aimed at, by the initialization's estimate (mm).
    pub face_mm: f64,
    /// The package's roll (deg): 0 as the initialization runs, or 180.
    pub roll_deg: f64,
}

/// The plan, before anything moves.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    pub scans: Vec<Scan>,
    /// The initialization's motion and the way back to the start at the end
    /// (half-steps, summed over the joints), from a dry run of the engine on the analytic
    /// model from the start estimate.
    pub init_half_steps: u64,
    /// The scans', the moves' between them and the rolls' (half-steps, summed over the
    /// joints and the two wrist motors), estimated.
    pub scan_half_steps: u64,
    /// Readings of the signal the scans take.
    pub readings: u64,
    /// The motion's time at the rig's speed (s): every half-step at `half_steps_per_s`,
    /// one joint after the other.
    pub motion_s: f64,
    pub half_steps_per_s: f64,
}

impl Plan {
    /// The plan for settings `s` with the sensor firing near `fire_face_mm`.
    pub fn new(
        s: &Settings,
        fire_face_mm: f64,
        init_half_steps: u64,
        half_steps_per_s: f64,
    ) -> Self {
        let mut scans = Vec::new();
        for roll_deg in [0.0, 180.0] {
            for dh in TABLE_HEIGHTS_MM {
                scans.push(Scan {
                    line: Line::A,
                    face_mm: fire_face_mm + dh,
                    roll_deg,
                });
            }
            for dh in TABLE_HEIGHTS_MM {
                scans.push(Scan {
                    line: Line::B,
                    face_mm: fire_face_mm + dh,
                    roll_deg,
                });
            }
        }
        scans.retain(|sc| sc.face_mm >= s.engine.min_clearance_mm + POSE_MARGIN_MM);
        let arm = &s.arm;
        let shoulder_per_mm = arm.half_steps_per_rad.get(Joint::Shoulder) / arm.l1_mm;
        let mut steps = 0.0;
        let mut readings = 0u64;
        for sc in &scans {
            let span = 2.0 * span_mm(sc.face_mm);
            let (per_mm, stride) = match sc.line {
                Line::A => (
                    arm.half_steps_per_rad.get(Joint::Waist)
                        / (line_b_radial(s) + LINE_A_OUTSIDE_MM),
                    WAIST_STRIDE,
                ),
                Line::B => (arm.half_steps_per_rad.get(Joint::Elbow) / arm.l2_mm, 1),
            };
            let n = span * per_mm;
            // The scan, the way back, the shoulder's lift and descent around it, and on
            // line B the shoulder keeping the height (a few half-steps).
            steps += 2.0 * n + 2.0 * 6.0 * shoulder_per_mm + 40.0;
            readings += (n / stride as f64).ceil() as u64 + 1;
        }
        // The rolls: to −10° and back (the take-up), half round and back, each motor of
        // the differential moving as many half-steps as the roll.
        steps += arm.wrist.roll_half_steps_per_deg * (4.0 * ROLL_TAKEUP_DEG + 2.0 * 180.0);
        // The signal's noise at rest, and on line B its slope over height (two readings).
        readings +=
            NOISE_READINGS as u64 + 2 * scans.iter().filter(|sc| sc.line == Line::B).count() as u64;
        let scan_half_steps = steps.ceil() as u64;
        Self {
            scans,
            init_half_steps,
            scan_half_steps,
            readings,
            motion_s: (init_half_steps + scan_half_steps) as f64 / half_steps_per_s,
            half_steps_per_s,
        }
    }
}

/// Line B's distance along the cycles' arm plane (mm), K / cos δ.
pub(super) fn line_b_radial(s: &Settings) -> f64 {
    s.target
        .line_b_radial_at_offset(s.engine.waist_offset_deg.to_radians())
}
