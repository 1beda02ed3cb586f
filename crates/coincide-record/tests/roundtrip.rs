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

/// Records a stepped run whose wrist rolls at the end (the roll's own play, a true mount
/// offset) and whose found seeks carry a held signal; the events as recorded.
fn record_v3(path: &Path, with_roll: bool) -> Vec<Event> {
    let arm = ArmConfig::teachmover();
    let start = Joints::from_deg(-8.0, 38.0, 280.0);
    let mut rig = SteppedRig::new(
        arm.clone(),
        TargetDescriptor::teachmover_t(),
        IdealSensor::new(8.0),
        Actuators {
            backlash_half_steps: [2, 2, 2],
            roll_backlash_half_steps: 3,
            ..Default::default()
        },
        start,
    )
    .with_mount_offset([0.8, -0.4])
    .unwrap();
    let mut recorder = Recorder::create(path, &header(), &arm).unwrap();
    let mut events: Vec<Event> = Vec::new();
    let keep = |e: &Event, recorder: &mut Recorder, events: &mut Vec<Event>| {
        let mut e = e.clone();
        if matches!(
            e.observation.seek,
            Some(coincide_engine::SeekOutcome::Found { .. })
        ) {
            // A held signal of its own on every found seek (the ideal sensor has none).
            e.observation.signal_held_v = Some(0.25 + 1e-3 * f64::from(e.index));
        }
        recorder.record(&e).unwrap();
        events.push(e);
    };
    let outcome = run(&mut engine(), &mut rig, |e| {
        keep(e, &mut recorder, &mut events)
    })
    .unwrap();
    if with_roll {
        for (k, deg) in [30.0f64, -30.0].into_iter().enumerate() {
            let request = Request::Roll {
                delta_rad: deg.to_radians(),
            };
            let observation = coincide_engine::Rig::execute(&mut rig, &request).unwrap();
            let e = Event {
                index: events.len() as u32,
                phase: events.last().unwrap().phase,
                request,
                observation,
                truth: coincide_engine::Rig::truth(&rig),
                truth_roll_rad: coincide_engine::Rig::truth_roll(&rig),
                signal_v: None,
            };
            assert_eq!(e.index as usize, events.len(), "{k}");
            keep(&e, &mut recorder, &mut events);
        }
    }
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
fn a_version_3_recording_carries_the_roll_and_the_held_signal_and_replays() {
    let path = scratch("v3.h5");
    let events = record_v3(&path, true);
    let r = Recording::open(&path).unwrap();
    assert_eq!(r.schema_version, 3);
    assert_eq!(r.events.len(), events.len());
    for (row, ev) in r.events.iter().zip(&events) {
        assert_eq!(row.request().unwrap(), ev.request);
        // The observation as the rig gave it: roll register and held signal included.
        assert_eq!(row.observation().unwrap(), ev.observation);
        assert_eq!(row.truth(), ev.truth);
        assert_eq!(row.truth_roll(), ev.truth_roll_rad);
    }
    let held = r
        .events
        .iter()
        .filter(|e| !e.signal_held_v.is_nan())
        .count();
    assert!(held > 5, "{held} found seeks");
    // The two rolls: 128 half-steps out and back; the play of 3 leaves the true roll 3
    // half-steps behind the register on the way out and at 0 on the way back.
    let per_rad = ArmConfig::teachmover().wrist.roll_half_steps_per_rad();
    let n = r.events.len();
    let (out, back) = (&r.events[n - 2], &r.events[n - 1]);
    assert_eq!(out.request, 3);
    assert!((out.reg_roll_rad * per_rad - 128.0).abs() < 1e-9);
    assert!((out.true_roll_rad * per_rad - 125.0).abs() < 1e-9);
    assert!((back.reg_roll_rad * per_rad).abs() < 1e-9);
    assert!((back.true_roll_rad * per_rad).abs() < 1e-9);
    // The checksum covers the new fields: a roll register changed in the file is refused.
    {
        let f = hdf5::File::open_rw(&path).unwrap();
        let ds = f.dataset("events").unwrap();
        let mut rows = ds.read_raw::<EventRow>().unwrap();
        rows[n - 1].reg_roll_rad += 1e-6;
        ds.write_raw(&rows).unwrap();
    }
    let e = Recording::open(&path).unwrap_err();
    assert!(e.to_string().contains("do not match their checksum"), "{e}");

    // The run without the rolls replays, its held signals fed back to the engine.
    let path = scratch("v3-run.h5");
    let events = record_v3(&path, false);
    let r = Recording::open(&path).unwrap();
    let report = replay(&mut engine(), &r.events, &ArmConfig::teachmover(), 0.0);
    assert_eq!(report.matched, events.len());
    assert!(matches!(report.end, ReplayEnd::Finished(_)), "{report:?}");
}

#[test]
fn a_roll_row_and_a_held_signal_are_checked_in_the_row() {
    let path = scratch("v3-rows.h5");
    record_v3(&path, true);
    let rows = Recording::open(&path).unwrap().events;
    let n = rows.len();
    // A roll without its register, or a held signal on a row that is not a found seek,
    // is refused by the row's own checks.
    let mut r = rows[n - 1];
    r.reg_roll_rad = f64::NAN;
    assert!(r.check().unwrap_err().contains("reg_roll_rad"));
    let mut r = rows[0];
    r.signal_held_v = 1.0;
    assert!(r.check().unwrap_err().contains("signal_held_v"));
    let mut r = rows[n - 1];
    r.joint = 1;
    assert!(r.check().unwrap_err().contains("a roll has joint = 255"));
}

/// A field of a version 1 or 2 row (the schema's first 21), for writing one.
#[derive(hdf5::H5Type, Clone, Copy)]
#[repr(C)]
struct RowV2 {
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
    fired: u8,
    seek_outcome: u8,
    seek_travel_rad: f64,
    signal_v: f64,
    true_waist_rad: f64,
    true_shoulder_rad: f64,
    true_elbow_rad: f64,
}

/// Rewrites a recording as version 2: its rows without the roll and the held signal,
/// its checksum over the first 21 fields.
fn as_version_2(path: &Path) {
    let f = hdf5::File::open_rw(path).unwrap();
    let rows = f.dataset("events").unwrap().read_raw::<EventRow>().unwrap();
    let old: Vec<RowV2> = rows
        .iter()
        .map(|r| RowV2 {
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
            fired: r.fired,
            seek_outcome: r.seek_outcome,
            seek_travel_rad: r.seek_travel_rad,
            signal_v: r.signal_v,
            true_waist_rad: r.true_waist_rad,
            true_shoulder_rad: r.true_shoulder_rad,
            true_elbow_rad: r.true_elbow_rad,
        })
        .collect();
    f.unlink("events").unwrap();
    let ds = f
        .new_dataset::<RowV2>()
        .shape(old.len())
        .create("events")
        .unwrap();
    ds.write_raw(&old).unwrap();
    let sha: hdf5::types::VarLenUnicode = coincide_record::events_sha256_v2(&rows).parse().unwrap();
    ds.new_attr::<hdf5::types::VarLenUnicode>()
        .create("sha256")
        .unwrap()
        .write_scalar(&sha)
        .unwrap();
    f.attr("schema_version")
        .unwrap()
        .write_scalar(&2u32)
        .unwrap();
}

#[test]
fn a_version_2_recording_still_reads_and_replays() {
    let path = scratch("v2.h5");
    let events = record(&path);
    as_version_2(&path);
    let r = Recording::open(&path).unwrap();
    assert_eq!(r.schema_version, 2);
    for (row, ev) in r.events.iter().zip(&events) {
        assert!(row.reg_roll_rad.is_nan() && row.true_roll_rad.is_nan());
        assert!(row.signal_held_v.is_nan());
        let o = row.observation().unwrap();
        assert_eq!(o.registers, ev.observation.registers);
        assert_eq!(
            (o.fired, o.seek),
            (ev.observation.fired, ev.observation.seek)
        );
        assert_eq!(o.roll_rad, None);
    }
    let report = replay(&mut engine(), &r.events, &ArmConfig::teachmover(), 0.0);
    assert_eq!(report.matched, events.len());
    assert!(matches!(report.end, ReplayEnd::Finished(_)), "{report:?}");
    // Its checksum is the version-2 one: a changed row is refused.
    {
        let f = hdf5::File::open_rw(&path).unwrap();
        let ds = f.dataset("events").unwrap();
        let mut rows = ds.read_raw::<RowV2>().unwrap();
        rows[2].time_s += 1e-3;
        ds.write_raw(&rows).unwrap();
    }
    let e = Recording::open(&path).unwrap_err();
    assert!(e.to_string().contains("do not match their checksum"), "{e}");
}
