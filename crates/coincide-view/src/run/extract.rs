//! What a page draws, read out of the recording: the rows drawn, the pose estimates
//! and the target's ink.

use coincide_arm::{ArmConfig, Joint, Joints};
use coincide_engine::{Action, Engine, EngineConfig};
use coincide_record::{EventRow, Recording, PHASE_CODES};
use coincide_target::TargetDescriptor;

use super::{Pose, TargetDrawing, FRAME_STEP_DEG, MAX_DRAWN_REQUESTS, PICKS_PER_STRETCH};
use crate::ViewError;

/// The rows a page draws: all of them up to [`MAX_DRAWN_REQUESTS`]; beyond, in each equal
/// stretch of the run, its first and last row, where each register, the signal and the
/// face height are lowest and highest, the first row whose trigger state differs from
/// the one before, and the first found seek (a fix's candidate); then rows evenly spaced
/// over the run up to [`MAX_DRAWN_REQUESTS`] rows at most.
pub(super) fn drawn_rows(rec: &Recording, arm: &ArmConfig) -> Vec<bool> {
    let n = rec.events.len();
    if n <= MAX_DRAWN_REQUESTS {
        return vec![true; n];
    }
    let mut keep = vec![false; n];
    let stretches = MAX_DRAWN_REQUESTS / PICKS_PER_STRETCH;
    let face = |r: &EventRow| {
        r.truth()
            .map_or(f64::NAN, |t| arm.sensor_face(&t).height_mm)
    };
    let values: [&dyn Fn(&EventRow) -> f64; 5] = [
        &|r| r.reg_waist_rad,
        &|r| r.reg_shoulder_rad,
        &|r| r.reg_elbow_rad,
        &|r| r.signal_v,
        &face,
    ];
    for k in 0..stretches {
        let (a, b) = (k * n / stretches, (k + 1) * n / stretches);
        if a >= b {
            continue;
        }
        keep[a] = true;
        keep[b - 1] = true;
        for value in &values {
            let (mut lo, mut hi) = (None::<(usize, f64)>, None::<(usize, f64)>);
            for (i, r) in rec.events[a..b].iter().enumerate() {
                let v = value(r);
                if !v.is_finite() {
                    continue;
                }
                if lo.is_none_or(|(_, l)| v < l) {
                    lo = Some((a + i, v));
                }
                if hi.is_none_or(|(_, h)| v > h) {
                    hi = Some((a + i, v));
                }
            }
            for (i, _) in lo.into_iter().chain(hi) {
                keep[i] = true;
            }
        }
        let changes = (a.max(1)..b).find(|&i| rec.events[i].fired != rec.events[i - 1].fired);
        let found = (a..b).find(|&i| rec.events[i].seek_outcome == 1);
        for i in changes.into_iter().chain(found) {
            keep[i] = true;
        }
    }
    // The rest of the budget: rows evenly spaced over the run (some already picked).
    let room = MAX_DRAWN_REQUESTS - keep.iter().filter(|k| **k).count();
    for j in 0..room {
        keep[j * n / room] = true;
    }
    keep
}

/// At most `most` of `items`, evenly spread, the first and the last among them.
pub(super) fn spread<T>(items: Vec<T>, most: usize) -> Vec<T> {
    let n = items.len();
    if n <= most {
        return items;
    }
    if most < 2 {
        return items.into_iter().take(most).collect();
    }
    let mut picks = (0..most).map(|k| k * (n - 1) / (most - 1)).peekable();
    items
        .into_iter()
        .enumerate()
        .filter_map(|(i, x)| {
            (picks.peek() == Some(&i)).then(|| {
                while picks.peek() == Some(&i) {
                    picks.next();
                }
                x
            })
        })
        .collect()
}

pub(super) fn parse<T: serde::de::DeserializeOwned>(
    rec: &Recording,
    name: &str,
    text: &str,
) -> Result<T, ViewError> {
    serde_json::from_str(text).map_err(|e| {
        ViewError::new(format!(
            "{}: '/config' attribute '{name}' is not a valid description: {e}",
            rec.path.display()
        ))
    })
}

pub(super) fn phase_name(row: &EventRow) -> String {
    PHASE_CODES
        .get(usize::from(row.phase))
        .map_or_else(|| format!("phase {}", row.phase), |s| (*s).to_owned())
}

pub(super) fn joint_name(j: Joint) -> &'static str {
    match j {
        Joint::Waist => "waist",
        Joint::Shoulder => "shoulder",
        Joint::Elbow => "elbow",
    }
}

/// Poses along a single-joint motion from `a` to `b` (a lone pose where there is no
/// `a`), one per [`FRAME_STEP_DEG`] of the largest joint change, at most `most_frames`.
pub(super) fn interpolate(
    arm: &ArmConfig,
    a: Option<Joints>,
    b: Joints,
    most_frames: usize,
) -> Vec<Pose> {
    let Some(a) = a else {
        return vec![Pose::of(arm, &b)];
    };
    let d = b - a;
    let most = [d.waist_rad, d.shoulder_rad, d.elbow_rad]
        .iter()
        .fold(0.0f64, |m, x| m.max(x.abs()))
        .to_degrees();
    // (Less a hair, so that 8° in 0.5° steps is 16 poses, not 17 by rounding.)
    let n = ((most / FRAME_STEP_DEG - 1e-9).ceil() as usize).clamp(1, most_frames.max(1));
    (1..=n)
        .map(|k| {
            let t = k as f64 / n as f64;
            Pose::of(
                arm,
                &Joints::new(
                    a.waist_rad + t * d.waist_rad,
                    a.shoulder_rad + t * d.shoulder_rad,
                    a.elbow_rad + t * d.elbow_rad,
                ),
            )
        })
        .collect()
}

/// The engine's estimate after each row (work-space angles), and its offset before the
/// row's fix: the recorded observations fed to the recorded engine, as long as it asks
/// for the recorded requests.
pub(super) fn estimates(
    rec: &Recording,
    arm: &ArmConfig,
    target: &TargetDescriptor,
    engine: EngineConfig,
) -> Vec<Option<Joints>> {
    let s = rec.header.start_deg;
    let mut out = vec![None; rec.events.len()];
    let Ok(mut engine) = Engine::new(
        arm.clone(),
        target,
        engine,
        Joints::from_deg(s[0], s[1], s[2]),
    ) else {
        return out;
    };
    let mut previous = None;
    for (i, row) in rec.events.iter().enumerate() {
        let action = engine.next(previous.as_ref());
        if i > 0 {
            out[i - 1] = engine.estimate();
        }
        let asked = match action {
            Ok(Action::Request { request, phase }) => (phase, request),
            _ => return out,
        };
        let (Ok(phase), Ok(request), Ok(obs)) = (row.phase(), row.request(), row.observation())
        else {
            return out;
        };
        let same_kind = std::mem::discriminant(&asked.1) == std::mem::discriminant(&request);
        if asked.0 != phase || !same_kind {
            return out;
        }
        previous = Some(obs);
    }
    if let Some(last) = out.len().checked_sub(1) {
        // Feeding the last observation ends the run (or its error); the estimate holds.
        let _ = engine.next(previous.as_ref());
        out[last] = engine.estimate();
    }
    out
}

/// The target's printed areas in world mm, with line A's offset `e_mm`.
pub(super) fn ink(t: &TargetDescriptor, e_mm: f64) -> Vec<Vec<[f64; 2]>> {
    let a = t.line_a.azimuth_deg.to_radians();
    let (s, c) = a.sin_cos();
    let side = t.line_a.body_side.sign();
    let world = |u: f64, v: f64| {
        let vs = side * v;
        [u * c - vs * s, u * s + vs * c]
    };
    let k = t.line_b.k_mm;
    let width = t.body.width_deg.to_radians();
    let centre_v = e_mm + k * (0.5 * width).tan();
    let (u0, u1) = (k - t.head.depth_mm, k);
    let (v0, v1) = (
        centre_v - 0.5 * t.head.length_mm,
        centre_v + 0.5 * t.head.length_mm,
    );
    let head = vec![world(u0, v0), world(u1, v0), world(u1, v1), world(u0, v1)];
    let (r0, r1) = (k - t.head.depth_mm, t.body.outer_radius_mm);
    let steps = 48;
    let mut body = Vec::with_capacity(2 * steps + 2);
    for i in 0..=steps {
        let phi = width * i as f64 / steps as f64;
        body.push(world(r0 * phi.cos(), e_mm + r0 * phi.sin()));
    }
    for i in (0..=steps).rev() {
        let phi = width * i as f64 / steps as f64;
        body.push(world(r1 * phi.cos(), e_mm + r1 * phi.sin()));
    }
    vec![head, body]
}

pub(super) fn drawing(
    t: &TargetDescriptor,
    misplace_e_mm: f64,
    artwork_file: bool,
) -> TargetDrawing {
    let a = t.line_a.azimuth_deg.to_radians();
    let (s, c) = a.sin_cos();
    let side = t.line_a.body_side.sign();
    let world = |u: f64, v: f64| {
        let vs = side * v;
        [u * c - vs * s, u * s + vs * c]
    };
    let e = t.line_a.e_mm;
    let k = t.line_b.k_mm;
    let centre_v = e + k * (0.5 * t.body.width_deg.to_radians()).tan();
    TargetDrawing {
        name: t.name.clone(),
        k_mm: k,
        e_mm: e,
        ink: ink(t, e),
        line_a: [world(0.0, e), world(t.body.outer_radius_mm, e)],
        line_b: [
            world(k, centre_v - 0.5 * t.head.length_mm),
            world(k, centre_v + 0.5 * t.head.length_mm),
        ],
        misplaced_ink: (misplace_e_mm != 0.0).then(|| ink(t, e + misplace_e_mm)),
        misplace_e_mm,
        note: if artwork_file {
            "the descriptor's T (the run's sensor saw a printed or scanned artwork file placed on the surface; its SHA-256 is below)".into()
        } else {
            "the descriptor's T, as the artwork the sensor saw was rendered from it".into()
        },
    }
}
