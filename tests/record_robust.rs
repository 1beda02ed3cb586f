//! Recordings that cannot crash, hang or fool the reader (issue 16, findings 5, 6 and
//! 11): damaged files end in exit 2 within seconds, changed observations never replay as
//! "matches", and two runs recording to one path cannot share it.
//!
//! The reader runs in a child process where a damaged file could crash it (an abort or
//! a segfault inside libhdf5 would otherwise kill the whole test binary): the child is
//! this test binary again, running `child_process_entry` with the arguments in
//! `COINCIDE_TEST_CHILD_ARGS`, under a memory limit and a timeout.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use coincide_record::EventRow;
use coincide_tests::{coincide, copy_fixture, fixtures_dir, scratch_dir, set_text, tamper};

const CHILD_ENV: &str = "COINCIDE_TEST_CHILD_ARGS";

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
#[ignore = "the child process of the isolated tests below; they start it with its arguments"]
fn child_process_entry() {
    let Ok(args) = std::env::var(CHILD_ENV) else {
        return;
    };
    let args: Vec<&str> = args.split('\u{1f}').collect();
    let (code, out, err) = coincide(&args);
    println!("\n<<<STDOUT\n{out}STDOUT>>>");
    eprintln!("\n<<<STDERR\n{err}STDERR>>>");
    std::process::exit(i32::from(code));
}

/// How an isolated `coincide` ended (shown whole, through `Debug`, when a check fails).
#[derive(Debug)]
#[allow(dead_code)]
struct Isolated {
    /// The exit status; `None` if a signal ended it (a crash) or the timeout did.
    code: Option<i32>,
    timed_out: bool,
    elapsed: Duration,
    stdout: String,
    stderr: String,
}

fn between(text: &str, open: &str, close: &str) -> String {
    match (text.find(open), text.rfind(close)) {
        (Some(a), Some(b)) if a + open.len() <= b => text[a + open.len()..b].to_string(),
        _ => text.to_string(),
    }
}

/// Runs `coincide args` in a child process with 8 GiB of address space at most, killed
/// after `limit`.
fn isolated(args: &[&str], limit: Duration) -> Isolated {
    let exe = std::env::current_exe().unwrap();
    let mut child = Command::new("sh")
        .arg("-c")
        .arg("ulimit -v 8388608 && exec \"$0\" \"$@\"")
        .arg(&exe)
        .args([
            "--exact",
            "record_robust::child_process_entry",
            "--ignored",
            "--nocapture",
            "--test-threads=1",
            "-q",
        ])
        .env(CHILD_ENV, args.join("\u{1f}"))
        .env("XDG_RUNTIME_DIR", std::env::temp_dir())
        // libhdf5 opens files without O_CLOEXEC and flock()s them: a child forked by
        // another test thread while this process has a recording open inherits that
        // lock and holds it for its life, and this child's open then fails with EAGAIN.
        // The children only read; the project's own lock guards writers.
        .env("HDF5_USE_FILE_LOCKING", "FALSE")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let started = Instant::now();
    let mut timed_out = false;
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if started.elapsed() > limit {
            let _ = child.kill();
            timed_out = true;
            break child.wait().unwrap();
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    let elapsed = started.elapsed();
    let out = child.wait_with_output().unwrap();
    Isolated {
        code: if timed_out { None } else { status.code() },
        timed_out,
        elapsed,
        stdout: between(
            &String::from_utf8_lossy(&out.stdout),
            "<<<STDOUT\n",
            "STDOUT>>>",
        ),
        stderr: between(
            &String::from_utf8_lossy(&out.stderr),
            "<<<STDERR\n",
            "STDERR>>>",
        ),
    }
}

#[test]
fn a_recording_claiming_2_27_rows_is_refused_in_seconds_without_the_allocation() {
    let dir = scratch_dir("huge-rows");
    let f = copy_fixture(&dir, "ideal-analytic.h5", "huge.h5");
    coincide_tests::h5_open_rw(&f)
        .dataset("events")
        .unwrap()
        .resize(1usize << 27)
        .unwrap();
    let r = isolated(&["replay", s(&f)], Duration::from_secs(30));
    assert_eq!(r.code, Some(2), "{r:?}");
    assert!(r.elapsed < Duration::from_secs(10), "{r:?}");
    assert!(r.stderr.contains("rows"), "{r:?}");
}

/// What one damaged file did.
#[derive(Debug, Default)]
struct Tally {
    tried: usize,
    refused: usize,
    diverged: usize,
    matched: usize,
    matched_changed: Vec<String>,
    bad: Vec<String>,
    slowest: Duration,
}

/// The recording as the reader sees it, for comparing a damaged copy with its source.
fn content(path: &Path) -> Option<String> {
    let r = coincide_record::Recording::open(path).ok()?;
    Some(format!(
        "{} {} {:?} {:?} {:?}",
        r.schema_version, r.complete, r.header, r.events, r.result
    ))
}

fn damage(source: &Path, dir: &Path, tag: &str) -> Tally {
    let bytes = std::fs::read(source).unwrap();
    let original = content(source).unwrap();
    let n = bytes.len();
    let mut cases: Vec<(String, Vec<u8>)> = Vec::new();
    // Every 97th byte; COINCIDE_DAMAGE_STRIDE=1 tries them all.
    let stride = std::env::var("COINCIDE_DAMAGE_STRIDE")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(97);
    for at in (0..n).step_by(stride) {
        let mut b = bytes.clone();
        b[at] ^= 0xff;
        cases.push((format!("byte {at} flipped"), b));
    }
    for len in [
        0,
        8,
        100,
        512,
        2048,
        n / 4,
        n / 2,
        3 * n / 4,
        n - 100,
        n - 1,
    ] {
        cases.push((format!("cut to {len} bytes"), bytes[..len].to_vec()));
    }
    let mut t = Tally::default();
    let f = dir.join(format!("{tag}-damaged.h5"));
    for (what, b) in cases {
        std::fs::write(&f, &b).unwrap();
        let r = isolated(&["replay", s(&f)], Duration::from_secs(20));
        t.tried += 1;
        t.slowest = t.slowest.max(r.elapsed);
        match r.code {
            Some(2) => t.refused += 1,
            Some(1) => t.diverged += 1,
            Some(0) => {
                t.matched += 1;
                if content(&f).as_deref() != Some(original.as_str()) {
                    t.matched_changed.push(what.clone());
                }
            }
            _ => t.bad.push(format!("{what}: {r:?}")),
        }
        if r.elapsed > Duration::from_secs(10) {
            t.bad.push(format!("{what}: took {:?}", r.elapsed));
        }
    }
    eprintln!("{tag}: {t:?}");
    t
}

#[test]
fn flipped_bytes_and_truncations_of_recordings_end_in_a_clean_refusal_or_a_genuine_match() {
    let dir = scratch_dir("damaged");
    // A version-1 fixture (variable-length texts, no checksums) and a recording made now.
    let old = damage(&fixtures_dir().join("ideal-analytic.h5"), &dir, "v1");
    let fresh = dir.join("fresh.h5");
    let (code, _, err) = coincide(&["init", "--record", s(&fresh)]);
    assert_eq!(code, 0, "{err}");
    let new = damage(&fresh, &dir, "current");
    for t in [&old, &new] {
        assert!(
            t.bad.is_empty(),
            "crashes, hangs or odd exits: {:#?}",
            t.bad
        );
        assert!(t.tried > 150 && t.refused > t.tried / 2, "{t:?}");
    }
    // The current format checksums everything it holds: a damaged file never matches
    // unless what the reader sees is the recording itself.
    assert!(new.matched_changed.is_empty(), "{:#?}", new.matched_changed);
}

/// Replays `path` (in a child, so that a crash fails only this check) and requires it
/// not to match, naming `what` was changed.
fn refused(path: &Path, what: &str, extra: &[&str]) -> Isolated {
    let args = [&["replay", s(path)], extra].concat();
    let r = isolated(&args, Duration::from_secs(30));
    assert!(
        matches!(r.code, Some(1 | 2)),
        "{what}: a changed recording must not replay as matching: {r:?}"
    );
    r
}

#[test]
fn replay_does_not_match_recordings_whose_observations_or_texts_were_changed() {
    let dir = scratch_dir("changed");
    // A found seek's travel: NaN, infinite, absurd.
    let seek = 1; // ideal-analytic.h5 row 1: waist_shoulder_down, found
    for (i, travel) in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 1e300]
        .into_iter()
        .enumerate()
    {
        let f = copy_fixture(&dir, "ideal-analytic.h5", &format!("travel{i}.h5"));
        tamper(&f, seek, |r| r.seek_travel_rad = travel);
        let r = refused(&f, &format!("seek_travel_rad = {travel}"), &[]);
        assert_eq!(r.code, Some(2), "{r:?}");
        assert!(r.stderr.contains("seek_travel_rad"), "{r:?}");
    }
    // `fired` flipped, or a register changed, on every row in turn: on a recording made
    // now (its rows checksummed) every change is refused; on a version-1 fixture (no
    // checksum) the observations must follow from the requests, which fixes the
    // registers on every row and `fired` everywhere but on a move followed by a move.
    let fresh = dir.join("fresh.h5");
    let (code, _, err) = coincide(&["init", "--record", s(&fresh)]);
    assert_eq!(code, 0, "{err}");
    let fixture = fixtures_dir().join("ideal-analytic.h5");
    for (source, checksummed) in [(&fresh, true), (&fixture, false)] {
        let rows = coincide_record::Recording::open(source).unwrap().events;
        for i in 0..rows.len() {
            let copy = |tag: &str| {
                let f = dir.join(format!("{tag}{i}-{checksummed}.h5"));
                std::fs::copy(source, &f).unwrap();
                f
            };
            let move_then_move =
                rows[i].request == 1 && rows.get(i + 1).is_none_or(|r| r.request == 1);
            if checksummed || !move_then_move {
                let f = copy("fired");
                tamper(&f, i, |r| r.fired ^= 1);
                let (code, out, err) = coincide(&["replay", s(&f)]);
                assert_ne!(
                    code,
                    0,
                    "{}: row {i}: fired flipped, yet: {out}{err}",
                    source.display()
                );
            }
            let f = copy("reg");
            tamper(&f, i, |r| r.reg_waist_rad += 1e-2);
            let (code, out, err) = coincide(&["replay", s(&f)]);
            assert_ne!(
                code,
                0,
                "{}: row {i}: waist register changed, yet: {out}{err}",
                source.display()
            );
            let f = copy("steps");
            tamper(&f, i, |r| r.reg_elbow_half_steps += 1);
            let (code, out, err) = coincide(&["replay", s(&f)]);
            assert_ne!(
                code,
                0,
                "{}: row {i}: elbow half-steps changed, yet: {out}{err}",
                source.display()
            );
        }
    }
    // A seek's wanted state on a row that is not a seek (row 3: waist_offset, a move).
    let f = copy_fixture(&dir, "ideal-analytic.h5", "until.h5");
    tamper(&f, 3, |r| r.until = 3);
    let r = refused(&f, "until = 3 on a move", &[]);
    assert_eq!(r.code, Some(2), "{r:?}");
    // The header's and the result's texts.
    for (group, name, value, why) in [
        ("config", "target_sha256", "00".repeat(32), "target_sha256"),
        ("config", "run_json", "{\"rig\": ".to_string(), "run_json"),
        ("config", "rig", "moon".to_string(), "moon"),
        ("", "status", "maybe".to_string(), "maybe"),
        ("result", "status", "maybe".to_string(), "maybe"),
    ] {
        let f = copy_fixture(&dir, "ideal-analytic.h5", &format!("{name}.h5"));
        set_text(&f, group, name, &value);
        let r = refused(&f, &format!("{group}/{name} = {value}"), &[]);
        assert_eq!(r.code, Some(2), "{name}: {r:?}");
        assert!(r.stderr.contains(why), "{name}: {r:?}");
    }
    // Text that is not UTF-8 (a byte of the software's name in the global heap).
    let f = copy_fixture(&dir, "ideal-analytic.h5", "utf8.h5");
    let mut bytes = std::fs::read(&f).unwrap();
    let at = bytes.windows(9).position(|w| w == b"coincide ").unwrap();
    bytes[at + 2] = 0xff;
    std::fs::write(&f, &bytes).unwrap();
    let r = refused(&f, "non-UTF-8 text", &[]);
    assert_eq!(r.code, Some(2), "{r:?}");
    assert!(r.stderr.contains("UTF-8"), "{r:?}");
}

/// `/events` without one of its fields (the others as recorded).
#[derive(hdf5::H5Type, Clone, Copy)]
#[repr(C)]
struct RowWithoutFired {
    index: u32,
    time_s: f64,
    phase: u8,
    cycle: u32,
    request: u8,
    joint: u8,
    delta_rad: f64,
    until: u8,
    reg_waist_rad: f64,
    reg_shoulder_rad: f64,
    reg_elbow_rad: f64,
    reg_waist_half_steps: i64,
    reg_shoulder_half_steps: i64,
    reg_elbow_half_steps: i64,
    seek_outcome: u8,
    seek_travel_rad: f64,
    signal_v: f64,
    true_waist_rad: f64,
    true_shoulder_rad: f64,
    true_elbow_rad: f64,
}

#[test]
fn a_recording_missing_a_field_of_its_events_is_refused_not_read_as_zero() {
    let dir = scratch_dir("missing-field");
    let f = copy_fixture(&dir, "ideal-analytic.h5", "no-fired.h5");
    {
        let h = coincide_tests::h5_open_rw(&f);
        let rows = h.dataset("events").unwrap().read_raw::<EventRow>().unwrap();
        let reduced: Vec<RowWithoutFired> = rows
            .iter()
            .map(|r| RowWithoutFired {
                index: r.index,
                time_s: r.time_s,
                phase: r.phase,
                cycle: r.cycle,
                request: r.request,
                joint: r.joint,
                delta_rad: r.delta_rad,
                until: r.until,
                reg_waist_rad: r.reg_waist_rad,
                reg_shoulder_rad: r.reg_shoulder_rad,
                reg_elbow_rad: r.reg_elbow_rad,
                reg_waist_half_steps: r.reg_waist_half_steps,
                reg_shoulder_half_steps: r.reg_shoulder_half_steps,
                reg_elbow_half_steps: r.reg_elbow_half_steps,
                seek_outcome: r.seek_outcome,
                seek_travel_rad: r.seek_travel_rad,
                signal_v: r.signal_v,
                true_waist_rad: r.true_waist_rad,
                true_shoulder_rad: r.true_shoulder_rad,
                true_elbow_rad: r.true_elbow_rad,
            })
            .collect();
        h.unlink("events").unwrap();
        h.new_dataset_builder()
            .with_data(&reduced)
            .create("events")
            .unwrap();
    }
    let (code, out, err) = coincide(&["replay", s(&f)]);
    assert_eq!(code, 2, "{out}{err}");
    assert!(err.contains("fired"), "{err}");
}

#[test]
fn replay_tolerance_um_must_be_a_non_negative_number() {
    let f = fixtures_dir().join("ideal-analytic.h5");
    for bad in ["nan", "-1", "inf"] {
        let (code, out, err) = coincide(&[
            "replay",
            s(&f),
            "--rig",
            "sim",
            &format!("--tolerance-um={bad}"),
        ]);
        assert_eq!(code, 2, "--tolerance-um {bad}: {out}{err}");
        assert!(err.contains("--tolerance-um"), "{err}");
    }
}

#[test]
fn two_runs_recording_to_one_path_one_records_and_the_other_is_refused_clearly() {
    let dir = scratch_dir("two-writers");
    for round in 0..6 {
        let f = dir.join(format!("run{round}.h5"));
        let runs: Vec<_> = (0..2)
            .map(|_| {
                let f = f.clone();
                std::thread::spawn(move || {
                    let t = Instant::now();
                    let r = coincide(&[
                        "init",
                        "--rig",
                        "sim",
                        "--sensor",
                        "ideal",
                        "--record",
                        s(&f),
                    ]);
                    (r, t.elapsed())
                })
            })
            .collect();
        let results: Vec<_> = runs.into_iter().map(|h| h.join().unwrap()).collect();
        let ok = results.iter().filter(|((c, _, _), _)| *c == 0).count();
        assert_eq!(ok, 1, "round {round}: exactly one run records: {results:?}");
        for ((code, _, err), _) in &results {
            if *code != 0 {
                assert_eq!(*code, 2, "round {round}: {err}");
                assert!(
                    err.contains("being recorded by another coincide")
                        || err.contains("exists already"),
                    "round {round}: {err}"
                );
                assert!(!err.contains("H5F"), "round {round}: raw HDF5 text: {err}");
            }
        }
        let (code, out, err) = coincide(&["replay", s(&f)]);
        assert_eq!(code, 0, "round {round}: {out}{err}");
        assert!(!dir.join(format!("run{round}.h5.tmp")).exists());
    }
}
