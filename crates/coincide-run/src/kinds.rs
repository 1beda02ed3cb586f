//! The run's choices as plain enums (which rig, which sensor, where the edge model comes
//! from, what the engine reads of the sensor): data every other file of the crate may
//! name without depending on the code that acts on them.

use serde::{Deserialize, Serialize};

/// Which rig answers the engine's requests.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum RigKind {
    /// The report's model: continuous joints, the ideal sensor, exact crossings.
    #[default]
    Analytic,
    /// A simulated TeachMover: joints in integer half-steps (with --backlash and
    /// --missed-steps), the physical sensor over the target artwork (or --sensor ideal).
    Sim,
    /// A real TeachMover on the serial port --port (or `coincide emulate`'s), the sensor
    /// on an input bit or on the board at --sensor-port.
    Live,
}

impl RigKind {
    /// `analytic`, `sim` or `live`, as the JSON report and the recording name it.
    pub fn name(self) -> &'static str {
        match self {
            RigKind::Analytic => "analytic",
            RigKind::Sim => "sim",
            RigKind::Live => "live",
        }
    }

    /// A few words for the text report.
    pub fn describe(self) -> &'static str {
        match self {
            RigKind::Analytic => "analytic rig (continuous joints)",
            RigKind::Sim => "simulated rig (half-steps)",
            RigKind::Live => "live TeachMover",
        }
    }
}

/// The sensor a simulated arm carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum SensorKind {
    /// The report's ideal sensor: fires at h over white, releases over black.
    Ideal,
    /// The physical IR sensor (coincide-sensor) over the target artwork, calibrated to
    /// fire at h over the paper.
    Physical,
}

impl SensorKind {
    /// `ideal` or `physical`.
    pub fn name(self) -> &'static str {
        match self {
            SensorKind::Ideal => "ideal",
            SensorKind::Physical => "physical",
        }
    }
}

/// Where the engine's edge model comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Compensation {
    /// Computed from the sensor model for the configured sensor, artwork and paper
    /// (zero for the ideal sensor, which is the report's).
    #[default]
    Model,
    /// None: the engine assumes the report's ideal sensor.
    None,
    /// The settings' `engine.edge_model` as given (`--compensation FILE`).
    Given,
}

/// What the engine reads of the sensor.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum SignalUse {
    /// The trigger bit alone: each seek's switch taken half a step back (the report's
    /// sensor has no more).
    Bit,
    /// Where the rig reads the analog signal (a simulated physical sensor, a live
    /// robot's sensor board): each seek's switch located between the two half-steps
    /// that bracket it, where the signal crossed the trigger's threshold.
    #[default]
    Edges,
}

impl SignalUse {
    /// What a description written before the choice existed used: the bit alone.
    pub fn absent() -> Self {
        SignalUse::Bit
    }

    pub fn name(self) -> &'static str {
        match self {
            SignalUse::Bit => "bit",
            SignalUse::Edges => "edges",
        }
    }
}

impl Compensation {
    /// The compensation of a description written before there was one: none (the
    /// report's procedure, as it ran then).
    pub fn absent() -> Self {
        Compensation::None
    }

    pub fn name(self) -> &'static str {
        match self {
            Compensation::Model => "model",
            Compensation::None => "none",
            Compensation::Given => "file",
        }
    }
}
