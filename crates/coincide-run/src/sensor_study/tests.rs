#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::io::Write;

use coincide_sensor::{EdgeSurface, Uniform};

use super::*;
use crate::spec::Backend;

fn quiet<T>(run: impl FnOnce(&mut dyn Write, &mut dyn FnMut(u64, u64)) -> T) -> T {
    let mut calls = 0;
    let t = run(&mut std::io::sink(), &mut |_, _| calls += 1);
    assert!(calls > 0, "progress is reported");
    t
}

/// The CPU backend's curve is `coincide_sensor`'s direct evaluation, and its window
/// is the sensor's own: flux to 1e-9 relative, window ends to 1e-6 mm; the trigger
/// state coming down agrees with the window and the thresholds.
#[test]
fn curve_on_the_cpu_is_the_direct_evaluation() {
    let spec = CurveSpec {
        reflectance: 0.85,
        heights_mm: (0..12).map(|i| 1.5 + f64::from(i)).collect(),
        sensor: None,
        backend: Backend::Reference,
    };
    let c = quiet(|n, p| spec.run(false, n, p)).unwrap();
    let s = Sensor::new(SensorConfig::default()).unwrap();
    assert_eq!((c.v_on, c.v_off), (s.v_on(), s.v_off()));
    assert_eq!(c.points.len(), 12);
    for p in &c.points {
        let direct = s.flux_w(&SensorPose::at_height(p.height_mm), &Uniform(0.85));
        assert!(
            (p.flux_w - direct).abs() <= 1e-9 * direct.abs(),
            "{}: {} vs {direct}",
            p.height_mm,
            p.flux_w
        );
        assert_eq!(p.signal_v, s.signal_v(p.flux_w));
    }
    let [near, far] = c.window_mm.unwrap();
    let (n0, f0) = s.window_mm(0.85).unwrap();
    assert!((near - n0).abs() < 1e-6 && (far - f0).abs() < 1e-6);
    assert!(
        (far - 8.0).abs() < 1e-6,
        "calibrated to fire at 8 mm: {far}"
    );
    for p in &c.points {
        let h = p.height_mm;
        if h > far || p.signal_v < c.v_off {
            assert!(!p.fired, "{h} mm");
        } else if h >= near {
            assert!(p.fired, "{h} mm");
        }
    }
    assert!(c.points.iter().any(|p| p.fired) && c.points.iter().any(|p| !p.fired));
    assert_eq!(c.to_csv().lines().count(), 13);
    assert_eq!(c.to_string().lines().count(), 12 + 5);
    assert!(c.to_string().ends_with(" mm this surface reads dark)\n"));
    assert_eq!(c.figures()[0].series[0].points.len(), 12);
}

/// Each switch point lies within 1e-6 mm of where the direct evaluation's signal
/// crosses its threshold.
#[test]
fn edge_switch_points_are_the_threshold_crossings() {
    let spec = EdgeSpec {
        height_mm: 7.0,
        dark: 0.05,
        light: 0.85,
        positions_mm: (0..=16).map(|i| -4.0 + 0.5 * f64::from(i)).collect(),
        edge_angle_deg: 0.0,
        emitter: EdgeEmitter::Light,
        sensor: None,
        backend: Backend::Reference,
    };
    let e = quiet(|n, p| spec.run(false, n, p)).unwrap();
    let s = Sensor::new(SensorConfig::default()).unwrap();
    let surface = EdgeSurface {
        point: [0.0, 0.0],
        normal_deg: 0.0,
        dark: 0.05,
        light: 0.85,
    };
    let signal = |x: f64| s.signal_v(s.flux_w(&spec.pose(x), &surface));
    let on = e.switch_mm.dark_to_light.unwrap();
    let off = e.switch_mm.light_to_dark.unwrap();
    assert!(off < on, "hysteresis: off {off}, on {on}");
    assert!(signal(on - 1e-6) < e.v_on && signal(on + 1e-6) >= e.v_on);
    assert!(signal(off - 1e-6) < e.v_off && signal(off + 1e-6) >= e.v_off);
    assert!(!e.points[0].fired && e.points[16].fired && !e.points[0].fired_light_to_dark);
}

/// The package turned half round (`--emitter dark`) over an edge is the default
/// package over the mirrored edge: the flux at position x with the emitter on the
/// dark side equals the flux at −x with the emitter on the light side and the two
/// sides' reflectances swapped (the package is symmetric across its baseline).
#[test]
fn the_emitter_side_turns_the_package_half_round() {
    let spec = |emitter, dark, light| EdgeSpec {
        height_mm: 7.0,
        dark,
        light,
        positions_mm: (0..=8).map(|i| -4.0 + f64::from(i)).collect(),
        edge_angle_deg: 0.0,
        emitter,
        sensor: None,
        backend: Backend::Reference,
    };
    let turned = quiet(|n, p| spec(EdgeEmitter::Dark, 0.05, 0.85).run(false, n, p)).unwrap();
    let mirrored = quiet(|n, p| spec(EdgeEmitter::Light, 0.85, 0.05).run(false, n, p)).unwrap();
    let peak = turned.points.iter().map(|p| p.flux_w).fold(0.0, f64::max);
    for (a, b) in turned.points.iter().zip(mirrored.points.iter().rev()) {
        assert_eq!(a.position_mm, -b.position_mm);
        assert!(
            (a.flux_w - b.flux_w).abs() <= 1e-6 * peak,
            "at {} mm: {} vs {}",
            a.position_mm,
            a.flux_w,
            b.flux_w
        );
    }
    // And it is not the default orientation: the emitter's side matters.
    let default = quiet(|n, p| spec(EdgeEmitter::Light, 0.05, 0.85).run(false, n, p)).unwrap();
    let differs = turned
        .points
        .iter()
        .zip(&default.points)
        .any(|(a, b)| (a.flux_w - b.flux_w).abs() > 1e-3 * peak);
    assert!(
        differs,
        "the emitter side should change the flux near the edge"
    );
}

#[test]
fn out_of_range_input_is_bad_input_naming_the_option() {
    let curve = |reflectance, heights_mm: Vec<f64>| CurveSpec {
        reflectance,
        heights_mm,
        sensor: None,
        backend: Backend::Reference,
    };
    let scan = ScanSpec {
        artwork: None,
        inks: None,
        ink: "sepia".into(),
        paper: "paper".into(),
        surface: 0.5,
        from_mm: [0.0, 0.0],
        to_mm: [10.0, 0.0],
        step_mm: 1.0,
        height_mm: 7.0,
        emitter: ScanEmitter::Ahead,
        sensor: None,
        backend: Backend::Reference,
    };
    let fine_scan = ScanSpec {
        ink: "carbon-black".into(),
        ..scan.clone()
    };
    let tiny_step = ScanSpec {
        step_mm: 1e-6,
        ..fine_scan.clone()
    };
    for (e, needle) in [
        (curve(1.5, vec![5.0]).validate(), "--reflectance = 1.5"),
        (curve(0.85, vec![0.0, 1.0]).validate(), "--heights = 0"),
        (curve(0.85, vec![]).validate(), "--heights = 0 values"),
        (scan.validate(), "--ink = sepia: unknown ink 'sepia'"),
        (tiny_step.validate(), "--step = 0.000001"),
    ] {
        let e = e.unwrap_err();
        assert!(e.is_bad_input() && e.to_string().contains(needle), "{e}");
    }
    assert!(fine_scan.validate().is_ok());
}
