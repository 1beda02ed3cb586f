//! `study sweep`: the final wrist error vs one parameter, a few simulated runs per
//! value, beside the ideal model's (the analytic rig): the report's Figures 7 to 10
//! redone with a physical sensor and quantized actuators.

use coincide_engine::{run as run_engine, AnalyticRig, Engine, IdealSensor};
use coincide_plot::{Figure, Series};
use serde::{Deserialize, Serialize};

use super::draws::{run_all, Draw, Job, Runner, SimStudy};
use super::{Failure, RunResult, RunRow, Shard, StudyRuns, StudySpec, Summary};
use crate::sensor::{PhysicalSpec, SensorReport};
use crate::{Error, Settings};

/// What a sweep varies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "kebab-case")]
pub enum SweepParam {
    /// Step 3's elbow back rotation B_r (deg).
    BackRotation,
    /// Line B's distance from the waist axis, K (mm); the artwork is redrawn.
    K,
    /// The trigger height h (mm); the sensor is recalibrated to it.
    TriggerHeight,
    /// The paper's reflectance (the sensor stays calibrated on the standard white).
    Background,
    /// The ink's reflectance.
    Ink,
    /// The package's tilt about its baseline (deg), thresholds of the untilted sensor.
    Tilt,
    /// The start elbow angle B_1 (deg; 270 = forearm vertical).
    StartElbow,
}

impl SweepParam {
    /// The parameter with its unit, for tables and plots.
    pub fn label(self) -> &'static str {
        match self {
            SweepParam::BackRotation => "elbow back rotation B_r (deg)",
            SweepParam::K => "line B distance K (mm)",
            SweepParam::TriggerHeight => "trigger height h (mm)",
            SweepParam::Background => "paper reflectance",
            SweepParam::Ink => "ink reflectance",
            SweepParam::Tilt => "sensor tilt about the baseline (deg)",
            SweepParam::StartElbow => "start elbow angle B_1 (deg)",
        }
    }
}

/// A sweep.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepSpec {
    pub sim: SimStudy,
    pub param: SweepParam,
    /// The values, in the parameter's unit.
    pub values: Vec<f64>,
    /// Simulated runs per value.
    pub runs_per_value: u32,
}

/// A value's settings, sensor and nominal start.
struct Point {
    settings: Settings,
    physical: PhysicalSpec,
    start: coincide_arm::Joints,
}

impl SweepSpec {
    pub fn validate(&self) -> Result<(), Error> {
        if self.values.is_empty() || self.values.len() > 200 {
            return Err(Error::out_of_range(
                "--values",
                format!("{} values", self.values.len()),
                "a sweep takes 1 to 200 values",
            ));
        }
        if self.runs_per_value == 0 || self.runs_per_value > 10_000 {
            return Err(Error::out_of_range(
                "--runs",
                self.runs_per_value,
                "must lie in [1, 10000]",
            ));
        }
        self.sim.validate()?;
        // A sweep whose every value is refused would "succeed" with nothing measured.
        let refused: Vec<String> = self
            .values
            .iter()
            .filter_map(|v| self.point(*v).err())
            .collect();
        if refused.len() == self.values.len() {
            let shown: Vec<&str> = refused.iter().take(3).map(String::as_str).collect();
            return Err(Error::out_of_range(
                "--values",
                format!("{} values", self.values.len()),
                format!(
                    "no value of the sweep is valid ({}{})",
                    shown.join("; "),
                    if refused.len() > 3 { "; …" } else { "" }
                ),
            ));
        }
        Ok(())
    }

    /// The settings, sensor and start at value `v`, checked.
    fn point(&self, v: f64) -> Result<Point, String> {
        let mut settings = self.sim.settings.clone();
        let mut physical = self.sim.physical.clone();
        let mut start = self.sim.start();
        match self.param {
            SweepParam::BackRotation => settings.engine.back_rotation_elbow_deg = v,
            SweepParam::K => settings.target.line_b.k_mm = v,
            SweepParam::TriggerHeight => settings.engine.trigger_height_mm = v,
            SweepParam::Background => physical.paper_reflectance = Some(v),
            SweepParam::Ink => physical.ink_reflectance = Some(v),
            SweepParam::Tilt => physical.tilt_deg = Some([v, 0.0]),
            SweepParam::StartElbow => start.elbow_rad = v.to_radians(),
        }
        let reflectance = match self.param {
            SweepParam::Background => coincide_artwork::check_reflectance("paper reflectance", v),
            SweepParam::Ink => coincide_artwork::check_reflectance("ink reflectance", v),
            _ if !v.is_finite() => Err(coincide_arm::ConfigError::out_of_range(
                self.param.label(),
                v,
                "must be a finite number",
            )),
            _ => Ok(()),
        };
        reflectance
            .map_err(|e| e.to_string())
            .and_then(|_| settings.engine.validate().map_err(|e| e.to_string()))
            .and_then(|_| settings.target.validate().map_err(|e| e.to_string()))
            .map_err(|e| format!("{} = {v}: {e}", self.param.label()))?;
        Ok(Point {
            settings,
            physical,
            start,
        })
    }

    pub(super) fn run_rows(
        &self,
        shard: Shard,
        verbose: bool,
        notes: &mut dyn std::io::Write,
        progress: &mut dyn FnMut(u64, u64),
    ) -> Result<(Vec<RunRow>, Option<SensorReport>), Error> {
        let per = u64::from(self.runs_per_value);
        let indices = shard.indices(self.values.len() as u64 * per);
        let n = indices.end - indices.start;
        let mut rows: Vec<RunRow> = Vec::with_capacity(n as usize);
        let mut sensor = None;
        let draw = |r: u64, start| {
            Draw::new(
                self.sim.seed,
                r,
                start,
                self.sim.spread_deg,
                self.sim.travel_deg,
            )
        };
        // Value by value: one runner each, its runs on all cores.
        let mut g = indices.start;
        while g < indices.end {
            let vi = g / per;
            let end = ((vi + 1) * per).min(indices.end);
            let v = self.values[vi as usize];
            let first = g == indices.start;
            let built = self.point(v).and_then(|p| {
                Runner::new(
                    &self.sim,
                    p.settings,
                    &p.physical,
                    true,
                    verbose && first,
                    notes,
                )
                .map(|runner| (runner, p.start))
                .map_err(|e| format!("{} = {v}: {e}", self.param.label()))
            });
            let done = rows.len() as u64;
            let mut part = match built {
                Ok((mut runner, start)) => {
                    if sensor.is_none() {
                        sensor = Some(runner.report.clone());
                    }
                    let job = |g: u64| Job::Run(draw(g % per, start), None);
                    run_all(&mut runner, &self.sim, g..end, &job, &mut |k, _| {
                        progress(done + k, n)
                    })
                }
                Err(why) => (g..end)
                    .map(|i| {
                        progress(done + i - g + 1, n);
                        RunRow {
                            index: i,
                            draw: draw(i % per, self.sim.start()),
                            value: None,
                            lowest_face_mm: None,
                            uncompensated: None,
                            result: RunResult::failed(&why),
                        }
                    })
                    .collect(),
            };
            for row in &mut part {
                row.value = Some(v);
            }
            rows.extend(part);
            g = end;
        }
        Ok((rows, sensor))
    }
}

/// The analytic rig's final wrist error (µm) at a value: the ideal model's answer.
fn model_error_um(p: &Point) -> Option<[f64; 2]> {
    let s = &p.settings;
    let mut rig = AnalyticRig::new(
        s.arm.clone(),
        s.target.clone(),
        IdealSensor::new(s.engine.trigger_height_mm),
        p.start,
    );
    // The report's model: its ideal sensor needs no compensation.
    let engine_config = coincide_engine::EngineConfig {
        edge_model: coincide_engine::EdgeModel::none(),
        ..s.engine.clone()
    };
    let mut engine = Engine::new(s.arm.clone(), &s.target, engine_config, p.start).ok()?;
    let o = run_engine(&mut engine, &mut rig, |_| {}).ok()?;
    let w = s.arm.wrist(&rig.truth_pose());
    Some([
        1000.0 * (w.radial_mm - o.wrist.radial_mm),
        1000.0 * (w.height_mm - o.wrist.height_mm),
    ])
}

/// A point of the model's curve (µm).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ModelError {
    pub x: f64,
    pub y: f64,
}

/// One value of a sweep.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SweepPoint {
    pub value: f64,
    /// Runs at this value that finished, and that stopped.
    pub runs: usize,
    pub failed: usize,
    pub failures: Vec<Failure>,
    pub error_um: super::repeatability::XySummary,
    /// The same draws without edge compensation, where the sweep compared.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub uncompensated: Option<super::repeatability::Side>,
    /// The ideal model's error at this value (the analytic rig), where it finishes.
    pub model_error_um: Option<ModelError>,
}

/// A sweep's result.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SweepSummary {
    /// The parameter with its unit.
    pub param: &'static str,
    pub points: Vec<SweepPoint>,
    pub wall_time_s: f64,
    pub config: SweepSpec,
    pub sensor: Option<SensorReport>,
}

/// Summarizes a sweep's runs (whole or merged).
pub fn summarize(runs: &StudyRuns) -> Result<SweepSummary, Error> {
    let StudySpec::Sweep(spec) = &runs.spec else {
        return Err(runs.not_a("sweep"));
    };
    let per = spec.runs_per_value as usize;
    let points = spec
        .values
        .iter()
        .enumerate()
        .map(|(vi, v)| {
            let rows = runs.rows.get(vi * per..(vi + 1) * per).unwrap_or_default();
            let side = super::repeatability::Side::of(rows.iter().map(|r| &r.result));
            SweepPoint {
                value: *v,
                runs: side.succeeded,
                failed: side.failed,
                failures: rows.iter().filter_map(Failure::of).collect(),
                error_um: side.error_um,
                uncompensated: (!rows.is_empty() && rows.iter().all(|r| r.uncompensated.is_some()))
                    .then(|| {
                        super::repeatability::Side::of(
                            rows.iter().filter_map(|r| r.uncompensated.as_ref()),
                        )
                    }),
                model_error_um: spec
                    .point(*v)
                    .ok()
                    .and_then(|p| model_error_um(&p))
                    .map(|[x, y]| ModelError { x, y }),
            }
        })
        .collect();
    Ok(SweepSummary {
        param: spec.param.label(),
        points,
        wall_time_s: runs.wall_time_s,
        config: spec.clone(),
        sensor: runs.sensor.clone(),
    })
}

impl std::fmt::Display for SweepSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let s = self;
        let compared = s.points.iter().any(|p| p.uncompensated.is_some());
        let text = {
            let c = &s.config;
            let mut text = format!(
        "study sweep of {}: {} runs a value ({} sensor, backlash {}, compensation {}), beside the ideal model (analytic rig){}\n\n{:>12}  {:>5}  {:>6}  {:>22}  {:>22}  {:>12}  {:>12}{}\n",
        s.param, c.runs_per_value, c.sim.sensor.name(), c.sim.backlash_half_steps,
        c.sim.physical.compensation.name(),
        if compared { " and the same draws without compensation" } else { "" },
        "value", "runs", "failed", "x error (µm) mean ± sd", "y error (µm) mean ± sd", "model x (µm)", "model y (µm)",
        if compared { format!("  {:>22}  {:>22}", "x without (µm)", "y without (µm)") } else { String::new() }
    );
            for p in &s.points {
                let ms = |v: &Option<Summary>| {
                    v.map_or("—".into(), |v| {
                        format!("{:+10.1} ± {:<9.1}", v.mean, v.std)
                    })
                };
                let model = |f: fn(&ModelError) -> f64| {
                    p.model_error_um
                        .as_ref()
                        .map_or("—".into(), |m| format!("{:+.4}", f(m)))
                };
                let without = p.uncompensated.as_ref().map_or(String::new(), |u| {
                    format!("  {:>22}  {:>22}", ms(&u.error_um.x), ms(&u.error_um.y))
                });
                text.push_str(&format!(
                    "{:>12}  {:>5}  {:>6}  {:>22}  {:>22}  {:>12}  {:>12}{without}\n",
                    p.value,
                    p.runs,
                    p.failed,
                    ms(&p.error_um.x),
                    ms(&p.error_um.y),
                    model(|m| m.x),
                    model(|m| m.y)
                ));
                if let Some(f) = p.failures.first() {
                    text.push_str(&format!("{:>12}  first failure: {f}\n", ""));
                }
            }
            text
        };
        f.write_str(&text)
    }
}

impl SweepSummary {
    /// The mean final wrist error (x and y) vs the parameter, beside the ideal model's.
    pub fn figures(&self) -> Vec<Figure> {
        let s = self;
        let sensor = s.config.sim.sensor.name();
        let compared = s.points.iter().any(|p| p.uncompensated.is_some());
        let figure = |id, axis: usize| {
            let pick = |v: &Option<Summary>| v.map(|v| v.mean);
            let name = ["x", "y"][axis];
            Figure {
                id,
                title: format!("Final wrist error {name} vs {}", s.param),
                x_label: s.param,
                y_label: "wrist error (µm)",
                series: [
                    Some(Series {
                        name: format!(
                            "simulated ({sensor} sensor, half-steps, compensation {}), mean",
                            s.config.sim.physical.compensation.name()
                        ),
                        points: s
                            .points
                            .iter()
                            .map(|p| (p.value, pick([&p.error_um.x, &p.error_um.y][axis])))
                            .collect(),
                    }),
                    compared.then(|| Series {
                        name: "the same draws without compensation, mean".into(),
                        points: s
                            .points
                            .iter()
                            .map(|p| {
                                let u = p.uncompensated.as_ref();
                                (
                                    p.value,
                                    u.and_then(|u| pick([&u.error_um.x, &u.error_um.y][axis])),
                                )
                            })
                            .collect(),
                    }),
                    Some(Series {
                        name: "ideal model (analytic rig)".into(),
                        points: s
                            .points
                            .iter()
                            .map(|p| (p.value, p.model_error_um.map(|m| [m.x, m.y][axis])))
                            .collect(),
                    }),
                ]
                .into_iter()
                .flatten()
                .collect(),
                reference_lines: vec![],
                caption: String::new(),
            }
        };
        vec![figure("sweep-x", 0), figure("sweep-y", 1)]
    }
}
