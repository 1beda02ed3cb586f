//! Two-toned artwork as polygons: marching squares on the raster's grey levels at the
//! ink/paper threshold, the crossings placed by linear interpolation between texel
//! centres (sub-texel: an antialiased edge's grey is its coverage, so the iso-line at
//! half coverage is the edge), the segments linked into closed loops counter-clockwise
//! around ink, and the loops thinned where they run straight.

use std::collections::BTreeMap;

use coincide_sensor::InkOutline;

use crate::Raster;

/// The grey level between ink (0) and paper (255): texels below it are ink.
pub const INK_THRESHOLD: f64 = 127.5;

/// How far a thinned loop may stray from the iso-line (mm): an eighth of a texel at 600
/// dpi. At 10 µm the T's outline has 132 vertices instead of 377 and the flux's worst
/// error over the tests' poses triples (0.035 % to 0.10 % of peak).
pub const SIMPLIFY_TOLERANCE_MM: f64 = 0.005;

/// A crossing's key: the grid edge it lies on (0: horizontal, from texel (i, j) to
/// (i + 1, j); 1: vertical, from (i, j) to (i, j + 1)), in the padded grid.
type Key = (u8, i64, i64);

impl Raster {
    /// The ink of this raster as closed loops in world coordinates (mm), outside the
    /// image counted as paper; see the module's description.
    pub fn ink_outline(&self) -> InkOutline {
        let (w, h) = (i64::from(self.width), i64::from(self.height));
        // Grey at padded texel (i, j): paper outside the image.
        let grey = |i: i64, j: i64| -> f64 {
            if i < 0 || j < 0 || i >= w || j >= h {
                255.0
            } else {
                f64::from(self.grey[(j * w + i) as usize])
            }
        };
        let ink = |g: f64| g < INK_THRESHOLD;
        // Working frame: X = column, Y = −row (right-handed, like the world's).
        let point = |k: Key| -> [f64; 2] {
            let (kind, i, j) = k;
            let (i2, j2) = if kind == 0 { (i + 1, j) } else { (i, j + 1) };
            let t = crossing(grey(i, j), grey(i2, j2));
            let (x, y) = (
                i as f64 + t * (i2 - i) as f64,
                -(j as f64 + t * (j2 - j) as f64),
            );
            [
                self.top_left_mm[0] + (x + 0.5) * self.mm_per_px,
                self.top_left_mm[1] + (y - 0.5) * self.mm_per_px,
            ]
        };
        // Segments from a start crossing to an end crossing, ink on their left.
        // Ordered, so that the loops (and their thinning) are the same on every run.
        let mut next: BTreeMap<Key, Key> = BTreeMap::new();
        for j in -1..h {
            for i in -1..w {
                // The cell between texel centres (i, j), (i+1, j), (i+1, j+1), (i, j+1);
                // its sides counter-clockwise in the working frame (Y = −row): bottom
                // (row j + 1) left to right, right side up, top right to left, left side
                // down.
                let corners = [(i, j + 1), (i + 1, j + 1), (i + 1, j), (i, j)];
                let g: Vec<f64> = corners.iter().map(|&(a, b)| grey(a, b)).collect();
                if g.iter().all(|&v| ink(v)) || g.iter().all(|&v| !ink(v)) {
                    continue;
                }
                let edge_key = |k: usize| -> Key {
                    let (p, q) = (corners[k], corners[(k + 1) % 4]);
                    if p.1 == q.1 {
                        (0, p.0.min(q.0), p.1)
                    } else {
                        (1, p.0, p.1.min(q.1))
                    }
                };
                // Crossings in counter-clockwise order: starts (ink → paper) and ends
                // (paper → ink).
                let mut crossings: Vec<(bool, Key)> = Vec::with_capacity(4);
                for k in 0..4 {
                    let (a, b) = (ink(g[k]), ink(g[(k + 1) % 4]));
                    if a != b {
                        crossings.push((a, edge_key(k)));
                    }
                }
                let centre_ink = ink(0.25 * g.iter().sum::<f64>());
                let n = crossings.len();
                for s in 0..n {
                    if !crossings[s].0 {
                        continue;
                    }
                    // Ink at the centre joins the ink corners: the next end; else the
                    // ink corner is cut off alone: the previous end.
                    let e = if centre_ink || n == 2 {
                        (s + 1) % n
                    } else {
                        (s + n - 1) % n
                    };
                    next.insert(crossings[s].1, crossings[e].1);
                }
            }
        }
        let mut loops = Vec::new();
        while let Some((&first, _)) = next.first_key_value() {
            let mut l = Vec::new();
            let mut k = first;
            while let Some(n) = next.remove(&k) {
                l.push(point(k));
                k = n;
            }
            if l.len() >= 3 {
                loops.push(simplify(&l, SIMPLIFY_TOLERANCE_MM));
            }
        }
        InkOutline { loops }
    }
}

/// Where the edge lies between two neighbouring texel centres (0 at the first, 1 at the
/// second, their shared boundary at 0.5), from their grey levels. A texel between a
/// saturated neighbour and the other tone is cut by the edge in proportion to its
/// coverage (an antialiased grey is the texel's paper fraction), so the edge lies at
/// the boundary plus or minus that fraction; two partial texels (an edge along their
/// boundary, or a slanted one) interpolate linearly to the threshold.
fn crossing(g1: f64, g2: f64) -> f64 {
    let partial = |g: f64| g > 0.0 && g < 255.0;
    let ink_fraction = |g: f64| 1.0 - g / 255.0;
    let t = if g1 == 0.0 && partial(g2) {
        0.5 + ink_fraction(g2)
    } else if g1 == 255.0 && partial(g2) {
        0.5 + (1.0 - ink_fraction(g2))
    } else if g2 == 0.0 && partial(g1) {
        0.5 - ink_fraction(g1)
    } else if g2 == 255.0 && partial(g1) {
        0.5 - (1.0 - ink_fraction(g1))
    } else {
        (INK_THRESHOLD - g1) / (g2 - g1)
    };
    t.clamp(0.0, 1.0)
}

/// Douglas-Peucker on a closed loop: the vertices kept stay within `tolerance` of the
/// dropped ones.
fn simplify(l: &[[f64; 2]], tolerance: f64) -> Vec<[f64; 2]> {
    if l.len() < 8 {
        return l.to_vec();
    }
    // Split the loop at its first vertex and the vertex farthest from it.
    let far = (1..l.len())
        .max_by(|&a, &b| {
            let d = |k: usize| (l[k][0] - l[0][0]).hypot(l[k][1] - l[0][1]);
            d(a).total_cmp(&d(b))
        })
        .unwrap_or(l.len() / 2);
    let mut keep = vec![false; l.len()];
    keep[0] = true;
    keep[far] = true;
    let mut closed: Vec<[f64; 2]> = l.to_vec();
    closed.push(l[0]);
    let mut stack = vec![(0, far), (far, l.len())];
    while let Some((a, b)) = stack.pop() {
        if b <= a + 1 {
            continue;
        }
        let (p, q) = (closed[a], closed[b]);
        let (dx, dy) = (q[0] - p[0], q[1] - p[1]);
        let len = dx.hypot(dy);
        let mut worst = (0.0, a);
        for (k, r) in closed.iter().enumerate().take(b).skip(a + 1) {
            let d = if len > 0.0 {
                ((r[0] - p[0]) * dy - (r[1] - p[1]) * dx).abs() / len
            } else {
                (r[0] - p[0]).hypot(r[1] - p[1])
            };
            if d > worst.0 {
                worst = (d, k);
            }
        }
        if worst.0 > tolerance {
            keep[worst.1] = true;
            stack.push((a, worst.1));
            stack.push((worst.1, b));
        }
    }
    l.iter()
        .zip(keep)
        .filter_map(|(p, k)| k.then_some(*p))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn raster(width: u32, height: u32, f: impl Fn(u32, u32) -> u8) -> Raster {
        let mut grey = Vec::new();
        for r in 0..height {
            for c in 0..width {
                grey.push(f(c, r));
            }
        }
        Raster {
            width,
            height,
            top_left_mm: [10.0, 5.0],
            mm_per_px: 0.5,
            grey,
        }
    }

    #[test]
    fn a_block_of_ink_is_one_counter_clockwise_loop_at_its_edges() {
        // Ink columns 2..6, rows 3..5 of a 10 × 8 raster: 4 × 2 texels, 2 mm × 1 mm.
        let r = raster(10, 8, |c, row| {
            if (2..6).contains(&c) && (3..5).contains(&row) {
                0
            } else {
                255
            }
        });
        let o = r.ink_outline();
        assert_eq!(o.loops.len(), 1);
        // Hard edges: the iso-line runs half-way between ink and paper centres, on the
        // texel boundaries, except at corners (cut by marching squares).
        let area = o.area_mm2();
        let exact = 2.0 * 1.0;
        let corner_cut = 4.0 * 0.5 * 0.25 * 0.25;
        assert!((area - (exact - corner_cut)).abs() < 1e-9, "area {area}");
        // The ink is at x 11..13, y 3.5..2.5 (rows go down from y = 5).
        assert!(o.contains([12.0, 3.0]) && !o.contains([14.0, 3.0]));
    }

    #[test]
    fn antialiased_edges_are_placed_within_the_texel() {
        // A vertical edge at column 4.3: texel 4 is 30 % ink → grey 0.7 × 255.
        let r = raster(12, 6, |c, _| match c {
            0..=3 => 0,
            4 => (0.7f64 * 255.0).round() as u8,
            _ => 255,
        });
        let o = r.ink_outline();
        assert_eq!(o.loops.len(), 1);
        let xs: Vec<f64> = o.loops[0]
            .iter()
            .filter(|p| p[1] < 3.0 && p[1] > 2.0)
            .map(|p| p[0])
            .collect();
        // x = 10 + 4.3 × 0.5 = 12.15 mm.
        assert!(xs.iter().any(|x| (x - 12.15).abs() < 0.02), "{xs:?}");
    }

    #[test]
    fn a_hole_is_a_clockwise_loop() {
        let r = raster(12, 12, |c, row| {
            let ring = (2..10).contains(&c) && (2..10).contains(&row);
            let hole = (5..7).contains(&c) && (5..7).contains(&row);
            if ring && !hole {
                0
            } else {
                255
            }
        });
        let o = r.ink_outline();
        assert_eq!(o.loops.len(), 2);
        let mut areas: Vec<f64> = o
            .loops
            .iter()
            .map(|l| {
                InkOutline {
                    loops: vec![l.clone()],
                }
                .area_mm2()
            })
            .collect();
        areas.sort_by(f64::total_cmp);
        assert!(areas[0] < 0.0 && areas[1] > 0.0, "{areas:?}");
        assert!(!o.contains([10.0 + 6.0 * 0.5, 5.0 - 6.0 * 0.5]));
    }
}

/// The outline of the rendered T against the f64 reference over the same raster: the
/// fast flux sees the ink as polygons, the reference the texels' grey levels.
#[cfg(test)]
mod against_the_reference {
    use coincide_sensor::{flux, FastFlux, SensorConfig, SensorPose};
    use coincide_target::TargetDescriptor;

    use crate::{render, ArtworkSurface};

    #[test]
    fn the_t_s_outline_gives_the_reference_flux_within_the_stated_bound() {
        let raster = render(&TargetDescriptor::teachmover_t(), 600.0).unwrap();
        let outline = raster.ink_outline();
        let surface = ArtworkSurface::new(raster, 0.05, 0.85, 0.85).unwrap();
        let config = SensorConfig::default();
        let fast = FastFlux::new(&config, 2.0, 16.0).unwrap();
        let peak = (20..=160)
            .map(|k| fast.uniform_w(0.1 * f64::from(k)).unwrap())
            .fold(0.0, f64::max)
            * 0.85;
        // Poses near the outline: every 40th vertex, and 1.5 mm off it either way.
        let vertices: Vec<[f64; 2]> = outline.loops.iter().flatten().copied().collect();
        assert!(vertices.len() > 8, "{} vertices", vertices.len());
        let step = (vertices.len() / 12).max(1);
        let (mut worst, mut sum, mut n) = (0.0f64, 0.0, 0);
        for v in vertices.iter().step_by(step) {
            for (dx, dy, h, b) in [
                (0.0, 0.0, 7.0, 0.0),
                (1.5, -1.0, 4.0, 1.0),
                (-1.5, 1.0, 10.0, 2.5),
                (0.7, 0.7, 8.0, -0.7),
            ] {
                let pose = SensorPose {
                    xy_mm: [v[0] + dx, v[1] + dy],
                    height_mm: h,
                    baseline_rad: b,
                };
                let reference = flux(&config, &pose, &surface);
                let got = fast.flux_w(&pose, &outline, 0.05, 0.85).unwrap();
                let e = (got - reference).abs() / peak;
                worst = worst.max(e);
                sum += e;
                n += 1;
            }
        }
        let mean = sum / f64::from(n);
        eprintln!(
            "T artwork at 600 dpi, {n} poses: mean {:.4} %, worst {:.4} % of peak",
            100.0 * mean,
            100.0 * worst
        );
        assert!(mean <= 1e-3, "mean error {:.4} % of peak", 100.0 * mean);
        assert!(worst <= 5e-3, "worst error {:.4} % of peak", 100.0 * worst);
    }
}
