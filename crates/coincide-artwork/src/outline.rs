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

/// How far the chords of a curved run may stray from the iso-line (mm): an eighth of a
/// texel at 600 dpi.
pub const SIMPLIFY_TOLERANCE_MM: f64 = 0.005;

/// A crossing's key: the grid edge it lies on (0: horizontal, from texel (i, j) to
/// (i + 1, j); 1: vertical, from (i, j) to (i, j + 1)), in the padded grid.
type Key = (u8, i64, i64);

impl Raster {
    /// Whether the raster is two-toned: ink (0) and paper (255), with grey only where an
    /// antialiased edge passes (every grey texel has a full-ink or bare-paper texel
    /// among its eight neighbours). Its ink outline then stands for it; a photograph or
    /// a gradient does not pass.
    pub fn is_two_toned(&self) -> bool {
        let (w, h) = (self.width as usize, self.height as usize);
        let saturated = |g: u8| g == 0 || g == 255;
        (0..h).all(|r| {
            (0..w).all(|c| {
                let g = self.grey[r * w + c];
                saturated(g)
                    || (r.saturating_sub(1)..(r + 2).min(h)).any(|rr| {
                        (c.saturating_sub(1)..(c + 2).min(w))
                            .any(|cc| saturated(self.grey[rr * w + cc]))
                    })
            })
        })
    }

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
                // A sliver the fit simplifies to two points (or fewer) encloses no area
                // and its edges cancel: it is no loop (found by the artwork fuzz target).
                let fitted = fit_loop(&l, self.mm_per_px);
                if fitted.len() >= 3 {
                    loops.push(fitted);
                }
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

/// The iso-line's points as a polygon: breakpoints by Douglas-Peucker at a fraction of
/// a texel, then each run between breakpoints fitted by a total-least-squares line
/// where it is straight (the antialiased iso-line wobbles about a straight edge by a few
/// µm with the texel phase; the fit averages that out), the corners where consecutive
/// lines meet (the iso-line rounds them within a texel), and runs that are curved kept
/// as Douglas-Peucker chords within [`SIMPLIFY_TOLERANCE_MM`].
fn fit_loop(l: &[[f64; 2]], texel_mm: f64) -> Vec<[f64; 2]> {
    let breaks = douglas_peucker(l, BREAK_TOLERANCE * texel_mm);
    let n = breaks.len();
    if n < 3 {
        return keep(l, &douglas_peucker(l, SIMPLIFY_TOLERANCE_MM));
    }
    let runs: Vec<Run> = (0..n)
        .map(|r| Run::classify(l, breaks[r], breaks[(r + 1) % n], texel_mm))
        .collect();
    if !runs.iter().any(|r| r.line().is_some()) {
        // Too small or too curved to fit lines to: chords of the iso-line.
        return keep(l, &douglas_peucker(l, SIMPLIFY_TOLERANCE_MM));
    }
    let mut out = Vec::with_capacity(n);
    for r in 0..n {
        let at = l[breaks[r]];
        let prev = &runs[(r + n - 1) % n];
        match &runs[r] {
            Run::Tiny => {
                let next = &runs[(r + 1) % n];
                if !(prev.line().is_some() && next.line().is_some()) {
                    out.push(at);
                }
                // else: a rounded corner, replaced by its neighbours' meeting point.
            }
            cur => {
                let prev_line = match prev {
                    Run::Tiny => runs[(r + n - 2) % n].line(),
                    p => p.line(),
                };
                let corner = match (prev_line, cur.line()) {
                    (Some(a), Some(b)) => a
                        .meet(b)
                        .filter(|p| (p[0] - at[0]).hypot(p[1] - at[1]) < CORNER_REACH * texel_mm),
                    _ => None,
                };
                out.push(corner.unwrap_or(at));
                if let Run::Curved(inner) = cur {
                    out.extend_from_slice(inner);
                }
            }
        }
    }
    if out.len() < 3 {
        return keep(l, &douglas_peucker(l, SIMPLIFY_TOLERANCE_MM));
    }
    out
}

/// Douglas-Peucker's breakpoints, as a fraction of the texel.
const BREAK_TOLERANCE: f64 = 0.6;
/// A run straight within this fraction of a texel, whose middle third bows from its
/// outer thirds by less than `BOW_TOLERANCE` of a texel, is fitted by a line.
const STRAIGHT_TOLERANCE: f64 = 0.75;
const BOW_TOLERANCE: f64 = 0.05;
/// Points either side averaged along a curved run.
const SMOOTHING: usize = 3;
/// Points this many texels from a breakpoint are left out of a run's fit (the rounded
/// corner), and a corner may move this far from its breakpoint.
const CORNER_SKIP: f64 = 1.5;
const CORNER_REACH: f64 = 3.0;

/// A straight line through `point` along the unit vector `dir`.
#[derive(Clone, Copy)]
struct Line {
    point: [f64; 2],
    dir: [f64; 2],
}

impl Line {
    /// Where two lines meet; `None` when they are within 2° of parallel.
    fn meet(&self, o: &Line) -> Option<[f64; 2]> {
        let cross = self.dir[0] * o.dir[1] - self.dir[1] * o.dir[0];
        if cross.abs() < 2f64.to_radians().sin() {
            return None;
        }
        let (dx, dy) = (o.point[0] - self.point[0], o.point[1] - self.point[1]);
        let s = (dx * o.dir[1] - dy * o.dir[0]) / cross;
        Some([
            self.point[0] + s * self.dir[0],
            self.point[1] + s * self.dir[1],
        ])
    }
}

enum Run {
    /// Too few points away from its ends to fit (a corner's rounding).
    Tiny,
    Straight(Line),
    /// The chords' vertices strictly inside the run.
    Curved(Vec<[f64; 2]>),
}

impl Run {
    fn line(&self) -> Option<&Line> {
        match self {
            Run::Straight(l) => Some(l),
            _ => None,
        }
    }

    /// The run of `l` from index `a` to `b` (cyclic, exclusive of both).
    fn classify(l: &[[f64; 2]], a: usize, b: usize, texel: f64) -> Run {
        let len = l.len();
        let count = (b + len - a) % len;
        let (pa, pb) = (l[a], l[b]);
        let skip = CORNER_SKIP * texel;
        let inner: Vec<[f64; 2]> = (1..count)
            .map(|k| l[(a + k) % len])
            .filter(|p| {
                (p[0] - pa[0]).hypot(p[1] - pa[1]) > skip
                    && (p[0] - pb[0]).hypot(p[1] - pb[1]) > skip
            })
            .collect();
        if inner.len() < 4 {
            return Run::Tiny;
        }
        // Total least squares: the centroid and the principal axis.
        let m = inner.len() as f64;
        let c = inner
            .iter()
            .fold([0.0, 0.0], |s, p| [s[0] + p[0] / m, s[1] + p[1] / m]);
        let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
        for p in &inner {
            let (x, y) = (p[0] - c[0], p[1] - c[1]);
            sxx += x * x;
            sxy += x * y;
            syy += y * y;
        }
        let angle = 0.5 * (2.0 * sxy).atan2(sxx - syy);
        let dir = [angle.cos(), angle.sin()];
        let line = Line { point: c, dir };
        // Residuals across the line against position along it: a straight edge's
        // wobble averages out over any third of the run, an arc's does not (its middle
        // bows away from its ends by about its sagitta).
        let across = |p: &[f64; 2]| (p[0] - c[0]) * dir[1] - (p[1] - c[1]) * dir[0];
        let along = |p: &[f64; 2]| (p[0] - c[0]) * dir[0] + (p[1] - c[1]) * dir[1];
        let worst = inner.iter().map(|p| across(p).abs()).fold(0.0, f64::max);
        let (lo, hi) = inner
            .iter()
            .map(along)
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), s| {
                (a.min(s), b.max(s))
            });
        let third = (hi - lo) / 3.0;
        let (mut mid, mut ends) = ((0.0, 0usize), (0.0, 0usize));
        for p in &inner {
            let s = along(p);
            if s > lo + third && s < hi - third {
                mid = (mid.0 + across(p), mid.1 + 1);
            } else {
                ends = (ends.0 + across(p), ends.1 + 1);
            }
        }
        let bow = if mid.1 > 0 && ends.1 > 0 {
            (mid.0 / mid.1 as f64 - ends.0 / ends.1 as f64).abs()
        } else {
            0.0
        };
        if worst <= STRAIGHT_TOLERANCE * texel && bow <= BOW_TOLERANCE * texel {
            return Run::Straight(line);
        }
        // Curved: the iso-line smoothed along the run (its texel-phase wobble averaged
        // over a few texels; the arc's own bias over that span is negligible), then
        // chords within the fine tolerance between the run's ends.
        let piece: Vec<[f64; 2]> = (0..=count).map(|k| l[(a + k) % len]).collect();
        let smooth: Vec<[f64; 2]> = (0..piece.len())
            .map(|k| {
                if k == 0 || k == count {
                    return piece[k];
                }
                let w = SMOOTHING.min(k).min(count - k);
                let m = (2 * w + 1) as f64;
                piece[k - w..=k + w]
                    .iter()
                    .fold([0.0, 0.0], |s, p| [s[0] + p[0] / m, s[1] + p[1] / m])
            })
            .collect();
        let kept = douglas_peucker_open(&smooth, SIMPLIFY_TOLERANCE_MM);
        Run::Curved(
            kept.into_iter()
                .filter(|&k| k > 0 && k < count)
                .map(|k| smooth[k])
                .collect(),
        )
    }
}

fn keep(l: &[[f64; 2]], indices: &[usize]) -> Vec<[f64; 2]> {
    indices.iter().map(|&k| l[k]).collect()
}

/// Douglas-Peucker on a closed loop: the indices of the vertices kept (in order), so
/// that every dropped one stays within `tolerance` of the polygon.
fn douglas_peucker(l: &[[f64; 2]], tolerance: f64) -> Vec<usize> {
    if l.len() < 8 {
        return (0..l.len()).collect();
    }
    // Split the loop at its first vertex and the vertex farthest from it.
    let far = (1..l.len())
        .max_by(|&a, &b| {
            let d = |k: usize| (l[k][0] - l[0][0]).hypot(l[k][1] - l[0][1]);
            d(a).total_cmp(&d(b))
        })
        .unwrap_or(l.len() / 2);
    let mut closed: Vec<[f64; 2]> = l.to_vec();
    closed.push(l[0]);
    let mut first = douglas_peucker_open(&closed[..=far], tolerance);
    let second = douglas_peucker_open(&closed[far..], tolerance);
    first.extend(second.into_iter().skip(1).map(|k| k + far));
    first.pop(); // the loop's closing vertex, index l.len()
    first
}

/// Douglas-Peucker on an open polyline: the indices kept, both ends included.
fn douglas_peucker_open(l: &[[f64; 2]], tolerance: f64) -> Vec<usize> {
    let last = l.len() - 1;
    let mut keep = vec![false; l.len()];
    keep[0] = true;
    keep[last] = true;
    let mut stack = vec![(0, last)];
    while let Some((a, b)) = stack.pop() {
        if b <= a + 1 {
            continue;
        }
        let (p, q) = (l[a], l[b]);
        let (dx, dy) = (q[0] - p[0], q[1] - p[1]);
        let len = dx.hypot(dy);
        let mut worst = (0.0, a);
        for (k, r) in l.iter().enumerate().take(b).skip(a + 1) {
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
    (0..l.len()).filter(|&k| keep[k]).collect()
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
    fn antialiased_print_is_two_toned_and_a_gradient_is_not() {
        let block = raster(20, 10, |c, _| match c {
            0..=7 => 0,
            8 => 100,
            _ => 255,
        });
        assert!(block.is_two_toned());
        let gradient = raster(20, 10, |c, _| (c * 12) as u8);
        assert!(!gradient.is_two_toned());
        assert!(
            crate::render(&coincide_target::TargetDescriptor::teachmover_t(), 100.0)
                .unwrap()
                .is_two_toned()
        );
    }

    #[test]
    fn a_large_block_s_corners_are_where_its_edges_meet() {
        // Ink columns 5..45, rows 4..24: 40 × 20 texels, 20 mm × 10 mm at x 12.5..32.5,
        // y 3..−7. The iso-line rounds each corner; the fitted edges meet at the corner.
        let r = raster(50, 30, |c, row| {
            if (5..45).contains(&c) && (4..24).contains(&row) {
                0
            } else {
                255
            }
        });
        let o = r.ink_outline();
        assert_eq!(o.loops.len(), 1);
        assert_eq!(o.loops[0].len(), 4, "{:?}", o.loops[0]);
        assert!((o.area_mm2() - 200.0).abs() < 1e-9, "area {}", o.area_mm2());
        for corner in [[12.5, 3.0], [32.5, 3.0], [32.5, -7.0], [12.5, -7.0]] {
            assert!(
                o.loops[0]
                    .iter()
                    .any(|p| (p[0] - corner[0]).hypot(p[1] - corner[1]) < 1e-9),
                "{corner:?} in {:?}",
                o.loops[0]
            );
        }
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
        let prepared = fast.prepare(&outline);
        let peak = (20..=160)
            .map(|k| fast.uniform_w(0.1 * f64::from(k)).unwrap())
            .fold(0.0, f64::max)
            * 0.85;
        // Poses near the outline: every 40th vertex, and 1.5 mm off it either way.
        let vertices: Vec<[f64; 2]> = outline.loops.iter().flatten().copied().collect();
        eprintln!("the T's outline: {} vertices", vertices.len());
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
                let got = fast.flux_w(&pose, &prepared, 0.05, 0.85).unwrap();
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

/// The cell method over print that is not two-toned, against the f64 reference over the
/// same raster: the T with a shaded, textured background and grey ink.
#[cfg(test)]
mod cells_against_the_reference {
    use coincide_sensor::{flux, FastFlux, SensorConfig, SensorPose};
    use coincide_target::TargetDescriptor;

    use crate::{render, ArtworkSurface, SummedArtwork};

    #[test]
    fn greyscale_print_by_cells_gives_the_reference_flux_within_the_stated_bound() {
        let mut raster = render(&TargetDescriptor::teachmover_t(), 150.0).unwrap();
        let w = raster.width as usize;
        for (k, g) in raster.grey.iter_mut().enumerate() {
            let (c, r) = ((k % w) as f64, (k / w) as f64);
            // A shading across the sheet and a 3 mm texture, ink lifted to grey.
            let shade =
                0.8 + 0.2 * (c / w as f64) * (0.6 + 0.4 * (0.37 * c).sin() * (0.29 * r).cos());
            *g = (40.0 + f64::from(*g) * 215.0 / 255.0 * shade)
                .round()
                .clamp(0.0, 255.0) as u8;
        }
        assert!(!raster.is_two_toned());
        let surface = ArtworkSurface::new(raster, 0.05, 0.85, 0.85).unwrap();
        let summed = SummedArtwork::new(&surface);
        let config = SensorConfig::default();
        let fast = FastFlux::new(&config, 2.0, 16.0).unwrap();
        let peak = (20..=160)
            .map(|k| fast.uniform_w(0.1 * f64::from(k)).unwrap())
            .fold(0.0, f64::max)
            * 0.85;
        let (mut worst, mut sum, mut n) = (0.0f64, 0.0, 0);
        for (x, y, h, b) in [
            (140.5, -12.0, 7.0, 0.0),
            (141.5, -20.0, 8.0, 1.2),
            (200.0, 0.5, 8.0, 0.0),
            (200.0, -1.5, 6.0, 2.0),
            (139.0, 60.0, 10.0, -0.7),
            (112.0, -30.0, 5.0, 3.0),
            (180.0, 20.0, 12.0, 0.3),
            (230.0, -10.0, 4.5, 1.0),
        ] {
            let pose = SensorPose {
                xy_mm: [x, y],
                height_mm: h,
                baseline_rad: b,
            };
            let reference = flux(&config, &pose, &surface);
            let got = fast.flux_over_cells(&pose, &summed).unwrap();
            let e = (got - reference).abs() / peak;
            worst = worst.max(e);
            sum += e;
            n += 1;
        }
        let mean = sum / f64::from(n);
        eprintln!(
            "greyscale T by cells, {n} poses: mean {:.4} %, worst {:.4} % of peak",
            100.0 * mean,
            100.0 * worst
        );
        assert!(mean <= 1e-3, "mean error {:.4} % of peak", 100.0 * mean);
        assert!(worst <= 5e-3, "worst error {:.4} % of peak", 100.0 * worst);
    }
}
