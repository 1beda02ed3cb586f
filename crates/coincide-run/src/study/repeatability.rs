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
        let mut runner = Runner::new(
            sim,
            sim.settings.clone(),
            &sim.physical,
            sim.true_physical.as_ref(),
            true,
            verbose,
            notes,
        )?;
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
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RepeatabilitySummary {
    /// Runs in the study, finished or not.
    pub runs: usize,
    pub succeeded: usize,
    pub failed: usize,
    /// Every run that stopped, with its start, travel and seed.
    pub failures: Vec<Failure>,
    /// True final wrist − the reported pose's (µm), over the runs that finished.
    pub error_um: XySummary,
    /// True joints − the reported pose (half-steps).
    pub joint_error_half_steps: JointSummary,
    /// The same draws without edge compensation, where the study compared.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub uncompensated: Option<Side>,
    /// The same draws with the configured sensor's model (`--compensation model`),
    /// where the study's compensation was a file (a calibration).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub model_only: Option<Side>,
    /// Compute time, all shards together (s).
    pub wall_time_s: f64,
    pub config: RepeatabilitySpec,
    /// The sensor the runs used (the first shard's).
    pub sensor: Option<SensorReport>,
}

/// The summaries of one way of running the draws (with or without compensation).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Side {
    pub succeeded: usize,
    pub failed: usize,
    /// True final wrist − the reported pose's (µm).
    pub error_um: XySummary,
    /// True joints − the reported pose (half-steps).
    pub joint_error_half_steps: JointSummary,
}

impl Side {
    /// The summaries over `results`, in order.
    pub fn of<'a>(results: impl Iterator<Item = &'a super::RunResult>) -> Self {
        let results: Vec<&super::RunResult> = results.collect();
        let errors: Vec<[f64; 2]> = results.iter().filter_map(|r| r.error_um()).collect();
        let joints: Vec<[i64; 3]> = results
            .iter()
            .filter_map(|r| r.joint_error_half_steps())
            .collect();
        let col = |k: usize| errors.iter().map(|e| e[k]).collect::<Vec<f64>>();
        let joint = |k: usize| Summary::of(&joints.iter().map(|j| j[k] as f64).collect::<Vec<_>>());
        Self {
            succeeded: errors.len(),
            failed: results.len() - errors.len(),
            error_um: XySummary {
                x: Summary::of(&col(0)),
                y: Summary::of(&col(1)),
            },
            joint_error_half_steps: JointSummary {
                waist: joint(0),
                shoulder: joint(1),
                elbow: joint(2),
            },
        }
    }

    /// Its lines of a summary's text.
    fn text(&self) -> String {
        let mut text = super::stats::stats_line("x (radial)", self.error_um.x.as_ref(), "µm");
        text.push_str(&super::stats::stats_line(
            "y (height)",
            self.error_um.y.as_ref(),
            "µm",
        ));
        text.push_str("true joints − reported pose:\n");
        let j = &self.joint_error_half_steps;
        for (k, v) in [
            ("waist", &j.waist),
            ("shoulder", &j.shoulder),
            ("elbow", &j.elbow),
        ] {
            text.push_str(&super::stats::stats_line(k, v.as_ref(), "half-steps"));
        }
        text
    }
}

/// Summarizes a repeatability study's runs (whole or merged).
pub fn summarize(runs: &StudyRuns) -> Result<RepeatabilitySummary, Error> {
    let StudySpec::Repeatability(spec) = &runs.spec else {
        return Err(runs.not_a("repeatability"));
    };
    let side = Side::of(runs.rows.iter().map(|r| &r.result));
    let compared = runs.rows.iter().all(|r| r.uncompensated.is_some()) && !runs.rows.is_empty();
    let model_compared = runs.rows.iter().all(|r| r.model_only.is_some()) && !runs.rows.is_empty();
    Ok(RepeatabilitySummary {
        runs: runs.rows.len(),
        succeeded: side.succeeded,
        failed: side.failed,
        failures: runs.rows.iter().filter_map(Failure::of).collect(),
        error_um: side.error_um,
        joint_error_half_steps: side.joint_error_half_steps,
        uncompensated: compared
            .then(|| Side::of(runs.rows.iter().filter_map(|r| r.uncompensated.as_ref()))),
        model_only: model_compared
            .then(|| Side::of(runs.rows.iter().filter_map(|r| r.model_only.as_ref()))),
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
        "study repeatability: {} runs ({} failed) of `init --rig sim`, {} sensor, backlash {} half-steps, missed steps p = {}, starts within ±{}° of ({}°, {}°, {}°), travel ±{}°, seed {}; {:.1} s\n\nfinal wrist − reported pose, compensation {}:\n",
        s.runs, s.failed, c.sensor.name(), c.backlash_half_steps, c.missed_step_probability,
        c.spread_deg, c.start_deg[0], c.start_deg[1], c.start_deg[2], c.travel_deg, c.seed,
        s.wall_time_s, c.physical.compensation.name()
    );
            if let Some(t) = &c.true_physical {
                let d = crate::truth_differences(&c.physical, t);
                let note = format!(
                    "\n(the simulated sensor is not the configured one: {}; the engine and its model use the configured one)\n\nfinal wrist",
                    if d.is_empty() { "the true files say what the configuration says".to_string() } else { d.join(", ") }
                );
                text = text.replacen("\n\nfinal wrist", &note, 1);
            }
            let side = Side {
                succeeded: s.succeeded,
                failed: s.failed,
                error_um: s.error_um,
                joint_error_half_steps: s.joint_error_half_steps,
            };
            text.push_str(&side.text());
            if let Some(m) = &s.model_only {
                text.push_str(&format!(
                    "\nthe same draws with compensation model (the configured sensor's model, not the file's calibration; {} failed):\n",
                    m.failed
                ));
                text.push_str(&m.text());
            }
            if let Some(u) = &s.uncompensated {
                text.push_str(&format!(
                    "\nthe same draws without compensation (the report's ideal sensor assumed; {} failed):\n",
                    u.failed
                ));
                text.push_str(&u.text());
                text.push('\n');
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
            format!("Final wrist error {axis} (true − reported), {n} runs"),
            label,
            &col(k),
            20,
        )
    })
    .collect()
}
