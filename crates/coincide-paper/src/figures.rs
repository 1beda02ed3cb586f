use coincide_engine::Geometry;
pub use coincide_plot::{Figure, Series};
use coincide_target::TargetDescriptor;

use crate::TableParams;

fn grid(from: f64, to: f64, step: f64) -> Vec<f64> {
    let n = ((to - from) / step).round() as usize;
    (0..=n).map(|i| from + step * i as f64).collect()
}

fn sweep(xs: &[f64], name: &str, f: impl Fn(f64) -> Option<f64>) -> Series {
    Series {
        name: name.to_string(),
        points: xs.iter().map(|&x| (x, f(x))).collect(),
    }
}

/// Figures 5, 6, 7, 8, 9, 10 and 12 from the model, around the parameters `p`
/// (Table 2-1's by default).
pub fn figures(p: &TableParams) -> Vec<Figure> {
    let b_r = p.back_rotation_deg.to_radians();
    let g = p.geometry();
    let fixed_y = g.fixed_point(b_r).ok().map(|f| f.y_g_mm);
    let err3 = |q: TableParams| q.error_um_after(3).ok();
    let b_grid = grid(266.0, 360.0, 0.5);

    let fig5 = {
        let es = grid(0.0, 5.0, 0.05);
        let spread = |r1: f64, r2: f64| {
            move |e: f64| {
                Some(
                    TargetDescriptor::waist_spread_rad(e, r1, r2)
                        .abs()
                        .to_degrees(),
                )
            }
        };
        Figure {
            id: "fig05-waist-spread",
            title: "Figure 5: waist spread ΔC from a misplaced line A".into(),
            x_label: "placement offset e (mm)",
            y_label: "ΔC (deg)",
            series: vec![
                sweep(&es, "start radius 140-180 mm", spread(140.0, 180.0)),
                sweep(
                    &es,
                    "140-150 mm (precise waist procedure)",
                    spread(140.0, 150.0),
                ),
            ],
            reference_lines: vec![("0.1° (the report's bound at e < 1 mm)".into(), 0.1)],
            caption: "ΔC = cos⁻¹(e/R₂) − cos⁻¹(e/R₁): 0.091° at e = 1 mm for R 140 to 180 mm. \
                      The precise waist procedure of section 4 narrows R₁..R₂ and so ΔC."
                .into(),
        }
    };

    let fig6 = Figure {
        id: "fig06-y-vs-b-initial",
        title: format!(
            "Figure 6: wrist height after step 2, Y_Wg^(n)(B_i), B_r = {}°",
            p.back_rotation_deg
        ),
        x_label: "initial elbow angle B_i (deg)",
        y_label: "Y_Wg (mm)",
        series: (0..=3)
            .map(|n| {
                sweep(&b_grid, &format!("n = {n}"), |b| {
                    g.iterate(b.to_radians(), b_r, n)
                        .ok()
                        .map(|c| c[n as usize].y_g_mm)
                })
            })
            .collect(),
        reference_lines: fixed_y
            .map(|y| vec![(format!("Y^(∞) = {y:.4} mm"), y)])
            .unwrap_or_default(),
        caption: "Cycle 0 depends strongly on B_i; each cycle flattens the dependence.".into(),
    };

    let fig7 = Figure {
        id: "fig07-error-vs-b-initial",
        title: "Figure 7: three-cycle error vs initial elbow angle".into(),
        x_label: "initial elbow angle B_i (deg)",
        y_label: "δ = Y^(3) − Y^(∞) (µm)",
        series: vec![sweep(&b_grid, "3 cycles", |b| {
            err3(TableParams {
                b_initial_deg: b,
                ..*p
            })
        })],
        reference_lines: vec![],
        caption: "The dependence on B_i looks strong but stays small: B_i = 280° gives 0.067 µm, \
                  330° gives −1.08 µm; starts beyond B_o of vertical collide in cycle 0."
            .into(),
    };

    let fig8 = Figure {
        id: "fig08-error-vs-back-rotation",
        title: format!(
            "Figure 8: three-cycle error vs elbow back rotation, B_1 = {}°",
            p.b_initial_deg
        ),
        x_label: "elbow back rotation B_r (deg)",
        y_label: "δ = Y^(3) − Y^(∞) (µm)",
        series: vec![sweep(&grid(1.0, 20.0, 0.25), "3 cycles", |br| {
            err3(TableParams {
                back_rotation_deg: br,
                ..*p
            })
        })],
        reference_lines: vec![],
        caption: "Small back rotations converge fastest; the error grows with B_r (4.6 µm at 10°)."
            .into(),
    };

    let fig9 = Figure {
        id: "fig09-error-vs-k",
        title: "Figure 9: three-cycle error vs target distance K".into(),
        x_label: "line B distance K (mm)",
        y_label: "δ = Y^(3) − Y^(∞) (µm)",
        series: vec![sweep(&grid(110.0, 180.0, 0.5), "3 cycles", |k| {
            err3(TableParams { k_mm: k, ..*p })
        })],
        reference_lines: vec![],
        caption: "Too near or too far from the base the error grows: −1.08 µm at 120 mm, 7.7 µm \
                  at 160 mm."
            .into(),
    };

    let fig10 = Figure {
        id: "fig10-error-vs-d",
        title: "Figure 10: three-cycle error vs trigger height D".into(),
        x_label: "wrist height at trigger D (mm)",
        y_label: "δ = Y^(3) − Y^(∞) (µm)",
        series: vec![sweep(&grid(100.0, 135.0, 0.25), "3 cycles", |d| {
            err3(TableParams { d_mm: d, ..*p })
        })],
        reference_lines: vec![],
        caption: "D = L3 + h with h the sensor's working distance; the report's 104 to 119 mm \
                  keeps the error small (0.0045 µm at 110 mm, 3.7 µm at 130 mm)."
            .into(),
    };

    let h = p.d_mm - p.l3_mm;
    let b_o = Geometry::elbow_tolerance_rad(p.l2_mm, h).to_degrees();
    let fig12 = Figure {
        id: "fig12-tolerance",
        title: format!("Figure 12: tolerance on B_1, B_o = {b_o:.2}° for h = {h} mm"),
        x_label: "initial elbow angle B_1 (deg)",
        y_label: "lowest sensor height in step 2 (mm)",
        series: vec![sweep(&grid(250.0, 300.0, 0.25), "first step 2", |b| {
            g.cycle(b.to_radians())
                .ok()
                .map(|c| c.step2_lowest_wrist_mm - p.l3_mm)
        })],
        reference_lines: vec![
            ("work surface".into(), 0.0),
            (format!("trigger height h = {h} mm"), h),
        ],
        caption: format!(
            "Step 2 passes the forearm through vertical, lowering the sensor by L2(1 − |sin B_1|). \
             Beyond B_o = cos⁻¹((L2 − h)/L2) = {b_o:.2}° from vertical the sensor hits the surface \
             (below the zero line); 270° ± {b_o:.2}° is the safe range. (Below about 268° the \
             hand cannot start beyond line B at all with these parameters.)"
        ),
    };

    vec![fig5, fig6, fig7, fig8, fig9, fig10, fig12]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_figure_has_data_and_csv_columns() {
        let figs = figures(&TableParams::default());
        assert_eq!(figs.len(), 7);
        for f in &figs {
            let csv = f.to_csv();
            let header = csv.lines().next().unwrap();
            assert_eq!(header.matches(',').count(), f.series.len(), "{}", f.id);
            let filled = f
                .series
                .iter()
                .flat_map(|s| &s.points)
                .filter(|p| p.1.is_some())
                .count();
            assert!(filled > 20, "{} has only {filled} points", f.id);
        }
    }

    #[test]
    fn figure_12_crosses_zero_at_b_o() {
        let figs = figures(&TableParams::default());
        let f = figs.iter().find(|f| f.id == "fig12-tolerance").unwrap();
        // The lowest height is h at 270° and falls to 0 at 270° + B_o.
        let at = |b: f64| {
            f.series[0]
                .points
                .iter()
                .find(|p| (p.0 - b).abs() < 1e-9)
                .unwrap()
                .1
                .unwrap()
        };
        assert!((at(270.0) - 8.0).abs() < 1e-9);
        assert!(at(287.0) > 0.0 && at(287.5) < 0.0);
    }
}
