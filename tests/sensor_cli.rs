//! The sensor and target commands end to end (in-process).

use coincide_tests::{coincide, json, scratch_dir};

#[test]
fn curve_reports_points_and_the_detection_window() {
    let dir = scratch_dir("curve");
    let d = dir.display().to_string();
    let (code, out, err) = coincide(&[
        "sensor",
        "curve",
        "--reflectance",
        "0.85",
        "--heights",
        "2:12:1",
        "--format",
        "json",
        "--out",
        &d,
    ]);
    assert_eq!(code, 0, "{err}");
    let j = json(&out);
    let pts = j["points"].as_array().unwrap();
    assert_eq!(pts.len(), 11);
    for k in ["height_mm", "flux_w", "signal_v", "fired"] {
        assert!(!pts[0][k].is_null(), "{k}");
    }
    let w = j["window_mm"].as_array().unwrap();
    let (near, far) = (w[0].as_f64().unwrap(), w[1].as_f64().unwrap());
    assert!(
        (far - 8.0).abs() < 0.01 && near > 2.0 && near < 6.0,
        "{near}..{far}"
    );
    // Coming down from above: fired from 8 mm down to the near end of the window.
    let fired = |h: f64| {
        pts.iter().find(|p| p["height_mm"] == h).unwrap()["fired"]
            .as_bool()
            .unwrap()
    };
    assert!(!fired(9.0) && fired(7.0) && fired(5.0) && !fired(2.0));
    for f in ["sensor-curve.png", "sensor-curve.csv", "sensor-curve.json"] {
        assert!(dir.join(f).metadata().unwrap().len() > 100, "{f}");
    }
    // Carbon black never fires: no window.
    let (code, out, _) = coincide(&[
        "sensor",
        "curve",
        "--reflectance",
        "0.05",
        "--heights",
        "2:12:2",
        "--format",
        "json",
    ]);
    assert_eq!(code, 0);
    assert!(json(&out)["window_mm"].is_null());
}

#[test]
fn edge_reports_switch_positions_with_hysteresis() {
    let (code, out, err) = coincide(&[
        "sensor",
        "edge",
        "--height",
        "7",
        "--positions",
        "-4:4:0.5",
        "--format",
        "json",
    ]);
    assert_eq!(code, 0, "{err}");
    let j = json(&out);
    let on = j["switch_mm"]["dark_to_light"].as_f64().unwrap();
    let off = j["switch_mm"]["light_to_dark"].as_f64().unwrap();
    // It turns on over the light side and off again further toward the dark one.
    assert!(on > off && off > -4.0 && on < 4.0, "on {on}, off {off}");
    assert_eq!(j["points"].as_array().unwrap().len(), 17);
    assert!(j["points"][0]["position_mm"] == -4.0 && j["points"][0]["fired"] == false);
}

#[test]
fn trigger_height_study_shows_the_standard_background_argument() {
    let (code, out, err) = coincide(&["sensor", "trigger-height", "--format", "json"]);
    assert_eq!(code, 0, "{err}");
    let j = json(&out);
    let rows = j["vs_reflectance"].as_array().unwrap();
    assert_eq!(rows.len(), 19);
    let at = |r: f64| {
        rows.iter()
            .find(|p| (p["reflectance"].as_f64().unwrap() - r).abs() < 1e-9)
            .unwrap()["trigger_height_mm"]
            .as_f64()
    };
    assert!((at(0.85).unwrap() - 8.0).abs() < 0.01);
    assert!(
        at(0.6).is_none() && at(0.05).is_none(),
        "dark backgrounds never fire"
    );
    assert!(at(0.75).unwrap() < at(0.8).unwrap() && at(0.9).unwrap() < at(0.95).unwrap());
    assert_eq!(j["vs_tilt"].as_array().unwrap().len(), 21);
}

#[test]
fn sensor_config_round_trips_and_bad_optics_are_exit_2() {
    let (code, out, err) = coincide(&["sensor", "config"]);
    assert_eq!(code, 0, "{err}");
    assert!(
        out.contains("crossing_distance_mm = 10.0") && out.contains("V_on ="),
        "{out}"
    );
    let dir = scratch_dir("sensorcfg");
    let good = dir.join("sensor.toml");
    std::fs::write(&good, &out).unwrap();
    let (code, again, err) = coincide(&[
        "sensor",
        "config",
        "--sensor-file",
        &good.display().to_string(),
    ]);
    assert_eq!((code, again.as_str()), (0, out.as_str()), "{err}");
    for (text, needle) in [
        (
            "[emitter]\nexponent = -2.0\n",
            "sensor.emitter.exponent = -2",
        ),
        (
            "[emitter]\ncutoff_deg = 95.0\n",
            "sensor.emitter.cutoff_deg = 95: must lie in (0, 90]",
        ),
        (
            "[receiver]\nacceptance_deg = 120.0\n",
            "sensor.receiver.acceptance_deg = 120",
        ),
        (
            "[calibration]\npaper_reflectance = 1.2\n",
            "paper_reflectance = 1.2",
        ),
        ("[emitter\n", "is not a valid sensor file"),
    ] {
        let p = dir.join("bad.toml");
        std::fs::write(&p, text).unwrap();
        let (code, _, err) = coincide(&[
            "sensor",
            "curve",
            "--sensor-file",
            &p.display().to_string(),
            "--heights",
            "5:6:1",
        ]);
        assert_eq!(code, 2, "{text}: {err}");
        assert!(err.contains(needle), "{text}: expected '{needle}' in {err}");
    }
}

#[test]
fn bad_study_input_is_exit_2_naming_the_value() {
    for (args, needle) in [
        (
            vec!["sensor", "curve", "--reflectance", "1.5"],
            "--reflectance = 1.5: a reflectance must lie in [0, 1]",
        ),
        (
            vec!["sensor", "curve", "--heights", "5:1:1"],
            "STEP must be > 0 and TO ≥ FROM",
        ),
        (
            vec!["sensor", "curve", "--heights", "a:b"],
            "needs three numbers",
        ),
        (vec!["sensor", "edge", "--dark", "-0.2"], "--dark = -0.2"),
        (
            vec!["sensor", "scan", "--ink", "sepia"],
            "unknown ink 'sepia'",
        ),
        (
            vec![
                "sensor",
                "scan",
                "--artwork",
                "/nonexistent/t.png",
                "--placement",
                "/nonexistent/p.toml",
            ],
            "cannot read /nonexistent/p.toml",
        ),
    ] {
        let (code, _, err) = coincide(&args);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(
            err.contains(needle),
            "{args:?}: expected '{needle}' in {err}"
        );
    }
}

#[test]
fn target_render_writes_png_svg_and_placement_that_scan_reads_back() {
    let dir = scratch_dir("render");
    let png = dir.join("t.png");
    let (code, out, err) = coincide(&[
        "target",
        "render",
        "--target",
        "../targets/teachmover-t.toml",
        "--dpi",
        "100",
        "--out",
        &png.display().to_string(),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("100 dpi"), "{out}");
    let svg = std::fs::read_to_string(dir.join("t.svg")).unwrap();
    assert!(svg.contains("mm\" height=\""));
    let placement = std::fs::read_to_string(dir.join("t.placement.toml")).unwrap();
    assert!(placement.contains("top_left_mm") && placement.contains("dpi = 100"));
    // The sensor reads it back at its physical scale: white beyond line B, dark inside.
    let (code, out, err) = coincide(&[
        "sensor",
        "scan",
        "--artwork",
        &png.display().to_string(),
        "--from",
        "150,-12",
        "--to",
        "130,-12",
        "--step",
        "10",
        "--format",
        "json",
    ]);
    assert_eq!(code, 0, "{err}");
    let pts = json(&out)["points"].as_array().unwrap().clone();
    assert_eq!(pts.len(), 3);
    assert_eq!(
        pts[0]["fired"], true,
        "white paper at x = 150 mm fires at 7 mm"
    );
    assert_eq!(pts[2]["fired"], false, "the head at x = 130 mm is black");
    // A PNG that is not one is a clear error.
    let bad = dir.join("bad.png");
    std::fs::write(&bad, b"not a png").unwrap();
    std::fs::copy(dir.join("t.placement.toml"), dir.join("bad.placement.toml")).unwrap();
    let (code, _, err) = coincide(&["sensor", "scan", "--artwork", &bad.display().to_string()]);
    assert_eq!(code, 2);
    assert!(err.contains("cannot read the artwork"), "{err}");
}
