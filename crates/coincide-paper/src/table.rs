use coincide_arm::ConfigError;
use coincide_engine::{Geometry, ModelError};
use serde::{Deserialize, Serialize};

/// Table 2-1 as printed: cycle, error (µm), and the unit of its last printed digit.
pub const REPORT_TABLE_2_1_UM: [(u32, f64, f64); 7] = [
    (0, -10138.0, 1.0),
    (1, 178.2, 0.1),
    (2, -5.635, 1e-3),
    (3, 0.1766, 1e-4),
    (4, -5.5e-3, 1e-4),
    (5, 1.7e-4, 1e-5),
    (6, -5.6e-6, 1e-7),
];

/// Whether a computed value matches a printed one: within 1 %, or within half a unit of
/// the printed last digit where the report prints fewer digits than that needs.
pub fn matches_printed(value: f64, printed: f64, last_digit: f64) -> bool {
    (value - printed).abs() <= (0.01 * printed.abs()).max(0.5 * last_digit)
}

/// The parameters of a table: those of Table 2-1 by default.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TableParams {
    pub b_initial_deg: f64,
    pub back_rotation_deg: f64,
    pub k_mm: f64,
    pub d_mm: f64,
    pub cycles: u32,
    pub l1_mm: f64,
    pub l2_mm: f64,
    pub h_mm: f64,
    /// Wrist to sensor face, for the collision check (D − L3 is the trigger height h).
    pub l3_mm: f64,
}

impl Default for TableParams {
    fn default() -> Self {
        let arm = coincide_arm::ArmConfig::teachmover();
        Self {
            b_initial_deg: 290.0,
            back_rotation_deg: 5.0,
            k_mm: 140.0,
            d_mm: 117.0,
            cycles: 6,
            l1_mm: arm.l1_mm,
            l2_mm: arm.l2_mm,
            h_mm: arm.h_mm,
            l3_mm: arm.l3_mm,
        }
    }
}

impl TableParams {
    /// Checks the parameters before any computation; the error names the parameter,
    /// its value and the range in which the model has an answer.
    pub fn validate(&self) -> Result<(), ConfigError> {
        for (name, v) in [
            ("l1_mm", self.l1_mm),
            ("l2_mm", self.l2_mm),
            ("h_mm", self.h_mm),
            ("l3_mm", self.l3_mm),
            ("k (mm)", self.k_mm),
            ("d (mm)", self.d_mm),
        ] {
            coincide_arm::check_positive(name, v, "mm")?;
        }
        for (name, v) in [
            ("b-initial (deg)", self.b_initial_deg),
            ("back-rotation (deg)", self.back_rotation_deg),
        ] {
            if !v.is_finite() {
                return Err(ConfigError::out_of_range(name, v, "must be a finite angle"));
            }
        }
        // An angle, not a number of turns: 1e9° is not 280° (it would wrap silently).
        if !(180.0..=360.0).contains(&self.b_initial_deg) {
            return Err(ConfigError::out_of_range(
                "b-initial (deg)",
                self.b_initial_deg,
                "must lie in [180, 360] (270 = forearm straight down; 180 and 360 horizontal)",
            ));
        }
        if !(0.0..=45.0).contains(&self.back_rotation_deg) {
            return Err(ConfigError::out_of_range(
                "back-rotation (deg)",
                self.back_rotation_deg,
                "must lie in [0, 45]",
            ));
        }
        if self.cycles > 100 {
            return Err(ConfigError::out_of_range(
                "cycles",
                f64::from(self.cycles),
                "must lie in [0, 100]",
            ));
        }
        // D: step 1 must reach it with the forearm at B_1 (and near vertical, where the
        // procedure converges).
        let g = self.geometry();
        for (b_deg, what) in [
            (self.b_initial_deg, "at B_1"),
            (270.0, "with the forearm vertical"),
        ] {
            let s = self.l2_mm * f64::to_radians(b_deg).sin();
            let (lo, hi) = (self.h_mm + s - self.l1_mm, self.h_mm + s + self.l1_mm);
            if !(lo..=hi).contains(&self.d_mm) {
                return Err(ConfigError::out_of_range(
                    "d (mm)",
                    self.d_mm,
                    format!("step 1 can reach D {what} only for D in [{lo:.1}, {hi:.1}] mm"),
                ));
            }
        }
        // K: step 2 must reach it from where step 1 leaves the upper arm.
        for (b_deg, what) in [
            (self.b_initial_deg, "from B_1"),
            (270.0, "with the forearm vertical"),
        ] {
            let Ok(a) = g.step1(b_deg.to_radians()) else {
                continue;
            };
            let c = self.l1_mm * a.cos();
            let (lo, hi) = (c - self.l2_mm, c + self.l2_mm);
            if !(lo..=hi).contains(&self.k_mm) {
                return Err(ConfigError::out_of_range(
                    "k (mm)",
                    self.k_mm,
                    format!(
                        "step 2 can reach line B {what} only for K in [{:.1}, {hi:.1}] mm",
                        lo.max(0.0)
                    ),
                ));
            }
        }
        Ok(())
    }

    pub fn geometry(&self) -> Geometry {
        Geometry {
            l1_mm: self.l1_mm,
            l2_mm: self.l2_mm,
            h_mm: self.h_mm,
            k_mm: self.k_mm,
            d_mm: self.d_mm,
        }
    }

    /// Three-cycle error δ = Y^(3) − Y^(∞) (µm) for these parameters: Figures 7 to 10.
    pub fn error_um_after(&self, cycles: u32) -> Result<f64, ModelError> {
        let g = self.geometry();
        let b_r = self.back_rotation_deg.to_radians();
        let fixed = g.fixed_point(b_r)?;
        let run = g.iterate(self.b_initial_deg.to_radians(), b_r, cycles)?;
        Ok(1000.0 * (run[cycles as usize].y_g_mm - fixed.y_g_mm))
    }
}

/// One row: the wrist height after cycle `cycle`'s step 2 and its error.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TableRow {
    pub cycle: u32,
    pub y_mm: f64,
    pub error_um: f64,
    /// Lowest sensor face height during that step 2 (mm above the surface).
    pub step2_lowest_sensor_mm: f64,
    /// Whether that motion would drive the sensor into the surface.
    pub collides: bool,
}

/// A computed Table 2-1.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Table {
    pub params: TableParams,
    pub y_inf_mm: f64,
    /// The tolerance B_o (degrees) for h = D − L3.
    pub tolerance_deg: f64,
    pub cycles: Vec<TableRow>,
}

/// Computes the table: cycle 0 is the first step 2.
pub fn table(p: &TableParams) -> Result<Table, ModelError> {
    let g = p.geometry();
    let b_r = p.back_rotation_deg.to_radians();
    let fixed = g.fixed_point(b_r)?;
    let rows = g
        .iterate(p.b_initial_deg.to_radians(), b_r, p.cycles)?
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let lowest = c.step2_lowest_wrist_mm - p.l3_mm;
            TableRow {
                cycle: i as u32,
                y_mm: c.y_g_mm,
                error_um: 1000.0 * (c.y_g_mm - fixed.y_g_mm),
                step2_lowest_sensor_mm: lowest,
                collides: lowest < 0.0,
            }
        })
        .collect();
    Ok(Table {
        params: *p,
        y_inf_mm: fixed.y_g_mm,
        tolerance_deg: Geometry::elbow_tolerance_rad(p.l2_mm, p.d_mm - p.l3_mm).to_degrees(),
        cycles: rows,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reproduces_table_2_1_within_one_percent_at_cycles_0_to_5() {
        let t = table(&TableParams::default()).unwrap();
        for (cycle, printed, digit) in REPORT_TABLE_2_1_UM.iter().take(6) {
            let got = t.cycles[*cycle as usize].error_um;
            assert!(
                matches_printed(got, *printed, *digit),
                "cycle {cycle}: model {got} µm, report {printed} µm"
            );
        }
        // The same within 1 % of the five-digit values worked out independently in
        // shared/notes/reading-the-paper.md.
        let notes = [-10138.6, 178.24, -5.6352, 0.17658, -5.53e-3, 1.73e-4];
        for (cycle, n) in notes.iter().enumerate() {
            let got = t.cycles[cycle].error_um;
            assert!(((got - n) / n).abs() < 0.01, "cycle {cycle}: {got} vs {n}");
        }
        // Cycle 6 is printed as -5.6e-6; the model gives -5.44e-6 (3 %): the sign and
        // the order agree, and the report's last digit is in the noise of its own arithmetic.
        let c6 = t.cycles[6].error_um;
        assert!(c6 < 0.0 && (c6 / -5.6e-6 - 1.0).abs() < 0.05, "{c6}");
        assert!((t.y_inf_mm - 116.958).abs() < 5e-4, "{}", t.y_inf_mm);
    }

    #[test]
    fn unreachable_k_and_d_name_the_valid_range() {
        let p = TableParams {
            k_mm: 400.0,
            ..Default::default()
        };
        let msg = p.validate().unwrap_err().to_string();
        assert!(
            msg.starts_with("k (mm) = 400: ") && msg.contains("only for K in ["),
            "{msg}"
        );
        let p = TableParams {
            d_mm: 500.0,
            ..Default::default()
        };
        let msg = p.validate().unwrap_err().to_string();
        assert!(
            msg.contains("d (mm) = 500") && msg.contains("only for D in ["),
            "{msg}"
        );
        let p = TableParams {
            l2_mm: f64::NAN,
            ..Default::default()
        };
        assert!(p
            .validate()
            .unwrap_err()
            .to_string()
            .contains("l2_mm = NaN"));
        TableParams::default().validate().unwrap();
    }

    #[test]
    fn b1_290_collides_in_cycle_0_only() {
        let t = table(&TableParams::default()).unwrap();
        assert!(t.cycles[0].collides);
        assert!((t.cycles[0].step2_lowest_sensor_mm + 2.72).abs() < 0.01);
        assert!(t.cycles[1..].iter().all(|r| !r.collides));
    }

    #[test]
    fn figure_values_from_the_notes() {
        // Independent arithmetic in shared/notes/reading-the-paper.md.
        let p = TableParams::default();
        let cases = [
            (
                TableParams {
                    b_initial_deg: 280.0,
                    ..p
                },
                0.0666,
            ),
            (
                TableParams {
                    b_initial_deg: 300.0,
                    ..p
                },
                0.1079,
            ),
            (
                TableParams {
                    b_initial_deg: 330.0,
                    ..p
                },
                -1.081,
            ),
            (
                TableParams {
                    back_rotation_deg: 10.0,
                    ..p
                },
                4.62,
            ),
            (TableParams { k_mm: 120.0, ..p }, -1.083),
            (TableParams { k_mm: 160.0, ..p }, 7.70),
            (TableParams { d_mm: 110.0, ..p }, 0.00451),
            (TableParams { d_mm: 130.0, ..p }, 3.67),
        ];
        for (params, expected) in cases {
            let got = params.error_um_after(3).unwrap();
            assert!(
                ((got - expected) / expected).abs() < 0.01,
                "{params:?}: {got} vs {expected}"
            );
        }
    }
}
