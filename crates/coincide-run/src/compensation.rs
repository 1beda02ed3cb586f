//! Edge compensation: the engine's [`EdgeModel`] computed from the sensor model.
//!
//! A physical sensor switches when enough of its footprint covers the ink, not when W
//! crosses the line, and fires over paper at the height where *that* paper's flux meets
//! the threshold. [`model_edge_model`] measures both with the configured sensor over
//! the configured artwork and paper, the way the procedure meets them: step 1 coming
//! straight down over paper beyond line B; line A crossed by the waist toward the body
//! at the face heights around the trigger height; line B crossed by the elbow inward
//! along its arc, the upper arm at the angle that puts the crossing at each face height.
//! Each switch point is bracketed in three rounds of 16 poses (one batch a round): to
//! 2 µm of an 8 mm span, without noise (the mean sensor). The table holds the offsets
//! every 0.125 mm of face height; the engine interpolates linearly between them. Line
//! B's crossings are aimed (twice) so that the switch itself is at the table's height:
//! the elbow's arc climbs or drops across the footprint's offset.
//!
//! The offsets are the sensor's switch points relative to the *printed* lines, so they
//! are properties of the sensor and the print alone, not of where the target lies.

use coincide_arm::Joints;
use coincide_engine::{EdgeModel, FacePose, Geometry};
use coincide_sim::PhysicalSensor;
use coincide_target::TargetDescriptor;
use serde::{Deserialize, Serialize};

use crate::{Error, Settings};

pub use crate::kinds::{Compensation, SignalUse};

/// Gives the engine the trigger's thresholds `(on, off)` (V) of a rig that reads the
/// analog signal, where `signal` asks for it and the edge model is a stepped rig's
/// (with no compensation the engine is the report's, and takes no offsets at all).
pub fn use_signal(s: &mut Settings, signal: SignalUse, thresholds_v: Option<(f64, f64)>) {
    let m = &mut s.engine.edge_model;
    m.signal_thresholds_v = match (signal, thresholds_v) {
        (SignalUse::Edges, Some((on, off))) if m.seek_step_half_steps > 0.0 => Some([on, off]),
        _ => None,
    };
}

/// Face heights of the line offsets, relative to where the sensor fires over the paper
/// (mm): step 2 ends up to a couple of millimetres lower, the waist search at it.
const HEIGHTS_BELOW_MM: f64 = 2.0;
const HEIGHTS_ABOVE_MM: f64 = 1.0;
const HEIGHT_STEP_MM: f64 = 0.125;
/// How far before and after a line each crossing is searched (mm).
const SPAN_MM: f64 = 4.0;
/// Poses a round of the bracketing, and rounds.
const BRACKET_POSES: usize = 16;
const BRACKET_ROUNDS: usize = 3;
/// W's distance outside line B where step 1 is measured (mm): past the footprint, where
/// step 1 fires (a back rotation B_r = 5° puts W about 15 mm out).
const STEP1_OUTSIDE_MM: f64 = 12.0;
/// W's distance beyond line B where line A is crossed (mm): the waist search turns from
/// the start, which lies beyond line B.
const LINE_A_OUTSIDE_MM: f64 = 20.0;

/// The parameter in `[s0, s1]` where a sensor that was `fired` at `s0` first changes
/// state along `pose(s)`; `None` if it holds to `s1` or has changed at `s0` already.
fn switch_point(
    sensor: &mut PhysicalSensor,
    fired: bool,
    pose: &dyn Fn(f64) -> FacePose,
    s0: f64,
    s1: f64,
) -> Result<Option<f64>, Error> {
    let (mut lo, mut hi) = (s0, s1);
    for round in 0..BRACKET_ROUNDS {
        let ss: Vec<f64> = (0..=BRACKET_POSES)
            .map(|i| lo + (hi - lo) * i as f64 / BRACKET_POSES as f64)
            .collect();
        let path: Vec<FacePose> = ss.iter().map(|s| pose(*s)).collect();
        match sensor.first_change_noiseless(fired, &path)? {
            None => return Ok(None),
            Some(0) if round == 0 => return Ok(None),
            // `lo` held before; it is the change itself to within rounding.
            Some(0) => return Ok(Some(lo)),
            Some(i) => (lo, hi) = (ss[i - 1], ss[i]),
        }
    }
    Ok(Some(0.5 * (lo + hi)))
}

/// The edge model of `sensor` (its configured optics, electronics and thresholds over
/// its artwork and paper) for the arm and engine settings `s`, the artwork printed from
/// `printed` and the sensor's baseline set by the rig.
pub fn model_edge_model(
    sensor: &mut PhysicalSensor,
    s: &Settings,
    printed: &TargetDescriptor,
) -> Result<EdgeModel, Error> {
    let arm = &s.arm;
    let e = &s.engine;
    let h = e.trigger_height_mm;
    let side = printed.line_a.body_side.sign();
    let delta = e.waist_offset_deg.to_radians();
    let azimuth = printed.line_a.azimuth_deg.to_radians();
    // The cycles' waist, and line B along that arm plane.
    let waist = azimuth - side * delta;
    let k = printed.line_b.k_mm / delta.cos();
    let at = |r: f64, theta: f64, face: f64| {
        FacePose::unrolled([r * theta.cos(), r * theta.sin(), face], theta)
    };

    // Step 1: straight down over paper beyond line B.
    let r1 = k + STEP1_OUTSIDE_MM;
    let down = |s: f64| at(r1, waist, h + SPAN_MM - s);
    let fired_at = switch_point(sensor, false, &down, 0.0, 2.0 * SPAN_MM)?
        .map(|s| h + SPAN_MM - s)
        .ok_or_else(|| {
            Error::Conflict(format!(
                "edge model: the sensor does not fire over this paper anywhere from {:.1} to {:.1} mm above it (its trigger height is {h} mm); check the sensor, the paper's reflectance and the trigger height, or run with --compensation none",
                h + SPAN_MM,
                h - SPAN_MM
            ))
        })?;
    let dh = fired_at - h;

    let n = ((HEIGHTS_BELOW_MM + HEIGHTS_ABOVE_MM) / HEIGHT_STEP_MM).round() as usize;
    let heights: Vec<f64> = (0..=n)
        .map(|i| fired_at - HEIGHTS_BELOW_MM + HEIGHT_STEP_MM * i as f64)
        .filter(|f| *f > 0.0)
        .collect();

    // Line A: the waist toward the body at radius R, the face at each height.
    let r_a = k + LINE_A_OUTSIDE_MM;
    let line_a = printed.line_a_azimuth_at_radius(r_a).unwrap_or(azimuth);
    let mut line_a_mm = Vec::with_capacity(heights.len());
    for face in &heights {
        // s: W's distance short of line A on the free side (mm of arc at R).
        let path = |s: f64| at(r_a, line_a - side * s / r_a, *face);
        line_a_mm.push(switch_point(sensor, true, &path, SPAN_MM, -SPAN_MM)?);
    }

    // Line B: the elbow inward along its arc, the shoulder where the crossing of line
    // B is at each face height, aimed so that the switch is at that height.
    let mut line_b_mm = Vec::with_capacity(heights.len());
    for face in &heights {
        let mut aim = *face;
        let mut found = None;
        for _ in 0..3 {
            let Some((a, b)) = crossing_pose(s, k, aim + arm.l3_mm) else {
                found = None;
                break;
            };
            // The elbow's angle per mm of W's radial motion at the crossing.
            let per_mm = 1.0 / (arm.l2_mm * b.sin().abs().max(0.05));
            let pose = |s: f64| {
                let j = Joints::new(waist, a, b + s * per_mm);
                FacePose::unrolled(arm.sensor_world(&j), waist)
            };
            found = switch_point(sensor, true, &pose, SPAN_MM, -SPAN_MM)?.map(|s| {
                let w = arm.wrist(&Joints::new(waist, a, b + s * per_mm));
                (w.height_mm - arm.l3_mm, w.radial_mm - k)
            });
            match found {
                Some((at, _)) if (at - face).abs() > 1e-4 => aim += face - at,
                _ => break,
            }
        }
        line_b_mm.push(
            found
                .filter(|(at, _)| (at - face).abs() < 0.01)
                .map(|(_, o)| o),
        );
    }

    let (face_heights_mm, line_a_mm, line_b_mm) = fill(&heights, &line_a_mm, &line_b_mm)
        .ok_or_else(|| {
            Error::Conflict(format!(
                "edge model: the sensor does not release over the ink at line A or line B at any face height from {:.2} to {:.2} mm; check the ink's reflectance and the thresholds, or run with --compensation none",
                heights.first().copied().unwrap_or(0.0),
                heights.last().copied().unwrap_or(0.0)
            ))
        })?;
    Ok(EdgeModel {
        source: "model".into(),
        waist_offset_deg: Some(e.waist_offset_deg),
        trigger_height_offset_mm: dh,
        face_heights_mm,
        line_a_mm,
        line_b_mm,
        seek_step_half_steps: 0.0,
        takeup_deg: 0.0,
        signal_thresholds_v: None,
    })
}

/// The take-up after line A (the waist) and after each back rotation (the elbow), deg:
/// more than any play a cable drive has (the TeachMover's: a few half-steps of 0.05°).
const TAKEUP_DEG: f64 = 1.0;

/// The shoulder and elbow angles (rad) that put W at radial `k_mm` and height `d_mm`,
/// the forearm below the elbow as in step 2; `None` out of reach.
fn crossing_pose(s: &Settings, k_mm: f64, d_mm: f64) -> Option<(f64, f64)> {
    let g = Geometry::new(&s.arm, k_mm, d_mm);
    let height = |a: f64| -> Option<f64> {
        let b = g.step2(a).ok()?;
        Some(s.arm.wrist(&Joints::new(0.0, a, b)).height_mm)
    };
    // The height rises with the shoulder along line B: bisect.
    let (mut lo, mut hi) = (0.0_f64.to_radians(), 85.0_f64.to_radians());
    if height(lo)? > d_mm || height(hi)? < d_mm {
        return None;
    }
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if height(mid)? < d_mm {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let a = 0.5 * (lo + hi);
    Some((a, g.step2(a).ok()?))
}

/// The table with every gap filled from the nearest height that has both offsets;
/// `None` if no height has both.
#[allow(clippy::type_complexity)]
fn fill(
    heights: &[f64],
    a: &[Option<f64>],
    b: &[Option<f64>],
) -> Option<(Vec<f64>, Vec<f64>, Vec<f64>)> {
    let both: Vec<usize> = (0..heights.len())
        .filter(|i| a[*i].is_some() && b[*i].is_some())
        .collect();
    let (first, last) = (*both.first()?, *both.last()?);
    // Only the heights between the first and the last complete one; the model holds
    // its end values beyond them.
    let keep: Vec<usize> = (first..=last).collect();
    let nearest = |v: &[Option<f64>], i: usize| -> f64 {
        let mut best = (f64::INFINITY, 0.0);
        for j in &both {
            let d = (heights[*j] - heights[i]).abs();
            if d < best.0 {
                best = (d, v[*j].unwrap_or(0.0));
            }
        }
        v[i].unwrap_or(best.1)
    };
    Some((
        keep.iter().map(|i| heights[*i]).collect(),
        keep.iter().map(|i| nearest(a, *i)).collect(),
        keep.iter().map(|i| nearest(b, *i)).collect(),
    ))
}

/// Sets the engine's edge model in `s` as `compensation` says: computed for the
/// physical `sensor` over its artwork printed from `printed` (zero offsets for the
/// ideal sensor, `None`), for a rig whose seeks stop every `seek_step_half_steps`
/// (0: continuously, the analytic rig, which has no play either); zero; or the
/// settings' own.
pub fn apply(
    compensation: Compensation,
    sensor: Option<&mut PhysicalSensor>,
    s: &mut Settings,
    printed: &TargetDescriptor,
    seek_step_half_steps: f64,
) -> Result<(), Error> {
    match compensation {
        Compensation::None => s.engine.edge_model = EdgeModel::none(),
        Compensation::Model => {
            let mut model = match sensor {
                Some(sensor) => model_edge_model(sensor, s, printed)?,
                None => EdgeModel {
                    source: "model (the ideal sensor)".into(),
                    ..EdgeModel::none()
                },
            };
            for_rig(&mut model, seek_step_half_steps);
            s.engine.edge_model = model;
        }
        // The file's offsets are the sensor's; how the seeks stop and whether there is
        // play to take up are this rig's, whatever rig the file came from.
        Compensation::Given => for_rig(&mut s.engine.edge_model, seek_step_half_steps),
    }
    s.validate_engine()
}

/// An edge-model file (`--compensation FILE` reads it): a comment and the edge model
/// (the fields of `engine.edge_model` in `init --format json`), computed or measured
/// elsewhere.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EdgeModelFile {
    /// What wrote it, and when (text, for people).
    #[serde(default)]
    pub comment: String,
    pub edge_model: EdgeModel,
}

impl EdgeModelFile {
    /// Reads and checks `path` (TOML); the error names the file and what is wrong.
    pub fn read(path: &std::path::Path) -> Result<Self, Error> {
        let bad =
            |why: String| Error::Conflict(format!("--compensation {}: {why}", path.display()));
        let bytes = coincide_arm::read_input_file(path, coincide_arm::MAX_SETTINGS_BYTES)
            .map_err(|e| bad(format!("cannot read it: {e}; give model, none or a TOML file with an [edge_model] table (the fields of engine.edge_model in `init --format json`)")))?;
        let text = String::from_utf8(bytes).map_err(|_| bad("not UTF-8 text".into()))?;
        let file: EdgeModelFile =
            toml::from_str(&text).map_err(|e| bad(format!("not an edge-model file (a TOML [edge_model] table, the fields of engine.edge_model in `init --format json`): {e}")))?;
        coincide_arm::check_text("comment", &file.comment, 16 * 1024, true)
            .map_err(|e| bad(e.to_string()))?;
        file.edge_model
            .validate(file.edge_model.waist_offset_deg.unwrap_or(5.0))
            .map_err(|e| bad(e.to_string()))?;
        Ok(file)
    }

    /// The file's text (TOML).
    pub fn to_toml(&self) -> Result<String, Error> {
        toml::to_string_pretty(self).map_err(|e| Error::Conflict(format!("edge-model file: {e}")))
    }
}

/// The sensor the model is measured on: `physical`, on the `cpu` backend where the
/// reference is asked for (the same switch points within 0.01 mm, in milliseconds).
pub fn model_spec(physical: &crate::PhysicalSpec) -> crate::PhysicalSpec {
    let mut spec = physical.clone();
    if spec.backend == crate::Backend::Reference {
        spec.backend = crate::Backend::Cpu;
    }
    spec
}

/// Sets what of `model` belongs to the rig: its seeks' step (0: continuous) and, on a
/// stepped rig, the take-up of its play.
fn for_rig(model: &mut EdgeModel, seek_step_half_steps: f64) {
    model.seek_step_half_steps = seek_step_half_steps;
    model.takeup_deg = if seek_step_half_steps > 0.0 {
        TAKEUP_DEG
    } else {
        0.0
    };
}

/// [`apply`] for a physical sensor built from `physical` over the print of `printed`
/// (`sensor`, the run's own). The model is of the nominal target (`s.target`): where
/// the rig's print is another (a simulated misplacement, which only the simulation
/// knows), it is measured on a copy of the sensor over the nominal print; on the
/// reference backend, on a `cpu` copy (switch points within 0.01 mm of the reference's,
/// tested; milliseconds instead of the minutes the reference would take for the
/// model's few thousand poses).
pub fn apply_physical(
    compensation: Compensation,
    physical: &crate::PhysicalSpec,
    sensor: &mut PhysicalSensor,
    s: &mut Settings,
    printed: &TargetDescriptor,
    seek_step_half_steps: f64,
) -> Result<(), Error> {
    let nominal = s.target.clone();
    let reference = physical.backend == crate::Backend::Reference;
    if compensation == Compensation::Model && (reference || *printed != nominal) {
        let mut copy = crate::physical_sensor(
            &model_spec(physical),
            s,
            &nominal,
            false,
            &mut std::io::sink(),
        )?;
        apply(
            compensation,
            Some(&mut copy.sensor),
            s,
            &nominal,
            seek_step_half_steps,
        )?;
    } else {
        apply(compensation, Some(sensor), s, printed, seek_step_half_steps)?;
    }
    // The rig's own trigger: its thresholds are the electronics' settings, which the
    // operator set and can read off the board.
    let t = sensor.sensor();
    use_signal(s, physical.signal, Some((t.v_on(), t.v_off())));
    s.validate_engine()
}
