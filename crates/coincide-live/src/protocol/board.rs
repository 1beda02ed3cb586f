//! The external sensor board: one query, one range-checked answer.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use coincide_arm::escape_text;
use serialport::SerialPort;

use super::port::{drain, open_port, read_line, write_all, Line};
use super::{LinkError, MAX_LINE_BYTES, STUCK_EPSILON_V};
use crate::LiveConfig;

/// The external sensor board on its own serial port. Protocol (one line each way, CR or
/// LF ended): the host sends `S`; the board answers `<signal in volts>,<0|1>` with 1 =
/// fired, e.g. `3.912,1`.
///
/// The driver distrusts the board as [`TeachMover`](super::TeachMover) does the controller:
/// - **Exactly one answer per query.** Any byte waiting before `S` is sent (or before
///   the rig's next motion, [`check_quiet`](Self::check_quiet)), or arriving within
///   `board_quiet_ms` after the answer, is unsolicited, extra or late:
///   [`LinkError::Violation`], and the run stops before the next motion.
/// - **Every field range-checked.** The signal must be finite and within the declared
///   range (`board_signal_min_v`..`board_signal_max_v`, 0–5 V by default); the bit 0
///   or 1.
/// - **The bit agrees with the signal.** With thresholds (`board_v_on`, `board_v_off`)
///   and the tolerance t (`board_bit_tolerance_v`): at or above V_on + t the bit must
///   read fired, below V_off − t released; in between (hysteresis) either.
/// - **A stuck signal is a dead sensor.** The bit changing while the signal moved less
///   than [`STUCK_EPSILON_V`] since the previous answer (a trigger changes state only as
///   its signal crosses a threshold); [`LiveRig`](crate::LiveRig) also refuses a signal
///   that stays put over a descent (`board_stuck_descent_mm`).
/// - **Bounded lines, waits and drains**, as on the arm's port.
///
/// An answer that fails a check is [`LinkError::BoardImpossible`]; a garbled or missing
/// one is retried after a drain, as a `@READ` is.
pub struct SensorBoard {
    port: Box<dyn SerialPort>,
    name: String,
    /// Boxed: it is most of the board's size, and a `Readout` holds the board.
    config: Box<LiveConfig>,
    buffer: Vec<u8>,
    stop: Arc<AtomicBool>,
    /// The last answer believed.
    last: Option<(f64, bool)>,
    /// Queries sent so far (`S` lines, repeats included).
    pub queries: u64,
}

impl std::fmt::Debug for SensorBoard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SensorBoard")
            .field("port", &self.name)
            .field("last", &self.last)
            .finish()
    }
}

/// Parses the board's `<volts>,<0|1>`.
pub(crate) fn parse_board(line: &str) -> Option<(f64, bool)> {
    let (v, f) = line.split_once(',')?;
    let v: f64 = v.trim().parse().ok()?;
    let fired = match f.trim() {
        "0" => false,
        "1" => true,
        _ => return None,
    };
    v.is_finite().then_some((v, fired))
}

/// Why an answer `(signal, fired)` cannot be believed after `last` (the previous one
/// believed), under `config`'s range, thresholds and tolerance; `None` if it can.
pub(crate) fn board_doubt(
    config: &LiveConfig,
    (v, fired): (f64, bool),
    last: Option<(f64, bool)>,
) -> Option<String> {
    let (lo, hi) = (config.board_signal_min_v, config.board_signal_max_v);
    if !v.is_finite() || v < lo || v > hi {
        return Some(format!(
            "the signal {v} V lies outside the board's declared range [{lo}, {hi}] V (`board_signal_min_v`, `board_signal_max_v`)"
        ));
    }
    let t = config.board_bit_tolerance_v;
    if let Some((on, off)) = config.board_thresholds() {
        if !fired && v >= on + t {
            return Some(format!(
                "the bit reads released with the signal at {v} V, at or above V_on {on} V + the tolerance {t} V (`board_v_on`, `board_bit_tolerance_v`): the bit contradicts its signal"
            ));
        }
        if fired && v < off - t {
            return Some(format!(
                "the bit reads fired with the signal at {v} V, below V_off {off} V − the tolerance {t} V (`board_v_off`, `board_bit_tolerance_v`): the bit contradicts its signal"
            ));
        }
    }
    if let Some((pv, pf)) = last {
        if pf != fired && (v - pv).abs() < STUCK_EPSILON_V {
            return Some(format!(
                "the bit changed to {} while the signal stayed at {v} V (it moved less than {STUCK_EPSILON_V} V since the previous answer, {pv} V): a trigger changes state only as its signal crosses a threshold, so the sensor is dead or stuck",
                if fired { "fired" } else { "released" }
            ));
        }
    }
    None
}

/// At most this many characters of unexpected text go into a message.
const SHOWN_CHARS: usize = 80;

impl SensorBoard {
    /// Parses one of the board's reply lines, `<volts>,<0|1>`: the signal (finite) and
    /// whether it fired; `None` for anything else (public for the fuzz target).
    pub fn parse_line(line: &str) -> Option<(f64, bool)> {
        parse_board(line)
    }

    /// Whether `config` believes the answer `(signal, fired)` after `last` (the
    /// previous answer believed): the range, the bit against the thresholds and the
    /// stuck-signal rule of [`SensorBoard`] (public for the fuzz target).
    pub fn believes(config: &LiveConfig, answer: (f64, bool), last: Option<(f64, bool)>) -> bool {
        board_doubt(config, answer, last).is_none()
    }

    pub fn open(path: &str, config: LiveConfig) -> Result<Self, LinkError> {
        let port = open_port(path, config.baud)?;
        Ok(Self::on(port, path, config))
    }

    /// The board on an open port (a pseudo-terminal, or an in-memory port in a test).
    pub fn on(port: Box<dyn SerialPort>, name: &str, config: LiveConfig) -> Self {
        Self {
            port,
            name: name.into(),
            config: Box::new(config),
            buffer: Vec::new(),
            stop: Arc::new(AtomicBool::new(false)),
            last: None,
            queries: 0,
        }
    }

    /// The flag that stops every wait (Ctrl-C), as [`TeachMover::set_stop`](super::TeachMover::set_stop).
    pub fn set_stop(&mut self, stop: Arc<AtomicBool>) {
        self.stop = stop;
    }

    /// The port's name, for messages.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The settings it checks against.
    pub fn config(&self) -> &LiveConfig {
        &self.config
    }

    /// Refuses any byte waiting on the line (`when`: "before the next motion", ...):
    /// the board speaks only to answer a query, so whatever is there is unsolicited,
    /// an extra line or a late one ([`LinkError::Violation`]). Does not wait.
    pub fn check_quiet(&mut self, when: &str) -> Result<(), LinkError> {
        let waiting = self.port.bytes_to_read().unwrap_or(0) as usize;
        if self.buffer.is_empty() && waiting == 0 {
            return Ok(());
        }
        // What it said, for the message: what is buffered and a bounded read of the
        // rest (it is there, so the read does not wait).
        let mut chunk = [0u8; MAX_LINE_BYTES];
        if waiting > 0 && self.buffer.len() < MAX_LINE_BYTES {
            let n = waiting.min(MAX_LINE_BYTES - self.buffer.len());
            if let Ok(got) = self.port.read(&mut chunk[..n]) {
                self.buffer.extend_from_slice(&chunk[..got]);
            }
        }
        let text = String::from_utf8_lossy(&self.buffer);
        let first: String = text
            .trim_start_matches(['\r', '\n'])
            .split(['\r', '\n'])
            .next()
            .unwrap_or("")
            .chars()
            .take(SHOWN_CHARS)
            .collect();
        let bytes = self.buffer.len() + waiting.saturating_sub(chunk.len().min(waiting));
        self.buffer.clear();
        Err(LinkError::Violation {
            port: self.name.clone(),
            why: format!("{} bytes the board sent unasked, {when}", bytes.max(1)),
            line: escape_text(&first),
        })
    }

    /// The signal (V) and the trigger state: one `S`, one answer, checked (see
    /// [`SensorBoard`]); a late or garbled answer is retried after a drain.
    pub fn query(&mut self) -> Result<(f64, bool), LinkError> {
        let mut last = String::new();
        let during = format!("waiting for the sensor board on {}", self.name);
        self.check_quiet("before the query")?;
        for attempt in 0..=self.config.retries {
            if attempt > 0 {
                let before = format!("a repeated query of the sensor board on {}", self.name);
                drain(self.port.as_mut(), &mut self.buffer, &self.stop, &before)?;
            }
            if self.stop.load(Ordering::SeqCst) {
                return Err(LinkError::Stopped {
                    during: during.clone(),
                });
            }
            self.queries += 1;
            write_all(self.port.as_mut(), b"S\r")?;
            let deadline = Instant::now() + self.config.reply_timeout(0);
            match read_line(
                self.port.as_mut(),
                &mut self.buffer,
                deadline,
                &self.stop,
                &during,
            )? {
                Line::Text(line) => match parse_board(&line) {
                    Some(r) => {
                        // Nothing may follow the answer.
                        if self.config.board_quiet_ms > 0 {
                            std::thread::sleep(Duration::from_millis(self.config.board_quiet_ms));
                        }
                        self.check_quiet(&format!("after its answer '{}'", escape_text(&line)))?;
                        if let Some(why) = board_doubt(&self.config, r, self.last) {
                            return Err(LinkError::BoardImpossible {
                                port: self.name.clone(),
                                reading: escape_text(&line),
                                why,
                            });
                        }
                        self.last = Some(r);
                        return Ok(r);
                    }
                    None => last = format!("garbled reply '{}'", escape_text(&line)),
                },
                Line::Timeout => last = "timed out".into(),
                Line::Overlong(n) => last = format!("{n} bytes without a well-formed line"),
            }
        }
        Err(LinkError::NoReply {
            command: format!("S (sensor board on {})", self.name),
            attempts: self.config.retries + 1,
            timeout_ms: self.config.reply_timeout_ms,
            last,
            baud: self.config.baud,
        })
    }
}
