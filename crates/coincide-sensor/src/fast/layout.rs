//! The fast flux's tables and prepared ink, read-only, for another evaluator of the
//! same method.

use super::{FastFlux, PreparedInk, Tile, BAND, CELLS};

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
