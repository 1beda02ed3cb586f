//! `coincide calibrate`: measuring on the target what the model of the sensor cannot
//! know, and writing it as a calibration file for `--compensation FILE`.
//!
//! **What is measured, and how.** After an initialization (which leaves the registers'
//! work-space offsets known to about a millimetre), the arm scans the target's two lines
//! half-step by half-step, reading the analog signal at each (on line B the shoulder
//! keeps the face's height, each reading brought to it by the signal's slope over height):
//!
//! - *Where each line really is, in joint space.* Across a straight edge the signal is
//!   an affine function of the kernel's mass over the ink, whatever the paper's and the
//!   ink's reflectance; it is half-way between its paper and ink levels where the line
//!   splits the footprint's kernel in two halves. Turning the package half round (roll
//!   0° and 180°) mirrors the footprint, its asymmetry and the mount offset about the roll
//!   axis, so the mean of the two half-level crossings is where W itself is over the line.
//!   No model of the optics enters.
//! - *The lines, fitted*: by least squares with `coincide-fit`, line A's and line B's
//!   positions (one each, at every height alike), the mount offset across the arm's
//!   plane, and along it the mount offset plus the footprint's asymmetry at each height
//!   (the mount offset there is named undetermined: two rolls cannot separate it from the
//!   asymmetry). The pose estimate is then corrected so that it puts the lines where the
//!   scans found them, the face keeping its height where step 1 last fired.
//! - *What the engine needs* (the edge model): where the bit releases at line A and at
//!   line B at each face height from 2 mm below where the sensor fires up to it, at roll
//!   0 as the initialization runs (the signal crossing the trigger's off threshold),
//!   relative to the fitted lines.
//! - *What it cannot measure*: the face's absolute height. Line B's crossings at many
//!   heights lie on one curve of joint space whose curvature fixes the pose in principle,
//!   but a 1 µm bias of a crossing moves the height by 10 µm, and the print and the
//!   footprint's tails bias them by 10 to 40 µm. The height reference is the threshold,
//!   set over this paper at the trigger height (the README's setup): the file keeps the
//!   configured model's trigger-height offset.
//!
//! The procedure is a plan of [`Scan`]s computed before anything moves; its motion and
//! time are printed first. Every motion is checked against the joint limits and the
//! lowest face height along it, with the pose estimate's uncertainty.

use coincide_arm::{ArmConfig, Joint, Joints};
use coincide_engine::{run as run_engine, EdgeModel, Engine, Outcome, Request};
use coincide_fit::{FitOptions, FitReport, Parameter};
use serde::{Deserialize, Serialize};

use crate::calibration::{
    CalibrationFile, CalibrationIdentity, Measured, Measurement, CALIBRATION_FORMAT_VERSION,
};
use crate::execute::{build_rig, RunOptions};
use crate::settings::Settings;
use crate::spec::RunSpec;
use crate::study::Summary;

/// The mean of `v` (0 when empty), through the studies' `Summary`.
fn mean_of(v: &[f64]) -> f64 {
    Summary::of(v).map_or(0.0, |x| x.mean)
}
use crate::Error;

/// Face heights of the edge model's table, relative to where the sensor fires (mm), as
/// `compensation::model_edge_model`'s (step 2 ends up to 2 mm lower).
const TABLE_HEIGHTS_MM: [f64; 5] = [-2.0, -1.5, -1.0, -0.5, 0.0];
/// Each scan runs from this far on the paper side of its line to as far on the ink
/// side (mm of W's motion): beyond the footprint, which grows with the height, and the
/// initialization's uncertainty.
fn span_mm(face_mm: f64) -> f64 {
    4.5 + 0.35 * face_mm
}
/// W's distance beyond line B where line A is crossed (mm), as the initialization's
/// waist search (`compensation::model_edge_model`'s).
const LINE_A_OUTSIDE_MM: f64 = 20.0;
/// The waist scans step this many half-steps at a time (the waist's half-step moves W
/// half as far as the elbow's at these radii).
const WAIST_STRIDE: i64 = 2;
/// The pose estimate's uncertainty after the initialization, for the safety checks (mm
/// of face height): the uncompensated error of the worst sensor in the sweeps, doubled.
const POSE_MARGIN_MM: f64 = 3.0;
/// The roll approaches each orientation turning the same way, from this far (deg), so
/// its play is taken up alike at 0° and 180°.
const ROLL_TAKEUP_DEG: f64 = 10.0;
/// A joint that must turn back against the way it was last taken up goes this many
/// half-steps further and returns (more than any play a cable drive has).
const TAKEUP_HALF_STEPS: i64 = 6;
/// Every scan's crossing agrees with its line as the fit puts it within this (µm), or the
/// calibration is refused: the floor under the interpolation between half-steps, the
/// print's edge and the footprint's change with height between the rolls' scans.
const RESIDUAL_FLOOR_UM: f64 = 15.0;
/// How flat the ends of a profile must be (of its contrast): a scan whose first or last
/// readings still change saw the footprint over both tones there.
const FLAT_ENDS: f64 = 0.02;

mod plan;
mod scanner;

use plan::line_b_radial;
pub use plan::{Line, Plan, Scan};
use scanner::{arm_pose, forearm_for_radius, Scanner};
pub use scanner::{Profile, Reading};

/// One line and face height measured from its two rolls' scans, in millimetres of W's
/// motion by the initialization's pose estimate (differences only: the estimate's error
/// scales them by a few parts in 10⁴).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EdgePoint {
    pub line: Line,
    /// The face's height at the bit's release (mm; the estimate's, which puts the
    /// sensor's firing where the configured model does).
    pub face_mm: f64,
    /// W's distance from the line at the bit's release at roll 0 (mm): line A, short of
    /// it on the free side along W's arc; line B, outside it along the arm's plane. The
    /// line is where the two rolls' half-level crossings meet.
    pub release_mm: f64,
    /// Half the difference of the two rolls' half-level crossings (roll 0 − 180, mm, in
    /// the same direction): the mount offset plus the footprint's own asymmetry.
    pub half_difference_mm: f64,
}

/// The calibration as measured and fitted.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Calibration {
    pub plan: Plan,
    /// Every line and height measured.
    pub points: Vec<EdgePoint>,
    /// The least-squares fit of the smooth edge model to the points (µm): each line's
    /// release a quadratic in the face height about where the sensor fires; the rolls'
    /// half-differences the mount offset plus the footprint's asymmetry (along the
    /// arm's plane, linear in the height), which the scans cannot tell apart.
    pub fit: FitReport,
    /// The signal's noise at rest (V RMS, from repeated readings) and the crossing's
    /// scatter it explains (µm).
    pub noise_v: f64,
    pub noise_um: f64,
    /// The residuals' RMS (µm) and the most any may reach (µm) before the calibration
    /// is refused.
    pub residual_rms_um: f64,
    pub residual_limit_um: f64,
    /// The signal over the ink relative to the signal over the paper at the same height
    /// (line B's scans): the ink's reflectance relative to the paper's where the sensor's
    /// dark level is small. No model enters; the paper's absolute reflectance needs a card
    /// of known reflectance (the threshold set over the paper fixes the signal there).
    pub ink_to_paper: f64,
    /// The configured model's trigger-height offset, kept (mm): the threshold set over
    /// this paper at the trigger height, as the README's setup does, is the height
    /// reference; the scans give no model-free absolute height.
    pub trigger_height_offset_mm: f64,
    pub file: CalibrationFile,
    /// Half-steps moved and readings taken by the scans (the initialization's excluded),
    /// and by the initialization (summed over the joints).
    pub half_steps_moved: u64,
    pub init_half_steps_moved: u64,
    pub readings: u64,
}

/// Runs the calibration `spec` describes (its rig `sim`, or `live` with the sensor
/// board): an initialization, then the plan's scans; returns the fitted calibration.
/// `sensor_text` names the configured sensor in the file's identity; `on_plan` sees the
/// plan before anything moves.
pub fn calibrate(
    spec: &RunSpec,
    sensor_text: &str,
    options: &RunOptions<'_>,
    notes: &mut dyn std::io::Write,
    on_plan: &mut dyn FnMut(&Plan),
) -> Result<Calibration, Error> {
    if spec.rig == crate::RigKind::Analytic {
        return Err(Error::Conflict(
            "calibrate needs a rig with the analog signal and the wrist roll: --rig sim (the physical sensor) or --rig live with --sensor-port".into(),
        ));
    }
    if spec.signal != crate::SignalUse::Edges {
        return Err(Error::Conflict(
            "calibrate reads the analog signal: leave --signal at edges".into(),
        ));
    }
    let built = build_rig(spec, options, notes)?;
    let s = built.settings.clone();
    let mut rig = built.rig;
    let [_, off_v] = s.engine.edge_model.signal_thresholds_v.ok_or_else(|| {
        Error::Conflict("calibrate needs the rig's analog signal and its trigger's thresholds: --rig sim with the physical sensor, or --rig live with --sensor-port".into())
    })?;
    let dh_model = s.engine.edge_model.trigger_height_offset_mm;
    let fire_face_mm = s.engine.trigger_height_mm + dh_model;
    let speed = spec
        .live
        .as_ref()
        .map_or(coincide_live::LiveConfig::default().half_steps_per_s, |l| {
            l.config.half_steps_per_s
        });
    let plan = Plan::new(
        &s,
        fire_face_mm,
        dry_run_half_steps(&s, spec.start())?,
        speed,
    );
    on_plan(&plan);

    // The initialization: the target located to about a millimetre.
    let mut engine = Engine::new(s.arm.clone(), &s.target, s.engine.clone(), spec.start())
        .map_err(Error::Refused)?;
    let mut events: Vec<coincide_engine::Event> = Vec::new();
    let outcome: Outcome = run_engine(&mut engine, rig.as_mut(), |ev| events.push(ev.clone()))
        .map_err(|source| Error::Run { source, pose: None })?;
    let arm = &s.arm;
    let target = &s.target;
    let side = target.line_a.body_side.sign();
    let delta = s.engine.waist_offset_deg.to_radians();
    let azimuth = target.line_a.azimuth_deg.to_radians();
    let k = line_b_radial(&s);
    let r_a = k + LINE_A_OUTSIDE_MM;
    let mut sc = Scanner {
        rig: rig.as_mut(),
        arm,
        offsets: outcome.offsets,
        registers: outcome.registers,
        roll_rad: 0.0,
        signal_v: None,
        clearance_mm: s.engine.min_clearance_mm,
        half_steps: 0,
        readings: 0,
    };
    // The signal's noise at rest.
    let mut rest = Vec::with_capacity(NOISE_READINGS);
    for _ in 0..NOISE_READINGS {
        let o = sc.observe(Request::Read)?;
        sc.roll_rad = o.roll_rad.unwrap_or(0.0);
        rest.push(sc.reading()?.signal_v);
    }
    let noise_v = Summary::of(&rest).map_or(0.0, |x| x.std);

    // Roll 0 approached turning positively, as 180° will be.
    sc.roll(-ROLL_TAKEUP_DEG)?;
    sc.roll(ROLL_TAKEUP_DEG)?;
    let mut profiles: Vec<Profile> = Vec::new();
    let mut roll_now = 0.0;
    for scan in &plan.scans {
        if scan.roll_deg != roll_now {
            sc.roll(scan.roll_deg - roll_now)?;
            roll_now = scan.roll_deg;
        }
        let span = span_mm(scan.face_mm);
        let y = scan.face_mm + arm.l3_mm;
        let readings = match scan.line {
            Line::A => {
                let line = target.line_a_azimuth_at_radius(r_a).unwrap_or(azimuth);
                let (a, c) = arm_pose(arm, r_a, y).ok_or_else(|| unreachable_scan(scan))?;
                let per = arm.half_steps_per_rad.get(Joint::Waist) / r_a;
                let n = (2.0 * span * per / WAIST_STRIDE as f64).ceil() as usize;
                sc.go_to(Joints::new(line - side * span / r_a, a, c), side)?;
                sc.scan(Joint::Waist, side as i64, n, WAIST_STRIDE, None)?
            }
            Line::B => {
                // In the cycles' arm plane: the baseline meets line B as in step 2.
                let (a, _) = arm_pose(arm, k, y).ok_or_else(|| unreachable_scan(scan))?;
                let fore =
                    forearm_for_radius(arm, a, k + span).ok_or_else(|| unreachable_scan(scan))?;
                let per = arm.half_steps_per_rad.get(Joint::Elbow) / arm.l2_mm;
                let n = (2.0 * span * per).ceil() as usize;
                sc.go_to(Joints::new(azimuth - side * delta, a, fore), side)?;
                // Inward: W's radius (L2 cos of the forearm's angle) falls.
                let inward = fore.sin().signum() as i64;
                sc.scan(Joint::Elbow, inward, n, 1, Some(scan.face_mm))?
            }
        };
        profiles.push(Profile::of(*scan, readings, off_v)?);
    }
    // Back to roll 0, approached the same way, and to the start pose (by the estimate),
    // where the operator left the arm: an initialization can follow.
    sc.roll(-roll_now - ROLL_TAKEUP_DEG)?;
    sc.roll(ROLL_TAKEUP_DEG)?;
    sc.go_to(spec.start(), side)?;
    let (half_steps_moved, readings) = (sc.half_steps, sc.readings);

    // Every scan's crossings, in mm along its line's normal by a pose estimate (the
    // registers + `o`): line A laterally along W's arc (toward the body positive), line
    // B as W's radius.
    let along = |o: Joints, line: Line, j: Joints| -> f64 {
        let w = j + o;
        match line {
            Line::A => side * w.waist_rad * arm.wrist(&w).radial_mm,
            Line::B => arm.wrist(&w).radial_mm,
        }
    };
    let heights: Vec<f64> = plan
        .scans
        .iter()
        .filter(|sc| sc.line == Line::B && sc.roll_deg == 0.0)
        .map(|sc| sc.face_mm)
        .collect();
    let index = |h: f64| heights.iter().position(|x| *x == h).unwrap_or(0);
    // The model: each line where the mean of the rolls puts it, at every height alike;
    // each roll's crossing off it by ± (the mount offset + the footprint's asymmetry).
    // Along line B's normal the asymmetry is free at each height, so the mount offset
    // there is not determined; across it (line A) the footprint is symmetric about its
    // baseline and the mount offset is.
    let nominal_b = k;
    let nominal_a = side * target.line_a_azimuth_at_radius(r_a).unwrap_or(azimuth) * r_a;
    let model = |p: &[f64], scan: &Scan| -> f64 {
        let sign = if scan.roll_deg == 0.0 { 1.0 } else { -1.0 };
        match scan.line {
            Line::A => nominal_a + (p[0] + sign * p[1]) / 1000.0,
            Line::B => nominal_b + (p[2] + sign * (p[3] + p[4 + index(scan.face_mm)])) / 1000.0,
        }
    };
    let mut params = vec![
        Parameter::free("line_a_lateral_um", 0.0, -5000.0, 5000.0, 10.0),
        Parameter::free("mount_offset_y_um", 0.0, -5000.0, 5000.0, 10.0),
        Parameter::free("line_b_radial_um", 0.0, -5000.0, 5000.0, 10.0),
        Parameter::free("mount_offset_x_um", 0.0, -5000.0, 5000.0, 10.0),
    ];
    for h in &heights {
        params.push(Parameter::free(
            &format!("asymmetry_x_at_{h:.2}mm_um"),
            0.0,
            -5000.0,
            5000.0,
            10.0,
        ));
    }
    let fit_lines = |o: Joints| -> Result<(FitReport, Vec<(Scan, f64)>), Error> {
        let data: Vec<(Scan, f64)> = profiles
            .iter()
            .map(|p| (p.scan, along(o, p.scan.line, p.half_level)))
            .collect();
        let residual_fn = |p: &[f64]| -> Vec<f64> {
            data.iter()
                .map(|(scan, x)| 1000.0 * (x - model(p, scan)))
                .collect()
        };
        let fit = coincide_fit::fit(
            residual_fn,
            &params,
            &FitOptions {
                vagueness: 100.0,
                ..FitOptions::default()
            },
        )
        .map_err(|e| Error::Calibration(format!("the fit of the lines to the scans: {e}")))?;
        if !fit.converged {
            return Err(Error::Calibration(format!(
                "the fit of the lines to the scans did not converge in {} iterations (sum of squares {:.3e} µm²): the crossings do not agree on one line A and one line B",
                fit.iterations, fit.sum_of_squares
            )));
        }
        Ok((fit, data))
    };
    // The lines as the initialization's estimate sees them, then the estimate
    // corrected: the waist so that line A lies where it is, the shoulder and the elbow
    // so that line B does while the face keeps its height where step 1 last fired (the
    // threshold, set over this paper at the trigger height, is the height reference).
    let (first, _) = fit_lines(outcome.offsets)?;
    let fire = events
        .iter()
        .rev()
        .find(|ev| matches!(ev.phase, coincide_engine::Phase::Step1(_)))
        .map_or(outcome.registers, |ev| ev.observation.registers);
    let line_reg = profiles
        .iter()
        .filter(|p| p.scan.line == Line::B)
        .map(|p| p.half_level)
        .fold(Joints::default(), |acc, j| acc + j)
        * (1.0
            / profiles
                .iter()
                .filter(|p| p.scan.line == Line::B)
                .count()
                .max(1) as f64);
    let offsets = corrected_offsets(
        arm,
        outcome.offsets,
        fire,
        line_reg,
        first.values()[2] / 1000.0,
        first.values()[0] / 1000.0 / (side * r_a),
    );
    let (fit, data) = fit_lines(offsets)?;
    let est = |reg: Joints| reg + offsets;
    let along = |line: Line, j: Joints| along(offsets, line, j);
    // The crossings' scatter the signal's noise explains: a reading's noise over the
    // profile's slope, for a crossing interpolated between two readings.
    let slope = mean_of(
        &profiles
            .iter()
            .map(|p| (p.paper_v - p.ink_v) / span_mm(p.scan.face_mm))
            .collect::<Vec<_>>(),
    )
    .max(f64::MIN_POSITIVE);
    let noise_um = 1000.0 * noise_v / slope;
    let residual_limit_um = RESIDUAL_FLOOR_UM.max(4.0 * noise_um);
    let residual_rms_um = (fit.sum_of_squares / fit.residuals.len().max(1) as f64).sqrt();
    if let Some((i, worst)) = fit
        .residuals
        .iter()
        .copied()
        .enumerate()
        .max_by(|x, y| x.1.abs().total_cmp(&y.1.abs()))
    {
        if worst.abs() > residual_limit_um {
            let scan = &data[i].0;
            return Err(Error::Calibration(format!(
                "refused: the line {:?} scan at a face height of {:.2} mm, roll {}°, crossed {:+.1} µm off where the other scans put the line, beyond the {residual_limit_um:.1} µm the signal's noise ({:.3} mV RMS) and the interpolation explain: that scan does not fit (a missed step, a smudge or a fold in the print, a loose mount, a roll that did not turn as commanded?)",
                scan.line,
                scan.face_mm,
                scan.roll_deg,
                worst,
                1000.0 * noise_v
            )));
        }
    }
    let values = fit.values();
    let line_a = nominal_a + values[0] / 1000.0;
    let line_b = nominal_b + values[2] / 1000.0;
    // The bit's release at roll 0 from the fitted lines.
    let mut points = Vec::new();
    for p in profiles.iter().filter(|p| p.scan.roll_deg == 0.0) {
        let name = || {
            format!(
                "the line {:?} scan at a face height of {:.1} mm",
                p.scan.line, p.scan.face_mm
            )
        };
        let rel = p.release.ok_or_else(|| {
            Error::Calibration(format!(
                "{}: the signal never fell through the trigger's off threshold ({off_v:.4} V): the bit would not release over this ink (or was not fired over the paper); is the ink dark enough, and the threshold set over this paper at the trigger height?",
                name()
            ))
        })?;
        let x = along(p.scan.line, rel);
        let partner = profiles.iter().find(|q| {
            q.scan.roll_deg != 0.0 && q.scan.line == p.scan.line && q.scan.face_mm == p.scan.face_mm
        });
        let half_difference_mm = partner.map_or(f64::NAN, |q| {
            0.5 * (along(p.scan.line, p.half_level) - along(q.scan.line, q.half_level))
        });
        points.push(EdgePoint {
            line: p.scan.line,
            face_mm: arm.sensor_face(&est(rel)).height_mm,
            release_mm: match p.scan.line {
                // Short of line A: W still on the free side.
                Line::A => line_a - x,
                // Outside line B: W's radius still larger.
                Line::B => x - line_b,
            },
            half_difference_mm,
        });
    }

    // The table the engine reads: each line's releases at the heights measured.
    let rows = |line: Line| -> Vec<(f64, f64)> {
        let mut v: Vec<(f64, f64)> = points
            .iter()
            .filter(|p| p.line == line)
            .map(|p| (p.face_mm, p.release_mm))
            .collect();
        v.sort_by(|a, b| a.0.total_cmp(&b.0));
        v
    };
    let (rows_a, rows_b) = (rows(Line::A), rows(Line::B));
    let table_heights: Vec<f64> = rows_b.iter().map(|r| r.0).collect();
    let edge_model = EdgeModel {
        source: "calibrate".into(),
        waist_offset_deg: Some(s.engine.waist_offset_deg),
        trigger_height_offset_mm: dh_model,
        line_a_mm: table_heights
            .iter()
            .map(|h| interpolate(&rows_a, *h))
            .collect(),
        line_b_mm: rows_b.iter().map(|r| r.1).collect(),
        face_heights_mm: table_heights,
        // How the seeks stop, the play and the thresholds are the rig's, set where the
        // file is used.
        ..EdgeModel::none()
    };
    let measured = |name: &str| -> Option<Measurement> {
        let p = fit.parameters.iter().find(|p| p.name == name)?;
        let se = p.std_error?;
        (p.status == coincide_fit::Status::Fitted).then_some(Measurement {
            value: p.value / 1000.0,
            standard_error: se / 1000.0,
        })
    };
    let at_fire = format!(
        "asymmetry_x_at_{:.2}mm_um",
        heights.last().copied().unwrap_or(0.0)
    );
    let file = CalibrationFile {
        format_version: CALIBRATION_FORMAT_VERSION,
        comment: format!(
            "coincide calibrate --rig {}: {} scans; the lines fitted within {residual_rms_um:.2} µm RMS",
            spec.rig.name(),
            plan.scans.len()
        ),
        identity: Some(CalibrationIdentity::of(spec.sensor_config.as_ref(), sensor_text, target)),
        edge_model,
        measured: Measured {
            mount_offset_y_mm: measured("mount_offset_y_um"),
            roll_half_difference_x_mm: measured(&at_fire),
            residual_rms_um: Some(residual_rms_um),
            noise_v_rms: Some(noise_v),
            ..Measured::default()
        },
    };
    let mut init_half_steps_moved = 0u64;
    let mut previous = arm.to_half_steps(&Joints::default());
    for ev in &events {
        let d = arm.to_half_steps(&ev.observation.registers) - previous;
        init_half_steps_moved += (d.waist.abs() + d.shoulder.abs() + d.elbow.abs()) as u64;
        previous = arm.to_half_steps(&ev.observation.registers);
    }
    let ink_to_paper = mean_of(
        &profiles
            .iter()
            .filter(|p| p.scan.line == Line::B)
            .map(|p| p.ink_v / p.paper_v)
            .collect::<Vec<_>>(),
    );
    Ok(Calibration {
        ink_to_paper,
        init_half_steps_moved,
        plan,
        points,
        fit,
        noise_v,
        noise_um,
        residual_rms_um,
        residual_limit_um,
        trigger_height_offset_mm: dh_model,
        file,
        half_steps_moved,
        readings,
    })
}

/// Readings at rest for the signal's noise.
const NOISE_READINGS: usize = 8;

/// The registers' work-space offsets `o` corrected so that the pose estimate puts W
/// `line_b_mm` less far out at the registers `line` (where line B was crossed), the face
/// at the same height at the registers `fire` (where step 1 fired), and the waist
/// `waist_rad` further (line A's lateral error over its radius): Newton's method on the
/// shoulder's and the elbow's offsets.
fn corrected_offsets(
    arm: &ArmConfig,
    o: Joints,
    fire: Joints,
    line: Joints,
    line_b_mm: f64,
    waist_rad: f64,
) -> Joints {
    let face = |o: Joints| arm.sensor_face(&(fire + o)).height_mm;
    let radius = |o: Joints| arm.wrist(&(line + o)).radial_mm;
    let (face0, radius0) = (face(o), radius(o) - line_b_mm);
    let mut x = o;
    for _ in 0..8 {
        let f = [face(x) - face0, radius(x) - radius0];
        let h = 1e-7;
        let da = Joints::new(0.0, h, 0.0);
        let dc = Joints::new(0.0, 0.0, h);
        let j = [
            [(face(x + da) - face(x)) / h, (face(x + dc) - face(x)) / h],
            [
                (radius(x + da) - radius(x)) / h,
                (radius(x + dc) - radius(x)) / h,
            ],
        ];
        let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
        if det.abs() < 1e-12 {
            break;
        }
        let step_a = (f[0] * j[1][1] - f[1] * j[0][1]) / det;
        let step_c = (j[0][0] * f[1] - j[1][0] * f[0]) / det;
        x = x - Joints::new(0.0, step_a, step_c);
    }
    x.waist_rad = o.waist_rad - waist_rad;
    x
}

/// Linear interpolation in `rows` (x ascending); beyond them the end segment's line, at
/// most `EXTRAPOLATE_MM` past its end, then held (the two lines' scans come out at
/// heights a few tens of µm apart, and a release's offset rises steeply near the
/// firing height).
fn interpolate(rows: &[(f64, f64)], x: f64) -> f64 {
    let n = rows.len();
    if n < 2 {
        return rows.first().map_or(0.0, |r| r.1);
    }
    let line = |a: (f64, f64), b: (f64, f64), x: f64| a.1 + (x - a.0) / (b.0 - a.0) * (b.1 - a.1);
    if x <= rows[0].0 {
        return line(rows[0], rows[1], x.max(rows[0].0 - EXTRAPOLATE_MM));
    }
    if x >= rows[n - 1].0 {
        return line(
            rows[n - 2],
            rows[n - 1],
            x.min(rows[n - 1].0 + EXTRAPOLATE_MM),
        );
    }
    rows.windows(2)
        .find(|w| x >= w[0].0 && x <= w[1].0)
        .map_or(rows[n - 1].1, |w| line(w[0], w[1], x))
}

/// How far beyond a line's scans its table is extended along the end segment (mm).
const EXTRAPOLATE_MM: f64 = 0.25;

fn unreachable_scan(scan: &Scan) -> Error {
    Error::Calibration(format!(
        "the line {:?} scan at a face height of {:.1} mm is out of the arm's reach",
        scan.line, scan.face_mm
    ))
}

/// The initialization's half-steps, from a dry run of the engine on the analytic model,
/// and the way from its end back to the start.
fn dry_run_half_steps(s: &Settings, start: Joints) -> Result<u64, Error> {
    let ideal = coincide_engine::IdealSensor::new(s.engine.trigger_height_mm);
    let mut rig = coincide_engine::AnalyticRig::new(s.arm.clone(), s.target.clone(), ideal, start);
    let mut engine =
        Engine::new(s.arm.clone(), &s.target, s.engine.clone(), start).map_err(Error::Refused)?;
    let mut steps = 0u64;
    // The registers count from zero at the start.
    let mut previous = s.arm.to_half_steps(&Joints::default());
    let _ = run_engine(&mut engine, &mut rig, |ev| {
        let now = s.arm.to_half_steps(&ev.observation.registers);
        let d = now - previous;
        steps += (d.waist.abs() + d.shoulder.abs() + d.elbow.abs()) as u64;
        previous = now;
    });
    // And the way back to the start at the end.
    let d = s.arm.to_half_steps(&Joints::default()) - previous;
    steps += (d.waist.abs() + d.shoulder.abs() + d.elbow.abs()) as u64;
    Ok(steps)
}
