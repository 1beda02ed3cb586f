//! The real `coincide` binary as a process: exit statuses and streams.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers fail loudly by design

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

/// Runs the binary under a 200 MB address-space limit (so nothing it does can hold more
/// resident), killed after 20 s if it has not ended; returns its exit code, its
/// standard error and how long it ran.
fn bounded(args: &[&str]) -> (Option<i32>, String, std::time::Duration) {
    let started = std::time::Instant::now();
    let mut child = Command::new("sh")
        .arg("-c")
        .arg("ulimit -v 204800; exec \"$0\" \"$@\"")
        .arg(env!("CARGO_BIN_EXE_coincide"))
        .args(args)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("cannot run coincide: {e}"));
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            let mut err = String::new();
            use std::io::Read;
            child
                .stderr
                .take()
                .unwrap()
                .read_to_string(&mut err)
                .unwrap();
            return (status.code(), err, started.elapsed());
        }
        if started.elapsed() > std::time::Duration::from_secs(20) {
            let _ = child.kill();
            panic!("coincide {} did not end within 20 s", args.join(" "));
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
}

fn mkfifo(path: &std::path::Path) {
    let ok = Command::new("mkfifo").arg(path).status().unwrap().success();
    assert!(ok, "mkfifo {}", path.display());
}

/// Issue 26: merge, view, replay and record refuse FIFOs, devices and links to them
/// with exit 2 within 1 s, with at most 200 MB of address space (so of resident memory).
#[test]
fn fifos_devices_and_links_to_them_are_refused_within_a_second_in_bounded_memory() {
    let dir = std::env::temp_dir().join(format!("coincide-bin-fifo-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let shards = dir.join("study");
    let o = coincide(&[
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
        shards.to_str().unwrap(),
    ]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let with_fifo = dir.join("with-fifo");
    std::fs::create_dir_all(&with_fifo).unwrap();
    std::fs::copy(
        shards.join("repeatability-shard-0-of-1.jsonl"),
        with_fifo.join("repeatability-shard-0-of-1.jsonl"),
    )
    .unwrap();
    mkfifo(&with_fifo.join("stray.jsonl"));
    let with_zero = dir.join("with-zero");
    std::fs::create_dir_all(&with_zero).unwrap();
    std::os::unix::fs::symlink("/dev/zero", with_zero.join("zero.jsonl")).unwrap();
    let fifo_h5 = dir.join("pipe.h5");
    mkfifo(&fifo_h5);
    let zero_h5 = dir.join("zero.h5");
    std::os::unix::fs::symlink("/dev/zero", &zero_h5).unwrap();
    let rec = dir.join("rec.h5");
    mkfifo(&dir.join("rec.h5.lock"));
    let page = dir.join("page");
    let s = |p: &std::path::Path| p.to_str().unwrap().to_owned();
    let cases: Vec<(Vec<String>, &str)> = vec![
        (vec!["study".into(), "merge".into(), s(&with_fifo)], "FIFO"),
        (
            vec!["study".into(), "merge".into(), s(&with_zero)],
            "character device",
        ),
        (
            vec!["view".into(), s(&with_fifo), "--out".into(), s(&page)],
            "FIFO",
        ),
        (
            vec!["view".into(), s(&with_zero), "--out".into(), s(&page)],
            "character device",
        ),
        (vec!["replay".into(), s(&fifo_h5)], "FIFO"),
        (vec!["replay".into(), s(&zero_h5)], "character device"),
        (
            vec!["view".into(), s(&fifo_h5), "--out".into(), s(&page)],
            "FIFO",
        ),
        (
            vec!["view".into(), s(&zero_h5), "--out".into(), s(&page)],
            "character device",
        ),
        (vec!["init".into(), "--record".into(), s(&rec)], "FIFO"),
    ];
    for (args, says) in cases {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let (code, err, took) = bounded(&args);
        assert_eq!(code, Some(2), "coincide {}: {err}", args.join(" "));
        assert!(
            err.contains(says),
            "coincide {}: should say {says}: {err}",
            args.join(" ")
        );
        assert!(
            took < std::time::Duration::from_secs(1),
            "coincide {}: took {took:?}",
            args.join(" ")
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Issue 26: SIGTERM or SIGINT ends a command without leaving its temporary files (a
/// recording's lock and `.tmp`, a `.partial` output) behind, with exit status 130.
#[test]
fn sigterm_and_sigint_leave_no_temporary_files() {
    let dir = std::env::temp_dir().join(format!("coincide-bin-sigterm-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    for (signal, name) in [("TERM", "term.h5"), ("INT", "int.h5")] {
        let rec = dir.join(name);
        // A simulated run on the reference backend: minutes, so the signal comes while
        // it holds its lock (taken before the work) and has written its first flush.
        let mut child = Command::new(env!("CARGO_BIN_EXE_coincide"))
            .args(["init", "--rig", "sim", "--backend", "reference", "--record"])
            .arg(&rec)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        let lock = dir.join(format!("{name}.lock"));
        let started = std::time::Instant::now();
        while !lock.exists() {
            assert!(started.elapsed().as_secs() < 60, "no lock file after 60 s");
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
        std::thread::sleep(std::time::Duration::from_millis(200));
        let ok = Command::new("kill")
            .args([&format!("-{signal}"), &child.id().to_string()])
            .status()
            .unwrap()
            .success();
        assert!(ok);
        let status = child.wait().unwrap();
        assert_eq!(status.code(), Some(130), "SIG{signal}");
        let left: Vec<String> = std::fs::read_dir(&dir)
            .unwrap()
            .filter_map(|e| e.ok()?.file_name().into_string().ok())
            .filter(|n| n.starts_with(name) && n != name)
            .collect();
        assert!(left.is_empty(), "SIG{signal} left {left:?}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Issue 26: SIGTERM while `study merge --out` writes a large CSV (tens of MB) leaves no
/// hidden `.partial` file in the folder.
#[test]
fn sigterm_during_merge_leaves_no_partial_file() {
    let dir = std::env::temp_dir().join(format!("coincide-bin-merge-term-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let shards = dir.join("study");
    let o = coincide(&[
        "study",
        "repeatability",
        "--sensor",
        "ideal",
        "--runs",
        "1",
        "--shard",
        "0/1",
        "--quiet",
        "--out",
        shards.to_str().unwrap(),
    ]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    // The one-run shard made a 300,000-run one: the header's counts raised, its row
    // repeated under every index (each a valid row).
    let file = shards.join("repeatability-shard-0-of-1.jsonl");
    let text = std::fs::read_to_string(&file).unwrap();
    let mut lines = text.lines();
    let n = 300_000;
    let header = lines
        .next()
        .unwrap()
        .replacen("\"total_runs\":1,", &format!("\"total_runs\":{n},"), 1)
        .replacen("\"runs\":1", &format!("\"runs\":{n}"), 1);
    assert!(header.contains(&format!("\"total_runs\":{n}")), "{header}");
    let row = lines.next().unwrap();
    assert!(row.starts_with("{\"index\":0,"), "{row}");
    let mut big = header + "\n";
    for i in 0..n {
        big.push_str(&row.replacen("{\"index\":0,", &format!("{{\"index\":{i},"), 1));
        big.push('\n');
    }
    std::fs::write(&file, big).unwrap();
    let out = dir.join("merged");
    std::fs::create_dir_all(&out).unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_coincide"))
        .args(["study", "merge", "--quiet", "--format", "json", "--out"])
        .arg(&out)
        .arg(&shards)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let partial = || {
        std::fs::read_dir(&out)
            .unwrap()
            .filter_map(|e| e.ok()?.file_name().into_string().ok())
            .filter(|n| n.ends_with(".partial"))
            .collect::<Vec<_>>()
    };
    let started = std::time::Instant::now();
    // Wait for a temporary output to appear, then interrupt the write.
    loop {
        if !partial().is_empty() {
            break;
        }
        if let Some(status) = child.try_wait().unwrap() {
            panic!("merge ended ({status}) before a .partial file was seen");
        }
        assert!(
            started.elapsed().as_secs() < 120,
            "no .partial file within 120 s"
        );
        std::thread::sleep(std::time::Duration::from_micros(200));
    }
    let ok = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap()
        .success();
    assert!(ok);
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(130), "{status}");
    assert!(partial().is_empty(), "left {:?}", partial());
    let _ = std::fs::remove_dir_all(&dir);
}

/// `init --rig sim --sensor ideal --format json` with `extra`, parsed.
fn init_json(extra: &[&str]) -> serde_json::Value {
    let mut args = vec![
        "init", "--rig", "sim", "--sensor", "ideal", "--format", "json",
    ];
    args.extend(extra);
    let o = coincide(&args);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).unwrap()
}

#[test]
fn a_true_mount_offset_moves_the_sensed_point_and_the_engine_does_not_know() {
    let plain = init_json(&[]);
    let x = |j: &serde_json::Value| j["error_um"]["x"].as_f64().unwrap();
    let waist = |j: &serde_json::Value| j["final_pose"]["waist_deg"].as_f64().unwrap();
    // Along the arm's plane: the sensor, 0.5 mm farther out than the engine believes,
    // reaches line B with W 0.5 mm short of it, so the true wrist lies 0.5 mm inside the
    // reported one, to within an elbow half-step of hand motion (0.27 mm).
    for (offset, shift_um) in [("0.5,0", -500.0), ("-0.5,0", 500.0), ("1,0", -1000.0)] {
        let moved = init_json(&["--mount-offset", offset]);
        let d = x(&moved) - x(&plain);
        assert!((d - shift_um).abs() < 270.0, "{offset}: Δx {d} µm");
    }
    // Across it (counter-clockwise): line A is reached 0.5 mm early, so the waist ends
    // 0.5 mm / R clockwise (R about the wrist's radius: line A is sought a little
    // farther out), within 1.5 waist half-steps (0.076°): each run's fix is quantized to
    // the half-step, so their difference is within one, and R is approximate.
    let r = plain["wrist_mm"]["x"].as_f64().unwrap();
    for (offset, sign) in [("0,0.5", -1.0), ("0,-0.5", 1.0)] {
        let moved = init_json(&["--mount-offset", offset]);
        let d = waist(&moved) - waist(&plain);
        let want = sign * (0.5 / r).to_degrees();
        assert!(
            (d - want).abs() < 0.076,
            "{offset}: Δwaist {d}° (want {want}°)"
        );
        assert_eq!(
            x(&moved),
            x(&plain),
            "{offset}: the radial fix does not move"
        );
    }
}
