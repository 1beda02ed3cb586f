use serde::{Deserialize, Serialize};

/// One of the three joints the initialization drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Joint {
    /// Rotation about the vertical axis (C).
    Waist,
    /// Link L1's angle above the horizontal (A), moved by a pure shoulder rotation.
    Shoulder,
    /// Link L2's absolute angle (B), moved by a pure elbow rotation.
    Elbow,
}

impl Joint {
    /// All joints, in the order waist, shoulder, elbow.
    pub const ALL: [Joint; 3] = [Joint::Waist, Joint::Shoulder, Joint::Elbow];

    /// Lower-case name, as in files and messages.
    pub fn name(self) -> &'static str {
        match self {
            Joint::Waist => "waist",
            Joint::Shoulder => "shoulder",
            Joint::Elbow => "elbow",
        }
    }
}

impl std::fmt::Display for Joint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Joint angles in radians: waist C, shoulder A, elbow B (absolute, see the crate docs).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Joints {
    pub waist_rad: f64,
    pub shoulder_rad: f64,
    pub elbow_rad: f64,
}

impl Joints {
    pub fn new(waist_rad: f64, shoulder_rad: f64, elbow_rad: f64) -> Self {
        Self {
            waist_rad,
            shoulder_rad,
            elbow_rad,
        }
    }

    /// From degrees (the command line's and the files' unit).
    pub fn from_deg(waist_deg: f64, shoulder_deg: f64, elbow_deg: f64) -> Self {
        Self::new(
            waist_deg.to_radians(),
            shoulder_deg.to_radians(),
            elbow_deg.to_radians(),
        )
    }

    pub fn get(&self, joint: Joint) -> f64 {
        match joint {
            Joint::Waist => self.waist_rad,
            Joint::Shoulder => self.shoulder_rad,
            Joint::Elbow => self.elbow_rad,
        }
    }

    pub fn set(&mut self, joint: Joint, value_rad: f64) {
        match joint {
            Joint::Waist => self.waist_rad = value_rad,
            Joint::Shoulder => self.shoulder_rad = value_rad,
            Joint::Elbow => self.elbow_rad = value_rad,
        }
    }

    /// A single joint's motion of `delta_rad`, the others zero.
    pub fn along(joint: Joint, delta_rad: f64) -> Self {
        let mut j = Self::default();
        j.set(joint, delta_rad);
        j
    }

    /// This pose moved by a pure rotation of one joint (the others keep their
    /// absolute angles, as the report's pure shoulder and pure elbow rotations do).
    pub fn moved(mut self, joint: Joint, delta_rad: f64) -> Self {
        self.set(joint, self.get(joint) + delta_rad);
        self
    }

    pub fn is_finite(&self) -> bool {
        self.waist_rad.is_finite() && self.shoulder_rad.is_finite() && self.elbow_rad.is_finite()
    }
}

impl std::ops::Add for Joints {
    type Output = Joints;
    fn add(self, o: Joints) -> Joints {
        Joints::new(
            self.waist_rad + o.waist_rad,
            self.shoulder_rad + o.shoulder_rad,
            self.elbow_rad + o.elbow_rad,
        )
    }
}

impl std::ops::Sub for Joints {
    type Output = Joints;
    fn sub(self, o: Joints) -> Joints {
        Joints::new(
            self.waist_rad - o.waist_rad,
            self.shoulder_rad - o.shoulder_rad,
            self.elbow_rad - o.elbow_rad,
        )
    }
}

impl std::ops::Mul<f64> for Joints {
    type Output = Joints;
    fn mul(self, k: f64) -> Joints {
        Joints::new(
            self.waist_rad * k,
            self.shoulder_rad * k,
            self.elbow_rad * k,
        )
    }
}

/// Integer half-step counts, one per joint (the TeachMover's resolution).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash, Serialize, Deserialize)]
pub struct HalfSteps {
    pub waist: i64,
    pub shoulder: i64,
    pub elbow: i64,
}

impl HalfSteps {
    pub fn new(waist: i64, shoulder: i64, elbow: i64) -> Self {
        Self {
            waist,
            shoulder,
            elbow,
        }
    }

    pub fn get(&self, joint: Joint) -> i64 {
        match joint {
            Joint::Waist => self.waist,
            Joint::Shoulder => self.shoulder,
            Joint::Elbow => self.elbow,
        }
    }

    pub fn set(&mut self, joint: Joint, value: i64) {
        match joint {
            Joint::Waist => self.waist = value,
            Joint::Shoulder => self.shoulder = value,
            Joint::Elbow => self.elbow = value,
        }
    }

    /// A single joint's motion of `steps` half-steps, the others zero.
    pub fn along(joint: Joint, steps: i64) -> Self {
        let mut s = Self::default();
        s.set(joint, steps);
        s
    }
}

impl std::ops::Add for HalfSteps {
    type Output = HalfSteps;
    fn add(self, o: HalfSteps) -> HalfSteps {
        HalfSteps::new(
            self.waist + o.waist,
            self.shoulder + o.shoulder,
            self.elbow + o.elbow,
        )
    }
}

impl std::ops::Sub for HalfSteps {
    type Output = HalfSteps;
    fn sub(self, o: HalfSteps) -> HalfSteps {
        HalfSteps::new(
            self.waist - o.waist,
            self.shoulder - o.shoulder,
            self.elbow - o.elbow,
        )
    }
}
