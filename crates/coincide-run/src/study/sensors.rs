//! `coincide study sensors`: sensors side by side. For each, the procedure it allows
//! (trigger height, the trigger-height range over paper 0.75–0.95, the detection window,
//! the start region), the line A and line B switch offsets of the compensation model,
//! and a tolerance study over its own start region (success, contacts, the lowest face,
//! the final wrist error with compensation); one figure of the sensors' curves over
//! their datasheet points, one of their accuracy.

use coincide_engine::StartRegion;
use coincide_plot::{Figure, Series};
use coincide_sensor::{uniform_card_flux_w, CurveQuadrature, DistanceCurve, SensorConfig};
use serde::{Deserialize, Serialize};

use super::draws::SimStudy;
use crate::procedure::{SensorProcedure, PAPER_RANGE};
use crate::Error;

/// One sensor's row.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SensorRow {
    pub name: String,
    /// The face height of the curve's peak over uniform paper (mm).
    pub peak_mm: f64,
    /// Trigger heights it can be calibrated to (mm).
    pub fires_mm: [f64; 2],
    /// The trigger height used (mm).
    pub trigger_height_mm: f64,
    /// Where it fires over paper of reflectance 0.75 and 0.95, calibrated over the
    /// standard paper at the trigger height (mm).
    pub trigger_over_paper_mm: [Option<f64>; 2],
    /// The detection window over the standard paper (mm).
    pub window_mm: Option<[f64; 2]>,
    /// W's distance short of line A and outside line B at the release, at the trigger
    /// height (mm): the compensation model's offsets.
    pub line_a_mm: f64,
    pub line_b_mm: f64,
    pub region: StartRegion,
    pub runs: usize,
    pub succeeded: usize,
    pub contacts: usize,
    pub lowest_face_mm: Option<f64>,
    /// Mean and standard deviation of the final wrist error, x and y (µm).
    pub mean_um: [f64; 2],
    pub std_um: [f64; 2],
    /// The worst relative error of the sensor's curve against its datasheet out to the
    /// 20 % point, from 0.5 mm or the peak (%), where a curve is known.
    pub datasheet_worst_pct: Option<f64>,
    #[serde(skip)]
    pub curve: Option<DistanceCurve>,
    #[serde(skip)]
    pub config: SensorConfig,
}

/// The study.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SensorsStudy {
    pub rows: Vec<SensorRow>,
    pub wall_time_s: f64,
}

/// The face height at which a sensor calibrated at `h` over `standard` fires over
/// `rho` coming down (bisection on the falling side of the curve), if it does.
fn fires_over(config: &SensorConfig, p: &SensorProcedure, h: f64, rho: f64) -> Option<f64> {
    let q = CurveQuadrature::default();
    let on = p.standard_reflectance * uniform_card_flux_w(config, h, 1.0, &q);
    let g = |x: f64| rho * uniform_card_flux_w(config, x, 1.0, &q) - on;
    let (mut a, mut b) = (p.peak_mm, 60.0);
    if g(a) < 0.0 {
        return None;
    }
    if g(b) >= 0.0 {
        return Some(b);
    }
    for _ in 0..60 {
        let m = 0.5 * (a + b);
        if g(m) >= 0.0 {
            a = m;
        } else {
            b = m;
        }
    }
    Some(0.5 * (a + b))
}

/// The worst relative error (%) of `config`'s curve against `curve` (the best scale for
/// a relative curve), from min(0.5 mm, the peak) out to the 20 % point.
pub fn datasheet_worst_pct(config: &SensorConfig, curve: &DistanceCurve, card: f64) -> Option<f64> {
    let q = CurveQuadrature::default();
    let m: Vec<f64> = curve
        .points
        .iter()
        .map(|p| uniform_card_flux_w(config, p.distance_mm, card, &q))
        .collect();
    let (num, den) = m
        .iter()
        .zip(&curve.points)
        .fold((0.0, 0.0), |(a, b), (m, p)| {
            let w = 1.0 / p.current.max(0.1 * curve.peak().1);
            (a + w * w * m * p.current, b + w * w * m * m)
        });
    let scale = match curve.unit {
        coincide_sensor::CurveUnit::Milliamps => 1e3 * config.electronics.responsivity_a_per_w,
        coincide_sensor::CurveUnit::Relative => num / den,
    };
    let (peak_d, top) = curve.peak();
    let last = curve.points.iter().rposition(|p| p.current >= 0.2 * top)?;
    let from = 0.5f64.min(peak_d);
    curve.points[..=last]
        .iter()
        .zip(&m)
        .filter(|(p, _)| p.distance_mm >= from - 1e-9)
        .map(|(p, m)| 100.0 * (scale * m - p.current) / p.current)
        .max_by(|a, b| a.abs().total_cmp(&b.abs()))
}

impl SensorRow {
    /// The row of one sensor: `sim` is the tolerance study's simulation (its settings
    /// already following the sensor), `summary` its outcome.
    pub fn new(
        name: String,
        sim: &SimStudy,
        summary: &super::tolerance::ToleranceSummary,
        curve: Option<DistanceCurve>,
        notes: &mut dyn std::io::Write,
    ) -> Result<Self, Error> {
        let config = sim.physical.sensor_config.clone().unwrap_or_default();
        let inks = sim.physical.inks.clone().unwrap_or_default();
        let standard = inks.get("paper")?;
        let ink = inks.get(&sim.physical.ink)?;
        let p = SensorProcedure::derive(&config, standard, ink)?;
        let s = &sim.settings;
        let h = s.engine.trigger_height_mm;
        let mut built = crate::physical_sensor(&sim.physical, s, &s.target, false, notes)?;
        let model = crate::compensation::model_edge_model(&mut built.sensor, s, &s.target)?;
        let window = match &summary.sensor {
            Some(crate::SensorReport::Physical(r)) => Some(r.window_mm),
            _ => None,
        };
        let e = &summary.error_um;
        let (mx, sx) = e.x.map_or((f64::NAN, f64::NAN), |v| (v.mean, v.std));
        let (my, sy) = e.y.map_or((f64::NAN, f64::NAN), |v| (v.mean, v.std));
        Ok(Self {
            name,
            peak_mm: p.peak_mm,
            fires_mm: p.fires_mm,
            trigger_height_mm: h,
            trigger_over_paper_mm: [
                fires_over(&config, &p, h, PAPER_RANGE[0]),
                fires_over(&config, &p, h, PAPER_RANGE[1]),
            ],
            window_mm: window,
            line_a_mm: model.line_a_at(h),
            line_b_mm: model.line_b_at(h),
            region: summary.config.region,
            runs: summary.runs,
            succeeded: summary.succeeded,
            contacts: summary.contacts,
            lowest_face_mm: summary.min_face_height_mm,
            mean_um: [mx, my],
            std_um: [sx, sy],
            datasheet_worst_pct: curve
                .as_ref()
                .and_then(|c| datasheet_worst_pct(&config, c, 0.9)),
            curve,
            config,
        })
    }
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or("—".into(), |v| format!("{v:.digits$}"))
}

impl std::fmt::Display for SensorsStudy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "study sensors: {} sensors, each over its own start region ({:.1} s)\n",
            self.rows.len(),
            self.wall_time_s
        )?;
        writeln!(
            f,
            "| sensor | datasheet fit | peak | can fire | h | h over paper 0.75–0.95 | window | line A, line B offsets | start: face, forearm | succeeded | contacts | lowest face | mean error x, y | σ x, y |"
        )?;
        writeln!(
            f,
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
        )?;
        for r in &self.rows {
            writeln!(
                f,
                "| {} | {} | {:.2} mm | {:.2}–{:.2} mm | {} mm | {}–{} mm | {} | {:.2}, {:.2} mm | {}–{:.1} mm, {:.1}° | {} of {} | {} | {} mm | {:+.1}, {:+.1} µm | {:.1}, {:.1} µm |",
                r.name,
                r.datasheet_worst_pct.map_or("—".into(), |v| format!("worst {v:+.1} %")),
                r.peak_mm,
                r.fires_mm[0],
                r.fires_mm[1],
                r.trigger_height_mm,
                opt(r.trigger_over_paper_mm[0], 2),
                opt(r.trigger_over_paper_mm[1], 2),
                r.window_mm.map_or("—".into(), |w| format!("{:.2}–{:.2} mm", w[0], w[1])),
                r.line_a_mm,
                r.line_b_mm,
                r.region.face_height_mm[0],
                r.region.face_height_mm[1],
                r.region.forearm_from_vertical_deg,
                r.succeeded,
                r.runs,
                r.contacts,
                opt(r.lowest_face_mm, 2),
                r.mean_um[0],
                r.mean_um[1],
                r.std_um[0],
                r.std_um[1],
            )?;
        }
        Ok(())
    }
}

impl SensorsStudy {
    pub fn to_csv(&self) -> String {
        let mut s = String::from("sensor,datasheet_worst_pct,peak_mm,fires_from_mm,fires_to_mm,trigger_height_mm,trigger_over_0_75_mm,trigger_over_0_95_mm,window_from_mm,window_to_mm,line_a_mm,line_b_mm,start_face_from_mm,start_face_to_mm,start_forearm_deg,runs,succeeded,contacts,lowest_face_mm,mean_x_um,mean_y_um,std_x_um,std_y_um\n");
        let o = |v: Option<f64>| v.map_or(String::new(), |v| v.to_string());
        for r in &self.rows {
            s += &format!(
                "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
                r.name,
                o(r.datasheet_worst_pct),
                r.peak_mm,
                r.fires_mm[0],
                r.fires_mm[1],
                r.trigger_height_mm,
                o(r.trigger_over_paper_mm[0]),
                o(r.trigger_over_paper_mm[1]),
                o(r.window_mm.map(|w| w[0])),
                o(r.window_mm.map(|w| w[1])),
                r.line_a_mm,
                r.line_b_mm,
                r.region.face_height_mm[0],
                r.region.face_height_mm[1],
                r.region.forearm_from_vertical_deg,
                r.runs,
                r.succeeded,
                r.contacts,
                o(r.lowest_face_mm),
                r.mean_um[0],
                r.mean_um[1],
                r.std_um[0],
                r.std_um[1]
            );
        }
        s
    }

    /// The sensors' curves (each relative to its own peak) over their datasheet points,
    /// and their accuracy.
    pub fn figures(&self) -> Vec<Figure> {
        let q = CurveQuadrature::default();
        let mut curves = Vec::new();
        for r in &self.rows {
            let hs: Vec<f64> = (0..=200).map(|i| 0.1 * f64::from(i)).collect();
            let g: Vec<f64> = hs
                .iter()
                .map(|&h| uniform_card_flux_w(&r.config, h, 0.9, &q))
                .collect();
            let top = g.iter().copied().fold(0.0, f64::max).max(f64::MIN_POSITIVE);
            curves.push(Series {
                name: format!("{} (model)", r.name),
                points: hs
                    .iter()
                    .zip(&g)
                    .map(|(h, v)| (*h, Some(v / top)))
                    .collect(),
            });
            if let Some(c) = &r.curve {
                let (_, peak) = c.peak();
                // Datasheet points as markers: each alone between gaps.
                let mut pts = Vec::new();
                for p in &c.points {
                    pts.push((p.distance_mm, Some(p.current / peak)));
                    pts.push((p.distance_mm, None));
                }
                curves.push(Series {
                    name: format!("{} (datasheet)", r.name),
                    points: pts,
                });
            }
        }
        let accuracy = vec![
            Series {
                name: "|mean error| (µm)".into(),
                points: self
                    .rows
                    .iter()
                    .enumerate()
                    .flat_map(|(i, r)| {
                        [
                            (i as f64, Some(r.mean_um[0].hypot(r.mean_um[1]))),
                            (i as f64, None),
                        ]
                    })
                    .collect(),
            },
            Series {
                name: "σ x (µm)".into(),
                points: self
                    .rows
                    .iter()
                    .enumerate()
                    .flat_map(|(i, r)| [(i as f64, Some(r.std_um[0])), (i as f64, None)])
                    .collect(),
            },
            Series {
                name: "σ y (µm)".into(),
                points: self
                    .rows
                    .iter()
                    .enumerate()
                    .flat_map(|(i, r)| [(i as f64, Some(r.std_um[1])), (i as f64, None)])
                    .collect(),
            },
        ];
        let names: Vec<String> = self
            .rows
            .iter()
            .enumerate()
            .map(|(i, r)| format!("{i} = {}", r.name))
            .collect();
        vec![
            Figure {
                id: "sensors-curves",
                title: "Distance curves over a 90 % card: model and datasheet".into(),
                x_label: "distance from the front face to the card (mm)",
                y_label: "current / its peak",
                series: curves,
                reference_lines: Vec::new(),
                caption: "Each sensor's model curve (its preset's fit; the quadrature of `sensor fit`) relative to its own peak, and the datasheet points it was fitted to.".into(),
            },
            Figure {
                id: "sensors-accuracy",
                title: "Final wrist error with compensation over each sensor's start region".into(),
                x_label: "sensor",
                y_label: "µm",
                series: accuracy,
                reference_lines: vec![("50 µm".into(), 50.0)],
                caption: format!("The tolerance study of each sensor: the magnitude of the mean final wrist error and its σ in x and y. Sensors: {}.", names.join(", ")),
            },
        ]
    }
}
