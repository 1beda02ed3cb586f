//! The live rig (`--rig live`): the TeachMover on its serial port, with the `live`
//! feature. Without it a live run is refused before any port is opened.

use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use coincide_arm::Joints;
use coincide_engine::Rig;

use crate::sensor::SensorReport;
use crate::settings::Settings;
use crate::spec::LiveSpec;
use crate::Error;

#[cfg(feature = "live")]
/// The live rig on its ports: connected (the registers and the sensor read before any
/// motion), and its description.
pub(crate) fn live_rig(
    live: &LiveSpec,
    s: &Settings,
    start: Joints,
    stop: Arc<AtomicBool>,
) -> Result<(Box<dyn Rig>, SensorReport), Error> {
    use coincide_live::{LiveRig, Readout, SensorBoard, TeachMover};
    live.config.validate()?;
    let port_error = |what: &'static str, e: coincide_live::LinkError| match e.is_bad_input() {
        true => Error::NotATerminal {
            what,
            message: e.to_string(),
        },
        false => Error::Port {
            what,
            message: e.to_string(),
        },
    };
    let robot =
        TeachMover::open(&live.port, live.config.clone()).map_err(|e| port_error("--port", e))?;
    let readout = match &live.sensor_port {
        Some(p) => Readout::Board(
            SensorBoard::open(p, live.config.clone())
                .map_err(|e| port_error("--sensor-port", e))?,
        ),
        None => Readout::InputBit,
    };
    let report = SensorReport::Live {
        trigger_height_mm: s.engine.trigger_height_mm,
        d_mm: s.arm.l3_mm + s.engine.trigger_height_mm,
        port: live.port.clone(),
        sensor_port: live.sensor_port.clone(),
        readout: match &live.sensor_port {
            Some(p) => format!("sensor board on {p}"),
            None => format!(
                "@READ input bit {} ({})",
                live.config.sensor_bit,
                if live.config.sensor_active_high {
                    "high = fired"
                } else {
                    "low = fired"
                }
            ),
        },
        live: Box::new(live.config.clone()),
    };
    let mut rig = LiveRig::connect(
        s.arm.clone(),
        live.config.clone(),
        robot,
        readout,
        start,
        stop,
    )
    .map_err(|e| Error::Connect {
        port: live.port.clone(),
        message: e.to_string(),
    })?;
    let u = s.engine.start_uncertainty_deg;
    rig.set_start_uncertainty(Joints::from_deg(u[0], u[1], u[2]));
    Ok((Box::new(rig), report))
}

/// Refuses a live run: this build has no serial line.
#[cfg(not(feature = "live"))]
pub(crate) fn live_rig(
    _: &LiveSpec,
    _: &Settings,
    _: Joints,
    _: Arc<AtomicBool>,
) -> Result<(Box<dyn Rig>, SensorReport), Error> {
    Err(Error::NotBuilt {
        what: "--rig live",
        feature: "live",
    })
}
