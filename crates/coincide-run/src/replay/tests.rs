//! The replay's comparisons, field by field.

#![allow(clippy::unwrap_used)]
use super::*;

fn outcome() -> Outcome {
    coincide_engine::run(
        &mut Engine::new(
            ArmConfig::teachmover(),
            &TargetDescriptor::teachmover_t(),
            EngineConfig::default(),
            Joints::from_deg(-8.0, 38.0, 277.0),
        )
        .unwrap(),
        &mut coincide_engine::AnalyticRig::new(
            ArmConfig::teachmover(),
            TargetDescriptor::teachmover_t(),
            coincide_engine::IdealSensor::new(8.0),
            Joints::from_deg(-8.0, 38.0, 277.0),
        ),
        |_| {},
    )
    .unwrap()
}

#[test]
fn a_recorded_outcome_is_compared_field_by_field_typed() {
    let o = outcome();
    let text = serde_json::to_string(&o).unwrap();
    assert_eq!(compare_outcome(Some(&text), &o, 1e-9), vec![]);
    // A recording made by an engine that read one edge more, and one that reported
    // a field this engine no longer has.
    let mut other = o.clone();
    other.requests += 1;
    other.line_b_radial_mm += 0.5;
    let mut v: serde_json::Map<String, serde_json::Value> =
        serde_json::from_str(&serde_json::to_string(&other).unwrap()).unwrap();
    v.insert("retired_field".into(), 1.into());
    let text = serde_json::to_string(&v).unwrap();
    let d = compare_outcome(Some(&text), &o, 1e-9);
    assert_eq!(
        d,
        vec![
            Difference::number(
                "line_b_radial_mm",
                other.line_b_radial_mm,
                o.line_b_radial_mm,
                "mm"
            ),
            Difference::count("requests", other.requests.into(), o.requests.into(), ""),
            Difference {
                field: "retired_field".into(),
                recorded: Shown::Text("a value".into()),
                now: Shown::Absent,
                unit: String::new(),
            },
        ]
    );
    assert_eq!(
        d[1].to_string(),
        format!("requests: recorded {}, now {}", other.requests, o.requests)
    );
    // A pose beyond the tolerance is named first, and alone.
    let mut moved = o.clone();
    moved.pose.elbow_rad += 1e-6;
    let text = serde_json::to_string(&moved).unwrap();
    let d = compare_outcome(Some(&text), &o, 1e-9);
    assert_eq!(d.len(), 1);
    assert_eq!(d[0].field, "pose.elbow_rad");
    assert!(d[0].to_string().ends_with(" rad"), "{}", d[0]);
    // No outcome, or one that does not read.
    assert_eq!(compare_outcome(None, &o, 1e-9)[0].field, "outcome");
    assert_eq!(compare_outcome(Some("[1]"), &o, 1e-9)[0].now, Shown::Absent);
}

#[test]
fn differences_read_back_as_they_were_written() {
    let diffs = vec![
        Difference::count("requests", 39, 40, ""),
        Difference::count("registers.elbow", -3, 2, "half-steps"),
        Difference::number("final_pose.elbow_deg", 270.0, 270.5, "deg"),
        Difference::text("status", "ok", "error"),
    ];
    let text = serde_json::to_string(&diffs).unwrap();
    let back: Vec<Difference> = serde_json::from_str(&text).unwrap();
    assert_eq!(back, diffs, "{text}");
    assert_eq!(back[1].to_string(), diffs[1].to_string());
    assert!(back[1].to_string().contains("half-steps"), "{}", back[1]);
}
