//! Shared set-up for the benches (`cargo bench -p coincide-benches`).
//!
//! `cargo test --all-targets` runs every bench once in criterion's test mode, so the
//! benches are kept working by CI without being timed there.

use coincide_arm::{ArmConfig, Joints};
use coincide_engine::{run, AnalyticRig, Engine, EngineConfig, IdealSensor, Outcome, RunError};
use coincide_target::TargetDescriptor;

/// The README's default start: sensor 20 mm above white paper, 8° off line A.
pub fn default_start() -> Joints {
    Joints::from_deg(-8.0, 38.0, 280.0)
}

/// One full initialization (waist, then `cycles` shoulder/elbow cycles) on the analytic rig.
pub fn analytic_init(cycles: u32) -> Result<Outcome, RunError> {
    let arm = ArmConfig::teachmover();
    let target = TargetDescriptor::teachmover_t();
    let config = EngineConfig {
        cycles,
        ..Default::default()
    };
    let sensor = IdealSensor::new(config.trigger_height_mm);
    let start = default_start();
    let mut rig = AnalyticRig::new(arm.clone(), target.clone(), sensor, start);
    let mut engine = Engine::new(arm, &target, config, start).map_err(RunError::Engine)?;
    run(&mut engine, &mut rig, |_| {})
}

/// `n` poses near `outline`: at arc lengths spread evenly along its loops (a golden-ratio
/// sequence), 0 to 3 mm off the outline either way, 4 to 12 mm up, at any azimuth.
pub fn near_the_outline(
    outline: &coincide_sensor::InkOutline,
    n: usize,
) -> Vec<coincide_sensor::SensorPose> {
    let edges: Vec<([f64; 2], [f64; 2])> = outline
        .loops
        .iter()
        .flat_map(|l| (0..l.len()).map(move |k| (l[k], l[(k + 1) % l.len()])))
        .collect();
    let total: f64 = edges
        .iter()
        .map(|(a, b)| (b[0] - a[0]).hypot(b[1] - a[1]))
        .sum();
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
            coincide_sensor::SensorPose {
                xy_mm: [a[0] + tx * at - ty * off, a[1] + ty * at + tx * off],
                height_mm: 4.0 + 8.0 * (f * 0.569_840_29).fract(),
                baseline_rad: std::f64::consts::TAU * (f * 0.362_437_4).fract(),
            }
        })
        .collect()
}
