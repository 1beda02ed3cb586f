//! The real `coincide` binary as a process: exit statuses and streams.

use std::process::Command;

fn coincide(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_coincide"))
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("cannot run coincide: {e}"))
}

#[test]
fn main_job_exits_0_and_prints_the_result() {
    let o = coincide(&["init"]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains("residual") && out.contains("final pose"),
        "{out}"
    );
}

#[test]
fn bad_input_exits_2_with_one_message_on_stderr() {
    let o = coincide(&["init", "--start", "elbow=300"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(o.stdout.is_empty());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.starts_with("error: start pose:"), "{err}");

    let o = coincide(&["paper", "table", "--cycles", "many"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("invalid value 'many'"));
}

#[test]
fn help_and_version_exit_0() {
    for args in [
        &["--help"][..],
        &["--version"],
        &["paper", "table", "--help"],
    ] {
        let o = coincide(args);
        assert_eq!(o.status.code(), Some(0), "{args:?}");
        assert!(!o.stdout.is_empty());
    }
}

#[test]
fn shard_slurm_reads_the_array_task_from_the_environment() {
    let dir = std::env::temp_dir().join(format!("coincide-slurm-env-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let run = |id: &str, min: Option<&str>, count: &str| {
        let mut c = Command::new(env!("CARGO_BIN_EXE_coincide"));
        c.args(["study", "repeatability", "--sensor", "ideal", "--runs", "6"])
            .args(["--shard", "slurm", "--quiet", "--out"])
            .arg(&dir)
            .env("SLURM_ARRAY_TASK_ID", id)
            .env("SLURM_ARRAY_TASK_COUNT", count)
            .env_remove("SLURM_ARRAY_TASK_MIN");
        if let Some(m) = min {
            c.env("SLURM_ARRAY_TASK_MIN", m);
        }
        c.output()
            .unwrap_or_else(|e| panic!("cannot run coincide: {e}"))
    };
    // An array numbered 5-7: task 6 is shard 1 of 3.
    let o = run("6", Some("5"), "3");
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let file = dir.join("repeatability-shard-1-of-3.jsonl");
    let text = std::fs::read_to_string(&file).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
    // The header and runs 2 and 3.
    assert_eq!(text.lines().count(), 3, "{text}");
    assert!(
        text.lines()
            .nth(1)
            .is_some_and(|l| l.starts_with("{\"index\":2,")),
        "{text}"
    );
    // Outside an array job, or a task beyond the count: exit 2 with the reason.
    let o = Command::new(env!("CARGO_BIN_EXE_coincide"))
        .args([
            "study",
            "repeatability",
            "--sensor",
            "ideal",
            "--shard",
            "slurm",
            "--out",
        ])
        .arg(&dir)
        .env_remove("SLURM_ARRAY_TASK_ID")
        .output()
        .unwrap_or_else(|e| panic!("cannot run coincide: {e}"));
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("SLURM_ARRAY_TASK_ID is not set"));
    let o = run("3", None, "3");
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--shard = 3/3"));
    let _ = std::fs::remove_dir_all(&dir);
}

/// A version-1 recording damaged where libhdf5 itself crashes (found by flipping every
/// byte of the fixture, `tests/record_robust.rs`): the binary reads it in a child
/// process first, so the damage ends in exit 2 and a message, not a crash.
#[test]
fn a_recording_that_crashes_libhdf5_is_refused_with_exit_2() {
    let fixture = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../fixtures/ideal-analytic.h5"
    );
    let bytes = std::fs::read(fixture).unwrap();
    let dir = std::env::temp_dir().join(format!("coincide-crash-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut crashed = 0;
    for at in [7257usize, 7259, 13300, 13301, 13302] {
        let mut b = bytes.clone();
        b[at] ^= 0xff;
        let path = dir.join(format!("flipped-{at}.h5"));
        std::fs::write(&path, &b).unwrap();
        let o = coincide(&["replay", path.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "byte {at}: {err}");
        assert!(err.starts_with("error: "), "byte {at}: {err}");
        crashed += usize::from(err.contains("crashed the HDF5 library"));
    }
    // The offsets were the crashing ones when found; at least one still is, or this
    // test no longer shows the isolation at work.
    assert!(
        crashed > 0,
        "none of the known offsets crashes libhdf5 any more"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
