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
    /// Spelled `background` before 0.1.0; that name is still read.
    #[serde(alias = "background")]
    #[cfg_attr(feature = "clap", value(alias = "background"))]
    Paper,
    /// The ink's reflectance.
    Ink,
    /// The package's tilt about its baseline (deg), thresholds of the untilted sensor.
    Tilt,
    /// The start elbow angle B_1 (deg; 270 = forearm vertical).
    StartElbow,
    /// The simulation only: the true paper's reflectance (the simulated sensor's
    /// threshold set over it at h, as an operator sets it); the engine and its model
    /// keep the configured paper.
    TruePaper,
    /// The simulation only: the true ink's reflectance; the engine and its model keep
    /// the configured ink.
    TrueInk,
    /// The simulation only: the true emitter's exponent m (I ∝ cos^m θ); the engine and
    /// its model keep the configured sensor.
    TrueEmitterExponent,
    /// The simulation only: the true receiver's exponent (acceptance ∝ cos^k θ); the
    /// engine and its model keep the configured sensor.
    TrueReceiverExponent,
    /// The simulation only: the true emitter–receiver separation (mm); the engine and
    /// its model keep the configured sensor.
    TrueSeparation,
    /// The simulation only: the true distance in front of the face where the emitter's
    /// and receiver's axes cross (mm); the engine and its model keep the configured
    /// sensor.
    TrueCrossingDistance,
}

impl SweepParam {
    /// The parameter with its unit, for tables and plots.
    pub fn label(self) -> &'static str {
        match self {
            SweepParam::BackRotation => "elbow back rotation B_r (deg)",
            SweepParam::K => "line B distance K (mm)",
            SweepParam::TriggerHeight => "trigger height h (mm)",
            SweepParam::Paper => "paper reflectance",
            SweepParam::Ink => "ink reflectance",
            SweepParam::Tilt => "sensor tilt about the baseline (deg)",
            SweepParam::StartElbow => "start elbow angle B_1 (deg)",
            SweepParam::TruePaper => "true paper reflectance (simulation only)",
            SweepParam::TrueInk => "true ink reflectance (simulation only)",
            SweepParam::TrueEmitterExponent => "true emitter exponent (simulation only)",
            SweepParam::TrueReceiverExponent => "true receiver exponent (simulation only)",
            SweepParam::TrueSeparation => "true separation (mm, simulation only)",
            SweepParam::TrueCrossingDistance => "true crossing distance (mm, simulation only)",
        }
    }

    /// Whether it changes only the simulation's true sensor or print, nothing the
    /// engine sees.
    pub fn is_truth(self) -> bool {
        matches!(
            self,
            SweepParam::TruePaper
                | SweepParam::TrueInk
                | SweepParam::TrueEmitterExponent
                | SweepParam::TrueReceiverExponent
                | SweepParam::TrueSeparation
                | SweepParam::TrueCrossingDistance
        )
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

/// A value's settings, sensor, true sensor and nominal start.
struct Point {
    settings: Settings,
    physical: PhysicalSpec,
    /// The simulation's true sensor and print, where they are not `physical`.
    truth: Option<PhysicalSpec>,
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
        if self.param.is_truth() && self.sim.sensor == crate::SensorKind::Ideal {
            return Err(Error::Conflict(format!(
                "--param {}: it changes the simulated physical sensor or print, and the ideal sensor has neither; leave out --sensor ideal",
                self.param.label()
            )));
        }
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
        let mut truth = self.sim.true_physical.clone();
        let mut start = self.sim.start();
        // A parameter of the print or the package changes the world: the configured
        // sensor and the true one alike. A true-* parameter changes only the simulated
        // sensor (a copy of the configured one where no true one is given).
        let mut world = |f: &dyn Fn(&mut PhysicalSpec)| {
            f(&mut physical);
            if let Some(t) = truth.as_mut() {
                f(t);
            }
        };
        match self.param {
            SweepParam::BackRotation => settings.engine.back_rotation_elbow_deg = v,
            SweepParam::K => settings.target.line_b.k_mm = v,
            SweepParam::TriggerHeight => settings.engine.trigger_height_mm = v,
            SweepParam::Paper => world(&|p| p.paper_reflectance = Some(v)),
            SweepParam::Ink => world(&|p| p.ink_reflectance = Some(v)),
            SweepParam::Tilt => world(&|p| p.tilt_deg = Some([v, 0.0])),
            SweepParam::StartElbow => start.elbow_rad = v.to_radians(),
            param => {
                let mut t = truth.take().unwrap_or_else(|| self.sim.physical.clone());
                let mut c = t.sensor_config.clone().unwrap_or_default();
                match param {
                    SweepParam::TruePaper => {
                        let mut inks = t.inks.clone().unwrap_or_default();
                        inks.0.insert("paper".into(), v);
                        t.inks = Some(inks);
                        t.paper_reflectance = None;
                    }
                    SweepParam::TrueInk => t.ink_reflectance = Some(v),
                    SweepParam::TrueEmitterExponent => c.emitter.exponent = v,
                    SweepParam::TrueReceiverExponent => c.receiver.exponent = v,
                    SweepParam::TrueSeparation => c.geometry.separation_mm = v,
                    _ => c.geometry.crossing_distance_mm = v,
                }
                if !matches!(param, SweepParam::TruePaper | SweepParam::TrueInk) {
                    t.sensor_config = Some(c);
                }
                truth = Some(t);
            }
        }
        let explicit = |p: &PhysicalSpec| {
            p.sensor_config.as_ref().is_some_and(|c| {
                c.geometry.emitter_position_mm.is_some()
                    || c.geometry.receiver_position_mm.is_some()
                    || c.geometry.emitter_axis.is_some()
                    || c.geometry.receiver_axis.is_some()
            })
        };
        let reflectance = match self.param {
            SweepParam::Paper => coincide_artwork::check_reflectance("paper reflectance", v),
            SweepParam::Ink => coincide_artwork::check_reflectance("ink reflectance", v),
            SweepParam::TruePaper => {
                coincide_artwork::check_reflectance("true paper reflectance", v)
            }
            SweepParam::TrueInk => coincide_artwork::check_reflectance("true ink reflectance", v),
            SweepParam::TrueSeparation | SweepParam::TrueCrossingDistance
                if truth.as_ref().is_some_and(explicit) =>
            {
                Err(coincide_arm::ConfigError::out_of_range(
                    self.param.label(),
                    v,
                    "the true sensor places its emitter and receiver explicitly (geometry.*_position_mm or *_axis), which the separation and crossing distance do not move: sweep a sensor without them",
                ))
            }
            SweepParam::TrueEmitterExponent
            | SweepParam::TrueReceiverExponent
            | SweepParam::TrueSeparation
            | SweepParam::TrueCrossingDistance => truth
                .as_ref()
                .and_then(|t| t.sensor_config.as_ref())
                .map_or(Ok(()), |c| c.validate()),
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
            truth,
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
                    p.truth.as_ref(),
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
                            model_only: None,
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
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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
    /// The same draws with the configured sensor's model (`--compensation model`),
    /// where the sweep's compensation was a file (a calibration).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub model_only: Option<super::repeatability::Side>,
    /// The ideal model's error at this value (the analytic rig), where it finishes.
    pub model_error_um: Option<ModelError>,
}

/// A sweep's result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepSummary {
    /// The parameter with its unit (as [`SweepParam::label`] writes it).
    pub param: String,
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
                model_only: (!rows.is_empty() && rows.iter().all(|r| r.model_only.is_some())).then(
                    || {
                        super::repeatability::Side::of(
                            rows.iter().filter_map(|r| r.model_only.as_ref()),
                        )
                    },
                ),
                model_error_um: spec
                    .point(*v)
                    .ok()
                    .and_then(|p| model_error_um(&p))
                    .map(|[x, y]| ModelError { x, y }),
            }
        })
        .collect();
    Ok(SweepSummary {
        param: spec.param.label().to_owned(),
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
        let model_compared = s.points.iter().any(|p| p.model_only.is_some());
        let text = {
            let c = &s.config;
            let mut text = format!(
        "study sweep of {}: {} runs a value ({} sensor, backlash {}, compensation {}), beside the ideal model (analytic rig){}{}\n",
        s.param, c.runs_per_value, c.sim.sensor.name(), c.sim.backlash_half_steps,
        c.sim.physical.compensation.name(),
        if model_compared { ", the same draws with compensation model (the configured sensor's model)" } else { "" },
        if compared { " and the same draws without compensation" } else { "" },
    );
            if c.param.is_truth() || c.sim.true_physical.is_some() {
                text.push_str(&format!(
                    "(the value changes {}the simulated sensor or print; the engine and its model use the configured sensor{})\n",
                    if c.param.is_truth() { "only " } else { "" },
                    c.sim.true_physical.as_ref().map_or(String::new(), |t| {
                        let d = crate::truth_differences(&c.sim.physical, t);
                        if d.is_empty() { String::new() } else { format!("; the simulation's besides: {}", d.join(", ")) }
                    })
                ));
            }
            text.push_str(&format!(
                "\n{:>12}  {:>5}  {:>6}  {:>22}  {:>22}  {:>12}  {:>12}{}{}\n",
                "value",
                "runs",
                "failed",
                "x error (µm) mean ± sd",
                "y error (µm) mean ± sd",
                "model x (µm)",
                "model y (µm)",
                if model_compared {
                    format!("  {:>22}  {:>22}", "x model-only (µm)", "y model-only (µm)")
                } else {
                    String::new()
                },
                if compared {
                    format!("  {:>22}  {:>22}", "x without (µm)", "y without (µm)")
                } else {
                    String::new()
                }
            ));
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
                let side = |v: &Option<super::repeatability::Side>, shown: bool| match v {
                    Some(u) => format!("  {:>22}  {:>22}", ms(&u.error_um.x), ms(&u.error_um.y)),
                    None if shown => format!("  {:>22}  {:>22}", "—", "—"),
                    None => String::new(),
                };
                let model_only = side(&p.model_only, model_compared);
                let without = side(&p.uncompensated, compared);
                text.push_str(&format!(
                    "{:>12}  {:>5}  {:>6}  {:>22}  {:>22}  {:>12}  {:>12}{model_only}{without}\n",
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
        let model_compared = s.points.iter().any(|p| p.model_only.is_some());
        let figure = |id, axis: usize| {
            let pick = |v: &Option<Summary>| v.map(|v| v.mean);
            let name = ["x", "y"][axis];
            Figure {
                id,
                title: format!("Final wrist error {name} vs {}", s.param),
                x_label: s.config.param.label(),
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
                    model_compared.then(|| Series {
                        name: "the same draws with compensation model, mean".into(),
                        points: s
                            .points
                            .iter()
                            .map(|p| {
                                let u = p.model_only.as_ref();
                                (
                                    p.value,
                                    u.and_then(|u| pick([&u.error_um.x, &u.error_um.y][axis])),
                                )
                            })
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
