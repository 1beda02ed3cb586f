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
mod ink;
mod layout;
mod table;
#[cfg(test)]
mod tests;
pub use cells::BoxMean;
pub use ink::InkOutline;
pub use layout::{FastFluxLayout, InkBand, InkTile, KernelTable, TablesAt};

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
        ink_reflectance: f64,
        paper_reflectance: f64,
    ) -> Option<f64> {
        let f = self.ink_fraction(pose, ink)?;
        Some(
            self.uniform_w(pose.height_mm)?
                * (paper_reflectance + (ink_reflectance - paper_reflectance) * f),
        )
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
