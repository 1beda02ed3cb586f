//! The fast CPU method's state: its kernel tables, built once per sensor configuration
//! a backend is asked about.

use std::sync::Arc;

use coincide_sensor::{FastFlux, SensorConfig};

/// Face heights the fast method's tables cover (mm); beyond them the reference answers.
pub const FAST_HEIGHTS_MM: (f64, f64) = (1.0, 64.0);

/// The fast CPU method: its tables, built once per sensor configuration it is asked
/// about (a study's sweep asks about a few).
#[derive(Default, Clone)]
pub struct FastCpu {
    tables: Vec<(SensorConfig, Arc<FastFlux>)>,
}

impl std::fmt::Debug for FastCpu {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FastCpu")
            .field("configurations", &self.tables.len())
            .finish()
    }
}

/// Tables kept for this many sensor configurations at once.
pub(crate) const KEPT_CONFIGURATIONS: usize = 4;

impl FastCpu {
    /// The tables for `config`; `None` where the fast method does not hold for it.
    pub(crate) fn tables(&mut self, config: &SensorConfig) -> Option<Arc<FastFlux>> {
        if let Some((_, t)) = self.tables.iter().find(|(c, _)| c == config) {
            return Some(t.clone());
        }
        let t = Arc::new(FastFlux::new(config, FAST_HEIGHTS_MM.0, FAST_HEIGHTS_MM.1).ok()?);
        if self.tables.len() == KEPT_CONFIGURATIONS {
            self.tables.remove(0);
        }
        self.tables.push((config.clone(), t.clone()));
        Some(t)
    }
}
