//! Issue 16's hostile inputs on the command line and in settings files: each finding
//! has a test named after what it guards. Every bad input ends with exit 2 and a
//! message that names it, before any work; nothing blocks.

use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::Duration;

use coincide_tests::{coincide, scratch_dir};

/// Runs `coincide args...` on a thread and waits at most `limit` for it: a command
/// that blocks fails the test instead of hanging it.
pub(crate) fn coincide_within(limit: Duration, args: &[&str]) -> (u8, String, String) {
    let owned: Vec<String> = args.iter().map(|s| s.to_string()).collect();
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let args: Vec<&str> = owned.iter().map(String::as_str).collect();
        let _ = tx.send(coincide(&args));
    });
    rx.recv_timeout(limit)
        .unwrap_or_else(|_| panic!("coincide {} did not end within {limit:?}", args.join(" ")))
}

pub(crate) fn bad_input(args: &[&str], says: &str) -> String {
    let (code, out, err) = coincide_within(Duration::from_secs(20), args);
    assert_eq!(
        code,
        2,
        "coincide {}: exit {code}\n{err}\n{out}",
        args.join(" ")
    );
    assert!(
        err.contains(says),
        "coincide {}: the message should say '{says}':\n{err}",
        args.join(" ")
    );
    err
}

pub(crate) fn mkfifo(dir: &Path, name: &str) -> PathBuf {
    let path = dir.join(name);
    let status = std::process::Command::new("mkfifo")
        .arg(&path)
        .status()
        .expect("mkfifo runs");
    assert!(status.success(), "mkfifo {}", path.display());
    path
}

#[test]
fn a_fifo_given_as_any_input_file_is_refused_without_blocking() {
    let dir = scratch_dir("hostile-fifo");
    let fifo = mkfifo(&dir, "settings.toml");
    let f = fifo.to_str().unwrap();
    let placement_file = dir.join("placement.toml");
    std::fs::write(&placement_file, "top_left_mm = [0.0, 0.0]\ndpi = 50\n").unwrap();
    let placement = placement_file.to_str().unwrap();
    let png_fifo = mkfifo(&dir, "artwork.png");
    let png = png_fifo.to_str().unwrap();
    for args in [
        vec!["config", "--arm", f],
        vec!["config", "--engine", f],
        vec!["config", "--target", f],
        vec!["init", "--rig", "sim", "--sensor", "ideal", "--engine", f],
        vec!["init", "--rig", "sim", "--sensor-file", f],
        vec!["sensor", "config", "--sensor-file", f],
        vec!["sensor", "scan", "--artwork", png, "--placement", placement],
        vec!["sensor", "scan", "--artwork", "t.png", "--placement", f],
        vec!["emulate", "--live-settings", f],
    ] {
        bad_input(&args, "not a regular file");
    }
    // A folder is no settings file either.
    bad_input(
        &["config", "--arm", dir.to_str().unwrap()],
        "is a folder, not a regular file",
    );
}

#[test]
fn half_steps_per_rad_is_bounded_so_no_setting_can_exhaust_memory() {
    let dir = scratch_dir("hostile-steps");
    for (key, value) in [
        ("elbow", "1e7"),
        ("elbow", "1e15"),
        ("elbow", "1e18"),
        ("waist", "1e-300"),
        ("shoulder", "0.5"),
    ] {
        let arm = dir.join(format!("arm-{key}-{value}.toml"));
        let mut steps = [
            ("waist", "1125.0"),
            ("shoulder", "1125.0"),
            ("elbow", "661.8"),
        ];
        for s in &mut steps {
            if s.0 == key {
                s.1 = value;
            }
        }
        let table: String = steps.iter().map(|(k, v)| format!("{k} = {v}\n")).collect();
        std::fs::write(&arm, format!("[half_steps_per_rad]\n{table}")).unwrap();
        let err = bad_input(
            &[
                "init",
                "--rig",
                "sim",
                "--sensor",
                "ideal",
                "--arm",
                arm.to_str().unwrap(),
            ],
            &format!("arm.half_steps_per_rad.{key}"),
        );
        assert!(err.contains("half-steps per radian"), "{err}");
    }
    // A huge number is printed as a number, not 309 digits.
    let arm = dir.join("arm-huge.toml");
    std::fs::write(&arm, "l1_mm = 1e308\n").unwrap();
    let err = bad_input(
        &["config", "--arm", arm.to_str().unwrap()],
        "arm.l1_mm = 1e308",
    );
    assert!(err.len() < 400, "{err}");
}

#[test]
fn an_output_that_is_not_a_regular_file_is_never_replaced() {
    let dir = scratch_dir("hostile-out");
    // A device node: refused, left as it is.
    bad_input(
        &["target", "render", "--out", "/dev/null"],
        "not a regular file",
    );
    let meta = std::fs::metadata("/dev/null").unwrap();
    assert!(!meta.is_file(), "/dev/null is still a device");
    // A folder where the file should go.
    let folder = dir.join("a-folder.png");
    std::fs::create_dir_all(&folder).unwrap();
    bad_input(
        &["target", "render", "--out", folder.to_str().unwrap()],
        "not a regular file",
    );
    assert!(folder.is_dir());
    // A regular file is replaced whole, and no temporary file is left beside it.
    let png = dir.join("t.png");
    std::fs::write(&png, b"old").unwrap();
    let (code, _, err) = coincide(&[
        "target",
        "render",
        "--dpi",
        "50",
        "--out",
        png.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    assert_ne!(std::fs::read(&png).unwrap(), b"old");
    let leftovers: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains("partial"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

#[test]
fn an_unwritable_out_is_bad_input_before_the_work() {
    // /proc refuses new files: the check must come before the 20 s of computing.
    bad_input(
        &["sensor", "trigger-height", "--out", "/proc/coincide-x"],
        "--out /proc/coincide-x",
    );
    bad_input(
        &[
            "study",
            "repeatability",
            "--sensor",
            "ideal",
            "--runs",
            "2",
            "--out",
            "/proc/coincide-x",
        ],
        "--out /proc/coincide-x",
    );
    let dir = scratch_dir("hostile-unwritable");
    let file = dir.join("plain-file");
    std::fs::write(&file, b"x").unwrap();
    bad_input(
        &["sensor", "curve", "--out", file.to_str().unwrap()],
        "it exists and is a regular file, not a folder",
    );
}

#[test]
fn a_sweep_whose_every_value_is_invalid_is_bad_input() {
    let err = bad_input(
        &[
            "study",
            "sweep",
            "--sensor",
            "ideal",
            "--param",
            "k",
            "--values=-100:0:50",
            "--runs",
            "1",
        ],
        "no value of the sweep is valid",
    );
    assert!(err.contains("k_mm = -100"), "{err}");
    let err = bad_input(
        &[
            "study",
            "sweep",
            "--param",
            "background",
            "--values=1.5:2:0.5",
            "--runs",
            "1",
        ],
        "no value of the sweep is valid",
    );
    assert!(err.contains("reflectance"), "{err}");
}

#[test]
fn start_options_name_each_joint_once() {
    bad_input(&["init", "--start", ""], "no joint given");
    bad_input(
        &["init", "--start", "waist=-8,waist=-30"],
        "waist is given twice",
    );
    bad_input(&["init", "--start", "waist=-8,,elbow=277"], "empty item");
    bad_input(
        &[
            "init",
            "--rig",
            "sim",
            "--true-start",
            "elbow=277,elbow=280",
        ],
        "elbow is given twice",
    );
}

#[test]
fn emulate_refuses_what_init_refuses() {
    bad_input(&["emulate", "--backlash", "1000000000"], "--backlash");
    bad_input(
        &["emulate", "--true-start", "waist=500"],
        "the arm cannot be there",
    );
    bad_input(
        &[
            "init",
            "--rig",
            "sim",
            "--sensor",
            "ideal",
            "--true-start",
            "waist=500",
        ],
        "the arm cannot be there",
    );
    bad_input(&["init", "--rig", "sim", "--baseline", "nan"], "--baseline");
    bad_input(&["init", "--rig", "sim", "--baseline", "inf"], "--baseline");
}

#[test]
fn paper_b_initial_is_an_angle_and_does_not_wrap() {
    bad_input(&["paper", "table", "--b-initial", "1e9"], "b-initial");
    bad_input(&["paper", "table", "--b-initial", "100"], "[180, 360]");
}

#[test]
fn a_placement_for_another_image_is_refused() {
    let dir = scratch_dir("hostile-placement");
    let png = dir.join("t.png");
    let (code, _, err) = coincide(&[
        "target",
        "render",
        "--dpi",
        "50",
        "--out",
        png.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let placement = dir.join("t.placement.toml");
    let text = std::fs::read_to_string(&placement).unwrap();
    let other: String = text
        .lines()
        .map(|l| {
            if l.starts_with("width_px") {
                "width_px = 7".to_string()
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    let wrong = dir.join("wrong.placement.toml");
    std::fs::write(&wrong, other).unwrap();
    bad_input(
        &[
            "sensor",
            "scan",
            "--artwork",
            png.to_str().unwrap(),
            "--placement",
            wrong.to_str().unwrap(),
        ],
        "this placement is for another image",
    );
}

#[test]
fn simulation_options_and_live_settings_go_with_their_rig() {
    let dir = scratch_dir("hostile-live-options");
    let settings = dir.join("live.toml");
    std::fs::write(&settings, "").unwrap();
    bad_input(
        &[
            "init",
            "--rig",
            "sim",
            "--live-settings",
            settings.to_str().unwrap(),
        ],
        "--live-settings is for --rig live",
    );
    for extra in [
        ["--backlash", "2"],
        ["--sensor", "ideal"],
        ["--missed-steps", "0.1"],
        ["--mount-offset", "0.5,0"],
    ] {
        let mut args = vec!["init", "--rig", "live", "--port", "/dev/null"];
        args.extend(extra);
        bad_input(&args, &format!("{} is for a simulated rig", extra[0]));
    }
}

#[test]
fn a_mount_offset_is_two_lengths_of_a_few_millimetres() {
    for (value, says) in [
        ("9,0", "a mount offset is at most 5 mm"),
        ("3.6,3.6", "5.091 mm off the roll axis"),
        ("1", "two numbers, X and Y"),
        ("1,2,3", "two numbers, X and Y"),
        ("nan,0", "finite numbers"),
        ("1e400,0", "finite numbers"),
        ("x,y", "finite numbers"),
    ] {
        for command in ["init", "emulate"] {
            let args = [
                command,
                "--rig",
                "sim",
                "--sensor",
                "ideal",
                "--mount-offset",
                value,
            ];
            let args: Vec<&str> = if command == "emulate" {
                args.iter()
                    .copied()
                    .filter(|a| *a != "--rig" && *a != "sim")
                    .collect()
            } else {
                args.to_vec()
            };
            let err = bad_input(&args, says);
            assert!(err.contains("--mount-offset"), "{err}");
        }
    }
    bad_input(
        &[
            "study",
            "repeatability",
            "--runs",
            "1",
            "--sensor",
            "ideal",
            "--mount-offset",
            "9,0",
        ],
        "a mount offset is at most",
    );
}

#[test]
fn the_speed_range_is_the_documented_one() {
    let dir = scratch_dir("hostile-speed");
    let settings = dir.join("live.toml");
    std::fs::write(&settings, "speed = 241\n").unwrap();
    bad_input(
        &["emulate", "--live-settings", settings.to_str().unwrap()],
        "live.speed",
    );
    let readme =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../README.md")).unwrap();
    assert!(readme.contains("`@STEP`'s speed field, 0–240"));
}

#[test]
fn a_huge_number_in_a_message_is_printed_as_a_number() {
    for args in [
        vec![
            "init",
            "--rig",
            "sim",
            "--sensor",
            "ideal",
            "--missed-steps",
            "1e308",
        ],
        vec![
            "study",
            "repeatability",
            "--sensor",
            "ideal",
            "--spread",
            "1e308",
        ],
        vec!["emulate", "--drop-bytes", "1e308"],
    ] {
        let err = bad_input(&args, "1e308");
        assert!(err.len() < 200, "{err}");
    }
}
