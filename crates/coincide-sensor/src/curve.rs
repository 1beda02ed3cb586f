//! A sensor's distance curve (collector current against the distance from the front
//! face to a white card), the model's curve over a uniform card computed fast enough for
//! a fit, and the fit of the optical model to a measured curve
//! (`coincide sensor fit`).
//!
//! The model curve integrates over the emitter's solid angle instead of the surface:
//! dA = r_E² dω / cos i_E takes the 1/r_E² of the irradiance out of the integrand, and
//! the emitter's cutoff is the edge of the domain, so the curve is smooth in every
//! parameter the fit moves (Gauss–Legendre in θ_E up to the cutoff, the trapezoid rule
//! in azimuth). Tests hold it to the reference integrator.

use glam::DVec3;

use crate::integrate::{gauss_legendre, Kernel};
use crate::{SensorConfig, SensorPose};

mod file;
mod fit;

pub use file::{CurveError, CurvePoint, CurveUnit, DistanceCurve};
pub use fit::{
    fit_curve, model_curve_uw, CurveFit, CurveFitError, CurveFitSpec, FitPoint,
    FittedModelParameter, ModelParameter,
};

/// Nodes of the model curve's quadrature: Gauss–Legendre in the polar angle, trapezoid
/// in azimuth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CurveQuadrature {
    pub polar: usize,
    pub azimuth: usize,
}

impl Default for CurveQuadrature {
    fn default() -> Self {
        Self {
            polar: 32,
            azimuth: 48,
        }
    }
}

/// The diffuse flux (W) on the receiver over a uniform matte surface of reflectance
/// `rho` with the front face at `height_mm`, by quadrature over the emitter's solid
/// angle (the specular lobe is left out: a datasheet's card is matte).
pub fn uniform_card_flux_w(
    config: &SensorConfig,
    height_mm: f64,
    rho: f64,
    q: &CurveQuadrature,
) -> f64 {
    let pose = SensorPose::at_height(height_mm);
    let k = Kernel::new(config, &pose);
    let pkg = crate::Package::new(config, &pose);
    let e = pkg.emitter;
    if e.z <= 0.0 {
        return 0.0;
    }
    let a = pkg.emitter_axis;
    let u = a.any_orthonormal_vector();
    let v = a.cross(u);
    let m = config.emitter.exponent;
    let lobe = if m > 0.0 {
        (1e-12f64).powf(1.0 / m).acos()
    } else {
        std::f64::consts::FRAC_PI_2
    };
    let top = config.emitter.cutoff_deg.to_radians().min(lobe);
    // Two panels in θ: the lobe's core and its flank.
    let rule = gauss_legendre(q.polar.max(2) / 2);
    let split = [0.0, 0.5 * top, top];
    let dphi = std::f64::consts::TAU / q.azimuth.max(3) as f64;
    let mut total = 0.0;
    for w in split.windows(2) {
        let (c, hw) = (0.5 * (w[0] + w[1]), 0.5 * (w[1] - w[0]));
        for &(t, wt) in &rule {
            let theta = c + hw * t;
            let (st, ct) = theta.sin_cos();
            let mut ring = 0.0;
            for j in 0..q.azimuth.max(3) {
                let phi = (j as f64 + 0.5) * dphi;
                let (sp, cp) = phi.sin_cos();
                let d: DVec3 = ct * a + st * (cp * u + sp * v);
                if d.z >= -1e-12 {
                    continue;
                }
                let r = e.z / -d.z;
                let p = e + r * d;
                ring += k.diffuse(p.x, p.y) * r * r / -d.z;
            }
            total += wt * hw * st * ring * dphi;
        }
    }
    rho * total
}

/// The peak of a sensor's curve over a uniform card: the face distance (mm) where the
/// flux is highest, between `from_mm` and `to_mm` (golden section after a scan).
pub fn curve_peak_mm(config: &SensorConfig, card: f64, from_mm: f64, to_mm: f64) -> f64 {
    let q = CurveQuadrature::default();
    let f = |h: f64| uniform_card_flux_w(config, h, card, &q);
    let n = 200;
    let step = (to_mm - from_mm) / n as f64;
    let (mut best, mut bv) = (from_mm, f(from_mm));
    for i in 1..=n {
        let h = from_mm + step * i as f64;
        let v = f(h);
        if v > bv {
            best = h;
            bv = v;
        }
    }
    let (mut a, mut b) = ((best - step).max(from_mm), (best + step).min(to_mm));
    let r = 0.5 * (5f64.sqrt() - 1.0);
    for _ in 0..60 {
        let c = b - r * (b - a);
        let d = a + r * (b - a);
        if f(c) > f(d) {
            b = d;
        } else {
            a = c;
        }
    }
    0.5 * (a + b)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::{flux, Aperture, Uniform};

    /// The solid-angle quadrature against the reference integrator over uniform paper:
    /// the reference sensor and a small recessed, wide-beamed one at close range.
    #[test]
    fn card_flux_matches_the_reference_integrator_within_0_3_percent() {
        let mut small = SensorConfig::default();
        small.geometry.separation_mm = 2.0;
        small.geometry.crossing_distance_mm = 3.0;
        small.geometry.recess_mm = 0.5;
        small.emitter.exponent = 4.0;
        small.emitter.cutoff_deg = 70.0;
        small.receiver.exponent = 3.0;
        small.receiver.aperture = Aperture::Point { radius_mm: 0.3 };
        let q = CurveQuadrature::default();
        for (c, hs) in [
            (SensorConfig::default(), vec![2.0, 4.0, 8.0, 15.0]),
            (small, vec![0.1, 0.5, 1.0, 2.5, 6.0]),
        ] {
            let peak = hs
                .iter()
                .map(|&h| flux(&c, &SensorPose::at_height(h), &Uniform(0.9)))
                .fold(0.0, f64::max);
            for h in hs {
                let want = flux(&c, &SensorPose::at_height(h), &Uniform(0.9));
                let got = uniform_card_flux_w(&c, h, 0.9, &q);
                assert!(
                    (got - want).abs() <= 3e-3 * want.max(0.05 * peak),
                    "h = {h}: {got:e} vs reference {want:e}"
                );
            }
        }
    }
}
