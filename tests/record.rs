//! Recording and replay end to end: every fixture replays, tampering is caught, bad files
//! are named, and h5py reads and writes the schema.

use std::path::{Path, PathBuf};

use coincide_tests::{
    coincide, fixtures_dir, gpu_renderer, json, python_with_h5py, scratch_dir, tamper,
};

fn fixtures() -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(fixtures_dir())
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "h5"))
        .collect();
    v.sort();
    v
}

fn replay(args: &[&str]) -> (u8, String, String) {
    coincide(&[&["replay"], args].concat())
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn every_fixture_replays_against_the_current_engine() {
    let all = fixtures();
    let names: Vec<String> = all
        .iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    for want in [
        "ideal-analytic.h5",
        "ideal-sim-backlash-rereads.h5",
        "physical-cpu.h5",
        "physical-rendered.h5",
        "refused-start.h5",
        "h5py-written.h5",
        "live-emulator.h5",
    ] {
        assert!(
            names.iter().any(|n| n == want),
            "fixtures/{want} is missing: {names:?}"
        );
    }
    for f in &all {
        let (code, out, err) = replay(&[s(f), "--format", "json"]);
        assert_eq!(code, 0, "{}: {out}{err}", f.display());
        let j = json(&out);
        assert_eq!(j["status"], "matches", "{}: {out}", f.display());
        assert_eq!(j["matched"], j["recorded_requests"], "{}", f.display());
        assert!(j["matched"].as_u64().unwrap() >= 1);
        assert_eq!(j["complete"], true);
    }
}

#[test]
fn recorded_configurations_simulate_again_to_the_recorded_result() {
    for name in [
        "ideal-analytic.h5",
        "ideal-sim-backlash-rereads.h5",
        "refused-start.h5",
    ] {
        let f = fixtures_dir().join(name);
        let (code, out, err) = replay(&[s(&f), "--rig", "sim"]);
        assert_eq!(code, 0, "{name}: {out}{err}");
        assert!(out.starts_with("matches:"), "{name}: {out}");
    }
    // The rendered sensor's fixture, on the renderer again.
    if gpu_renderer("recorded_configurations_simulate_again (rendered)").is_some() {
        let f = fixtures_dir().join("physical-rendered.h5");
        let (code, out, err) = replay(&[s(&f), "--rig", "sim", "--format", "json"]);
        assert_eq!(code, 0, "{out}{err}");
        let j = json(&out);
        assert_eq!(j["new"]["sensor"]["kind"], "physical");
        assert_eq!(j["recorded"]["registers"], j["new"]["registers"]);
    }
}

#[test]
fn a_tampered_recording_is_caught_with_the_divergence_named() {
    let dir = scratch_dir("tampered");
    // A changed request: caught at its own index, both requests and the estimate shown.
    let f = dir.join("request.h5");
    std::fs::copy(fixtures_dir().join("ideal-sim-backlash-rereads.h5"), &f).unwrap();
    tamper(&f, 5, |r| r.delta_rad *= 1.01);
    let (code, out, err) = replay(&[s(&f)]);
    assert_eq!(code, 1, "{out}{err}");
    assert!(
        out.contains("diverges at request 5: another request"),
        "{out}"
    );
    assert!(
        out.contains("recorded:") && out.contains("engine:") && out.contains("engine estimate"),
        "{out}"
    );
    let (code, out, _) = replay(&[s(&f), "--format", "json"]);
    assert_eq!(code, 1);
    let j = json(&out);
    assert_eq!(
        (j["status"].as_str(), j["index"].as_u64()),
        (Some("diverged"), Some(5))
    );
    assert_ne!(j["recorded"]["request"], j["new"]["request"]);

    // A changed observation: the engine's later requests follow it and part from the
    // recording after it.
    let f = dir.join("observation.h5");
    std::fs::copy(fixtures_dir().join("ideal-analytic.h5"), &f).unwrap();
    tamper(&f, 4, |r| r.reg_shoulder_rad += 0.01);
    // Its own row is caught: the registers no longer follow from the request.
    let (code, out, _) = replay(&[s(&f), "--format", "json"]);
    assert_eq!(code, 1, "{out}");
    let j = json(&out);
    assert_eq!(j["index"].as_u64(), Some(4), "{out}");
    assert!(j["why"].as_str().unwrap().contains("register"), "{out}");

    // A changed result.
    let f = dir.join("result.h5");
    std::fs::copy(fixtures_dir().join("ideal-analytic.h5"), &f).unwrap();
    {
        let h = coincide_tests::h5_open_rw(&f);
        let attr = h.group("result").unwrap().attr("outcome_json").unwrap();
        let text: hdf5::types::VarLenUnicode = attr.read_scalar().unwrap();
        let mut o = json(text.as_str());
        o["pose"]["elbow_rad"] = (o["pose"]["elbow_rad"].as_f64().unwrap() + 1e-6).into();
        attr.write_scalar(&o.to_string().parse::<hdf5::types::VarLenUnicode>().unwrap())
            .unwrap();
    }
    let (code, out, _) = replay(&[s(&f)]);
    assert_eq!(code, 1, "{out}");
    assert!(
        out.contains("the result differs") && out.contains("pose.elbow_rad"),
        "{out}"
    );
}

#[test]
fn an_interrupted_recording_replays_what_it_holds_and_says_so() {
    let dir = scratch_dir("incomplete");
    let f = dir.join("incomplete.h5");
    std::fs::copy(fixtures_dir().join("ideal-analytic.h5"), &f).unwrap();
    {
        let h = coincide_tests::h5_open_rw(&f);
        h.attr("complete").unwrap().write_scalar(&0u8).unwrap();
        h.attr("status")
            .unwrap()
            .write_scalar(&"running".parse::<hdf5::types::VarLenUnicode>().unwrap())
            .unwrap();
        let ds = h.dataset("events").unwrap();
        ds.resize(9).unwrap();
    }
    let (code, out, err) = replay(&[s(&f)]);
    assert_eq!(code, 0, "{out}{err}");
    assert!(
        out.contains("matches: 9 requests") && out.contains("incomplete"),
        "{out}"
    );
    // Re-simulating needs the recorded result, which an interrupted run never wrote.
    let (code, _, err) = replay(&[s(&f), "--rig", "sim"]);
    assert_eq!(code, 2);
    assert!(err.contains("no result to compare with"), "{err}");
}

#[test]
fn files_that_are_not_readable_recordings_exit_2_naming_what_is_wrong() {
    let dir = scratch_dir("bad-recordings");
    let (code, _, err) = replay(&[s(&dir.join("none.h5"))]);
    assert_eq!(code, 2);
    assert!(err.contains("no such file"), "{err}");

    let junk = dir.join("junk.h5");
    std::fs::write(&junk, "time,x\n0,1\n").unwrap();
    let (code, _, err) = replay(&[s(&junk)]);
    assert_eq!(code, 2);
    assert!(err.contains("is not a readable HDF5 file"), "{err}");

    let bytes = std::fs::read(fixtures_dir().join("physical-rendered.h5")).unwrap();
    let cut = dir.join("truncated.h5");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let (code, _, err) = replay(&[s(&cut)]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("truncated") || err.contains("not a readable HDF5"),
        "{err}"
    );

    let foreign = dir.join("foreign.h5");
    coincide_tests::h5_create(&foreign)
        .new_dataset::<f64>()
        .shape(3)
        .create("temperature")
        .unwrap();
    let (code, _, err) = replay(&[s(&foreign)]);
    assert_eq!(code, 2);
    assert!(err.contains("not a coincide recording"), "{err}");

    let newer = dir.join("newer.h5");
    std::fs::copy(fixtures_dir().join("ideal-analytic.h5"), &newer).unwrap();
    coincide_tests::h5_open_rw(&newer)
        .attr("schema_version")
        .unwrap()
        .write_scalar(&(coincide_record::SCHEMA_VERSION + 1))
        .unwrap();
    let (code, _, err) = replay(&[s(&newer)]);
    assert_eq!(code, 2);
    assert!(
        err.contains(&format!(
            "schema version {}",
            coincide_record::SCHEMA_VERSION + 1
        )) && err.contains("newer coincide"),
        "{err}"
    );

    let bad_row = dir.join("bad-row.h5");
    std::fs::copy(fixtures_dir().join("ideal-analytic.h5"), &bad_row).unwrap();
    tamper(&bad_row, 2, |r| r.phase = 77);
    let (code, _, err) = replay(&[s(&bad_row)]);
    assert_eq!(code, 2);
    assert!(err.contains("row 2") && err.contains("phase = 77"), "{err}");

    // Recording over an existing file is refused and leaves it as it was.
    let (code, _, err) = coincide(&["init", "--record", s(&newer)]);
    assert_eq!(code, 2);
    assert!(err.contains("exists already"), "{err}");
    assert_eq!(
        std::fs::read(&newer).unwrap().len(),
        std::fs::read(fixtures_dir().join("ideal-analytic.h5"))
            .unwrap()
            .len()
    );
}

#[test]
fn h5py_reads_what_coincide_writes_and_coincide_replays_what_h5py_writes() {
    let Some(python) = python_with_h5py("h5py interop") else {
        return;
    };
    let dir = scratch_dir("h5py");
    let f = dir.join("run.h5");
    let (code, out, err) = coincide(&[
        "init",
        "--rig",
        "sim",
        "--sensor",
        "ideal",
        "--backlash",
        "2",
        "--record",
        s(&f),
        "--format",
        "json",
    ]);
    assert_eq!(code, 0, "{err}");
    let j = json(&out);
    // h5py reads it without coincide: the schema's attributes, the rows, the result.
    let script = r#"
import hashlib, json, sys
import h5py
import numpy as np
f = h5py.File(sys.argv[1], "r")
ev = f["events"][:]
packed = np.dtype([(n, ev.dtype.fields[n][0].newbyteorder("<")) for n in ev.dtype.names])
canon = np.zeros(len(ev), dtype=packed)
for n in ev.dtype.names:
    canon[n] = ev[n]
print(json.dumps({
    "schema": f.attrs["schema"].decode(), "version": int(f.attrs["schema_version"]),
    "libver": list(f.libver), "fletcher32": f["events"].fletcher32,
    "complete": int(f.attrs["complete"]), "rows": len(ev),
    "fields": list(ev.dtype.names), "chunks": list(f["events"].chunks),
    "compression": f["events"].compression,
    "last_half_steps": [int(ev[-1][k]) for k in
        ("reg_waist_half_steps", "reg_shoulder_half_steps", "reg_elbow_half_steps")],
    "seeks": int((ev["request"] == 2).sum()),
    "roll": [float(ev[-1]["reg_roll_rad"]), float(ev[-1]["true_roll_rad"])],
    "held_all_nan": bool(all(x != x for x in ev["signal_held_v"])),
    "sha256_by_numpy": hashlib.sha256(canon.tobytes()).hexdigest(),
    "sha256": f["events"].attrs["sha256"].decode(),
    "engine": json.loads(f["config"].attrs["engine_json"]),
    "summary": json.loads(f["result"].attrs["summary_json"]),
}))
"#;
    let o = std::process::Command::new(&python)
        .args(["-c", script, s(&f)])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let p = json(&String::from_utf8_lossy(&o.stdout));
    assert_eq!(
        (p["schema"].as_str(), p["version"].as_u64()),
        (Some("coincide-recording"), Some(3))
    );
    // Version 3: the stepped rig's roll register and true roll (0: it never rolled), the
    // held signal NaN (the ideal sensor), and the rows' SHA-256 reproduced by NumPy from
    // the packed fields in order, as the schema says.
    assert_eq!(p["roll"], serde_json::json!([0.0, 0.0]));
    assert_eq!(p["held_all_nan"], true);
    assert_eq!(p["sha256_by_numpy"], p["sha256"]);
    assert_eq!(p["fletcher32"], true);
    assert_eq!(p["complete"], 1);
    assert_eq!(p["rows"], j["requests"]);
    assert_eq!(p["seeks"], j["seeks"]);
    let h = &j["registers"]["half_steps"];
    assert_eq!(
        p["last_half_steps"],
        serde_json::json!([h["waist"], h["shoulder"], h["elbow"]])
    );
    assert_eq!(p["engine"], j["engine"]);
    assert_eq!(p["summary"]["error_um"], j["error_um"]);
    assert_eq!(p["fields"].as_array().unwrap().len(), 24);
    assert_eq!(p["compression"], "gzip");

    // h5py writes a recording from the schema (the committed fixture's script), and
    // coincide replays it.
    let written = dir.join("h5py-written.h5");
    let o = std::process::Command::new(&python)
        .arg(fixtures_dir().join("write_h5py_fixture.py"))
        .args([s(&f), s(&written)])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (code, out, err) = replay(&[s(&written)]);
    assert_eq!(code, 0, "{out}{err}");
    assert!(out.starts_with("matches: "), "{out}");
}
