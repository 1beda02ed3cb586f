//! `study tolerance`: initializations from true starts spread over the start region a
//! person sets by eye, the engine told only the nominal start: the success rate, every
//! failure with its true start, the contacts with the surface (there must be none), the
//! lowest face height reached, and a map of success over two of the region's dimensions
//! (the report's Figure 12, measured with the physical sensor and quantized joints).

use coincide_arm::{ArmConfig, Joints};
use coincide_target::TargetDescriptor;
use rand::Rng;
use serde::{Deserialize, Serialize};

use super::draws::{run_rng, Draw, Runner, SimStudy};
use super::{Failure, RunRow, Shard, StudyRuns, StudySpec, Summary};
use crate::sensor::SensorReport;
use crate::Error;

/// Where a person puts the hand by eye before the procedure: the sensor face over white
/// paper beyond line B, on the side of line A away from the target body.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StartRegion {
    /// The waist's angle from line A, towards the free side (deg).
    pub waist_off_line_a_deg: [f64; 2],
    /// The sensor face's height above the surface (mm).
    pub face_height_mm: [f64; 2],
    /// The hand's radial distance beyond line B (mm).
    pub beyond_line_b_mm: [f64; 2],
    /// The largest angle of the forearm from vertical (deg).
    pub forearm_from_vertical_deg: f64,
}

impl Default for StartRegion {
    fn default() -> Self {
        Self {
            waist_off_line_a_deg: [2.0, 10.0],
            face_height_mm: [10.0, 50.0],
            beyond_line_b_mm: [5.0, 40.0],
            forearm_from_vertical_deg: 10.0,
        }
    }
}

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

/// A point of the region in its own coordinates: waist off line A (deg), face height
/// (mm), beyond line B (mm).
pub type RegionPoint = [f64; 3];

impl StartRegion {
    fn ranges(&self) -> [[f64; 2]; 3] {
        [
            self.waist_off_line_a_deg,
            self.face_height_mm,
            self.beyond_line_b_mm,
        ]
    }

    /// Checks that every range is finite and ordered, the angles and heights positive.
    pub fn validate(&self) -> Result<(), Error> {
        for (name, [lo, hi]) in [
            "region.waist_off_line_a_deg",
            "region.face_height_mm",
            "region.beyond_line_b_mm",
        ]
        .into_iter()
        .zip(self.ranges())
        {
            if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
                return Err(Error::out_of_range(
                    name,
                    format!("[{lo}, {hi}]"),
                    "a range [low, high] of finite numbers",
                ));
            }
        }
        let f = self.forearm_from_vertical_deg;
        if !(f.is_finite() && (0.0..90.0).contains(&f)) {
            return Err(Error::out_of_range(
                "region.forearm_from_vertical_deg",
                f,
                "an angle in [0, 90) degrees",
            ));
        }
        Ok(())
    }

    /// The pose at region point `p`, or `None` where it lies out of the arm's reach or
    /// its forearm beyond the region's angle from vertical.
    pub fn pose(
        &self,
        arm: &ArmConfig,
        target: &TargetDescriptor,
        p: RegionPoint,
    ) -> Option<Joints> {
        let side = target.line_a.body_side.sign();
        let off = p[0].to_radians();
        let waist = target.line_a.azimuth_deg.to_radians() - side * off;
        let radial = target.line_b.k_mm / off.cos() + p[2];
        let (dx, dy) = (radial, p[1] + arm.l3_mm - arm.h_mm);
        let (l1, l2) = (arm.l1_mm, arm.l2_mm);
        let cos_phi = (dx * dx + dy * dy - l1 * l1 - l2 * l2) / (2.0 * l1 * l2);
        if !(-1.0..=1.0).contains(&cos_phi) {
            return None;
        }
        // The elbow above the wrist, the forearm pointing down (the procedure's pose).
        let phi = -cos_phi.acos();
        let shoulder = dy.atan2(dx) - (l2 * phi.sin()).atan2(l1 + l2 * phi.cos());
        let elbow = shoulder + phi;
        let from_vertical = (coincide_arm::wrap_360_deg(elbow.to_degrees()) - 270.0).abs();
        (from_vertical <= self.forearm_from_vertical_deg)
            .then(|| Joints::new(waist, shoulder, elbow))
    }

    /// The box in joint space around the region's poses: its centre and half-widths
    /// (deg), from an 11 × 11 × 11 grid over the region, widened by 0.25°. The engine of
    /// a tolerance study starts from the centre with this uncertainty.
    pub fn joint_box(
        &self,
        arm: &ArmConfig,
        target: &TargetDescriptor,
    ) -> Option<([f64; 3], [f64; 3])> {
        let r = self.ranges();
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        let at = |k: usize, [a, b]: [f64; 2]| a + (b - a) * k as f64 / 10.0;
        for i in 0..=10 {
            for j in 0..=10 {
                for k in 0..=10 {
                    let p = [at(i, r[0]), at(j, r[1]), at(k, r[2])];
                    if let Some(q) = self.pose(arm, target, p) {
                        let d = [
                            q.waist_rad.to_degrees(),
                            q.shoulder_rad.to_degrees(),
                            coincide_arm::wrap_360_deg(q.elbow_rad.to_degrees()),
                        ];
                        for n in 0..3 {
                            lo[n] = lo[n].min(d[n]);
                            hi[n] = hi[n].max(d[n]);
                        }
                    }
                }
            }
        }
        lo[0].is_finite().then(|| {
            let centre = [0, 1, 2].map(|n| 0.5 * (lo[n] + hi[n]));
            let half = [0, 1, 2].map(|n| 0.5 * (hi[n] - lo[n]) + 0.25);
            (centre, half)
        })
    }

    /// A start drawn uniformly over the region from `seed` alone (an emulator's hidden
    /// start): its region point and pose.
    pub fn draw_seeded(
        &self,
        arm: &ArmConfig,
        target: &TargetDescriptor,
        seed: u64,
    ) -> Option<(RegionPoint, Joints)> {
        self.draw(arm, target, &mut run_rng(seed, 0))
    }

    /// A point drawn uniformly over the region (the forearm's bound by rejection, at
    /// most 1000 draws), from `rng`.
    fn draw(
        &self,
        arm: &ArmConfig,
        target: &TargetDescriptor,
        rng: &mut impl Rng,
    ) -> Option<(RegionPoint, Joints)> {
        let r = self.ranges();
        (0..1000).find_map(|_| {
            let p = r.map(|[lo, hi]| lo + (hi - lo) * rng.random::<f64>());
            self.pose(arm, target, p).map(|j| (p, j))
        })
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
    /// The simulation; its `start_deg` is the nominal start the engine is told, its
    /// `spread_deg` unused.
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
        self.region.validate()?;
        if let Some(r) = &self.true_region {
            r.validate()?;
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
        let mut runner = Runner::new(sim, settings, &sim.physical, verbose, notes)?;
        let nominal = sim.start();
        let estimate = Joints::from_deg(centre[0], centre[1], centre[2]);
        let indices = shard.indices(self.total_runs());
        let n = indices.end - indices.start;
        let mut rows = Vec::with_capacity(n as usize);
        for (k, i) in indices.enumerate() {
            // The travel and the run's seed as in every study; the start from the region.
            let mut draw = Draw::new(sim.seed, i, nominal, 0.0, sim.travel_deg);
            let row = match self.point(i) {
                Some((_, start)) => {
                    draw.start_deg = [
                        start.waist_rad.to_degrees(),
                        start.shoulder_rad.to_degrees(),
                        coincide_arm::wrap_360_deg(start.elbow_rad.to_degrees()),
                    ];
                    runner.run(sim, i, draw, Some(estimate))
                }
                None => RunRow {
                    index: i,
                    draw,
                    value: None,
                    lowest_face_mm: None,
                    result: super::RunResult::failed(
                        "no pose of the region here (out of reach, or the forearm beyond the region's angle from vertical)",
                    ),
                },
            };
            rows.push(row);
            progress(k as u64 + 1, n);
        }
        Ok((rows, Some(runner.report)))
    }
}

/// A tolerance study's result.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ToleranceSummary {
    pub runs: usize,
    pub succeeded: usize,
    pub failed: usize,
    /// Runs whose sensor face touched the work surface.
    pub contacts: usize,
    /// Runs with no pose of the region at their point (grid corners out of reach, or
    /// the forearm's bound); counted in `failed`.
    pub outside_region: usize,
    /// The lowest face height any run reached (mm).
    pub min_face_height_mm: Option<f64>,
    pub region: StartRegion,
    /// The nominal start the engine was told (deg).
    pub nominal_start_deg: [f64; 3],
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
        return Err(Error::Shards(format!(
            "these are runs of a {} study, not of a tolerance study",
            runs.spec.name()
        )));
    };
    let ex: Vec<f64> = runs
        .rows
        .iter()
        .filter_map(|r| r.error_um())
        .map(|e| e[0])
        .collect();
    let ey: Vec<f64> = runs
        .rows
        .iter()
        .filter_map(|r| r.error_um())
        .map(|e| e[1])
        .collect();
    let min_face = runs
        .rows
        .iter()
        .filter_map(|r| r.lowest_face_mm)
        .fold(None, |m: Option<f64>, h| Some(m.map_or(h, |m| m.min(h))));
    Ok(ToleranceSummary {
        runs: runs.rows.len(),
        succeeded: ex.len(),
        failed: runs.rows.len() - ex.len(),
        contacts: runs.rows.iter().filter(|r| r.result.contact()).count(),
        outside_region: runs
            .rows
            .iter()
            .filter(|r| r.lowest_face_mm.is_none())
            .count(),
        min_face_height_mm: min_face,
        region: spec.region,
        nominal_start_deg: spec.sim.start_deg,
        failures: runs.rows.iter().filter_map(Failure::of).collect(),
        error_um: super::repeatability::XySummary {
            x: Summary::of(&ex),
            y: Summary::of(&ey),
        },
        wall_time_s: runs.wall_time_s,
        config: spec.clone(),
        sensor: runs.sensor.clone(),
    })
}

impl std::fmt::Display for ToleranceSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let r = &self.region;
        let n = self.nominal_start_deg;
        writeln!(
            f,
            "study tolerance: {} runs from true starts over the region (waist {}° to {}° off line A, face {} to {} mm up, hand {} to {} mm beyond line B, forearm within {}° of vertical); the engine told only the nominal start ({}°, {}°, {}°); {} sensor; {:.1} s\n",
            self.runs, r.waist_off_line_a_deg[0], r.waist_off_line_a_deg[1], r.face_height_mm[0],
            r.face_height_mm[1], r.beyond_line_b_mm[0], r.beyond_line_b_mm[1],
            r.forearm_from_vertical_deg, n[0], n[1], n[2], self.config.sim.sensor.name(),
            self.wall_time_s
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
        writeln!(
            f,
            "contacts     {} (runs whose sensor face reached the surface)",
            self.contacts
        )?;
        if let Some(h) = self.min_face_height_mm {
            writeln!(
                f,
                "lowest face  {h:.3} mm above the surface, over every run"
            )?;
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
    let mut series: [Vec<(f64, Option<f64>)>; 3] = Default::default();
    for r in &runs.rows {
        let Some((p, _)) = spec.point(r.index) else {
            continue;
        };
        let k = if r.error_um().is_some() {
            0
        } else if r.result.contact() {
            2
        } else {
            1
        };
        series[k].extend([(p[x.index()], Some(p[y.index()])), (p[x.index()], None)]);
    }
    let [ok, failed, contact] = series;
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
        ],
        reference_lines: vec![],
        caption: String::new(),
    })
}
