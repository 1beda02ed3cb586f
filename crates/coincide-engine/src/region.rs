//! The start region: where a person sets the hand by eye before the procedure, in the
//! work space's own terms, and the poses it holds.

use coincide_arm::{ArmConfig, ConfigError, Joints};
use coincide_target::TargetDescriptor;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

/// Where a person puts the hand by eye before the procedure: the sensor face over white
/// paper beyond line B, on the side of line A away from the target body.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StartRegion {
    /// The waist's angle from line A, towards the free side (deg).
    #[serde(deserialize_with = "coincide_arm::exact::array")]
    pub waist_off_line_a_deg: [f64; 2],
    /// The sensor face's height above the surface (mm).
    #[serde(deserialize_with = "coincide_arm::exact::array")]
    pub face_height_mm: [f64; 2],
    /// The hand's radial distance beyond line B (mm).
    #[serde(deserialize_with = "coincide_arm::exact::array")]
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

/// A point of the region in its own coordinates: waist off line A (deg), face height
/// (mm), beyond line B (mm).
pub type RegionPoint = [f64; 3];

impl StartRegion {
    /// The three ranges: waist off line A (deg), face height (mm), beyond line B (mm).
    pub fn ranges(&self) -> [[f64; 2]; 3] {
        [
            self.waist_off_line_a_deg,
            self.face_height_mm,
            self.beyond_line_b_mm,
        ]
    }

    /// The physically meaningful bounds of each range: the waist within a quarter turn
    /// of line A; the face above the surface (a start below it is in the paper) and
    /// within a metre of it; the hand within a metre of line B, either side.
    pub const BOUNDS: [(&'static str, [f64; 2], &'static str); 3] = [
        (
            "engine.start_region.waist_off_line_a_deg",
            [-90.0, 90.0],
            "deg, within a quarter turn of line A",
        ),
        (
            "engine.start_region.face_height_mm",
            [0.0, 1000.0],
            "mm above the work surface (a face below it is in the paper)",
        ),
        (
            "engine.start_region.beyond_line_b_mm",
            [-1000.0, 1000.0],
            "mm from line B",
        ),
    ];

    /// Checks that every range is finite, ordered (`low ≤ high`) and within its
    /// [`BOUNDS`](Self::BOUNDS).
    pub fn validate(&self) -> Result<(), ConfigError> {
        for ((name, [min, max], unit), [lo, hi]) in Self::BOUNDS.into_iter().zip(self.ranges()) {
            if !(lo.is_finite() && hi.is_finite() && lo <= hi && lo >= min && hi <= max) {
                return Err(ConfigError::OutOfRange {
                    parameter: name.into(),
                    value: format!(
                        "[{}, {}]",
                        coincide_arm::display_number(lo),
                        coincide_arm::display_number(hi)
                    ),
                    valid: format!("a range [low, high] of finite numbers, low ≤ high, within [{min}, {max}] {unit}"),
                });
            }
        }
        let f = self.forearm_from_vertical_deg;
        if !(f.is_finite() && (0.0..90.0).contains(&f)) {
            return Err(ConfigError::out_of_range(
                "engine.start_region.forearm_from_vertical_deg",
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
        self.draw(
            arm,
            target,
            &mut rand_chacha::ChaCha8Rng::seed_from_u64(seed),
        )
    }

    /// A point drawn uniformly over the region (the forearm's bound by rejection, at
    /// most 1000 draws), from `rng`.
    pub fn draw(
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
