//! The optical reflection sensor of the report, modelled physically
//! (`shared/notes/sensor-physics.md`): an IR LED and a phototransistor side by side,
//! their axes crossing in front of the package; a cos^m emitter with a cutoff, a cos^k
//! receiver with a hard acceptance limit and a point or disk aperture; a Lambertian
//! surface with an optional specular lobe; ambient IR; tilt; and the electronics:
//! responsivity, load, dark current, seeded noise and a Schmitt trigger.
//!
//! This crate knows nothing of GPUs, files or ports. Surfaces come in through the
//! [`Surface`] trait; the flux is computed by the CPU reference integrator
//! ([`flux`]), double precision, accuracy first.
//!
//! Units: millimetres, watts, watts per steradian, volts, amperes, ohms.
#![warn(unreachable_pub)]

mod config;
mod curve;
mod electronics;
mod fast;
mod height;
mod integrate;
mod pose;
mod poses;
mod surface;

pub use coincide_fit::{FitOptions, Status as FitStatus};
pub use config::{
    Aperture, Calibration, Electronics, Emitter, Geometry, Optics, Receiver, SensorConfig, Specular,
};
pub use curve::{
    curve_peak_mm, fit_curve, model_curve_uw, uniform_card_flux_w, CurveError, CurveFit,
    CurveFitError, CurveFitSpec, CurvePoint, CurveQuadrature, CurveUnit, DistanceCurve, FitPoint,
    FittedModelParameter, ModelParameter,
};
pub use electronics::{Sensor, Trigger};
pub use fast::{
    BoxMean, FastFlux, FastFluxError, FastFluxLayout, InkBand, InkOutline, InkTile, KernelTable,
    PreparedInk, TablesAt,
};
pub use height::{HeightFix, UniformResponse};
pub use integrate::{
    brute_force_flux, flux, flux_many, flux_many_with, flux_with, footprint_mm, IntegratorSettings,
    PreparedPose,
};
pub use pose::{Package, SensorPose};
pub use poses::poses_near_the_outline;
pub use surface::{EdgeSurface, Surface, Uniform};
