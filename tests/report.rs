//! The engine, run against the analytic rig, reproduces the report's model cycle by
//! cycle: two independent computations (bisection on the kinematics vs eq. 3-1..3-4).

use coincide_arm::{ArmConfig, Joints};
use coincide_engine::{run, AnalyticRig, Engine, EngineConfig, IdealSensor, Phase};
use coincide_paper::{table, TableParams};
use coincide_target::TargetDescriptor;

#[test]
fn engine_on_the_analytic_rig_reproduces_the_table_for_a_safe_start() {
    // A target whose line B lies at exactly 140 mm along the arm's plane at δ = 5°.
    let mut target = TargetDescriptor::teachmover_t();
    target.line_b.k_mm = 140.0 * 5f64.to_radians().cos();
    let arm = ArmConfig::teachmover();
    let b_1 = 285.0; // within the tolerance, so the engine runs it
    let config = EngineConfig {
        cycles: 5,
        ..Default::default()
    };
    let start = Joints::from_deg(-8.0, 36.5, b_1);
    let mut rig = AnalyticRig::new(arm.clone(), target.clone(), IdealSensor::new(8.0), start);
    let mut engine = Engine::new(arm.clone(), &target, config, start).unwrap();
    let mut heights = Vec::new();
    run(&mut engine, &mut rig, |e| {
        if matches!(e.phase, Phase::Step2(_)) {
            heights.push(arm.wrist(&e.truth.unwrap()).height_mm);
        }
    })
    .unwrap();

    // The waist search moved nothing but the waist and the shoulder, so cycle 0 starts
    // from B_1 exactly as the report's does.
    let t = table(&TableParams {
        b_initial_deg: b_1,
        cycles: 5,
        ..Default::default()
    })
    .unwrap();
    assert_eq!(heights.len(), t.cycles.len());
    for (y, row) in heights.iter().zip(&t.cycles) {
        let engine_error_um = 1000.0 * (y - t.y_inf_mm);
        // 1e-6 µm = 1 pm: bisection to adjacent doubles against closed-form trigonometry.
        assert!(
            (engine_error_um - row.error_um).abs() < 1e-6 + 1e-6 * row.error_um.abs(),
            "cycle {}: engine {engine_error_um} µm, model {} µm",
            row.cycle,
            row.error_um
        );
    }
}
