//! Every result the command line prints as JSON reads back as its type, and the type
//! writes the same JSON again, key for key: the library's results are data a program
//! can load (a notebook, another tool, a later version's regression), not only text.

use std::path::Path;

use coincide_run::sensor_study::{CurveStudy, EdgeStudy, ScanStudy, TriggerHeightStudy};
use coincide_run::study::sensors::SensorsStudy;
use coincide_run::study::StudySummary;
use coincide_run::{Replay, Resimulation, RunReport};
use serde::de::DeserializeOwned;
use serde::Serialize;

use coincide_tests::{coincide, coincide_json, fixtures_dir, scratch_dir};

/// `json` read as `T` and written again is `json`; returns the typed value.
pub(crate) fn round_trips<T: DeserializeOwned + Serialize>(
    what: &str,
    json: serde_json::Value,
) -> T {
    let typed: T = serde_json::from_value(json.clone())
        .unwrap_or_else(|e| panic!("{what}: does not read as its type: {e}\n{json:#}"));
    let again = serde_json::to_value(&typed).unwrap_or_else(|e| panic!("{what}: {e}"));
    assert_eq!(again, json, "{what}: written again differs");
    typed
}

#[test]
fn the_study_summaries_read_back_as_their_types() {
    let quick = ["--sensor", "ideal", "--seed", "3", "--format", "json"];
    let repeat = coincide_json(&[&["study", "repeatability", "--runs", "6"][..], &quick].concat());
    let s: StudySummary = round_trips("repeatability", repeat);
    assert!(
        matches!(s, StudySummary::Repeatability(ref r) if r.succeeded == 6),
        "{s:?}"
    );

    let sweep = coincide_json(
        &[
            &[
                "study",
                "sweep",
                "--param",
                "back-rotation",
                "--values",
                "4:6:1",
                "--runs",
                "2",
            ][..],
            &quick,
        ]
        .concat(),
    );
    let s: StudySummary = round_trips("sweep", sweep);
    let StudySummary::Sweep(s) = s else {
        panic!("a sweep read as {s:?}");
    };
    assert_eq!(
        (s.points.len(), s.param.as_str()),
        (3, "elbow back rotation B_r (deg)")
    );

    let tolerance = coincide_json(&[&["study", "tolerance", "--runs", "6"][..], &quick].concat());
    let s: StudySummary = round_trips("tolerance", tolerance);
    assert!(matches!(s, StudySummary::Tolerance(_)), "{s:?}");
}

#[test]
fn the_sensor_studies_read_back_as_their_types() {
    let curve = coincide_json(&["sensor", "curve", "--heights", "4:12:2", "--format", "json"]);
    let c: CurveStudy = round_trips("sensor curve", curve);
    assert_eq!(c.points.len(), 5);
    let edge = coincide_json(&[
        "sensor",
        "edge",
        "--positions",
        "-3:3:1",
        "--format",
        "json",
    ]);
    let e: EdgeStudy = round_trips("sensor edge", edge);
    assert_eq!(e.points.len(), 7);
    let th = coincide_json(&["sensor", "trigger-height", "--format", "json"]);
    let _: TriggerHeightStudy = round_trips("sensor trigger-height", th);

    let dir = scratch_dir("roundtrip-scan");
    let png = dir.join("t.png");
    let p = png.to_str().unwrap_or_default();
    let (code, _, err) = coincide(&["target", "render", "--out", p, "--dpi", "100"]);
    assert_eq!(code, 0, "{err}");
    let scan = coincide_json(&[
        "sensor",
        "scan",
        "--artwork",
        p,
        "--from",
        "-5,100",
        "--to",
        "5,100",
        "--step",
        "2.5",
        "--surface",
        "0.85",
        "--format",
        "json",
    ]);
    let s: ScanStudy = round_trips("sensor scan", scan);
    assert_eq!(s.points.len(), 5);
}

#[test]
fn a_report_and_the_replays_read_back_as_their_types() {
    let report = coincide_json(&[
        "init", "--rig", "sim", "--sensor", "ideal", "--format", "json",
    ]);
    let _: RunReport = round_trips("init", report);
    let fixture = fixtures_dir().join("ideal-sim-backlash-rereads.h5");
    let f = fixture.to_str().unwrap_or_default();
    let replay = coincide_json(&["replay", f, "--format", "json"]);
    let _: Replay = round_trips("replay", replay);
    let resim = coincide_json(&["replay", f, "--rig", "sim", "--format", "json"]);
    let r: Resimulation = round_trips("replay --rig sim", resim);
    assert!(
        Path::new(&r.file).ends_with("ideal-sim-backlash-rereads.h5"),
        "{:?}",
        r.file
    );
}

#[test]
fn the_sensors_study_reads_back_as_its_type() {
    let sensors = coincide_json(&[
        "study",
        "sensors",
        "--sensors",
        "../sensors/reference.toml",
        "--runs",
        "4",
        "--format",
        "json",
    ]);
    let s: SensorsStudy = round_trips("study sensors", sensors);
    assert_eq!(s.rows.len(), 1);
}
