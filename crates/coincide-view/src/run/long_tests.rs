use super::*;

/// A recording of the schema's most rows: the fixture's run repeated.
fn longest() -> Recording {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../fixtures/ideal-sim-backlash-rereads.h5");
    let mut rec = Recording::open(&path).unwrap();
    let one = rec.events.clone();
    let span = one.last().unwrap().time_s + 0.01;
    rec.events = (0..coincide_record::MAX_ROWS)
        .map(|i| {
            let mut r = one[i % one.len()];
            r.index = i as u32;
            r.time_s += span * (i / one.len()) as f64;
            r
        })
        .collect();
    rec
}

#[test]
fn a_page_of_the_schemas_most_rows_stays_within_its_cap_and_says_what_it_dropped() {
    let rec = longest();
    let file = FileInfo {
        path: "long.h5".into(),
        bytes: None,
        sha256: None,
    };
    let view = RunView::new(&rec, file).unwrap();
    let d = view.drawn;
    assert_eq!(d.requests_total, coincide_record::MAX_ROWS);
    assert!(
        d.requests <= MAX_DRAWN_REQUESTS && d.requests > MAX_DRAWN_REQUESTS * 3 / 4,
        "{d:?}"
    );
    assert!(!d.is_whole());
    assert_eq!(view.requests.len(), d.requests);
    assert!(view.fixes.len() <= MAX_DRAWN_FIXES && view.cycles.len() <= MAX_DRAWN_FIXES);
    // In order, the first and the last row among them.
    assert!(view.requests.windows(2).all(|w| w[0].index < w[1].index));
    assert_eq!(view.requests[0].index, 0);
    assert_eq!(
        view.requests.last().map(|r| r.index as usize),
        Some(coincide_record::MAX_ROWS - 1)
    );
    // Every trigger state and every register's extremes are still drawn.
    for k in 0..3 {
        let all = |f: fn(f64, f64) -> f64| {
            rec.events
                .iter()
                .map(|r| [r.reg_waist_rad, r.reg_shoulder_rad, r.reg_elbow_rad][k].to_degrees())
                .fold(f64::NAN, f)
        };
        let drawn = |f: fn(f64, f64) -> f64| {
            view.requests
                .iter()
                .map(|r| r.registers_deg[k])
                .fold(f64::NAN, f)
        };
        assert_eq!(all(f64::min), drawn(f64::min), "register {k}");
        assert_eq!(all(f64::max), drawn(f64::max), "register {k}");
    }
    assert!(view.requests.iter().any(|r| r.fired) && view.requests.iter().any(|r| !r.fired));
    let html = crate::run_page(&view).unwrap();
    assert!(html.len() <= PAGE_CAP_BYTES, "{} bytes", html.len());
    eprintln!(
        "the page of {} rows: {} bytes",
        d.requests_total,
        html.len()
    );
    // A short recording is whole.
    let mut short = rec.clone();
    short.events.truncate(39);
    let file = FileInfo {
        path: "short.h5".into(),
        bytes: None,
        sha256: None,
    };
    assert!(RunView::new(&short, file).unwrap().drawn.is_whole());
}

#[test]
fn spread_keeps_the_first_and_the_last_evenly() {
    assert_eq!(spread((0..10).collect(), 4), vec![0, 3, 6, 9]);
    assert_eq!(spread((0..3).collect(), 4), vec![0, 1, 2]);
    assert_eq!(spread((0..1000).collect::<Vec<_>>(), 1000).len(), 1000);
    assert_eq!(spread((0..1001).collect::<Vec<_>>(), 1000).len(), 1000);
}
