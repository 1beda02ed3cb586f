//! Ctrl-C during a live run (the real binaries, a real SIGINT, the emulator on a
//! pseudo-terminal): motion stops, the error says where the arm was left, and the
//! recording is kept, complete, with every event up to the stop.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn sigint(pid: u32) {
    let ok = Command::new("kill")
        .args(["-INT", &pid.to_string()])
        .status()
        .unwrap()
        .success();
    assert!(ok, "kill -INT {pid}");
}

#[test]
fn ctrl_c_stops_a_live_run_and_keeps_the_recording() {
    let exe = env!("CARGO_BIN_EXE_coincide");
    let dir = std::env::temp_dir().join(format!("coincide-ctrl-c-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("interrupted.h5");

    // The emulator, slowed by 10 ms a reply so that the run lasts long enough to stop.
    let mut emulator = Command::new(exe)
        .args(["emulate", "--sensor", "ideal", "--delay-ms", "10"])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut first = String::new();
    BufReader::new(emulator.stdout.take().unwrap())
        .read_line(&mut first)
        .unwrap();
    let port = first
        .split_whitespace()
        .find(|w| w.starts_with("/dev/"))
        .unwrap_or_else(|| panic!("no device path in: {first}"))
        .to_string();

    let mut init = Command::new(exe)
        .args(["-v", "init", "--rig", "live", "--port", &port, "--record"])
        .arg(&file)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stderr = BufReader::new(init.stderr.take().unwrap());
    let mut events = 0;
    let mut line = String::new();
    while events < 5 {
        line.clear();
        assert!(stderr.read_line(&mut line).unwrap() > 0, "init ended early");
        if line.starts_with('[') {
            events += 1;
        }
    }
    let clock = Instant::now();
    sigint(init.id());
    let mut rest = String::new();
    std::io::Read::read_to_string(&mut stderr, &mut rest).unwrap();
    let status = init.wait().unwrap();
    let stopped_in = clock.elapsed();
    sigint(emulator.id());
    let _ = emulator.wait();

    assert_eq!(status.code(), Some(1), "{rest}");
    assert!(rest.contains("stopped by the operator (Ctrl-C)"), "{rest}");
    assert!(
        rest.contains("no further motion is sent") && rest.contains("the registers read"),
        "{rest}"
    );
    assert!(stopped_in < Duration::from_secs(5), "{stopped_in:?}");

    let rec = coincide_record::Recording::open(&file).unwrap();
    assert!(rec.complete, "the writer finished the recording");
    let result = rec.result.as_ref().unwrap();
    assert_eq!(result.status, "error");
    assert!(result.error.contains("Ctrl-C"), "{}", result.error);
    assert!(rec.events.len() >= 5);
    let out = Command::new(exe).arg("replay").arg(&file).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}");
    assert!(
        text.contains("stopped there with an error of the rig"),
        "{text}"
    );
}
