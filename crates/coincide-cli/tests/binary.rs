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
