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

// The edge-integral method (the GPU's method over two-toned print, uniform planes and
// edges) against the fast method on the CPU (the same tables, f64) and the reference.

/// The T target at 300 dpi in carbon black on paper, paper beyond it: two-toned.
fn t_artwork() -> std::sync::Arc<ArtworkSurface> {
    let inks = Inks::default();
    std::sync::Arc::new(
        ArtworkSurface::new(
            render(&TargetDescriptor::teachmover_t(), 300.0).unwrap(),
            inks.get("carbon-black").unwrap(),
            inks.get("paper").unwrap(),
            inks.get("paper").unwrap(),
        )
        .unwrap(),
    )
}

/// Face centres over the T's outline: its sharpest corners, the middles of its longest
/// edges, and points 1.5 mm either side of them.
fn outline_points(art: &ArtworkSurface) -> Vec<[f64; 2]> {
    let outline = art.raster.ink_outline();
    let mut corners: Vec<(f64, [f64; 2])> = Vec::new();
    let mut edges: Vec<(f64, [f64; 2], [f64; 2])> = Vec::new();
    for l in &outline.loops {
        let n = l.len();
        for k in 0..n {
            let (a, b, c) = (l[(k + n - 1) % n], l[k], l[(k + 1) % n]);
            let (u, v) = ([b[0] - a[0], b[1] - a[1]], [c[0] - b[0], c[1] - b[1]]);
            let turn = (u[0] * v[1] - u[1] * v[0]).atan2(u[0] * v[0] + u[1] * v[1]);
            corners.push((turn.abs(), b));
            let len = v[0].hypot(v[1]);
            edges.push((len, b, [v[0] / len, v[1] / len]));
        }
    }
    corners.sort_by(|a, b| b.0.total_cmp(&a.0));
    edges.sort_by(|a, b| b.0.total_cmp(&a.0));
    let mut points: Vec<[f64; 2]> = Vec::new();
    for (_, p) in corners.iter().take(8) {
        if points
            .iter()
            .all(|q| (q[0] - p[0]).hypot(q[1] - p[1]) > 3.0)
        {
            points.push(*p);
        }
    }
    for (len, a, d) in edges.iter().take(3) {
        let m = [a[0] + 0.5 * len * d[0], a[1] + 0.5 * len * d[1]];
        // The normal: ink on the left of the direction of travel.
        for off in [-1.5, 0.0, 1.5] {
            points.push([m[0] - off * d[1], m[1] + off * d[0]]);
        }
    }
    points
}

const EDGE_HEIGHTS_MM: [f64; 7] = [3.0, 5.5, 8.0, 10.25, 14.0, 22.0, 37.0];
const AZIMUTHS_RAD: [f64; 5] = [0.0, 0.6, std::f64::consts::FRAC_PI_2, 3.0, 4.4];

/// (mean, worst) |a − b| as fractions of `peak`.
fn errors(a: &[f64], b: &[f64], peak: f64) -> (f64, f64) {
    let e: Vec<f64> = a.iter().zip(b).map(|(a, b)| (a - b).abs() / peak).collect();
    (
        e.iter().sum::<f64>() / e.len() as f64,
        e.iter().copied().fold(0.0, f64::max),
    )
}

/// The peak flux over paper from 2 to 16 mm.
fn paper_peak(config: &SensorConfig, paper: f64) -> f64 {
    flux_many(config, &heights(2.0, 16.0, 0.1), &Uniform(paper))
        .into_iter()
        .fold(0.0, f64::max)
}

#[test]
fn the_edge_method_over_the_t_matches_the_cpu_fast_method_and_the_reference() {
    let Some(r) = gpu_renderer("edge method over the T") else {
        return;
    };
    let mut gpu = gpu_backend(r);
    let mut cpu = FluxBackend::Cpu(Default::default());
    let config = SensorConfig::default();
    let art = t_artwork();
    let gpu_scene = gpu.prepare(Scene::Artwork(art.clone())).unwrap();
    let cpu_scene = cpu.prepare(Scene::Artwork(art.clone())).unwrap();
    assert!(
        gpu.method(&config, &gpu_scene).contains("edge integrals"),
        "{}",
        gpu.method(&config, &gpu_scene)
    );
    let points = outline_points(&art);
    assert!(points.len() >= 10, "{points:?}");
    let mut poses = Vec::new();
    for (i, p) in points.iter().enumerate() {
        for (j, h) in EDGE_HEIGHTS_MM.iter().enumerate() {
            for (k, b) in AZIMUTHS_RAD.iter().enumerate() {
                poses.push((
                    (i + j + k) % 3 == 0,
                    SensorPose {
                        xy_mm: *p,
                        height_mm: *h,
                        baseline_rad: *b,
                    },
                ));
            }
        }
    }
    let all: Vec<SensorPose> = poses.iter().map(|(_, p)| *p).collect();
    let peak = paper_peak(&config, art.paper);
    let g = gpu.flux(&config, &gpu_scene, &all).unwrap();
    let c = cpu.flux(&config, &cpu_scene, &all).unwrap();
    let (mean_c, worst_c) = errors(&g, &c, peak);
    // A third of the poses against the reference (it takes milliseconds a pose).
    let some: Vec<SensorPose> = poses.iter().filter(|(s, _)| *s).map(|(_, p)| *p).collect();
    let g_some: Vec<f64> = poses
        .iter()
        .zip(&g)
        .filter(|((s, _), _)| *s)
        .map(|(_, f)| *f)
        .collect();
    let reference = flux_many(&config, &some, &*art);
    let (mean_r, worst_r) = errors(&g_some, &reference, peak);
    eprintln!(
        "edge method over the T, {} poses vs cpu fast: mean {mean_c:.2e}, worst {worst_c:.2e} of peak; {} poses vs reference: mean {mean_r:.2e}, worst {worst_r:.2e} of peak",
        all.len(),
        some.len()
    );
    assert!(worst_c <= 1e-4, "vs cpu fast: worst {worst_c:.3e} of peak");
    assert!(mean_r <= 1e-3, "vs reference: mean {mean_r:.3e} of peak");
    assert!(worst_r <= 5e-3, "vs reference: worst {worst_r:.3e} of peak");
    // The poses see ink and paper both.
    let (lo, hi) = c
        .iter()
        .fold((f64::MAX, 0.0f64), |(lo, hi), f| (lo.min(*f), hi.max(*f)));
    assert!(hi > 0.5 * peak && lo < 0.3 * hi, "{lo:e} .. {hi:e}");
}

#[test]
fn the_edge_method_on_planes_and_edges_matches_the_cpu_fast_method_at_any_height() {
    let Some(r) = gpu_renderer("edge method, planes and edges") else {
        return;
    };
    let mut gpu = gpu_backend(r);
    let mut cpu = FluxBackend::Cpu(Default::default());
    let mut tilted = SensorConfig::default();
    tilted.optics.tilt_deg = [6.0, -4.0];
    for config in [SensorConfig::default(), tilted] {
        let peak = paper_peak(&config, 0.85);
        // Beyond the tables' heights (below 1 mm, above 64 mm) the reference answers on
        // both backends.
        let mut poses = heights(0.4, 70.0, 0.3);
        poses.push(SensorPose::at_height(0.0));
        for scene in [
            Scene::Uniform(0.85),
            Scene::Edge(EdgeSurface {
                point: [1.5, -0.7],
                normal_deg: 30.0,
                dark: 0.05,
                light: 0.85,
            }),
        ] {
            let moved: Vec<SensorPose> = poses
                .iter()
                .enumerate()
                .map(|(i, p)| SensorPose {
                    xy_mm: [1.5 + 0.4 * (i % 21) as f64 - 4.0, -0.7],
                    baseline_rad: 0.37 * i as f64,
                    ..*p
                })
                .collect();
            let gs = gpu.prepare(scene.clone()).unwrap();
            let cs = cpu.prepare(scene.clone()).unwrap();
            assert!(gpu.method(&config, &gs).contains("edge integrals"));
            let g = gpu.flux(&config, &gs, &moved).unwrap();
            let c = cpu.flux(&config, &cs, &moved).unwrap();
            let (mean, worst) = errors(&g, &c, peak);
            eprintln!(
                "edge method, {:?}, tilt {:?}: mean {mean:.2e}, worst {worst:.2e} of peak vs cpu fast",
                match scene {
                    Scene::Uniform(_) => "uniform",
                    _ => "edge",
                },
                config.optics.tilt_deg
            );
            assert!(worst <= 1e-4, "worst {worst:.3e} of peak");
        }
    }
}

#[test]
fn the_edge_method_handles_edges_far_from_the_origin_and_deep_on_either_side() {
    let Some(r) = gpu_renderer("edge method, far edges") else {
        return;
    };
    let mut gpu = gpu_backend(r);
    let config = SensorConfig::default();
    let edge = EdgeSurface {
        point: [400.0, -250.0],
        normal_deg: -75.0,
        dark: 0.05,
        light: 0.85,
    };
    let (s, c) = edge.normal_deg.to_radians().sin_cos();
    let poses: Vec<SensorPose> = (0..=60)
        .map(|i| {
            let d = -150.0 + 5.0 * f64::from(i) + if i == 30 { 0.4 } else { 0.0 };
            SensorPose {
                xy_mm: [
                    edge.point[0] + d * c - 90.0 * s,
                    edge.point[1] + d * s + 90.0 * c,
                ],
                height_mm: 5.0 + f64::from(i % 7) * 6.0,
                baseline_rad: 0.1 * f64::from(i),
            }
        })
        .collect();
    let scene = gpu.prepare(Scene::Edge(edge)).unwrap();
    let g = gpu.flux(&config, &scene, &poses).unwrap();
    let reference = flux_many(&config, &poses, &edge);
    let (mean, worst) = errors(&g, &reference, paper_peak(&config, 0.85));
    eprintln!("edge far away: mean {mean:.2e}, worst {worst:.2e} of peak vs reference");
    assert!(mean <= 1e-3 && worst <= 5e-3, "{mean:.3e} {worst:.3e}");
}

#[test]
fn greyscale_artwork_and_specular_print_keep_the_cell_method() {
    let Some(r) = gpu_renderer("cell method kept") else {
        return;
    };
    let mut gpu = gpu_backend(r);
    let config = SensorConfig::default();
    let mut glossy = SensorConfig::default();
    glossy.optics.specular.reflectance = 0.05;
    let art = t_artwork();
    let scene = gpu.prepare(Scene::Artwork(art.clone())).unwrap();
    let method = gpu.method(&glossy, &scene);
    assert!(
        method.contains("cells") && method.contains("specular"),
        "{method}"
    );
    // A grey ramp: not two-toned.
    let mut raster = art.raster.clone();
    let w = raster.width as usize;
    for (i, g) in raster.grey.iter_mut().enumerate() {
        *g = ((i % w) * 255 / w) as u8;
    }
    let grey = std::sync::Arc::new(ArtworkSurface::new(raster, 0.05, 0.85, 0.85).unwrap());
    let scene = gpu.prepare(Scene::Artwork(grey.clone())).unwrap();
    let method = gpu.method(&config, &scene);
    assert!(
        method.contains("cells") && method.contains("two-toned"),
        "{method}"
    );
    let poses = vec![SensorPose {
        xy_mm: [
            grey.raster.top_left_mm[0] + 30.0,
            grey.raster.top_left_mm[1] - 30.0,
        ],
        height_mm: 7.0,
        baseline_rad: 0.3,
    }];
    let g = gpu.flux(&config, &scene, &poses).unwrap();
    let c = flux_many(&config, &poses, &*grey);
    let peak = paper_peak(&config, 0.85);
    assert!(
        (g[0] - c[0]).abs() < TOLERANCE_OF_PEAK * peak,
        "{g:?} {c:?}"
    );
}

#[test]
fn a_batch_of_300000_edge_method_poses_comes_back_in_order() {
    let Some(r) = gpu_renderer("300,000-pose edge-method batch") else {
        return;
    };
    let mut gpu = gpu_backend(r);
    let config = SensorConfig::default();
    let scene = gpu.prepare(Scene::Uniform(0.85)).unwrap();
    // Several dispatches, each of more than one row of workgroups.
    let poses: Vec<SensorPose> = (0..300_000)
        .map(|i| SensorPose::at_height(3.0 + f64::from(i % 512) * 0.05))
        .collect();
    let all = gpu.flux(&config, &scene, &poses).unwrap();
    assert_eq!(all.len(), poses.len());
    for i in [
        0usize, 1, 511, 4097, 65_535, 131_073, 262_143, 262_144, 299_999,
    ] {
        let one = gpu.flux(&config, &scene, &poses[i..=i]).unwrap()[0];
        assert!(
            (all[i] - one).abs() <= 1e-6 * one,
            "pose {i}: {} vs {one}",
            all[i]
        );
        let same = i % 512 + 512 * ((i / 512 + 1) % (poses.len() / 512));
        assert!((all[i] - all[same]).abs() <= 1e-6 * one, "{i} vs {same}");
    }
}

#[test]
fn an_edge_shader_that_does_not_compile_is_an_error_not_a_panic() {
    let Some(r) = gpu_renderer("edge shader failure") else {
        return;
    };
    let broken = coincide_render::EDGE_FLUX_WGSL.replace("fn edge_flux_main", "fn edge_flux_main(");
    match coincide_render::EdgeFlux::with_source(r.context(), &broken) {
        Err(RenderError::Shader { message }) => assert!(!message.is_empty()),
        other => panic!("expected a shader error, got {other:?}"),
    }
}
