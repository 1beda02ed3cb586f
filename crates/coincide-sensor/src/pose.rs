//! Where the package is, and where its emitter and receiver are in the world.

use glam::{DMat3, DVec3};

use crate::SensorConfig;

/// The package's pose: the centre of its face and the azimuth of its baseline
/// (the direction from the face centre toward the emitter). The face looks straight
/// down unless the configuration tilts it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorPose {
    /// World `[x, y]` of the face centre (mm).
    pub xy_mm: [f64; 2],
    /// Height of the front face's centre above the surface (mm); the optics sit
    /// `geometry.recess_mm` higher.
    pub height_mm: f64,
    /// Azimuth of the baseline, counter-clockwise from the world x axis (rad).
    pub baseline_rad: f64,
}

impl SensorPose {
    /// Straight above `[0, 0]` at `height_mm`, the baseline along x.
    pub fn at_height(height_mm: f64) -> Self {
        Self {
            xy_mm: [0.0, 0.0],
            height_mm,
            baseline_rad: 0.0,
        }
    }
}

/// The emitter and receiver in world coordinates for one pose. The package frame's
/// origin is the centre of the front face; the optics sit `recess_mm` above it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Package {
    pub emitter: DVec3,
    pub emitter_axis: DVec3,
    pub receiver: DVec3,
    pub receiver_axis: DVec3,
    /// Two unit vectors spanning the receiver's aperture plane.
    pub aperture_u: DVec3,
    pub aperture_v: DVec3,
}

fn unit(v: [f64; 3]) -> DVec3 {
    DVec3::from_array(v).normalize_or(DVec3::NEG_Z)
}

impl Package {
    pub fn new(config: &SensorConfig, pose: &SensorPose) -> Self {
        let g = &config.geometry;
        let half = 0.5 * g.separation_mm;
        // The optics sit `recess_mm` behind the front face (the pose's height).
        let e_pos = g
            .emitter_position_mm
            .map_or(DVec3::new(half, 0.0, g.recess_mm), DVec3::from_array);
        let r_pos = g
            .receiver_position_mm
            .map_or(DVec3::new(-half, 0.0, g.recess_mm), DVec3::from_array);
        let crossing = DVec3::new(0.0, 0.0, -g.crossing_distance_mm);
        let e_axis = g
            .emitter_axis
            .map_or_else(|| (crossing - e_pos).normalize_or(DVec3::NEG_Z), unit);
        let r_axis = g
            .receiver_axis
            .map_or_else(|| (crossing - r_pos).normalize_or(DVec3::NEG_Z), unit);
        let [tx, ty] = config.optics.tilt_deg;
        let rot = DMat3::from_rotation_z(pose.baseline_rad)
            * DMat3::from_rotation_y(ty.to_radians())
            * DMat3::from_rotation_x(tx.to_radians());
        let centre = DVec3::new(pose.xy_mm[0], pose.xy_mm[1], pose.height_mm);
        let receiver_axis = (rot * r_axis).normalize();
        let aperture_u = receiver_axis.any_orthonormal_vector();
        let aperture_v = receiver_axis.cross(aperture_u);
        Package {
            emitter: centre + rot * e_pos,
            emitter_axis: (rot * e_axis).normalize(),
            receiver: centre + rot * r_pos,
            receiver_axis,
            aperture_u,
            aperture_v,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reference_axes_cross_ten_millimetres_below_the_face() {
        let p = Package::new(&SensorConfig::default(), &SensorPose::at_height(20.0));
        assert!((p.emitter - DVec3::new(2.5, 0.0, 20.0)).length() < 1e-12);
        // Each axis is tilted atan(2.5/10) = 14.04° inward.
        let tilt = p.emitter_axis.angle_between(DVec3::NEG_Z).to_degrees();
        assert!((tilt - 14.036).abs() < 1e-3, "{tilt}");
        let t = 10.0 / -p.emitter_axis.z;
        let hit = p.emitter + t * p.emitter_axis;
        assert!((hit - DVec3::new(0.0, 0.0, 10.0)).length() < 1e-12);
        let t = 10.0 / -p.receiver_axis.z;
        assert!((p.receiver + t * p.receiver_axis - hit).length() < 1e-12);
    }

    /// Heights are the front face's: a recess lifts the optics, not the face, and the
    /// axes still cross `crossing_distance_mm` in front of the face.
    #[test]
    fn a_recess_lifts_the_optics_behind_the_front_face() {
        let mut c = SensorConfig::default();
        c.geometry.recess_mm = 1.5;
        let p = Package::new(&c, &SensorPose::at_height(4.0));
        assert!((p.emitter - DVec3::new(2.5, 0.0, 5.5)).length() < 1e-12);
        assert!((p.receiver - DVec3::new(-2.5, 0.0, 5.5)).length() < 1e-12);
        let t = 11.5 / -p.emitter_axis.z;
        assert!((p.emitter + t * p.emitter_axis - DVec3::new(0.0, 0.0, -6.0)).length() < 1e-9);
    }
}
