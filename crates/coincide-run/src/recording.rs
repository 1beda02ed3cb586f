//! A run's recording (`--record FILE`): the HDF5 file of `coincide-record`, with the
//! `hdf5` feature. Without it a run records nothing, and asking for a recording is
//! refused before any work.

use std::path::Path;

use coincide_engine::Event;

use crate::sensor::SensorReport;
use crate::settings::Settings;
use crate::spec::RunSpec;
use crate::Error;

/// The JSON text of a part of a recording (its types cannot fail to serialize).
pub(crate) fn json<T: serde::Serialize>(value: &T) -> String {
    serde_json::to_string(value).unwrap_or_default()
}

/// A run being recorded: the file, and the first write error (after which nothing more
/// is written).
#[cfg(feature = "hdf5")]
pub(crate) struct RunRecording {
    recorder: coincide_record::Recorder,
    error: Option<coincide_record::RecordError>,
}

/// Without the `hdf5` feature no run is recorded.
#[cfg(not(feature = "hdf5"))]
pub(crate) enum RunRecording {}

#[cfg(feature = "hdf5")]
pub(crate) type Lock = coincide_record::RecordingLock;

#[cfg(not(feature = "hdf5"))]
pub(crate) enum Lock {}

#[cfg(feature = "hdf5")]
impl RunRecording {
    /// Takes the recording's path before any work: a second run recording to it is
    /// refused here, not after calibrating or moving.
    pub(crate) fn lock(path: Option<&Path>) -> Result<Option<Lock>, Error> {
        Ok(path.map(Lock::acquire).transpose()?)
    }

    /// Creates the file, its header written.
    pub(crate) fn create(
        lock: Lock,
        spec: &RunSpec,
        s: &Settings,
        sensor: &SensorReport,
    ) -> Result<Self, Error> {
        let target_json = json(&s.target);
        let header = coincide_record::Header {
            software: format!("coincide {}", env!("CARGO_PKG_VERSION")),
            rig: spec.rig.name().into(),
            sensor: spec.sensor.name().into(),
            seed: spec.seed,
            start_deg: spec.start_deg,
            arm_json: json(&s.arm),
            target_sha256: crate::sha256_hex(target_json.as_bytes()),
            target_json,
            engine_json: json(&s.engine),
            sensor_json: json(sensor),
            run_json: json(spec),
            artwork_sha256: sensor.artwork_sha256().to_owned(),
        };
        Ok(Self {
            recorder: coincide_record::Recorder::create_locked(lock, &header, &s.arm)?,
            error: None,
        })
    }

    /// Records a request and its answer; after a write error, nothing more.
    pub(crate) fn record(&mut self, ev: &Event) {
        if self.error.is_none() {
            self.error = self.recorder.record(ev).err();
        }
    }

    /// The first write error, if any.
    pub(crate) fn check(&mut self) -> Result<(), Error> {
        match self.error.take() {
            Some(e) => Err(e.into()),
            None => Ok(()),
        }
    }

    /// Finishes the file with the run's result: `status` (`ok` or `error`), the error's
    /// text, and the outcome's and summary's JSON.
    pub(crate) fn finish(
        self,
        status: &str,
        error: &str,
        outcome_json: &str,
        summary_json: &str,
    ) -> Result<(), Error> {
        self.recorder.finish(&coincide_record::RunResult {
            status: status.into(),
            error: error.into(),
            outcome_json: outcome_json.into(),
            summary_json: summary_json.into(),
        })?;
        Ok(())
    }
}

#[cfg(not(feature = "hdf5"))]
impl RunRecording {
    /// Refuses a recording: this build cannot write one.
    pub(crate) fn lock(path: Option<&Path>) -> Result<Option<Lock>, Error> {
        match path {
            Some(_) => Err(Error::NotBuilt {
                what: "--record",
                feature: "hdf5",
            }),
            None => Ok(None),
        }
    }

    pub(crate) fn create(
        lock: Lock,
        _: &RunSpec,
        _: &Settings,
        _: &SensorReport,
    ) -> Result<Self, Error> {
        match lock {}
    }

    pub(crate) fn record(&mut self, _: &Event) {
        match *self {}
    }

    pub(crate) fn check(&mut self) -> Result<(), Error> {
        match *self {}
    }

    pub(crate) fn finish(self, _: &str, _: &str, _: &str, _: &str) -> Result<(), Error> {
        match self {}
    }
}
