//! The command line end to end (in-process): outputs, formats, exit statuses, messages.

use coincide_tests::{coincide, json, scratch_dir};

#[test]
fn init_json_has_the_documented_fields_and_converges() {
    let (code, out, err) = coincide(&["init", "--rig", "analytic", "--format", "json"]);
    assert_eq!(code, 0, "{err}");
    let j = json(&out);
    assert_eq!(j["status"], "ok");
    assert_eq!(j["cycles"], 3);
    for k in ["waist_deg", "shoulder_deg", "elbow_deg"] {
        assert!(j["final_pose"][k].is_f64(), "final_pose.{k}");
    }
    let x = j["wrist_mm"]["x"].as_f64().unwrap();
    // Line B along an arm plane 5° off line A: K / cos δ.
    assert!((x - 140.0 / 5f64.to_radians().cos()).abs() < 1e-6, "{x}");
    let ey = j["error_um"]["y"].as_f64().unwrap();
    let ex = j["error_um"]["x"].as_f64().unwrap();
    assert!(ey.abs() < 1.0 && ex.abs() < 1e-3, "error {ex} µm, {ey} µm");
    assert!((j["final_pose"]["waist_deg"].as_f64().unwrap() + 5.0).abs() < 1e-9);
    assert!(j["seeks"].as_u64().unwrap() >= 8);
}

#[test]
fn init_text_reports_pose_residual_and_offsets() {
    let (code, out, err) = coincide(&["init", "--start", "waist=-10,shoulder=37,elbow=276"]);
    assert_eq!(code, 0, "{err}");
    for needle in ["final pose", "residual", "offsets", "half-steps", "cycle 3"] {
        assert!(out.contains(needle), "missing '{needle}' in\n{out}");
    }
}

#[test]
fn init_refuses_a_start_beyond_the_tolerance_with_exit_2() {
    let (code, out, err) = coincide(&["init", "--start", "elbow=290"]);
    assert_eq!(code, 2, "{out}{err}");
    assert!(
        err.contains("B_o") && err.contains("-2.7") && err.contains("mm"),
        "{err}"
    );
    assert_eq!(err.lines().count(), 1, "one message: {err}");
}

#[test]
fn bad_start_strings_name_the_problem() {
    for (arg, needle) in [
        ("knee=3", "unknown joint 'knee'"),
        ("waist=abc", "waist = 'abc' is not a number"),
        ("waist", "is not KEY=DEG"),
        ("shoulder=NaN", "must be a finite angle"),
        (
            "waist=120",
            "waist at 120.000° is outside its range [-90°, 90°]",
        ),
    ] {
        let (code, _, err) = coincide(&["init", "--start", arg]);
        assert_eq!(code, 2, "--start {arg}: {err}");
        assert!(err.contains(needle), "--start {arg}: {err}");
    }
}

#[test]
fn unknown_option_is_exit_2() {
    let (code, _, err) = coincide(&["init", "--bogus"]);
    assert_eq!(code, 2);
    assert!(err.contains("--bogus"), "{err}");
    let (code, out, _) = coincide(&["--help"]);
    assert_eq!(code, 0);
    assert!(out.contains("Exit status"), "{out}");
}

#[test]
fn bad_files_and_values_give_exit_2_naming_parameter_value_and_range() {
    let dir = scratch_dir("badfiles");
    let write = |name: &str, text: &str| {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p.display().to_string()
    };
    let malformed = write("malformed.toml", "l1_mm = [oops\n");
    let nan = write("nan.toml", "l1_mm = nan\n");
    let negative = write("negative.toml", "l3_mm = -4.0\n");
    let unknown = write("unknown.toml", "l9_mm = 4.0\n");
    let far = write(
        "far.toml",
        &coincide_target::TEACHMOVER_T_TOML
            .replace("k_mm = 140.0", "k_mm = 400.0")
            .replace("outer_radius_mm = 260.0", "outer_radius_mm = 500.0"),
    );
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["init", "--arm", &malformed], "is not a valid arm file"),
        (
            vec!["init", "--arm", &nan],
            "arm.l1_mm = NaN: must be a finite value > 0 mm",
        ),
        (vec!["init", "--arm", &negative], "arm.l3_mm = -4"),
        (vec!["init", "--arm", &unknown], "unknown field `l9_mm`"),
        (
            vec!["init", "--arm", "/nonexistent/arm.toml"],
            "cannot read /nonexistent/arm.toml",
        ),
        (vec!["init", "--target", &far], "target.line_b.k_mm = 400"),
        (
            vec!["init", "--trigger-height", "-1"],
            "trigger_height_mm = -1: must lie in [0.5, 100]",
        ),
        (
            vec!["paper", "table", "--k", "400"],
            "--k = 400: step 2 can reach line B",
        ),
        (
            vec!["paper", "table", "--d", "600"],
            "--d = 600: step 1 can reach D",
        ),
        (
            vec!["paper", "table", "--back-rotation", "NaN"],
            "must be a finite angle",
        ),
    ];
    for (args, needle) in cases {
        let (code, _, err) = coincide(&args);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(
            err.contains(needle),
            "{args:?}: expected '{needle}' in: {err}"
        );
    }
}

#[test]
fn paper_table_json_matches_table_2_1() {
    let (code, out, err) = coincide(&["paper", "table", "--format", "json"]);
    assert_eq!(code, 0, "{err}");
    let j = json(&out);
    assert_eq!(j["params"]["b_initial_deg"], 290.0);
    assert!((j["y_inf_mm"].as_f64().unwrap() - 116.958).abs() < 5e-4);
    let rows = j["cycles"].as_array().unwrap();
    assert_eq!(rows.len(), 7);
    for (row, (cycle, printed, digit)) in
        rows.iter().zip(coincide_paper::REPORT_TABLE_2_1_UM).take(6)
    {
        assert_eq!(row["cycle"], cycle);
        let e = row["error_um"].as_f64().unwrap();
        assert!(
            coincide_paper::matches_printed(e, printed, digit),
            "cycle {cycle}: {e} vs {printed}"
        );
        assert!(row["y_mm"].is_f64());
    }
    // B_1 = 290° collides, and the command says so (on stderr) while still computing.
    assert!(err.contains("into the work surface"), "{err}");
    assert_eq!(rows[0]["collides"], true);
}

#[test]
fn paper_table_options_and_csv() {
    let (code, out, err) = coincide(&[
        "paper",
        "table",
        "--b-initial",
        "280",
        "--back-rotation",
        "10",
        "--k",
        "150",
        "--d",
        "115",
        "--cycles",
        "3",
        "--format",
        "csv",
    ]);
    assert_eq!(code, 0, "{err}");
    let lines: Vec<&str> = out.lines().collect();
    assert_eq!(
        lines[0],
        "cycle,y_mm,error_um,step2_lowest_sensor_mm,collides"
    );
    assert_eq!(lines.len(), 5);
    assert!(err.is_empty(), "no collision at 280°: {err}");
}

#[test]
fn paper_figures_and_report_write_csv_png_and_a_page() {
    let dir = scratch_dir("figures");
    let d = dir.display().to_string();
    let (code, out, err) = coincide(&["paper", "report", "--out", &d]);
    assert_eq!(code, 0, "{err}");
    assert!(out.trim().ends_with("report.md"));
    for id in [
        "fig05", "fig06", "fig07", "fig08", "fig09", "fig10", "fig12",
    ] {
        let png = std::fs::read_dir(&dir)
            .unwrap()
            .filter_map(|e| e.ok())
            .find(|e| {
                let n = e.file_name().to_string_lossy().into_owned();
                n.starts_with(id) && n.ends_with(".png")
            })
            .unwrap_or_else(|| panic!("no PNG for {id}"));
        let bytes = std::fs::read(png.path()).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{id} is a PNG");
        assert!(bytes.len() > 10_000, "{id} has a drawing in it");
        let csv = std::fs::read_to_string(png.path().with_extension("csv")).unwrap();
        assert!(
            csv.lines().count() > 20 && csv.lines().next().unwrap().contains('('),
            "{id}: units in the header"
        );
    }
    let page = std::fs::read_to_string(dir.join("report.md")).unwrap();
    for needle in [
        "17°15'",
        "ΔC = 0.091°",
        "does not follow",
        "![",
        "Table 2-1",
        "4.4",
        "4.5",
    ] {
        assert!(page.contains(needle), "report lacks '{needle}'");
    }
    assert!(!dir.join("report.partial").exists());
    // Every row of the claims table has exactly its four cells (no stray '|').
    for line in page.lines().filter(|l| l.ends_with("** |")) {
        assert_eq!(line.replace("\\|", "").matches('|').count(), 5, "{line}");
    }
}

#[test]
fn config_prints_toml_that_loads_back() {
    let (code, out, err) = coincide(&["config"]);
    assert_eq!(code, 0, "{err}");
    let arm_part = out.split("# ---- target").next().unwrap();
    let arm: coincide_arm::ArmConfig = toml_from(
        arm_part
            .split("# ---- arm (--arm FILE) ----")
            .nth(1)
            .unwrap(),
    );
    assert_eq!(arm, coincide_arm::ArmConfig::teachmover());
    assert!(
        out.contains("k_mm = 140.0") && out.contains("back_rotation_elbow_deg = 5.0"),
        "{out}"
    );
}

fn toml_from<T: serde::de::DeserializeOwned>(text: &str) -> T {
    // Through the CLI's own loader: write the section to a file, pass it back.
    let dir = scratch_dir("config");
    let p = dir.join("arm.toml");
    std::fs::write(&p, text).unwrap();
    let (code, _, err) = coincide(&["config", "--arm", &p.display().to_string()]);
    assert_eq!(code, 0, "{err}\n{text}");
    coincide_arm::ConfigError::load_toml(&p, "arm").unwrap()
}

#[test]
fn init_on_the_stepped_rig_is_deterministic_and_within_a_half_step() {
    let args = [
        "init",
        "--rig",
        "sim",
        "--sensor",
        "ideal",
        "--backlash",
        "2",
        "--missed-steps",
        "0.005",
        "--seed",
        "11",
        "--format",
        "json",
    ];
    let (code, a, err) = coincide(&args);
    assert_eq!(code, 0, "{err}");
    let (_, b, _) = coincide(&args);
    let (mut a, mut b) = (json(&a), json(&b));
    a["wall_time_s"] = 0.into();
    b["wall_time_s"] = 0.into();
    assert_eq!(
        a, b,
        "same seed, same result, bit for bit (but the wall time)"
    );
    let (code, ideal, err) = coincide(&[
        "init",
        "--rig",
        "sim",
        "--sensor",
        "ideal",
        "--backlash",
        "0",
        "--format",
        "json",
    ]);
    assert_eq!(code, 0, "{err}");
    let j = json(&ideal);
    assert_eq!(j["rig"], "sim");
    assert!(j["half_steps_moved"].as_i64().unwrap() > 500);
    // One elbow half-step moves the wrist L2 / 661.8 = 269 µm (a shoulder one 158 µm):
    // ideal actuators end within a half-step of the fixed point.
    for k in ["x", "y"] {
        let e = j["error_um"][k].as_f64().unwrap();
        assert!(e.abs() < 177.8e3 / 661.8, "{k}: {e} µm");
    }
    let (code, _, err) = coincide(&["init", "--backlash", "3"]);
    assert_eq!(code, 2);
    assert!(err.contains("add --rig sim"), "{err}");
    let (code, _, err) = coincide(&["init", "--rig", "sim", "--missed-steps", "1.5"]);
    assert_eq!(code, 2);
    assert!(err.contains("--missed-steps = 1.5"), "{err}");
}

#[test]
fn repeated_edge_readings_on_the_command_line() {
    // Agreeing readings: every edge read three times, the result the single reading's.
    let base = [
        "init", "--rig", "sim", "--sensor", "ideal", "--format", "json",
    ];
    let (code, once, err) = coincide(&base);
    assert_eq!(code, 0, "{err}");
    let (code, thrice, err) = coincide(&[&base[..], &["--edge-samples", "3"]].concat());
    assert_eq!(code, 0, "{err}");
    let (once, thrice) = (json(&once), json(&thrice));
    assert_eq!(once["final_pose"], thrice["final_pose"]);
    let edges = thrice["edges"].as_array().unwrap();
    assert_eq!(edges.len(), 10);
    assert!(edges
        .iter()
        .all(|e| e["readings"] == 3 && e["spread_deg"] == 0.0));
    assert_eq!(thrice["engine"]["edge_samples"], 3);

    // Missed steps against a zero tolerance: a run failure (exit 1) naming the edge,
    // and where the arm was left.
    let (code, _, err) = coincide(&[
        "init",
        "--rig",
        "sim",
        "--sensor",
        "ideal",
        "--missed-steps",
        "0.2",
        "--edge-samples",
        "2",
        "--edge-tolerance",
        "0",
    ]);
    assert_eq!(code, 1, "{err}");
    assert!(
        err.contains("readings of the edge spread over") && err.contains("the arm is at"),
        "{err}"
    );

    // Out of range: exit 2, naming the option's setting and the range.
    let (code, _, err) = coincide(&["init", "--edge-samples", "0"]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("edge_samples") && err.contains("[1, 20]"),
        "{err}"
    );
}

#[test]
fn a_simulated_true_start_apart_from_the_estimate_is_found_and_scored_by_the_truth() {
    // The operator's estimate is the default start; the arm is really 0.5° and 2° off.
    let j = coincide_tests::coincide_json(&[
        "init",
        "--rig",
        "sim",
        "--sensor",
        "ideal",
        "--true-start",
        "shoulder=38.5,elbow=279",
        "--format",
        "json",
    ]);
    assert_eq!(j["start"]["elbow_deg"], 277.0, "the engine's estimate");
    assert_eq!(j["true_start"]["elbow_deg"], 279.0);
    assert_eq!(j["true_start"]["shoulder_deg"], 38.5);
    // The procedure does not depend on where the arm started: within an elbow
    // half-step (269 µm) of the fixed point, by the simulation's truth.
    for k in ["x", "y"] {
        let e = j["error_um"][k].as_f64().unwrap();
        assert!(e.abs() < 177.8e3 / 661.8, "{k}: {e} µm");
    }
    // The offsets carry the truth the registers never saw: 2° of elbow apart from the
    // run from the estimate itself.
    let exact = coincide_tests::coincide_json(&[
        "init", "--rig", "sim", "--sensor", "ideal", "--format", "json",
    ]);
    let d = j["offsets"]["half_steps"]["elbow"].as_i64().unwrap()
        - exact["offsets"]["half_steps"]["elbow"].as_i64().unwrap();
    assert!(
        (d - 23).abs() <= 3,
        "elbow offsets differ by {d} half-steps"
    );
    assert!(exact.get("true_start").is_none());
    let (code, _, err) = coincide(&[
        "init",
        "--rig",
        "live",
        "--port",
        "/dev/null",
        "--true-start",
        "waist=1",
    ]);
    assert_eq!(code, 2);
    assert!(err.contains("--true-start is for a simulated rig"), "{err}");
}
