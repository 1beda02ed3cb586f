//! The fast flux over two-toned print: edge integrals of tabulated kernels.
//!
//! Over print of two reflectances (paper ρ_p, ink ρ_i) the single-bounce flux is
//!
//! Φ(pose) = ρ_p · M(h) + (ρ_i − ρ_p) · ∬_ink K dA,
//!
//! where K is the reference integrator's integrand per unit reflectance and M(h) = ∬ K
//! over the whole plane (the uniform-paper flux at ρ = 1). In the package's frame K
//! depends on the face height alone (the tilt and the aperture points are folded in when
//! the tables are built), so by Green's theorem the mass over the ink is a sum of line
//! integrals along the ink's outline,
//!
//! ∬_P K du dv = ∮_∂P G(u, v) dv,  G(u, v) = ∫_{−∞}^{u} K(u′, v) du′,
//!
//! with G tabulated once per sensor on a grid over the emitter's footprint at a set of
//! heights. A pose costs a clip of the outline to the footprint box and a few Gauss-
//! Legendre nodes per edge, at the four table heights around h; the normalized mass
//! f = ∬_ink K / M is interpolated in h (it varies slowly; the raw mass does not), and
//! M(h) comes from a fine table of the reference integrator's uniform flux.
//!
//! Error bound (tests against the f64 reference): within 0.1 % of the peak flux
//! typically and 0.5 % anywhere, over heights 2 to 30 mm, at edges and corners. A
//! specular lobe is not tabulated: [`FastFlux::new`] refuses it.

use std::fmt;

use crate::integrate::Kernel;
use crate::{flux_many, SensorConfig, SensorPose, Uniform};

/// Why the fast flux cannot stand in for the reference for a sensor.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum FastFluxError {
    #[error("the fast flux holds for Lambertian print only; this sensor's print has a specular lobe (optics.specular.reflectance = {reflectance}): use the reference integrator (--backend reference)")]
    Specular { reflectance: f64 },
    #[error("the fast flux's tables need heights {from_mm} to {to_mm} mm with a step > 0")]
    Heights { from_mm: f64, to_mm: f64 },
}

/// G tabulated at one height: rows at cell-centre v, nodes at cell edges in u.
#[derive(Clone)]
struct HeightTable {
    /// `[u0, u1, v0, v1]` (package frame, mm): the emitter's footprint box.
    bounds: [f64; 4],
    cells: usize,
    du: f64,
    dv: f64,
    /// Row-major, `cells` rows of `cells + 1` nodes: G(u_i, v_j), G(u_0, ·) = 0.
    g: Vec<f32>,
    /// M: ∬ K over the box (the same discretization as G).
    mass: f64,
}

impl HeightTable {
    fn new(config: &SensorConfig, height_mm: f64, cells: usize) -> Option<Self> {
        let pose = SensorPose::at_height(height_mm);
        let kernel = Kernel::new(config, &pose);
        let full = kernel.footprint_box()?;
        // The emitter's cutoff box holds a wide rim where the cos^m lobe has fallen to
        // almost nothing: trim it to where all but TRIM of the mass lies on each side,
        // and tabulate that box (fewer outline edges per pose, finer cells).
        let coarse = Self::tabulate(&kernel, full, cells);
        let bounds = coarse.trimmed(TRIM);
        Some(Self::tabulate(&kernel, bounds, cells))
    }

    /// The box within which all but `trim` × M of the mass lies beyond each side.
    fn trimmed(&self, trim: f64) -> [f64; 4] {
        let n = self.cells;
        let [u0, _, v0, _] = self.bounds;
        let limit = trim * self.mass;
        // Column masses from the cumulative rows; row masses from their ends.
        let mut columns = vec![0.0; n];
        let mut rows = vec![0.0; n];
        for (r, row) in self.g.chunks_exact(n + 1).zip(rows.iter_mut()) {
            *row = f64::from(r[n]) * self.dv;
            for (c, w) in columns.iter_mut().zip(r.windows(2)) {
                *c += f64::from(w[1] - w[0]) * self.dv;
            }
        }
        let span = |m: &[f64]| -> (usize, usize) {
            let (mut lo, mut acc) = (0, 0.0);
            while lo < n - 1 && acc + m[lo] < limit {
                acc += m[lo];
                lo += 1;
            }
            let (mut hi, mut acc) = (n, 0.0);
            while hi > lo + 1 && acc + m[hi - 1] < limit {
                acc += m[hi - 1];
                hi -= 1;
            }
            (lo, hi)
        };
        let (i0, i1) = span(&columns);
        let (j0, j1) = span(&rows);
        [
            u0 + self.du * i0 as f64,
            u0 + self.du * i1 as f64,
            v0 + self.dv * j0 as f64,
            v0 + self.dv * j1 as f64,
        ]
    }

    fn tabulate(kernel: &Kernel<'_>, [u0, u1, v0, v1]: [f64; 4], cells: usize) -> Self {
        let (du, dv) = ((u1 - u0) / cells as f64, (v1 - v0) / cells as f64);
        let mut g = vec![0f32; cells * (cells + 1)];
        let mut mass = 0.0;
        // Two-point Gauss in u and v inside each cell: the cone boundaries cut cells.
        let gl = [0.5 - 0.5 / 3f64.sqrt(), 0.5 + 0.5 / 3f64.sqrt()];
        for j in 0..cells {
            let mut run = 0.0;
            let row = &mut g[j * (cells + 1)..(j + 1) * (cells + 1)];
            for i in 0..cells {
                let mut cell = 0.0;
                for a in gl {
                    for b in gl {
                        let (u, v) = (u0 + du * (i as f64 + a), v0 + dv * (j as f64 + b));
                        cell += kernel.diffuse(u, v);
                    }
                }
                // The cell's mean over v times its width in u: G's increment per unit v.
                run += 0.25 * cell * du;
                row[i + 1] = run as f32;
            }
            mass += run * dv;
        }
        Self {
            bounds: [u0, u1, v0, v1],
            cells,
            du,
            dv,
            g,
            mass,
        }
    }

    /// G(u, v), bilinear between rows (zero a row beyond the box) and nodes (clamped
    /// in u: G is the whole row's mass beyond the box, zero before it).
    fn g(&self, u: f64, v: f64) -> f64 {
        let [u0, _, v0, _] = self.bounds;
        let n = self.cells;
        let t = (v - v0) / self.dv - 0.5;
        if !(t > -1.0 && t < n as f64) {
            return 0.0;
        }
        let s = ((u - u0) / self.du).clamp(0.0, n as f64);
        let i = (s.floor() as usize).min(n - 1);
        let fs = s - i as f64;
        let j = t.floor();
        let ft = t - j;
        let row = |j: f64| -> f64 {
            if j < 0.0 || j >= n as f64 {
                return 0.0;
            }
            let r = &self.g[j as usize * (n + 1)..];
            f64::from(r[i]) * (1.0 - fs) + f64::from(r[i + 1]) * fs
        };
        row(j) * (1.0 - ft) + row(j + 1.0) * ft
    }

    /// ∮ G dv along the clipped loops (package frame).
    fn mass_over(&self, loops: &[Vec<[f64; 2]>]) -> f64 {
        // Gauss-Legendre, 4 nodes on [0, 1], per piece of at most `piece` mm.
        const X: [f64; 4] = [
            0.069_431_844_202_973_71,
            0.330_009_478_207_571_9,
            0.669_990_521_792_428_1,
            0.930_568_155_797_026_3,
        ];
        const W: [f64; 4] = [
            0.173_927_422_568_726_9,
            0.326_072_577_431_273_1,
            0.326_072_577_431_273_1,
            0.173_927_422_568_726_9,
        ];
        let piece = 20.0 * self.du.max(self.dv);
        let mut total = 0.0;
        for l in loops {
            for k in 0..l.len() {
                let (a, b) = (l[k], l[(k + 1) % l.len()]);
                let dv = b[1] - a[1];
                if dv == 0.0 {
                    continue;
                }
                let len = (b[0] - a[0]).hypot(dv);
                let pieces = (len / piece).ceil().max(1.0);
                let m = pieces as usize;
                let mut sum = 0.0;
                for p in 0..m {
                    for (x, w) in X.iter().zip(W) {
                        let t = (p as f64 + x) / pieces;
                        sum += w * self.g(a[0] + t * (b[0] - a[0]), a[1] + t * dv);
                    }
                }
                total += sum / pieces * dv;
            }
        }
        total
    }
}

/// Where the ink is: closed loops in world coordinates (mm), counter-clockwise around
/// ink (positive area), clockwise around paper inside ink (holes).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct InkOutline {
    pub loops: Vec<Vec<[f64; 2]>>,
}

impl InkOutline {
    /// The signed area (mm²): the ink's area for a well-formed outline.
    pub fn area_mm2(&self) -> f64 {
        self.loops
            .iter()
            .map(|l| {
                (0..l.len())
                    .map(|k| {
                        let (a, b) = (l[k], l[(k + 1) % l.len()]);
                        a[0] * b[1] - b[0] * a[1]
                    })
                    .sum::<f64>()
                    * 0.5
            })
            .sum()
    }

    /// Whether world point `xy` is inside the ink (non-zero winding).
    pub fn contains(&self, xy: [f64; 2]) -> bool {
        let mut winding = 0i32;
        for l in &self.loops {
            for k in 0..l.len() {
                let (a, b) = (l[k], l[(k + 1) % l.len()]);
                let side = (b[0] - a[0]) * (xy[1] - a[1]) - (xy[0] - a[0]) * (b[1] - a[1]);
                if a[1] <= xy[1] {
                    if b[1] > xy[1] && side > 0.0 {
                        winding += 1;
                    }
                } else if b[1] <= xy[1] && side < 0.0 {
                    winding -= 1;
                }
            }
        }
        winding != 0
    }
}

/// The fast flux for one sensor configuration: kernel tables at heights
/// `h0, h0 + dh, …` and the uniform flux at a finer step.
#[derive(Clone)]
pub struct FastFlux {
    h0: f64,
    dh: f64,
    tables: Vec<Option<HeightTable>>,
    /// The reference's uniform flux at ρ = 1, every `uniform_step` mm from `h0`.
    uniform: Vec<f64>,
    uniform_step: f64,
}

impl fmt::Debug for FastFlux {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("FastFlux")
            .field("heights_mm", &self.heights_mm())
            .field("tables", &self.tables.len())
            .finish()
    }
}

/// The mass left out beyond each side of a table's box, as a fraction of M.
const TRIM: f64 = 2e-6;
/// Cells per side of a height's table.
const CELLS: usize = 160;
/// Height step of the kernel tables (mm).
const TABLE_STEP_MM: f64 = 0.5;
/// Height step of the uniform-flux table (mm).
const UNIFORM_STEP_MM: f64 = 0.05;

impl FastFlux {
    /// Tables for face heights `from_mm` to `to_mm` (the range the engine and the
    /// studies use; outside it [`FastFlux::flux_w`] answers `None`).
    pub fn new(config: &SensorConfig, from_mm: f64, to_mm: f64) -> Result<Self, FastFluxError> {
        let specular = config.optics.specular.reflectance;
        if specular > 0.0 {
            return Err(FastFluxError::Specular {
                reflectance: specular,
            });
        }
        if !(from_mm.is_finite() && to_mm.is_finite() && 0.0 < from_mm && from_mm < to_mm) {
            return Err(FastFluxError::Heights { from_mm, to_mm });
        }
        // One table below and two above the range, for the 4-point interpolation.
        let h0 = (from_mm - TABLE_STEP_MM).max(0.5 * from_mm);
        let n = ((to_mm - h0) / TABLE_STEP_MM).ceil() as usize + 3;
        let heights: Vec<f64> = (0..n).map(|k| h0 + TABLE_STEP_MM * k as f64).collect();
        let threads = std::thread::available_parallelism().map_or(1, |t| t.get());
        let mut tables: Vec<Option<HeightTable>> = vec![None; n];
        std::thread::scope(|scope| {
            for (k, chunk) in tables.chunks_mut(n.div_ceil(threads)).enumerate() {
                let heights = &heights;
                scope.spawn(move || {
                    let first = k * n.div_ceil(threads);
                    for (i, t) in chunk.iter_mut().enumerate() {
                        *t = HeightTable::new(config, heights[first + i], CELLS);
                    }
                });
            }
        });
        let top = heights[n - 1];
        let m = ((top - h0) / UNIFORM_STEP_MM).ceil() as usize + 1;
        let poses: Vec<SensorPose> = (0..m)
            .map(|k| SensorPose::at_height(h0 + UNIFORM_STEP_MM * k as f64))
            .collect();
        let uniform = flux_many(config, &poses, &Uniform(1.0));
        Ok(Self {
            h0,
            dh: TABLE_STEP_MM,
            tables,
            uniform,
            uniform_step: UNIFORM_STEP_MM,
        })
    }

    /// The heights (mm) the answers hold for.
    pub fn heights_mm(&self) -> [f64; 2] {
        let n = self.tables.len();
        [self.h0 + self.dh, self.h0 + self.dh * (n - 3) as f64]
    }

    /// The uniform flux at ρ = 1 (W), Catmull-Rom on the reference's fine table.
    pub fn uniform_w(&self, height_mm: f64) -> Option<f64> {
        catmull_rom(&self.uniform, (height_mm - self.h0) / self.uniform_step)
    }

    /// The fraction f of the kernel's mass over the ink for `pose`; `None` outside the
    /// tables' heights.
    pub fn ink_fraction(&self, pose: &SensorPose, ink: &InkOutline) -> Option<f64> {
        let [lo, hi] = self.heights_mm();
        if !(pose.height_mm >= lo && pose.height_mm <= hi) {
            return None;
        }
        let t = (pose.height_mm - self.h0) / self.dh;
        let k = (t.floor() as usize).clamp(1, self.tables.len() - 3);
        let used = &self.tables[k - 1..k + 3];
        // The outline in the package frame, clipped to a box holding every table used.
        let (s, c) = (-pose.baseline_rad).sin_cos();
        let [x, y] = pose.xy_mm;
        let mut bounds = [
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ];
        for b in used.iter().flatten().map(|t| t.bounds) {
            bounds = [
                bounds[0].min(b[0]),
                bounds[1].max(b[1]),
                bounds[2].min(b[2]),
                bounds[3].max(b[3]),
            ];
        }
        let loops: Vec<Vec<[f64; 2]>> = ink
            .loops
            .iter()
            .map(|l| {
                l.iter()
                    .map(|p| {
                        let (dx, dy) = (p[0] - x, p[1] - y);
                        [c * dx - s * dy, s * dx + c * dy]
                    })
                    .collect::<Vec<_>>()
            })
            .map(|l| clip_to_box(&l, bounds))
            .filter(|l| l.len() >= 3)
            .collect();
        let f: Vec<f64> = used
            .iter()
            .map(|t| match t {
                Some(t) if t.mass > 0.0 => t.mass_over(&loops) / t.mass,
                _ => 0.0,
            })
            .collect();
        let local = t - (k - 1) as f64;
        Some(lagrange4(&[f[0], f[1], f[2], f[3]], local))
    }

    /// The flux (W) for `pose` over print of `paper` reflectance with `ink` of its
    /// own; `None` outside the tables' heights.
    pub fn flux_w(
        &self,
        pose: &SensorPose,
        ink: &InkOutline,
        rho_ink: f64,
        rho_paper: f64,
    ) -> Option<f64> {
        let f = self.ink_fraction(pose, ink)?;
        Some(self.uniform_w(pose.height_mm)? * (rho_paper + (rho_ink - rho_paper) * f))
    }
}

/// Sutherland-Hodgman against an axis-aligned box. A concave loop may come back with
/// edges along the box's sides traversed both ways: they cancel in the line integral.
fn clip_to_box(l: &[[f64; 2]], [u0, u1, v0, v1]: [f64; 4]) -> Vec<[f64; 2]> {
    let mut out: Vec<[f64; 2]> = l.to_vec();
    let planes: [(usize, f64, f64); 4] = [(0, u0, 1.0), (0, u1, -1.0), (1, v0, 1.0), (1, v1, -1.0)];
    for (axis, at, sign) in planes {
        if out.is_empty() {
            break;
        }
        let inside = |p: &[f64; 2]| sign * (p[axis] - at) >= 0.0;
        let input = std::mem::take(&mut out);
        for k in 0..input.len() {
            let (a, b) = (input[k], input[(k + 1) % input.len()]);
            let (ia, ib) = (inside(&a), inside(&b));
            if ia {
                out.push(a);
            }
            if ia != ib {
                let t = (at - a[axis]) / (b[axis] - a[axis]);
                let mut p = [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])];
                p[axis] = at;
                out.push(p);
            }
        }
    }
    out
}

/// Lagrange interpolation through 4 points at 0, 1, 2, 3, at `x` (in [1, 2] for use).
fn lagrange4(y: &[f64; 4], x: f64) -> f64 {
    let l0 = -(x - 1.0) * (x - 2.0) * (x - 3.0) / 6.0;
    let l1 = x * (x - 2.0) * (x - 3.0) / 2.0;
    let l2 = -x * (x - 1.0) * (x - 3.0) / 2.0;
    let l3 = x * (x - 1.0) * (x - 2.0) / 6.0;
    y[0] * l0 + y[1] * l1 + y[2] * l2 + y[3] * l3
}

/// Catmull-Rom on samples at 0, 1, …, at `t`; `None` outside [0, len − 1].
fn catmull_rom(y: &[f64], t: f64) -> Option<f64> {
    if !(t >= 0.0 && t <= (y.len() - 1) as f64) {
        return None;
    }
    let i = (t.floor() as usize).min(y.len() - 2);
    let f = t - i as f64;
    let at = |k: isize| y[(i as isize + k).clamp(0, y.len() as isize - 1) as usize];
    let (p0, p1, p2, p3) = (at(-1), at(0), at(1), at(2));
    Some(
        p1 + 0.5
            * f
            * (p2 - p0
                + f * (2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3 + f * (3.0 * (p1 - p2) + p3 - p0))),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{flux, Surface};

    /// A T of ink, as one counter-clockwise loop: the head [130, 140] × [−20, 20] and
    /// the body [60, 130] × [−6, 6] (mm).
    fn t_outline() -> InkOutline {
        InkOutline {
            loops: vec![vec![
                [60.0, -6.0],
                [130.0, -6.0],
                [130.0, -20.0],
                [140.0, -20.0],
                [140.0, 20.0],
                [130.0, 20.0],
                [130.0, 6.0],
                [60.0, 6.0],
            ]],
        }
    }

    struct Print<'a> {
        ink: &'a InkOutline,
        rho_ink: f64,
        rho_paper: f64,
    }

    impl Surface for Print<'_> {
        fn reflectance(&self, xy: [f64; 2]) -> f64 {
            if self.ink.contains(xy) {
                self.rho_ink
            } else {
                self.rho_paper
            }
        }
    }

    #[test]
    fn the_outline_has_the_t_s_area_and_knows_its_inside() {
        let t = t_outline();
        assert!((t.area_mm2() - (10.0 * 40.0 + 70.0 * 12.0)).abs() < 1e-9);
        assert!(t.contains([135.0, 0.0]) && t.contains([100.0, 5.9]));
        assert!(!t.contains([100.0, 6.1]) && !t.contains([141.0, 0.0]));
    }

    /// Against the f64 reference over the same polygon (point-in-polygon reflectance):
    /// at edges, at the head's corners, along and across the baseline, heights 3 to
    /// 14 mm. Within 0.1 % of the peak flux on average and 0.5 % at worst.
    #[test]
    fn the_edge_integrals_match_the_reference_within_the_stated_bound() {
        let config = SensorConfig::default();
        let fast = FastFlux::new(&config, 2.0, 16.0).unwrap();
        let ink = t_outline();
        let print = Print {
            ink: &ink,
            rho_ink: 0.05,
            rho_paper: 0.85,
        };
        let peak = (20..=160)
            .map(|k| fast.uniform_w(0.1 * f64::from(k)).unwrap())
            .fold(0.0, f64::max)
            * 0.85;
        let mut worst: f64 = 0.0;
        let mut sum = 0.0;
        let mut n = 0;
        for (x, y) in [
            (140.0, 0.0),
            (141.5, 0.0),
            (138.5, 3.0),
            (140.0, 20.0),
            (139.0, -19.0),
            (130.0, 6.0),
            (100.0, 6.0),
            (100.0, -7.5),
            (129.0, 12.0),
        ] {
            for h in [3.0, 5.5, 8.0, 10.25, 14.0] {
                for b in [0.0, 0.6, std::f64::consts::FRAC_PI_2, 3.0] {
                    let pose = SensorPose {
                        xy_mm: [x, y],
                        height_mm: h,
                        baseline_rad: b,
                    };
                    let reference = flux(&config, &pose, &print);
                    let got = fast.flux_w(&pose, &ink, 0.05, 0.85).unwrap();
                    let e = (got - reference).abs() / peak;
                    worst = worst.max(e);
                    sum += e;
                    n += 1;
                }
            }
        }
        let mean = sum / f64::from(n);
        assert!(mean <= 1e-3, "mean error {:.4} % of peak", 100.0 * mean);
        assert!(worst <= 5e-3, "worst error {:.4} % of peak", 100.0 * worst);
        eprintln!(
            "fast flux vs reference over {n} poses: mean {:.4} %, worst {:.4} % of peak",
            100.0 * mean,
            100.0 * worst
        );
    }

    #[test]
    fn a_specular_lobe_is_refused_and_named() {
        let mut config = SensorConfig::default();
        config.optics.specular.reflectance = 0.1;
        let e = FastFlux::new(&config, 2.0, 16.0).unwrap_err();
        assert!(e.to_string().contains("specular"), "{e}");
    }

    #[test]
    fn clipping_keeps_a_concave_loop_s_area_inside_the_box() {
        let t = t_outline();
        let clipped = clip_to_box(&t.loops[0], [120.0, 135.0, -10.0, 10.0]);
        let o = InkOutline {
            loops: vec![clipped],
        };
        // Inside the box: the body [120, 130] × [−6, 6] and the head [130, 135] × [−10, 10].
        assert!((o.area_mm2() - (10.0 * 12.0 + 5.0 * 20.0)).abs() < 1e-9);
    }
}
