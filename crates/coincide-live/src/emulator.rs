//! A TeachMover emulator: the protocol byte for byte over a serial port (a
//! pseudo-terminal in practice), the arm a [`SteppedRig`] in half-steps with its sensor,
//! and faults on demand.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use coincide_arm::{ArmConfig, Joint, Joints};
use coincide_engine::{Request, Rig, SteppedRig};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serialport::SerialPort;

use crate::protocol::{read_line, write_all};
use crate::LiveConfig;

/// Faults the emulator injects (all off by default).
#[derive(Debug, Clone, PartialEq)]
pub struct Faults {
    /// Every reply waits this long before it is sent (ms).
    pub delay_ms: u64,
    /// Probability that each reply byte is lost.
    pub drop_probability: f64,
    /// Probability that each reply byte is replaced by `#`.
    pub garble_probability: f64,
    /// After this many commands the controller stops answering (a silent line).
    pub silent_after: Option<u64>,
    /// After this many commands the emulator closes the line (a disconnect).
    pub disconnect_after: Option<u64>,
    /// Seed of the byte faults.
    pub seed: u64,
}

impl Default for Faults {
    fn default() -> Self {
        Self {
            delay_ms: 0,
            drop_probability: 0.0,
            garble_probability: 0.0,
            silent_after: None,
            disconnect_after: None,
            seed: 1,
        }
    }
}

/// How a [`serve`](Emulator::serve) ended.
#[derive(Debug, Clone, PartialEq)]
pub struct EmulatorReport {
    pub commands: u64,
    /// The arm's true pose at the end (work-space angles).
    pub truth: Joints,
    /// The motor registers at the end.
    pub counts: [i64; 6],
    pub why: String,
}

/// The emulated controller.
#[derive(Debug)]
pub struct Emulator {
    arm: ArmConfig,
    config: LiveConfig,
    rig: SteppedRig,
    counts: [i64; 6],
    fired: bool,
    /// A motion the arm could not survive stops it: every later `@STEP` is refused.
    crashed: Option<String>,
    faults: Faults,
    rng: ChaCha8Rng,
    commands: u64,
}

impl Emulator {
    /// An emulator of `rig` (its start pose is the power-on pose: registers 0), speaking
    /// with the signs and the sensor bit of `config`.
    pub fn new(arm: ArmConfig, config: LiveConfig, mut rig: SteppedRig, faults: Faults) -> Self {
        let fired = rig
            .execute(&Request::Read)
            .map(|o| o.fired)
            .unwrap_or(false);
        Self {
            arm,
            config,
            rig,
            counts: [0; 6],
            fired,
            crashed: None,
            rng: ChaCha8Rng::seed_from_u64(faults.seed),
            faults,
            commands: 0,
        }
    }

    pub fn truth(&self) -> Joints {
        self.rig.truth().unwrap_or_default()
    }

    /// The reply to one command line (without faults); `None` for an unknown command
    /// (the real controller ignores what it does not understand).
    pub fn answer(&mut self, line: &str) -> Option<String> {
        let line = line.trim();
        let (name, args) = line.split_once(' ').unwrap_or((line, ""));
        match name {
            "@READ" => {
                let bit = u32::from(self.fired == self.config.sensor_active_high)
                    << self.config.sensor_bit;
                let c = self.counts;
                Some(format!(
                    "0\r{},{},{},{},{},{},{}\r",
                    c[0], c[1], c[2], c[3], c[4], c[5], bit
                ))
            }
            "@RESET" => {
                self.counts = [0; 6];
                Some("0\r".into())
            }
            "@STEP" => Some(self.step(args)),
            "@CLOSE" | "@SET" | "@ARM" | "@DELAY" => Some("0\r".into()),
            _ => None,
        }
    }

    fn step(&mut self, args: &str) -> String {
        let v: Result<Vec<i64>, _> = args.split(',').map(|x| x.trim().parse::<i64>()).collect();
        let Ok(v) = v else {
            return "9\r".into();
        };
        if !(7..=8).contains(&v.len()) || !(0..=245).contains(&v[0]) {
            return "9\r".into();
        }
        if self.crashed.is_some() {
            return "2\r".into();
        }
        for (m, joint) in Joint::ALL.iter().enumerate() {
            let n = v[1 + m];
            if n == 0 {
                continue;
            }
            let half_steps = i64::from(self.config.motor_sign[m]) * n;
            let delta_rad = self.arm.half_steps_to_angle(*joint, half_steps);
            match self.rig.execute(&Request::Move {
                joint: *joint,
                delta_rad,
            }) {
                Ok(o) => self.fired = o.fired,
                Err(e) => {
                    self.crashed = Some(e.to_string());
                    return "2\r".into();
                }
            }
        }
        for m in 0..6 {
            self.counts[m] += v[1 + m];
        }
        "0\r".into()
    }

    /// The reply bytes with the byte faults applied.
    fn faulty(&mut self, reply: &str) -> Vec<u8> {
        let mut out = Vec::with_capacity(reply.len());
        for b in reply.bytes() {
            if self.faults.drop_probability > 0.0
                && self.rng.random_bool(self.faults.drop_probability)
            {
                continue;
            }
            if self.faults.garble_probability > 0.0
                && self.rng.random_bool(self.faults.garble_probability)
            {
                out.push(b'#');
            } else {
                out.push(b);
            }
        }
        out
    }

    /// The sensor board's answer: the signal and the trigger state.
    fn board_answer(&self) -> String {
        // Behind the report's ideal sensor (no analog of its own) the board reports the
        // light a real one would see: growing as 1/h² as the face comes down (1 V at
        // 8 mm), so that a descent's signal rises as with the physical sensor.
        let v = self.rig.signal_v().unwrap_or_else(|| {
            let h = self.arm.sensor_face(&self.truth()).height_mm.max(0.5);
            (8.0 / h).powi(2).min(5.0)
        });
        format!("{v:.6},{}\r", u8::from(self.fired))
    }

    fn report(&self, why: impl Into<String>) -> EmulatorReport {
        EmulatorReport {
            commands: self.commands,
            truth: self.truth(),
            counts: self.counts,
            why: why.into(),
        }
    }

    /// Serves `port` (and the sensor board on `board`) until `stop` is set, a
    /// disconnect is injected, or the line fails.
    pub fn serve(
        mut self,
        mut port: Box<dyn SerialPort>,
        mut board: Option<Box<dyn SerialPort>>,
        stop: Arc<AtomicBool>,
    ) -> EmulatorReport {
        let _ = port.set_timeout(Duration::from_millis(5));
        if let Some(b) = board.as_mut() {
            let _ = b.set_timeout(Duration::from_millis(5));
        }
        let mut line = Vec::new();
        let mut board_line = Vec::new();
        let poll = || Instant::now() + Duration::from_millis(5);
        while !stop.load(Ordering::SeqCst) {
            let text = match read_line(port.as_mut(), &mut line, poll()) {
                Ok(Some(text)) => text,
                Ok(None) => String::new(),
                Err(e) => return self.report(format!("the line failed: {e}")),
            };
            if !text.is_empty() {
                self.commands += 1;
                if self
                    .faults
                    .disconnect_after
                    .is_some_and(|n| self.commands > n)
                {
                    return self.report("disconnected (injected)");
                }
                let silent = self.faults.silent_after.is_some_and(|n| self.commands > n);
                if let Some(reply) = self.answer(&text).filter(|_| !silent) {
                    if self.faults.delay_ms > 0 {
                        let until = Instant::now() + Duration::from_millis(self.faults.delay_ms);
                        while Instant::now() < until && !stop.load(Ordering::SeqCst) {
                            std::thread::sleep(Duration::from_millis(2));
                        }
                    }
                    let bytes = self.faulty(&reply);
                    if let Err(e) = write_all(port.as_mut(), &bytes) {
                        return self.report(format!("the line failed: {e}"));
                    }
                }
            }
            if let Some(b) = board.as_mut() {
                match read_line(b.as_mut(), &mut board_line, poll()) {
                    Ok(Some(q)) if q == "S" => {
                        if let Err(e) = write_all(b.as_mut(), self.board_answer().as_bytes()) {
                            return self.report(format!("the sensor board line failed: {e}"));
                        }
                    }
                    Ok(_) => {}
                    Err(e) => return self.report(format!("the sensor board line failed: {e}")),
                }
            }
        }
        self.report("stopped")
    }
}

/// A pseudo-terminal pair: the emulator's end, and the device path a client opens.
pub struct Pty {
    pub master: Box<dyn SerialPort>,
    /// The client's end, held open so that the line stays up between clients.
    pub slave: Box<dyn SerialPort>,
    pub path: String,
}

impl std::fmt::Debug for Pty {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Pty").field("path", &self.path).finish()
    }
}

/// Opens a pseudo-terminal pair.
pub fn pty() -> Result<Pty, String> {
    let (master, slave) =
        serialport::TTYPort::pair().map_err(|e| format!("cannot open a pseudo-terminal: {e}"))?;
    let path = slave
        .name()
        .ok_or_else(|| "the pseudo-terminal has no device path".to_string())?;
    Ok(Pty {
        master: Box::new(master),
        slave: Box::new(slave),
        path,
    })
}
