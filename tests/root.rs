//! Cross-crate tests: one test binary (`root`), one module per theme.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers fail loudly by design

mod calibrate;
mod cli;
mod compensation;
mod fast;
mod files;
mod gpu;
mod hostile;
mod layout;
mod live;
mod presets;
mod record;
mod record_robust;
mod report;
mod roundtrip;
mod safe_output;
mod sensor_cli;
mod sim;
mod study;
mod truth;
