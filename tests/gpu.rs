//! The GPU renderer against the CPU reference: uniform planes, straight edges, the T
//! target artwork, trigger heights, batching, and its error paths. On lavapipe in CI.

use coincide_artwork::{render, ArtworkSurface, Inks};
use coincide_render::{FluxBackend, FluxRenderer, Print, RenderError, RenderSettings, Scene};
use coincide_sensor::{
    flux_many, flux_many_with, EdgeSurface, IntegratorSettings, Sensor, SensorConfig, SensorPose,
    Uniform,
};
use coincide_target::TargetDescriptor;
use coincide_tests::gpu_renderer;

/// The agreement the issue asks for: 0.5 % of the peak flux.
const TOLERANCE_OF_PEAK: f64 = 0.005;

fn heights(from: f64, to: f64, step: f64) -> Vec<SensorPose> {
    let n = ((to - from) / step).round() as usize;
    (0..=n)
        .map(|i| SensorPose::at_height(from + step * i as f64))
        .collect()
}

/// The largest |gpu − cpu| as a fraction of `peak`.
fn worst(gpu: &[f64], cpu: &[f64], peak: f64) -> f64 {
    gpu.iter()
        .zip(cpu)
        .map(|(g, c)| (g - c).abs() / peak)
        .fold(0.0, f64::max)
}

fn gpu_backend(r: FluxRenderer) -> FluxBackend {
    FluxBackend::Gpu(Box::new(r))
}

#[test]
fn uniform_plane_from_2_to_30_mm_agrees_with_the_cpu_reference() {
    let Some(r) = gpu_renderer("uniform plane") else {
        return;
    };
    let mut b = gpu_backend(r);
    for config in [SensorConfig::default(), {
        let mut c = SensorConfig::default();
        c.optics.tilt_deg = [6.0, -4.0];
        c.optics.specular.reflectance = 0.05;
        c
    }] {
        let poses = heights(2.0, 30.0, 0.5);
        let cpu = flux_many(&config, &poses, &Uniform(0.85));
        let scene = b.prepare(Scene::Uniform(0.85)).unwrap();
        let gpu = b.flux(&config, &scene, &poses).unwrap();
        let peak = cpu.iter().copied().fold(0.0, f64::max);
        let w = worst(&gpu, &cpu, peak);
        eprintln!(
            "uniform plane, tilt {:?}: worst {:.2e} of peak",
            config.optics.tilt_deg, w
        );
        assert!(w < TOLERANCE_OF_PEAK, "worst deviation {w:.3e} of the peak");
    }
}

#[test]
fn straight_edges_agree_with_the_cpu_reference() {
    let Some(r) = gpu_renderer("straight edges") else {
        return;
    };
    let mut b = gpu_backend(r);
    let config = SensorConfig::default();
    for (normal_deg, height) in [(0.0, 7.0), (30.0, 5.0), (180.0, 8.0), (-75.0, 6.0)] {
        let edge = EdgeSurface {
            point: [1.5, -0.7],
            normal_deg,
            dark: 0.05,
            light: 0.85,
        };
        let poses: Vec<SensorPose> = (0..=40)
            .map(|i| SensorPose {
                xy_mm: [1.5 - 8.0 + 0.4 * f64::from(i), -0.7 + 0.1 * f64::from(i)],
                height_mm: height,
                baseline_rad: 0.3,
            })
            .collect();
        let cpu = flux_many(&config, &poses, &edge);
        let scene = b.prepare(Scene::Edge(edge)).unwrap();
        let gpu = b.flux(&config, &scene, &poses).unwrap();
        let peak = flux_many(&config, &[SensorPose::at_height(height)], &Uniform(0.85))[0];
        let w = worst(&gpu, &cpu, peak);
        let coarse = flux_many_with(&config, &poses, &edge, &IntegratorSettings::coarse());
        let wc = worst(&coarse, &cpu, peak);
        eprintln!(
            "edge at {normal_deg}°, {height} mm: worst {w:.2e} of peak (coarse CPU {wc:.2e})"
        );
        assert!(
            wc < 1.5e-3,
            "the coarse CPU settings drift: {wc:.3e} of the peak"
        );
        assert!(
            w < TOLERANCE_OF_PEAK,
            "edge {normal_deg}°: {w:.3e} of the peak"
        );
    }
}

#[test]
fn twenty_poses_over_the_t_target_artwork_agree_with_the_cpu_reference() {
    let Some(r) = gpu_renderer("T target artwork") else {
        return;
    };
    let mut b = gpu_backend(r);
    let config = SensorConfig::default();
    let t = TargetDescriptor::teachmover_t();
    let inks = Inks::default();
    let art = std::sync::Arc::new(
        ArtworkSurface::new(
            render(&t, 300.0).unwrap(),
            inks.get("carbon-black").unwrap(),
            inks.get("paper").unwrap(),
            0.5,
        )
        .unwrap(),
    );
    // Poses along line A's edge, across the head and over the bare surface beyond.
    let [x0, x1, y0, y1] = coincide_artwork::target_bounds(&t);
    let poses: Vec<SensorPose> = (0..20)
        .map(|i| {
            let f = f64::from(i) / 19.0;
            SensorPose {
                xy_mm: [
                    x0 - 10.0 + (x1 - x0 + 20.0) * f,
                    y0 - 5.0 + (y1 - y0 + 10.0) * ((7.0 * f) % 1.0),
                ],
                height_mm: 4.0 + 6.0 * ((3.0 * f) % 1.0),
                baseline_rad: 2.0 * f,
            }
        })
        .collect();
    let cpu = flux_many(&config, &poses, &*art);
    let scene = b.prepare(Scene::Artwork(art.clone())).unwrap();
    let gpu = b.flux(&config, &scene, &poses).unwrap();
    let peak = flux_many(&config, &heights(4.0, 10.0, 0.5), &Uniform(0.85))
        .into_iter()
        .fold(0.0, f64::max);
    let w = worst(&gpu, &cpu, peak);
    let coarse = flux_many_with(&config, &poses, &*art, &IntegratorSettings::coarse());
    let wc = worst(&coarse, &cpu, peak);
    eprintln!("T artwork, 20 poses: worst {w:.2e} of peak (coarse CPU {wc:.2e})");
    assert!(
        wc < 1.5e-3,
        "the coarse CPU settings drift: {wc:.3e} of the peak"
    );
    assert!(w < TOLERANCE_OF_PEAK, "{w:.3e} of the peak");
    // The poses really see both ink and paper: the fluxes spread over most of the range.
    let (lo, hi) = cpu
        .iter()
        .fold((f64::MAX, 0.0f64), |(lo, hi), f| (lo.min(*f), hi.max(*f)));
    assert!(
        hi > 0.5 * peak && lo < 0.3 * hi,
        "poses see too little contrast: {lo:e} .. {hi:e}"
    );
}

#[test]
fn trigger_heights_agree_within_a_hundredth_of_a_millimetre() {
    let Some(r) = gpu_renderer("trigger heights") else {
        return;
    };
    let mut b = gpu_backend(r);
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
        let cpu = s.trigger_height_mm(rho).unwrap();
        let scene = b.prepare(Scene::Uniform(rho)).unwrap();
        let width = b.batch_width();
        let gpu = s
            .trigger_height_over(&SensorPose::at_height(0.0), width, |p| {
                b.flux(s.config(), &scene, p)
            })
            .unwrap()
            .unwrap();
        eprintln!("trigger height ρ {rho}, tilt {tilt:?}: cpu {cpu:.5} gpu {gpu:.5} mm");
        assert!((gpu - cpu).abs() < 0.01, "ρ {rho}: cpu {cpu} gpu {gpu}");
    }
}

#[test]
fn a_batch_of_65536_poses_matches_the_same_poses_one_at_a_time() {
    let Some(mut r) = gpu_renderer("65,536-pose batch") else {
        return;
    };
    // Few cells: this checks the batching (tiles, 2-D dispatch, order), not the accuracy.
    r.set_settings(RenderSettings { cells: 16 });
    let config = SensorConfig::default();
    let blank = r.blank().unwrap();
    let poses: Vec<SensorPose> = (0..65_536)
        .map(|i| SensorPose::at_height(3.0 + f64::from(i % 512) * 0.05))
        .collect();
    let all = r
        .flux(&config, &blank, Print::uniform(0.85), &poses)
        .unwrap();
    assert_eq!(all.len(), poses.len());
    for i in [0usize, 1, 511, 4097, 65_535] {
        let one = r
            .flux(&config, &blank, Print::uniform(0.85), &poses[i..=i])
            .unwrap()[0];
        assert!(
            (all[i] - one).abs() <= 1e-5 * one.abs(),
            "pose {i}: {} vs {one}",
            all[i]
        );
        // The batch is ordered: pose i and pose i + 512 are at the same height.
        if i + 512 < poses.len() {
            assert!((all[i] - all[i + 512]).abs() <= 1e-6 * one.abs());
        }
    }
}

#[test]
fn a_shader_that_does_not_compile_is_an_error_not_a_panic() {
    let Some(r) = gpu_renderer("shader failure") else {
        return;
    };
    drop(r);
    let ctx = coincide_render::GpuContext::new().unwrap();
    let broken = coincide_render::FLUX_WGSL.replace("fn flux_main", "fn flux_main(");
    match FluxRenderer::with_source(ctx, &broken) {
        Err(RenderError::Shader { message }) => assert!(!message.is_empty()),
        other => panic!("expected a shader error, got {other:?}"),
    }
}

#[test]
fn artwork_larger_than_the_adapter_allows_is_refused_with_the_limit() {
    let Some(r) = gpu_renderer("oversized artwork") else {
        return;
    };
    let max = r.context().limits.max_texture_dimension_2d;
    let grey = vec![255u8; (max as usize + 1) * 2];
    match r.upload(max + 1, 2, &grey, [0.0, 0.0], 0.1) {
        Err(e) => {
            let RenderError::BadArtwork {
                width_px,
                max_texture_px,
                ..
            } = &e
            else {
                panic!("expected a refusal of the artwork, got {e:?}")
            };
            assert_eq!((*width_px, *max_texture_px), (max + 1, max));
            let msg = e.to_string();
            assert!(
                msg.contains(&max.to_string()) && msg.contains("dpi"),
                "{msg}"
            )
        }
        other => panic!("expected a refusal, got {other:?}"),
    }
}

#[test]
fn a_lost_device_fails_the_batch_with_a_clear_error() {
    let Some(mut r) = gpu_renderer("lost device") else {
        return;
    };
    let blank = r.blank().unwrap();
    r.context().device.destroy();
    let got = r.flux(
        &SensorConfig::default(),
        &blank,
        Print::uniform(0.85),
        &[SensorPose::at_height(8.0)],
    );
    match got {
        Err(RenderError::DeviceLost { .. } | RenderError::Gpu { .. }) => {}
        other => panic!("expected an error, got {other:?}"),
    }
}

#[test]
fn sensor_curve_on_gpu_and_cpu_agree_and_the_json_names_the_backend() {
    if gpu_renderer("sensor curve --backend gpu").is_none() {
        return;
    }
    let run = |backend: &str| {
        let (code, out, err) = coincide_tests::coincide(&[
            "-v",
            "sensor",
            "curve",
            // Not 8.0 mm: there the signal is V_on exactly (the calibration), and a
            // relative difference of 1e-6 decides the state.
            "--heights",
            "2.1:30:0.5",
            "--backend",
            backend,
            "--format",
            "json",
        ]);
        assert_eq!(code, 0, "{err}");
        (
            serde_json::from_str::<serde_json::Value>(&out).unwrap(),
            err,
        )
    };
    let (cpu, _) = run("cpu");
    let (gpu, err) = run("gpu");
    assert!(
        err.contains("backend: gpu on"),
        "--verbose names the adapter: {err}"
    );
    assert_eq!(cpu["backend"]["name"], "cpu");
    assert!(cpu["backend"]["adapter"].is_null());
    assert_eq!(gpu["backend"]["name"], "gpu");
    assert!(gpu["backend"]["adapter"]["name"]
        .as_str()
        .is_some_and(|n| !n.is_empty()));
    let flux = |j: &serde_json::Value| -> Vec<f64> {
        j["points"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| p["flux_w"].as_f64().unwrap())
            .collect()
    };
    let (c, g) = (flux(&cpu), flux(&gpu));
    let peak = c.iter().copied().fold(0.0, f64::max);
    assert_eq!(c.len(), g.len());
    assert!(worst(&g, &c, peak) < TOLERANCE_OF_PEAK);
    for (wc, wg) in cpu["window_mm"]
        .as_array()
        .unwrap()
        .iter()
        .zip(gpu["window_mm"].as_array().unwrap())
    {
        assert!(
            (wc.as_f64().unwrap() - wg.as_f64().unwrap()).abs() < 0.01,
            "{wc} vs {wg}"
        );
    }
    // Both fire at the same heights coming down.
    let fired = |j: &serde_json::Value| -> Vec<bool> {
        j["points"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| p["fired"].as_bool().unwrap())
            .collect()
    };
    assert_eq!(fired(&cpu), fired(&gpu));
}
