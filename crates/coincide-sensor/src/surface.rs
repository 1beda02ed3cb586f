//! What the sensor looks at: the diffuse reflectance of the work surface at a point.

/// A work surface: diffuse infrared reflectance ρ ∈ [0, 1] at world point `[x, y]` (mm).
pub trait Surface {
    fn reflectance(&self, xy: [f64; 2]) -> f64;
}

impl<F: Fn([f64; 2]) -> f64> Surface for F {
    fn reflectance(&self, xy: [f64; 2]) -> f64 {
        self(xy)
    }
}

/// A uniform surface.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Uniform(pub f64);

impl Surface for Uniform {
    fn reflectance(&self, _: [f64; 2]) -> f64 {
        self.0
    }
}

/// A straight edge through `point` with unit normal direction `normal_deg` (azimuth):
/// `light` on the side the normal points to, `dark` on the other.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EdgeSurface {
    pub point: [f64; 2],
    pub normal_deg: f64,
    pub dark: f64,
    pub light: f64,
}

impl Surface for EdgeSurface {
    fn reflectance(&self, xy: [f64; 2]) -> f64 {
        let (s, c) = self.normal_deg.to_radians().sin_cos();
        let d = (xy[0] - self.point[0]) * c + (xy[1] - self.point[1]) * s;
        if d >= 0.0 {
            self.light
        } else {
            self.dark
        }
    }
}
