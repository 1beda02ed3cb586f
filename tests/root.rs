//! Cross-crate tests: one test binary (`root`), one module per theme.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers fail loudly by design

mod cli;
mod compensation;
mod fast;
mod gpu;
mod hostile;
mod live;
mod record;
mod record_robust;
mod report;
mod sensor_cli;
mod sim;
mod study;
