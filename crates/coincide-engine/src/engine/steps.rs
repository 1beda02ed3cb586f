//! Steps 1 and 2 (W at height D, then W on line B), the lift before them, and the finish.

use coincide_arm::{Joint, Joints};

use super::{Action, Engine, EngineError, Outcome, Phase, Until};
use crate::model::{from_vertical_rad, Geometry};

impl Engine {
    /// Lifts the sensor clear of the trigger height if it is not (the report's A_r does
    /// this in step 3; after the waist search the sensor is still at the trigger height),
    /// then the step-1 seek `step1`; `lift` names the lift if one is needed.
    pub(super) fn lift_then(&mut self, lift: Phase, step1: Phase) -> Result<Action, EngineError> {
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
    pub(super) fn step1(&mut self, phase: Phase) -> Result<Action, EngineError> {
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
    pub(super) fn first_descent(&mut self) -> Result<Action, EngineError> {
        if self.config.precise_waist {
            self.step1(Phase::PreciseShoulderDown)
        } else {
            self.step1(Phase::WaistShoulderDown)
        }
    }

    pub(super) fn after_step1(&mut self, phase: Phase) -> Result<(), EngineError> {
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
    pub(super) fn step2(&mut self, phase: Phase) -> Result<Action, EngineError> {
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

    pub(super) fn after_step2(&mut self, phase: Phase) -> Result<(), EngineError> {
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

    pub(super) fn finish(&mut self) -> Result<Action, EngineError> {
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
