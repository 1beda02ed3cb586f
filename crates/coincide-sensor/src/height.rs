//! The face's absolute height from the analog signal over a uniform surface.
//!
//! Over a uniform Lambertian surface of reflectance ρ the signal is
//! v(h) = v₀ + ρ · s(h): v₀ the dark level (no reflected light), s the signal per unit
//! reflectance at face height h. At two heights a known Δ apart the ratio
//! (v(h + Δ) − v₀) / (v(h) − v₀) = s(h + Δ) / s(h) does not depend on ρ, so it gives h;
//! then v gives ρ. The robot knows Δ from its registers (a shoulder rotation of a
//! known number of half-steps) without knowing where it is; this is how it measures the
//! height of its face, and the paper's and the ink's reflectance in place.
//!
//! s has a maximum (a converging sensor's detection window), so one ratio can have two
//! heights, mostly one on each side of the peak (near where the ratio is steepest, both
//! above it): [`UniformResponse::heights`] returns every one. A third reading at
//! another height tells them apart ([`UniformResponse::fit`]).

use crate::{Sensor, SensorPose, Uniform};

/// A sensor's response over uniform surfaces, tabulated over face height.
#[derive(Debug, Clone, PartialEq)]
pub struct UniformResponse {
    /// Face heights (mm, ascending, evenly spaced).
    heights_mm: Vec<f64>,
    /// The signal per unit reflectance above the dark level at each height (V).
    per_reflectance_v: Vec<f64>,
    /// The signal with no reflected light (V).
    dark_v: f64,
}

/// One height consistent with two readings, and the reflectance it implies.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeightFix {
    /// The face's height at the lower reading (mm).
    pub height_mm: f64,
    /// The surface's diffuse reflectance.
    pub reflectance: f64,
}

impl UniformResponse {
    /// `sensor`'s response from `from_mm` to `to_mm` every `step_mm` (the reference
    /// integrator, one evaluation a height; interpolated by Catmull-Rom splines).
    pub fn of(sensor: &Sensor, from_mm: f64, to_mm: f64, step_mm: f64) -> Self {
        let n = ((to_mm - from_mm) / step_mm).round().max(3.0) as usize;
        let step = (to_mm - from_mm) / n as f64;
        let heights_mm: Vec<f64> = (0..=n).map(|i| from_mm + step * i as f64).collect();
        let dark_v = sensor.signal_v(0.0);
        let per_reflectance_v = heights_mm
            .iter()
            .map(|h| {
                let flux = sensor.flux_w(&SensorPose::at_height(*h), &Uniform(1.0));
                sensor.signal_v(flux) - dark_v
            })
            .collect();
        Self {
            heights_mm,
            per_reflectance_v,
            dark_v,
        }
    }

    pub fn dark_v(&self) -> f64 {
        self.dark_v
    }

    /// The tabulated range of face heights (mm).
    pub fn range_mm(&self) -> (f64, f64) {
        (
            self.heights_mm[0],
            self.heights_mm[self.heights_mm.len() - 1],
        )
    }

    /// The signal per unit reflectance above the dark level at `height_mm` (V); `None`
    /// outside the table.
    pub fn per_reflectance_v(&self, height_mm: f64) -> Option<f64> {
        let (lo, hi) = self.range_mm();
        if !(lo..=hi).contains(&height_mm) {
            return None;
        }
        let y = &self.per_reflectance_v;
        let n = y.len() - 1;
        let step = (hi - lo) / n as f64;
        let x = (height_mm - lo) / step;
        let i = (x.floor() as usize).min(n - 1);
        let t = x - i as f64;
        let at = |k: isize| y[k.clamp(0, n as isize) as usize];
        let i = i as isize;
        let (p0, p1, p2, p3) = (at(i - 1), at(i), at(i + 1), at(i + 2));
        Some(
            p1 + 0.5
                * t
                * (p2 - p0
                    + t * (2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3 + t * (3.0 * (p1 - p2) + p3 - p0))),
        )
    }

    /// The signal (V) over reflectance `reflectance` at `height_mm`.
    pub fn signal_v(&self, height_mm: f64, reflectance: f64) -> Option<f64> {
        Some(self.dark_v + reflectance * self.per_reflectance_v(height_mm)?)
    }

    /// Every face height (at the first reading) consistent with the signal `v_at`
    /// there and `v_above` after the face rose by `rise_mm` over the same uniform
    /// surface, each with the reflectance it implies; ascending. Empty where the
    /// readings carry no light above the dark level or no height of the table fits.
    pub fn heights(&self, v_at: f64, v_above: f64, rise_mm: f64) -> Vec<HeightFix> {
        let (a, b) = (v_at - self.dark_v, v_above - self.dark_v);
        if !(a > 0.0 && b > 0.0 && rise_mm.is_finite() && rise_mm != 0.0) {
            return Vec::new();
        }
        // f(h) = b·s(h) − a·s(h + Δ) is zero where the ratio fits.
        let f = |h: f64| -> Option<f64> {
            Some(b * self.per_reflectance_v(h)? - a * self.per_reflectance_v(h + rise_mm)?)
        };
        let (lo, hi) = self.range_mm();
        let (lo, hi) = (lo.max(lo - rise_mm), hi.min(hi - rise_mm));
        let step = (self.heights_mm[1] - self.heights_mm[0]) / 4.0;
        let n = ((hi - lo) / step).floor() as usize;
        let mut out = Vec::new();
        let mut prev: Option<(f64, f64)> = None;
        for i in 0..=n {
            let h = lo + step * i as f64;
            let Some(y) = f(h) else { continue };
            if let Some((h0, y0)) = prev {
                if y0 == 0.0 || y0.signum() != y.signum() {
                    let root = bisect(&f, h0, h, y0);
                    if let Some(s) = self.per_reflectance_v(root).filter(|s| *s > 0.0) {
                        out.push(HeightFix {
                            height_mm: root,
                            reflectance: a / s,
                        });
                    }
                }
            }
            prev = Some((h, y));
        }
        out
    }
}

impl UniformResponse {
    /// The heights consistent with readings `(offset_mm, v)` taken over the same
    /// uniform surface at the face's height plus each offset (the first offset 0, the
    /// others from the registers): the candidates of the first and the last reading
    /// that predict every reading within `tolerance_v`, best first, each with its RMS
    /// residual (V).
    pub fn fit(&self, readings: &[(f64, f64)], tolerance_v: f64) -> Vec<(HeightFix, f64)> {
        let (Some(first), Some(last)) = (readings.first(), readings.last()) else {
            return Vec::new();
        };
        let rise = last.0 - first.0;
        let mut out: Vec<(HeightFix, f64)> = self
            .heights(first.1, last.1, rise)
            .into_iter()
            .filter_map(|fix| {
                let mut sum = 0.0;
                for (offset, v) in readings {
                    let h = fix.height_mm + offset - first.0;
                    let predicted = self.signal_v(h, fix.reflectance)?;
                    if (predicted - v).abs() > tolerance_v {
                        return None;
                    }
                    sum += (predicted - v).powi(2);
                }
                Some((fix, (sum / readings.len() as f64).sqrt()))
            })
            .collect();
        out.sort_by(|a, b| a.1.total_cmp(&b.1));
        out
    }
}

/// The root of `f` in [lo, hi], where `f(lo)` = `f_lo` and f changes sign.
fn bisect(f: &dyn Fn(f64) -> Option<f64>, mut lo: f64, mut hi: f64, mut f_lo: f64) -> f64 {
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        let Some(y) = f(mid) else { break };
        if y == 0.0 {
            return mid;
        }
        if y.signum() == f_lo.signum() {
            (lo, f_lo) = (mid, y);
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::SensorConfig;

    /// Two readings computed by the reference integrator directly at the true height
    /// and reflectance give that height back within 2 µm and the reflectance within
    /// 0.1 %, over ink and over paper, above and below the peak, among at most two
    /// candidates; a third reading between them leaves the true one alone.
    #[test]
    fn readings_at_known_offsets_give_the_height_and_the_reflectance() {
        let Ok(sensor) = Sensor::new(SensorConfig::default()) else {
            panic!("the reference sensor is valid");
        };
        let table = UniformResponse::of(&sensor, 0.5, 70.0, 0.1);
        let v = |h: f64, rho: f64| sensor.signal_v(sensor.uniform_flux_w(h, rho));
        let mut ambiguous = 0;
        for rho in [0.05, 0.5, 0.85] {
            for h in [3.0, 4.4, 9.0, 15.3, 31.0, 55.0] {
                let rise = 2.0;
                let fixes = table.heights(v(h, rho), v(h + rise, rho), rise);
                assert!((1..=2).contains(&fixes.len()), "ρ {rho}, {h} mm: {fixes:?}");
                ambiguous += usize::from(fixes.len() > 1);
                let close = |f: &HeightFix| {
                    (f.height_mm - h).abs() < 2e-3 && (f.reflectance / rho - 1.0).abs() < 1e-3
                };
                assert!(fixes.iter().any(close), "ρ {rho}, {h} mm: {fixes:?}");
                let readings = [
                    (0.0, v(h, rho)),
                    (1.0, v(h + 1.0, rho)),
                    (rise, v(h + rise, rho)),
                ];
                // The true height predicts the middle reading best, by far (near the
                // ratio's minimum the other one only by tens of µV: noise would hide it).
                let fit = table.fit(&readings, 1e-4);
                assert!(
                    !fit.is_empty() && close(&fit[0].0),
                    "ρ {rho}, {h} mm: {fit:?}"
                );
                if let Some(second) = fit.get(1) {
                    assert!(
                        second.1 > 1e-6 && second.1 > 1e3 * fit[0].1,
                        "ρ {rho}, {h} mm: {fit:?}"
                    );
                }
            }
        }
        // Above the peak one ratio mostly has a second height below it.
        assert!(ambiguous >= 6, "{ambiguous}");
        // No light above the dark level: no height.
        let dark = table.dark_v();
        assert!(table.heights(dark, dark, 2.0).is_empty());
        assert!(table.heights(f64::NAN, 1.0, 2.0).is_empty());
    }
}
