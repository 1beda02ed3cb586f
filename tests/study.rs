//! The run and study library against the command line: the library's run report is what
//! `init --format json` prints; a study's run i is the same in any shard; merged shards
//! are the unsharded study, to the bit; bad shards are refused with exit 2.

use std::path::Path;

use coincide_run::study::repeatability::RepeatabilitySpec;
use coincide_run::study::{merge, Shard, SimStudy, StudySpec};
use coincide_run::{execute, RigKind, RunOptions, RunSpec, SensorKind};
use coincide_tests::{coincide, coincide_json, json, scratch_dir};

/// `v` without its `wall_time_s` keys (at any depth): the only thing that differs
/// between two computations of the same run.
fn timeless(mut v: serde_json::Value) -> serde_json::Value {
    fn strip(v: &mut serde_json::Value) {
        match v {
            serde_json::Value::Object(m) => {
                m.remove("wall_time_s");
                m.values_mut().for_each(strip);
            }
            serde_json::Value::Array(a) => a.iter_mut().for_each(strip),
            _ => {}
        }
    }
    strip(&mut v);
    v
}

#[test]
fn the_library_report_is_what_init_prints() {
    for (rig, args) in [
        (RigKind::Analytic, vec!["init", "--format", "json"]),
        (
            RigKind::Sim,
            vec![
                "init", "--rig", "sim", "--sensor", "ideal", "--format", "json",
            ],
        ),
    ] {
        let spec = RunSpec {
            rig,
            sensor: SensorKind::Ideal,
            backlash_half_steps: if rig == RigKind::Analytic {
                0
            } else {
                coincide_run::DEFAULT_BACKLASH_HALF_STEPS
            },
            ..RunSpec::default()
        };
        let report = execute(
            &spec,
            &RunOptions::default(),
            &mut std::io::sink(),
            &mut |_| {},
        )
        .unwrap();
        let library = serde_json::to_value(&report).unwrap();
        // The report reads back from its JSON as it was (floats to the bit).
        let back: coincide_run::RunReport = serde_json::from_value(library.clone()).unwrap();
        assert_eq!(back, report, "{rig:?}");
        let cli = coincide_json(&args);
        assert_eq!(timeless(library), timeless(cli.clone()), "{rig:?}");
        // And so does the command line's.
        let printed: coincide_run::RunReport = serde_json::from_value(cli).unwrap();
        assert_eq!(printed.final_pose, report.final_pose, "{rig:?}");
        // Typed all the way: the report's fields are the printed values.
        assert_eq!(report.rig, rig);
        assert!(report.error_um.is_some() && report.truth_known);
    }
}

fn small_study(runs: u32, seed: u64) -> StudySpec {
    let spec = RunSpec {
        sensor: SensorKind::Ideal,
        ..RunSpec::default()
    };
    StudySpec::Repeatability(RepeatabilitySpec {
        sim: SimStudy {
            physical: spec.physical(),
            sensor: spec.sensor,
            start_deg: spec.start_deg,
            spread_deg: 2.0,
            travel_deg: 3.0,
            backlash_half_steps: 2,
            missed_step_probability: 0.01,
            seed,
            settings: spec.settings,
            true_physical: None,
            true_mount_offset_mm: None,
        },
        runs,
    })
}

#[test]
fn run_i_is_the_same_in_any_shard() {
    let spec = small_study(14, 5);
    let sink = &mut std::io::sink();
    let whole = spec.run(Shard::ALL, false, sink, &mut |_, _| {}).unwrap();
    assert_eq!(whole.rows.len(), 14);
    for count in [2, 3, 7] {
        for index in 0..count {
            let shard = Shard { index, count };
            let part = spec.run(shard, false, sink, &mut |_, _| {}).unwrap();
            let r = shard.indices(14);
            assert_eq!(
                part.rows,
                whole.rows[r.start as usize..r.end as usize],
                "shard {shard}"
            );
        }
    }
    // Missed steps at p = 0.01 make the runs differ from each other: the draws are real.
    let distinct: std::collections::BTreeSet<String> = whole
        .rows
        .iter()
        .map(|r| format!("{:?}", r.error_um()))
        .collect();
    assert!(distinct.len() > 10, "{distinct:?}");
    // Another study seed gives other runs.
    let other = small_study(14, 6)
        .run(Shard::ALL, false, sink, &mut |_, _| {})
        .unwrap();
    assert_ne!(other.rows[0].draw, whole.rows[0].draw);
}

/// A study runs on all cores (each thread its own copy of the sensor, taking the next
/// run when free); its rows are those of the runs made one at a time, each in a shard
/// of its own: for the ideal sensor, and for the physical one on the fast CPU method.
#[test]
fn runs_spread_over_the_cores_are_the_runs_made_one_at_a_time() {
    let sink = &mut std::io::sink();
    let physical = {
        let mut s = small_study(4, 11);
        let StudySpec::Repeatability(r) = &mut s else {
            unreachable!()
        };
        r.sim.sensor = SensorKind::Physical;
        r.sim.physical.backend = coincide_run::Backend::Cpu;
        s
    };
    for (spec, runs) in [(small_study(8, 3), 8), (physical, 4)] {
        let whole = spec.run(Shard::ALL, false, sink, &mut |_, _| {}).unwrap();
        assert_eq!(whole.rows.len(), runs);
        for index in 0..runs as u32 {
            let shard = Shard {
                index,
                count: runs as u32,
            };
            let one = spec.run(shard, false, sink, &mut |_, _| {}).unwrap();
            assert_eq!(one.rows, whole.rows[index as usize..=index as usize]);
        }
        assert!(
            whole.rows.iter().all(|r| r.error_um().is_some()),
            "{:?}",
            whole.rows
        );
    }
}

/// On the GPU a study's runs share the one device in lockstep (each round every run's
/// pending batch in one dispatch); their rows are those of the runs made one at a time.
#[test]
fn runs_sharing_the_gpu_in_lockstep_are_the_runs_made_one_at_a_time() {
    if let Err(e) = coincide_render::FluxBackend::open(coincide_render::Backend::Gpu) {
        eprintln!("\n*** lockstep study skipped: no GPU adapter ({e}) ***\n");
        return;
    }
    let sink = &mut std::io::sink();
    let mut spec = small_study(4, 11);
    let StudySpec::Repeatability(r) = &mut spec else {
        unreachable!()
    };
    r.sim.sensor = SensorKind::Physical;
    r.sim.physical.backend = coincide_run::Backend::Gpu;
    let whole = spec.run(Shard::ALL, false, sink, &mut |_, _| {}).unwrap();
    assert_eq!(whole.rows.len(), 4);
    for index in 0..4 {
        let one = spec
            .run(Shard { index, count: 4 }, false, sink, &mut |_, _| {})
            .unwrap();
        assert_eq!(one.rows, whole.rows[index as usize..=index as usize]);
    }
    assert!(
        whole.rows.iter().all(|r| r.error_um().is_some()),
        "{:?}",
        whole.rows
    );
}

/// Runs `coincide study ARGS --out DIR [--shard I/N]` and returns its JSON on stdout.
fn study(args: &[&str], out: &Path, shard: Option<&str>) -> (u8, String, String) {
    let mut a: Vec<&str> = args.to_vec();
    let out = out.to_str().unwrap();
    a.extend(["--out", out]);
    if let Some(s) = shard {
        a.extend(["--shard", s]);
    } else {
        a.extend(["--format", "json"]);
    }
    coincide(&a)
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn merged_shards_are_the_unsharded_study() {
    let dir = scratch_dir("study-merge");
    for (stem, args) in [
        (
            "repeatability",
            vec![
                "study",
                "repeatability",
                "--sensor",
                "ideal",
                "--runs",
                "21",
                "--seed",
                "3",
                "--missed-steps",
                "0.005",
            ],
        ),
        (
            "sweep",
            vec![
                "study",
                "sweep",
                "--sensor",
                "ideal",
                "--param",
                "back-rotation",
                "--values",
                "3:7:2",
                "--runs",
                "3",
                "--seed",
                "4",
            ],
        ),
    ] {
        let whole = dir.join(format!("{stem}-whole"));
        let (code, out, err) = study(&args, &whole, None);
        assert_eq!(code, 0, "{err}");
        let whole_json = timeless(json(&out));
        let whole_csv = read(&whole.join(format!("{stem}.csv")));
        assert!(whole.join(format!("{stem}-x.png")).exists());
        for n in [1u32, 2, 7] {
            let shards: Vec<std::path::PathBuf> = (0..n)
                .map(|i| {
                    let d = dir.join(format!("{stem}-{n}-{i}"));
                    let (code, _, err) = study(&args, &d, Some(&format!("{i}/{n}")));
                    assert_eq!(code, 0, "{err}");
                    d
                })
                .collect();
            let merged = dir.join(format!("{stem}-merged-{n}"));
            let mut m = vec!["study", "merge", "--format", "json", "--out"];
            m.push(merged.to_str().unwrap());
            m.extend(shards.iter().map(|p| p.to_str().unwrap()));
            let j = coincide_json(&m);
            assert_eq!(timeless(j), whole_json, "{stem}, {n} shards");
            assert_eq!(
                read(&merged.join(format!("{stem}.csv"))),
                whole_csv,
                "{stem}, {n} shards: the CSV of every run"
            );
        }
    }
}

#[test]
fn merge_refuses_mismatched_missing_and_repeated_shards() {
    let dir = scratch_dir("study-merge-refused");
    let args = ["study", "repeatability", "--sensor", "ideal", "--runs", "9"];
    let shard = |name: &str, extra: &[&str], s: &str| {
        let d = dir.join(name);
        let mut a = args.to_vec();
        a.extend_from_slice(extra);
        let (code, _, err) = study(&a, &d, Some(s));
        assert_eq!(code, 0, "{err}");
        d
    };
    let s0 = shard("s0", &[], "0/3");
    let s1 = shard("s1", &[], "1/3");
    let s2 = shard("s2", &[], "2/3");
    let other = shard("other", &["--seed", "2"], "2/3");
    let p = |d: &std::path::PathBuf| d.to_str().unwrap().to_owned();
    let cases: [(Vec<String>, &str); 4] = [
        (vec![p(&s0), p(&s1)], "shards missing: 2/3 (runs 6..9)"),
        (
            vec![p(&s0), p(&s1), p(&s1), p(&s2)],
            "shard 1/3 is given twice",
        ),
        (vec![p(&s0), p(&s1), p(&other)], "sim.seed: 1 vs 2"),
        (vec![p(&dir.join("nowhere"))], "no such file or folder"),
    ];
    for (paths, says) in cases {
        let mut a = vec!["study".to_owned(), "merge".to_owned()];
        a.extend(paths);
        let a: Vec<&str> = a.iter().map(String::as_str).collect();
        let (code, out, err) = coincide(&a);
        assert_eq!(code, 2, "{a:?}: {out}{err}");
        assert!(err.contains(says), "{a:?}: {err}");
    }
    // A truncated shard file is named, not merged short.
    let f = s2.join("repeatability-shard-2-of-3.jsonl");
    let text = read(&f);
    let cut: Vec<&str> = text.lines().collect();
    std::fs::write(&f, cut[..cut.len() - 1].join("\n")).unwrap();
    let (code, _, err) = coincide(&["study", "merge", &p(&s0), &p(&s1), &p(&s2)]);
    assert_eq!(code, 2);
    assert!(err.contains("truncated or edited"), "{err}");
    assert!(merge(&[s0, s1]).is_err());
    // --shard without --out, and a shard out of range.
    let (code, _, err) = coincide(&[
        "study",
        "repeatability",
        "--sensor",
        "ideal",
        "--shard",
        "0/3",
    ]);
    assert_eq!(code, 2);
    assert!(err.contains("--shard needs --out"), "{err}");
    let (code, _, err) = coincide(&[
        "study",
        "repeatability",
        "--sensor",
        "ideal",
        "--shard",
        "3/3",
        "--out",
        dir.join("x").to_str().unwrap(),
    ]);
    assert_eq!(code, 2);
    assert!(err.contains("--shard = 3/3"), "{err}");
}

#[test]
fn the_start_region_maps_to_poses_that_forward_kinematics_puts_back() {
    use coincide_run::study::tolerance::StartRegion;
    let arm = coincide_arm::ArmConfig::teachmover();
    let target = coincide_target::TargetDescriptor::teachmover_t();
    let region = StartRegion::default();
    let mut found = 0;
    for waist in [2.0, 6.0, 10.0] {
        for height in [10.0, 30.0, 50.0] {
            for beyond in [5.0, 20.0, 40.0] {
                let Some(j) = region.pose(&arm, &target, [waist, height, beyond]) else {
                    continue;
                };
                found += 1;
                let face = arm.sensor_face(&j);
                let line_b = target.line_b.k_mm / f64::to_radians(waist).cos();
                assert!((face.height_mm - height).abs() < 1e-9, "{j:?}");
                assert!((face.radial_mm - line_b - beyond).abs() < 1e-9, "{j:?}");
                // On the free side of line A (the default target's body is on +).
                assert!((j.waist_rad.to_degrees() + waist).abs() < 1e-9);
                let from_vertical =
                    (coincide_arm::wrap_360_deg(j.elbow_rad.to_degrees()) - 270.0).abs();
                assert!(from_vertical <= region.forearm_from_vertical_deg + 1e-9);
            }
        }
    }
    // The forearm's 10° binds: high and far starts have it further from vertical (at
    // 50 mm up and 40 mm beyond line B, 20°), so the region is a triangle of the
    // height × distance box (README, "The start region").
    assert!(region.pose(&arm, &target, [6.0, 50.0, 40.0]).is_none());
    assert!(region.pose(&arm, &target, [6.0, 50.0, 5.0]).is_none()); // 11.1°
    assert!(region.pose(&arm, &target, [6.0, 30.0, 20.0]).is_some()); // 9.4°
    assert!(region.pose(&arm, &target, [6.0, 10.0, 5.0]).is_some()); // 0°
    assert_eq!(found, 12, "grid points of the region");
}

#[test]
fn the_tolerance_study_succeeds_from_the_whole_region_without_a_contact() {
    let dir = scratch_dir("tolerance");
    let j = coincide_json(&[
        "study",
        "tolerance",
        "--sensor",
        "ideal",
        "--runs",
        "300",
        "--missed-steps",
        "0.001",
        "--format",
        "json",
    ]);
    assert_eq!(j["runs"], 300);
    assert_eq!(j["succeeded"], 300, "{}", j["failures"]);
    assert_eq!(j["contacts"], 0);
    assert!(j["min_face_height_mm"].as_f64().unwrap() > 1.0);
    assert!(j["region"]["face_height_mm"].is_array());
    // Starts just outside what the engine is told: success or a clear error, no contact.
    let near = dir.join("near.toml");
    std::fs::write(
        &near,
        "waist_off_line_a_deg = [1.6, 10.4]\nface_height_mm = [8.0, 52.0]\nbeyond_line_b_mm = [3.0, 42.0]\nforearm_from_vertical_deg = 11.0\n",
    )
    .unwrap();
    let j = coincide_json(&[
        "study",
        "tolerance",
        "--sensor",
        "ideal",
        "--runs",
        "300",
        "--true-region",
        near.to_str().unwrap(),
        "--format",
        "json",
    ]);
    assert_eq!(j["contacts"], 0);
    for f in j["failures"].as_array().unwrap() {
        let e = f["error"].as_str().unwrap();
        assert!(
            e.contains("the sensor fired before any motion") || e.contains("has not fired"),
            "{e}"
        );
    }
    // A grid writes the success map.
    let out = dir.join("grid");
    let (code, _, err) = coincide(&[
        "study",
        "tolerance",
        "--sensor",
        "ideal",
        "--grid",
        "5",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(out.join("tolerance-map.png").is_file());
    assert!(out.join("tolerance.csv").is_file());
}

/// Starts far below the region (the `--true-region` of README's table): runs whose
/// positioning could not reach their start are "not started" and carry no lowest face;
/// a run stopped at the surface counts as a contact and its lowest face is at or below
/// the surface, so `min_face_height_mm` never hides a contact.
#[test]
fn far_outside_starts_count_contacts_and_unreached_starts_apart() {
    let dir = scratch_dir("tolerance-far");
    let far = dir.join("far.toml");
    std::fs::write(
        &far,
        "waist_off_line_a_deg = [0.5, 14.0]\nface_height_mm = [4.0, 65.0]\nbeyond_line_b_mm = [-5.0, 55.0]\nforearm_from_vertical_deg = 16.0\n",
    )
    .unwrap();
    let j = coincide_json(&[
        "study",
        "tolerance",
        "--sensor",
        "ideal",
        "--runs",
        "500",
        "--seed",
        "1",
        "--true-region",
        far.to_str().unwrap(),
        "--format",
        "json",
    ]);
    let contacts = j["contacts"].as_u64().unwrap();
    let not_started = j["not_started"].as_u64().unwrap();
    assert!(not_started > 0, "this draw holds unreachable starts");
    assert!(
        contacts > 0,
        "this draw holds starts over ink below the region"
    );
    assert!(
        j["min_face_height_mm"].as_f64().unwrap() <= 0.0,
        "a contact's lowest face is at the surface"
    );
    let positioning = j["failures"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|f| {
            f["error"]
                .as_str()
                .unwrap()
                .starts_with("positioning the arm before the run")
        })
        .count() as u64;
    assert_eq!(positioning, not_started);
}

/// The same far-outside draws with the physical sensor: with the analog signal
/// (`--signal edges`, the default) the descent is guarded by the signal's trend and no
/// run touches the surface; with the trigger bit alone the same draws do (the test can
/// fail). Issue 22's bar over 10,000 draws is in the README.
#[test]
fn the_signal_keeps_far_outside_starts_off_the_surface() {
    let dir = scratch_dir("tolerance-far-signal");
    let far = dir.join("far.toml");
    std::fs::write(
        &far,
        "waist_off_line_a_deg = [0.5, 14.0]\nface_height_mm = [2.0, 65.0]\nbeyond_line_b_mm = [-5.0, 55.0]\n",
    )
    .unwrap();
    let run = |signal: &str| {
        coincide_json(&[
            "study",
            "tolerance",
            "--backend",
            "cpu",
            "--runs",
            "300",
            "--seed",
            "3",
            "--signal",
            signal,
            "--true-region",
            far.to_str().unwrap(),
            "--format",
            "json",
        ])
    };
    let (edges, bit) = (run("edges"), run("bit"));
    assert_eq!(edges["contacts"], 0, "{}", edges["failures"]);
    assert!(edges["min_face_height_mm"].as_f64().unwrap() > 0.5);
    assert!(
        bit["contacts"].as_u64().unwrap() > 0,
        "these draws reach the surface without the signal"
    );
    // The guard stops runs, with a clear message, that would otherwise have touched.
    let guarded = edges["failures"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|f| f["error"].as_str().unwrap().contains("strongest response"))
        .count();
    assert!(guarded > 0);
    // It does not stop runs that succeed without it.
    assert!(edges["succeeded"].as_u64() >= bit["succeeded"].as_u64());
}
