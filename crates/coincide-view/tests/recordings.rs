//! The view of every fixture recording, its texts read as their types and checked
//! against the recording read independently; an older or partial recording still opens,
//! its unreadable texts kept as written.

use std::path::{Path, PathBuf};

use coincide_record::{Recording, RunResult};
use coincide_run::{
    FixedPoint, PlaneMm, PoseDeg, PoseSteps, RigKind, RunOptions, RunReport, RunSpec, SensorKind,
    SensorReport,
};
use coincide_view::{
    page_data, run_page, ConfigText, FileInfo, RecordedConfig, RecordedReport, RecordedText,
    RunView, SummaryItem, Trigger,
};
use serde::Deserialize;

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

fn fixture(name: &str) -> Recording {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../fixtures")
        .join(name);
    Recording::open(&path).unwrap_or_else(|e| panic!("{name}: {e}"))
}

fn view(rec: &Recording) -> RunView {
    let file = FileInfo {
        path: rec.path.display().to_string(),
        bytes: None,
        sha256: None,
    };
    RunView::new(rec, file).unwrap_or_else(|e| panic!("{}: {e}", rec.path.display()))
}

fn item<'a>(v: &'a RunView, label: &str) -> Option<&'a str> {
    v.summary
        .iter()
        .find(|s| s.label == label)
        .map(|s| s.value.as_str())
}

/// What a tool reads back of a run's page.
#[derive(Debug, Deserialize)]
struct Page {
    status: String,
    config: RecordedConfig,
    texts: Vec<RecordedText>,
    summary: Vec<SummaryItem>,
    trigger: Trigger,
}

/// The fields of a fixture's report this test checks, read here (the fixtures' reports
/// are of an older version than [`RunReport`]).
#[derive(Debug, Deserialize)]
struct Reported {
    final_pose: PoseDeg,
    wrist_mm: PlaneMm,
    fixed_point: FixedPoint,
    error_um: Option<PlaneMm>,
    offsets: PoseSteps,
    line_b_radial_mm: f64,
    requests: u32,
    half_steps_moved: i64,
    wall_time_s: f64,
}

#[test]
fn every_fixture_opens_with_its_texts_read_as_their_types() {
    for f in fixtures() {
        let name = f.display().to_string();
        let rec = Recording::open(&f).unwrap_or_else(|e| panic!("{name}: {e}"));
        let v = view(&rec);
        let h = &rec.header;
        let c = &v.config;
        // The texts, read here independently of the view.
        let sensor: SensorReport = serde_json::from_str(&h.sensor_json)
            .unwrap_or_else(|e| panic!("{name}: sensor_json: {e}"));
        let run: RunSpec =
            serde_json::from_str(&h.run_json).unwrap_or_else(|e| panic!("{name}: run_json: {e}"));
        assert_eq!(c.sensor, ConfigText::Parsed(sensor.clone()), "{name}");
        assert_eq!(c.run, ConfigText::Parsed(run.clone()), "{name}");
        assert_eq!(c.arm, serde_json::from_str(&h.arm_json).unwrap(), "{name}");
        assert_eq!(
            c.engine,
            serde_json::from_str(&h.engine_json).unwrap(),
            "{name}"
        );
        // The trigger as the sensor reports it.
        let (height, thresholds) = match &sensor {
            SensorReport::Ideal {
                trigger_height_mm, ..
            }
            | SensorReport::Live {
                trigger_height_mm, ..
            } => (*trigger_height_mm, None),
            SensorReport::Physical(p) => (p.trigger_height_mm, Some([p.v_on, p.v_off])),
        };
        assert_eq!(v.trigger.height_mm, Some(height), "{name}");
        assert_eq!(
            v.trigger.v_on.zip(v.trigger.v_off).map(|(a, b)| [a, b]),
            thresholds,
            "{name}"
        );
        assert_eq!(
            thresholds.is_some(),
            h.sensor == "physical" && h.rig != "live",
            "{name}"
        );
        assert_eq!(v.target.misplace_e_mm, run.misplace_e_mm, "{name}");
        let result = rec.result.as_ref().unwrap_or_else(|| panic!("{name}"));
        match result.status.as_str() {
            "ok" => {
                let outcome = c.outcome().unwrap_or_else(|| panic!("{name}: no outcome"));
                // The report, read here. A foreign writer's recording has none: its
                // empty text stays as written (h5py-written.h5 holds the values of
                // ideal-analytic.h5, whose report stands in for it).
                let own = !result.summary_json.trim().is_empty();
                let summary_json = if own {
                    result.summary_json.clone()
                } else {
                    assert!(name.ends_with("h5py-written.h5"), "{name}: no report");
                    assert_eq!(
                        c.summary,
                        Some(ConfigText::Text(result.summary_json.clone())),
                        "{name}"
                    );
                    fixture("ideal-analytic.h5").result.unwrap().summary_json
                };
                let report: Reported = serde_json::from_str(&summary_json)
                    .unwrap_or_else(|e| panic!("{name}: summary_json: {e}"));
                if own {
                    // Typed where it reads as this version's report, else as written.
                    let expected = match serde_json::from_str::<RunReport>(&summary_json) {
                        Ok(r) => ConfigText::Parsed(RecordedReport::Finished(Box::new(r))),
                        Err(_) => ConfigText::Text(summary_json.clone()),
                    };
                    assert_eq!(c.summary, Some(expected), "{name}");
                }
                let fp = report.fixed_point.wrist_mm;
                assert_eq!(v.fixed_point_mm, Some([fp.x, fp.y]), "{name}");
                assert_eq!(v.line_b_radial_mm, Some(report.line_b_radial_mm), "{name}");
                assert_eq!(outcome.requests, Some(report.requests), "{name}");
                assert_eq!(
                    item(&v, "requests"),
                    Some(rec.events.len().to_string().as_str()),
                    "{name}"
                );
                assert_eq!(
                    item(&v, "fixed point"),
                    Some(format!("X = {:.4} mm  Y = {:.4} mm", fp.x, fp.y).as_str()),
                    "{name}"
                );
                let o = report.offsets.pose;
                assert_eq!(
                    item(
                        &v,
                        "offsets to apply (registers + offsets = work-space angles)"
                    ),
                    Some(
                        format!(
                            "waist {:+.4}°  shoulder {:+.4}°  elbow {:+.4}°",
                            o.waist_deg, o.shoulder_deg, o.elbow_deg
                        )
                        .as_str()
                    ),
                    "{name}"
                );
                let by = if v.has_truth {
                    "true"
                } else {
                    "by the rig's registers and offsets"
                };
                let p = report.final_pose;
                let w = report.wrist_mm;
                for (label, value) in [
                    (
                        format!("final pose ({by})"),
                        format!(
                            "waist {:.3}°  shoulder {:.3}°  elbow {:.3}°",
                            p.waist_deg, p.shoulder_deg, p.elbow_deg
                        ),
                    ),
                    (
                        format!("wrist W ({by})"),
                        format!("X = {:.4} mm  Y = {:.4} mm", w.x, w.y),
                    ),
                    (
                        "half-steps moved".into(),
                        report.half_steps_moved.to_string(),
                    ),
                    ("wall time".into(), format!("{} s", report.wall_time_s)),
                ] {
                    let expected = own.then_some(value.as_str());
                    assert_eq!(item(&v, &label), expected, "{name}: {label}");
                }
                // The residual where the rig knows the truth, and only there.
                let residual = item(&v, &format!("residual (W {by} − fixed point)"));
                assert_eq!(residual.is_some(), own && v.has_truth, "{name}");
                assert_eq!(report.error_um.is_some(), v.has_truth, "{name}");
                // Every cycle's residual against the reported fixed point.
                assert!(!v.cycles.is_empty(), "{name}");
                for cy in &v.cycles {
                    let (w, r) = (cy.truth_wrist_mm.or(cy.estimate_wrist_mm), cy.residual_um);
                    let (Some(w), Some(r)) = (w, r) else {
                        panic!("{name}: cycle {} has no residual", cy.cycle);
                    };
                    assert!((r[0] - 1000.0 * (w[0] - fp.x)).abs() < 1e-9, "{name}");
                    assert!((r[1] - 1000.0 * (w[1] - fp.y)).abs() < 1e-9, "{name}");
                }
            }
            "error" => {
                let Some(ConfigText::Parsed(RecordedReport::Stopped(s))) = &c.summary else {
                    panic!("{name}: {:?}", c.summary);
                };
                assert_eq!(s.error, result.error, "{name}");
                assert!(s.bad_input, "{name}: the fixture's start is refused");
                // A stopped run has no outcome: its `{}` stays as written.
                assert_eq!(c.outcome, Some(ConfigText::Text("{}".into())), "{name}");
                assert_eq!(v.fixed_point_mm, None, "{name}");
                assert_eq!(item(&v, "error"), Some(result.error.as_str()), "{name}");
                assert_eq!(item(&v, "fixed point"), None, "{name}");
            }
            other => panic!("{name}: status {other}"),
        }
        // The page holds the same, read back as types.
        let html = run_page(&v).unwrap_or_else(|e| panic!("{name}: {e}"));
        let page: Page = page_data(&html).unwrap_or_else(|| panic!("{name}: no page data"));
        assert_eq!(page.status, result.status, "{name}");
        assert_eq!(&page.config, c, "{name}");
        // The texts as written, each one: what the page shows as recorded.
        let h = &rec.header;
        let mut written = vec![
            ("arm", &h.arm_json),
            ("target", &h.target_json),
            ("engine", &h.engine_json),
            ("sensor", &h.sensor_json),
            ("run", &h.run_json),
        ];
        written.extend([
            ("outcome", &result.outcome_json),
            ("summary", &result.summary_json),
        ]);
        let texts: Vec<(&str, &String)> = page
            .texts
            .iter()
            .map(|t| (t.name.as_str(), &t.text))
            .collect();
        assert_eq!(texts, written, "{name}");
        assert_eq!(page.summary, v.summary, "{name}");
        assert_eq!(page.trigger, v.trigger, "{name}");
    }
}

/// A run recorded now: every text reads as its type, the report as the run returned it,
/// and the page's script gets the parts in order, as objects.
#[test]
fn a_recording_of_this_version_reads_whole() {
    let dir = std::env::temp_dir().join(format!("coincide-view-now-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("now.h5");
    let spec = RunSpec {
        rig: RigKind::Analytic,
        sensor: SensorKind::Ideal,
        backlash_half_steps: 0,
        ..RunSpec::default()
    };
    let options = RunOptions {
        record: Some(&path),
        ..RunOptions::default()
    };
    let report = coincide_run::execute(&spec, &options, &mut std::io::sink(), &mut |_| {})
        .unwrap_or_else(|e| panic!("{e}"));
    let rec = Recording::open(&path).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    let v = view(&rec);
    let c = &v.config;
    assert_eq!(c.run, ConfigText::Parsed(spec));
    assert_eq!(c.sensor, ConfigText::Parsed(report.sensor.clone()));
    assert_eq!(c.engine, report.engine);
    assert_eq!(
        c.summary,
        Some(ConfigText::Parsed(RecordedReport::Finished(Box::new(
            report.clone()
        ))))
    );
    let o = c.outcome().unwrap();
    assert_eq!(o.requests, Some(report.requests));
    assert_eq!(o.edges.as_ref().map(Vec::len), Some(report.edges.len()));
    let fp = report.fixed_point.wrist_mm;
    assert_eq!(v.fixed_point_mm, Some([fp.x, fp.y]));
    assert_eq!(v.line_b_radial_mm, Some(report.line_b_radial_mm));
    assert_eq!(
        item(&v, "half-steps moved"),
        Some(report.half_steps_moved.to_string().as_str())
    );
    let e = report.error_um.unwrap();
    assert_eq!(
        item(&v, "residual (W true − fixed point)"),
        Some(format!("x = {:+.4} µm  y = {:+.4} µm", e.x, e.y).as_str())
    );

    let html = run_page(&v).unwrap();
    let text = coincide_view::page_data_text(&html).unwrap();
    let config = text.find("\"config\":{").unwrap();
    let keys = [
        "arm", "target", "engine", "sensor", "run", "outcome", "summary",
    ];
    let places: Vec<usize> = keys
        .iter()
        .map(|k| {
            let at = text[config..].find(&format!("\"{k}\":{{"));
            config + at.unwrap_or_else(|| panic!("no object {k} in the page's config"))
        })
        .collect();
    assert!(places.windows(2).all(|w| w[0] < w[1]), "{places:?}");
    // The sensor as its report, by kind.
    assert!(text[places[3]..places[4]].contains("\"kind\":\"ideal\""));
    let page: Page = page_data(&html).unwrap();
    assert_eq!(&page.config, c);
}

#[test]
fn an_older_or_partial_recording_still_opens_its_unread_texts_as_written() {
    let mut rec = fixture("ideal-sim-backlash-rereads.h5");
    let engine_height =
        serde_json::from_str::<coincide_engine::EngineConfig>(&rec.header.engine_json)
            .unwrap()
            .trigger_height_mm;
    rec.header.sensor_json = "an ideal sensor (not JSON)".into();
    rec.header.run_json = "{}".into();
    let r = rec.result.as_mut().unwrap();
    // An older writer's report and outcome: some fields only.
    r.summary_json =
        r#"{"status":"ok","final_pose":{"waist_deg":1.5,"shoulder_deg":-2.25,"elbow_deg":270.125}}"#
            .into();
    r.outcome_json = r#"{"pose":{"waist_rad":0.1,"shoulder_rad":0.2,"elbow_rad":4.5},"offsets":{"waist_rad":0.0,"shoulder_rad":0.0,"elbow_rad":0.5}}"#.into();
    let v = view(&rec);
    let c = &v.config;
    assert_eq!(
        c.sensor,
        ConfigText::Text("an ideal sensor (not JSON)".into())
    );
    assert_eq!(c.run, ConfigText::Text("{}".into()));
    // An older report is shown as written; what the page reads of it, read.
    let summary_json = rec.result.as_ref().map(|r| r.summary_json.clone());
    assert_eq!(c.summary, summary_json.map(ConfigText::Text));
    let o = c.outcome().unwrap();
    assert_eq!((o.wrist, o.cycles, o.offsets.elbow_rad), (None, None, 0.5));
    // What cannot be read is left out, not guessed.
    assert_eq!(v.fixed_point_mm, None);
    assert_eq!(v.line_b_radial_mm, None);
    assert!(v.cycles.iter().all(|c| c.residual_um.is_none()));
    assert_eq!(
        item(&v, "final pose (true)"),
        Some("waist 1.500°  shoulder -2.250°  elbow 270.125°")
    );
    assert_eq!(
        item(
            &v,
            "offsets to apply (registers + offsets = work-space angles)"
        ),
        Some(
            format!(
                "waist +0.0000°  shoulder +0.0000°  elbow {:+.4}°",
                0.5f64.to_degrees()
            )
            .as_str()
        )
    );
    for gone in ["fixed point", "wrist W (true)", "requests", "wall time"] {
        assert_eq!(item(&v, gone), None, "{gone}");
    }
    assert_eq!(item(&v, "events recorded"), Some("39"));
    // The trigger falls back to the engine's height.
    assert_eq!(v.trigger.height_mm, Some(engine_height));
    assert_eq!((v.trigger.v_on, v.trigger.v_off), (None, None));
    assert_eq!(v.target.misplace_e_mm, 0.0);
    // The page keeps the unread texts as strings.
    let html = run_page(&v).unwrap();
    let text = coincide_view::page_data_text(&html).unwrap();
    assert!(
        text.contains(r#""sensor":"an ideal sensor (not JSON)","run":"{}""#),
        "{text}"
    );
    let page: Page = page_data(&html).unwrap();
    assert_eq!(&page.config, c);

    // A report that is not JSON at all, and one of an unknown shape.
    let r = rec.result.as_mut().unwrap();
    r.summary_json = "done".into();
    r.outcome_json = r#"{"result":"fine"}"#.into();
    let v = view(&rec);
    assert_eq!(v.config.summary, Some(ConfigText::Text("done".into())));
    assert_eq!(
        v.config.outcome,
        Some(ConfigText::Text(r#"{"result":"fine"}"#.into()))
    );
    assert_eq!(item(&v, "final pose (true)"), None);
    assert_eq!(item(&v, "status"), Some("ok"));

    // A recording whose writer died: no result at all.
    rec.result = None;
    rec.complete = false;
    let v = view(&rec);
    assert_eq!((&v.config.outcome, &v.config.summary), (&None, &None));
    assert_eq!(v.status, "running");
    assert_eq!(item(&v, "status"), Some("running (incomplete)"));
    let html = run_page(&v).unwrap();
    let text = coincide_view::page_data_text(&html).unwrap();
    assert!(text.contains(r#""outcome":null,"summary":null"#), "{text}");
}

/// A foreign writer's report with one field of an unexpected type loses that field
/// only; a sensor text of another shape still gives its trigger.
#[test]
fn one_unreadable_field_loses_that_field_only() {
    let mut rec = fixture("ideal-sim-backlash-rereads.h5");
    rec.header.sensor_json =
        r#"{"kind":"foreign","trigger_height_mm":9.5,"v_on":"high","v_off":0.25}"#.into();
    let r = rec.result.as_mut().unwrap();
    r.summary_json = r#"{"final_pose":{"waist_deg":1.5,"shoulder_deg":-2.25,"elbow_deg":270.125},"wrist_mm":null,"requests":"many","half_steps_moved":120,"wall_time_s":0.5}"#.into();
    let v = view(&rec);
    assert_eq!(
        item(&v, "final pose (true)"),
        Some("waist 1.500°  shoulder -2.250°  elbow 270.125°")
    );
    assert_eq!(item(&v, "half-steps moved"), Some("120"));
    assert_eq!(item(&v, "wall time"), Some("0.5 s"));
    assert_eq!(item(&v, "wrist W (true)"), None);
    // `requests` did not read from the report: the outcome's count stands in.
    let outcome_requests = v.config.outcome().and_then(|o| o.requests);
    assert_eq!(
        item(&v, "requests").map(str::to_owned),
        outcome_requests.map(|n| n.to_string())
    );
    assert_eq!(v.trigger.height_mm, Some(9.5));
    assert_eq!((v.trigger.v_on, v.trigger.v_off), (None, Some(0.25)));
    // The page shows the texts exactly as written.
    let html = run_page(&v).unwrap();
    let page: Page = page_data(&html).unwrap();
    let sensor = page.texts.iter().find(|t| t.name == "sensor").unwrap();
    assert_eq!(sensor.text, rec.header.sensor_json);
}

#[test]
fn a_stopped_runs_report_keeps_its_fields() {
    let mut rec = fixture("refused-start.h5");
    let r: &mut RunResult = rec.result.as_mut().unwrap();
    r.summary_json = r#"{"status":"error","error":"the sensor touched","bad_input":false,"pose":{"waist_deg":-8.0,"shoulder_deg":30.0,"elbow_deg":280.0}}"#.into();
    let v = view(&rec);
    let Some(ConfigText::Parsed(RecordedReport::Stopped(s))) = &v.config.summary else {
        panic!("{:?}", v.config.summary);
    };
    assert_eq!(s.error, "the sensor touched");
    assert!(!s.bad_input);
    assert_eq!(s.pose.map(|p| p.shoulder_deg), Some(30.0));
    // The page shows the report as recorded, every field.
    let html = run_page(&v).unwrap();
    let text = coincide_view::page_data_text(&html).unwrap();
    assert!(
        text.contains(r#""summary":{"status":"error","error":"the sensor touched","bad_input":false,"pose":{"waist_deg":-8.0,"shoulder_deg":30.0,"elbow_deg":280.0}}"#),
        "{text}"
    );
}
