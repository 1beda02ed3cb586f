use coincide_arm::ArmConfig;
use coincide_engine::Geometry;
use coincide_target::TargetDescriptor;
use serde::{Deserialize, Serialize};

use crate::{matches_printed, table, TableParams, REPORT_TABLE_2_1_UM};

/// How the model's number compares with the report's claim.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    Agrees,
    /// Agrees only under a reading of a parameter the report does not print.
    AgreesIfRead,
    Disagrees,
}

impl Verdict {
    pub fn label(self) -> &'static str {
        match self {
            Verdict::Agrees => "agrees",
            Verdict::AgreesIfRead => "agrees only under our reading",
            Verdict::Disagrees => "does not follow",
        }
    }
}

/// One of the report's claims with the model's number beside it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Claim {
    pub section: String,
    pub report: String,
    pub model: String,
    pub verdict: Verdict,
}

/// The largest |δ^(3)| (µm) over whole-number values of one parameter, set by `with`.
fn worst_three_cycle_error_um(
    values: std::ops::RangeInclusive<i32>,
    with: impl Fn(f64) -> TableParams,
) -> f64 {
    max_abs(values.filter_map(|v| with(f64::from(v)).error_um_after(3).ok()))
}

fn max_abs(values: impl Iterator<Item = f64>) -> f64 {
    values.fold(0.0, |m: f64, v| m.max(v.abs()))
}

/// The report's claims, each checked against the model with the parameters of Table 2-1.
pub fn claims() -> Vec<Claim> {
    let p = TableParams::default();
    let arm = ArmConfig::teachmover();
    let mut out = Vec::new();
    let half_step_um = 1000.0 * arm.l1_mm / arm.half_steps_per_rad.shoulder;

    if let Ok(t) = table(&p) {
        let rows = REPORT_TABLE_2_1_UM.iter().take(6);
        let worst = rows
            .clone()
            .map(|(c, r, _)| ((t.cycles[*c as usize].error_um - r) / r).abs())
            .fold(0.0, f64::max);
        let all_match = rows
            .clone()
            .all(|(c, r, d)| matches_printed(t.cycles[*c as usize].error_um, *r, *d));
        out.push(Claim {
            section: "2, Table 2-1".into(),
            report: "errors −10138, 178.2, −5.635, 0.1766, −5.5e-3, 1.7e-4, −5.6e-6 µm".into(),
            model: format!(
                "{} µm; worst relative difference at cycles 0–5: {:.2} % (cycle 5 is printed \
                 with two digits); Y^(∞) = {:.4} mm",
                t.cycles
                    .iter()
                    .map(|r| format!("{:.4e}", r.error_um))
                    .collect::<Vec<_>>()
                    .join(", "),
                100.0 * worst,
                t.y_inf_mm
            ),
            verdict: if all_match {
                Verdict::Agrees
            } else {
                Verdict::Disagrees
            },
        });
        let lowest = t.cycles[0].step2_lowest_sensor_mm;
        out.push(Claim {
            section: "2, Table 2-1 vs 6".into(),
            report: "Table 2-1 starts from B_1 = 290°; section 6 gives the tolerance B_o = 17°15' \
                     on the start's elbow angle from vertical"
                .into(),
            model: format!(
                "B_1 = 290° is 20° from vertical, beyond B_o: cycle 0's step 2 would take the \
                 sensor to {lowest:.2} mm, into the surface. The table is a numerical experiment."
            ),
            verdict: Verdict::Disagrees,
        });
    }

    let b_o = Geometry::elbow_tolerance_rad(arm.l2_mm, 8.0).to_degrees();
    let minutes = (b_o.fract() * 60.0).round();
    out.push(Claim {
        section: "6".into(),
        report: "B_o = cos⁻¹((L2 − h)/L2) = 17°15'".into(),
        model: format!(
            "{b_o:.3}° = {}°{minutes:.0}' (L2 = 177.8 mm, h = 8 mm)",
            b_o.trunc()
        ),
        verdict: if (b_o - 17.25).abs() < 1.0 / 60.0 {
            Verdict::Agrees
        } else {
            Verdict::Disagrees
        },
    });

    let dc = TargetDescriptor::waist_spread_rad(1.0, 140.0, 180.0)
        .abs()
        .to_degrees();
    out.push(Claim {
        section: "4 (waist)".into(),
        report: "R_1 = 140 mm, R_2 = 180 mm, e < 1 mm: ΔC < 0.1°".into(),
        model: format!("ΔC = {dc:.3}° at e = 1 mm"),
        verdict: if dc < 0.1 {
            Verdict::Agrees
        } else {
            Verdict::Disagrees
        },
    });

    let with_b1 = |b| TableParams {
        b_initial_deg: b,
        ..p
    };
    let worst_wide = worst_three_cycle_error_um(280..=360, with_b1);
    let worst_safe = worst_three_cycle_error_um(280..=287, with_b1);
    out.push(Claim {
        section: "5, Figure 7".into(),
        report: "any B_1 from 280° to 360° gives negligible error after three cycles".into(),
        model: format!(
            "largest |δ^(3)| over 280–360°: {worst_wide:.2} µm (over the collision-free 280–287°: \
             {:.3} µm), against one shoulder half-step of {half_step_um:.0} µm at the hand. Starts \
             past 287° collide in cycle 0.",
            worst_safe
        ),
        verdict: if worst_wide < 0.1 * half_step_um {
            Verdict::Agrees
        } else {
            Verdict::Disagrees
        },
    });

    let d2 = p.error_um_after(2).unwrap_or(f64::NAN);
    let d3 = p.error_um_after(3).unwrap_or(f64::NAN);
    out.push(Claim {
        section: "3.3.2, 7".into(),
        report: "two or three cycles suffice to reach an error limited by the mechanics".into(),
        model: format!(
            "B_1 = 290°: |δ^(2)| = {:.3} µm, |δ^(3)| = {:.4} µm; one half-step moves the hand \
             {half_step_um:.0} µm (shoulder) to {:.0} µm (elbow)",
            d2.abs(),
            d3.abs(),
            1000.0 * arm.l2_mm / arm.half_steps_per_rad.elbow
        ),
        verdict: if d2.abs() < 0.1 * half_step_um {
            Verdict::Agrees
        } else {
            Verdict::Disagrees
        },
    });

    let br: Vec<(f64, f64)> = (1..=20)
        .filter_map(|b| {
            let b = f64::from(b);
            TableParams {
                back_rotation_deg: b,
                ..p
            }
            .error_um_after(3)
            .ok()
            .map(|e| (b, e.abs()))
        })
        .collect();
    let at = |x: f64| {
        br.iter()
            .find(|(b, _)| *b == x)
            .map_or(f64::NAN, |(_, e)| *e)
    };
    out.push(Claim {
        section: "5, Figure 8".into(),
        report: "the best B_r is under 10°; B_r = 5° chosen".into(),
        model: format!(
            "|δ^(3)| = {:.3} µm at 2°, {:.3} µm at 5°, {:.2} µm at 10°, {:.1} µm at 20°: it grows \
             with B_r",
            at(2.0),
            at(5.0),
            at(10.0),
            at(20.0)
        ),
        verdict: if at(5.0) < at(10.0) && at(10.0) < at(20.0) {
            Verdict::Agrees
        } else {
            Verdict::Disagrees
        },
    });

    let k = |k: f64| {
        TableParams { k_mm: k, ..p }
            .error_um_after(3)
            .unwrap_or(f64::NAN)
    };
    out.push(Claim {
        section: "5, Figure 9".into(),
        report: "a target too close to or too far from the base increases the error; K = 140 mm"
            .into(),
        model: format!(
            "δ^(3) = {:.3} µm at K = 120, {:.3} µm at 140, {:.2} µm at 160, {:.1} µm at 175 mm",
            k(120.0),
            k(140.0),
            k(160.0),
            k(175.0)
        ),
        verdict: if k(140.0).abs() < k(120.0).abs() && k(140.0).abs() < k(160.0).abs() {
            Verdict::Agrees
        } else {
            Verdict::Disagrees
        },
    });

    let worst_d = worst_three_cycle_error_um(104..=119, |d| TableParams { d_mm: d, ..p });
    out.push(Claim {
        section: "5, Figure 10".into(),
        report: "D between 104 and 119 mm is a good range; D = 117 mm".into(),
        model: format!("largest |δ^(3)| for D in 104–119 mm: {worst_d:.3} µm"),
        verdict: if worst_d < 1.0 {
            Verdict::Agrees
        } else {
            Verdict::Disagrees
        },
    });

    // Section 4.4: elbow orientation error ΔB_i = 0.1° at B_i = −75° (285°), two cycles.
    let g = p.geometry();
    let b_r = 5f64.to_radians();
    let y2 = |b_deg: f64| {
        g.iterate(b_deg.to_radians(), b_r, 2)
            .ok()
            .map(|c| c[2].y_g_mm)
    };
    let d44 = y2(285.1).zip(y2(285.0)).map(|(a, b)| 1000.0 * (a - b));
    out.push(Claim {
        section: "4.4".into(),
        report: "B_r = 5°, B_i = −75°, ΔB_i = 0.1°: Y^(2)(B_i + ΔB_i) − Y^(2)(B_i) = 0.6 µm".into(),
        model: format!(
            "{} µm with the printed parameters (K = 140, D = 117 mm)",
            d44.map_or("no answer".into(), |v| format!("{v:.4}"))
        ),
        verdict: match d44 {
            Some(v) if (v - 0.6).abs() < 0.1 => Verdict::Agrees,
            _ => Verdict::Disagrees,
        },
    });

    // Section 4.5: wrist 1° from vertical. ΔQ is not printed.
    let l3 = arm.l3_mm;
    let dd_q0 = 1000.0 * l3 * (1.0 - 1f64.to_radians().cos());
    let dd_read = 1000.0 * l3 * (1f64.to_radians().cos() - 1.1f64.to_radians().cos());
    let y2d = |d: f64| {
        Geometry { d_mm: d, ..g }
            .iterate(290f64.to_radians(), b_r, 2)
            .ok()
            .map(|c| c[2].y_g_mm)
    };
    let dy = y2d(117.0)
        .zip(y2d(117.0 - dd_read / 1000.0))
        .map(|(a, b)| 1000.0 * (a - b));
    out.push(Claim {
        section: "4.5".into(),
        report: "wrist 1° from vertical: ΔD = L3(cos Q − cos(Q + ΔQ)) = 3 µm, and \
                 Y_Gg^(2)(D) − Y_Gg^(2)(D − ΔD) = 4 µm"
            .into(),
        model: format!(
            "ΔQ is not printed. Q = 0, ΔQ = 1°: ΔD = {dd_q0:.1} µm. Q = 1°, ΔQ = 0.1° (our \
             reading): ΔD = {dd_read:.2} µm, and then Y^(2) changes by {} µm, not 4 µm: D enters \
             Y^(2) almost one to one",
            dy.map_or("no answer".into(), |v| format!("{v:.2}"))
        ),
        verdict: Verdict::AgreesIfRead,
    });

    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_checkable_claims_are_all_there_and_4_4_does_not_follow() {
        let c = claims();
        assert!(c.len() >= 10);
        let find = |s: &str| c.iter().find(|c| c.section == s).unwrap();
        assert_eq!(find("2, Table 2-1").verdict, Verdict::Agrees);
        assert_eq!(find("6").verdict, Verdict::Agrees);
        assert_eq!(find("4 (waist)").verdict, Verdict::Agrees);
        assert_eq!(find("4.4").verdict, Verdict::Disagrees);
    }
}
