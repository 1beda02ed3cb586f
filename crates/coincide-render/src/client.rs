//! A thread's handle on a backend shared in lockstep ([`crate::Lockstep`]), as
//! [`crate::FluxBackend::Lockstep`] holds it: it asks the shared backend through
//! [`Shared`], so that the backend's enum does not depend on the coordinator that holds
//! a backend.

use std::sync::Arc;

use coincide_sensor::{SensorConfig, SensorPose};

use crate::{AdapterSummary, RenderError};

/// What a handle asks of the backend it shares.
pub(crate) trait Shared: Send + Sync {
    /// The flux at `poses` over the shared backend's scene `scene`.
    fn flux(
        &self,
        scene: usize,
        config: &SensorConfig,
        poses: &[SensorPose],
    ) -> Result<Vec<f64>, RenderError>;
    /// How the shared backend evaluates scene `scene`, in words.
    fn method(&self, config: &SensorConfig, scene: usize) -> String;
    /// A handle is gone.
    fn leave(&self);
}

/// One thread's handle on a [`crate::Lockstep`] backend.
pub struct LockstepClient {
    pub(crate) shared: Arc<dyn Shared>,
    /// The shared backend's name and adapter.
    pub(crate) name: &'static str,
    pub(crate) adapter: Option<AdapterSummary>,
}

impl std::fmt::Debug for LockstepClient {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LockstepClient")
            .field("name", &self.name)
            .field("adapter", &self.adapter)
            .finish_non_exhaustive()
    }
}

impl LockstepClient {
    /// The flux at `poses` over scene `scene`, answered in the round that every client
    /// joins.
    pub fn flux(
        &self,
        scene: usize,
        config: &SensorConfig,
        poses: &[SensorPose],
    ) -> Result<Vec<f64>, RenderError> {
        self.shared.flux(scene, config, poses)
    }

    /// How the shared backend evaluates scene `scene`, in words.
    pub(crate) fn method(&self, config: &SensorConfig, scene: usize) -> String {
        self.shared.method(config, scene)
    }
}

impl Drop for LockstepClient {
    fn drop(&mut self) {
        // The round this client held up can close now.
        self.shared.leave();
    }
}
