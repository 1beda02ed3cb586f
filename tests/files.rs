//! Issue 26's findings on files and names (the second robustness round): what a folder
//! holds, numbers in a study's files, temporary files, settings files that take garbage,
//! and `--out`. Each test is named after what it guards; every refusal is exit 2 with a
//! message that names what is wrong, and nothing blocks.

use std::path::{Path, PathBuf};
use std::time::Duration;

use coincide_tests::{coincide, scratch_dir};

use crate::hostile::{bad_input, coincide_within, mkfifo};

/// A three-run shard folder of a small ideal-sensor study (its only file, the shard).
fn shard_folder(dir: &Path) -> PathBuf {
    let d = dir.join("study");
    let (code, _, err) = coincide(&[
        "study",
        "repeatability",
        "--sensor",
        "ideal",
        "--runs",
        "3",
        "--shard",
        "0/1",
        "--quiet",
        "--out",
        d.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    d
}

fn shard_file(d: &Path) -> PathBuf {
    d.join("repeatability-shard-0-of-1.jsonl")
}

/// `study merge` of `paths`: exit 2 within 20 s, with `says` in the message.
fn merge_refused(paths: &[&Path], says: &str) -> String {
    let mut args = vec!["study", "merge"];
    args.extend(paths.iter().map(|p| p.to_str().unwrap()));
    bad_input(&args, says)
}

#[test]
fn a_fifo_named_jsonl_in_a_shard_folder_is_refused_by_name_without_blocking() {
    let dir = scratch_dir("files-fifo-shard");
    let d = shard_folder(&dir);
    let fifo = mkfifo(&d, "stray.jsonl");
    let err = merge_refused(&[&d], "FIFO");
    assert!(err.contains("stray.jsonl"), "{err}");
    // Given by name, a FIFO is a FIFO, not "no such file or folder".
    let err = merge_refused(&[&fifo], "is a FIFO (named pipe), not a shard file");
    assert!(!err.contains("no such file"), "{err}");
    let out = dir.join("page");
    bad_input(
        &["view", d.to_str().unwrap(), "--out", out.to_str().unwrap()],
        "FIFO",
    );
}

#[test]
fn a_jsonl_link_to_dev_zero_is_refused_before_it_is_read() {
    let dir = scratch_dir("files-zero-link");
    let d = shard_folder(&dir);
    std::os::unix::fs::symlink("/dev/zero", d.join("zero.jsonl")).unwrap();
    let err = merge_refused(&[&d], "character device");
    assert!(err.contains("zero.jsonl"), "{err}");
    // A dangling link is named as one.
    std::fs::remove_file(d.join("zero.jsonl")).unwrap();
    std::os::unix::fs::symlink(dir.join("gone"), d.join("gone.jsonl")).unwrap();
    merge_refused(&[&d], "dangling link");
}

#[test]
fn an_overlong_line_in_a_shard_file_is_refused() {
    let dir = scratch_dir("files-long-line");
    let d = shard_folder(&dir);
    let mut text = std::fs::read_to_string(shard_file(&d)).unwrap();
    text.push_str(&"x".repeat(coincide_run::study::MAX_SHARD_LINE_BYTES + 10));
    std::fs::write(shard_file(&d), text).unwrap();
    merge_refused(&[&d], "a line longer than");
}

/// Replaces `from` by `to` in the first row of the shard file (which must hold it).
fn edit_first_row(d: &Path, from: &str, to: &str) {
    let text = std::fs::read_to_string(shard_file(d)).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    assert!(lines[1].contains(from), "{}", lines[1]);
    lines[1] = lines[1].replacen(from, to, 1);
    std::fs::write(shard_file(d), lines.join("\n") + "\n").unwrap();
}

#[test]
fn a_wrist_error_beyond_a_metre_is_refused_and_merge_ends() {
    let dir = scratch_dir("files-huge-error");
    let d = shard_folder(&dir);
    let row = std::fs::read_to_string(shard_file(&d)).unwrap();
    let x = row
        .lines()
        .nth(1)
        .and_then(|l| l.split("\"error_x_um\":").nth(1))
        .and_then(|r| r.split([',', '}']).next())
        .unwrap()
        .to_owned();
    edit_first_row(&d, &format!("\"error_x_um\":{x}"), "\"error_x_um\":1e155");
    // Before: the CSV written, then 100 % CPU for ever (the square overflowed).
    let out = dir.join("merged");
    let (code, _, err) = coincide_within(
        Duration::from_secs(20),
        &[
            "study",
            "merge",
            "--out",
            out.to_str().unwrap(),
            d.to_str().unwrap(),
        ],
    );
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("error_x_um = 1e155") && err.contains("line 2"),
        "{err}"
    );
}

#[test]
fn a_joint_error_beyond_any_register_is_refused() {
    let dir = scratch_dir("files-huge-joint");
    let d = shard_folder(&dir);
    let text = std::fs::read_to_string(shard_file(&d)).unwrap();
    let row = text.lines().nth(1).unwrap();
    let at = row.find("\"joint_error_half_steps\":[").unwrap() + 26;
    let first = row[at..].split(',').next().unwrap().to_owned();
    edit_first_row(
        &d,
        &format!("\"joint_error_half_steps\":[{first},"),
        &format!("\"joint_error_half_steps\":[{},", i64::MAX),
    );
    merge_refused(&[&d], "past any register");
}

#[test]
fn a_record_lock_that_is_a_fifo_is_refused_without_blocking() {
    let dir = scratch_dir("files-lock-fifo");
    let rec = dir.join("run.h5");
    mkfifo(&dir, "run.h5.lock");
    bad_input(
        &["init", "--record", rec.to_str().unwrap()],
        "is a FIFO (named pipe), not a regular file",
    );
    assert!(!rec.exists() && !dir.join("run.h5.tmp").exists());
}

#[test]
fn a_refused_or_finished_record_leaves_no_temporary_or_lock_file() {
    let dir = scratch_dir("files-record-tmp");
    let left = || {
        let mut names: Vec<String> = std::fs::read_dir(&dir)
            .unwrap()
            .filter_map(|e| e.ok()?.file_name().into_string().ok())
            .collect();
        names.sort();
        names
    };
    // Refused at the start check (an elbow beyond its stop): the refusal is recorded,
    // and nothing else stays behind.
    let refused = dir.join("refused.h5");
    let (code, _, err) = coincide(&[
        "init",
        "--start",
        "elbow=300",
        "--record",
        refused.to_str().unwrap(),
    ]);
    assert_eq!(code, 2, "{err}");
    assert_eq!(left(), ["refused.h5"]);
    // Refused because the recording exists: nothing is created.
    let (code, _, err) = coincide(&["init", "--record", refused.to_str().unwrap()]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("exists already"), "{err}");
    assert_eq!(left(), ["refused.h5"]);
    let done = dir.join("done.h5");
    let (code, _, err) = coincide(&["init", "--record", done.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(left(), ["done.h5", "refused.h5"]);
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn placement_files_refuse_unknown_keys_wrong_arity_and_another_targets_name() {
    let dir = scratch_dir("files-placement");
    let png = dir.join("t.png");
    let (code, _, err) = coincide(&[
        "target",
        "render",
        "--dpi",
        "100",
        "--out",
        png.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let good = std::fs::read_to_string(dir.join("t.placement.toml")).unwrap();
    for (name, text, says) in [
        (
            "rotation.toml",
            format!("{good}rotation_deg = 90\n"),
            "unknown field `rotation_deg`",
        ),
        (
            "typo.toml",
            good.replace("dpi =", "dpl ="),
            "unknown field `dpl`",
        ),
        (
            "three.toml",
            good.replace("top_left_mm = [", "top_left_mm = [1.0, "),
            "invalid length 3, expected an array of 2 values",
        ),
        (
            "other.toml",
            good.replace("\"teachmover-t\"", "\"another-t\""),
            "this placement is for the target 'another-t'",
        ),
    ] {
        let p = write(&dir, name, &text);
        bad_input(
            &[
                "init",
                "--rig",
                "sim",
                "--sensor",
                "ideal",
                "--artwork",
                png.to_str().unwrap(),
                "--placement",
                p.to_str().unwrap(),
            ],
            says,
        );
    }
}

#[test]
fn a_start_region_range_must_be_two_ordered_physical_values() {
    let dir = scratch_dir("files-region");
    for (name, range, says) in [
        (
            "three",
            "[10, 20, 30]",
            "invalid length 3, expected an array of 2 values",
        ),
        (
            "below",
            "[-50, -10]",
            "within [0, 1000] mm above the work surface",
        ),
        (
            "huge",
            "[10, 1e300]",
            "within [0, 1000] mm above the work surface",
        ),
        ("reversed", "[20, 10]", "low ≤ high"),
    ] {
        let p = write(
            &dir,
            &format!("{name}.toml"),
            &format!("face_height_mm = {range}\n"),
        );
        bad_input(
            &[
                "study",
                "tolerance",
                "--sensor",
                "ideal",
                "--runs",
                "2",
                "--region",
                p.to_str().unwrap(),
            ],
            says,
        );
    }
    // Every value in bounds, yet no pose the arm can take: refused, not 100 % failures.
    let p = write(&dir, "unreachable.toml", "beyond_line_b_mm = [900, 1000]\n");
    bad_input(
        &[
            "study",
            "tolerance",
            "--sensor",
            "ideal",
            "--runs",
            "2",
            "--region",
            p.to_str().unwrap(),
        ],
        "none of this one's can",
    );
}

#[test]
fn a_text_with_a_nul_is_refused_not_cut() {
    let dir = scratch_dir("files-nul");
    let target = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../targets/teachmover-t.toml"),
    )
    .unwrap();
    let p = write(
        &dir,
        "nul.toml",
        &target.replace("name = \"teachmover-t\"", "name = \"teach\\u0000mover\""),
    );
    bad_input(&["config", "--target", p.to_str().unwrap()], "target.name");
    let inks = write(&dir, "inks.toml", "\"dye\\u0000x\" = 0.1\n");
    bad_input(
        &["init", "--rig", "sim", "--inks", inks.to_str().unwrap()],
        "without control characters",
    );
}

#[test]
fn a_sweep_of_more_values_than_any_count_is_refused_by_its_count() {
    let err = bad_input(
        &[
            "study",
            "sweep",
            "--sensor",
            "ideal",
            "--param",
            "back-rotation",
            "--values",
            "0:2e299:1",
        ],
        "more than 100,000",
    );
    assert!(err.contains("2e299 values"), "{err}");
}

#[test]
fn every_out_that_is_not_a_folder_is_exit_2_with_one_message() {
    let dir = scratch_dir("files-out");
    let file = write(&dir, "a-file", "");
    let under = file.join("sub");
    let f = file.to_str().unwrap();
    let u = under.to_str().unwrap();
    let shard = shard_folder(&dir);
    let s = shard.to_str().unwrap();
    for out in [f, u] {
        let expected = if out == f {
            format!("--out {f}: it exists and is a regular file, not a folder")
        } else {
            format!("--out {u}: {f} exists and is a regular file, not a folder")
        };
        for args in [
            vec!["paper", "figures", "--out", out],
            vec!["paper", "report", "--out", out],
            vec![
                "study",
                "repeatability",
                "--sensor",
                "ideal",
                "--runs",
                "2",
                "--out",
                out,
            ],
            vec!["study", "merge", "--out", out, s],
            vec!["sensor", "curve", "--out", out],
            vec!["view", s, "--out", out],
        ] {
            let err = bad_input(&args, &expected);
            assert!(
                err.contains("give a folder that can be created and written"),
                "{err}"
            );
            assert!(!err.contains("File exists"), "{err}");
        }
    }
}
