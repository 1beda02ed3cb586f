//! The live mode: the MICROBOT TeachMover on a serial port, and an emulator of it.
//!
//! - the protocol ([`TeachMover`], [`SensorBoard`]): `@STEP`, `@READ`, `@RESET` framed as in `shared/notes/teachmover.md`
//!   (upper-case ASCII, CR-ended, a status line per command), with timeouts, retries,
//!   resynchronisation and the lost-`@STEP` rule (read back before repeating); the
//!   external sensor board's line protocol.
//! - [`LiveRig`]: the engine's [`Rig`](coincide_engine::Rig) on the robot: seeks as small
//!   steps each followed by a read, its own limit and floor checks, no motion after an
//!   error or Ctrl-C.
//! - [`Emulator`]: the controller over a pseudo-terminal, the arm a stepped rig with the
//!   physical or ideal sensor, with injected faults.
#![warn(unreachable_pub)]

mod config;
#[cfg(feature = "serial")]
mod emulator;
#[cfg(feature = "serial")]
mod protocol;
#[cfg(feature = "serial")]
mod rig;

pub use config::LiveConfig;
#[cfg(feature = "serial")]
pub use emulator::{
    pty, Emulator, EmulatorReport, Faults, Hostile, HostileBoard, Pty, BOARD_FLOOD_LINES,
};
#[cfg(feature = "serial")]
pub use protocol::{LinkError, Reading, SensorBoard, TeachMover, STUCK_EPSILON_V};
#[cfg(feature = "serial")]
pub use rig::{LiveRig, Readout};
