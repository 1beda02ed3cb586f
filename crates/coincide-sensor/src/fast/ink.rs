//! The ink's outline, and its preparation into tiles of clipped edges.

use std::sync::OnceLock;

use super::{Band, PreparedInk, Tile, Window, MAX_TILES_PER_SIDE, TILE_FRACTION};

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

impl PreparedInk {
    pub(super) fn new(ink: &InkOutline, bands: usize) -> Self {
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
    pub(super) fn band(&self, b: usize, reach: impl FnOnce() -> f64) -> &Band {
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

    pub(super) fn window(&self, xy: [f64; 2]) -> Window<'_> {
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
