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
use std::sync::OnceLock;

mod cells;
pub use cells::BoxMean;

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
    fn mass_over(&self, edges: &[[[f64; 2]; 2]], rule: &[(f64, f64)]) -> f64 {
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

/// An outline made ready for [`FastFlux`]: per band of table heights, the world cut
/// into square tiles and, for each tile, the ink clipped to a window around it that
/// holds every table's box of the band from any face centre in the tile, at any
/// azimuth. A pose then sees a tile's few edges instead of the whole outline, and a
/// window without an edge answers f = 0 or 1 at once. Clipping keeps the integral
/// exact: the kernel is zero beyond the boxes, and a clipped loop's edges along the
/// window's sides lie beyond them.
#[derive(Debug)]
pub struct PreparedInk {
    outline: InkOutline,
    /// The outline's bounds (mm): lower-left and upper-right corners.
    lo: [f64; 2],
    hi: [f64; 2],
    /// Made at the first pose that needs each.
    bands: Vec<OnceLock<Band>>,
}

#[derive(Debug, Clone)]
struct Band {
    /// World `[x, y]` of tile (0, 0)'s lower-left corner (mm).
    origin: [f64; 2],
    /// 1 / the tile's side (mm⁻¹).
    inv_tile: f64,
    cols: usize,
    rows: usize,
    tiles: Vec<Tile>,
    edges: Vec<[[f64; 2]; 2]>,
}

#[derive(Debug, Clone, Copy)]
enum Tile {
    Paper,
    Ink,
    /// `edges[start..end]`.
    Edges(u32, u32),
}

enum Window<'a> {
    Paper,
    Ink,
    Edges(&'a [[[f64; 2]; 2]]),
}

/// Tiles along the longer side of a band at most.
const MAX_TILES_PER_SIDE: usize = 1024;
/// A tile's side as a fraction of its band's reach (smaller tiles: fewer edges per
/// window, more windows).
const TILE_FRACTION: f64 = 0.25;

impl PreparedInk {
    fn new(ink: &InkOutline, bands: usize) -> Self {
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for p in ink.loops.iter().flatten() {
            for k in 0..2 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        Self {
            outline: ink.clone(),
            lo,
            hi,
            bands: (0..bands).map(|_| OnceLock::new()).collect(),
        }
    }

    /// Band `b`, made with `reach` (mm) the first time it is asked for.
    fn band(&self, b: usize, reach: impl FnOnce() -> f64) -> &Band {
        self.bands[b].get_or_init(|| Band::new(&self.outline, self.lo, self.hi, reach()))
    }
}

impl Band {
    fn new(ink: &InkOutline, lo: [f64; 2], hi: [f64; 2], reach: f64) -> Self {
        // Tiles a fraction of the reach, but never more than MAX_TILES_PER_SIDE across
        // the outline (artwork metres wide at a coarse resolution stays bounded).
        let extent = (hi[0] - lo[0]).max(hi[1] - lo[1]) + 2.0 * reach;
        let tile_mm = (reach * TILE_FRACTION)
            .max(0.05)
            .max(extent / MAX_TILES_PER_SIDE as f64);
        if !(lo[0] <= hi[0] && lo[1] <= hi[1]) || reach <= 0.0 {
            return Self {
                origin: [0.0; 2],
                inv_tile: 1.0 / tile_mm,
                cols: 0,
                rows: 0,
                tiles: Vec::new(),
                edges: Vec::new(),
            };
        }
        // Beyond the outline's bounds by more than the reach, every window is paper.
        let origin = [lo[0] - reach - tile_mm, lo[1] - reach - tile_mm];
        let cols = ((hi[0] + reach + tile_mm - origin[0]) / tile_mm).ceil() as usize;
        let rows = ((hi[1] + reach + tile_mm - origin[1]) / tile_mm).ceil() as usize;
        let mut tiles = Vec::with_capacity(cols * rows);
        let mut edges = Vec::new();
        let mut clipped = Vec::new();
        for r in 0..rows {
            for c in 0..cols {
                let x0 = origin[0] + tile_mm * c as f64 - reach;
                let y0 = origin[1] + tile_mm * r as f64 - reach;
                let window = [
                    x0,
                    x0 + tile_mm + 2.0 * reach,
                    y0,
                    y0 + tile_mm + 2.0 * reach,
                ];
                let start = edges.len();
                let mut inner = false;
                let mut area = 0.0;
                for l in &ink.loops {
                    clip_to_box(l, window, &mut clipped);
                    let n = clipped.len();
                    for k in 0..n {
                        let (a, b): ([f64; 2], [f64; 2]) = (clipped[k], clipped[(k + 1) % n]);
                        if a == b {
                            continue;
                        }
                        area += 0.5 * (a[0] * b[1] - b[0] * a[1]);
                        inner |= !on_same_side(a, b, window);
                        edges.push([a, b]);
                    }
                }
                tiles.push(if inner {
                    Tile::Edges(start as u32, edges.len() as u32)
                } else {
                    edges.truncate(start);
                    let full = (window[1] - window[0]) * (window[3] - window[2]);
                    if area > 0.5 * full {
                        Tile::Ink
                    } else {
                        Tile::Paper
                    }
                });
            }
        }
        Self {
            origin,
            inv_tile: 1.0 / tile_mm,
            cols,
            rows,
            tiles,
            edges,
        }
    }

    fn window(&self, xy: [f64; 2]) -> Window<'_> {
        let c = ((xy[0] - self.origin[0]) * self.inv_tile).floor();
        let r = ((xy[1] - self.origin[1]) * self.inv_tile).floor();
        if !(c >= 0.0 && r >= 0.0 && c < self.cols as f64 && r < self.rows as f64) {
            return Window::Paper;
        }
        match self.tiles[r as usize * self.cols + c as usize] {
            Tile::Paper => Window::Paper,
            Tile::Ink => Window::Ink,
            Tile::Edges(a, b) => Window::Edges(&self.edges[a as usize..b as usize]),
        }
    }
}

/// Whether segment a–b lies along one side of `[x0, x1, y0, y1]` (as clipping puts it).
fn on_same_side(a: [f64; 2], b: [f64; 2], [x0, x1, y0, y1]: [f64; 4]) -> bool {
    (a[0] == x0 && b[0] == x0)
        || (a[0] == x1 && b[0] == x1)
        || (a[1] == y0 && b[1] == y0)
        || (a[1] == y1 && b[1] == y1)
}

/// Sutherland-Hodgman: `poly` clipped to the box `[x0, x1, y0, y1]` into `out` (a
/// concave loop may come out with edges doubled back along the box's sides; their
/// integrals cancel).
fn clip_to_box(poly: &[[f64; 2]], [x0, x1, y0, y1]: [f64; 4], out: &mut Vec<[f64; 2]>) {
    out.clear();
    out.extend_from_slice(poly);
    let mut next = Vec::with_capacity(poly.len() + 8);
    // Each side: (axis, bound, keep where coordinate >= bound if true).
    for (axis, bound, above) in [(0, x0, true), (0, x1, false), (1, y0, true), (1, y1, false)] {
        next.clear();
        let inside = |p: &[f64; 2]| {
            if above {
                p[axis] >= bound
            } else {
                p[axis] <= bound
            }
        };
        let n = out.len();
        for k in 0..n {
            let (a, b) = (out[(k + n - 1) % n], out[k]);
            let (ia, ib) = (inside(&a), inside(&b));
            if ia != ib {
                let t = (bound - a[axis]) / (b[axis] - a[axis]);
                let mut p = [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])];
                p[axis] = bound;
                next.push(p);
            }
            if ib {
                next.push(b);
            }
        }
        std::mem::swap(out, &mut next);
        if out.is_empty() {
            return;
        }
    }
}

/// The fast flux for one sensor configuration: kernel tables at heights
/// `h0, h0·q, h0·q², …` (q = [`TABLE_RATIO`]) and the uniform flux at a fine step.
pub struct FastFlux {
    config: SensorConfig,
    h0: f64,
    /// ln q.
    log_ratio: f64,
    /// Each made the first time a pose needs it (a band's at once, on all cores).
    tables: Vec<OnceLock<Option<HeightTable>>>,
    /// The cell method's cells per table, made the first time they are asked for.
    cell_tables: Vec<OnceLock<Option<cells::CellTable>>>,
    /// The reference's uniform flux at ρ = 1 at heights h0·r^k (r = [`UNIFORM_RATIO`]).
    uniform: Vec<f64>,
    /// ln r.
    uniform_log_ratio: f64,
    /// Per band of tables (see [`BAND`]): the farthest any used table's box reaches from
    /// the face centre (mm), whatever the baseline's azimuth; made with the band.
    reach_mm: Vec<OnceLock<f64>>,
    /// Gauss-Legendre nodes and weights on [0, 1] for an edge's piece inside a box.
    rule: Vec<(f64, f64)>,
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
    /// A pose's window edges in the package frame, those that reach the strip.
    static SCRATCH: std::cell::RefCell<Vec<[[f64; 2]; 2]>> =
        const { std::cell::RefCell::new(Vec::new()) };
}

/// The mass left out beyond each side of a table's box, as a fraction of M.
const TRIM: f64 = 2e-5;
/// Cells per side of a height's table, and of the first pass that finds its box.
const CELLS: usize = 160;
const COARSE_CELLS: usize = 64;
/// The kernel tables' heights grow by this ratio (h/16 apart: 0.5 mm at 8 mm).
const TABLE_RATIO: f64 = 1.0 + 1.0 / 16.0;
/// Gauss-Legendre nodes along an edge's piece inside a table's box (G has kinks where
/// the cones' rims cross the piece: fewer nodes on shorter pieces cost accuracy).
const EDGE_NODES: usize = 12;
/// Tables per band of the prepared ink (each band's windows reach that far).
const BAND: usize = 8;
/// The uniform-flux table's heights grow by this ratio (h/32 apart).
const UNIFORM_RATIO: f64 = 1.0 + 1.0 / 32.0;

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
        // One table below and two above the range, for the 4-point interpolation in ln h.
        let log_ratio = TABLE_RATIO.ln();
        let h0 = from_mm / TABLE_RATIO;
        let n = ((to_mm / h0).ln() / log_ratio).ceil() as usize + 3;
        // The uniform flux from the reference, Catmull-Rom in ln h.
        let uniform_log_ratio = UNIFORM_RATIO.ln();
        let top = h0 * TABLE_RATIO.powi(n as i32);
        let m = ((top / h0).ln() / uniform_log_ratio).ceil() as usize + 1;
        let poses: Vec<SensorPose> = (0..m)
            .map(|k| SensorPose::at_height(h0 * UNIFORM_RATIO.powi(k as i32)))
            .collect();
        let uniform = flux_many(config, &poses, &Uniform(1.0));
        let rule = crate::integrate::gauss_legendre(EDGE_NODES)
            .into_iter()
            .map(|(x, w)| (0.5 * (x + 1.0), 0.5 * w))
            .collect();
        Ok(Self {
            config: config.clone(),
            h0,
            log_ratio,
            tables: (0..n).map(|_| OnceLock::new()).collect(),
            cell_tables: (0..n).map(|_| OnceLock::new()).collect(),
            uniform,
            uniform_log_ratio,
            reach_mm: (0..n.div_ceil(BAND)).map(|_| OnceLock::new()).collect(),
            rule,
        })
    }

    /// The heights (mm) the answers hold for.
    pub fn heights_mm(&self) -> [f64; 2] {
        let n = self.tables.len();
        [
            self.h0 * TABLE_RATIO,
            self.h0 * TABLE_RATIO.powi(n as i32 - 3),
        ]
    }

    /// The uniform flux at ρ = 1 (W), Catmull-Rom in ln h on the reference's table.
    pub fn uniform_w(&self, height_mm: f64) -> Option<f64> {
        if height_mm.is_nan() || height_mm <= 0.0 {
            return None;
        }
        catmull_rom(
            &self.uniform,
            (height_mm / self.h0).ln() / self.uniform_log_ratio,
        )
    }

    /// The outline made ready for poses: see [`PreparedInk`].
    pub fn prepare(&self, ink: &InkOutline) -> PreparedInk {
        PreparedInk::new(ink, self.reach_mm.len())
    }

    /// Table k, made the first time it is asked for.
    fn table(&self, k: usize) -> Option<&HeightTable> {
        self.tables[k]
            .get_or_init(|| {
                let h = self.h0 * TABLE_RATIO.powi(k as i32);
                HeightTable::new(&self.config, h, CELLS)
            })
            .as_ref()
    }

    /// Table k's cells for the cell method.
    fn cell_table(&self, k: usize) -> Option<&cells::CellTable> {
        self.cell_tables[k]
            .get_or_init(|| self.table(k).map(cells::CellTable::new))
            .as_ref()
    }

    /// Band b's reach (mm); the first time, its tables are made on all cores.
    fn reach(&self, b: usize) -> f64 {
        *self.reach_mm[b].get_or_init(|| {
            let ks: Vec<usize> = (b * BAND..((b + 1) * BAND + 3).min(self.tables.len())).collect();
            let threads = std::thread::available_parallelism().map_or(1, |t| t.get());
            std::thread::scope(|scope| {
                for part in ks.chunks(ks.len().div_ceil(threads)) {
                    scope.spawn(move || {
                        for &k in part {
                            self.table(k);
                        }
                    });
                }
            });
            ks.iter()
                .filter_map(|&k| self.table(k))
                .map(|t| {
                    let [u0, u1, v0, v1] = t.bounds;
                    (u0.abs().max(u1.abs()) + t.du).hypot(v0.abs().max(v1.abs()) + t.dv)
                })
                .fold(0.0, f64::max)
        })
    }

    /// The fraction f of the kernel's mass over the ink for `pose`; `None` outside the
    /// tables' heights.
    pub fn ink_fraction(&self, pose: &SensorPose, ink: &PreparedInk) -> Option<f64> {
        let (k, local) = self.tables_at(pose.height_mm)?;
        let b = (k - 1) / BAND;
        match ink.band(b, || self.reach(b)).window(pose.xy_mm) {
            Window::Paper => Some(0.0),
            Window::Ink => Some(1.0),
            Window::Edges(edges) => Some(self.fraction(pose, k, local, edges.iter().copied())),
        }
    }

    /// f over an outline not prepared (every edge of every loop seen by every pose: for
    /// a few large polygons, such as the half-plane of an edge).
    pub fn ink_fraction_of(&self, pose: &SensorPose, ink: &InkOutline) -> Option<f64> {
        let (k, local) = self.tables_at(pose.height_mm)?;
        let edges = ink.loops.iter().flat_map(|l| {
            let last = l.last().copied();
            last.into_iter()
                .chain(l.iter().copied())
                .zip(l.iter().copied())
                .map(|(a, b)| [a, b])
        });
        Some(self.fraction(pose, k, local, edges))
    }

    /// The first of the four tables around `height_mm` less one (k − 1 is the first), and
    /// the interpolation's abscissa among them.
    fn tables_at(&self, height_mm: f64) -> Option<(usize, f64)> {
        let [lo, hi] = self.heights_mm();
        if !(height_mm >= lo && height_mm <= hi) {
            return None;
        }
        let t = (height_mm / self.h0).ln() / self.log_ratio;
        let k = (t.floor() as usize).clamp(1, self.tables.len() - 3);
        // The band's tables, made on all cores the first time.
        self.reach((k - 1) / BAND);
        Some((k, t - (k - 1) as f64))
    }

    /// f from world-frame `edges` at tables k − 1 … k + 2, interpolated at `local`.
    fn fraction(
        &self,
        pose: &SensorPose,
        k: usize,
        local: f64,
        edges: impl Iterator<Item = [[f64; 2]; 2]>,
    ) -> f64 {
        let used = [
            self.table(k - 1),
            self.table(k),
            self.table(k + 1),
            self.table(k + 2),
        ];
        // The edges in the package frame, those that reach the strip of rows of some
        // table used (the rest add nothing), in a buffer kept per thread.
        let (s, c) = (-pose.baseline_rad).sin_cos();
        let [x, y] = pose.xy_mm;
        let (mut s0, mut s1) = (f64::INFINITY, f64::NEG_INFINITY);
        for t in used.iter().flatten() {
            s0 = s0.min(t.bounds[2] - t.dv);
            s1 = s1.max(t.bounds[3] + t.dv);
        }
        let f = SCRATCH.with(|scratch| {
            let mut frame_edges = scratch.borrow_mut();
            frame_edges.clear();
            let frame = |p: [f64; 2]| {
                let (dx, dy) = (p[0] - x, p[1] - y);
                [c * dx - s * dy, s * dx + c * dy]
            };
            for [a, b] in edges {
                let (a, b) = (frame(a), frame(b));
                if a[1].max(b[1]) > s0 && a[1].min(b[1]) < s1 {
                    frame_edges.push([a, b]);
                }
            }
            let mut f = [0.0; 4];
            for (fk, t) in f.iter_mut().zip(used) {
                if let Some(t) = t.filter(|t| t.mass > 0.0) {
                    *fk = t.mass_over(&frame_edges, &self.rule) / t.mass;
                }
            }
            f
        });
        lagrange4(&f, local)
    }

    /// The flux (W) for `pose` over print of `paper` reflectance with `ink` of its
    /// own; `None` outside the tables' heights.
    pub fn flux_w(
        &self,
        pose: &SensorPose,
        ink: &PreparedInk,
        rho_ink: f64,
        rho_paper: f64,
    ) -> Option<f64> {
        let f = self.ink_fraction(pose, ink)?;
        Some(self.uniform_w(pose.height_mm)? * (rho_paper + (rho_ink - rho_paper) * f))
    }
}

/// What another evaluator of the same method (the GPU's edge-integral shader) needs to
/// know of a [`FastFlux`], read-only: where its tables stand in height, its uniform-flux
/// table and its quadrature rule. The tables themselves come per band
/// ([`FastFlux::band_tables`]), built the first time they are asked for.
#[derive(Debug, Clone, Copy)]
pub struct FastFluxLayout<'a> {
    /// Table k is at height `h0 · q^k` (mm); `log_ratio` = ln q.
    pub h0: f64,
    pub log_ratio: f64,
    /// How many tables (indices 0 ‥ tables − 1).
    pub tables: usize,
    /// Tables per band: a pose whose first table is k − 1 reads band (k − 1) / `band`,
    /// which holds tables `band · b` ‥ `band · (b + 1) + 2`.
    pub band: usize,
    /// Bands (the prepared ink's too).
    pub bands: usize,
    /// Cells per side of every table.
    pub cells: usize,
    /// The uniform flux at ρ = 1 (W) at heights `h0 · r^i`, `uniform_log_ratio` = ln r,
    /// Catmull-Rom in ln h (ends clamped).
    pub uniform: &'a [f64],
    pub uniform_log_ratio: f64,
    /// Gauss-Legendre nodes and weights on [0, 1] for an edge's piece inside a box.
    pub rule: &'a [(f64, f64)],
}

/// One height's table, read-only (see the module's description; G is bilinear between
/// rows at cell-centre v, with a zero row either side, and nodes at cell edges in u).
#[derive(Debug, Clone, Copy)]
pub struct KernelTable<'a> {
    /// Its index k (height `h0 · q^k`).
    pub index: usize,
    /// `[u0, u1, v0, v1]` (package frame, mm): the trimmed footprint box.
    pub bounds: [f64; 4],
    pub cells: usize,
    pub du: f64,
    pub dv: f64,
    /// M: ∬ K over the box.
    pub mass: f64,
    /// `cells + 2` rows of `cells + 1` nodes, row-major: a zero row, the `cells` rows, a
    /// zero row; G(u0, ·) = 0.
    pub g: &'a [f32],
    /// The rows' totals R_j, a zero row either side (`cells + 2`).
    pub rows: &'a [f64],
    /// C(v) at the same nodes (`cells + 2`).
    pub cumulative: &'a [f64],
}

/// Where a height falls among the tables: the interpolation reads tables
/// `first` ‥ `first + 3` at abscissa `local` (in [1, 2] inside the range), from band `band`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TablesAt {
    pub first: usize,
    pub local: f64,
    pub band: usize,
}

/// One band of a [`PreparedInk`], read-only: the world cut in `cols × rows` square tiles
/// of side `tile_mm` from `origin` (tile (c, r) at index `r · cols + c`; beyond them all
/// is paper), each tile paper, ink, or a range of `edges` (world mm, ink on the left).
#[derive(Debug, Clone)]
pub struct InkBand<'a> {
    pub origin: [f64; 2],
    pub tile_mm: f64,
    pub cols: usize,
    pub rows: usize,
    pub tiles: Vec<InkTile>,
    pub edges: &'a [[[f64; 2]; 2]],
    /// The farthest any of the band's table boxes reaches from the face centre (mm).
    pub reach_mm: f64,
}

/// A tile of an [`InkBand`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InkTile {
    Paper,
    Ink,
    /// `edges[start..end]`.
    Edges {
        start: u32,
        end: u32,
    },
}

impl FastFlux {
    /// The layout of the tables, for another evaluator of the method.
    pub fn layout(&self) -> FastFluxLayout<'_> {
        FastFluxLayout {
            h0: self.h0,
            log_ratio: self.log_ratio,
            tables: self.tables.len(),
            band: BAND,
            bands: self.reach_mm.len(),
            cells: CELLS,
            uniform: &self.uniform,
            uniform_log_ratio: self.uniform_log_ratio,
            rule: &self.rule,
        }
    }

    /// The tables a pose at `height_mm` reads, as [`FastFlux::ink_fraction`] picks them;
    /// `None` outside the tables' heights. Builds the band's tables the first time.
    pub fn tables_at_height(&self, height_mm: f64) -> Option<TablesAt> {
        let (k, local) = self.tables_at(height_mm)?;
        Some(TablesAt {
            first: k - 1,
            local,
            band: (k - 1) / BAND,
        })
    }

    /// Band `b`'s tables (those that exist: a height without a footprint has none) and
    /// its reach (mm), built on all cores the first time.
    pub fn band_tables(&self, b: usize) -> (Vec<KernelTable<'_>>, f64) {
        let reach = self.reach(b);
        let ks = b * BAND..((b + 1) * BAND + 3).min(self.tables.len());
        let tables = ks
            .filter_map(|k| {
                self.table(k).map(|t| KernelTable {
                    index: k,
                    bounds: t.bounds,
                    cells: t.cells,
                    du: t.du,
                    dv: t.dv,
                    mass: t.mass,
                    g: &t.g,
                    rows: &t.rows,
                    cumulative: &t.cumulative,
                })
            })
            .collect();
        (tables, reach)
    }

    /// Band `b` of `ink` (prepared by these tables), made the first time.
    pub fn ink_band<'a>(&self, ink: &'a PreparedInk, b: usize) -> InkBand<'a> {
        let reach_mm = self.reach(b);
        let band = ink.band(b, || reach_mm);
        InkBand {
            origin: band.origin,
            tile_mm: 1.0 / band.inv_tile,
            cols: band.cols,
            rows: band.rows,
            tiles: band
                .tiles
                .iter()
                .map(|t| match *t {
                    Tile::Paper => InkTile::Paper,
                    Tile::Ink => InkTile::Ink,
                    Tile::Edges(start, end) => InkTile::Edges { start, end },
                })
                .collect(),
            edges: &band.edges,
            reach_mm,
        }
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
    /// 37 mm. Within 0.1 % of the peak flux on average and 0.5 % at worst; the prepared
    /// outline (tiles of clipped windows) gives the unprepared one's answer.
    #[test]
    fn the_edge_integrals_match_the_reference_within_the_stated_bound() {
        let config = SensorConfig::default();
        let fast = FastFlux::new(&config, 2.0, 40.0).unwrap();
        let ink = t_outline();
        let prepared = fast.prepare(&ink);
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
            for h in [3.0, 5.5, 8.0, 10.25, 14.0, 22.0, 37.0] {
                for b in [0.0, 0.6, std::f64::consts::FRAC_PI_2, 3.0] {
                    let pose = SensorPose {
                        xy_mm: [x, y],
                        height_mm: h,
                        baseline_rad: b,
                    };
                    let reference = flux(&config, &pose, &print);
                    let got = fast.flux_w(&pose, &prepared, 0.05, 0.85).unwrap();
                    let f = fast.ink_fraction(&pose, &prepared).unwrap();
                    let direct = fast.ink_fraction_of(&pose, &ink).unwrap();
                    assert!((f - direct).abs() < 1e-9, "{pose:?}: {f} vs {direct}");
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

    /// Artwork 50 m across (a coarse scan of a floor) keeps its tiles bounded, and the
    /// prepared outline still gives the unprepared one's answer.
    #[test]
    fn a_huge_outline_is_cut_into_a_bounded_number_of_tiles() {
        let config = SensorConfig::default();
        let fast = FastFlux::new(&config, 4.0, 12.0).unwrap();
        let ink = InkOutline {
            loops: vec![vec![
                [0.0, 0.0],
                [50_000.0, 0.0],
                [50_000.0, 50_000.0],
                [0.0, 50_000.0],
            ]],
        };
        let prepared = fast.prepare(&ink);
        let pose = SensorPose {
            xy_mm: [20_000.5, 0.7],
            height_mm: 8.0,
            baseline_rad: 0.4,
        };
        let f = fast.ink_fraction(&pose, &prepared).unwrap();
        let direct = fast.ink_fraction_of(&pose, &ink).unwrap();
        assert!(
            (f - direct).abs() < 1e-9 && f > 0.05 && f < 0.95,
            "{f} vs {direct}"
        );
        for b in prepared.bands.iter().filter_map(|b| b.get()) {
            assert!(b.cols <= MAX_TILES_PER_SIDE + 2 && b.rows <= MAX_TILES_PER_SIDE + 2);
        }
    }

    /// The uniform flux (every all-paper pose's answer) against the reference itself.
    #[test]
    fn the_uniform_flux_interpolates_the_reference_within_2e_5_of_the_peak() {
        let config = SensorConfig::default();
        let fast = FastFlux::new(&config, 1.0, 64.0).unwrap();
        let at = |h: f64| flux(&config, &SensorPose::at_height(h), &Uniform(1.0));
        let peak = (10..=160)
            .map(|k| at(0.1 * f64::from(k)))
            .fold(0.0, f64::max);
        for h in [1.05, 2.13, 4.4761, 7.99, 8.0, 8.37, 15.05, 33.3, 60.1] {
            let got = fast.uniform_w(h).unwrap();
            assert!(
                (got - at(h)).abs() < 2e-5 * peak,
                "{h} mm: {got} vs {}",
                at(h)
            );
        }
        assert!(fast.uniform_w(0.5).is_none() && fast.uniform_w(200.0).is_none());
    }

    #[test]
    fn a_specular_lobe_is_refused_and_named() {
        let mut config = SensorConfig::default();
        config.optics.specular.reflectance = 0.1;
        let e = FastFlux::new(&config, 2.0, 16.0).unwrap_err();
        assert!(e.to_string().contains("specular"), "{e}");
    }
}
