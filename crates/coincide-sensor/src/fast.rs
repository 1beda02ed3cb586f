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
    /// 1 / du and 1 / dv: the lookups multiply.
    inv_du: f64,
    inv_dv: f64,
    /// Row-major, `cells + 2` rows of `cells + 1` nodes: a zero row, G(u_i, v_j) for the
    /// `cells` rows, a zero row (G beyond the box's rows is zero); G(u_0, ·) = 0.
    g: Vec<f32>,
    /// M: ∬ K over the box (the same discretization as G).
    mass: f64,
    /// The rows' totals R_j = G(u_1, v_j), with a zero row either side: index j + 1.
    rows: Vec<f64>,
    /// C at the same nodes: ∫ R dv from the zero row below the box, R linear between
    /// rows (as `g` interpolates it).
    cumulative: Vec<f64>,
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
        for (r, row) in self.g.chunks_exact(n + 1).skip(1).zip(rows.iter_mut()) {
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
        let mut g = vec![0f32; (cells + 2) * (cells + 1)];
        let mut mass = 0.0;
        // Two-point Gauss in u and v inside each cell: the cone boundaries cut cells.
        let gl = [0.5 - 0.5 / 3f64.sqrt(), 0.5 + 0.5 / 3f64.sqrt()];
        for j in 0..cells {
            let mut run = 0.0;
            let row = &mut g[(j + 1) * (cells + 1)..(j + 2) * (cells + 1)];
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
        let rows: Vec<f64> = g
            .chunks_exact(cells + 1)
            .map(|r| f64::from(r[cells]))
            .collect();
        let mut cumulative = vec![0.0; cells + 2];
        for j in 1..cells + 2 {
            cumulative[j] = cumulative[j - 1] + 0.5 * (rows[j - 1] + rows[j]) * dv;
        }
        Self {
            bounds: [u0, u1, v0, v1],
            cells,
            du,
            dv,
            inv_du: 1.0 / du,
            inv_dv: 1.0 / dv,
            g,
            mass,
            rows,
            cumulative,
        }
    }

    /// C(v) = ∫ R dv up to `v`: the mass right of the box in the rows below v, for an
    /// edge right of the box; exact for R linear between rows.
    fn c(&self, v: f64) -> f64 {
        let n = self.cells;
        // Node index: row j's centre at j + 1, the zero rows at 0 and n + 1.
        let t = ((v - self.bounds[2]) / self.dv + 0.5).clamp(0.0, (n + 1) as f64);
        let k = (t.floor() as usize).min(n);
        let f = t - k as f64;
        let (r0, r1) = (self.rows[k], self.rows[k + 1]);
        self.cumulative[k] + (r0 * f + 0.5 * (r1 - r0) * f * f) * self.dv
    }

    /// G(u, v), bilinear between rows (zero a row beyond the box) and nodes (clamped
    /// in u: G is the whole row's mass beyond the box, zero before it).
    fn g(&self, u: f64, v: f64) -> f64 {
        let [u0, _, v0, _] = self.bounds;
        let n = self.cells;
        // Padded row coordinate: row j's centre at j + 1, the zero rows at 0 and n + 1.
        let t = (v - v0) * self.inv_dv + 0.5;
        if !(t > 0.0 && t < (n + 1) as f64) {
            return 0.0;
        }
        let s = ((u - u0) * self.inv_du).clamp(0.0, n as f64);
        let i = (s as usize).min(n - 1);
        let fs = s - i as f64;
        let j = t as usize;
        let ft = t - j as f64;
        let w = n + 1;
        let (a, b) = (
            &self.g[j * w + i..j * w + i + 2],
            &self.g[(j + 1) * w + i..(j + 1) * w + i + 2],
        );
        let lo = f64::from(a[0]) + (f64::from(a[1]) - f64::from(a[0])) * fs;
        let hi = f64::from(b[0]) + (f64::from(b[1]) - f64::from(b[0])) * fs;
        lo + (hi - lo) * ft
    }

    /// ∮ G dv along the outline's loops (package frame), edge by edge: G extends
    /// beyond the box as the whole row's mass to the right (R(v)) and zero to the left,
    /// and is zero beyond the rows, so an edge outside the box's strip of rows adds
    /// nothing, an edge in the strip right of the box adds C(v_b) − C(v_a), and only
    /// the pieces inside the box need quadrature. No loop is clipped; each edge is cut
    /// at the box's four lines.
    fn mass_over(&self, edges: &[[[f64; 2]; 2]]) -> f64 {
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
        let [u0, u1, _, _] = self.bounds;
        // The strip of rows, with the zero rows half a cell beyond either side.
        let (s0, s1) = (
            self.bounds[2] - 0.5 * self.dv,
            self.bounds[3] + 0.5 * self.dv,
        );
        let piece = 20.0 * self.du.max(self.dv);
        let mut total = 0.0;
        {
            for &[a, b] in edges {
                let dv = b[1] - a[1];
                if dv == 0.0 || a[1].max(b[1]) <= s0 || a[1].min(b[1]) >= s1 {
                    continue;
                }
                if a[0] <= u0 && b[0] <= u0 {
                    continue;
                }
                if a[0] >= u1 && b[0] >= u1 {
                    total += self.c(b[1]) - self.c(a[1]);
                    continue;
                }
                // The parameter range inside the strip, then cut at u0 and u1.
                let du = b[0] - a[0];
                let (mut t0, mut t1) = ((s0 - a[1]) / dv, (s1 - a[1]) / dv);
                if t0 > t1 {
                    std::mem::swap(&mut t0, &mut t1);
                }
                let (t0, t1) = (t0.max(0.0), t1.min(1.0));
                let mut cuts = [t0, t1, t0, t1];
                if du != 0.0 {
                    cuts[2] = ((u0 - a[0]) / du).clamp(t0, t1);
                    cuts[3] = ((u1 - a[0]) / du).clamp(t0, t1);
                }
                cuts.sort_by(f64::total_cmp);
                for w in cuts.windows(2) {
                    let (ta, tb) = (w[0], w[1]);
                    if tb <= ta {
                        continue;
                    }
                    let um = a[0] + 0.5 * (ta + tb) * du;
                    let (va, vb) = (a[1] + ta * dv, a[1] + tb * dv);
                    if um <= u0 {
                        continue;
                    }
                    if um >= u1 {
                        total += self.c(vb) - self.c(va);
                        continue;
                    }
                    let len = (tb - ta) * du.hypot(dv);
                    let pieces = (len / piece).ceil().max(1.0);
                    let mut sum = 0.0;
                    for p in 0..pieces as usize {
                        for (x, wt) in X.iter().zip(W) {
                            let t = ta + (tb - ta) * (p as f64 + x) / pieces;
                            sum += wt * self.g(a[0] + t * du, a[1] + t * dv);
                        }
                    }
                    total += sum / pieces * (vb - va);
                }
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

thread_local! {
    /// A pose's outline edges in the package frame, those that reach the strip.
    static SCRATCH: std::cell::RefCell<Vec<[[f64; 2]; 2]>> =
        const { std::cell::RefCell::new(Vec::new()) };
}

/// The mass left out beyond each side of a table's box, as a fraction of M.
const TRIM: f64 = 2e-5;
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
        // The outline in the package frame, in a buffer kept per thread.
        let (s, c) = (-pose.baseline_rad).sin_cos();
        let [x, y] = pose.xy_mm;
        // Only edges that reach the strip of rows of some table used can add anything.
        let (mut s0, mut s1) = (f64::INFINITY, f64::NEG_INFINITY);
        for t in used.iter().flatten() {
            s0 = s0.min(t.bounds[2] - t.dv);
            s1 = s1.max(t.bounds[3] + t.dv);
        }
        let f = SCRATCH.with(|scratch| {
            let mut edges = scratch.borrow_mut();
            edges.clear();
            let frame = |p: &[f64; 2]| {
                let (dx, dy) = (p[0] - x, p[1] - y);
                [c * dx - s * dy, s * dx + c * dy]
            };
            for l in &ink.loops {
                let Some(last) = l.last() else { continue };
                let mut a = frame(last);
                for p in l {
                    let b = frame(p);
                    if a[1].max(b[1]) > s0 && a[1].min(b[1]) < s1 {
                        edges.push([a, b]);
                    }
                    a = b;
                }
            }
            let mut f = [0.0; 4];
            for (fk, t) in f.iter_mut().zip(used) {
                if let Some(t) = t.as_ref().filter(|t| t.mass > 0.0) {
                    *fk = t.mass_over(&edges) / t.mass;
                }
            }
            f
        });
        let local = t - (k - 1) as f64;
        Some(lagrange4(&f, local))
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
}
