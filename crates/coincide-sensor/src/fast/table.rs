//! G's table at one height, and the mass over the ink's edges it gives.

use super::{HeightTable, COARSE_CELLS, TRIM};
use crate::integrate::Kernel;
use crate::{SensorConfig, SensorPose};

impl HeightTable {
    pub(super) fn new(config: &SensorConfig, height_mm: f64, cells: usize) -> Option<Self> {
        let pose = SensorPose::at_height(height_mm);
        let kernel = Kernel::new(config, &pose);
        let full = kernel.footprint_box()?;
        // The emitter's cutoff box holds a wide rim where the cos^m lobe has fallen to
        // almost nothing: trim it to where all but TRIM of the mass lies on each side,
        // and tabulate that box (fewer outline edges per pose, finer cells).
        let coarse = Self::tabulate(&kernel, full, COARSE_CELLS);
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
    #[inline]
    fn g(&self, u: f64, v: f64) -> f64 {
        let [u0, _, v0, _] = self.bounds;
        let n = self.cells;
        // Padded row coordinate: row j's centre at j + 1, the zero rows at 0 and n + 1.
        let t = (v - v0) * self.inv_dv + 0.5;
        if !(t > 0.0 && t < (n + 1) as f64) {
            return 0.0;
        }
        let s = ((u - u0) * self.inv_du).clamp(0.0, n as f64 - 1e-9);
        let (i, j) = (s as usize, t as usize);
        let (fs, ft) = (s - i as f64, t - j as f64);
        let w = n + 1;
        let at = j * w + i;
        // In range: i < n, j ≤ n, so at + w + 1 ≤ (n + 1)(n + 1) + n < g.len().
        let q = &self.g[at..at + w + 2];
        let (a0, a1, b0, b1) = (
            f64::from(q[0]),
            f64::from(q[1]),
            f64::from(q[w]),
            f64::from(q[w + 1]),
        );
        let lo = a0 + (a1 - a0) * fs;
        let hi = b0 + (b1 - b0) * fs;
        lo + (hi - lo) * ft
    }

    /// ∮ G dv along `edges` (package frame), edge by edge: G extends beyond the box as
    /// the whole row's mass to the right (R(v)) and zero to the left, and is zero
    /// beyond the rows, so an edge outside the box's strip of rows adds nothing, an edge
    /// in the strip right of the box adds C(v_b) − C(v_a), and only the pieces inside
    /// the box need quadrature (`rule`: Gauss-Legendre nodes and weights on [0, 1]).
    /// No loop is clipped; each edge is cut at the box's four lines.
    pub(super) fn mass_over(&self, edges: &[[[f64; 2]; 2]], rule: &[(f64, f64)]) -> f64 {
        let [u0, u1, _, _] = self.bounds;
        // The strip of rows, with the zero rows half a cell beyond either side.
        let (s0, s1) = (
            self.bounds[2] - 0.5 * self.dv,
            self.bounds[3] + 0.5 * self.dv,
        );
        let mut total = 0.0;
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
            let (mut ca, mut cb) = (t0, t1);
            if du != 0.0 {
                ca = ((u0 - a[0]) / du).clamp(t0, t1);
                cb = ((u1 - a[0]) / du).clamp(t0, t1);
                if ca > cb {
                    std::mem::swap(&mut ca, &mut cb);
                }
            }
            // [t0, ca] and [cb, t1] lie beyond the box's sides; [ca, cb] inside.
            for (ta, tb) in [(t0, ca), (cb, t1)] {
                if tb > ta && a[0] + 0.5 * (ta + tb) * du >= u1 {
                    total += self.c(a[1] + tb * dv) - self.c(a[1] + ta * dv);
                }
            }
            if cb > ca {
                let mut sum = 0.0;
                for &(x, w) in rule {
                    let t = ca + (cb - ca) * x;
                    sum += w * self.g(a[0] + t * du, a[1] + t * dv);
                }
                total += sum * (cb - ca) * dv;
            }
        }
        total
    }
}
