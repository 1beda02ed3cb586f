//! Artwork as exact box means: a summed-area table of its grey levels, for the cell
//! method over print that is not two-toned.

use coincide_sensor::BoxMean;

use crate::ArtworkSurface;

/// An [`ArtworkSurface`] with the integral of its grey levels at every texel corner, so
/// that the mean reflectance over any axis-aligned box is exact (the raster is
/// nearest-texel: its integral is bilinear inside each texel).
#[derive(Debug, Clone)]
pub struct SummedArtwork {
    width: usize,
    height: usize,
    top_left_mm: [f64; 2],
    mm_per_px: f64,
    ink: f64,
    paper: f64,
    outside: f64,
    /// `(width + 1) × (height + 1)` prefix sums of grey, row-major from the top-left.
    sums: Vec<u64>,
}

impl SummedArtwork {
    pub fn new(a: &ArtworkSurface) -> Self {
        let r = &a.raster;
        let (w, h) = (r.width as usize, r.height as usize);
        let mut sums = vec![0u64; (w + 1) * (h + 1)];
        for row in 0..h {
            let mut line = 0u64;
            for col in 0..w {
                line += u64::from(r.grey[row * w + col]);
                sums[(row + 1) * (w + 1) + col + 1] = sums[row * (w + 1) + col + 1] + line;
            }
        }
        Self {
            width: w,
            height: h,
            top_left_mm: r.top_left_mm,
            mm_per_px: r.mm_per_px,
            ink: a.ink,
            paper: a.paper,
            outside: a.outside,
            sums,
        }
    }

    /// ∫ grey over texel coordinates [0, c] × [0, r] (c, r clamped to the image).
    fn integral(&self, c: f64, r: f64) -> f64 {
        let c = c.clamp(0.0, self.width as f64);
        let r = r.clamp(0.0, self.height as f64);
        let (i, j) = (
            (c as usize).min(self.width.saturating_sub(1)),
            (r as usize).min(self.height.saturating_sub(1)),
        );
        let (fx, fy) = (c - i as f64, r - j as f64);
        let w = self.width + 1;
        let at = |jj: usize, ii: usize| self.sums[jj * w + ii] as f64;
        at(j, i) * (1.0 - fx) * (1.0 - fy)
            + at(j, i + 1) * fx * (1.0 - fy)
            + at(j + 1, i) * (1.0 - fx) * fy
            + at(j + 1, i + 1) * fx * fy
    }
}

impl BoxMean for SummedArtwork {
    fn box_mean(&self, [x0, x1, y0, y1]: [f64; 4]) -> f64 {
        let area = (x1 - x0) * (y1 - y0);
        if area.is_nan() || area <= 0.0 || self.width == 0 || self.height == 0 {
            return self.outside;
        }
        // Texel coordinates: columns from the left, rows down from the top.
        let p = self.mm_per_px;
        let (c0, c1) = (
            (x0 - self.top_left_mm[0]) / p,
            (x1 - self.top_left_mm[0]) / p,
        );
        let (r0, r1) = (
            (self.top_left_mm[1] - y1) / p,
            (self.top_left_mm[1] - y0) / p,
        );
        let grey = self.integral(c1, r1) - self.integral(c0, r1) - self.integral(c1, r0)
            + self.integral(c0, r0);
        // The part of the box on the image, in texels², and its ink and paper.
        let overlap = (c1.min(self.width as f64) - c0.max(0.0)).max(0.0)
            * (r1.min(self.height as f64) - r0.max(0.0)).max(0.0);
        let inside = overlap * p * p;
        let on_image = if overlap > 0.0 {
            // Mean grey g over the overlap: ρ = ink + (paper − ink)·g/255.
            let g = grey / overlap;
            self.ink + (self.paper - self.ink) * g / 255.0
        } else {
            0.0
        };
        (on_image * inside + self.outside * (area - inside).max(0.0)) / area
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Raster;

    /// Box means against a brute-force average of the nearest-texel reflectance.
    #[test]
    fn box_means_are_the_exact_averages_of_the_texels() {
        let (w, h) = (37u32, 23u32);
        let grey: Vec<u8> = (0..w * h)
            .map(|k| ((k * 97 + k / 7 * 13) % 256) as u8)
            .collect();
        let raster = Raster {
            width: w,
            height: h,
            top_left_mm: [-3.0, 4.0],
            mm_per_px: 0.25,
            grey,
        };
        let art = ArtworkSurface::new(raster, 0.05, 0.85, 0.6).unwrap();
        let summed = SummedArtwork::new(&art);
        use coincide_sensor::Surface;
        for b in [
            [-2.9, -1.37, 0.11, 2.9],
            [-3.5, -2.0, 3.0, 4.6], // across the top-left corner, partly outside
            [5.0, 6.0, -2.0, -1.5], // wholly outside
            [-1.01, -0.99, 1.0, 1.02], // inside one texel
        ] {
            let n = 2000;
            let mut sum = 0.0;
            for i in 0..n {
                for j in 0..n {
                    let x = b[0] + (b[1] - b[0]) * (i as f64 + 0.5) / n as f64;
                    let y = b[2] + (b[3] - b[2]) * (j as f64 + 0.5) / n as f64;
                    sum += art.reflectance([x, y]);
                }
            }
            let brute = sum / (n * n) as f64;
            let got = summed.box_mean(b);
            assert!((got - brute).abs() < 5e-4, "{b:?}: {got} vs {brute}");
        }
    }
}
