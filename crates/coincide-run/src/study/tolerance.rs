//! `study tolerance`: initializations from true starts spread over the start region a
//! person sets by eye, the engine told only the region (not the start): the success rate, every
//! failure with its true start, the contacts with the surface (there must be none), the
//! lowest face height reached, and a map of success over two of the region's dimensions
//! (the report's Figure 12, measured with the physical sensor and quantized joints).

use coincide_arm::Joints;
pub use coincide_engine::{RegionPoint, StartRegion};
use serde::{Deserialize, Serialize};

use super::draws::{run_all, run_rng, Draw, Job, Runner, SimStudy};
use super::{Failure, RunRow, Shard, StudyRuns, StudySpec};
use crate::sensor::SensorReport;
use crate::Error;

/// A dimension of the region, for a grid.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "kebab-case")]
pub enum RegionDim {
    /// The waist's angle from line A (deg).
    Waist,
    /// The face's height above the surface (mm).
    Height,
    /// The hand's distance beyond line B (mm).
    Beyond,
}

impl RegionDim {
    pub fn label(self) -> &'static str {
        match self {
            RegionDim::Waist => "waist angle from line A (deg)",
            RegionDim::Height => "sensor face height (mm)",
            RegionDim::Beyond => "hand beyond line B (mm)",
        }
    }

    fn index(self) -> usize {
        match self {
            RegionDim::Waist => 0,
            RegionDim::Height => 1,
            RegionDim::Beyond => 2,
        }
    }
}

/// How the true starts are spread.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum Spread {
    /// `runs` starts drawn uniformly over the region.
    Uniform { runs: u32 },
    /// An `n × n` grid over two dimensions, the third at its middle.
    Grid { x: RegionDim, y: RegionDim, n: u32 },
}

/// A tolerance study.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ToleranceSpec {
    /// The simulation; its `start_deg` and `spread_deg` are unused (the engine starts
    /// from the region's centre), its `travel_deg` takes up the backlash as elsewhere.
    pub sim: SimStudy,
    /// The region the engine is told the arm starts in.
    pub region: StartRegion,
    /// The region the true starts are drawn from, where it is not `region` (starts just
    /// outside what the engine was told: they must end in success or a clear error,
    /// never a contact).
    #[serde(default)]
    pub true_region: Option<StartRegion>,
    pub spread: Spread,
}

impl ToleranceSpec {
    pub fn total_runs(&self) -> u64 {
        match self.spread {
            Spread::Uniform { runs } => u64::from(runs),
            Spread::Grid { n, .. } => u64::from(n) * u64::from(n),
        }
    }

    pub fn validate(&self) -> Result<(), Error> {
        let s = &self.sim.settings;
        for (option, region) in [
            ("--region", Some(&self.region)),
            ("--true-region", self.true_region.as_ref()),
        ] {
            let Some(region) = region else { continue };
            region.validate()?;
            // A region none of whose poses the arm can take would fail every run.
            if region.joint_box(&s.arm, &s.target).is_none() {
                return Err(Error::out_of_range(
                    option,
                    format!(
                        "waist off line A {:?} deg, face {:?} mm, beyond line B {:?} mm",
                        region.waist_off_line_a_deg, region.face_height_mm, region.beyond_line_b_mm
                    ),
                    format!(
                        "a region holding poses the arm can reach with its forearm within {}° of vertical; none of this one's can",
                        region.forearm_from_vertical_deg
                    ),
                ));
            }
        }
        match self.spread {
            Spread::Uniform { runs } if runs == 0 || runs > super::repeatability::MAX_RUNS => {
                return Err(Error::out_of_range(
                    "--runs",
                    runs,
                    format!("must lie in [1, {}]", super::repeatability::MAX_RUNS),
                ))
            }
            Spread::Grid { n, .. } if !(2..=200).contains(&n) => {
                return Err(Error::out_of_range("--grid", n, "2 to 200 points a side"))
            }
            Spread::Grid { x, y, .. } if x == y => {
                return Err(Error::Conflict(format!(
                    "--grid-x and --grid-y are both {}: name two different dimensions",
                    x.label()
                )))
            }
            _ => {}
        }
        self.sim.validate()
    }

    /// Run `index`'s region point and true start (`None`: no pose of the region there).
    pub fn point(&self, index: u64) -> Option<(RegionPoint, Joints)> {
        let s = &self.sim.settings;
        let region = self.true_region.as_ref().unwrap_or(&self.region);
        match self.spread {
            Spread::Uniform { .. } => region.draw(
                &s.arm,
                &s.target,
                &mut run_rng(self.sim.seed ^ 0x7015_7a2c, index),
            ),
            Spread::Grid { x, y, n } => {
                let r = region.ranges();
                let mut p = r.map(|[lo, hi]| 0.5 * (lo + hi));
                let at = |k: u64, [lo, hi]: [f64; 2]| lo + (hi - lo) * k as f64 / f64::from(n - 1);
                p[x.index()] = at(index % u64::from(n), r[x.index()]);
                p[y.index()] = at(index / u64::from(n), r[y.index()]);
                region.pose(&s.arm, &s.target, p).map(|j| (p, j))
            }
        }
    }

    pub(super) fn run_rows(
        &self,
        shard: Shard,
        verbose: bool,
        notes: &mut dyn std::io::Write,
        progress: &mut dyn FnMut(u64, u64),
    ) -> Result<(Vec<RunRow>, Option<SensorReport>), Error> {
        let sim = &self.sim;
        let (centre, half) = self
            .region
            .joint_box(&sim.settings.arm, &sim.settings.target)
            .ok_or_else(|| {
                Error::Conflict("the start region holds no pose the arm can reach".into())
            })?;
        // The engine knows the region, not the start: it starts from the region's centre,
        // uncertain by its half-widths.
        let mut settings = sim.settings.clone();
        settings.engine.start_uncertainty_deg = half;
        let mut runner = Runner::new(
            sim,
            settings,
            &sim.physical,
            sim.true_physical.as_ref(),
            false,
            verbose,
            notes,
        )?;
        let nominal = sim.start();
        let estimate = Joints::from_deg(centre[0], centre[1], centre[2]);
        let indices = shard.indices(self.total_runs());
        let job = |i| {
            // The travel and the run's seed as in every study; the start from the region.
            let mut draw = Draw::new(sim.seed, i, nominal, 0.0, sim.travel_deg);
            match self.point(i) {
                Some((_, start)) => {
                    draw.start_deg = [
                        start.waist_rad.to_degrees(),
                        start.shoulder_rad.to_degrees(),
                        coincide_arm::wrap_360_deg(start.elbow_rad.to_degrees()),
                    ];
                    Job::Run(draw, Some(estimate))
                }
                None => Job::Row(RunRow {
                    index: i,
                    draw,
                    value: None,
                    lowest_face_mm: None,
                            uncompensated: None,
                            model_only: None,
                    result: super::RunResult::failed(
                        "no pose of the region here (out of reach, or the forearm beyond the region's angle from vertical)",
                    ),
                }),
            }
        };
        let rows = run_all(&mut runner, sim, indices, &job, progress);
        Ok((rows, Some(runner.report)))
    }
}

/// A tolerance study's result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ToleranceSummary {
    pub runs: usize,
    pub succeeded: usize,
    pub failed: usize,
    /// Runs whose sensor face touched the work surface.
    pub contacts: usize,
    /// Runs with no pose of the region at their point (grid corners out of reach, or
    /// the forearm's bound); counted in `failed`.
    pub outside_region: usize,
    /// Runs that never started: the positioning before the run (a person's, not the
    /// procedure's) could not reach the drawn start without touching the surface (only
    /// for starts drawn below the region, `--true-region`); counted in `failed`.
    pub not_started: usize,
    /// The lowest face height any run reached (mm).
    pub min_face_height_mm: Option<f64>,
    pub region: StartRegion,
    /// The estimate the engine started from (the centre of the region's joint box) and
    /// its uncertainty (half-widths), deg.
    pub estimate_deg: [f64; 3],
    pub uncertainty_deg: [f64; 3],
    pub failures: Vec<Failure>,
    /// True final wrist − fixed point (µm), over the runs that finished.
    pub error_um: super::repeatability::XySummary,
    pub wall_time_s: f64,
    pub config: ToleranceSpec,
    pub sensor: Option<SensorReport>,
}

/// Summarizes a tolerance study's runs (whole or merged).
pub fn summarize(runs: &StudyRuns) -> Result<ToleranceSummary, Error> {
    let StudySpec::Tolerance(spec) = &runs.spec else {
        return Err(runs.not_a("tolerance"));
    };
    let s = &spec.sim.settings;
    let joint_box = spec.region.joint_box(&s.arm, &s.target);
    let succeeded = runs.rows.iter().filter(|r| r.error_um().is_some()).count();
    let min_face = runs
        .rows
        .iter()
        .filter_map(|r| r.lowest_face_mm)
        .fold(None, |m: Option<f64>, h| Some(m.map_or(h, |m| m.min(h))));
    Ok(ToleranceSummary {
        runs: runs.rows.len(),
        succeeded,
        failed: runs.rows.len() - succeeded,
        contacts: runs.rows.iter().filter(|r| r.result.contact()).count(),
        outside_region: runs
            .rows
            .iter()
            .filter(|r| r.lowest_face_mm.is_none() && !r.result.is_not_started())
            .count(),
        not_started: runs
            .rows
            .iter()
            .filter(|r| r.result.is_not_started())
            .count(),
        min_face_height_mm: min_face,
        region: spec.region,
        estimate_deg: joint_box.map_or([f64::NAN; 3], |b| b.0),
        uncertainty_deg: joint_box.map_or([f64::NAN; 3], |b| b.1),
        failures: runs.rows.iter().filter_map(Failure::of).collect(),
        error_um: runs.error_summary(),
        wall_time_s: runs.wall_time_s,
        config: spec.clone(),
        sensor: runs.sensor.clone(),
    })
}

impl std::fmt::Display for ToleranceSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let r = &self.region;
        let (n, u) = (self.estimate_deg, self.uncertainty_deg);
        writeln!(
            f,
            "study tolerance: {} runs from true starts over the region (waist {}° to {}° off line A, face {} to {} mm up, hand {} to {} mm beyond line B, forearm within {}° of vertical); the engine told only the region: it starts from the centre of its joint box ({:.2}°, {:.2}°, {:.2}°) uncertain by (±{:.2}°, ±{:.2}°, ±{:.2}°); {} sensor; {:.1} s\n",
            self.runs, r.waist_off_line_a_deg[0], r.waist_off_line_a_deg[1], r.face_height_mm[0],
            r.face_height_mm[1], r.beyond_line_b_mm[0], r.beyond_line_b_mm[1],
            r.forearm_from_vertical_deg, n[0], n[1], n[2], u[0], u[1], u[2],
            self.config.sim.sensor.name(), self.wall_time_s
        )?;
        writeln!(
            f,
            "succeeded    {} of {} ({:.1} %)",
            self.succeeded,
            self.runs,
            100.0 * self.succeeded as f64 / self.runs.max(1) as f64
        )?;
        writeln!(
            f,
            "failed       {} ({} with no pose of the region at their point)",
            self.failed, self.outside_region
        )?;
        if self.not_started > 0 {
            writeln!(
                f,
                "not started  {} (the positioning before the run could not reach the start without touching the surface; not the procedure's)",
                self.not_started
            )?;
        }
        writeln!(
            f,
            "contacts     {} (runs whose sensor face reached the surface)",
            self.contacts
        )?;
        match self.min_face_height_mm {
            Some(h) if h > 0.0 => writeln!(
                f,
                "lowest face  {h:.3} mm above the surface, over every run"
            )?,
            Some(h) => writeln!(
                f,
                "lowest face  {:.3} mm into the surface (a contact: the simulated rig stops there)",
                -h
            )?,
            None => {}
        }
        f.write_str(&super::stats::stats_line(
            "x error",
            self.error_um.x.as_ref(),
            "µm",
        ))?;
        f.write_str(&super::stats::stats_line(
            "y error",
            self.error_um.y.as_ref(),
            "µm",
        ))?;
        for x in self.failures.iter().take(5) {
            writeln!(f, "failed: {x}")?;
        }
        if self.failures.len() > 5 {
            writeln!(
                f,
                "… and {} more failures (see --format json)",
                self.failures.len() - 5
            )?;
        }
        Ok(())
    }
}

/// The map of success and failure over a grid study's two dimensions (`None` for a
/// uniform study): succeeded, failed and contact points as three scatter series.
pub fn success_map(runs: &StudyRuns) -> Option<coincide_plot::Figure> {
    let StudySpec::Tolerance(spec) = &runs.spec else {
        return None;
    };
    let Spread::Grid { x, y, .. } = spec.spread else {
        return None;
    };
    let Spread::Grid { n, .. } = spec.spread else {
        return None;
    };
    let region = spec.true_region.as_ref().unwrap_or(&spec.region);
    let r = region.ranges();
    let at = |k: u64, [lo, hi]: [f64; 2]| lo + (hi - lo) * k as f64 / f64::from(n - 1);
    let mut series: [Vec<(f64, Option<f64>)>; 4] = Default::default();
    for row in &runs.rows {
        let (px, py) = (
            at(row.index % u64::from(n), r[x.index()]),
            at(row.index / u64::from(n), r[y.index()]),
        );
        let k = if row.error_um().is_some() {
            0
        } else if row.result.contact() {
            2
        } else if row.lowest_face_mm.is_none() && !row.result.is_not_started() {
            3
        } else {
            1
        };
        series[k].extend([(px, Some(py)), (px, None)]);
    }
    let [ok, failed, contact, outside] = series;
    Some(coincide_plot::Figure {
        id: "tolerance-map",
        title: format!(
            "Initialization from true starts over the region ({} sensor)",
            spec.sim.sensor.name()
        ),
        x_label: x.label(),
        y_label: y.label(),
        series: vec![
            coincide_plot::Series {
                name: "succeeded".into(),
                points: ok,
            },
            coincide_plot::Series {
                name: "failed".into(),
                points: failed,
            },
            coincide_plot::Series {
                name: "contact".into(),
                points: contact,
            },
            coincide_plot::Series {
                name: "not in the region (forearm beyond its bound)".into(),
                points: outside,
            },
        ],
        reference_lines: vec![],
        caption: String::new(),
    })
}
