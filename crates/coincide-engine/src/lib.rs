//! The initialization engine of Yang & Siegel (1987), and what it runs against.
//!
//! - `model`: the report's analytic map (equations 3-1 to 3-4), its fixed point, the
//!   elbow tolerance B_o and the collision prediction the engine's safety checks use.
//! - `engine`: the procedure as a state machine. It never does I/O: it emits
//!   [`Request`]s (read, move one joint, seek along one joint until the sensor changes
//!   state) and consumes [`Observation`]s, so the same engine runs against the analytic
//!   model, a stepped simulation, a recorded run or the live robot.
//! - `rig`: the [`Rig`] trait, the loop that connects an engine to a rig, and the
//!   analytic rig (continuous joints, the report's ideal sensor, exact crossings).
//! - `stepped`: the stepped rig (integer half-steps, backlash, missed steps); it plans
//!   each motion half-step by half-step and asks its [`PathSensor`] about the whole path
//!   at once (the ideal sensor here, the physical one from `coincide-sim`).
#![warn(unreachable_pub)]

mod engine;
mod model;
mod region;
mod rig;
mod stepped;

pub use engine::{
    Action, ConfigErrorText, EdgeModel, EdgeReport, Engine, EngineConfig, EngineError, Guard,
    Observation, Outcome, Phase, Request, Seek, SeekOutcome, Until, GUARD, SIGNAL_RISE,
};
pub use model::{from_vertical_rad, CycleState, Geometry, ModelError};
pub use region::{RegionPoint, StartRegion};
pub use rig::{run, AnalyticRig, Event, IdealSensor, Rig, RigError, RigStats, RunError};
pub use stepped::{Actuators, FacePose, IdealPathSensor, PathSensor, SteppedRig};
