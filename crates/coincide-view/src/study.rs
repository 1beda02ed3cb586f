//! A study's output as the page shows it: [`StudyView`], built from its runs
//! ([`coincide_run::study::StudyRuns`], the merged shard files of its folder).

use coincide_engine::EngineConfig;
use coincide_plot::{Figure, Histogram};
use coincide_run::study::sweep::SweepParam;
use coincide_run::study::{
    repeatability, sweep, tolerance, Draw, RunRow, SimStudy, StudyRuns, StudySpec,
};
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
    /// The study's specification as JSON.
    pub spec: serde_json::Value,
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

/// The options of `coincide init` that give the study's shared settings, and what they
/// cannot give.
fn shared_options(sim: &SimStudy, notes: &mut Vec<String>) -> Vec<String> {
    let mut o = vec!["--rig sim".to_owned()];
    o.push(format!("--sensor {}", sim.sensor.name()));
    if sim.sensor == SensorKind::Physical {
        let p = &sim.physical;
        if let Ok(serde_json::Value::String(b)) = serde_json::to_value(p.backend) {
            o.push(format!("--backend {b}"));
        }
        if p.dpi != 300.0 {
            o.push(format!("--dpi {}", p.dpi));
        }
        if p.ink != "carbon-black" {
            o.push(format!("--ink {}", p.ink));
        }
        if p.baseline_deg != 0.0 {
            o.push(format!("--baseline {}", p.baseline_deg));
        }
        if let Some(a) = &p.artwork {
            o.push(format!("--artwork {}", a.png.display()));
        }
        match p.compensation {
            coincide_run::Compensation::Model => {}
            coincide_run::Compensation::None => o.push("--compensation none".into()),
            coincide_run::Compensation::Given => notes.push(
                "the study's calibration file (--compensation FILE) is not repeated: add it".into(),
            ),
        }
        if p.sensor_config.is_some() || p.inks.is_some() {
            notes.push("the study's sensor settings or inks file (--sensor-file, --inks) are not repeated: add them".into());
        }
    }
    o.push(format!("--backlash {}", sim.backlash_half_steps));
    if sim.missed_step_probability > 0.0 {
        o.push(format!("--missed-steps {}", sim.missed_step_probability));
    }
    let e = &sim.settings.engine;
    let d = EngineConfig::default();
    let mut rest = e.clone();
    macro_rules! flag {
        ($field:ident, $name:literal) => {
            if e.$field != d.$field {
                o.push(format!(concat!($name, " {}"), e.$field));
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

/// `coincide init ...` for one run of `spec`.
fn command(
    spec: &StudySpec,
    row: &RunRow,
    shared: &[String],
    estimate: Option<([f64; 3], [f64; 3])>,
) -> String {
    let d: &Draw = &row.draw;
    let mut c = vec!["coincide init".to_owned()];
    c.extend(shared.iter().cloned());
    c.push(format!("--seed {}", d.seed));
    match estimate {
        // A tolerance study tells the engine the region's centre and extent only.
        Some((centre, half)) => {
            c.push(format!("--start {}", deg3(centre)));
            c.push(format!("--start-uncertainty {}", deg3(half)));
            c.push(format!("--true-start {}", deg3(d.start_deg)));
        }
        None => c.push(format!("--start {}", deg3(d.start_deg))),
    }
    if let (StudySpec::Sweep(s), Some(v)) = (spec, row.value) {
        match s.param {
            SweepParam::BackRotation => c.push(format!("--back-rotation-elbow {v}")),
            SweepParam::TriggerHeight => c.push(format!("--trigger-height {v}")),
            SweepParam::StartElbow => {}
            SweepParam::K => c.push(format!("--target FILE  # with line_b.k_mm = {v}")),
            SweepParam::Background => c.push(format!("--inks FILE  # with paper = {v}")),
            SweepParam::Ink => c.push(format!("--inks FILE  # with carbon-black = {v}")),
            SweepParam::Tilt => c.push(format!(
                "--sensor-file FILE  # with optics.tilt_deg = [{v}, 0]"
            )),
        }
    }
    c.join(" ")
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
        let (text, spec_json, succeeded) = match &runs.spec {
            StudySpec::Repeatability(_) => {
                let s = repeatability::summarize(runs).map_err(bad)?;
                (s.to_string(), serde_json::to_value(&s.config), s.succeeded)
            }
            StudySpec::Sweep(_) => {
                let s = sweep::summarize(runs).map_err(bad)?;
                curves.extend(s.figures().iter().map(|f| Curve::of(f, false)));
                (s.to_string(), serde_json::to_value(&s.config), n)
            }
            StudySpec::Tolerance(_) => {
                let s = tolerance::summarize(runs).map_err(bad)?;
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
                (s.to_string(), serde_json::to_value(&s.config), s.succeeded)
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
            spec: spec_json.map_err(|e| {
                ViewError::new(format!("cannot render the study's specification: {e}"))
            })?,
        })
    }
}
