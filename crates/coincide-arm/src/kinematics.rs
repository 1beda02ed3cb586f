use std::f64::consts::{PI, TAU};

use crate::{wrap_pi, ArmConfig, HalfSteps, Joint, Joints};

/// A point in the arm's vertical plane: the report's X (radial) and Y (height).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct PlanePoint {
    /// Horizontal distance from the waist axis (the report's X).
    pub radial_mm: f64,
    /// Height above the work surface (the report's Y).
    pub height_mm: f64,
}

/// A pose outside the arm's joint range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{joint} at {value_deg:.3}° is outside its range [{min_deg}°, {max_deg}°]{note}")]
pub struct LimitError {
    pub joint: Joint,
    pub value_deg: f64,
    pub min_deg: f64,
    pub max_deg: f64,
    /// Says which angle was checked where that is not obvious.
    pub note: &'static str,
}

/// A roll outside the wrist's range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("the wrist roll at {value_deg:.3}° is outside its range [{min_deg}°, {max_deg}°] (arm.wrist.roll_limits_deg)")]
pub struct RollLimitError {
    pub value_deg: f64,
    pub min_deg: f64,
    pub max_deg: f64,
}

/// Where the sensor package is: the centre of its face in world coordinates (mm) and
/// the azimuth of its baseline (rad, counter-clockwise seen from above from the world
/// x axis; at roll 0 the arm's plane's azimuth, the waist angle).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PackagePose {
    pub centre_mm: [f64; 3],
    pub baseline_rad: f64,
}

impl ArmConfig {
    /// The sensor package at pose `j` with the wrist rolled by `roll_rad` (from the
    /// package's orientation along the arm's plane) and the package's centre
    /// `mount_offset_mm` off the roll axis in the package frame at roll 0 (x along the
    /// arm's plane away from the waist, y across it). The roll axis is the hand's
    /// vertical through W, so the centre is the face below W plus the offset turned by
    /// the waist and the roll: a roll of 180° moves it by −2 × the offset (turned by the
    /// waist), and the baseline turns with the roll.
    pub fn package_pose(
        &self,
        j: &Joints,
        roll_rad: f64,
        mount_offset_mm: [f64; 2],
    ) -> PackagePose {
        let [x, y, z] = self.sensor_world(j);
        let baseline_rad = j.waist_rad + roll_rad;
        let [dx, dy] = mount_offset_mm;
        let centre_mm = if dx == 0.0 && dy == 0.0 {
            [x, y, z]
        } else {
            let (s, c) = baseline_rad.sin_cos();
            [x + c * dx - s * dy, y + s * dx + c * dy, z]
        };
        PackagePose {
            centre_mm,
            baseline_rad,
        }
    }

    /// Checks a roll (rad, from the register zero) against `wrist.roll_limits_deg`.
    pub fn check_roll_limits(&self, roll_rad: f64) -> Result<(), RollLimitError> {
        let [min_deg, max_deg] = self.wrist.roll_limits_deg;
        let value_deg = roll_rad.to_degrees();
        if (min_deg..=max_deg).contains(&value_deg) {
            Ok(())
        } else {
            Err(RollLimitError {
                value_deg,
                min_deg,
                max_deg,
            })
        }
    }

    /// The wrist point W in the arm's plane.
    pub fn wrist(&self, j: &Joints) -> PlanePoint {
        PlanePoint {
            radial_mm: self.l1_mm * j.shoulder_rad.cos() + self.l2_mm * j.elbow_rad.cos(),
            height_mm: self.h_mm
                + self.l1_mm * j.shoulder_rad.sin()
                + self.l2_mm * j.elbow_rad.sin(),
        }
    }

    /// The centre of the sensor face, L3 straight below W (the hand is held vertical).
    pub fn sensor_face(&self, j: &Joints) -> PlanePoint {
        let w = self.wrist(j);
        PlanePoint {
            radial_mm: w.radial_mm,
            height_mm: w.height_mm - self.l3_mm,
        }
    }

    /// The wrist point W in world coordinates `[x, y, z]` (mm, z up, waist axis at the
    /// origin, the work surface at z = 0).
    pub fn wrist_world(&self, j: &Joints) -> [f64; 3] {
        let w = self.wrist(j);
        [
            w.radial_mm * j.waist_rad.cos(),
            w.radial_mm * j.waist_rad.sin(),
            w.height_mm,
        ]
    }

    /// The centre of the sensor face in world coordinates `[x, y, z]` (mm).
    pub fn sensor_world(&self, j: &Joints) -> [f64; 3] {
        let [x, y, z] = self.wrist_world(j);
        [x, y, z - self.l3_mm]
    }

    /// The lowest height of the sensor face along a pure rotation of `joint` by
    /// `delta_rad` from `from` (exact: the minimum of sin over the swept angle; a waist
    /// rotation keeps the height).
    pub fn lowest_face_mm(&self, from: &Joints, joint: Joint, delta_rad: f64) -> f64 {
        let (l, angle, rest) = match joint {
            Joint::Waist => return self.sensor_face(from).height_mm,
            Joint::Shoulder => (
                self.l1_mm,
                from.shoulder_rad,
                self.l2_mm * from.elbow_rad.sin(),
            ),
            Joint::Elbow => (
                self.l2_mm,
                from.elbow_rad,
                self.l1_mm * from.shoulder_rad.sin(),
            ),
        };
        self.h_mm + rest + l * lowest_sin(angle, angle + delta_rad) - self.l3_mm
    }

    /// The relative elbow joint angle B − A, wrapped into (−180°, 180°], in radians.
    pub fn elbow_relative_rad(&self, j: &Joints) -> f64 {
        wrap_pi(j.elbow_rad - j.shoulder_rad)
    }

    /// The lowest face height along a rotation of `joint` by `delta_rad` over every pose
    /// of the box `pose ± spread` (rad, per joint). The height is H + L1 sin A + L2 sin B
    /// − L3, separable in the two angles, so the box's lowest is the sum of the lowest
    /// terms over the ranges each angle sweeps.
    pub fn lowest_face_over_box_mm(
        &self,
        pose: &Joints,
        spread: &Joints,
        joint: Joint,
        delta_rad: f64,
    ) -> f64 {
        let swept = |j: Joint| {
            let (lo, hi) = (pose.get(j) - spread.get(j), pose.get(j) + spread.get(j));
            if j == joint {
                (lo.min(lo + delta_rad), hi.max(hi + delta_rad))
            } else {
                (lo, hi)
            }
        };
        let (a0, a1) = swept(Joint::Shoulder);
        let (b0, b1) = swept(Joint::Elbow);
        self.h_mm + self.l1_mm * lowest_sin(a0, a1) + self.l2_mm * lowest_sin(b0, b1) - self.l3_mm
    }

    /// Checks a pose against the joint limits.
    pub fn check_limits(&self, j: &Joints) -> Result<(), LimitError> {
        let checks = [
            (
                Joint::Waist,
                wrap_pi(j.waist_rad),
                self.limits.waist_deg,
                "",
            ),
            (
                Joint::Shoulder,
                wrap_pi(j.shoulder_rad),
                self.limits.shoulder_deg,
                "",
            ),
            (
                Joint::Elbow,
                self.elbow_relative_rad(j),
                self.limits.elbow_relative_deg,
                " (relative elbow angle B - A)",
            ),
        ];
        for (joint, value_rad, [min_deg, max_deg], note) in checks {
            let value_deg = value_rad.to_degrees();
            if !(min_deg..=max_deg).contains(&value_deg) {
                return Err(LimitError {
                    joint,
                    value_deg,
                    min_deg,
                    max_deg,
                    note,
                });
            }
        }
        Ok(())
    }

    /// Joint angles to the nearest half-steps (the counts a TeachMover's registers hold).
    pub fn to_half_steps(&self, j: &Joints) -> HalfSteps {
        let mut s = HalfSteps::default();
        for joint in Joint::ALL {
            s.set(joint, self.angle_to_half_steps(joint, j.get(joint)));
        }
        s
    }

    /// Half-step counts to joint angles.
    pub fn from_half_steps(&self, s: &HalfSteps) -> Joints {
        let mut j = Joints::default();
        for joint in Joint::ALL {
            j.set(joint, self.half_steps_to_angle(joint, s.get(joint)));
        }
        j
    }

    /// One joint's angle (rad) to the nearest half-step count.
    pub fn angle_to_half_steps(&self, joint: Joint, angle_rad: f64) -> i64 {
        // Saturating float-to-int cast: NaN maps to 0, huge values to i64::MAX/MIN.
        (angle_rad * self.half_steps_per_rad.get(joint)).round() as i64
    }

    /// One joint's half-step count to its angle (rad).
    pub fn half_steps_to_angle(&self, joint: Joint, steps: i64) -> f64 {
        steps as f64 / self.half_steps_per_rad.get(joint)
    }

    /// How far W moves (mm) for one half-step of `joint` at pose `j`: the resolution
    /// that bounds any stepped initialization.
    pub fn wrist_motion_per_half_step_mm(&self, j: &Joints, joint: Joint) -> f64 {
        let d = 1.0 / self.half_steps_per_rad.get(joint);
        let a = self.wrist(j);
        let b = self.wrist(&j.moved(joint, d));
        match joint {
            Joint::Waist => a.radial_mm * d,
            _ => (b.radial_mm - a.radial_mm).hypot(b.height_mm - a.height_mm),
        }
    }
}

/// The lowest value of sin θ for θ between `a` and `b` (either order), radians.
pub fn lowest_sin(a: f64, b: f64) -> f64 {
    let (lo, hi) = if a <= b { (a, b) } else { (b, a) };
    // The minima of sin lie at 3π/2 + 2πn: is one of them inside [lo, hi]?
    let n = ((lo - 1.5 * PI) / TAU).ceil();
    let first_min = 1.5 * PI + n * TAU;
    if first_min <= hi {
        -1.0
    } else {
        lo.sin().min(hi.sin())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lowest_sin_finds_the_interior_minimum() {
        assert_eq!(lowest_sin(4.0, 5.0), -1.0);
        assert_eq!(lowest_sin(5.0, 4.0), -1.0);
        assert_eq!(lowest_sin(4.0 + TAU, 5.0 + TAU), -1.0);
        assert!((lowest_sin(0.1, 0.2) - 0.1f64.sin()).abs() < 1e-15);
        assert!((lowest_sin(5.0, 5.5) - 5.0f64.sin()).abs() < 1e-15);
    }
    use crate::WristConfig;
    use std::f64::consts::FRAC_PI_2;

    fn arm() -> ArmConfig {
        ArmConfig::teachmover()
    }

    #[test]
    fn straight_horizontal_arm_reaches_l1_plus_l2() {
        let w = arm().wrist(&Joints::new(0.3, 0.0, 0.0));
        assert!((w.radial_mm - 355.6).abs() < 1e-12);
        assert!((w.height_mm - 195.0).abs() < 1e-12);
    }

    #[test]
    fn forearm_straight_down_puts_w_below_the_elbow() {
        // A = 90°, B = 270°: elbow straight above the shoulder, W back on the shoulder axis.
        let w = arm().wrist(&Joints::new(0.0, FRAC_PI_2, 1.5 * PI));
        assert!(w.radial_mm.abs() < 1e-12);
        assert!((w.height_mm - 195.0).abs() < 1e-12);
        let f = arm().sensor_face(&Joints::new(0.0, FRAC_PI_2, 1.5 * PI));
        assert!((f.height_mm - 86.0).abs() < 1e-12);
    }

    #[test]
    fn world_position_rotates_with_the_waist() {
        let j = Joints::from_deg(90.0, 30.0, 280.0);
        let w = arm().wrist(&j);
        let [x, y, z] = arm().wrist_world(&j);
        assert!(x.abs() < 1e-9 && (y - w.radial_mm).abs() < 1e-9 && z == w.height_mm);
    }

    #[test]
    fn pure_rotations_keep_the_other_links() {
        let j = Joints::from_deg(5.0, 30.0, 280.0).moved(Joint::Shoulder, 0.1);
        assert_eq!(j.elbow_rad, 280f64.to_radians());
        assert_eq!(j.waist_rad, 5f64.to_radians());
    }

    #[test]
    fn pure_motions_in_half_steps_move_one_register_and_keep_the_others() {
        let a = arm();
        let start = HalfSteps::new(-157, 746, 3234);
        for joint in Joint::ALL {
            let moved = start + HalfSteps::along(joint, -25);
            let (j0, j1) = (a.from_half_steps(&start), a.from_half_steps(&moved));
            for other in Joint::ALL.into_iter().filter(|o| *o != joint) {
                assert_eq!(j0.get(other), j1.get(other), "{joint} moved {other}");
            }
            let step = 1.0 / a.half_steps_per_rad.get(joint);
            assert!((j0.get(joint) - j1.get(joint) - 25.0 * step).abs() < 1e-12);
        }
        // A pure shoulder motion keeps the forearm's absolute angle, so W moves on a
        // circle of radius L1 about the elbow's old centre.
        let j0 = Joints::from_deg(0.0, 34.0, 268.0);
        let j1 = j0.moved(Joint::Shoulder, -0.05);
        let (w0, w1) = (a.wrist(&j0), a.wrist(&j1));
        let chord = 2.0 * a.l1_mm * (0.025f64).sin();
        assert!(
            ((w1.radial_mm - w0.radial_mm).hypot(w1.height_mm - w0.height_mm) - chord).abs() < 1e-9
        );
    }

    #[test]
    fn half_steps_round_trip_within_half_a_step() {
        let a = arm();
        let j = Joints::from_deg(12.3, 34.5, 267.8);
        let s = a.to_half_steps(&j);
        let back = a.from_half_steps(&s);
        for joint in Joint::ALL {
            let step = 1.0 / a.half_steps_per_rad.get(joint);
            assert!((back.get(joint) - j.get(joint)).abs() <= 0.5 * step + 1e-15);
        }
        // 1125 half-steps per radian: 19.635 per degree, as the TeachMover drivers say.
        assert_eq!(
            a.angle_to_half_steps(Joint::Shoulder, 1f64.to_radians()),
            20
        );
        assert_eq!(
            a.angle_to_half_steps(Joint::Elbow, -(10f64.to_radians())),
            -116
        );
    }

    #[test]
    fn one_half_step_moves_the_hand_a_fraction_of_a_millimetre() {
        let a = arm();
        let j = Joints::from_deg(0.0, 34.07, 267.65);
        let shoulder = a.wrist_motion_per_half_step_mm(&j, Joint::Shoulder);
        let elbow = a.wrist_motion_per_half_step_mm(&j, Joint::Elbow);
        assert!((shoulder - 177.8 / 1125.0).abs() < 1e-6, "{shoulder}");
        assert!((elbow - 177.8 / 661.8).abs() < 1e-6, "{elbow}");
    }

    #[test]
    fn limits_name_the_joint_and_range() {
        let a = arm();
        assert!(a
            .check_limits(&Joints::from_deg(0.0, 34.07, 267.65))
            .is_ok());
        let e = a
            .check_limits(&Joints::from_deg(100.0, 30.0, 280.0))
            .unwrap_err();
        assert_eq!(e.joint, Joint::Waist);
        assert!(e.to_string().contains("[-90°, 90°]"), "{e}");
        // Forearm folded past the stop: B - A = -160°.
        let e = a
            .check_limits(&Joints::from_deg(0.0, 60.0, 260.0))
            .unwrap_err();
        assert_eq!(e.joint, Joint::Elbow);
    }

    #[test]
    fn validation_names_parameter_value_and_range() {
        let mut a = arm();
        a.l2_mm = f64::NAN;
        let msg = a.validate().unwrap_err().to_string();
        assert!(
            msg.contains("arm.l2_mm") && msg.contains("NaN") && msg.contains("> 0 mm"),
            "{msg}"
        );
        let mut a = arm();
        a.h_mm = -3.0;
        assert!(a
            .validate()
            .unwrap_err()
            .to_string()
            .contains("arm.h_mm = -3"));
    }

    /// The package centre by the closed form: the face below W plus the offset turned by
    /// waist + roll, written out in components (independent of `package_pose`'s code).
    fn centre_by_hand(a: &ArmConfig, j: &Joints, roll: f64, [dx, dy]: [f64; 2]) -> [f64; 3] {
        let w = a.wrist(j);
        let t = j.waist_rad + roll;
        [
            w.radial_mm * j.waist_rad.cos() + dx * t.cos() - dy * t.sin(),
            w.radial_mm * j.waist_rad.sin() + dx * t.sin() + dy * t.cos(),
            w.height_mm - a.l3_mm,
        ]
    }

    #[test]
    fn the_roll_turns_the_baseline_and_swings_the_offset_centre() {
        let a = arm();
        let j = Joints::from_deg(-5.0, 34.0, 268.0);
        // No offset, no roll: the face centre below W, the baseline along the plane.
        let p0 = a.package_pose(&j, 0.0, [0.0, 0.0]);
        assert_eq!(p0.centre_mm, a.sensor_world(&j));
        assert_eq!(p0.baseline_rad, j.waist_rad);
        // Without an offset the roll turns the baseline only.
        let p = a.package_pose(&j, 1.0, [0.0, 0.0]);
        assert_eq!(p.centre_mm, a.sensor_world(&j));
        assert!((p.baseline_rad - (j.waist_rad + 1.0)).abs() < 1e-15);
        let off = [1.5, -0.8];
        let at0 = a.package_pose(&j, 0.0, off);
        let at180 = a.package_pose(&j, PI, off);
        // Roll 0: the offset in the arm's plane frame (x radial, y across).
        let face = a.sensor_world(&j);
        let (s, c) = j.waist_rad.sin_cos();
        let want0 = [
            face[0] + c * off[0] - s * off[1],
            face[1] + s * off[0] + c * off[1],
        ];
        assert!((at0.centre_mm[0] - want0[0]).abs() < 1e-12);
        assert!((at0.centre_mm[1] - want0[1]).abs() < 1e-12);
        // Roll 180°: the centre moves by −2 × the offset (in the world, turned by the
        // waist), the baseline by π, the height not at all.
        for k in 0..2 {
            let moved = at180.centre_mm[k] - at0.centre_mm[k];
            assert!(
                (moved + 2.0 * (want0[k] - face[k])).abs() < 1e-12,
                "{k}: {moved}"
            );
        }
        assert_eq!(at180.centre_mm[2], at0.centre_mm[2]);
        assert!((at180.baseline_rad - at0.baseline_rad - PI).abs() < 1e-15);
        // Any roll: the centre on a circle of radius |offset| about the face below W,
        // as the closed form says.
        for roll_deg in [-270.0, -90.0, 30.0, 123.0, 359.0] {
            let r = f64::to_radians(roll_deg);
            let p = a.package_pose(&j, r, off);
            let want = centre_by_hand(&a, &j, r, off);
            for (got, want) in p.centre_mm.iter().zip(want) {
                assert!((got - want).abs() < 1e-12, "{roll_deg}°");
            }
            let radius = (p.centre_mm[0] - face[0]).hypot(p.centre_mm[1] - face[1]);
            assert!((radius - off[0].hypot(off[1])).abs() < 1e-12);
        }
    }

    #[test]
    fn the_roll_has_its_resolution_and_its_limits() {
        let a = arm();
        // 4.27 half-steps per degree: 1537 a turn (the sources' 1536, rounded).
        assert_eq!(a.wrist.roll_to_half_steps(TAU), 1537);
        assert_eq!(a.wrist.roll_to_half_steps(-(10f64.to_radians())), -43);
        let back = a.wrist.roll_half_steps_to_rad(427);
        assert!((back - 100f64.to_radians()).abs() < 1e-12);
        assert!(a.check_roll_limits(359f64.to_radians()).is_ok());
        let e = a.check_roll_limits(361f64.to_radians()).unwrap_err();
        assert!(e.to_string().contains("[-360°, 360°]"), "{e}");
    }

    #[test]
    fn the_wrist_settings_are_validated_by_name() {
        for (wrist, name) in [
            (
                WristConfig {
                    mount_offset_mm: [4.0, 4.0],
                    ..WristConfig::default()
                },
                "arm.wrist.mount_offset_mm",
            ),
            (
                WristConfig {
                    mount_offset_mm: [f64::NAN, 0.0],
                    ..WristConfig::default()
                },
                "arm.wrist.mount_offset_mm",
            ),
            (
                WristConfig {
                    roll_half_steps_per_deg: 0.0,
                    ..WristConfig::default()
                },
                "arm.wrist.roll_half_steps_per_deg",
            ),
            (
                WristConfig {
                    roll_limits_deg: [10.0, 90.0],
                    ..WristConfig::default()
                },
                "arm.wrist.roll_limits_deg",
            ),
        ] {
            let a = ArmConfig { wrist, ..arm() };
            let e = a.validate().unwrap_err().to_string();
            assert!(e.contains(name), "{e}");
        }
        let ok = ArmConfig {
            wrist: WristConfig {
                mount_offset_mm: [3.0, -2.0],
                ..WristConfig::default()
            },
            ..arm()
        };
        assert!(ok.validate().is_ok());
        // In a file: a table of its own, partial, the array's length checked.
        let a: ArmConfig = toml::from_str("[wrist]\nmount_offset_mm = [0.5, -0.25]").unwrap();
        assert_eq!(a.wrist.mount_offset_mm, [0.5, -0.25]);
        assert_eq!(a.wrist.roll_half_steps_per_deg, 4.27);
        assert!(toml::from_str::<ArmConfig>("[wrist]\nmount_offset_mm = [0.5, -0.25, 1]").is_err());
    }

    #[test]
    fn toml_round_trip_and_partial_files() {
        let a = arm();
        let back: ArmConfig = toml::from_str(&a.to_toml()).unwrap();
        assert_eq!(a, back);
        let partial: ArmConfig = toml::from_str("h_mm = 193.7").unwrap();
        assert_eq!(partial.h_mm, 193.7);
        assert_eq!(partial.l1_mm, 177.8);
        assert!(toml::from_str::<ArmConfig>("l4_mm = 3").is_err());
    }
}
