//! The arm model: a waist, a shoulder and an elbow, with the wrist held vertical, and the
//! wrist's roll, which turns the sensor package about the hand's vertical axis.
//!
//! Conventions (those of the Yang & Siegel report, `shared/paper/`):
//!
//! - **A** (`shoulder_rad`) is the angle of link L1 above the horizontal.
//! - **B** (`elbow_rad`) is the *absolute* angle of link L2 from the forward horizontal,
//!   counter-clockwise seen with the arm reaching to the right, so a forearm pointing
//!   straight down is at 270°. A pure shoulder rotation changes A and keeps B; a pure
//!   elbow rotation changes B alone. This is also how the TeachMover's motors couple:
//!   motor 2 sets A, motor 3 sets B.
//! - **C** (`waist_rad`) is the waist angle about the vertical axis, counter-clockwise seen
//!   from above, from the world x axis.
//! - In the arm's plane, `radial_mm` (the report's X) is the horizontal distance from the
//!   waist axis and `height_mm` (the report's Y) the height above the work surface.
//!
//! Lengths are millimetres, angles radians inside; degrees appear only in files and on
//! the command line, and half-steps are integers.
#![warn(unreachable_pub)]

mod config;
pub mod exact;
mod files;
mod joints;
mod kinematics;
mod text;

pub use config::{
    check_positive, display_number, load_validated, to_toml_string, ArmConfig, ConfigError,
    HalfStepsPerRad, JointLimits, WristConfig, HALF_STEPS_PER_RAD_RANGE, MAX_LENGTH_MM,
    MAX_MOUNT_OFFSET_MM, MAX_SETTINGS_BYTES,
};
pub use files::{
    check_input_file, file_kind, open_input_file, open_lock_file, process_ending, read_input_file,
    remove_temp_files, TempPath,
};
pub use joints::{HalfSteps, Joint, Joints};
pub use kinematics::{lowest_sin, LimitError, PackagePose, PlanePoint, RollLimitError};
pub use text::{check_text, escape_bytes, escape_controls, escape_text, is_unsafe_char};

/// Wraps an angle into (-π, π].
pub fn wrap_pi(angle_rad: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut a = angle_rad % two_pi;
    if a <= -std::f64::consts::PI {
        a += two_pi;
    } else if a > std::f64::consts::PI {
        a -= two_pi;
    }
    a
}

/// Wraps an angle in degrees into [0, 360), the report's convention for B.
pub fn wrap_360_deg(angle_deg: f64) -> f64 {
    let a = angle_deg.rem_euclid(360.0);
    if a >= 360.0 {
        0.0
    } else {
        a
    }
}
