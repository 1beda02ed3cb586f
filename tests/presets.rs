//! The sensor presets in `sensors/`: each is the fit of its datasheet curve, and each
//! meets its datasheet, measured with the reference integrator (not the fit's own
//! quadrature); `coincide sensor fit` refuses bad curves with exit 2.

use std::path::{Path, PathBuf};

use coincide_sensor::{
    fit_curve, flux, flux_many, CurveFitSpec, CurveUnit, DistanceCurve, FitOptions, ModelParameter,
    SensorConfig, SensorPose, Uniform,
};
use coincide_tests::{coincide, scratch_dir};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The presets fitted to a curve: name, the free parameters their header names, and the
/// datasheet's peak (mm from the face; for the CNY70 "below 0.5 mm", taken as 0.5).
const FITTED: [(&str, &str, f64); 3] = [
    (
        "tcrt5000",
        "emitter-exponent,receiver-exponent,separation,crossing,recess,gain",
        2.4,
    ),
    ("cny70", "emitter-exponent,separation,recess,gain", 0.5),
    (
        "qrd1114",
        "emitter-exponent,emitter-cutoff,receiver-exponent,separation,crossing,recess,gain",
        0.64,
    ),
];

fn curve(name: &str) -> DistanceCurve {
    let p = root().join("sensors/curves").join(format!("{name}.csv"));
    DistanceCurve::parse(&std::fs::read_to_string(&p).unwrap()).unwrap()
}

fn preset(name: &str) -> SensorConfig {
    SensorConfig::from_toml_file(&root().join("sensors").join(format!("{name}.toml"))).unwrap()
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-6 * a.abs().max(b.abs()).max(1e-9)
}

/// Every number of two settings, pairwise, through their TOML.
fn same_numbers(a: &SensorConfig, b: &SensorConfig) -> Result<(), String> {
    let (ta, tb): (toml::Value, toml::Value) = (
        toml::from_str(&a.to_toml()).unwrap(),
        toml::from_str(&b.to_toml()).unwrap(),
    );
    fn walk(path: &str, a: &toml::Value, b: &toml::Value) -> Result<(), String> {
        use toml::Value::*;
        match (a, b) {
            (Table(x), Table(y)) => {
                if x.len() != y.len() {
                    return Err(format!("{path}: keys differ"));
                }
                for (k, v) in x {
                    let w = y.get(k).ok_or(format!("{path}.{k} missing"))?;
                    walk(&format!("{path}.{k}"), v, w)?;
                }
                Ok(())
            }
            (Float(x), Float(y)) if close(*x, *y) => Ok(()),
            (x, y) if x == y => Ok(()),
            (x, y) => Err(format!("{path}: {x} vs {y}")),
        }
    }
    walk("sensor", &ta, &tb)
}

#[test]
fn each_preset_is_the_fit_of_its_shipped_curve() {
    for (name, free, _) in FITTED {
        let start = SensorConfig::from_toml_file(
            &root().join("sensors/start").join(format!("{name}.toml")),
        )
        .unwrap();
        let spec = CurveFitSpec {
            start,
            card: 0.9,
            free: free
                .split(',')
                .map(|n| ModelParameter::parse(n).unwrap())
                .collect(),
            quadrature: Default::default(),
            options: FitOptions::default(),
            // The relative curves' level: the CNY70's measured ~1 mA at the same I_F.
            relative_peak_current_a: (name != "cny70").then_some(1e-3),
        };
        let t = std::time::Instant::now();
        let fit = fit_curve(&curve(name), &spec).unwrap();
        let took = t.elapsed().as_secs_f64();
        eprintln!("{name}: fit in {took:.2} s ({} iterations)", fit.iterations);
        if let Err(e) = same_numbers(&fit.config, &preset(name)) {
            panic!("sensors/{name}.toml is not the fit of its curve: {e}");
        }
        // The header records the fit it came from.
        let text = std::fs::read_to_string(root().join(format!("sensors/{name}.toml"))).unwrap();
        assert!(text.contains(&format!("free: {free})")), "{name}: header");
        assert!(text.contains("What the datasheet does not fix"), "{name}");
        // 2 s on the 2-core machine; twice that for a loaded one.
        assert!(took < 4.0, "{name}: the fit took {took:.2} s");
    }
    // The reference preset is today's sensor, the defaults.
    assert_eq!(preset("reference"), SensorConfig::default());
}

/// The done bar of issue 23: within 10 % of the datasheet's current at every shipped
/// point from 0.5 mm (or the peak, if nearer) out to the 20 % point, and the peak within
/// 0.25 mm, both on the reference integrator's curve.
#[test]
fn each_preset_meets_its_datasheet_within_10_percent_and_its_peak_within_a_quarter_millimetre() {
    for (name, _, peak_mm) in FITTED {
        let c = preset(name);
        let data = curve(name);
        let poses: Vec<SensorPose> = data
            .points
            .iter()
            .map(|p| SensorPose::at_height(p.distance_mm))
            .collect();
        let flux_w = flux_many(&c, &poses, &Uniform(0.9));
        let model: Vec<f64> = match data.unit {
            // The current in mA: the responsivity times the flux.
            CurveUnit::Milliamps => flux_w
                .iter()
                .map(|f| 1e3 * c.electronics.responsivity_a_per_w * f)
                .collect(),
            // A relative curve: the best scale (least squares in relative error).
            CurveUnit::Relative => {
                let (mut num, mut den) = (0.0, 0.0);
                for (f, p) in flux_w.iter().zip(&data.points) {
                    let w = 1.0 / p.current.max(0.1);
                    num += w * w * f * p.current;
                    den += w * w * f * f;
                }
                flux_w.iter().map(|f| f * num / den).collect()
            }
        };
        let top = data.points.iter().map(|p| p.current).fold(0.0, f64::max);
        let last = data
            .points
            .iter()
            .rposition(|p| p.current >= 0.2 * top)
            .unwrap();
        let from = 0.5f64.min(peak_mm);
        let mut worst = (0.0f64, 0.0);
        for (p, m) in data.points[..=last].iter().zip(&model) {
            if p.distance_mm < from - 1e-9 {
                continue;
            }
            let e = (m - p.current) / p.current;
            if e.abs() > worst.0.abs() {
                worst = (e, p.distance_mm);
            }
        }
        // The peak on a 0.02 mm grid of the reference integrator.
        let grid: Vec<SensorPose> = (0..=250)
            .map(|i| SensorPose::at_height(0.02 * f64::from(i)))
            .collect();
        let g = flux_many(&c, &grid, &Uniform(0.9));
        let i = (0..g.len()).max_by(|&a, &b| g[a].total_cmp(&g[b])).unwrap();
        let model_peak = grid[i].height_mm;
        eprintln!(
            "{name}: worst relative error {:+.1} % at {} mm; peak {model_peak:.2} mm (datasheet {peak_mm})",
            100.0 * worst.0,
            worst.1
        );
        assert!(worst.0.abs() <= 0.10, "{name}: {worst:?}");
        // The CNY70 falls from below 0.5 mm: its peak at most 0.25 mm beyond that.
        let ok = if name == "cny70" {
            model_peak <= peak_mm + 0.25
        } else {
            (model_peak - peak_mm).abs() <= 0.25
        };
        assert!(ok, "{name}: peak {model_peak} mm vs {peak_mm} mm");
        // And the fit's quadrature agrees with the reference at the peak.
        let fast = coincide_sensor::uniform_card_flux_w(&c, model_peak, 0.9, &Default::default());
        let reference = flux(&c, &SensorPose::at_height(model_peak), &Uniform(0.9));
        assert!(
            (fast / reference - 1.0).abs() < 5e-3,
            "{name}: {fast} vs {reference}"
        );
    }
}

#[test]
fn sensor_fit_refuses_bad_curves_with_exit_2_naming_the_line_and_value() {
    let dir = scratch_dir("fitbad");
    for (text, needle) in [
        ("d_mm,rel_ic\n1,0.5\n2,0.4\n", "2 points"),
        (
            "d_mm,rel_ic\n1,0.5\n2,0.4\n2,0.3\n3,0.2\n4,0.1\n5,0.1\n6,0.05\n",
            "line 4: d_mm 2 does not increase",
        ),
        (
            "d_mm,rel_ic\n1,0.5\n2,-0.4\n3,0.3\n4,0.2\n5,0.1\n6,0.1\n7,0.05\n",
            "line 3: rel_ic -0.4",
        ),
        (
            "d_mm,rel_ic\n1,0.5\n2,NaN\n3,0.3\n4,0.2\n5,0.1\n6,0.1\n7,0.05\n",
            "line 3: rel_ic NaN",
        ),
        (
            "1,0.5\n2,0.4\n3,0.3\n4,0.2\n5,0.1\n6,0.1\n7,0.05\n",
            "line 1: the header is missing",
        ),
    ] {
        let p = dir.join("bad.csv");
        std::fs::write(&p, text).unwrap();
        let (code, _, err) = coincide(&["sensor", "fit", "--curve", p.to_str().unwrap()]);
        assert_eq!(code, 2, "{text}: {err}");
        assert!(err.contains(needle), "{text}: expected '{needle}' in {err}");
    }
    // A fit that does not converge (one iteration allowed) is refused too.
    let curve = root().join("sensors/curves/tcrt5000.csv");
    let (code, _, err) = coincide(&[
        "sensor",
        "fit",
        "--curve",
        curve.to_str().unwrap(),
        "--max-iterations",
        "1",
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("did not converge") && err.contains("line "),
        "{err}"
    );
}

#[test]
fn sensor_fit_prints_residuals_errors_and_correlations_and_writes_a_usable_file() {
    let dir = scratch_dir("fitgood");
    let out = dir.join("tcrt.toml");
    let (code, text, err) = coincide(&[
        "sensor",
        "fit",
        "--curve",
        root().join("sensors/curves/tcrt5000.csv").to_str().unwrap(),
        "--sensor-file",
        root().join("sensors/start/tcrt5000.toml").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    for needle in ["std error", "correlations", "15.500", "geometry.recess_mm"] {
        assert!(text.contains(needle), "'{needle}' in {text}");
    }
    // The written file works as --sensor-file for the sensor's own commands.
    let (code, cfg, err) = coincide(&["sensor", "config", "--sensor-file", out.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    assert!(cfg.contains("recess_mm"), "{cfg}");
}

/// The procedure follows the sensor: a trigger height the sensor cannot fire at is
/// refused with exit 2 by `config` and by `init` before anything moves, naming the
/// heights where it can; without --trigger-height the sensor's own height is used.
#[test]
fn config_and_init_refuse_a_trigger_height_the_sensor_cannot_fire_at() {
    let cny70 = root().join("sensors/cny70.toml");
    let f = cny70.to_str().unwrap();
    for args in [
        vec!["config", "--sensor-file", f, "--trigger-height", "8"],
        vec![
            "init",
            "--rig",
            "sim",
            "--sensor-file",
            f,
            "--trigger-height",
            "8",
        ],
    ] {
        let (code, out, err) = coincide(&args);
        assert_eq!(code, 2, "{args:?}: {out}{err}");
        assert!(
            err.contains("cannot fire there") && err.contains("between") && err.contains("= 8"),
            "{args:?}: {err}"
        );
        assert!(!out.contains("final pose"), "{out}");
    }
    // Its own: inside the range `config` names, and the report's 8 mm where it can.
    let (code, out, err) = coincide(&["config", "--sensor-file", f]);
    assert_eq!(code, 0, "{err}");
    let h: f64 = out
        .lines()
        .find_map(|l| l.strip_prefix("trigger_height_mm = "))
        .unwrap()
        .parse()
        .unwrap();
    assert!(h < 8.0 && h > 1.0, "{out}");
    let tcrt = root().join("sensors/tcrt5000.toml");
    let (code, out, _) = coincide(&["config", "--sensor-file", tcrt.to_str().unwrap()]);
    assert_eq!(code, 0);
    assert!(out.contains("trigger_height_mm = 8.0"), "{out}");
}

/// Issue 23's bar for each preset: 1,000 starts drawn over its own start region (the
/// engine told only the region) all succeed with no contact, and the mean final wrist
/// error with compensation is within 50 µm.
#[test]
fn each_preset_initializes_from_a_thousand_starts_over_its_region_without_contact() {
    for name in ["reference", "tcrt5000", "cny70", "qrd1114"] {
        let file = root().join(format!("sensors/{name}.toml"));
        let j = coincide_tests::coincide_json(&[
            "-q",
            "study",
            "tolerance",
            "--runs",
            "1000",
            "--sensor-file",
            file.to_str().unwrap(),
            "--format",
            "json",
        ]);
        let (x, y) = (
            j["error_um"]["x"]["mean"].as_f64().unwrap(),
            j["error_um"]["y"]["mean"].as_f64().unwrap(),
        );
        eprintln!(
            "{name}: {} of 1000, {} contacts, lowest face {:.2} mm, mean error ({x:+.1}, {y:+.1}) µm",
            j["succeeded"], j["contacts"], j["min_face_height_mm"].as_f64().unwrap()
        );
        assert_eq!(j["succeeded"], 1000, "{name}: {}", j["failures"]);
        assert_eq!(j["contacts"], 0, "{name}");
        assert!(x.hypot(y) <= 50.0, "{name}: mean error ({x}, {y}) µm");
    }
}

/// `study sensors` over the four presets: a row per sensor with its own trigger height
/// inside the range it can fire at, every run succeeding without contact, its datasheet
/// fit within 10 %, and the two figures written.
#[test]
fn study_sensors_compares_the_presets_and_draws_their_curves() {
    let dir = scratch_dir("study-sensors");
    let files: Vec<String> = ["reference", "tcrt5000", "cny70", "qrd1114"]
        .iter()
        .map(|n| {
            root()
                .join(format!("sensors/{n}.toml"))
                .display()
                .to_string()
        })
        .collect();
    let out = dir.display().to_string();
    let mut args = vec![
        "-q", "study", "sensors", "--runs", "100", "--format", "json",
    ];
    args.extend(["--out", out.as_str(), "--sensors"]);
    args.extend(files.iter().map(String::as_str));
    let t = std::time::Instant::now();
    let j = coincide_tests::coincide_json(&args);
    eprintln!(
        "study sensors, 4 x 100 runs: {:.1} s",
        t.elapsed().as_secs_f64()
    );
    let rows = j["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 4);
    for r in rows {
        let name = r["name"].as_str().unwrap();
        let h = r["trigger_height_mm"].as_f64().unwrap();
        let [lo, hi] = [0, 1].map(|i| r["fires_mm"][i].as_f64().unwrap());
        assert!(lo <= h && h <= hi, "{name}: {h} outside [{lo}, {hi}]");
        // Over paper 0.75 it fires lower than over the standard, over 0.95 higher.
        let [p75, p95] = [0, 1].map(|i| r["trigger_over_paper_mm"][i].as_f64().unwrap());
        assert!(p75 < h && h < p95, "{name}: {p75} {h} {p95}");
        assert_eq!(r["succeeded"], 100, "{name}");
        assert_eq!(r["contacts"], 0, "{name}");
        if name != "reference" {
            let worst = r["datasheet_worst_pct"].as_f64().unwrap();
            assert!(worst.abs() <= 10.0, "{name}: {worst} %");
        }
    }
    for f in ["sensors-curves.png", "sensors-accuracy.png", "sensors.csv"] {
        assert!(dir.join(f).is_file(), "{f}");
    }
}
