//! Poses for measuring the flux: spread along an ink outline, as the benches and the
//! Python package's speed check take them.

use crate::{InkOutline, SensorPose};

/// `n` poses near `outline`, as the benches measure the flux (and the Python package's
/// speed check, so that both time the same poses): at arc lengths spread evenly along its loops (a golden-ratio
/// sequence), 0 to 3 mm off the outline either way, 4 to 12 mm up, at any azimuth. None
/// for an outline without edges.
pub fn poses_near_the_outline(outline: &InkOutline, n: usize) -> Vec<SensorPose> {
    let edges: Vec<([f64; 2], [f64; 2])> = outline
        .loops
        .iter()
        .flat_map(|l| (0..l.len()).map(move |k| (l[k], l[(k + 1) % l.len()])))
        .collect();
    let total: f64 = edges
        .iter()
        .map(|(a, b)| (b[0] - a[0]).hypot(b[1] - a[1]))
        .sum();
    if edges.is_empty() {
        return Vec::new();
    }
    let phi = 0.5 * (5f64.sqrt() - 1.0);
    (0..n)
        .map(|i| {
            let f = i as f64;
            let mut at = (f * phi).fract() * total;
            let (mut a, mut b) = edges[0];
            for &(p, q) in &edges {
                let len = (q[0] - p[0]).hypot(q[1] - p[1]);
                (a, b) = (p, q);
                if at <= len {
                    break;
                }
                at -= len;
            }
            let len = (b[0] - a[0]).hypot(b[1] - a[1]).max(1e-12);
            let (tx, ty) = ((b[0] - a[0]) / len, (b[1] - a[1]) / len);
            let off = 3.0 * (2.0 * (f * 0.754_877_666).fract() - 1.0);
            SensorPose {
                xy_mm: [a[0] + tx * at - ty * off, a[1] + ty * at + tx * off],
                height_mm: 4.0 + 8.0 * (f * 0.569_840_29).fract(),
                baseline_rad: std::f64::consts::TAU * (f * 0.362_437_4).fract(),
            }
        })
        .collect()
}
