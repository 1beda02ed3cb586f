//! The edge seeks' readings: retreats and rereads until an edge is read.

use super::{Action, EdgeReadings, EdgeReport, EdgeStep, Engine, EngineError, Phase, Until};

impl Engine {
    /// The seeks that find an edge the procedure fixes a joint on.
    fn is_edge_seek(phase: Phase) -> bool {
        matches!(
            phase,
            Phase::PreciseShoulderDown
                | Phase::PreciseElbowToHead
                | Phase::WaistShoulderDown
                | Phase::WaistFindLineA
                | Phase::Step1(_)
                | Phase::Step2(_)
        )
    }

    /// Takes the answer to an edge seek or a reread: either the next request of the
    /// readings, or, once the edge is read, the seek's phase to go on from (the accepted
    /// reading waits in `edge_register` for the fix). Other phases pass through.
    pub(super) fn read_edge(&mut self, phase: Phase) -> Result<EdgeStep, EngineError> {
        let samples = self.config.edge_samples.max(1);
        if Self::is_edge_seek(phase) {
            self.found(phase)?;
            let seek = self
                .last_seek
                .ok_or(EngineError::Protocol("an edge seek was never sent"))?;
            let reading = self.at_switch(seek.joint)?;
            if samples == 1 {
                self.edges.push(EdgeReport {
                    phase,
                    joint: seek.joint,
                    readings: 1,
                    spread_deg: 0.0,
                });
                return Ok(EdgeStep::Done(phase));
            }
            self.edge = Some(EdgeReadings {
                phase,
                seek,
                readings: vec![reading],
                last_spread: None,
            });
            return self.retreat(2).map(EdgeStep::Request);
        }
        let Phase::Reread(n) = phase else {
            return Ok(EdgeStep::Done(phase));
        };
        self.found(phase)?;
        let joint = self
            .edge
            .as_ref()
            .ok_or(EngineError::Protocol("a reread outside an edge reading"))?
            .seek
            .joint;
        let reading = self.at_switch(joint)?;
        let tolerance = self.config.edge_tolerance_deg.to_radians();
        let retries = self.config.edge_retries;
        let edge = self
            .edge
            .as_mut()
            .ok_or(EngineError::Protocol("a reread outside an edge reading"))?;
        edge.readings.push(reading);
        let count = edge.readings.len();
        if count < samples as usize {
            return self.retreat(n + 1).map(EdgeStep::Request);
        }
        let window = &edge.readings[count - samples as usize..];
        let (lo, hi) = window
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &r| {
                (lo.min(r), hi.max(r))
            });
        let spread = hi - lo;
        if spread <= tolerance + 1e-12 {
            let mean = window.iter().sum::<f64>() / f64::from(samples);
            let report = EdgeReport {
                phase: edge.phase,
                joint: edge.seek.joint,
                readings: n,
                spread_deg: spread.to_degrees(),
            };
            self.edge_register = Some((edge.seek.joint, mean));
            self.edge = None;
            self.edges.push(report);
            return Ok(EdgeStep::Done(report.phase));
        }
        let why = match edge.last_spread {
            Some(previous) if spread > previous + 1e-12 => {
                Some("the spread grew with the last retry")
            }
            _ if count >= (samples + retries) as usize => {
                Some("no retries left (engine.edge_retries)")
            }
            _ => None,
        };
        if let Some(why) = why {
            return Err(EngineError::EdgeUnrepeatable {
                phase: edge.phase,
                samples,
                readings: n,
                spread_deg: spread.to_degrees(),
                tolerance_deg: self.config.edge_tolerance_deg,
                why,
            });
        }
        edge.last_spread = Some(spread);
        self.retreat(n + 1).map(EdgeStep::Request)
    }

    /// Backs the joint of the edge being read off, against the seek's direction.
    fn retreat(&mut self, reading: u32) -> Result<Action, EngineError> {
        let seek = self
            .edge
            .as_ref()
            .ok_or(EngineError::Protocol("a retreat outside an edge reading"))?
            .seek;
        let back = -seek.delta_rad.signum() * self.config.edge_retreat_deg.to_radians();
        self.motion(Phase::Retreat(reading), seek.joint, back)
    }

    /// Seeks the edge being read again, from the side the first seek came from, at most
    /// twice the retreat.
    pub(super) fn reread(&mut self, reading: u32) -> Result<Action, EngineError> {
        let (phase, seek) = {
            let edge = self
                .edge
                .as_ref()
                .ok_or(EngineError::Protocol("a reread outside an edge reading"))?;
            (edge.phase, edge.seek)
        };
        let fired = self.last()?.fired;
        if fired == (seek.until == Until::Fired) {
            return Err(EngineError::EdgeNotCleared {
                phase,
                retreat_deg: self.config.edge_retreat_deg,
            });
        }
        let travel = 2.0 * seek.delta_rad.signum() * self.config.edge_retreat_deg.to_radians();
        self.seek(Phase::Reread(reading), seek.joint, travel, seek.until)
    }
}
