//! A recording killed with SIGKILL mid-run keeps its events (the real binary, a real
//! kill): the file opens, holds every event up to its last flush (at least every seek
//! the run reported), is marked incomplete, and replays as far as it goes.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};

#[test]
fn a_killed_recording_opens_and_keeps_every_flushed_event() {
    let dir = std::env::temp_dir().join(format!("coincide-killed-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("killed.h5");
    // The physical sensor on the CPU reference: a run of many seconds, so the kill lands
    // in the middle of it. -v prints each event after it is recorded.
    let mut child = Command::new(env!("CARGO_BIN_EXE_coincide"))
        .args(["-v", "init", "--rig", "sim", "--backend", "cpu", "--record"])
        .arg(&file)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stderr = BufReader::new(child.stderr.take().unwrap());
    let mut printed = Vec::new();
    for line in stderr.lines() {
        let line = line.unwrap();
        if line.starts_with('[') {
            printed.push(line);
            if printed.len() >= 5 {
                break;
            }
        }
    }
    child.kill().unwrap(); // SIGKILL
    let status = child.wait().unwrap();
    assert!(
        !status.success(),
        "the run ended before the kill: {printed:?}"
    );
    assert_eq!(
        printed.len(),
        5,
        "the run printed too few events: {printed:?}"
    );

    // Every seek printed was flushed with it, and everything before it.
    let last_seek = printed
        .iter()
        .filter(|l| l.contains("  seek "))
        .map(|l| l[1..4].trim().parse::<usize>().unwrap())
        .max()
        .unwrap();
    let rec = coincide_record::Recording::open(&file).unwrap();
    assert!(!rec.complete);
    assert!(rec.result.is_none());
    assert!(
        rec.events.len() > last_seek,
        "{} events on disk; the run had printed seek {last_seek}",
        rec.events.len()
    );
    for (i, row) in rec.events.iter().enumerate() {
        assert_eq!(row.index as usize, i);
    }

    let out = Command::new(env!("CARGO_BIN_EXE_coincide"))
        .arg("replay")
        .arg(&file)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        text.contains(&format!("matches: {} requests", rec.events.len()))
            && text.contains("incomplete"),
        "{text}"
    );
}
