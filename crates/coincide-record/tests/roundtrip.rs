//! A run recorded, read back and replayed; every kind of bad file named.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};

use coincide_arm::{ArmConfig, Joints};
use coincide_engine::{
    run, Actuators, Engine, EngineConfig, Event, IdealSensor, Request, SteppedRig,
};
use coincide_record::{
    replay, EventRow, Header, RecordError, Recorder, Recording, ReplayEnd, RunResult,
};
use coincide_target::TargetDescriptor;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("coincide-record-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(name);
    let _ = std::fs::remove_file(&p);
    p
}

fn header() -> Header {
    let target_json = serde_json::to_string(&TargetDescriptor::teachmover_t()).unwrap();
    Header {
        software: "coincide-record tests".into(),
        rig: "sim".into(),
        sensor: "ideal".into(),
        seed: 3,
        start_deg: [-8.0, 38.0, 280.0],
        arm_json: "{}".into(),
        target_sha256: coincide_record::sha256_hex(target_json.as_bytes()),
        target_json,
        engine_json: "{}".into(),
        sensor_json: "{}".into(),
        run_json: "{}".into(),
        artwork_sha256: String::new(),
    }
}

fn engine() -> Engine {
    let start = Joints::from_deg(-8.0, 38.0, 280.0);
    Engine::new(
        ArmConfig::teachmover(),
        &TargetDescriptor::teachmover_t(),
        EngineConfig::default(),
        start,
    )
    .unwrap()
}

/// Records a stepped run (with backlash, so the registers are not the truth) to `path`.
fn record(path: &Path) -> Vec<Event> {
    let arm = ArmConfig::teachmover();
    let start = Joints::from_deg(-8.0, 38.0, 280.0);
    let mut rig = SteppedRig::new(
        arm.clone(),
        TargetDescriptor::teachmover_t(),
        IdealSensor::new(8.0),
        Actuators {
            backlash_half_steps: [2, 2, 2],
            ..Default::default()
        },
        start,
    );
    let mut recorder = Recorder::create(path, &header(), &arm).unwrap();
    let mut events = Vec::new();
    let outcome = run(&mut engine(), &mut rig, |e| {
        recorder.record(e).unwrap();
        events.push(e.clone());
    })
    .unwrap();
    recorder
        .finish(&RunResult {
            status: "ok".into(),
            error: String::new(),
            outcome_json: serde_json::to_string(&outcome).unwrap(),
            summary_json: "{}".into(),
        })
        .unwrap();
    events
}

#[test]
fn a_recorded_run_reads_back_row_for_row_and_replays() {
    let path = scratch("roundtrip.h5");
    let events = record(&path);
    let r = Recording::open(&path).unwrap();
    assert!(r.complete);
    assert_eq!(r.header, header());
    assert_eq!(r.events.len(), events.len());
    for (row, ev) in r.events.iter().zip(&events) {
        assert_eq!(row.phase().unwrap(), ev.phase);
        assert_eq!(row.request().unwrap(), ev.request);
        assert_eq!(row.observation().unwrap(), ev.observation);
        assert_eq!(row.truth(), ev.truth);
        assert!(
            row.signal_v.is_nan(),
            "the ideal sensor has no analog signal"
        );
    }
    assert_eq!(r.result.as_ref().unwrap().status, "ok");
    let report = replay(&mut engine(), &r.events, &ArmConfig::teachmover(), 0.0);
    assert_eq!(report.matched, events.len());
    assert!(matches!(report.end, ReplayEnd::Finished(_)), "{report:?}");
}

#[test]
fn a_changed_request_is_caught_at_its_index() {
    let path = scratch("tampered.h5");
    record(&path);
    let mut rows = Recording::open(&path).unwrap().events;
    let k = rows
        .iter()
        .position(|r| matches!(r.request(), Ok(Request::Move { .. })))
        .unwrap();
    rows[k].delta_rad += 1e-3;
    let report = replay(&mut engine(), &rows, &ArmConfig::teachmover(), 1e-9);
    assert_eq!(report.matched, k);
    let ReplayEnd::Diverged(d) = report.end else {
        panic!("{report:?}")
    };
    assert_eq!(d.index, k);
    assert!(d.recorded.is_some() && d.new.is_some() && d.estimate.is_some());
    assert_ne!(d.recorded.unwrap().1, d.new.unwrap().1);
}

#[test]
fn a_recording_cut_short_replays_to_its_end() {
    let path = scratch("short.h5");
    record(&path);
    let rows: Vec<EventRow> = Recording::open(&path).unwrap().events;
    let report = replay(&mut engine(), &rows[..7], &ArmConfig::teachmover(), 0.0);
    assert_eq!(report.matched, 7);
    assert!(
        matches!(report.end, ReplayEnd::RecordingEnded { .. }),
        "{report:?}"
    );
}

#[test]
fn bad_files_are_named() {
    // Not HDF5 at all, and an HDF5 file cut in half.
    let junk = scratch("junk.h5");
    std::fs::write(&junk, b"this is not an HDF5 file\n").unwrap();
    assert!(matches!(
        Recording::open(&junk),
        Err(RecordError::NotHdf5 { .. })
    ));
    let good = scratch("good.h5");
    record(&good);
    let bytes = std::fs::read(&good).unwrap();
    let cut = scratch("cut.h5");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let e = Recording::open(&cut).unwrap_err();
    assert!(
        matches!(
            e,
            RecordError::NotHdf5 { .. } | RecordError::Malformed { .. }
        ),
        "{e}"
    );

    // Another writer's HDF5 file.
    let foreign = scratch("foreign.h5");
    hdf5::File::create(&foreign)
        .unwrap()
        .new_dataset::<f64>()
        .shape(4)
        .create("data")
        .unwrap();
    let e = Recording::open(&foreign).unwrap_err();
    assert!(matches!(e, RecordError::Foreign { .. }), "{e}");
    assert!(e.to_string().contains("schema"), "{e}");

    // A newer schema.
    let newer = scratch("newer.h5");
    record(&newer);
    hdf5::File::open_rw(&newer)
        .unwrap()
        .attr("schema_version")
        .unwrap()
        .write_scalar(&99u32)
        .unwrap();
    let e = Recording::open(&newer).unwrap_err();
    assert!(
        matches!(e, RecordError::NewerSchema { version: 99, .. }),
        "{e}"
    );
    assert!(e.to_string().contains("newer coincide"), "{e}");

    // A bad code in one row.
    let bad = scratch("badrow.h5");
    record(&bad);
    {
        let f = hdf5::File::open_rw(&bad).unwrap();
        let ds = f.dataset("events").unwrap();
        let mut rows = ds.read_raw::<EventRow>().unwrap();
        rows[3].request = 9;
        ds.write_raw(&rows).unwrap();
    }
    let e = Recording::open(&bad).unwrap_err();
    assert!(
        e.to_string().contains("row 3") && e.to_string().contains("request = 9"),
        "{e}"
    );

    // An existing file is never overwritten.
    let e = Recorder::create(&good, &header(), &ArmConfig::teachmover()).unwrap_err();
    assert!(e.to_string().contains("exists already"), "{e}");
}

#[test]
fn check_bytes_reads_a_recording_from_bytes_and_refuses_damaged_ones() {
    let path = scratch("bytes.h5");
    record(&path);
    let bytes = std::fs::read(&path).unwrap();
    // The arm and engine texts are `{}`: their defaults.
    let report = coincide_record::check_bytes(&bytes).unwrap();
    assert!(matches!(report.end, ReplayEnd::Finished(_)), "{report:?}");
    assert_eq!(report.matched, report.recorded);
    assert!(coincide_record::check_bytes(b"").is_err());
    assert!(coincide_record::check_bytes(&bytes[..bytes.len() / 3]).is_err());
    let mut flipped = bytes.clone();
    let mid = flipped.len() / 2;
    flipped[mid] ^= 0xff;
    let _ = coincide_record::check_bytes(&flipped); // no panic: Ok or a named error
}

#[test]
fn a_second_writer_is_refused_while_the_first_holds_the_path() {
    let path = scratch("locked.h5");
    let lock = coincide_record::RecordingLock::acquire(&path).unwrap();
    let e = Recorder::create(&path, &header(), &ArmConfig::teachmover()).unwrap_err();
    assert!(matches!(e, RecordError::Busy { .. }), "{e}");
    assert!(
        e.to_string().contains("being recorded by another coincide"),
        "{e}"
    );
    assert!(!path.exists(), "the refused writer left a file");
    drop(lock);
    Recorder::create(&path, &header(), &ArmConfig::teachmover()).unwrap();
    assert!(path.exists());
}
