//! The cell method, for print that is not two-toned (a photograph, a gradient): the
//! kernel's mass per cell taken from the same tables as the edge integrals (a cell's
//! mass is a difference of G along its rows), the reflectance each cell's exact mean
//! over the print (a summed-area table, [`BoxMean`]), the normalized sum interpolated
//! in ln h through four tables like f.
//!
//! A cell is [`CELL_BLOCK`] × [`CELL_BLOCK`] table cells (40 × 40 cells over the box);
//! turned by the baseline's azimuth, it is read as the axis-aligned square of its area
//! around its centre. Error bound (tested against the f64 reference over greyscale
//! print): within 0.1 % of the peak flux typically and 0.5 % anywhere.

use super::{lagrange4, FastFlux, HeightTable};
use crate::SensorPose;

/// A surface whose mean reflectance over an axis-aligned box is known exactly.
pub trait BoxMean: Sync {
    /// The mean reflectance over `[x0, x1] × [y0, y1]` (world, mm).
    fn box_mean(&self, b: [f64; 4]) -> f64;
}

/// Table cells per side of a cell of the cell method.
pub(super) const CELL_BLOCK: usize = 4;

/// One height's cells: their masses and centres in the package frame.
#[derive(Debug, Clone)]
pub(super) struct CellTable {
    /// `(u, v, mass)` of every cell with mass.
    cells: Vec<(f64, f64, f64)>,
    /// Half the side of the square of a cell's area (mm).
    half_mm: f64,
    mass: f64,
}

impl CellTable {
    pub(super) fn new(t: &HeightTable) -> Self {
        let n = t.cells / CELL_BLOCK;
        let w = t.cells + 1;
        let [u0, _, v0, _] = t.bounds;
        let (cu, cv) = (t.du * CELL_BLOCK as f64, t.dv * CELL_BLOCK as f64);
        let mut cells = Vec::with_capacity(n * n);
        let mut mass = 0.0;
        for j in 0..n {
            for i in 0..n {
                // Rows j·B … j·B + B − 1 (padded index + 1), nodes i·B and (i + 1)·B.
                let m: f64 = (0..CELL_BLOCK)
                    .map(|r| {
                        let row = (j * CELL_BLOCK + r + 1) * w;
                        f64::from(t.g[row + (i + 1) * CELL_BLOCK] - t.g[row + i * CELL_BLOCK])
                            * t.dv
                    })
                    .sum();
                if m > 0.0 {
                    let (u, v) = (u0 + cu * (i as f64 + 0.5), v0 + cv * (j as f64 + 0.5));
                    cells.push((u, v, m));
                    mass += m;
                }
            }
        }
        Self {
            cells,
            half_mm: 0.5 * (cu * cv).sqrt(),
            mass,
        }
    }

    /// The kernel-weighted mean reflectance under `pose`.
    fn mean_over(&self, pose: &SensorPose, surface: &dyn BoxMean) -> f64 {
        if self.mass <= 0.0 {
            return 0.0;
        }
        let (s, c) = pose.baseline_rad.sin_cos();
        let [x, y] = pose.xy_mm;
        let h = self.half_mm;
        let sum: f64 = self
            .cells
            .iter()
            .map(|&(u, v, m)| {
                let (cx, cy) = (x + c * u - s * v, y + s * u + c * v);
                m * surface.box_mean([cx - h, cx + h, cy - h, cy + h])
            })
            .sum();
        sum / self.mass
    }
}

impl FastFlux {
    /// The flux (W) for `pose` over print whose box means `surface` gives, by the cell
    /// method; `None` outside the tables' heights.
    pub fn flux_over_cells(&self, pose: &SensorPose, surface: &dyn BoxMean) -> Option<f64> {
        let (k, local) = self.tables_at(pose.height_mm)?;
        let mut means = [0.0; 4];
        for (m, kk) in means.iter_mut().zip(k - 1..k + 3) {
            if let Some(cells) = self.cell_table(kk) {
                *m = cells.mean_over(pose, surface);
            }
        }
        Some(self.uniform_w(pose.height_mm)? * lagrange4(&means, local))
    }
}
