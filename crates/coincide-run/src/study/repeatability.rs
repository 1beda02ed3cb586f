//! `study repeatability`: N initializations from random starts, each after a random
//! travel (so that backlash shows): the spread of the final wrist and joint errors.

use coincide_plot::Histogram;
use serde::{Deserialize, Serialize};

use super::draws::{run_all, Draw, Job, Runner, SimStudy};
use super::{Failure, RunRow, Shard, StudyRuns, StudySpec, Summary};
use crate::sensor::SensorReport;
use crate::Error;

/// The most runs a study takes.
pub const MAX_RUNS: u32 = 100_000_000;

/// A repeatability study.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RepeatabilitySpec {
    pub sim: SimStudy,
    /// Initializations to run.
    pub runs: u32,
}

impl RepeatabilitySpec {
    pub fn validate(&self) -> Result<(), Error> {
        if self.runs == 0 || self.runs > MAX_RUNS {
            return Err(Error::out_of_range(
                "--runs",
                self.runs,
                format!("must lie in [1, {MAX_RUNS}]"),
            ));
        }
        self.sim.validate()
    }

    pub(super) fn run_rows(
        &self,
        shard: Shard,
        verbose: bool,
        notes: &mut dyn std::io::Write,
        progress: &mut dyn FnMut(u64, u64),
    ) -> Result<(Vec<RunRow>, Option<SensorReport>), Error> {
        let sim = &self.sim;
        let mut runner = Runner::new(sim, sim.settings.clone(), &sim.physical, verbose, notes)?;
        let indices = shard.indices(u64::from(self.runs));
        let job = |i| {
            let draw = Draw::new(sim.seed, i, sim.start(), sim.spread_deg, sim.travel_deg);
            Job::Run(draw, None)
        };
        let rows = run_all(&mut runner, sim, indices, &job, progress);
        Ok((rows, Some(runner.report)))
    }
}

/// Per-axis summaries of the final wrist error (µm).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct XySummary {
    pub x: Option<Summary>,
    pub y: Option<Summary>,
}

/// Per-joint summaries of the joint error (half-steps).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct JointSummary {
    pub waist: Option<Summary>,
    pub shoulder: Option<Summary>,
    pub elbow: Option<Summary>,
}

/// A repeatability study's result.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RepeatabilitySummary {
    /// Runs in the study, finished or not.
    pub runs: usize,
    pub succeeded: usize,
    pub failed: usize,
    /// Every run that stopped, with its start, travel and seed.
    pub failures: Vec<Failure>,
    /// True final wrist − fixed point (µm), over the runs that finished.
    pub error_um: XySummary,
    /// True joints − fixed-point pose (half-steps).
    pub joint_error_half_steps: JointSummary,
    /// Compute time, all shards together (s).
    pub wall_time_s: f64,
    pub config: RepeatabilitySpec,
    /// The sensor the runs used (the first shard's).
    pub sensor: Option<SensorReport>,
}

/// Summarizes a repeatability study's runs (whole or merged).
pub fn summarize(runs: &StudyRuns) -> Result<RepeatabilitySummary, Error> {
    let StudySpec::Repeatability(spec) = &runs.spec else {
        return Err(runs.not_a("repeatability"));
    };
    let ok: Vec<&RunRow> = runs
        .rows
        .iter()
        .filter(|r| r.error_um().is_some())
        .collect();
    let col =
        |f: &dyn Fn(&RunRow) -> Option<f64>| ok.iter().filter_map(|r| f(r)).collect::<Vec<f64>>();
    let joint = |k: usize| {
        Summary::of(&col(&|r| match r.result {
            super::RunResult::Ok {
                joint_error_half_steps,
                ..
            } => Some(joint_error_half_steps[k] as f64),
            super::RunResult::Failed { .. } => None,
        }))
    };
    Ok(RepeatabilitySummary {
        runs: runs.rows.len(),
        succeeded: ok.len(),
        failed: runs.rows.len() - ok.len(),
        failures: runs.rows.iter().filter_map(Failure::of).collect(),
        error_um: runs.error_summary(),
        joint_error_half_steps: JointSummary {
            waist: joint(0),
            shoulder: joint(1),
            elbow: joint(2),
        },
        wall_time_s: runs.wall_time_s,
        config: spec.clone(),
        sensor: runs.sensor.clone(),
    })
}

impl std::fmt::Display for RepeatabilitySummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let s = self;
        let text = {
            let c = &s.config.sim;
            let mut text = format!(
        "study repeatability: {} runs ({} failed) of `init --rig sim`, {} sensor, backlash {} half-steps, missed steps p = {}, starts within ±{}° of ({}°, {}°, {}°), travel ±{}°, seed {}; {:.1} s\n\nfinal wrist − fixed point:\n",
        s.runs, s.failed, c.sensor.name(), c.backlash_half_steps, c.missed_step_probability,
        c.spread_deg, c.start_deg[0], c.start_deg[1], c.start_deg[2], c.travel_deg, c.seed,
        s.wall_time_s
    );
            text.push_str(&super::stats::stats_line(
                "x (radial)",
                s.error_um.x.as_ref(),
                "µm",
            ));
            text.push_str(&super::stats::stats_line(
                "y (height)",
                s.error_um.y.as_ref(),
                "µm",
            ));
            text.push_str("true joints − fixed-point pose:\n");
            let j = &s.joint_error_half_steps;
            for (k, v) in [
                ("waist", &j.waist),
                ("shoulder", &j.shoulder),
                ("elbow", &j.elbow),
            ] {
                text.push_str(&super::stats::stats_line(k, v.as_ref(), "half-steps"));
            }
            for f in s.failures.iter().take(5) {
                text.push_str(&format!("failed: {f}\n"));
            }
            if s.failures.len() > 5 {
                text.push_str(&format!(
                    "… and {} more failures (see --format json)\n",
                    s.failures.len() - 5
                ));
            }
            text
        };
        f.write_str(&text)
    }
}

/// Histograms of the final wrist error of the runs that finished (none if none did):
/// whole run counts per bin, with the mean and σ.
pub fn histograms(runs: &StudyRuns) -> Vec<Histogram> {
    let e: Vec<[f64; 2]> = runs.rows.iter().filter_map(|r| r.error_um()).collect();
    let n = e.len();
    let col = |k: usize| e.iter().map(|x| x[k]).collect::<Vec<f64>>();
    [
        ("repeatability-x", "x", "x error (µm)"),
        ("repeatability-y", "y", "y error (µm)"),
    ]
    .into_iter()
    .enumerate()
    .filter_map(|(k, (id, axis, label))| {
        Histogram::of(
            id,
            format!("Final wrist error {axis} (true − fixed point), {n} runs"),
            label,
            &col(k),
            20,
        )
    })
    .collect()
}
