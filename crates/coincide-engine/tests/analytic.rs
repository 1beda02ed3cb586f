//! The engine against the analytic rig (root finding on the kinematics), checked against
//! the report's closed-form model and its stated properties.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers fail loudly by design

use coincide_arm::{ArmConfig, Joints};
use coincide_engine::{
    run, AnalyticRig, Engine, EngineConfig, EngineError, Event, Geometry, IdealSensor, Observation,
    Outcome, Phase, Request, Rig, RigError, RunError,
};
use coincide_target::TargetDescriptor;

struct Run {
    result: Result<Outcome, RunError>,
    events: Vec<Event>,
}

impl Run {
    fn outcome(&self) -> &Outcome {
        self.result.as_ref().unwrap()
    }
    fn final_truth(&self) -> Joints {
        self.events.last().unwrap().truth.unwrap()
    }
    fn step2_truths(&self) -> Vec<Joints> {
        self.events
            .iter()
            .filter(|e| matches!(e.phase, Phase::Step2(_)))
            .map(|e| e.truth.unwrap())
            .collect()
    }
}

fn run_on(target: TargetDescriptor, start: Joints, config: EngineConfig) -> Run {
    let arm = ArmConfig::teachmover();
    let sensor = IdealSensor::new(config.trigger_height_mm);
    let mut rig = AnalyticRig::new(arm.clone(), target.clone(), sensor, start);
    let mut engine = Engine::new(arm, &TargetDescriptor::teachmover_t(), config, start).unwrap();
    let mut events = Vec::new();
    let result = run(&mut engine, &mut rig, |e| events.push(e.clone()));
    Run { result, events }
}

fn run_from(start: Joints, config: EngineConfig) -> Run {
    run_on(TargetDescriptor::teachmover_t(), start, config)
}

fn default_start() -> Joints {
    Joints::from_deg(-8.0, 38.0, 280.0)
}

const DELTA: f64 = 5.0; // the default waist offset δ, degrees

fn k_eff() -> f64 {
    140.0 / DELTA.to_radians().cos()
}

#[test]
fn every_step2_ends_on_line_b_at_k_over_cos_delta() {
    let r = run_from(default_start(), EngineConfig::default());
    let arm = ArmConfig::teachmover();
    let truths = r.step2_truths();
    assert_eq!(truths.len(), 4, "cycles 0..=3 each end with a step 2");
    for t in truths {
        let x = arm.wrist(&t).radial_mm;
        assert!(
            (x - k_eff()).abs() < 1e-9,
            "X = {x} mm, line B at {} mm",
            k_eff()
        );
        assert!((t.waist_rad + DELTA.to_radians()).abs() < 1e-12);
    }
    assert!((r.outcome().line_b_radial_mm - k_eff()).abs() < 1e-12);
}

#[test]
fn engine_and_closed_form_model_agree_cycle_by_cycle() {
    // The rig finds crossings by bisection on the kinematics; the model uses eq. 3-1..3-3.
    let start = default_start();
    let r = run_from(start, EngineConfig::default());
    let arm = ArmConfig::teachmover();
    let g = Geometry::new(&arm, k_eff(), 117.0);
    let model = g.iterate(start.elbow_rad, 5f64.to_radians(), 3).unwrap();
    for (truth, m) in r.step2_truths().iter().zip(&model) {
        let y = arm.wrist(truth).height_mm;
        assert!(
            (y - m.y_g_mm).abs() < 1e-9,
            "engine {y} mm, model {} mm",
            m.y_g_mm
        );
    }
}

#[test]
fn final_pose_is_the_fixed_point_within_a_micron_after_three_cycles() {
    let r = run_from(default_start(), EngineConfig::default());
    let arm = ArmConfig::teachmover();
    let w = arm.wrist(&r.final_truth());
    let o = r.outcome();
    assert!((w.radial_mm - o.wrist.radial_mm).abs() < 1e-9);
    assert!(
        (w.height_mm - o.wrist.height_mm).abs() < 1e-3,
        "{} vs {}",
        w.height_mm,
        o.wrist.height_mm
    );
    // Offsets turn the final registers into the work-space pose.
    let ws = o.registers + o.offsets;
    assert!((ws.shoulder_rad - o.pose.shoulder_rad).abs() < 1e-15);
    // The waist registers count from the start: -8° to line A (0°), back by δ = 5°.
    assert!((o.registers.waist_rad - 3f64.to_radians()).abs() < 1e-9);
}

fn final_heights(cycles: u32) -> Vec<f64> {
    let arm = ArmConfig::teachmover();
    // B_o with a 1 mm clearance is 16.1°, so up to 286°; below 268° the hand cannot
    // start beyond line B at all with the report's geometry.
    [269.0, 272.0, 276.0, 280.0, 284.0]
        .iter()
        .map(|b: &f64| {
            // The shoulder for a 20 mm start height at this elbow angle.
            let a = Geometry::new(&arm, 0.0, 129.0)
                .step1(b.to_radians())
                .unwrap()
                .to_degrees();
            let cfg = EngineConfig {
                cycles,
                ..Default::default()
            };
            let r = run_from(Joints::from_deg(-8.0, a, *b), cfg);
            assert!(r.result.is_ok(), "start B = {b}°: {:?}", r.result);
            arm.wrist(&r.final_truth()).height_mm
        })
        .collect()
}

fn spread(v: &[f64]) -> f64 {
    v.iter().cloned().fold(f64::MIN, f64::max) - v.iter().cloned().fold(f64::MAX, f64::min)
}

#[test]
fn fixed_point_does_not_depend_on_the_start_elbow_within_the_tolerance() {
    // Three cycles: a few micrometres at the edge of the tolerance (Figure 7's message).
    let three = final_heights(3);
    assert!(spread(&three) < 5e-3, "after 3 cycles: {three:?}");
    // Six cycles: the start is forgotten to within 10 nm.
    let six = final_heights(6);
    assert!(spread(&six) < 1e-5, "after 6 cycles: {six:?}");
}

#[test]
fn the_result_does_not_depend_on_a_r() {
    // A_r = 0 included: the engine then lifts the sensor clear before each step 1.
    let arm = ArmConfig::teachmover();
    let ys: Vec<f64> = [0.0, 1.5, 2.0, 4.0, 8.0]
        .iter()
        .map(|a_r| {
            let cfg = EngineConfig {
                back_rotation_shoulder_deg: *a_r,
                ..Default::default()
            };
            let r = run_from(default_start(), cfg);
            arm.wrist(&r.final_truth()).height_mm
        })
        .collect();
    for y in &ys {
        assert!((y - ys[0]).abs() < 1e-9, "{ys:?}");
    }
}

#[test]
fn b_r_zero_does_not_converge_the_hand_stays_at_the_first_b_g() {
    // With a pure shoulder back rotation, step 2 left W below D exactly on line B; the
    // shoulder's lift moves the sensor inward over the head, and step 1 brings it back
    // out, firing on the edge at the very point step 2 ended: nothing moves on.
    let cfg = EngineConfig {
        back_rotation_elbow_deg: 0.0,
        ..Default::default()
    };
    let r = run_from(default_start(), cfg);
    assert!(r.result.is_ok(), "{:?}", r.result);
    let arm = ArmConfig::teachmover();
    let heights: Vec<f64> = r
        .step2_truths()
        .iter()
        .map(|t| arm.wrist(t).height_mm)
        .collect();
    for y in &heights {
        assert!((y - heights[0]).abs() < 1e-9, "step-2 heights {heights:?}");
    }
    // ...and that is far from where the procedure with B_r = 5° converges.
    let fixed = Geometry::new(&arm, k_eff(), 117.0)
        .fixed_point(5f64.to_radians())
        .unwrap();
    assert!(
        (heights[0] - fixed.y_g_mm).abs() > 0.5,
        "{} vs {}",
        heights[0],
        fixed.y_g_mm
    );
}

/// A rig whose sensor output sticks on after `after` requests.
struct StuckFired {
    inner: AnalyticRig,
    after: usize,
    seen: usize,
}

impl Rig for StuckFired {
    fn execute(&mut self, request: &Request) -> Result<Observation, RigError> {
        let mut obs = self.inner.execute(request)?;
        self.seen += 1;
        obs.fired |= self.seen > self.after;
        Ok(obs)
    }
}

#[test]
fn step1_already_fired_is_refused_with_the_arm_left_where_it_is() {
    let arm = ArmConfig::teachmover();
    let target = TargetDescriptor::teachmover_t();
    let start = default_start();
    let inner = AnalyticRig::new(arm.clone(), target.clone(), IdealSensor::new(8.0), start);
    // Stuck on after the first step 2 (request 8): the back rotation cannot clear it.
    let mut rig = StuckFired {
        inner,
        after: 8,
        seen: 0,
    };
    let mut engine = Engine::new(arm, &target, EngineConfig::default(), start).unwrap();
    let mut phases = Vec::new();
    let err = run(&mut engine, &mut rig, |e| phases.push(e.phase)).unwrap_err();
    assert!(
        matches!(
            err,
            RunError::Engine(EngineError::AlreadyFired {
                phase: Phase::Step1(1)
            })
        ),
        "{err:?} after {phases:?}"
    );
    assert_eq!(
        phases.last(),
        Some(&Phase::Lift(1)),
        "it tried to lift clear first"
    );
}

#[test]
fn a_start_beyond_the_tolerance_is_refused_before_any_motion() {
    let arm = ArmConfig::teachmover();
    let g = Geometry::new(&arm, 0.0, 129.0);
    let a = g.step1(290f64.to_radians()).unwrap().to_degrees();
    let r = run_from(Joints::from_deg(-8.0, a, 290.0), EngineConfig::default());
    assert_eq!(r.events.len(), 1, "only the start was read");
    match r.result {
        Err(RunError::Engine(e @ EngineError::StartOutsideTolerance { .. })) => {
            assert!(e.is_bad_input());
            let msg = e.to_string();
            assert!(
                msg.contains("B_o = 16.13") && msg.contains("17.25°") && msg.contains("-2.72 mm"),
                "{msg}"
            );
        }
        other => panic!("expected a tolerance error, got {other:?}"),
    }
}

#[test]
fn without_the_safety_check_the_rig_crashes() {
    // Disable the engine's clearance: the rig reports the collision the check prevents.
    let cfg = EngineConfig {
        min_clearance_mm: -1000.0,
        ..Default::default()
    };
    let arm = ArmConfig::teachmover();
    let g = Geometry::new(&arm, 0.0, 129.0);
    let a = g.step1(292f64.to_radians()).unwrap().to_degrees();
    let r = run_from(Joints::from_deg(-8.0, a, 292.0), cfg);
    match r.result {
        Err(RunError::Rig {
            source: RigError::Collision { height_mm, .. },
            ..
        }) => {
            assert!(height_mm < 0.0)
        }
        other => panic!("expected a collision, got {other:?}"),
    }
}

#[test]
fn start_checks_name_what_is_wrong() {
    let cases = [
        (Joints::from_deg(8.0, 38.0, 280.0), "side of line A"),
        (Joints::from_deg(-8.0, 60.0, 280.0), "sensor face"),
        (Joints::from_deg(-120.0, 38.0, 280.0), "waist"),
    ];
    for (start, needle) in cases {
        let r = run_from(start, EngineConfig::default());
        let e = r.result.unwrap_err().to_string();
        assert!(e.contains(needle), "{e}");
    }
}

#[test]
fn precise_waist_procedure_finds_the_same_line_a() {
    let cfg = EngineConfig {
        precise_waist: true,
        ..Default::default()
    };
    let r = run_from(default_start(), cfg);
    let phases: Vec<Phase> = r.events.iter().map(|e| e.phase).collect();
    assert!(phases.contains(&Phase::PreciseElbowToHead));
    let t = r.final_truth();
    assert!((t.waist_rad + DELTA.to_radians()).abs() < 1e-12);
}

#[test]
fn precise_waist_narrows_the_spread_from_a_misplaced_line_a() {
    // Line A 1 mm off the waist axis: the waist angle found depends on the radius.
    let mut misplaced = TargetDescriptor::teachmover_t();
    misplaced.line_a.e_mm = 1.0;
    let spread = |precise: bool| {
        let waists: Vec<f64> = [276.0, 284.0]
            .iter()
            .map(|b| {
                let arm = ArmConfig::teachmover();
                let g = Geometry::new(&arm, 0.0, 129.0);
                let a = g.step1(f64::to_radians(*b)).unwrap().to_degrees();
                let cfg = EngineConfig {
                    precise_waist: precise,
                    ..Default::default()
                };
                let r = run_on(misplaced.clone(), Joints::from_deg(-8.0, a, *b), cfg);
                assert!(r.result.is_ok(), "{:?}", r.result);
                r.final_truth().waist_rad
            })
            .collect();
        (waists[0] - waists[1]).abs()
    };
    let plain = spread(false);
    let precise = spread(true);
    assert!(plain > 1e-5, "plain spread {plain} rad");
    assert!(
        precise < 0.2 * plain,
        "precise {precise} rad vs plain {plain} rad"
    );
}

/// A sensor that switches off the report's lines: it fires 0.6 mm above the trigger
/// height, releases 0.8 mm before W reaches line A and 1.2 mm (along the arm's plane)
/// outside line B. On the analytic rig that is the ideal sensor over a target whose
/// line A is 0.8 mm further toward the free side and whose line B is 1.2 cos δ mm
/// further out, seen by an engine that is told the nominal target.
fn run_offset_sensor(model: coincide_engine::EdgeModel) -> (Run, ArmConfig) {
    let arm = ArmConfig::teachmover();
    let mut shifted = TargetDescriptor::teachmover_t();
    shifted.line_a.e_mm -= 0.8;
    shifted.line_b.k_mm += 1.2 * DELTA.to_radians().cos();
    let config = EngineConfig {
        edge_model: model,
        ..EngineConfig::default()
    };
    let sensor = IdealSensor::new(config.trigger_height_mm + 0.6);
    let start = default_start();
    let mut rig = AnalyticRig::new(arm.clone(), shifted, sensor, start);
    let nominal = TargetDescriptor::teachmover_t();
    let mut engine = Engine::new(arm.clone(), &nominal, config, start).unwrap();
    let mut events = Vec::new();
    let result = run(&mut engine, &mut rig, |e| events.push(e.clone()));
    (Run { result, events }, arm)
}

fn offset_model() -> coincide_engine::EdgeModel {
    coincide_engine::EdgeModel {
        source: "test".into(),
        waist_offset_deg: Some(DELTA),
        trigger_height_offset_mm: 0.6,
        face_heights_mm: vec![4.0, 12.0],
        line_a_mm: vec![0.8, 0.8],
        line_b_mm: vec![1.2, 1.2],
        // The analytic rig's seeks are continuous; it has no play.
        seek_step_half_steps: 0.0,
        takeup_deg: 0.0,
        signal_thresholds_v: None,
    }
}

#[test]
fn with_the_edge_model_the_reported_pose_is_where_an_offset_sensor_really_ends() {
    let (without, arm) = run_offset_sensor(coincide_engine::EdgeModel::none());
    let (with, _) = run_offset_sensor(offset_model());
    let err = |r: &Run| {
        let truth = arm.wrist(&r.final_truth());
        let said = r.outcome().wrist;
        let waist_mm = (r.final_truth().waist_rad - r.outcome().pose.waist_rad) * truth.radial_mm;
        [
            truth.radial_mm - said.radial_mm,
            truth.height_mm - said.height_mm,
            waist_mm,
        ]
    };
    let (e0, e1) = (err(&without), err(&with));
    eprintln!("without the model: {e0:?} mm; with it: {e1:?} mm");
    // Without it the engine is off by about the offsets it does not know.
    assert!(
        e0[0].abs() > 0.5 && e0[1].abs() > 0.3 && e0[2].abs() > 0.5,
        "{e0:?}"
    );
    // With it, by the analytic rig's root finding and the cycles' convergence only.
    for (i, e) in e1.iter().enumerate() {
        assert!(e.abs() < 2e-3, "component {i}: {e} mm");
    }
}

#[test]
fn an_all_zero_edge_model_changes_nothing_in_any_request_or_result() {
    let zero = coincide_engine::EdgeModel {
        trigger_height_offset_mm: 0.0,
        line_a_mm: vec![0.0, 0.0],
        line_b_mm: vec![0.0, 0.0],
        ..offset_model()
    };
    for start in [default_start(), Joints::from_deg(-12.0, 36.0, 276.0)] {
        let plain = run_from(start, EngineConfig::default());
        let zeroed = run_from(
            start,
            EngineConfig {
                edge_model: zero.clone(),
                ..EngineConfig::default()
            },
        );
        assert_eq!(plain.events.len(), zeroed.events.len());
        for (a, b) in plain.events.iter().zip(&zeroed.events) {
            assert_eq!(a.request, b.request);
            assert_eq!(a.observation, b.observation);
            assert_eq!(a.truth, b.truth);
        }
        let (a, b) = (plain.outcome(), zeroed.outcome());
        assert_eq!(a.pose, b.pose);
        assert_eq!(a.offsets, b.offsets);
        assert_eq!(a.wrist, b.wrist);
    }
}
