//! The motions: the start checks, and every move and seek checked against the estimate.

use coincide_arm::Joint;

use super::{Action, Engine, EngineError, Phase, Request, Seek, Until};
use crate::model::{from_vertical_rad, Geometry};

impl Engine {
    /// The start checks, before any motion: limits, height, side, tolerance.
    pub(super) fn check_start(&self) -> Result<(), EngineError> {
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
    pub(super) fn motion(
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

    pub(super) fn seek(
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
    pub(super) fn check_path(
        &self,
        phase: Phase,
        joint: Joint,
        delta_rad: f64,
    ) -> Result<(), EngineError> {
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
}
