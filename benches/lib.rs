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

/// `n` poses near `outline` ([`coincide_sensor::poses_near_the_outline`]).
pub fn near_the_outline(
    outline: &coincide_sensor::InkOutline,
    n: usize,
) -> Vec<coincide_sensor::SensorPose> {
    coincide_sensor::poses_near_the_outline(outline, n)
}
