//! A study's output as the page shows it: [`StudyView`], built from its runs
//! ([`coincide_run::study::StudyRuns`], the merged shard files of its folder).

use coincide_engine::EngineConfig;
use coincide_plot::{Figure, Histogram};
use coincide_run::study::sweep::SweepParam;
use coincide_run::study::{tolerance, Draw, RunRow, SimStudy, StudyRuns, StudySpec, StudySummary};
use coincide_run::{SensorKind, Settings};
use serde::Serialize;

use crate::ViewError;

/// Bins of the page's histograms.
const BINS: usize = 20;

/// Everything the page of one study shows.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StudyView {
    /// The folder, as given.
    pub dir: String,
    /// `repeatability`, `sweep` or `tolerance`.
    pub study: &'static str,
    pub runs: usize,
    pub succeeded: usize,
    pub failed: usize,
    /// The summary as `coincide study` prints it.
    pub text: String,
    /// Distributions over the runs that finished (and, for a tolerance study, the lowest
    /// face height of every run that started).
    pub histograms: Vec<Histogram>,
    /// Curves: a sweep's mean error vs its parameter beside the model's; a tolerance
    /// grid's success map.
    pub curves: Vec<Curve>,
    /// Every run that stopped, with a command line that runs it again.
    pub failures: Vec<FailureView>,
    /// What the re-run commands can and cannot reproduce.
    pub rerun_note: String,
    /// The files in the folder the page links to (PNG plots, CSV, JSON).
    pub files: Vec<String>,
    /// The study's specification.
    pub spec: StudySpec,
}

/// A figure's curves, for drawing.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Curve {
    pub id: &'static str,
    pub title: String,
    pub x_label: &'static str,
    pub y_label: &'static str,
    pub series: Vec<CurveSeries>,
    /// Whether the points are a scatter (drawn as markers, not joined).
    pub scatter: bool,
}

/// One curve; `None` is a gap.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CurveSeries {
    pub name: String,
    pub points: Vec<(f64, Option<f64>)>,
}

impl Curve {
    fn of(f: &Figure, scatter: bool) -> Self {
        Self {
            id: f.id,
            title: f.title.clone(),
            x_label: f.x_label,
            y_label: f.y_label,
            series: f
                .series
                .iter()
                .map(|s| CurveSeries {
                    name: s.name.clone(),
                    points: s.points.clone(),
                })
                .collect(),
            scatter,
        }
    }
}

/// A run that stopped.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FailureView {
    pub index: u64,
    pub error: String,
    /// The run's true start (deg), travel before it (deg), seed.
    pub start_deg: [f64; 3],
    pub travel_deg: [f64; 3],
    pub seed: u64,
    /// A sweep's value.
    pub value: Option<f64>,
    /// Whether its sensor face touched the work surface.
    pub contact: bool,
    /// `coincide init ...` for this run; `None` where there is no run to repeat (a
    /// tolerance grid point with no pose of the region).
    pub command: Option<String>,
}

/// An angle for a command line: at most six decimals, no trailing zeros.
fn short(v: f64) -> String {
    let t = format!("{v:.6}");
    let t = t.trim_end_matches('0').trim_end_matches('.');
    if t == "-0" {
        "0".into()
    } else {
        t.into()
    }
}

fn deg3(d: [f64; 3]) -> String {
    format!(
        "waist={},shoulder={},elbow={}",
        short(d[0]),
        short(d[1]),
        short(d[2])
    )
}

/// `word` as one argument of a POSIX shell command line: as it is where it holds only
/// characters no shell treats specially, else in single quotes (a `'` inside written
/// `'\''`). Every argument of every command line the page shows goes through here, so
/// that pasting one runs `coincide` with exactly these arguments and nothing else,
/// whatever a file name or a text from the study's folder holds.
pub fn shell_quote(word: &str) -> String {
    let plain = |c: char| c.is_ascii_alphanumeric() || "-_.,/=:+@%".contains(c);
    if !word.is_empty() && word.chars().all(plain) {
        word.to_owned()
    } else {
        format!("'{}'", word.replace('\'', "'\\''"))
    }
}

/// A command line: its arguments, each [`shell_quote`]d, and a trailing comment of our
/// own text (never data).
fn command_line(args: &[String], comment: Option<String>) -> String {
    let mut line = args
        .iter()
        .map(|a| shell_quote(a))
        .collect::<Vec<_>>()
        .join(" ");
    if let Some(c) = comment {
        line.push_str("  # ");
        line.push_str(&c);
    }
    line
}

/// The options of `coincide init` that give the study's shared settings (one argument
/// per element, unquoted), and what they cannot give.
fn shared_options(sim: &SimStudy, notes: &mut Vec<String>) -> Vec<String> {
    let mut o: Vec<String> = vec!["--rig".into(), "sim".into()];
    let opt = |o: &mut Vec<String>, name: &str, value: String| {
        o.push(name.to_owned());
        o.push(value);
    };
    opt(&mut o, "--sensor", sim.sensor.name().to_owned());
    if sim.sensor == SensorKind::Physical {
        let p = &sim.physical;
        opt(&mut o, "--backend", p.backend.name().to_owned());
        if p.dpi != 300.0 {
            opt(&mut o, "--dpi", p.dpi.to_string());
        }
        if p.ink != "carbon-black" {
            opt(&mut o, "--ink", p.ink.clone());
        }
        if p.baseline_deg != 0.0 {
            opt(&mut o, "--baseline", p.baseline_deg.to_string());
        }
        if let Some(a) = &p.artwork {
            opt(&mut o, "--artwork", a.png.to_string_lossy().into_owned());
        }
        match p.compensation {
            coincide_run::Compensation::Model => {}
            coincide_run::Compensation::None => opt(&mut o, "--compensation", "none".into()),
            coincide_run::Compensation::Given => notes.push(
                "the study's calibration file (--compensation FILE) is not repeated: add it".into(),
            ),
        }
        if p.sensor_config.is_some() || p.inks.is_some() {
            notes.push("the study's sensor settings or inks file (--sensor-file, --inks) are not repeated: add them".into());
        }
        if sim.true_physical.is_some() {
            notes.push("the study's true sensor or inks (--true-sensor, --true-inks) are not repeated: add them".into());
        }
    }
    opt(&mut o, "--backlash", sim.backlash_half_steps.to_string());
    if sim.missed_step_probability > 0.0 {
        opt(
            &mut o,
            "--missed-steps",
            sim.missed_step_probability.to_string(),
        );
    }
    let e = &sim.settings.engine;
    let d = EngineConfig::default();
    let mut rest = e.clone();
    macro_rules! flag {
        ($field:ident, $name:literal) => {
            if e.$field != d.$field {
                opt(&mut o, $name, e.$field.to_string());
            }
            rest.$field = d.$field.clone();
        };
    }
    flag!(cycles, "--cycles");
    flag!(trigger_height_mm, "--trigger-height");
    flag!(back_rotation_shoulder_deg, "--back-rotation-shoulder");
    flag!(back_rotation_elbow_deg, "--back-rotation-elbow");
    flag!(waist_offset_deg, "--waist-offset");
    flag!(edge_samples, "--edge-samples");
    flag!(edge_tolerance_deg, "--edge-tolerance");
    flag!(edge_retries, "--edge-retries");
    flag!(edge_retreat_deg, "--edge-retreat");
    if e.precise_waist {
        o.push("--precise-waist".into());
    }
    rest.precise_waist = d.precise_waist;
    rest.start_uncertainty_deg = d.start_uncertainty_deg;
    rest.start_region = d.start_region;
    rest.sensing_floor_mm = d.sensing_floor_mm;
    // The edge model follows from --compensation (above).
    rest.edge_model = d.edge_model.clone();
    let defaults = Settings::default();
    if rest != d || sim.settings.arm != defaults.arm || sim.settings.target != defaults.target {
        notes.push("the study ran with arm, target or engine settings files: add the same --arm, --target and --engine FILE".into());
    }
    o
}

/// `coincide init ...` for one run of `spec`: `shared` and the run's own options, each
/// argument shell-quoted.
fn command(
    spec: &StudySpec,
    row: &RunRow,
    shared: &[String],
    estimate: Option<([f64; 3], [f64; 3])>,
) -> String {
    let d: &Draw = &row.draw;
    let mut c: Vec<String> = vec!["coincide".into(), "init".into()];
    c.extend(shared.iter().cloned());
    let mut opt = |name: &str, value: String| {
        c.push(name.to_owned());
        c.push(value);
    };
    opt("--seed", d.seed.to_string());
    match estimate {
        // A tolerance study tells the engine the region's centre and extent only.
        Some((centre, half)) => {
            opt("--start", deg3(centre));
            opt("--start-uncertainty", deg3(half));
            opt("--true-start", deg3(d.start_deg));
        }
        None => opt("--start", deg3(d.start_deg)),
    }
    let mut comment = None;
    if let (StudySpec::Sweep(s), Some(v)) = (spec, row.value) {
        // A number (f64's Display: digits, '-', '.', 'e', "inf", "NaN"), never text.
        let file = |opt: &mut dyn FnMut(&str, String), name: &str, what: String| {
            opt(name, "FILE".into());
            Some(what)
        };
        comment = match s.param {
            SweepParam::BackRotation => {
                opt("--back-rotation-elbow", v.to_string());
                None
            }
            SweepParam::TriggerHeight => {
                opt("--trigger-height", v.to_string());
                None
            }
            SweepParam::StartElbow => None,
            SweepParam::K => file(&mut opt, "--target", format!("with line_b.k_mm = {v}")),
            SweepParam::Paper => file(&mut opt, "--inks", format!("with paper = {v}")),
            SweepParam::Ink => file(&mut opt, "--inks", format!("with carbon-black = {v}")),
            SweepParam::Tilt => file(
                &mut opt,
                "--sensor-file",
                format!("with optics.tilt_deg = [{v}, 0]"),
            ),
            SweepParam::TruePaper => file(&mut opt, "--true-inks", format!("with paper = {v}")),
            SweepParam::TrueInk => {
                file(&mut opt, "--true-inks", format!("with carbon-black = {v}"))
            }
            SweepParam::TrueEmitterExponent => file(
                &mut opt,
                "--true-sensor",
                format!("with emitter.exponent = {v}"),
            ),
            SweepParam::TrueReceiverExponent => file(
                &mut opt,
                "--true-sensor",
                format!("with receiver.exponent = {v}"),
            ),
            SweepParam::TrueSeparation => file(
                &mut opt,
                "--true-sensor",
                format!("with geometry.separation_mm = {v}"),
            ),
            SweepParam::TrueCrossingDistance => file(
                &mut opt,
                "--true-sensor",
                format!("with geometry.crossing_distance_mm = {v}"),
            ),
        };
    }
    command_line(&c, comment)
}

impl StudyView {
    /// The view of a study's runs; `dir` is its folder as given, `files` the files in it
    /// the page may link to.
    pub fn new(runs: &StudyRuns, dir: &str, files: Vec<String>) -> Result<Self, ViewError> {
        let bad = |e: coincide_run::Error| ViewError::new(e.to_string());
        let ok: Vec<[f64; 2]> = runs.rows.iter().filter_map(RunRow::error_um).collect();
        let n = ok.len();
        let col = |k: usize| ok.iter().map(|x| x[k]).collect::<Vec<f64>>();
        let mut histograms: Vec<Histogram> = [
            ("error-x", "x", "x error, true W − fixed point (µm)"),
            ("error-y", "y", "y error, true W − fixed point (µm)"),
        ]
        .into_iter()
        .enumerate()
        .filter_map(|(k, (id, axis, label))| {
            Histogram::of(
                id,
                format!("Final wrist error {axis}, {n} runs"),
                label,
                &col(k),
                BINS,
            )
        })
        .collect();
        let joints: Vec<[i64; 3]> = runs
            .rows
            .iter()
            .filter_map(|r| match r.result {
                coincide_run::study::RunResult::Ok {
                    joint_error_half_steps,
                    ..
                } => Some(joint_error_half_steps),
                coincide_run::study::RunResult::Failed { .. } => None,
            })
            .collect();
        for (k, (id, name)) in [
            ("joint-waist", "waist"),
            ("joint-shoulder", "shoulder"),
            ("joint-elbow", "elbow"),
        ]
        .into_iter()
        .enumerate()
        {
            let v: Vec<i64> = joints.iter().map(|j| j[k]).collect();
            histograms.extend(Histogram::of_integers(
                id,
                format!("Joint error {name} (true − fixed-point pose), {n} runs"),
                "joint error (half-steps)",
                &v,
                BINS,
            ));
        }
        let lowest: Vec<f64> = runs.rows.iter().filter_map(|r| r.lowest_face_mm).collect();
        let mut curves = Vec::new();
        let mut estimate = None;
        let summary = runs.summary().map_err(bad)?;
        let text = summary.to_string();
        let succeeded = match &summary {
            StudySummary::Repeatability(s) => s.succeeded,
            StudySummary::Sweep(s) => {
                curves.extend(s.figures().iter().map(|f| Curve::of(f, false)));
                n
            }
            StudySummary::Tolerance(s) => {
                histograms.extend(Histogram::of(
                    "lowest-face",
                    format!(
                        "Lowest sensor face height in the run, {} runs",
                        lowest.len()
                    ),
                    "lowest face height above the surface (mm)",
                    &lowest,
                    BINS,
                ));
                curves.extend(
                    tolerance::success_map(runs)
                        .iter()
                        .map(|f| Curve::of(f, true)),
                );
                estimate = Some((s.estimate_deg, s.uncertainty_deg));
                s.succeeded
            }
        };
        let sim = match &runs.spec {
            StudySpec::Repeatability(r) => &r.sim,
            StudySpec::Sweep(s) => &s.sim,
            StudySpec::Tolerance(t) => &t.sim,
        };
        let mut notes = vec![format!(
            "each command runs the failed run's start, seed and settings again with `coincide init`; `init` has no option for the study's travel before the run (±{}° per joint, this run's below), so the backlash is taken up differently and the run may not fail the same way",
            sim.travel_deg
        )];
        let shared = shared_options(sim, &mut notes);
        let failures = runs
            .rows
            .iter()
            .filter_map(|r| match &r.result {
                coincide_run::study::RunResult::Failed {
                    error,
                    contact,
                    not_started,
                } => Some(FailureView {
                    index: r.index,
                    error: error.clone(),
                    start_deg: r.draw.start_deg,
                    travel_deg: r.draw.travel_deg,
                    seed: r.draw.seed,
                    value: r.value,
                    contact: *contact,
                    // No pose at its point (a tolerance grid's corner): nothing ran.
                    command: (r.lowest_face_mm.is_some() || *not_started)
                        .then(|| command(&runs.spec, r, &shared, estimate)),
                }),
                coincide_run::study::RunResult::Ok { .. } => None,
            })
            .collect::<Vec<_>>();
        Ok(Self {
            dir: dir.to_owned(),
            study: runs.spec.name(),
            runs: runs.rows.len(),
            succeeded,
            failed: failures.len(),
            text,
            histograms,
            curves,
            failures,
            rerun_note: notes.join("; "),
            files,
            spec: runs.spec.clone(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use coincide_run::study::repeatability::RepeatabilitySpec;
    use coincide_run::study::{RunResult, Shard};
    use std::os::unix::fs::PermissionsExt;

    /// Names that run code when pasted into a shell unquoted.
    const HOSTILE: [&str; 7] = [
        "a;touch INJECTED;.png",
        "$(touch DOLLAR)",
        "`touch BACKTICK`",
        "it's \"quoted\" \\ here",
        "two  spaces\tand a tab",
        "new\nline; touch NEWLINE",
        "",
    ];

    fn study(artwork: &str, ink: &str) -> StudyRuns {
        let mut physical = coincide_run::PhysicalSpec::defaults(coincide_run::Backend::Cpu);
        physical.ink = ink.into();
        physical.artwork = Some(coincide_run::ArtworkFile {
            png: artwork.into(),
            top_left_mm: [0.0, 0.0],
            dpi: 300.0,
        });
        let sim = SimStudy {
            settings: Settings::default(),
            sensor: SensorKind::Physical,
            physical,
            start_deg: [-8.0, 38.0, 277.0],
            spread_deg: 1.0,
            travel_deg: 1.0,
            backlash_half_steps: 1,
            missed_step_probability: 0.0,
            seed: 1,
            true_physical: None,
            true_mount_offset_mm: None,
        };
        StudyRuns {
            spec: StudySpec::Repeatability(RepeatabilitySpec { sim, runs: 1 }),
            shards: vec![Shard { index: 0, count: 1 }],
            sensor: None,
            wall_time_s: 0.0,
            rows: vec![RunRow {
                index: 0,
                draw: Draw {
                    seed: 7,
                    start_deg: [-8.0, 38.0, 277.0],
                    travel_deg: [0.0; 3],
                },
                value: None,
                lowest_face_mm: Some(3.0),
                result: RunResult::failed("it stopped"),
                uncompensated: None,
                model_only: None,
            }],
        }
    }

    #[test]
    fn the_page_holds_the_studys_specification() {
        let runs = study("art.png", "carbon-black");
        let view = StudyView::new(&runs, "study", vec![]).unwrap();
        assert_eq!(view.spec, runs.spec);
        let html = crate::study_page(&view).unwrap();
        let spec: StudySpec = crate::page_data::<SpecOnly>(&html).unwrap().spec;
        assert_eq!(spec, runs.spec);
        let text = crate::page_data_text(&html).unwrap();
        assert!(
            text.contains("\"spec\":{\"study\":\"repeatability\",\"sim\":{"),
            "{text}"
        );
    }

    #[derive(serde::Deserialize)]
    struct SpecOnly {
        spec: StudySpec,
    }

    #[test]
    fn shell_quote_leaves_plain_words_and_quotes_the_rest() {
        assert_eq!(shell_quote("--seed"), "--seed");
        assert_eq!(
            shell_quote("waist=1.5,shoulder=-2"),
            "waist=1.5,shoulder=-2"
        );
        assert_eq!(shell_quote("a b"), "'a b'");
        assert_eq!(shell_quote("it's"), "'it'\\''s'");
        assert_eq!(shell_quote(""), "''");
        assert_eq!(shell_quote("*"), "'*'");
        assert_eq!(shell_quote("~"), "'~'");
    }

    /// Every re-run command of a study whose artwork and ink names hold shell syntax,
    /// run through `sh -c` with a stand-in `coincide` that prints its arguments: the
    /// arguments arrive as they are in the study, and nothing else runs.
    #[test]
    fn rerun_commands_are_shell_quoted_and_run_nothing_from_data() {
        let dir = std::env::temp_dir().join(format!("coincide-view-quote-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let bin = dir.join("bin");
        std::fs::create_dir_all(&bin).unwrap();
        let stub = bin.join("coincide");
        // NUL-separated, so that a newline inside an argument shows.
        std::fs::write(
            &stub,
            "#!/bin/sh\nfor a in \"$@\"; do printf '%s\\0' \"$a\"; done\n",
        )
        .unwrap();
        std::fs::set_permissions(&stub, std::fs::Permissions::from_mode(0o755)).unwrap();
        let work = dir.join("work");
        std::fs::create_dir_all(&work).unwrap();
        for (k, artwork) in HOSTILE.iter().enumerate() {
            let ink = HOSTILE[(k + 1) % HOSTILE.len()];
            let runs = study(artwork, ink);
            let view = StudyView::new(&runs, "study", vec![]).unwrap();
            let line = view.failures[0].command.clone().unwrap();
            let out = std::process::Command::new("sh")
                .arg("-c")
                .arg(&line)
                .current_dir(&work)
                .env(
                    "PATH",
                    format!("{}:{}", bin.display(), std::env::var("PATH").unwrap()),
                )
                .output()
                .unwrap();
            assert!(out.status.success(), "{line}: {out:?}");
            let argv: Vec<String> = String::from_utf8(out.stdout)
                .unwrap()
                .split_terminator('\0')
                .map(str::to_owned)
                .collect();
            let after = |name: &str| {
                let i = argv.iter().position(|a| a == name).unwrap_or_else(|| {
                    panic!("{line}: no {name} in {argv:?}");
                });
                argv[i + 1].clone()
            };
            assert_eq!(argv[0], "init", "{line}");
            assert_eq!(after("--artwork"), *artwork, "{line}");
            if !ink.is_empty() && ink != "carbon-black" {
                assert_eq!(after("--ink"), ink, "{line}");
            }
            assert_eq!(after("--seed"), "7", "{line}");
            assert_eq!(after("--backend"), "cpu", "{line}");
            let made: Vec<_> = std::fs::read_dir(&work).unwrap().collect();
            assert!(made.is_empty(), "{line} created {made:?}");
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}
