//! `coincide view` as a process: a page for every fixture and for a study, its embedded
//! data checked against the recording read independently; bad input is exit 2, named.

use std::path::{Path, PathBuf};
use std::process::Command;

use coincide_record::Recording;

fn coincide(args: &[&str]) -> (i32, String, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_coincide"))
        .args(args)
        .env("XDG_RUNTIME_DIR", std::env::temp_dir())
        .output()
        .unwrap_or_else(|e| panic!("cannot run coincide: {e}"));
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("coincide-view-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap_or_else(|e| panic!("{}: {e}", d.display()));
    d
}

fn fixtures() -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures");
    let mut v: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "h5"))
        .collect();
    v.sort();
    assert!(v.len() >= 7, "{v:?}");
    v
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap_or_else(|| panic!("{p:?} is not UTF-8"))
}

fn page_data(dir: &Path) -> serde_json::Value {
    let page = dir.join("index.html");
    let html = std::fs::read_to_string(&page).unwrap_or_else(|e| panic!("{}: {e}", page.display()));
    assert!(html.starts_with("<!DOCTYPE html>"), "{}", page.display());
    // Self-contained: nothing fetched from anywhere (the SVG namespace is a name only).
    let rest = html.replace(r#""http://www.w3.org/2000/svg""#, "");
    for outside in ["http://", "https://", "src=", "<link", "fetch(", "import("] {
        assert!(
            !rest.contains(outside),
            "{} holds {outside}",
            page.display()
        );
    }
    coincide_view::page_data(&html).unwrap_or_else(|| panic!("{}: no page data", page.display()))
}

#[test]
fn every_fixture_gives_a_page_with_its_requests_fixes_and_cycles() {
    let out = scratch("fixtures");
    for f in fixtures() {
        let name = f
            .file_stem()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let dir = out.join(&name);
        let (code, stdout, stderr) = coincide(&["view", s(&f), "--out", s(&dir)]);
        assert_eq!(code, 0, "{name}: {stdout}{stderr}");
        assert!(stdout.contains("index.html"), "{stdout}");
        let d = page_data(&dir);
        // The recording, read independently of the view.
        let rec = Recording::open(&f).unwrap_or_else(|e| panic!("{name}: {e}"));
        let requests = d["requests"].as_array().map_or(0, Vec::len);
        assert_eq!(requests, rec.events.len(), "{name}");
        assert!(requests >= 1, "{name}");
        // Fixes: the found seeks of line A (phase 7), step 1 (10), step 2 (11) and the
        // precise waist's head (2).
        let found = |phases: &[u8]| {
            rec.events
                .iter()
                .filter(|r| phases.contains(&r.phase) && r.seek_outcome == 1)
                .count()
        };
        let fixes = d["fixes"].as_array().map_or(0, Vec::len);
        assert_eq!(fixes, found(&[2, 7, 10, 11]), "{name}");
        let cycles = d["cycles"].as_array().map_or(0, Vec::len);
        assert_eq!(
            cycles,
            rec.events.iter().filter(|r| r.phase == 11).count(),
            "{name}"
        );
        let kinds = |k: &str| {
            d["fixes"]
                .as_array()
                .map_or(0, |v| v.iter().filter(|f| f["kind"] == k).count())
        };
        assert_eq!(kinds("line A"), found(&[7]), "{name}");
        assert_eq!(kinds("step 1"), found(&[10]), "{name}");
        assert_eq!(kinds("step 2"), found(&[11]), "{name}");
        // Every request's index, phase and trigger state as recorded.
        for (row, v) in rec
            .events
            .iter()
            .zip(d["requests"].as_array().into_iter().flatten())
        {
            assert_eq!(v["index"].as_u64(), Some(u64::from(row.index)), "{name}");
            assert_eq!(v["fired"].as_bool(), Some(row.fired == 1), "{name}");
            assert_eq!(
                v["phase"].as_str(),
                coincide_record::PHASE_CODES
                    .get(usize::from(row.phase))
                    .copied(),
                "{name}"
            );
            assert!(!v["frames"].as_array().is_none_or(Vec::is_empty), "{name}");
        }
        let truth = rec.events.iter().any(|r| r.truth().is_some());
        assert_eq!(d["has_truth"].as_bool(), Some(truth), "{name}");
        assert_eq!(
            d["hashes"]["target_sha256"].as_str(),
            Some(rec.header.target_sha256.as_str())
        );
        assert_eq!(
            d["hashes"]["events_sha256"].as_str(),
            Some(coincide_record::events_sha256(&rec.events).as_str())
        );
        assert_eq!(
            d["status"].as_str(),
            rec.result.as_ref().map(|r| r.status.as_str())
        );
        assert_eq!(
            d["file"]["sha256"].as_str().map(str::len),
            Some(64),
            "{name}"
        );
    }
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn replay_shows_the_recorded_and_new_requests_up_to_the_end() {
    let out = scratch("replay");
    let f = fixtures()
        .into_iter()
        .find(|p| p.ends_with("ideal-sim-backlash-rereads.h5"))
        .unwrap_or_else(|| panic!("fixture missing"));
    let (code, stdout, stderr) = coincide(&["view", s(&f), "--replay", "--out", s(&out)]);
    assert_eq!(code, 0, "{stdout}{stderr}");
    let d = page_data(&out);
    let r = &d["replay"];
    assert_eq!(r["status"], "matches", "{r}");
    assert_eq!(r["diverged_at"], serde_json::Value::Null);
    let rows = r["rows"].as_array().map_or(0, Vec::len);
    assert_eq!(rows, d["requests"].as_array().map_or(0, Vec::len));
    assert_eq!(r["matched"].as_u64(), Some(rows as u64));
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn a_study_folder_gives_histograms_with_whole_counts_and_failures_with_commands() {
    let dir = scratch("study");
    let study = dir.join("study");
    let (code, o, e) = coincide(&[
        "study",
        "repeatability",
        "--sensor",
        "ideal",
        "--runs",
        "40",
        "--spread",
        "10",
        "--travel",
        "10",
        "--out",
        s(&study),
    ]);
    assert_eq!(code, 0, "{o}{e}");
    let (code, o, e) = coincide(&["view", s(&study), "--out", s(&study)]);
    assert_eq!(code, 0, "{o}{e}");
    let d = page_data(&study);
    assert_eq!(d["study"], "repeatability");
    assert_eq!(d["runs"].as_u64(), Some(40));
    let succeeded = d["succeeded"].as_u64().unwrap_or(0);
    let failed = d["failed"].as_u64().unwrap_or(0);
    assert_eq!(succeeded + failed, 40);
    assert!(
        failed >= 1 && succeeded >= 1,
        "this spread should give both: {d}"
    );
    for h in d["histograms"].as_array().into_iter().flatten() {
        let counts: Vec<u64> = h["counts"]
            .as_array()
            .into_iter()
            .flatten()
            .map(|c| {
                c.as_u64()
                    .unwrap_or_else(|| panic!("a count that is not whole: {c}"))
            })
            .collect();
        if h["id"]
            .as_str()
            .is_some_and(|id| id.starts_with("error") || id.starts_with("joint"))
        {
            assert_eq!(counts.iter().sum::<u64>(), succeeded, "{}", h["id"]);
        }
        assert_eq!(h["edges"].as_array().map_or(0, Vec::len), counts.len() + 1);
        assert!(h["mean"].is_number() && h["std"].is_number());
    }
    let failures = d["failures"].as_array().cloned().unwrap_or_default();
    assert_eq!(failures.len() as u64, failed);
    let command = failures[0]["command"].as_str().unwrap_or_default();
    assert!(
        command.starts_with("coincide init --rig sim --sensor ideal"),
        "{command}"
    );
    assert!(
        command.contains("--seed ") && command.contains("--start waist="),
        "{command}"
    );
    // The page links the folder's plots, written beside it.
    let files: Vec<&str> = d["files"]
        .as_array()
        .into_iter()
        .flatten()
        .filter_map(|f| f.as_str())
        .collect();
    assert!(files.contains(&"repeatability-x.png"), "{files:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_input_is_exit_2_with_a_message_that_names_it() {
    let dir = scratch("bad");
    let readme = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/README.md");
    let out = dir.join("out");
    // Not a recording.
    let (code, o, e) = coincide(&["view", s(&readme), "--out", s(&out)]);
    assert_eq!(code, 2, "{o}{e}");
    assert!(
        e.starts_with("error: ")
            && e.contains("README.md")
            && e.contains("not a readable HDF5 file"),
        "{e}"
    );
    assert!(!out.join("index.html").exists());
    // Missing.
    let (code, _, e) = coincide(&["view", s(&dir.join("none.h5")), "--out", s(&out)]);
    assert_eq!(code, 2);
    assert!(
        e.contains("none.h5") && e.contains("give a recording"),
        "{e}"
    );
    // An output that cannot be a folder: a file, and a folder under a file.
    let file = dir.join("a-file");
    std::fs::write(&file, b"x").unwrap_or_else(|e| panic!("{e}"));
    let fixture = fixtures().remove(0);
    for bad in [file.clone(), file.join("below")] {
        let (code, o, e) = coincide(&["view", s(&fixture), "--out", s(&bad)]);
        assert_eq!(code, 2, "{}: {o}{e}", bad.display());
        assert!(e.contains("--out") && e.contains(s(&bad)), "{e}");
    }
    // A folder that is not a study's, and --replay on a study.
    let (code, _, e) = coincide(&["view", s(&dir), "--out", s(&out)]);
    assert_eq!(code, 2);
    assert!(e.contains("no study runs' file"), "{e}");
    let (code, _, e) = coincide(&["view", s(&dir), "--replay", "--out", s(&out)]);
    assert_eq!(code, 2);
    assert!(e.contains("--replay is for a recording"), "{e}");
    // A negative tolerance.
    let (code, _, e) = coincide(&[
        "view",
        s(&fixture),
        "--replay",
        "--tolerance",
        "-1",
        "--out",
        s(&out),
    ]);
    assert_eq!(code, 2);
    assert!(e.contains("--tolerance"), "{e}");
    // No --out.
    let (code, _, e) = coincide(&["view", s(&fixture)]);
    assert_eq!(code, 2);
    assert!(e.contains("--out"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn help_explains_the_page_with_units() {
    let (code, o, _) = coincide(&["view", "--help"]);
    assert_eq!(code, 0);
    for word in [
        "index.html",
        "file://",
        "mm",
        "µm",
        "half-steps",
        "--replay",
        "coincide init",
        "Exit status",
    ] {
        assert!(o.contains(word), "{word} missing from: {o}");
    }
}
