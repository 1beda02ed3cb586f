//! Studies of the physical sensor on its own (`coincide sensor`): the flux, signal and
//! trigger state against height over a uniform surface ([`CurveSpec`]), across a
//! straight dark/light edge ([`EdgeSpec`]), along a path over printed artwork
//! ([`ScanSpec`]), and the trigger height against background and tilt
//! ([`TriggerHeightSpec`]).
//!
//! Each specification is checked by its `validate` (bad input: an [`Error`] whose
//! [`Error::is_bad_input`] holds) and computed by its `run` on the flux backend it
//! names, giving a typed study whose serialization is the command's `--format json`.
//! `notes` takes the backend's notes; `progress(done, of)` is called as the flux is
//! computed.
//!
//! Each study's `Display` is the command's text, its `to_csv` the command's CSV, and
//! its `figures` the plots `--out` draws.

use coincide_artwork::check_reflectance;
use coincide_plot::{Figure, Series};
use coincide_render::{FluxBackend, PreparedScene};
use coincide_sensor::{Sensor, SensorConfig, SensorPose};

use crate::Error;

mod curve;
mod edge;
mod scan;
mod trigger_height;

pub use curve::{CurvePoint, CurveSpec, CurveStudy};
pub use edge::{EdgeEmitter, EdgePoint, EdgeSpec, EdgeStudy, SwitchPoints};
pub use scan::{ScanEmitter, ScanPoint, ScanSpec, ScanStudy};
pub use trigger_height::{ByReflectance, ByTilt, TriggerHeightSpec, TriggerHeightStudy};

/// The most flux evaluations one study's grid may ask for.
pub const MAX_SAMPLES: usize = 100_000;

/// Resolution the built-in target is rendered at for a scan without an artwork file (dpi).
pub const SCAN_TARGET_DPI: f64 = 300.0;

/// The sensor of `config` (`None`: the reference sensor), checked and calibrated.
pub fn sensor(config: Option<&SensorConfig>) -> Result<Sensor, Error> {
    Ok(Sensor::new(config.cloned().unwrap_or_default())?)
}

/// Checks a reflectance in [0, 1].
fn reflectance(name: &str, v: f64) -> Result<(), Error> {
    Ok(check_reflectance(name, v)?)
}

/// Checks a grid of 1 to [`MAX_SAMPLES`] finite values, each `> 0` with `positive`.
fn grid(name: &str, values: &[f64], positive: bool) -> Result<(), Error> {
    if values.is_empty() || values.len() > MAX_SAMPLES {
        return Err(Error::out_of_range(
            name,
            format!("{} values", values.len()),
            format!("a study takes 1 to {MAX_SAMPLES} values"),
        ));
    }
    match values
        .iter()
        .find(|v| !(v.is_finite() && (!positive || **v > 0.0)))
    {
        Some(v) if positive => Err(Error::out_of_range(
            name,
            v,
            "heights must be finite and > 0 mm",
        )),
        Some(v) => Err(Error::out_of_range(name, v, "must be a finite number")),
        None => Ok(()),
    }
}

/// Checks a finite length > 0 mm (`what`: a height, a distance).
fn positive_mm(name: &str, v: f64, what: &str) -> Result<(), Error> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(Error::out_of_range(
            name,
            v,
            format!("must be a finite {what} > 0 mm"),
        ))
    }
}

/// The flux at every pose, in blocks so that `progress` can follow it.
fn fluxes(
    b: &mut FluxBackend,
    s: &Sensor,
    poses: &[SensorPose],
    scene: &PreparedScene,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<Vec<f64>, Error> {
    let block = if b.name() == "gpu" { 4096 } else { 32 };
    let mut out = Vec::with_capacity(poses.len());
    for chunk in poses.chunks(block) {
        out.extend(b.flux(s.config(), scene, chunk)?);
        progress(out.len() as u64, poses.len() as u64);
    }
    Ok(out)
}

/// The trigger state at each signal, fed in order from the first (`reverse`: the last).
fn trigger_states(s: &Sensor, signals: &[f64], fired: bool, reverse: bool) -> Vec<bool> {
    let mut t = s.trigger();
    t.fired = fired;
    let mut states = vec![false; signals.len()];
    let order: Box<dyn Iterator<Item = usize>> = if reverse {
        Box::new((0..signals.len()).rev())
    } else {
        Box::new(0..signals.len())
    };
    for i in order {
        states[i] = t.update(signals[i]);
    }
    states
}

// The studies' renderings (`coincide sensor`'s text, CSV and plots).

/// `yes` or `no`.
fn yes(b: bool) -> &'static str {
    ["no", "yes"][usize::from(b)]
}

/// Rows as CSV: `header`, then one line per item.
fn csv<T>(header: &str, items: &[T], row: impl Fn(&T) -> String) -> String {
    let mut s = String::from(header);
    for i in items {
        s.push_str(&row(i));
        s.push('\n');
    }
    s
}

/// A signal-vs-something plot with the trigger thresholds drawn in.
fn signal_figure(
    id: &'static str,
    title: String,
    x_label: &'static str,
    points: impl Iterator<Item = (f64, f64)>,
    (v_on, v_off): (f64, f64),
) -> Figure {
    Figure {
        id,
        title,
        x_label,
        y_label: "signal (V)",
        series: vec![Series {
            name: "signal".into(),
            points: points.map(|(x, v)| (x, Some(v))).collect(),
        }],
        reference_lines: vec![
            (format!("V_on = {v_on:.3} V"), v_on),
            (format!("V_off = {v_off:.3} V"), v_off),
        ],
        caption: String::new(),
    }
}

#[cfg(test)]
mod tests;
