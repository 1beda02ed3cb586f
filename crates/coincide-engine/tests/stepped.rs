//! The engine against the stepped rig: half-step quantization, backlash, missed steps.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use coincide_arm::{ArmConfig, Joint, Joints};
use coincide_engine::{
    run, Actuators, Engine, EngineConfig, Event, IdealSensor, Outcome, RunError, SteppedRig,
};
use coincide_target::TargetDescriptor;

fn run_stepped(actuators: Actuators) -> (Result<Outcome, RunError>, Vec<Event>, SteppedRig) {
    let arm = ArmConfig::teachmover();
    let target = TargetDescriptor::teachmover_t();
    let start = Joints::from_deg(-8.0, 38.0, 280.0);
    let mut rig = SteppedRig::new(
        arm.clone(),
        target.clone(),
        IdealSensor::new(8.0),
        actuators,
        start,
    );
    let mut engine = Engine::new(arm, &target, EngineConfig::default(), start).unwrap();
    let mut events = Vec::new();
    let out = run(&mut engine, &mut rig, |e| events.push(e.clone()));
    (out, events, rig)
}

#[test]
fn ideal_actuators_end_within_a_half_step_of_the_fixed_point() {
    let (out, _, rig) = run_stepped(Actuators::default());
    let out = out.unwrap();
    let arm = ArmConfig::teachmover();
    let truth = rig.truth_pose();
    for joint in [Joint::Shoulder, Joint::Elbow] {
        let steps = (truth.get(joint) - out.pose.get(joint)) * arm.half_steps_per_rad.get(joint);
        eprintln!("{joint}: {steps:+.3} half-steps from the fixed point");
        assert!(
            steps.abs() <= 1.0,
            "{joint}: {steps} half-steps from the fixed point"
        );
    }
    // The waist: line A is found to within one half-step, and δ = 5° = 98.17 half-steps
    // is rounded to 98.
    let waist_steps = (truth.waist_rad + 5f64.to_radians()) * arm.half_steps_per_rad.waist;
    assert!(
        waist_steps.abs() <= 1.0 + 0.17 + 1e-9,
        "waist {waist_steps} half-steps from δ = -5°"
    );
    assert!(rig.half_steps_moved > 500);
}

#[test]
fn same_seed_same_run_bit_for_bit() {
    let a = Actuators {
        missed_step_probability: 0.01,
        seed: 7,
        ..Default::default()
    };
    let (ra, ea, _) = run_stepped(a);
    let (rb, eb, _) = run_stepped(a);
    assert_eq!(ra, rb);
    assert_eq!(ea, eb);
    let (_, ec, _) = run_stepped(Actuators { seed: 8, ..a });
    assert_ne!(ea, ec, "another seed slips other steps");
}

#[test]
fn backlash_costs_accuracy_but_the_procedure_still_completes() {
    let arm = ArmConfig::teachmover();
    let (ideal, _, ideal_rig) = run_stepped(Actuators::default());
    ideal.unwrap();
    let (out, _, rig) = run_stepped(Actuators {
        backlash_half_steps: [0, 4, 4],
        ..Default::default()
    });
    out.unwrap();
    let (a, b) = (
        arm.wrist(&ideal_rig.truth_pose()),
        arm.wrist(&rig.truth_pose()),
    );
    // Step 2 always approaches line B from outside, so X lands on it all the same; the
    // height moves by at most the play (4 half-steps ≈ 0.6 mm at the shoulder).
    assert!((a.radial_mm - b.radial_mm).abs() < 0.3, "{a:?} vs {b:?}");
    assert!(
        (a.height_mm - b.height_mm).abs() < 4.0 * 0.16 + 0.2,
        "{a:?} vs {b:?}"
    );
}

#[test]
fn every_edge_is_approached_from_the_same_side() {
    // Against backlash: each kind of seek always moves its joint the same way, so the
    // play is always taken up in the same direction when the sensor changes state.
    use coincide_engine::{Phase, Request, Until};
    for actuators in [
        Actuators::default(),
        Actuators {
            backlash_half_steps: [3, 3, 3],
            ..Default::default()
        },
    ] {
        let (out, events, _) = run_stepped(actuators);
        out.unwrap();
        let mut seen = [0; 3];
        for ev in &events {
            let Request::Seek(s) = &ev.request else {
                continue;
            };
            match ev.phase {
                // Shoulder down onto the surface until fired.
                Phase::WaistShoulderDown | Phase::Step1(_) => {
                    assert!(
                        s.joint == Joint::Shoulder && s.delta_rad < 0.0 && s.until == Until::Fired,
                        "{ev:?}"
                    );
                    seen[0] += 1;
                }
                // The waist toward the body until released at line A (the body lies
                // counter-clockwise of line A in the built-in target: waist angle up).
                Phase::WaistFindLineA => {
                    assert!(
                        s.joint == Joint::Waist && s.delta_rad > 0.0 && s.until == Until::Released,
                        "{ev:?}"
                    );
                    seen[1] += 1;
                }
                // The elbow inward, from outside line B, until released.
                Phase::Step2(_) => {
                    assert!(
                        s.joint == Joint::Elbow && s.delta_rad < 0.0 && s.until == Until::Released,
                        "{ev:?}"
                    );
                    seen[2] += 1;
                }
                other => panic!("an unexpected seek in {other:?}"),
            }
        }
        // One waist search, a shoulder-down and a step 2 per cycle (cycles 0 to 3).
        assert_eq!(seen, [5, 1, 4], "{seen:?}");
    }
}
