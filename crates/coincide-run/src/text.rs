//! The text rendering of a run's report (what `coincide init` prints).

use coincide_engine::Geometry;

use crate::{RigKind, RunReport, RunSpec, SensorReport};

/// A run's report as text lines, with the specification it came from (the rig, the
/// start estimate and the truth, the arm).
#[derive(Debug, Clone, Copy)]
pub struct RunText<'a> {
    pub spec: &'a RunSpec,
    pub report: &'a RunReport,
}

impl std::fmt::Display for RunText<'_> {
    fn fmt(&self, out: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let (spec, r) = (self.spec, self.report);
        let s = &spec.settings;
        let h = r.engine.trigger_height_mm;
        let d = s.arm.l3_mm + h;
        // The model's fixed point where this sensor fires and releases (the edge
        // model's offsets; the report's where there are none).
        let fires = d + r.engine.edge_model.trigger_height_offset_mm;
        let fixed = Geometry::new(&s.arm, r.line_b_radial_mm, fires)
            .fixed_point(r.engine.back_rotation_elbow_deg.to_radians());
        let sensor_text = match &r.sensor {
        SensorReport::Physical(p) => format!(
            "physical sensor over the artwork ({} dpi, {} on paper ρ {}), calibrated to fire at h = {h} mm, {} backend",
            p.artwork_dpi, p.ink, p.paper_reflectance, p.backend.name
        ),
        SensorReport::Live { readout, .. } => format!("the robot's sensor ({readout}), h = {h} mm"),
        SensorReport::Ideal { .. } => format!("ideal sensor (fires at h = {h} mm, D = L3 + h = {d} mm)"),
    };
        writeln!(
            out,
            "coincide init: {}, {sensor_text}, target {}",
            spec.rig.describe(),
            r.target
        )?;
        writeln!(
            out,
            "start        {}   sensor {:.2} mm above the surface{}",
            r.start,
            s.arm.sensor_face(&spec.start()).height_mm,
            if r.true_start.is_some() {
                " (the estimate the engine was given)"
            } else {
                ""
            }
        )?;
        if let Some(t) = &r.true_start {
            writeln!(
            out,
            "true start   {t}   sensor {:.2} mm above the surface (known to the simulation only)",
            s.arm.sensor_face(&spec.true_start()).height_mm
        )?;
        }
        if let Some(t) = &r.truth {
            let c = &t.configured;
            writeln!(
                out,
                "truth        the simulated sensor is not the configured one (known to the simulation only): {}; the engine and its model use the configured sensor (paper ρ {}, {} ρ {}, V_on {:.4} V), the simulation's fires at h over its own paper (V_on {:.4} V)",
                if t.differences.is_empty() {
                    "the true files say what the configuration says".to_string()
                } else {
                    t.differences.join(", ")
                },
                c.paper_reflectance,
                c.ink,
                c.ink_reflectance,
                c.v_on,
                match &r.sensor {
                    SensorReport::Physical(p) => p.v_on,
                    _ => f64::NAN,
                }
            )?;
        }
        for (i, y) in r.cycle_wrist_heights_mm.iter().enumerate() {
            let e = fixed
                .as_ref()
                .map(|f| format!("{:+12.4} µm from Y∞", 1000.0 * (y - f.y_g_mm)))
                .unwrap_or_default();
            writeln!(
                out,
                "  cycle {i}    step 2 ends on line B with W at Y = {y:.6} mm  {e}"
            )?;
        }
        writeln!(out, "final pose   {}", r.final_pose)?;
        writeln!(
            out,
            "wrist W      X = {:.4} mm   Y = {:.4} mm",
            r.wrist_mm.x, r.wrist_mm.y
        )?;
        let from_fixes = r.engine.edge_model.seek_step_half_steps > 0.0;
        writeln!(
        out,
        "{}  X = {:.4} mm   Y = {:.4} mm   (line B where the sensor releases: {:.4} mm along the arm's plane; {})",
        if from_fixes { "reported W " } else { "fixed point" },
        r.fixed_point.wrist_mm.x, r.fixed_point.wrist_mm.y, r.line_b_radial_mm,
        if from_fixes {
            "the engine's estimate from its fixes, the model's fixed point to within the cycles' convergence"
        } else {
            "the model's fixed point, the pose the engine reports"
        }
    )?;
        let m = &r.engine.edge_model;
        if m.is_zero() {
            writeln!(
                out,
                "compensation none: the engine assumes the report's ideal sensor (--compensation model to correct for a real one)"
            )?;
        } else {
            let h = r.engine.trigger_height_mm;
            writeln!(
                out,
                "compensation {}: fires {:+.3} mm from h over this paper; at h releases {:.3} mm before line A and {:.3} mm before line B{}",
                m.source,
                m.trigger_height_offset_mm,
                m.line_a_at(h),
                m.line_b_at(h),
                match (m.seek_step_half_steps > 0.0, m.signal_thresholds_v) {
                    (true, Some(_)) => "; each seek's switch located between half-steps where the signal crossed the threshold, the play taken up",
                    (true, None) => "; each seek's switch half a step back, the play taken up",
                    _ => "",
                }
            )?;
        }
        match r.error_um {
        Some(e) => writeln!(
            out,
            "residual     x = {:+.4} µm   y = {:+.4} µm   (true wrist − reported, after {} cycles)",
            e.x, e.y, r.cycles
        )?,
        None => writeln!(
            out,
            "residual     unknown: a robot does not know its true pose (the final pose above is the engine's estimate)"
        )?,
    }
        writeln!(out, "offsets      {}   (registers + offsets = work-space angles; the registers count from power-on)", r.offsets.pose)?;
        let o = r.offsets.half_steps;
        writeln!(
            out,
            "             half-steps: waist {:+}  shoulder {:+}  elbow {:+}",
            o.waist, o.shoulder, o.elbow
        )?;
        writeln!(
            out,
            "engine       {} requests, {} seeks",
            r.requests, r.seeks
        )?;
        if let (Some(evaluations), Some(dispatches)) = (r.sensor_evaluations, r.sensor_dispatches) {
            let (what, batches) = if spec.rig == RigKind::Live {
                ("sensor reads", "serial round trips")
            } else {
                ("sensor evaluations", "batches")
            };
            writeln!(
            out,
            "rig          {} half-steps moved, {evaluations} {what} in {dispatches} {batches}, {:.3} s",
            r.half_steps_moved, r.wall_time_s
        )?;
        }
        Ok(())
    }
}
