use super::*;
use crate::{flux, Surface};

/// A T of ink, as one counter-clockwise loop: the head [130, 140] × [−20, 20] and
/// the body [60, 130] × [−6, 6] (mm).
fn t_outline() -> InkOutline {
    InkOutline {
        loops: vec![vec![
            [60.0, -6.0],
            [130.0, -6.0],
            [130.0, -20.0],
            [140.0, -20.0],
            [140.0, 20.0],
            [130.0, 20.0],
            [130.0, 6.0],
            [60.0, 6.0],
        ]],
    }
}

struct Print<'a> {
    ink: &'a InkOutline,
    ink_reflectance: f64,
    paper_reflectance: f64,
}

impl Surface for Print<'_> {
    fn reflectance(&self, xy: [f64; 2]) -> f64 {
        if self.ink.contains(xy) {
            self.ink_reflectance
        } else {
            self.paper_reflectance
        }
    }
}

#[test]
fn the_outline_has_the_t_s_area_and_knows_its_inside() {
    let t = t_outline();
    assert!((t.area_mm2() - (10.0 * 40.0 + 70.0 * 12.0)).abs() < 1e-9);
    assert!(t.contains([135.0, 0.0]) && t.contains([100.0, 5.9]));
    assert!(!t.contains([100.0, 6.1]) && !t.contains([141.0, 0.0]));
}

/// Against the f64 reference over the same polygon (point-in-polygon reflectance):
/// at edges, at the head's corners, along and across the baseline, heights 3 to
/// 37 mm. Within 0.1 % of the peak flux on average and 0.5 % at worst; the prepared
/// outline (tiles of clipped windows) gives the unprepared one's answer.
#[test]
fn the_edge_integrals_match_the_reference_within_the_stated_bound() {
    let config = SensorConfig::default();
    let fast = FastFlux::new(&config, 2.0, 40.0).unwrap();
    let ink = t_outline();
    let prepared = fast.prepare(&ink);
    let print = Print {
        ink: &ink,
        ink_reflectance: 0.05,
        paper_reflectance: 0.85,
    };
    let peak = (20..=160)
        .map(|k| fast.uniform_w(0.1 * f64::from(k)).unwrap())
        .fold(0.0, f64::max)
        * 0.85;
    let mut worst: f64 = 0.0;
    let mut sum = 0.0;
    let mut n = 0;
    for (x, y) in [
        (140.0, 0.0),
        (141.5, 0.0),
        (138.5, 3.0),
        (140.0, 20.0),
        (139.0, -19.0),
        (130.0, 6.0),
        (100.0, 6.0),
        (100.0, -7.5),
        (129.0, 12.0),
    ] {
        for h in [3.0, 5.5, 8.0, 10.25, 14.0, 22.0, 37.0] {
            for b in [0.0, 0.6, std::f64::consts::FRAC_PI_2, 3.0] {
                let pose = SensorPose {
                    xy_mm: [x, y],
                    height_mm: h,
                    baseline_rad: b,
                };
                let reference = flux(&config, &pose, &print);
                let got = fast.flux_w(&pose, &prepared, 0.05, 0.85).unwrap();
                let f = fast.ink_fraction(&pose, &prepared).unwrap();
                let direct = fast.ink_fraction_of(&pose, &ink).unwrap();
                assert!((f - direct).abs() < 1e-9, "{pose:?}: {f} vs {direct}");
                let e = (got - reference).abs() / peak;
                worst = worst.max(e);
                sum += e;
                n += 1;
            }
        }
    }
    let mean = sum / f64::from(n);
    assert!(mean <= 1e-3, "mean error {:.4} % of peak", 100.0 * mean);
    assert!(worst <= 5e-3, "worst error {:.4} % of peak", 100.0 * worst);
    eprintln!(
        "fast flux vs reference over {n} poses: mean {:.4} %, worst {:.4} % of peak",
        100.0 * mean,
        100.0 * worst
    );
}

/// Artwork 50 m across (a coarse scan of a floor) keeps its tiles bounded, and the
/// prepared outline still gives the unprepared one's answer.
#[test]
fn a_huge_outline_is_cut_into_a_bounded_number_of_tiles() {
    let config = SensorConfig::default();
    let fast = FastFlux::new(&config, 4.0, 12.0).unwrap();
    let ink = InkOutline {
        loops: vec![vec![
            [0.0, 0.0],
            [50_000.0, 0.0],
            [50_000.0, 50_000.0],
            [0.0, 50_000.0],
        ]],
    };
    let prepared = fast.prepare(&ink);
    let pose = SensorPose {
        xy_mm: [20_000.5, 0.7],
        height_mm: 8.0,
        baseline_rad: 0.4,
    };
    let f = fast.ink_fraction(&pose, &prepared).unwrap();
    let direct = fast.ink_fraction_of(&pose, &ink).unwrap();
    assert!(
        (f - direct).abs() < 1e-9 && f > 0.05 && f < 0.95,
        "{f} vs {direct}"
    );
    for b in prepared.bands.iter().filter_map(|b| b.get()) {
        assert!(b.cols <= MAX_TILES_PER_SIDE + 2 && b.rows <= MAX_TILES_PER_SIDE + 2);
    }
}

/// The uniform flux (every all-paper pose's answer) against the reference itself.
#[test]
fn the_uniform_flux_interpolates_the_reference_within_2e_5_of_the_peak() {
    let config = SensorConfig::default();
    let fast = FastFlux::new(&config, 1.0, 64.0).unwrap();
    let at = |h: f64| flux(&config, &SensorPose::at_height(h), &Uniform(1.0));
    let peak = (10..=160)
        .map(|k| at(0.1 * f64::from(k)))
        .fold(0.0, f64::max);
    for h in [1.05, 2.13, 4.4761, 7.99, 8.0, 8.37, 15.05, 33.3, 60.1] {
        let got = fast.uniform_w(h).unwrap();
        assert!(
            (got - at(h)).abs() < 2e-5 * peak,
            "{h} mm: {got} vs {}",
            at(h)
        );
    }
    assert!(fast.uniform_w(0.5).is_none() && fast.uniform_w(200.0).is_none());
}

#[test]
fn a_specular_lobe_is_refused_and_named() {
    let mut config = SensorConfig::default();
    config.optics.specular.reflectance = 0.1;
    let e = FastFlux::new(&config, 2.0, 16.0).unwrap_err();
    assert!(e.to_string().contains("specular"), "{e}");
}
