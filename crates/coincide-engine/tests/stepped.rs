//! The engine against the stepped rig: half-step quantization, backlash, missed steps.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use coincide_arm::{ArmConfig, Joint, Joints};
use coincide_engine::{
    run, Actuators, Engine, EngineConfig, EngineError, Event, IdealSensor, Observation, Outcome,
    Phase, Request, Rig, RigError, RunError, SteppedRig, Until,
};
use coincide_target::TargetDescriptor;

fn run_stepped(actuators: Actuators) -> (Result<Outcome, RunError>, Vec<Event>, SteppedRig) {
    run_stepped_with(actuators, EngineConfig::default())
}

fn run_stepped_with(
    actuators: Actuators,
    config: EngineConfig,
) -> (Result<Outcome, RunError>, Vec<Event>, SteppedRig) {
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
    let mut engine = Engine::new(arm, &target, config, start).unwrap();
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

fn sampled(samples: u32, tolerance_deg: f64, retries: u32) -> EngineConfig {
    EngineConfig {
        edge_samples: samples,
        edge_tolerance_deg: tolerance_deg,
        edge_retries: retries,
        ..EngineConfig::default()
    }
}

#[test]
fn repeated_edge_readings_agree_and_change_nothing_without_missed_steps() {
    // Same-side approaches take up the play the same way every time, so with backlash
    // too every reading of an edge is the same half-step, and the result is the
    // single-reading result exactly.
    for actuators in [
        Actuators::default(),
        Actuators {
            backlash_half_steps: [3, 3, 3],
            ..Default::default()
        },
    ] {
        let (once, _, once_rig) = run_stepped(actuators);
        let (thrice, events, thrice_rig) = run_stepped_with(actuators, sampled(3, 0.0, 0));
        let (once, thrice) = (once.unwrap(), thrice.unwrap());
        assert_eq!(once.pose, thrice.pose);
        assert_eq!(once_rig.truth(), thrice_rig.truth());
        assert_eq!(once.edges.len(), 10, "{:?}", once.edges);
        assert_eq!(thrice.edges.len(), once.edges.len());
        for (a, b) in once.edges.iter().zip(&thrice.edges) {
            assert_eq!((a.phase, a.readings, b.readings), (b.phase, 1, 3));
            assert_eq!(b.spread_deg, 0.0);
        }
        // Two rereads per edge, each a seek in the direction of the seek it repeats,
        // after a retreat the other way.
        let mut last_edge_seek = None;
        let mut rereads = 0;
        for pair in events.windows(2) {
            if let Request::Seek(s) = pair[0].request {
                if !matches!(pair[0].phase, Phase::Reread(_)) {
                    last_edge_seek = Some(s);
                }
            }
            if let (Request::Move { joint, delta_rad }, Request::Seek(s)) =
                (pair[0].request, pair[1].request)
            {
                if let Phase::Reread(_) = pair[1].phase {
                    let edge = last_edge_seek.unwrap();
                    assert!(matches!(pair[0].phase, Phase::Retreat(_)));
                    assert_eq!(
                        (joint, s.joint, s.until),
                        (edge.joint, edge.joint, edge.until)
                    );
                    assert!(delta_rad * edge.delta_rad < 0.0 && s.delta_rad * edge.delta_rad > 0.0);
                    rereads += 1;
                }
            }
        }
        assert_eq!(rereads, 20);
    }
}

#[test]
fn missed_steps_break_a_zero_tolerance_and_the_run_stops_at_the_edge() {
    let actuators = Actuators {
        missed_step_probability: 0.2,
        seed: 7,
        ..Default::default()
    };
    let (out, events, rig) = run_stepped_with(actuators, sampled(2, 0.0, 2));
    let Err(RunError::Engine(EngineError::EdgeUnrepeatable {
        samples,
        readings,
        spread_deg,
        ..
    })) = out
    else {
        panic!("{out:?}");
    };
    assert_eq!(samples, 2);
    assert!((2..=4).contains(&readings), "{readings}");
    assert!(spread_deg > 0.0);
    // No motion after the refusal: the rig is where the last event left it.
    assert_eq!(rig.truth(), events.last().unwrap().truth);
    assert!(matches!(events.last().unwrap().phase, Phase::Reread(_)));
}

/// The stepped rig with a joint that slips by a scripted amount (rad) at every seek of
/// it: its register then counts steps the joint did not make.
struct SlippingRig {
    inner: SteppedRig,
    joint: Joint,
    slips: Vec<f64>,
    bias: f64,
}

impl Rig for SlippingRig {
    fn execute(&mut self, request: &Request) -> Result<Observation, RigError> {
        let mut obs = self.inner.execute(request)?;
        if matches!(request, Request::Seek(s) if s.joint == self.joint) && !self.slips.is_empty() {
            self.bias += self.slips.remove(0);
        }
        obs.registers
            .set(self.joint, obs.registers.get(self.joint) + self.bias);
        Ok(obs)
    }
    fn truth(&self) -> Option<Joints> {
        self.inner.truth()
    }
}

fn run_slipping(
    slips_deg: &[f64],
    config: EngineConfig,
) -> (Result<Outcome, RunError>, Vec<Event>) {
    let arm = ArmConfig::teachmover();
    let target = TargetDescriptor::teachmover_t();
    let start = Joints::from_deg(-8.0, 38.0, 280.0);
    let inner = SteppedRig::new(
        arm.clone(),
        target.clone(),
        IdealSensor::new(8.0),
        Actuators::default(),
        start,
    );
    let mut rig = SlippingRig {
        inner,
        joint: Joint::Waist,
        slips: slips_deg.iter().map(|d| d.to_radians()).collect(),
        bias: 0.0,
    };
    let mut engine = Engine::new(arm, &target, config, start).unwrap();
    let mut events = Vec::new();
    let out = run(&mut engine, &mut rig, |e| events.push(e.clone()));
    (out, events)
}

#[test]
fn a_growing_spread_stops_the_retries_at_once() {
    // The waist search reads line A at e, e + 0.3°, e + 0.9°: the windows of two
    // readings spread 0.3° then 0.6°, so the second retry is refused with retries left.
    let (out, events) = run_slipping(&[0.0, 0.3, 0.6], sampled(2, 0.2, 5));
    let Err(RunError::Engine(EngineError::EdgeUnrepeatable {
        phase,
        readings,
        spread_deg,
        why,
        ..
    })) = out
    else {
        panic!("{out:?}");
    };
    assert_eq!((phase, readings), (Phase::WaistFindLineA, 3));
    assert!((spread_deg - 0.6).abs() < 1e-9, "{spread_deg}");
    assert!(why.contains("grew"), "{why}");
    // One reread of the waist's shoulder-down, then two of line A, and no motion after.
    let rereads = events
        .iter()
        .filter(|e| matches!(e.phase, Phase::Reread(_)))
        .count();
    assert_eq!(rereads, 3);
    assert!(matches!(events.last().unwrap().phase, Phase::Reread(3)));
}

#[test]
fn a_retry_that_agrees_is_accepted_and_its_window_fixes_the_joint() {
    // Readings e, e + 0.3°, e + 0.3°: the first window (0.3°) fails, the second (0°)
    // passes, and the waist is fixed at the mean of the second window.
    let config = sampled(2, 0.2, 5);
    let (out, _) = run_slipping(&[0.0, 0.3, 0.0], config.clone());
    let out = out.unwrap();
    assert_eq!(out.edges[1].phase, Phase::WaistFindLineA);
    assert_eq!((out.edges[1].readings, out.edges[1].spread_deg), (3, 0.0));
    // The register bias of 0.3° is in the accepted readings, and so in the offset: the
    // work-space result is the unbiased run's.
    let (clean, _) = run_slipping(&[], config);
    let clean = clean.unwrap();
    assert!((out.pose.waist_rad - clean.pose.waist_rad).abs() < 1e-12);
    assert!((out.offsets.waist_rad - clean.offsets.waist_rad + 0.3f64.to_radians()).abs() < 1e-12);
}

#[test]
fn too_small_a_retreat_is_named() {
    // Backing the shoulder off 0.01° leaves the ideal sensor fired (its hysteresis is
    // 0.5 mm, about 0.16° of shoulder here).
    let config = EngineConfig {
        edge_retreat_deg: 0.01,
        ..sampled(2, 0.2, 1)
    };
    let (out, _, _) = run_stepped_with(Actuators::default(), config);
    let Err(RunError::Engine(e @ EngineError::EdgeNotCleared { .. })) = out else {
        panic!("{out:?}");
    };
    assert!(e.to_string().contains("edge_retreat_deg"), "{e}");
}

/// The joints' errors (true − reported, half-steps) of a run with the ideal sensor.
fn joint_errors(actuators: Actuators, config: EngineConfig) -> [f64; 3] {
    let (out, _, rig) = run_stepped_with(actuators, config);
    let out = out.unwrap();
    let arm = ArmConfig::teachmover();
    let truth = rig.truth_pose();
    [Joint::Waist, Joint::Shoulder, Joint::Elbow]
        .map(|j| (truth.get(j) - out.pose.get(j)) * arm.half_steps_per_rad.get(j))
}

#[test]
fn taking_up_the_play_and_half_a_step_leave_no_backlash_in_the_reported_pose() {
    let play = Actuators {
        backlash_half_steps: [4, 4, 4],
        ..Actuators::default()
    };
    let plain = joint_errors(play, EngineConfig::default());
    let stepped = EngineConfig {
        edge_model: coincide_engine::EdgeModel {
            seek_step_half_steps: 1.0,
            takeup_deg: 1.0,
            signal_thresholds_v: None,
            ..coincide_engine::EdgeModel::none()
        },
        ..EngineConfig::default()
    };
    let compensated = joint_errors(play, stepped.clone());
    let without_play = joint_errors(Actuators::default(), stepped);
    eprintln!(
        "report's procedure {plain:?}, compensated {compensated:?}, no play {without_play:?}"
    );
    // The report's procedure turns the waist straight back δ: its play is lost there.
    assert!(plain[0].abs() >= 3.0, "{plain:?}");
    for (e, f) in compensated.iter().zip(without_play) {
        // The same as without play, to a fraction of a half-step (the play only delays
        // the seeks' starts), and within the half-step a seek stops in.
        assert!((e - f).abs() < 0.25, "{compensated:?} vs {without_play:?}");
        assert!(e.abs() <= 1.0, "{compensated:?}");
    }
}

/// Over starts whose seeks stop at different points of their last half-step, the
/// compensating engine's reported pose is within half a step of the truth on average:
/// it takes each switch half a step back along its seek (a sign slip would put it a
/// whole step off).
#[test]
fn the_half_step_correction_centres_the_reported_pose_on_the_truth() {
    let arm = ArmConfig::teachmover();
    let target = TargetDescriptor::teachmover_t();
    let config = EngineConfig {
        edge_model: coincide_engine::EdgeModel {
            seek_step_half_steps: 1.0,
            takeup_deg: 1.0,
            signal_thresholds_v: None,
            ..coincide_engine::EdgeModel::none()
        },
        ..EngineConfig::default()
    };
    let mut sum = [0.0; 3];
    let mut n = 0.0;
    for k in 0..12 {
        let start = Joints::from_deg(
            -8.0 + 0.13 * f64::from(k),
            37.0 + 0.17 * f64::from(k),
            276.0 + 0.29 * f64::from(k),
        );
        let mut rig = SteppedRig::new(
            arm.clone(),
            target.clone(),
            IdealSensor::new(8.0),
            Actuators::default(),
            start,
        );
        let mut engine = Engine::new(arm.clone(), &target, config.clone(), start).unwrap();
        let out = run(&mut engine, &mut rig, |_| {}).unwrap();
        let truth = rig.truth_pose();
        for (i, j) in [Joint::Waist, Joint::Shoulder, Joint::Elbow]
            .iter()
            .enumerate()
        {
            sum[i] += ((truth.get(*j) - out.pose.get(*j)) * arm.half_steps_per_rad.get(*j)).abs();
        }
        n += 1.0;
    }
    let mean = sum.map(|s| s / n);
    eprintln!("mean |true − reported| (half-steps): {mean:?}");
    for (i, m) in mean.iter().enumerate() {
        assert!(*m < 0.45, "joint {i}: mean |error| {m} half-steps");
    }
}

/// A sensor that never fires and keeps every pose it was asked about.
#[derive(Debug, Default)]
struct Witness {
    poses: std::sync::Arc<std::sync::Mutex<Vec<coincide_engine::FacePose>>>,
}

impl coincide_engine::PathSensor for Witness {
    fn first_change(
        &mut self,
        _fired: bool,
        path: &[coincide_engine::FacePose],
    ) -> Result<Option<usize>, RigError> {
        self.poses.lock().unwrap().extend_from_slice(path);
        Ok(None)
    }

    fn evaluations(&self) -> u64 {
        0
    }

    fn lockstep(
        self: Box<Self>,
        _clients: usize,
    ) -> Result<Vec<Box<dyn coincide_engine::PathSensor>>, Box<dyn coincide_engine::PathSensor>>
    {
        Err(self)
    }
}

fn roll(rig: &mut dyn Rig, half_steps: i64) -> Observation {
    let arm = ArmConfig::teachmover();
    rig.execute(&Request::Roll {
        delta_rad: arm.wrist.roll_half_steps_to_rad(half_steps),
    })
    .unwrap()
}

#[test]
fn the_stepped_roll_follows_its_motors_through_the_play() {
    let arm = ArmConfig::teachmover();
    let start = Joints::from_deg(-5.0, 34.0, 268.0);
    let mut rig = SteppedRig::new(
        arm.clone(),
        TargetDescriptor::teachmover_t(),
        IdealSensor::new(8.0),
        Actuators {
            roll_backlash_half_steps: 3,
            ..Actuators::default()
        },
        start,
    );
    let steps = |rad: f64| rad * arm.wrist.roll_half_steps_per_rad();
    // The play operator by hand (b = 3, the roll within [motor − 3, motor]): commanded
    // +10, −10, −10, +10 leave the roll at 7, 0, −10, −3 half-steps; the register counts
    // what was commanded: 10, 0, −10, 0.
    for (command, register, truth) in [(10, 10, 7), (-10, 0, 0), (-10, -10, -10), (10, 0, -3)] {
        let o = roll(&mut rig, command);
        let got = steps(o.roll_rad.unwrap());
        assert!((got - f64::from(register)).abs() < 1e-9, "register {got}");
        let t = steps(rig.truth_roll_rad());
        assert!(
            (t - f64::from(truth)).abs() < 1e-9,
            "truth {t}, want {truth}"
        );
        // The joints neither move nor count.
        assert_eq!(o.registers, Joints::default());
        assert_eq!(rig.truth_pose(), start);
    }
    // Past the limit (±360°): refused at the last half-step inside, named.
    let e = rig
        .execute(&Request::Roll {
            delta_rad: 400f64.to_radians(),
        })
        .unwrap_err();
    assert!(matches!(e, RigError::RollLimit { .. }), "{e}");
    assert!(e.to_string().contains("arm.wrist.roll_limits_deg"), "{e}");
    assert!(rig.truth_roll_rad().to_degrees() <= 360.0);
    assert!(rig.truth_roll_rad().to_degrees() > 359.0);
}

#[test]
fn the_stepped_roll_swings_an_offset_package_and_turns_its_baseline() {
    let arm = ArmConfig::teachmover();
    let start = Joints::from_deg(-5.0, 34.0, 268.0);
    let witness = Witness::default();
    let poses = witness.poses.clone();
    let offset = [1.2, -0.7];
    let mut rig =
        SteppedRig::with_sensor(arm.clone(), Box::new(witness), Actuators::default(), start)
            .unwrap()
            .with_mount_offset(offset)
            .unwrap();
    // 180° is 768.6 half-steps: 769 of them.
    let o = roll(&mut rig, 769);
    let roll_rad = 769.0 / 4.27f64.to_degrees();
    assert!((o.roll_rad.unwrap() - roll_rad).abs() < 1e-12);
    let path = poses.lock().unwrap().clone();
    // The start's pose without the offset, again with it, then one pose per half-step.
    assert_eq!(path.len(), 2 + 769);
    assert_eq!(path[0].world_mm, arm.sensor_world(&start));
    let face = arm.sensor_world(&start);
    let at = |p: &coincide_engine::FacePose, roll: f64| {
        // Closed form: the face below W plus the offset turned by waist + roll.
        let t = start.waist_rad + roll;
        let want = [
            face[0] + offset[0] * t.cos() - offset[1] * t.sin(),
            face[1] + offset[0] * t.sin() + offset[1] * t.cos(),
        ];
        assert!((p.world_mm[0] - want[0]).abs() < 1e-9, "{p:?} {want:?}");
        assert!((p.world_mm[1] - want[1]).abs() < 1e-9, "{p:?} {want:?}");
        assert_eq!(p.world_mm[2], face[2]);
        assert!((p.baseline_rad - t).abs() < 1e-12);
        assert_eq!(p.azimuth_rad, start.waist_rad);
    };
    at(&path[1], 0.0);
    at(&path[2], 1.0 / 4.27f64.to_degrees());
    let last = path.last().unwrap();
    at(last, roll_rad);
    // Near 180°: the centre has moved by about −2 × the offset.
    let first = path[1];
    let (s, c) = start.waist_rad.sin_cos();
    let world_offset = [c * offset[0] - s * offset[1], s * offset[0] + c * offset[1]];
    for (k, o) in world_offset.iter().enumerate() {
        let moved = last.world_mm[k] - first.world_mm[k];
        assert!((moved + 2.0 * o).abs() < 0.01, "{moved}");
    }
}

#[test]
fn the_analytic_rig_rolls_continuously_and_refuses_past_its_range() {
    let arm = ArmConfig::teachmover();
    let start = Joints::from_deg(-5.0, 34.0, 268.0);
    let mut rig = coincide_engine::AnalyticRig::new(
        arm,
        TargetDescriptor::teachmover_t(),
        IdealSensor::new(8.0),
        start,
    );
    let o = rig.execute(&Request::Roll { delta_rad: 0.3 }).unwrap();
    assert_eq!(o.roll_rad, Some(0.3));
    assert_eq!(rig.truth_roll(), Some(0.3));
    assert_eq!(o.registers, Joints::default());
    let e = rig.execute(&Request::Roll { delta_rad: 7.0 }).unwrap_err();
    assert!(matches!(e, RigError::RollLimit { .. }), "{e}");
    assert_eq!(rig.truth_roll(), Some(0.3), "nothing moved");
    let e = rig
        .execute(&Request::Roll {
            delta_rad: f64::NAN,
        })
        .unwrap_err();
    assert!(matches!(e, RigError::NotFinite { .. }), "{e}");
}
