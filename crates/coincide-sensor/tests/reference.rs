//! The CPU reference integrator against independent references: the closed form, the
//! note's reference numbers, and a brute-force midpoint quadrature.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use coincide_sensor::{
    brute_force_flux, flux, Aperture, EdgeSurface, Sensor, SensorConfig, SensorPose, Uniform,
};

fn point_aperture() -> SensorConfig {
    let mut c = SensorConfig::default();
    c.receiver.aperture = Aperture::Point { radius_mm: 0.5 };
    c
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

#[test]
fn co_located_case_matches_the_closed_form() {
    // Emitter and a point receiver at the same place, both facing straight down:
    // Φ = 2 ρ I0 A / ((m + k + 5) h²).
    let mut c = point_aperture();
    c.geometry.emitter_position_mm = Some([0.0; 3]);
    c.geometry.receiver_position_mm = Some([0.0; 3]);
    c.geometry.emitter_axis = Some([0.0, 0.0, -1.0]);
    c.geometry.receiver_axis = Some([0.0, 0.0, -1.0]);
    c.emitter.cutoff_deg = 90.0;
    c.receiver.acceptance_deg = 90.0;
    let (i0, m, k, a) = (0.010, 20.0, 10.0, c.receiver.aperture.area_mm2());
    for (h, rho) in [(3.0, 0.9), (8.0, 0.9), (20.0, 0.5)] {
        let closed = 2.0 * rho * i0 * a / ((m + k + 5.0) * h * h);
        let got = flux(&c, &SensorPose::at_height(h), &Uniform(rho));
        assert!(
            rel(got, closed) < 2e-4,
            "h = {h}: {got} W vs closed form {closed} W"
        );
    }
}

#[test]
fn reference_sensor_matches_the_notes_numbers() {
    // shared/notes/sensor-physics.md, point aperture, ρ = 0.9 (nW, 4 digits).
    let c = point_aperture();
    let table = [
        (4.0, 4055.0),
        (6.0, 6555.0),
        (8.0, 5261.0),
        (10.0, 3676.0),
        (12.0, 2552.0),
        (15.0, 1552.0),
        (20.0, 787.0),
    ];
    for (h, nw) in table {
        let got = 1e9 * flux(&c, &SensorPose::at_height(h), &Uniform(0.9));
        assert!(
            rel(got, nw) < 1e-3,
            "h = {h} mm: {got:.1} nW vs the note's {nw} nW"
        );
    }
}

#[test]
fn disk_aperture_differs_from_the_point_by_about_one_percent_above_4_mm() {
    // The note says "under 1 % for h ≥ 4 mm"; with the disk perpendicular to the
    // receiver's axis this model gives 1.2 % at 4 mm and under 1 % from 5 mm.
    let disk = SensorConfig::default();
    let point = point_aperture();
    for (h, bound) in [(4.0, 0.015), (5.0, 0.01), (8.0, 0.01), (15.0, 0.01)] {
        let p = SensorPose::at_height(h);
        let (d, q) = (
            flux(&disk, &p, &Uniform(0.9)),
            flux(&point, &p, &Uniform(0.9)),
        );
        assert!(rel(d, q) < bound, "h = {h}: disk {d}, point {q}");
    }
}

#[test]
fn uniform_plane_matches_brute_force() {
    let c = point_aperture();
    for h in [4.0, 8.0, 15.0] {
        let p = SensorPose::at_height(h);
        let w = 2.2 * h + 6.0;
        let brute = brute_force_flux(&c, &p, &Uniform(0.85), [-w, w, -w, w], 1600);
        let got = flux(&c, &p, &Uniform(0.85));
        assert!(
            rel(got, brute) < 2e-4,
            "h = {h}: {got} vs brute force {brute}"
        );
    }
}

#[test]
fn straight_edges_match_brute_force() {
    // The edge on a cell boundary of the brute-force grid, so that its cells are uniform.
    let c = point_aperture();
    for (h, edge_x) in [(6.0, -2.0), (6.0, 0.0), (10.0, 1.5), (10.0, 4.0)] {
        let p = SensorPose::at_height(h);
        let surface = EdgeSurface {
            point: [edge_x, 0.0],
            normal_deg: 0.0,
            dark: 0.05,
            light: 0.85,
        };
        let w = 2.2 * h + 6.0;
        let brute = brute_force_flux(&c, &p, &surface, [edge_x - w, edge_x + w, -w, w], 1600);
        let got = flux(&c, &p, &surface);
        assert!(
            rel(got, brute) < 2e-4,
            "h = {h}, edge at {edge_x}: {got} vs brute force {brute}"
        );
    }
}

#[test]
fn flux_is_linear_in_reflectance() {
    let c = SensorConfig::default();
    let p = SensorPose::at_height(7.0);
    let f9 = flux(&c, &p, &Uniform(0.9));
    let f3 = flux(&c, &p, &Uniform(0.3));
    assert!(rel(f3, f9 / 3.0) < 1e-12);
}

#[test]
fn mirroring_the_sensor_about_a_vertical_plane_keeps_the_flux() {
    let mut a = SensorConfig::default();
    a.optics.tilt_deg = [6.0, 3.0];
    let mut b = a.clone();
    b.optics.tilt_deg = [-6.0, 3.0]; // mirrored about the vertical plane of the baseline
    let p = SensorPose {
        xy_mm: [3.0, -2.0],
        height_mm: 9.0,
        baseline_rad: 0.7,
    };
    let (fa, fb) = (flux(&a, &p, &Uniform(0.8)), flux(&b, &p, &Uniform(0.8)));
    // Equal to the quadrature's accuracy (its panel grid is not mirror symmetric).
    assert!(rel(fa, fb) < 1e-6, "{fa} vs {fb}");
    assert!(
        rel(fa, flux(&SensorConfig::default(), &p, &Uniform(0.8))) > 1e-3,
        "the tilt matters"
    );
}

#[test]
fn black_never_fires_and_white_fires_at_the_calibrated_height() {
    let s = Sensor::new(SensorConfig::default()).unwrap();
    assert_eq!(s.window_mm(0.05), None, "carbon black must never fire");
    let h = s.trigger_height_mm(0.85).unwrap();
    assert!((h - 8.0).abs() < 0.01, "trigger height {h} mm");
    let (near, far) = s.window_mm(0.85).unwrap();
    // Converging optics: below the near end white paper no longer fires.
    assert!(
        near > 2.0 && near < 6.0 && far > 7.99,
        "window {near}..{far} mm"
    );
}

#[test]
fn a_darker_background_lowers_the_trigger_height_and_grey_never_fires() {
    let s = Sensor::new(SensorConfig::default()).unwrap();
    let h_light_grey = s.trigger_height_mm(0.75).unwrap();
    let h_white = s.trigger_height_mm(0.95).unwrap();
    assert!(
        h_light_grey < 8.0 && h_white > 8.0,
        "{h_light_grey} {h_white}"
    );
    // The peak flux is only 1.25 × the flux at 8 mm: a 0.6 grey never reaches V_on.
    assert_eq!(s.window_mm(0.6), None);
}

#[test]
fn gloss_adds_flux() {
    let matte = SensorConfig::default();
    let mut glossy = matte.clone();
    glossy.optics.specular.reflectance = 0.05;
    let p = SensorPose::at_height(10.0);
    assert!(flux(&glossy, &p, &Uniform(0.5)) > flux(&matte, &p, &Uniform(0.5)));
}

#[test]
fn non_physical_optics_are_named() {
    let mut c = SensorConfig::default();
    c.emitter.exponent = -1.0;
    let m = c.validate().unwrap_err().to_string();
    assert!(m.contains("sensor.emitter.exponent = -1"), "{m}");
    let mut c = SensorConfig::default();
    c.receiver.acceptance_deg = 95.0;
    let m = c.validate().unwrap_err().to_string();
    assert!(
        m.contains("sensor.receiver.acceptance_deg = 95: must lie in (0, 90]"),
        "{m}"
    );
}

#[test]
fn noise_is_seeded_repeatable_and_of_the_stated_size() {
    let mut c = SensorConfig::default();
    c.electronics.noise_v_rms = 0.01;
    let draw = |c: &SensorConfig| {
        let mut s = Sensor::new(c.clone()).unwrap();
        (0..2000)
            .map(|_| s.noisy_signal_v(1e-6))
            .collect::<Vec<f64>>()
    };
    let a = draw(&c);
    assert_eq!(a, draw(&c), "same seed, same noise, bit for bit");
    c.electronics.seed = 2;
    assert_ne!(a, draw(&c), "another seed, other noise");
    let clean = Sensor::new(SensorConfig::default()).unwrap().signal_v(1e-6);
    let n = a.len() as f64;
    let mean = a.iter().sum::<f64>() / n;
    let rms = (a.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt();
    // 2000 draws: the mean within 4σ/√n, the RMS within 10 %.
    assert!(
        (mean - clean).abs() < 4.0 * 0.01 / n.sqrt(),
        "{mean} vs {clean}"
    );
    assert!((rms - 0.01).abs() < 1e-3, "{rms}");
}
