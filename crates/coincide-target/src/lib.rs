//! The T-shaped target of the report, and its descriptor format (`targets/*.toml`).
//!
//! The target frame has its origin on the waist axis. `u` runs along line A's direction
//! (azimuth `line_a.azimuth_deg` in the world), `v` across it, positive toward the side
//! where the body lies. Then:
//!
//! - **line A**, the working side of the body, is the radial line `v = e` (e = 0 for a
//!   perfectly placed target: a radius through the waist axis);
//! - the **body** is a sector of `body.width_deg` with its apex at `(0, e)`, from the head
//!   out to `body.outer_radius_mm`;
//! - the **head** is a rectangle `head.depth_mm` deep inside line B and `head.length_mm`
//!   long, centred on the body;
//! - **line B** is the head's outer edge, the straight line `u = K`, tangent to the circle
//!   of radius K about the waist axis.
//!
//! The procedure starts over white paper beyond line B on the side of line A away from
//! the body: the waist finds line A by turning toward the body, and step 2 finds line B
//! by moving the hand inward onto the head.
#![warn(unreachable_pub)]

use std::path::Path;

use coincide_arm::{wrap_pi, ConfigError};
use serde::{Deserialize, Serialize};

/// Which way round the body lies from line A, seen from above.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Side {
    /// Counter-clockwise (toward larger waist angles).
    Ccw,
    /// Clockwise.
    Cw,
}

impl Side {
    /// +1 for counter-clockwise, −1 for clockwise.
    pub fn sign(self) -> f64 {
        match self {
            Side::Ccw => 1.0,
            Side::Cw => -1.0,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LineA {
    /// World azimuth of line A's direction (the waist angle that points along it).
    pub azimuth_deg: f64,
    /// Offset of the body's working side from the waist axis (the report's e).
    pub e_mm: f64,
    /// Which side of line A the body lies on.
    pub body_side: Side,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LineB {
    /// Distance of line B from the waist axis (the report's K).
    pub k_mm: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Body {
    /// Angular width of the sector.
    pub width_deg: f64,
    /// Outer radius of the sector (from its apex).
    pub outer_radius_mm: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Head {
    /// Radial depth, measured inward from line B.
    pub depth_mm: f64,
    /// Length along line B, centred on the body.
    pub length_mm: f64,
}

/// A target descriptor, as stored in `targets/*.toml`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TargetDescriptor {
    pub name: String,
    #[serde(default)]
    pub description: String,
    pub line_a: LineA,
    pub line_b: LineB,
    pub body: Body,
    pub head: Head,
}

/// The report's target, also in `targets/teachmover-t.toml`.
pub const TEACHMOVER_T_TOML: &str = include_str!("../../../targets/teachmover-t.toml");

impl TargetDescriptor {
    /// The built-in default: the report's target with K = 140 mm.
    pub fn teachmover_t() -> Self {
        // The file is part of the source tree and tested; a failure here is a build defect.
        #[allow(clippy::expect_used)]
        toml::from_str(TEACHMOVER_T_TOML).expect("targets/teachmover-t.toml is valid")
    }

    /// Loads and validates a descriptor.
    pub fn from_toml_file(path: &Path) -> Result<Self, ConfigError> {
        coincide_arm::load_validated(path, "target descriptor", Self::validate)
    }

    pub fn to_toml(&self) -> String {
        coincide_arm::to_toml_string(self)
    }

    /// Checks every value; the error names the parameter, its value and the valid range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        use coincide_arm::ConfigError as E;
        let finite = |name: &str, v: f64| {
            if v.is_finite() {
                Ok(())
            } else {
                Err(E::out_of_range(name, v, "must be a finite number"))
            }
        };
        coincide_arm::check_text("target.name", &self.name, 256, false)?;
        coincide_arm::check_text("target.description", &self.description, 16 * 1024, true)?;
        finite("target.line_a.azimuth_deg", self.line_a.azimuth_deg)?;
        finite("target.line_a.e_mm", self.line_a.e_mm)?;
        positive_mm("target.line_b.k_mm", self.line_b.k_mm)?;
        positive_mm("target.head.depth_mm", self.head.depth_mm)?;
        positive_mm("target.head.length_mm", self.head.length_mm)?;
        positive_mm("target.body.outer_radius_mm", self.body.outer_radius_mm)?;
        let w = self.body.width_deg;
        if !(w.is_finite() && w > 0.0 && w < 90.0) {
            return Err(E::out_of_range(
                "target.body.width_deg",
                w,
                "must lie in (0°, 90°)",
            ));
        }
        if self.head.depth_mm >= self.line_b.k_mm {
            return Err(E::out_of_range(
                "target.head.depth_mm",
                self.head.depth_mm,
                format!("must be less than line_b.k_mm = {} mm", self.line_b.k_mm),
            ));
        }
        if self.body.outer_radius_mm <= self.line_b.k_mm {
            return Err(E::out_of_range(
                "target.body.outer_radius_mm",
                self.body.outer_radius_mm,
                format!("must exceed line_b.k_mm = {} mm", self.line_b.k_mm),
            ));
        }
        if self.line_a.e_mm.abs() >= 0.5 * self.line_b.k_mm {
            return Err(E::out_of_range(
                "target.line_a.e_mm",
                self.line_a.e_mm,
                format!("|e| must be less than K/2 = {} mm", 0.5 * self.line_b.k_mm),
            ));
        }
        Ok(())
    }

    /// A world point `[x, y]` (mm) in the target frame `(u, v)`.
    pub fn to_target_frame(&self, xy: [f64; 2]) -> (f64, f64) {
        let a = self.line_a.azimuth_deg.to_radians();
        let (s, c) = a.sin_cos();
        let u = xy[0] * c + xy[1] * s;
        let v = self.line_a.body_side.sign() * (-xy[0] * s + xy[1] * c);
        (u, v)
    }

    /// Whether the surface at world point `[x, y]` (mm) is printed black (the
    /// definition; [`TargetDescriptor::printed`] answers the same, faster).
    pub fn is_dark(&self, xy: [f64; 2]) -> bool {
        let (u, v) = self.to_target_frame(xy);
        let k = self.line_b.k_mm;
        let e = self.line_a.e_mm;
        let width = self.body.width_deg.to_radians();
        // Head: a rectangle inside line B, centred on the body's mid-line at radius K.
        let centre_v = e + k * (0.5 * width).tan();
        let in_head = (k - self.head.depth_mm..=k).contains(&u)
            && (v - centre_v).abs() <= 0.5 * self.head.length_mm;
        // Body: a sector with its apex at (0, e), from the head outward.
        let (du, dv) = (u, v - e);
        let r = du.hypot(dv);
        let phi = dv.atan2(du);
        let in_body = (0.0..=width).contains(&phi)
            && (k - self.head.depth_mm..=self.body.outer_radius_mm).contains(&r);
        in_head || in_body
    }

    /// [`TargetDescriptor::is_dark`] with its trigonometry done once, for the many points
    /// of a rendering.
    pub fn printed(&self) -> Printed<'_> {
        let a = self.line_a.azimuth_deg.to_radians();
        let (s, c) = a.sin_cos();
        let width = self.body.width_deg.to_radians();
        let k = self.line_b.k_mm;
        let (sin_w, cos_w) = width.sin_cos();
        Printed {
            t: self,
            s,
            c,
            sign: self.line_a.body_side.sign(),
            centre_v: self.line_a.e_mm + k * (0.5 * width).tan(),
            sin_w,
            cos_w,
        }
    }

    /// Waist angle (world azimuth, rad) at which a point at `radius_mm` from the waist
    /// axis lies on line A: `azimuth + side · asin(e / R)`. `None` inside |e|.
    pub fn line_a_azimuth_at_radius(&self, radius_mm: f64) -> Option<f64> {
        let ratio = self.line_a.e_mm / radius_mm;
        (radius_mm > 0.0 && ratio.abs() <= 1.0).then(|| {
            wrap_pi(
                self.line_a.azimuth_deg.to_radians() + self.line_a.body_side.sign() * ratio.asin(),
            )
        })
    }

    /// Where line B lies along an arm plane turned `offset_rad` from line A's direction
    /// (either way): K / cos δ.
    pub fn line_b_radial_at_offset(&self, offset_rad: f64) -> f64 {
        self.line_b.k_mm / offset_rad.cos()
    }

    /// The report's ΔC = cos⁻¹(e/R₂) − cos⁻¹(e/R₁) (rad): how far the waist
    /// initialization angle spreads when the hand may start anywhere from R₁ to R₂.
    pub fn waist_spread_rad(e_mm: f64, r1_mm: f64, r2_mm: f64) -> f64 {
        (e_mm / r2_mm).acos() - (e_mm / r1_mm).acos()
    }
}

/// A target's ink test made ready for many points: the same answer as
/// [`TargetDescriptor::is_dark`] at every point (where a point lies within rounding of
/// the sector's sides or radii, it asks `is_dark` itself), without its per-point
/// trigonometry.
#[derive(Debug, Clone, Copy)]
pub struct Printed<'a> {
    t: &'a TargetDescriptor,
    s: f64,
    c: f64,
    sign: f64,
    centre_v: f64,
    sin_w: f64,
    cos_w: f64,
}

impl Printed<'_> {
    pub fn is_dark(&self, xy: [f64; 2]) -> bool {
        let t = self.t;
        let u = xy[0] * self.c + xy[1] * self.s;
        let v = self.sign * (-xy[0] * self.s + xy[1] * self.c);
        let k = t.line_b.k_mm;
        if (k - t.head.depth_mm..=k).contains(&u)
            && (v - self.centre_v).abs() <= 0.5 * t.head.length_mm
        {
            return true;
        }
        // The body: angle in [0, width] (width < 90°) ⇔ sin φ ≥ 0 and sin(width − φ) ≥ 0.
        let (du, dv) = (u, v - t.line_a.e_mm);
        let r2 = du * du + dv * dv;
        let (r_lo, r_hi) = (k - t.head.depth_mm, t.body.outer_radius_mm);
        let margin = 1e-9 * (1.0 + r_hi);
        if r2 < (r_lo - margin).max(0.0).powi(2) || r2 > (r_hi + margin).powi(2) {
            return false;
        }
        let tol = margin;
        let (a, b) = (dv, du * self.sin_w - dv * self.cos_w);
        if a < -tol || b < -tol {
            return false;
        }
        let radius_clear = r2 > (r_lo + margin).powi(2) && r2 < (r_hi - margin).powi(2);
        if a > tol && b > tol && radius_clear {
            return true;
        }
        // Within rounding of a side or a radius: the defining test decides.
        t.is_dark(xy)
    }
}

fn positive_mm(name: &str, v: f64) -> Result<(), ConfigError> {
    coincide_arm::check_positive(name, v, "mm")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn t() -> TargetDescriptor {
        TargetDescriptor::teachmover_t()
    }

    fn at(radius: f64, azimuth_deg: f64) -> [f64; 2] {
        let a = azimuth_deg.to_radians();
        [radius * a.cos(), radius * a.sin()]
    }

    /// The prepared test answers as the definition does: on a fine grid over the whole
    /// target and at points on its sides and radii, for targets turned, offset and
    /// mirrored.
    #[test]
    fn the_prepared_ink_test_agrees_with_the_definition_everywhere() {
        let mut targets = vec![t()];
        let mut turned = t();
        turned.line_a.azimuth_deg = 33.0;
        turned.line_a.e_mm = 7.5;
        turned.line_a.body_side = Side::Cw;
        turned.body.width_deg = 21.0;
        targets.push(turned);
        for target in &targets {
            let p = target.printed();
            let (s, c) = target.line_a.azimuth_deg.to_radians().sin_cos();
            let sign = target.line_a.body_side.sign();
            let world = |u: f64, v: f64| [u * c - sign * v * s, u * s + sign * v * c];
            let mut points = Vec::new();
            for i in 0..600 {
                for j in 0..400 {
                    points.push(world(
                        -10.0 + 0.47 * f64::from(i),
                        -90.0 + 0.451 * f64::from(j),
                    ));
                }
            }
            let w = target.body.width_deg.to_radians();
            let e = target.line_a.e_mm;
            for r in [
                80.0,
                110.0,
                110.0 + 1e-12,
                139.0,
                140.0,
                200.0,
                260.0,
                260.0 - 1e-12,
            ] {
                for phi in [0.0, 1e-15, -1e-15, 0.5 * w, w, w + 1e-15, w - 1e-15] {
                    points.push(world(r * f64::cos(phi), e + r * f64::sin(phi)));
                }
            }
            for xy in points {
                assert_eq!(p.is_dark(xy), target.is_dark(xy), "{xy:?}");
            }
        }
    }

    #[test]
    fn builtin_target_is_the_reports() {
        let t = t();
        t.validate().unwrap();
        assert_eq!(t.line_b.k_mm, 140.0);
        assert_eq!(t.line_a.e_mm, 0.0);
    }

    #[test]
    fn t_shape_regions() {
        let t = t();
        // White quadrant: beyond line B, on the far side of line A from the body.
        assert!(!t.is_dark(at(180.0, -5.0)));
        // Body just across line A, beyond line B.
        assert!(t.is_dark(at(180.0, 1.0)));
        // Head: just inside line B, on both sides of line A.
        assert!(t.is_dark([139.0, -10.0]));
        assert!(t.is_dark([139.0, 10.0]));
        // Line B is the straight line u = K: 140.1 along an arm plane at 5° is outside it.
        assert!(!t.is_dark(at(140.0 / 5f64.to_radians().cos() + 0.01, -5.0)));
        assert!(t.is_dark(at(140.0 / 5f64.to_radians().cos() - 0.01, -5.0)));
        // Beyond the body's outer radius, and far inside the head: white.
        assert!(!t.is_dark(at(300.0, 2.0)));
        assert!(!t.is_dark(at(60.0, 0.0)));
    }

    #[test]
    fn body_side_and_azimuth_rotate_the_target() {
        let mut t = t();
        t.line_a.body_side = Side::Cw;
        assert!(t.is_dark(at(180.0, -1.0)));
        assert!(!t.is_dark(at(180.0, 5.0)));
        t.line_a.azimuth_deg = 30.0;
        assert!(t.is_dark(at(180.0, 29.0)));
        assert!(!t.is_dark(at(180.0, 35.0)));
    }

    #[test]
    fn line_a_crossing_moves_with_e_as_the_report_says() {
        let mut t = t();
        t.line_a.e_mm = 1.0;
        let c1 = t.line_a_azimuth_at_radius(140.0).unwrap();
        let c2 = t.line_a_azimuth_at_radius(180.0).unwrap();
        let spread = TargetDescriptor::waist_spread_rad(1.0, 140.0, 180.0);
        assert!(((c1 - c2) - spread).abs() < 1e-15);
        // The report: R1 = 140, R2 = 180, e < 1 mm gives ΔC < 0.1°; 0.091° at e = 1 mm.
        assert!(
            (spread.to_degrees() - 0.0910).abs() < 5e-4,
            "{}",
            spread.to_degrees()
        );
        // And the crossing really is on the edge of the printed body.
        let p = at(
            160.0,
            t.line_a_azimuth_at_radius(160.0).unwrap().to_degrees(),
        );
        let (_, v) = t.to_target_frame(p);
        assert!((v - 1.0).abs() < 1e-9);
        assert!(t.is_dark([p[0], p[1] + 0.001]));
        assert!(!t.is_dark([p[0], p[1] - 0.001]));
    }

    #[test]
    fn bad_values_are_named() {
        let mut t = t();
        t.line_b.k_mm = f64::NAN;
        assert!(t
            .validate()
            .unwrap_err()
            .to_string()
            .contains("target.line_b.k_mm = NaN"));
        let mut t2 = TargetDescriptor::teachmover_t();
        t2.head.depth_mm = 200.0;
        assert!(t2
            .validate()
            .unwrap_err()
            .to_string()
            .contains("head.depth_mm"));
    }
}
