//! The `cpu` backend (edge integrals of tabulated kernels) against the f64 reference
//! where the engine feels the difference: the heights at which the sensor fires over
//! paper, and the positions at which it switches across a straight edge and across the
//! T target's lines A and B, each within 0.01 mm of the reference's.

use std::sync::Arc;

use coincide_artwork::{render, ArtworkSurface, Inks};
use coincide_render::{Backend, FluxBackend, PreparedScene, Scene};
use coincide_sensor::{EdgeSurface, Sensor, SensorConfig, SensorPose};
use coincide_target::TargetDescriptor;

/// A path of poses by its parameter (mm), and a scan of it: from, to, step (mm).
type Path = dyn Fn(f64) -> SensorPose;
type Scan = (f64, f64, f64);

/// The agreement asked for in trigger heights and switch points (mm).
const TOLERANCE_MM: f64 = 0.01;

fn open(choice: Backend) -> FluxBackend {
    FluxBackend::open(choice).unwrap().0
}

/// Where along `pose_at(s)`, s in `[a, b]`, the noiseless signal crosses `threshold_v`
/// (one crossing in the bracket), to 1e-4 mm, on `backend`.
fn crossing(
    backend: &mut FluxBackend,
    scene: &PreparedScene,
    sensor: &Sensor,
    threshold_v: f64,
    pose_at: &dyn Fn(f64) -> SensorPose,
    [mut a, mut b]: [f64; 2],
) -> f64 {
    let mut signal = |s: f64| {
        let f = backend.flux(sensor.config(), scene, &[pose_at(s)]).unwrap()[0];
        sensor.signal_v(f) - threshold_v
    };
    let fa = signal(a);
    assert!(
        fa * signal(b) < 0.0,
        "no crossing of {threshold_v} V in [{a}, {b}]"
    );
    while b - a > 1e-4 {
        let m = 0.5 * (a + b);
        if (signal(m) < 0.0) == (fa < 0.0) {
            a = m;
        } else {
            b = m;
        }
    }
    0.5 * (a + b)
}

/// A bracket of width `step` around the first crossing of `threshold_v` along s from
/// `from` to `to`, found on the fast backend.
fn bracket(
    backend: &mut FluxBackend,
    scene: &PreparedScene,
    sensor: &Sensor,
    threshold_v: f64,
    pose_at: &dyn Fn(f64) -> SensorPose,
    (from, to, step): (f64, f64, f64),
) -> [f64; 2] {
    let n = ((to - from) / step).abs().round() as usize;
    let s: Vec<f64> = (0..=n)
        .map(|i| from + (to - from).signum() * step * i as f64)
        .collect();
    let poses: Vec<SensorPose> = s.iter().map(|&s| pose_at(s)).collect();
    let v: Vec<f64> = backend
        .flux(sensor.config(), scene, &poses)
        .unwrap()
        .into_iter()
        .map(|f| sensor.signal_v(f) - threshold_v)
        .collect();
    let i = (1..v.len())
        .find(|&i| v[i - 1] * v[i] <= 0.0)
        .unwrap_or_else(|| panic!("no crossing of {threshold_v} V from {from} to {to}"));
    let (p, q) = (s[i - 1], s[i]);
    [p.min(q), p.max(q)]
}

/// The same crossing on the reference and on the fast backend.
fn both(
    scene: Scene,
    sensor: &Sensor,
    threshold_v: f64,
    pose_at: &dyn Fn(f64) -> SensorPose,
    scan: (f64, f64, f64),
) -> (f64, f64) {
    let mut fast = open(Backend::Cpu);
    let fast_scene = fast.prepare(scene.clone()).unwrap();
    let mut reference = open(Backend::Reference);
    let reference_scene = reference.prepare(scene).unwrap();
    let br = bracket(&mut fast, &fast_scene, sensor, threshold_v, pose_at, scan);
    // Widened by a step either way: the two crossings lie within one.
    let br = [br[0] - scan.2, br[1] + scan.2];
    (
        crossing(
            &mut reference,
            &reference_scene,
            sensor,
            threshold_v,
            pose_at,
            br,
        ),
        crossing(&mut fast, &fast_scene, sensor, threshold_v, pose_at, br),
    )
}

#[test]
fn trigger_heights_over_paper_agree_with_the_reference_within_a_hundredth_of_a_millimetre() {
    let mut b = open(Backend::Cpu);
    let base = Sensor::new(SensorConfig::default()).unwrap();
    for (rho, tilt) in [
        (0.85, [0.0, 0.0]),
        (0.7, [0.0, 0.0]),
        (0.95, [10.0, 0.0]),
        (0.85, [0.0, 15.0]),
    ] {
        let mut c = SensorConfig::default();
        c.optics.tilt_deg = tilt;
        c.electronics.v_on = Some(base.v_on());
        c.electronics.v_off = Some(base.v_off());
        let s = Sensor::new(c).unwrap();
        let reference = s.trigger_height_mm(rho).unwrap();
        let scene = b.prepare(Scene::Uniform(rho)).unwrap();
        let width = b.batch_width();
        let fast = s
            .trigger_height_over(&SensorPose::at_height(0.0), width, |p| {
                b.flux(s.config(), &scene, p)
            })
            .unwrap()
            .unwrap();
        eprintln!(
            "trigger height ρ {rho}, tilt {tilt:?}: reference {reference:.5}, cpu {fast:.5} mm"
        );
        assert!(
            (fast - reference).abs() < TOLERANCE_MM,
            "ρ {rho}: reference {reference} cpu {fast}"
        );
    }
}

/// Both ends of the detection window over paper (the near end sets the sensing floor
/// the engine keeps step 2 above), on the fast method and on the reference.
#[test]
fn the_detection_window_agrees_with_the_reference_within_a_hundredth_of_a_millimetre() {
    let mut b = open(Backend::Cpu);
    let s = Sensor::new(SensorConfig::default()).unwrap();
    for rho in [0.75, 0.85, 0.95] {
        let reference = s.window_mm(rho).unwrap();
        let scene = b.prepare(Scene::Uniform(rho)).unwrap();
        let width = b.batch_width();
        let fast = s
            .window_over(&SensorPose::at_height(0.0), width, |p| {
                b.flux(s.config(), &scene, p)
            })
            .unwrap()
            .unwrap();
        eprintln!("window over ρ {rho}: reference {reference:?}, cpu {fast:?} mm");
        assert!(
            (fast.0 - reference.0).abs() < TOLERANCE_MM
                && (fast.1 - reference.1).abs() < TOLERANCE_MM,
            "ρ {rho}: reference {reference:?}, cpu {fast:?}"
        );
    }
}

/// Across a straight edge (carbon black on paper), the emitter on the light side and on
/// the dark side, at heights the engine's steps 1 and 2 use: where the signal crosses the
/// on and the off thresholds.
#[test]
fn switch_points_across_an_edge_agree_with_the_reference_within_a_hundredth_of_a_millimetre() {
    let sensor = Sensor::new(SensorConfig::default()).unwrap();
    let edge = EdgeSurface {
        point: [0.0, 0.0],
        normal_deg: 0.0,
        dark: 0.05,
        light: 0.85,
    };
    for (h, baseline) in [
        (7.0, 0.0),
        (7.0, std::f64::consts::PI),
        (6.0, 0.0),
        (7.7, 0.4),
    ] {
        for threshold in [sensor.v_on(), sensor.v_off()] {
            let pose_at = |x: f64| SensorPose {
                xy_mm: [x, 0.0],
                height_mm: h,
                baseline_rad: baseline,
            };
            let (reference, fast) = both(
                Scene::Edge(edge),
                &sensor,
                threshold,
                &pose_at,
                (6.0, -6.0, 0.25),
            );
            eprintln!(
                "edge at {h} mm, baseline {baseline:.2} rad, {threshold:.4} V: reference {reference:.4}, cpu {fast:.4} mm"
            );
            assert!(
                (fast - reference).abs() < TOLERANCE_MM,
                "{h} mm, {threshold} V: reference {reference}, cpu {fast}"
            );
        }
    }
}

/// Over the rendered T (300 dpi, as the simulation sees it): moving inward across line B
/// along the arm's plane, and turning across line A, at the trigger height and below.
#[test]
fn switch_points_over_the_t_artwork_agree_with_the_reference_within_a_hundredth_of_a_millimetre() {
    let sensor = Sensor::new(SensorConfig::default()).unwrap();
    let t = TargetDescriptor::teachmover_t();
    let inks = Inks::default();
    let paper = inks.get("paper").unwrap();
    let art = Arc::new(
        ArtworkSurface::new(
            render(&t, 300.0).unwrap(),
            inks.get("carbon-black").unwrap(),
            paper,
            paper,
        )
        .unwrap(),
    );
    // Line B (x = 140) crossed inward at y = −12 mm (the head beside the body, where the
    // arm's plane lies after the waist found line A), the emitter trailing (outward).
    let across_b = |x: f64| SensorPose {
        xy_mm: [x, -12.0],
        height_mm: 7.6,
        baseline_rad: 0.0,
    };
    // Line A (y = 0) crossed at x = 200 mm, turning toward the body, baseline radial.
    let across_a = |y: f64| SensorPose {
        xy_mm: [200.0, y],
        height_mm: 8.0,
        baseline_rad: 0.0,
    };
    let cases: [(&str, &Path, Scan); 2] = [
        ("line B", &across_b, (150.0, 136.0, 0.25)),
        ("line A", &across_a, (-8.0, 8.0, 0.25)),
    ];
    for (name, pose_at, scan) in cases {
        let (reference, fast) = both(
            Scene::Artwork(art.clone()),
            &sensor,
            sensor.v_off(),
            pose_at,
            scan,
        );
        eprintln!("{name}: reference {reference:.4}, cpu {fast:.4} mm");
        assert!(
            (fast - reference).abs() < TOLERANCE_MM,
            "{name}: reference {reference}, cpu {fast}"
        );
    }
}
