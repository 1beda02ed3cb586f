//! The CPU reference integrator: the single-bounce flux on the receiver,
//!
//! Φ = ∬ E_e(x) · Σ_apertures A_i [ρ(x)/π + f_s] · S(θ_R) cos θ_R · cos i_R / r_R² dA,
//! E_e = I0 cos^m θ_E · cos i_E / r_E²,
//!
//! in double precision over the emitter's footprint on the surface: a grid of panels,
//! each a tensor Gauss-Legendre rule, subdivided where the integrand is not smooth inside
//! the panel (the reflectance changes between nodes, or a node falls outside the
//! emitter's cutoff or the receiver's acceptance). Error bound (tests): within 0.02 % of
//! the closed form in the co-located case and of a converged brute-force quadrature on
//! uniform planes and across straight edges, at the default settings.

use glam::DVec3;

use crate::pose::{Package, SensorPose};
use crate::{Aperture, SensorConfig, Surface};

/// How finely the integrator works.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IntegratorSettings {
    /// Panels along each side of the footprint's bounding box.
    pub panels: usize,
    /// Gauss-Legendre nodes along each side of a panel.
    pub order: usize,
    /// Nodes along each side of the sub-panels, from the third halving on, made where a
    /// panel is not smooth (they resolve an edge; the kernel is smooth on their scale).
    pub refined_order: usize,
    /// Halvings of a panel where the reflectance changes inside it (an edge).
    pub max_depth: u32,
    /// Halvings of a panel cut by the emitter's cutoff or the receiver's acceptance
    /// limit, where the integrand is already small (cos^m of the cutoff).
    pub cone_depth: u32,
}

impl Default for IntegratorSettings {
    fn default() -> Self {
        Self {
            panels: 16,
            order: 6,
            refined_order: 3,
            max_depth: 8,
            cone_depth: 3,
        }
    }
}

impl IntegratorSettings {
    /// Coarse settings, for throughput comparisons near the GPU renderer's accuracy:
    /// within 0.1 % of the peak flux of the default settings across edges (the renderer
    /// at its default: 0.06 %), ~6× faster; `tests/gpu.rs` measures both.
    pub const fn coarse() -> Self {
        Self {
            panels: 8,
            order: 4,
            refined_order: 2,
            max_depth: 7,
            cone_depth: 2,
        }
    }
}

/// Gauss-Legendre nodes and weights on [-1, 1] (Newton on the Legendre recurrence).
pub(crate) fn gauss_legendre(n: usize) -> Vec<(f64, f64)> {
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        let mut x = (std::f64::consts::PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
        let mut dp = 1.0;
        for _ in 0..100 {
            let (mut p0, mut p1) = (1.0, x);
            for k in 2..=n {
                let p2 = ((2 * k - 1) as f64 * x * p1 - (k - 1) as f64 * p0) / k as f64;
                p0 = p1;
                p1 = p2;
            }
            let pn = if n == 1 { x } else { p1 };
            let pn1 = if n == 1 { 1.0 } else { p0 };
            dp = n as f64 * (x * pn - pn1) / (x * x - 1.0);
            let dx = pn / dp;
            x -= dx;
            if dx.abs() < 1e-15 {
                break;
            }
        }
        out.push((x, 2.0 / ((1.0 - x * x) * dp * dp)));
    }
    out
}

/// The receiver's aperture as weighted points (weights sum to 1): the centre, or the
/// disk's 7-point degree-5 rule (Radon).
fn aperture_points(config: &SensorConfig, pkg: &Package) -> Vec<(DVec3, f64)> {
    match config.receiver.aperture {
        Aperture::Point { .. } => vec![(pkg.receiver, 1.0)],
        Aperture::Disk { radius_mm } => {
            let r = radius_mm * (2.0f64 / 3.0).sqrt();
            let mut pts = vec![(pkg.receiver, 0.25)];
            for k in 0..6 {
                let a = k as f64 * std::f64::consts::FRAC_PI_3;
                let offset = r * (a.cos() * pkg.aperture_u + a.sin() * pkg.aperture_v);
                pts.push((pkg.receiver + offset, 0.125));
            }
            pts
        }
    }
}

/// One pose made ready for quadrature: where the package is, the receiver's aperture
/// as weighted points, and a box holding the emitter's footprint. The CPU reference and
/// the GPU renderer both start from this, so the two cannot disagree on the geometry.
#[derive(Debug, Clone, PartialEq)]
pub struct PreparedPose {
    pub package: Package,
    /// Points of the receiver's aperture (world, mm) and their weights (summing to 1).
    pub apertures: Vec<(DVec3, f64)>,
    /// `[x0, x1, y0, y1]` (world, mm) holding the emitter's footprint on the surface;
    /// `None` when the emitter is not above the surface.
    pub footprint_mm: Option<[f64; 4]>,
}

impl PreparedPose {
    pub fn new(config: &SensorConfig, pose: &SensorPose) -> Self {
        let package = Package::new(config, pose);
        let apertures = aperture_points(config, &package);
        let footprint_mm = footprint(config, &package);
        Self {
            package,
            apertures,
            footprint_mm,
        }
    }
}

/// The box `[x0, x1, y0, y1]` (world, mm) holding the emitter's footprint for `pose`,
/// as [`PreparedPose`] has it, without the aperture points.
pub fn footprint_mm(config: &SensorConfig, pose: &SensorPose) -> Option<[f64; 4]> {
    footprint(config, &Package::new(config, pose))
}

/// The integrand without ρ, evaluated once per pose.
pub(crate) struct Kernel<'a> {
    config: &'a SensorConfig,
    pkg: Package,
    apertures: Vec<(DVec3, f64)>,
    footprint: Option<[f64; 4]>,
    cos_cutoff: f64,
    cos_accept: f64,
    area: f64,
}

/// One node: the integrand's diffuse part (per unit ρ), its specular part, and a
/// signature of which cones the node is inside (for the smoothness test).
#[derive(Clone, Copy)]
struct Sample {
    diffuse: f64,
    specular: f64,
    inside: u32,
}

impl<'a> Kernel<'a> {
    /// The box holding the emitter's footprint (`None`: the emitter is not above).
    pub(crate) fn footprint_box(&self) -> Option<[f64; 4]> {
        self.footprint
    }

    /// The diffuse integrand per unit reflectance at surface point (x, y).
    pub(crate) fn diffuse(&self, x: f64, y: f64) -> f64 {
        self.sample(x, y).diffuse
    }

    pub(crate) fn new(config: &'a SensorConfig, pose: &SensorPose) -> Self {
        let prepared = PreparedPose::new(config, pose);
        Self {
            config,
            pkg: prepared.package,
            apertures: prepared.apertures,
            footprint: prepared.footprint_mm,
            cos_cutoff: config.emitter.cutoff_deg.to_radians().cos(),
            cos_accept: config.receiver.acceptance_deg.to_radians().cos(),
            area: config.receiver.aperture.area_mm2(),
        }
    }

    fn sample(&self, x: f64, y: f64) -> Sample {
        let p = DVec3::new(x, y, 0.0);
        let e = self.pkg.emitter;
        let to_p = p - e;
        let r_e2 = to_p.length_squared();
        let r_e = r_e2.sqrt();
        let cos_te = to_p.dot(self.pkg.emitter_axis) / r_e;
        let mut s = Sample {
            diffuse: 0.0,
            specular: 0.0,
            inside: 0,
        };
        if cos_te < self.cos_cutoff || e.z <= 0.0 {
            return s;
        }
        s.inside = 1;
        let cos_ie = e.z / r_e;
        let irradiance = self.config.emitter.intensity_w_per_sr
            * cos_te.powf(self.config.emitter.exponent)
            * cos_ie
            / r_e2;
        let spec = &self.config.optics.specular;
        let incoming = -to_p / r_e; // from P toward the emitter
        let mirror = DVec3::new(-incoming.x, -incoming.y, incoming.z);
        for (i, (r, w)) in self.apertures.iter().enumerate() {
            let to_r = *r - p;
            let r_r2 = to_r.length_squared();
            let r_r = r_r2.sqrt();
            let cos_tr = -to_r.dot(self.pkg.receiver_axis) / r_r;
            if cos_tr < self.cos_accept || r.z <= 0.0 {
                continue;
            }
            s.inside |= 2 << i;
            let cos_ir = r.z / r_r;
            let geometric =
                w * self.area * cos_tr.powf(self.config.receiver.exponent) * cos_tr * cos_ir / r_r2;
            s.diffuse += irradiance * geometric / std::f64::consts::PI;
            if spec.reflectance > 0.0 {
                let cos_a = mirror.dot(to_r / r_r);
                if cos_a > 0.0 {
                    let lobe = spec.reflectance * (spec.exponent + 2.0) / std::f64::consts::TAU
                        * cos_a.powf(spec.exponent);
                    s.specular += irradiance * geometric * lobe;
                }
            }
        }
        s
    }
}

/// A box `[x0, x1] × [y0, y1]` holding the emitter's footprint on the surface.
fn footprint(config: &SensorConfig, pkg: &Package) -> Option<[f64; 4]> {
    let e = pkg.emitter;
    if e.z <= 0.0 {
        return None;
    }
    let a = pkg.emitter_axis;
    let (u, v) = (
        a.any_orthonormal_vector(),
        a.cross(a.any_orthonormal_vector()),
    );
    // The cutoff, or where cos^m θ has fallen below 1e-12 of the axis (the rest
    // carries nothing a double can hold next to the peak).
    let m = config.emitter.exponent;
    let lobe = if m > 0.0 {
        (1e-12f64).powf(1.0 / m).acos()
    } else {
        std::f64::consts::FRAC_PI_2
    };
    let c = config.emitter.cutoff_deg.to_radians().min(lobe);
    // Rays near the horizon reach far: bound the footprint at 20 heights away.
    let reach = 20.0 * e.z;
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for k in 0..=128 {
        let phi = k as f64 / 128.0 * std::f64::consts::TAU;
        for frac in [0.0, 0.5, 1.0] {
            let t = c * frac;
            let d = t.cos() * a + t.sin() * (phi.cos() * u + phi.sin() * v);
            let hit = if d.z < -1e-9 {
                e + (e.z / -d.z).min(reach) * d
            } else {
                e + reach * d
            };
            x0 = x0.min(hit.x);
            x1 = x1.max(hit.x);
            y0 = y0.min(hit.y);
            y1 = y1.max(hit.y);
        }
    }
    // A margin so that the cutoff boundary lies inside the box.
    let m = 0.02 * (x1 - x0).max(y1 - y0) + 1e-6;
    Some([x0 - m, x1 + m, y0 - m, y1 + m])
}

/// The Gauss-Legendre rules for the top-level panels and for refined ones.
struct Rules {
    top: Vec<(f64, f64)>,
    refined: Vec<(f64, f64)>,
}

fn panel(
    k: &Kernel,
    surface: &dyn Surface,
    rules: &Rules,
    [x0, x1, y0, y1]: [f64; 4],
    depth: u32,
    settings: &IntegratorSettings,
) -> f64 {
    // The full rule down to an eighth of a panel, then the light one: the deep
    // sub-panels are small enough for the kernel to be nearly linear on them.
    let rule = if depth <= 2 {
        &rules.top
    } else {
        &rules.refined
    };
    let (cx, hx) = (0.5 * (x0 + x1), 0.5 * (x1 - x0));
    let (cy, hy) = (0.5 * (y0 + y1), 0.5 * (y1 - y0));
    let mut sum = 0.0;
    let mut first_inside: Option<u32> = None;
    let mut cone_changes = false;
    let (mut rho_min, mut rho_max) = (f64::INFINITY, f64::NEG_INFINITY);
    for &(ty, wy) in rule.iter() {
        for &(tx, wx) in rule.iter() {
            let (x, y) = (cx + hx * tx, cy + hy * ty);
            let s = k.sample(x, y);
            cone_changes |= *first_inside.get_or_insert(s.inside) != s.inside;
            // Reflectance matters only where light both arrives and is seen.
            let rho = if s.diffuse > 0.0 || s.specular > 0.0 {
                let rho = surface.reflectance([x, y]);
                rho_min = rho_min.min(rho);
                rho_max = rho_max.max(rho);
                rho
            } else {
                0.0
            };
            sum += wx * wy * (rho * s.diffuse + s.specular);
        }
    }
    // The corners too: an edge can pass between the outer nodes and the panel's side.
    if rho_min <= rho_max {
        for (x, y) in [(x0, y0), (x1, y0), (x0, y1), (x1, y1)] {
            let rho = surface.reflectance([x, y]);
            rho_min = rho_min.min(rho);
            rho_max = rho_max.max(rho);
        }
    }
    let rho_changes = rho_min < rho_max;
    let refine = (rho_changes && depth < settings.max_depth)
        || (cone_changes
            && depth
                < settings
                    .cone_depth
                    .max(if rho_changes { settings.max_depth } else { 0 }));
    if refine {
        let (xm, ym) = (cx, cy);
        return [
            [x0, xm, y0, ym],
            [xm, x1, y0, ym],
            [x0, xm, ym, y1],
            [xm, x1, ym, y1],
        ]
        .iter()
        .map(|b| panel(k, surface, rules, *b, depth + 1, settings))
        .sum();
    }
    sum * hx * hy
}

/// The reflected flux (W) on the receiver's aperture for `pose` over `surface`:
/// the reference integrator with default settings.
pub fn flux(config: &SensorConfig, pose: &SensorPose, surface: &dyn Surface) -> f64 {
    flux_with(config, pose, surface, &IntegratorSettings::default())
}

/// [`flux`] with explicit integrator settings.
pub fn flux_with(
    config: &SensorConfig,
    pose: &SensorPose,
    surface: &dyn Surface,
    settings: &IntegratorSettings,
) -> f64 {
    let k = Kernel::new(config, pose);
    let Some([x0, x1, y0, y1]) = k.footprint else {
        return 0.0;
    };
    let rules = Rules {
        top: gauss_legendre(settings.order.max(1)),
        refined: gauss_legendre(settings.refined_order.max(1)),
    };
    let n = settings.panels.max(1);
    let (dx, dy) = ((x1 - x0) / n as f64, (y1 - y0) / n as f64);
    let mut total = 0.0;
    for j in 0..n {
        for i in 0..n {
            let b = [
                x0 + dx * i as f64,
                x0 + dx * (i + 1) as f64,
                y0 + dy * j as f64,
                y0 + dy * (j + 1) as f64,
            ];
            total += panel(&k, surface, &rules, b, 0, settings);
        }
    }
    total
}

/// [`flux`] for many poses over one surface, spread over the machine's cores
/// (`std::thread::available_parallelism`); the results are in the order of `poses`
/// and identical to calling [`flux`] for each.
pub fn flux_many(
    config: &SensorConfig,
    poses: &[SensorPose],
    surface: &(dyn Surface + Sync),
) -> Vec<f64> {
    flux_many_with(config, poses, surface, &IntegratorSettings::default())
}

/// [`flux_many`] with explicit integrator settings.
pub fn flux_many_with(
    config: &SensorConfig,
    poses: &[SensorPose],
    surface: &(dyn Surface + Sync),
    settings: &IntegratorSettings,
) -> Vec<f64> {
    let flux = |config, p, surface| flux_with(config, p, surface, settings);
    let threads = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .min(poses.len().max(1));
    if threads <= 1 {
        return poses.iter().map(|p| flux(config, p, surface)).collect();
    }
    let chunk = poses.len().div_ceil(threads);
    let mut out = vec![0.0; poses.len()];
    std::thread::scope(|scope| {
        for (ps, os) in poses.chunks(chunk).zip(out.chunks_mut(chunk)) {
            scope.spawn(move || {
                for (p, o) in ps.iter().zip(os.iter_mut()) {
                    *o = flux(config, p, surface);
                }
            });
        }
    });
    out
}

/// A brute-force midpoint rule on a uniform grid of `cells` × `cells` over
/// `[x0, x1] × [y0, y1]`: the independent reference the tests converge.
pub fn brute_force_flux(
    config: &SensorConfig,
    pose: &SensorPose,
    surface: &dyn Surface,
    window: [f64; 4],
    cells: usize,
) -> f64 {
    let k = Kernel::new(config, pose);
    let [x0, x1, y0, y1] = window;
    let (dx, dy) = ((x1 - x0) / cells as f64, (y1 - y0) / cells as f64);
    let mut total = 0.0;
    for j in 0..cells {
        let y = y0 + dy * (j as f64 + 0.5);
        let mut row = 0.0;
        for i in 0..cells {
            let x = x0 + dx * (i as f64 + 0.5);
            let s = k.sample(x, y);
            row += surface.reflectance([x, y]) * s.diffuse + s.specular;
        }
        total += row;
    }
    total * dx * dy
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gauss_legendre_integrates_polynomials_exactly() {
        for n in 1..=8 {
            let rule = gauss_legendre(n);
            let w: f64 = rule.iter().map(|p| p.1).sum();
            assert!((w - 2.0).abs() < 1e-13, "n = {n}");
            // Degree 2n-1 is exact: ∫ x^(2n-2) = 2/(2n-1).
            let d = 2 * n - 2;
            let i: f64 = rule.iter().map(|(x, w)| w * x.powi(d as i32)).sum();
            assert!((i - 2.0 / (d as f64 + 1.0)).abs() < 1e-13, "n = {n}");
        }
    }
}
