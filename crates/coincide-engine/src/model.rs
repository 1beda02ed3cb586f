//! The report's analytic model of the shoulder/elbow cycles (section 4.1).
//!
//! Step 1 lowers the shoulder until W is at height D (eq. 3-1); step 2 turns the elbow
//! until W is at X = K (eq. 3-2), where its height is Y_Wg (eq. 3-3, 3-4); step 3 adds
//! A_r and B_r. Step 1 recomputes A from B alone, so the procedure is a map on B only,
//! B ← B_g(B) + B_r, and A_r drops out of the result.

use coincide_arm::ArmConfig;
use serde::{Deserialize, Serialize};
use std::f64::consts::{PI, TAU};

pub(crate) use coincide_arm::lowest_sin;

/// Where the model has no answer.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ModelError {
    #[error("step 1 cannot reach wrist height D = {d_mm} mm with the forearm at B = {b_deg:.3}°: (D − H − L2 sin B)/L1 = {ratio:.4} is outside [−1, 1]")]
    HeightUnreachable { d_mm: f64, b_deg: f64, ratio: f64 },
    #[error("step 2 cannot reach line B at X = {k_mm} mm with the upper arm at A = {a_deg:.3}°: (K − L1 cos A)/L2 = {ratio:.4} is outside [−1, 1]")]
    LineBUnreachable { k_mm: f64, a_deg: f64, ratio: f64 },
    #[error("the cycles do not converge with B_r = {b_r_deg}° (B still moves {step_deg:e}° per cycle after {cycles} cycles)")]
    NoConvergence {
        b_r_deg: f64,
        cycles: u32,
        step_deg: f64,
    },
}

/// The geometry the map depends on: link lengths, shoulder height, K and D.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Geometry {
    pub l1_mm: f64,
    pub l2_mm: f64,
    pub h_mm: f64,
    /// Distance of line B from the waist axis along the arm's plane (K / cos δ with a
    /// waist offset δ).
    pub k_mm: f64,
    /// Wrist height at which the sensor fires (D = L3 + h).
    pub d_mm: f64,
}

/// The arm at the end of one cycle's step 2.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CycleState {
    /// B at the start of the cycle's step 1 (B_i, or B_g + B_r of the cycle before).
    pub b_start_rad: f64,
    /// A after step 1 (A_m).
    pub a_m_rad: f64,
    /// B after step 2 (B_g).
    pub b_g_rad: f64,
    /// Wrist height after step 2 (Y_Wg).
    pub y_g_mm: f64,
    /// Lowest wrist height during step 2.
    pub step2_lowest_wrist_mm: f64,
}

impl Geometry {
    /// The report's geometry for `arm`, a line B at `k_mm` and a trigger height `d_mm`.
    pub fn new(arm: &ArmConfig, k_mm: f64, d_mm: f64) -> Self {
        Self {
            l1_mm: arm.l1_mm,
            l2_mm: arm.l2_mm,
            h_mm: arm.h_mm,
            k_mm,
            d_mm,
        }
    }

    /// The parameters of Table 2-1: TeachMover links, H = 195 mm, K = 140, D = 117.
    pub fn table_2_1() -> Self {
        Self::new(&ArmConfig::teachmover(), 140.0, 117.0)
    }

    /// Step 1 (eq. 3-1): A_m with W at height D, the forearm held at B.
    pub fn step1(&self, b_rad: f64) -> Result<f64, ModelError> {
        let ratio = (self.d_mm - self.h_mm - self.l2_mm * b_rad.sin()) / self.l1_mm;
        if (-1.0..=1.0).contains(&ratio) {
            Ok(ratio.asin())
        } else {
            Err(ModelError::HeightUnreachable {
                d_mm: self.d_mm,
                b_deg: b_rad.to_degrees(),
                ratio,
            })
        }
    }

    /// Step 2 (eq. 3-2): B_g with W at X = K, the upper arm held at A, sin B_g < 0.
    pub fn step2(&self, a_rad: f64) -> Result<f64, ModelError> {
        let ratio = (self.k_mm - self.l1_mm * a_rad.cos()) / self.l2_mm;
        if (-1.0..=1.0).contains(&ratio) {
            Ok(TAU - ratio.acos())
        } else {
            Err(ModelError::LineBUnreachable {
                k_mm: self.k_mm,
                a_deg: a_rad.to_degrees(),
                ratio,
            })
        }
    }

    /// One cycle's steps 1 and 2 from a forearm angle `b_start_rad`.
    pub fn cycle(&self, b_start_rad: f64) -> Result<CycleState, ModelError> {
        let a_m = self.step1(b_start_rad)?;
        let b_g = self.step2(a_m)?;
        let shoulder_part = self.h_mm + self.l1_mm * a_m.sin();
        Ok(CycleState {
            b_start_rad,
            a_m_rad: a_m,
            b_g_rad: b_g,
            y_g_mm: shoulder_part + self.l2_mm * b_g.sin(),
            step2_lowest_wrist_mm: shoulder_part + self.l2_mm * lowest_sin(b_start_rad, b_g),
        })
    }

    /// Y_Wg after step 2 in closed form (eq. 3-4), for a check of [`Geometry::cycle`].
    pub fn y_g_closed_form(&self, b_i_rad: f64) -> f64 {
        let (l1, l2) = (self.l1_mm, self.l2_mm);
        let s = self.d_mm - self.h_mm - l2 * b_i_rad.sin();
        let inner = self.k_mm - (l1 * l1 - s * s).sqrt();
        self.d_mm - l2 * b_i_rad.sin() - (l2 * l2 - inner * inner).sqrt()
    }

    /// Cycles 0 to `cycles` from B_1: cycle 0 is the first step 2, cycle n follows n
    /// back rotations of B_r.
    pub fn iterate(
        &self,
        b_1_rad: f64,
        b_r_rad: f64,
        cycles: u32,
    ) -> Result<Vec<CycleState>, ModelError> {
        let mut out = Vec::with_capacity(cycles as usize + 1);
        let mut b = b_1_rad;
        for _ in 0..=cycles {
            let c = self.cycle(b)?;
            b = c.b_g_rad + b_r_rad;
            out.push(c);
        }
        Ok(out)
    }

    /// The fixed point of the iteration, B* = B_g(B*) + B_r, reached by iterating from
    /// a forearm 5° past vertical until B moves less than 1e-13 rad in a cycle.
    pub fn fixed_point(&self, b_r_rad: f64) -> Result<CycleState, ModelError> {
        const MAX_CYCLES: u32 = 500;
        let mut b = 1.5 * PI + 5f64.to_radians();
        let mut last_step = f64::INFINITY;
        for _ in 0..MAX_CYCLES {
            let c = self.cycle(b)?;
            let next = c.b_g_rad + b_r_rad;
            last_step = (next - b).abs();
            b = next;
            if last_step < 1e-13 {
                return self.cycle(b);
            }
        }
        Err(ModelError::NoConvergence {
            b_r_deg: b_r_rad.to_degrees(),
            cycles: MAX_CYCLES,
            step_deg: last_step.to_degrees(),
        })
    }

    /// The report's tolerance B_o = cos⁻¹((L2 − h)/L2) (rad): how far from vertical the
    /// forearm may start before step 2's descent exceeds the sensor's working distance h.
    pub fn elbow_tolerance_rad(l2_mm: f64, h_mm: f64) -> f64 {
        ((l2_mm - h_mm) / l2_mm).clamp(-1.0, 1.0).acos()
    }
}

/// How far the forearm at `b_rad` is from pointing straight down (rad, ≥ 0).
pub fn from_vertical_rad(b_rad: f64) -> f64 {
    coincide_arm::wrap_pi(b_rad - 1.5 * PI).abs()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cycle_matches_the_closed_form_3_4() {
        let g = Geometry::table_2_1();
        for b_deg in [275.0, 290.0, 310.0, 345.0] {
            let b = f64::to_radians(b_deg);
            let c = g.cycle(b).unwrap();
            assert!(
                (c.y_g_mm - g.y_g_closed_form(b)).abs() < 1e-10,
                "B = {b_deg}"
            );
            // Step 2 ends on line B.
            let x = g.l1_mm * c.a_m_rad.cos() + g.l2_mm * c.b_g_rad.cos();
            assert!((x - g.k_mm).abs() < 1e-10);
        }
    }

    #[test]
    fn tolerance_is_17_deg_15_min() {
        let b_o = Geometry::elbow_tolerance_rad(177.8, 8.0).to_degrees();
        // 17°15' = 17.25°; cos⁻¹(169.8/177.8) = 17.253°.
        assert!((b_o - 17.25).abs() < 0.02, "{b_o}");
    }

    #[test]
    fn unreachable_geometry_is_an_error_not_a_nan() {
        let mut g = Geometry::table_2_1();
        g.k_mm = 600.0;
        assert!(matches!(
            g.cycle(4.9),
            Err(ModelError::LineBUnreachable { .. })
        ));
        g.k_mm = 140.0;
        g.d_mm = 900.0;
        assert!(matches!(
            g.cycle(4.9),
            Err(ModelError::HeightUnreachable { .. })
        ));
    }
}
