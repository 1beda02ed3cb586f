//! The TeachMover's serial protocol: `@STEP`, `@READ`, `@RESET`, each ended by CR, each
//! answered by a status line (`@READ` then by a line of six counts and the input word),
//! with timeouts, retries and resynchronisation.
//!
//! A `@STEP` whose reply is lost is never simply sent again: the registers are read
//! back first, and the step is repeated only if they show it was not made.

use std::io::IsTerminal;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use coincide_arm::escape_text;
use serialport::{ClearBuffer, SerialPort};

use crate::LiveConfig;

/// How many times in a row the same registers must be read, where they are not what the
/// driver expects, before they are believed (and the run stops): two lost digits alike in
/// two readings are rare; in three, rarer still.
pub(crate) const CONFIRMATIONS: u32 = 3;

/// The longest reply line believed (bytes): `@READ`'s line of six counts and the input
/// word is under 160 bytes; a longer one is garbled (a lost line end, or noise).
pub(crate) const MAX_LINE_BYTES: usize = 256;
/// The most bytes a wait for one reply line consumes, empty lines included, before it
/// gives up on the line as garbled: a stream of line ends must not hold it for ever.
pub(crate) const MAX_REPLY_BYTES: usize = 4096;
/// A drain (the input flushed before a resynchronisation) ends once the line has been
/// quiet for the port's read timeout (20 ms); a line that does not fall silent within
/// this many bytes ...
pub(crate) const MAX_DRAIN_BYTES: usize = 1024;
/// ... or this long (ms) is an error, not an endless drain.
pub(crate) const MAX_DRAIN_MS: u64 = 1000;

/// A signal that moved less than this (V) between two readings did not move: the board
/// prints six decimals (1 µV), so an honest trigger that changed state shows its signal
/// crossing a threshold by at least that.
pub const STUCK_EPSILON_V: f64 = 1e-6;

/// What went wrong on the link. Every variant says what was sent and what came back;
/// text that came from a device is escaped ([`escape_text`]: control characters as
/// `\x1b`), so a reply cannot drive the user's terminal.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum LinkError {
    #[error("cannot open {port}: {message}")]
    Open { port: String, message: String },
    #[error("{port} is {what}, not a terminal: give the TeachMover's serial device (e.g. /dev/ttyUSB0) or the path `coincide emulate` prints")]
    NotATerminal { port: String, what: String },
    #[error("no well-formed reply to '{command}' after {attempts} attempts of {timeout_ms} ms each (last: {last}); check the cable, the baud rate ({baud}) and that the controller is on")]
    NoReply {
        command: String,
        attempts: u32,
        timeout_ms: u64,
        last: String,
        baud: u32,
    },
    #[error("the controller answered '{command}' with status {code} (0 or 1 is done)")]
    Status { command: String, code: i64 },
    #[error("the serial line was disconnected ({message})")]
    Disconnected { message: String },
    #[error("after a lost reply to '{command}' the registers read {counts}, so the arm is not where it should be")]
    Unexpected { command: String, counts: String },
    #[error("impossible answer to '{command}' {after}: '{reading}' ({why}); the controller cannot be trusted: check the baud rate, the cable and that the port is the TeachMover's")]
    Impossible {
        command: String,
        /// The motion it followed, for the message.
        after: String,
        reading: String,
        why: String,
    },
    #[error("the registers read {read:?} (motor counts) {after}, but the steps commanded put them at {expected:?} (slack ±{slack} half-steps, `register_slack_half_steps`): the controller did not move as commanded")]
    Disagree {
        after: String,
        expected: [i64; 6],
        read: [i64; 6],
        slack: u32,
    },
    #[error("refused '{command}': it would take the registers to {target:?}, past ±{limit} half-steps (`register_limit_half_steps`), which no TeachMover motor can reach")]
    BeyondRange {
        command: String,
        target: [i64; 6],
        limit: u32,
    },
    #[error("the line did not fall silent while {during}: {bytes} bytes within {ms} ms (at most {MAX_DRAIN_BYTES} bytes or {MAX_DRAIN_MS} ms are drained); check the baud rate and that nothing else writes to the port")]
    Flood {
        during: String,
        bytes: usize,
        ms: u64,
    },
    #[error("impossible answer from the sensor board on {port}: '{reading}' ({why}); the board cannot be trusted: check its wiring, the baud rate and that the port is the board's")]
    BoardImpossible {
        port: String,
        /// The reply line, escaped.
        reading: String,
        why: String,
    },
    #[error("protocol violation on {port}: {why} (first: '{line}'); only one answer per query is believed: check that nothing else writes to the port and that it is the sensor board's")]
    Violation {
        port: String,
        why: String,
        /// The start of the unexpected text, escaped.
        line: String,
    },
    #[error("stopped by the operator (Ctrl-C) while {during}")]
    Stopped { during: String },
}

impl LinkError {
    /// Whether the caller's input was at fault (a port that is not a terminal), not the
    /// link.
    pub fn is_bad_input(&self) -> bool {
        matches!(self, LinkError::NotATerminal { .. })
    }
}

/// One `@READ`: the six position registers (motor counts since the last reset) and the
/// input word.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Reading {
    pub counts: [i64; 6],
    pub input: u32,
}

/// Why one attempt failed.
#[derive(Debug)]
enum Attempt {
    Timeout(String),
    Garbled(String),
    Fatal(Box<LinkError>),
}

/// Parses a status line: one integer alone on its line (a line with more is a garbled
/// merge of two, since the protocol has no checksum).
fn status(line: &str) -> Option<i64> {
    line.trim().parse().ok()
}

impl Reading {
    /// Parses a `@READ` reply line, `k1,k2,k3,k4,k5,k6,i` (six counts and the input
    /// word, 0 to 0xFFFF); `None` for anything else (the driver's parser, public for the
    /// fuzz target).
    pub fn parse(line: &str) -> Option<Self> {
        parse_counts(line)
    }
}

/// Parses `k1,k2,k3,k4,k5,k6,i`.
pub(crate) fn parse_counts(line: &str) -> Option<Reading> {
    let v: Vec<i64> = line
        .split(',')
        .map(|x| x.trim().parse::<i64>())
        .collect::<Result<_, _>>()
        .ok()?;
    if v.len() != 7 || !(0..=0xFFFF).contains(&v[6]) {
        return None;
    }
    Some(Reading {
        counts: [v[0], v[1], v[2], v[3], v[4], v[5]],
        input: v[6] as u32,
    })
}

/// Whether every register of `a` lies within `slack` of `b`.
fn within(a: &[i64; 6], b: &[i64; 6], slack: u32) -> bool {
    a.iter()
        .zip(b)
        .all(|(x, y)| x.abs_diff(*y) <= u64::from(slack))
}

/// The TeachMover on a serial port.
pub struct TeachMover {
    port: Box<dyn SerialPort>,
    name: String,
    config: LiveConfig,
    /// The registers as last read.
    counts: Option<[i64; 6]>,
    /// The registers the steps acknowledged so far put them at: the first reading plus
    /// every step made. Readings must agree with it within the slack.
    expected: Option<[i64; 6]>,
    /// A step sent whose outcome is unknown (its reply lost, then the link failed): the
    /// registers it would leave.
    in_flight: Option<[i64; 6]>,
    /// The last motion sent, for messages.
    last_motion: Option<String>,
    buffer: Vec<u8>,
    stop: Arc<AtomicBool>,
    /// Round trips so far.
    pub round_trips: u64,
    /// `@STEP` commands sent so far (repeats included, and one whose sending failed).
    pub steps_sent: u64,
}

impl std::fmt::Debug for TeachMover {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TeachMover")
            .field("port", &self.name)
            .field("counts", &self.counts)
            .field("expected", &self.expected)
            .finish()
    }
}

/// Refuses a path that is not a terminal before the serial library touches it (a FIFO,
/// a regular file, a directory, `/dev/null`): opening one with the terminal settings
/// fails with a message that does not say so, or blocks.
fn check_terminal(path: &str) -> Result<(), LinkError> {
    use std::os::unix::fs::{FileTypeExt, OpenOptionsExt};
    let not = |what: &str| LinkError::NotATerminal {
        port: path.into(),
        what: what.into(),
    };
    let kind = match std::fs::metadata(path) {
        Ok(m) => m.file_type(),
        // Missing or unreadable: the serial library's own message says which.
        Err(_) => return Ok(()),
    };
    if kind.is_dir() {
        return Err(not("a directory"));
    }
    if kind.is_fifo() {
        return Err(not("a FIFO"));
    }
    if kind.is_socket() {
        return Err(not("a socket"));
    }
    if kind.is_file() {
        return Err(not("a regular file"));
    }
    if kind.is_block_device() {
        return Err(not("a block device"));
    }
    if kind.is_char_device() {
        // Non-blocking and without becoming the controlling terminal, as the serial
        // library opens it: a serial port without carrier would block a plain open.
        let file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .custom_flags(libc::O_NOCTTY | libc::O_NONBLOCK)
            .open(path);
        if let Ok(f) = file {
            if !f.is_terminal() {
                return Err(not("a character device that is not a terminal"));
            }
        }
    }
    Ok(())
}

/// Opens a serial port at 8N1, no flow control.
pub(crate) fn open_port(path: &str, baud: u32) -> Result<Box<dyn SerialPort>, LinkError> {
    check_terminal(path)?;
    serialport::new(path, baud)
        .data_bits(serialport::DataBits::Eight)
        .parity(serialport::Parity::None)
        .stop_bits(serialport::StopBits::One)
        .flow_control(serialport::FlowControl::None)
        .timeout(Duration::from_millis(20))
        .open()
        .map_err(|e| LinkError::Open {
            port: path.into(),
            message: e.to_string(),
        })
}

/// One wait for a line.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) enum Line {
    /// A non-empty line, trimmed.
    Text(String),
    /// The deadline passed.
    Timeout,
    /// Over [`MAX_LINE_BYTES`] without a line end, or [`MAX_REPLY_BYTES`] consumed
    /// without a non-empty line: the bytes so far are dropped.
    Overlong(usize),
}

/// Reads bytes into `buffer` until a CR or LF ends a non-empty line, `deadline`, or the
/// byte bounds; `stop` is honoured within the port's read timeout.
pub(crate) fn read_line(
    port: &mut dyn SerialPort,
    buffer: &mut Vec<u8>,
    deadline: Instant,
    stop: &AtomicBool,
    during: &str,
) -> Result<Line, LinkError> {
    let mut consumed = 0usize;
    loop {
        if let Some(end) = buffer.iter().position(|b| *b == b'\r' || *b == b'\n') {
            let line: Vec<u8> = buffer.drain(..=end).collect();
            consumed += line.len();
            let text = String::from_utf8_lossy(&line[..line.len() - 1])
                .trim()
                .to_string();
            if std::env::var_os("COINCIDE_TRACE_SERIAL").is_some() {
                eprintln!("serial< {}", coincide_arm::escape_text(&text));
            }
            if line.len() > MAX_LINE_BYTES {
                return Ok(Line::Overlong(line.len()));
            }
            if !text.is_empty() {
                return Ok(Line::Text(text));
            }
            if consumed > MAX_REPLY_BYTES {
                return Ok(Line::Overlong(consumed));
            }
            continue;
        }
        if buffer.len() > MAX_LINE_BYTES {
            let n = buffer.len();
            buffer.clear();
            return Ok(Line::Overlong(consumed + n));
        }
        if stop.load(Ordering::SeqCst) {
            return Err(LinkError::Stopped {
                during: during.into(),
            });
        }
        if Instant::now() >= deadline {
            return Ok(Line::Timeout);
        }
        let mut chunk = [0u8; 64];
        match port.read(&mut chunk) {
            Ok(0) => {
                return Err(LinkError::Disconnected {
                    message: "end of file".into(),
                })
            }
            Ok(n) => buffer.extend_from_slice(&chunk[..n]),
            Err(e)
                if e.kind() == std::io::ErrorKind::TimedOut
                    || e.kind() == std::io::ErrorKind::Interrupted
                    || e.kind() == std::io::ErrorKind::WouldBlock => {}
            Err(e) => {
                return Err(LinkError::Disconnected {
                    message: e.to_string(),
                })
            }
        }
    }
}

/// Drops whatever the line holds: a late or partial reply. Ends once the line has been
/// quiet for the port's read timeout; a line that keeps talking past
/// [`MAX_DRAIN_BYTES`] or [`MAX_DRAIN_MS`] is [`LinkError::Flood`].
pub(crate) fn drain(
    port: &mut dyn SerialPort,
    buffer: &mut Vec<u8>,
    stop: &AtomicBool,
    during: &str,
) -> Result<(), LinkError> {
    buffer.clear();
    let _ = port.clear(ClearBuffer::Input);
    let clock = Instant::now();
    let mut bytes = 0usize;
    let mut sink = [0u8; 256];
    loop {
        if stop.load(Ordering::SeqCst) {
            return Err(LinkError::Stopped {
                during: during.into(),
            });
        }
        match port.read(&mut sink) {
            Ok(0) => break,
            Ok(n) => bytes += n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            // Quiet for the read timeout (or the line failed: the next read says so).
            Err(_) => break,
        }
        let ms = clock.elapsed().as_millis() as u64;
        if bytes > MAX_DRAIN_BYTES || ms > MAX_DRAIN_MS {
            return Err(LinkError::Flood {
                during: during.into(),
                bytes,
                ms,
            });
        }
    }
    buffer.clear();
    Ok(())
}

pub(crate) fn write_all(port: &mut dyn SerialPort, bytes: &[u8]) -> Result<(), LinkError> {
    port.write_all(bytes)
        .and_then(|()| port.flush())
        .map_err(|e| LinkError::Disconnected {
            message: e.to_string(),
        })
}

/// How a reading compares with the registers it may show.
enum Match {
    /// The candidate at this index.
    Candidate(usize),
    /// None of them.
    Neither,
}

impl TeachMover {
    /// The TeachMover on the serial port at `path`.
    pub fn open(path: &str, config: LiveConfig) -> Result<Self, LinkError> {
        let port = open_port(path, config.baud)?;
        Ok(Self::on(port, path, config))
    }

    /// The TeachMover on an open port.
    pub fn on(port: Box<dyn SerialPort>, name: &str, config: LiveConfig) -> Self {
        Self {
            port,
            name: name.into(),
            config,
            counts: None,
            expected: None,
            in_flight: None,
            last_motion: None,
            buffer: Vec::new(),
            stop: Arc::new(AtomicBool::new(false)),
            round_trips: 0,
            steps_sent: 0,
        }
    }

    /// The flag that stops every wait (Ctrl-C): set, the next check (within 20 ms)
    /// ends the command with [`LinkError::Stopped`].
    pub fn set_stop(&mut self, stop: Arc<AtomicBool>) {
        self.stop = stop;
    }

    /// The registers as last read.
    pub fn counts(&self) -> Option<[i64; 6]> {
        self.counts
    }

    /// The registers the acknowledged steps put them at (the first reading plus every
    /// step made), and a step whose outcome is unknown: the registers it would leave.
    pub fn belief(&self) -> (Option<[i64; 6]>, Option<[i64; 6]>) {
        (self.expected, self.in_flight)
    }

    fn after_motion(&self) -> String {
        match &self.last_motion {
            Some(m) => format!("after '{m}'"),
            None => "before any motion".into(),
        }
    }

    fn check_stop(&self, during: &str) -> Result<(), LinkError> {
        if self.stop.load(Ordering::SeqCst) {
            return Err(LinkError::Stopped {
                during: during.into(),
            });
        }
        Ok(())
    }

    fn send(&mut self, command: &str) -> Result<(), LinkError> {
        self.check_stop(&format!("about to send '{command}'"))?;
        self.round_trips += 1;
        if std::env::var_os("COINCIDE_TRACE_SERIAL").is_some() {
            eprintln!("serial> {command}   (expecting {:?})", self.expected);
        }
        write_all(self.port.as_mut(), format!("{command}\r").as_bytes())
    }

    /// Drops whatever is buffered: a late or partial reply (bounded, see [`drain`]).
    fn flush_input(&mut self, before: &str) -> Result<(), LinkError> {
        let during = format!("draining the input before {before}");
        drain(self.port.as_mut(), &mut self.buffer, &self.stop, &during)
    }

    /// Waits for one reply line.
    fn reply_line(
        &mut self,
        command: &str,
        timeout: Duration,
        what: &str,
    ) -> Result<String, Attempt> {
        let deadline = Instant::now() + timeout;
        let during = format!("waiting for the reply to '{command}'");
        match read_line(
            self.port.as_mut(),
            &mut self.buffer,
            deadline,
            &self.stop,
            &during,
        ) {
            Ok(Line::Text(t)) => Ok(t),
            Ok(Line::Timeout) => Err(Attempt::Timeout(what.into())),
            Ok(Line::Overlong(n)) => Err(Attempt::Garbled(format!(
                "{n} bytes without a well-formed line"
            ))),
            Err(e) => Err(Attempt::Fatal(Box::new(e))),
        }
    }

    /// Waits for a status line, then checks it.
    fn expect_status(&mut self, command: &str, timeout: Duration) -> Result<(), Attempt> {
        let line = self.reply_line(command, timeout, "nothing")?;
        match status(&line) {
            Some(0 | 1) => Ok(()),
            Some(code) => Err(Attempt::Fatal(Box::new(LinkError::Status {
                command: command.into(),
                code,
            }))),
            None => Err(Attempt::Garbled(escape_text(&line))),
        }
    }

    fn read_once(&mut self) -> Result<Reading, Attempt> {
        self.send("@READ")
            .map_err(|e| Attempt::Fatal(Box::new(e)))?;
        let timeout = self.config.reply_timeout(0);
        self.expect_status("@READ", timeout)?;
        let line = self.reply_line("@READ", timeout, "a status line, then nothing")?;
        let reading = parse_counts(&line).ok_or_else(|| Attempt::Garbled(escape_text(&line)))?;
        // No register can pass a motor's travel: a reading beyond is not line noise
        // (a lost byte only shortens a number) but a controller not to be trusted.
        let limit = self.config.register_limit_half_steps;
        if let Some((m, c)) = reading
            .counts
            .iter()
            .enumerate()
            .find(|(_, c)| c.unsigned_abs() > u64::from(limit))
        {
            return Err(Attempt::Fatal(Box::new(LinkError::Impossible {
                command: "@READ".into(),
                after: self.after_motion(),
                reading: escape_text(&line),
                why: format!(
                    "motor {} reads {c} half-steps, past the ±{limit} any TeachMover motor can reach (`register_limit_half_steps`)",
                    m + 1
                ),
            })));
        }
        Ok(reading)
    }

    fn no_reply(&self, command: &str, attempts: u32, last: String) -> LinkError {
        LinkError::NoReply {
            command: command.into(),
            attempts,
            timeout_ms: self.config.reply_timeout_ms,
            last,
            baud: self.config.baud,
        }
    }

    /// Which of `candidates` a reading shows: an exact match first, else the only one
    /// within the slack.
    fn classify(&self, counts: &[i64; 6], candidates: &[[i64; 6]]) -> Option<Match> {
        if let Some(i) = candidates.iter().position(|c| c == counts) {
            return Some(Match::Candidate(i));
        }
        let slack = self.config.register_slack_half_steps;
        let close: Vec<usize> = (0..candidates.len())
            .filter(|i| within(counts, &candidates[*i], slack))
            .collect();
        match close[..] {
            [] => Some(Match::Neither),
            [i] => Some(Match::Candidate(i)),
            // Within the slack of several: it cannot tell.
            _ => None,
        }
    }

    /// `@READ`, retried after a resynchronisation when the reply is late or garbled,
    /// expecting the registers at one of `candidates` (any, where empty).
    ///
    /// The protocol has no checksum, and a lost byte can leave a line that parses with
    /// other numbers (`88` read as `8`). A reading that shows none of the candidates is
    /// read again; the same registers read [`CONFIRMATIONS`] times in a row are
    /// believed, and then they are an error ([`LinkError::Disagree`]) where
    /// `candidates` is not empty. At least that many attempts are made, whatever
    /// `retries`.
    fn read_expecting(
        &mut self,
        candidates: &[[i64; 6]],
        after: &str,
    ) -> Result<(Reading, Option<usize>), LinkError> {
        let mut last = String::new();
        // The last well-formed reading, where it showed none of the candidates, and how
        // many times in a row it was read.
        let mut doubted: Option<([i64; 6], u32)> = None;
        let attempts = (self.config.retries + 2).max(CONFIRMATIONS);
        for attempt in 0..attempts {
            if attempt > 0 {
                self.flush_input("a repeated '@READ'")?;
            }
            match self.read_once() {
                Ok(r) if candidates.is_empty() => {
                    self.counts = Some(r.counts);
                    return Ok((r, None));
                }
                Ok(r) => match self.classify(&r.counts, candidates) {
                    Some(Match::Candidate(i)) => {
                        self.counts = Some(r.counts);
                        return Ok((r, Some(i)));
                    }
                    Some(Match::Neither)
                        if doubted.is_some_and(|(d, n)| d == r.counts && n + 1 >= CONFIRMATIONS) =>
                    {
                        self.counts = Some(r.counts);
                        return Err(LinkError::Disagree {
                            after: after.into(),
                            expected: candidates[candidates.len() - 1],
                            read: r.counts,
                            slack: self.config.register_slack_half_steps,
                        });
                    }
                    Some(Match::Neither) => {
                        last = format!(
                            "registers {:?}, not the expected {:?}",
                            r.counts,
                            candidates[candidates.len() - 1]
                        );
                        doubted = match doubted {
                            Some((d, n)) if d == r.counts => Some((d, n + 1)),
                            _ => Some((r.counts, 1)),
                        };
                    }
                    None => {
                        return Err(LinkError::Impossible {
                            command: "@READ".into(),
                            after: after.into(),
                            reading: format!("{:?}", r.counts),
                            why: format!(
                                "within the slack (±{} half-steps) of both {candidates:?}, so it cannot tell whether the step was made",
                                self.config.register_slack_half_steps
                            ),
                        })
                    }
                },
                Err(Attempt::Fatal(e)) => return Err(*e),
                Err(Attempt::Timeout(s)) => last = format!("timed out after {s}"),
                Err(Attempt::Garbled(s)) => last = format!("garbled reply '{s}'"),
            }
        }
        Err(self.no_reply("@READ", attempts, last))
    }

    /// `@READ`: the registers and the input word. Once the registers are known, every
    /// reading must show what the steps commanded since put them at, within
    /// `register_slack_half_steps` ([`LinkError::Disagree`] otherwise), and none may pass
    /// `register_limit_half_steps` ([`LinkError::Impossible`]).
    pub fn read(&mut self) -> Result<Reading, LinkError> {
        let after = self.after_motion();
        match self.expected {
            Some(e) => Ok(self.read_expecting(&[e], &after)?.0),
            None => {
                let (r, _) = self.read_expecting(&[], &after)?;
                self.expected = Some(r.counts);
                Ok(r)
            }
        }
    }

    /// `@STEP speed,j1..j6`: moves the motors by these relative counts. A lost or
    /// garbled reply is resolved by reading the registers back: the step is repeated
    /// only if they show it was not made.
    pub fn step(&mut self, counts: [i64; 6]) -> Result<(), LinkError> {
        let before = match self.expected {
            Some(c) => c,
            None => {
                self.read()?;
                self.expected.unwrap_or_default()
            }
        };
        let command = format!(
            "@STEP {},{},{},{},{},{},{}",
            self.config.speed, counts[0], counts[1], counts[2], counts[3], counts[4], counts[5]
        );
        let limit = self.config.register_limit_half_steps;
        let mut after = before;
        for (a, d) in after.iter_mut().zip(counts) {
            *a = a.saturating_add(d);
        }
        if after.iter().any(|a| a.unsigned_abs() > u64::from(limit)) {
            return Err(LinkError::BeyondRange {
                command,
                target: after,
                limit,
            });
        }
        let largest = counts.iter().map(|c| c.unsigned_abs()).max().unwrap_or(0);
        let timeout = self.config.reply_timeout(largest);
        let mut last = String::new();
        for _ in 0..=self.config.retries {
            // Counted and in flight before it is written: a line that fails as it is
            // sent may still have carried it.
            self.steps_sent += 1;
            self.in_flight = Some(after);
            self.last_motion = Some(command.clone());
            self.send(&command)?;
            match self.expect_status(&command, timeout) {
                Ok(()) => {
                    self.expected = Some(after);
                    self.in_flight = None;
                    return Ok(());
                }
                Err(Attempt::Fatal(e)) => return Err(*e),
                Err(Attempt::Timeout(s)) => last = format!("timed out after {s}"),
                Err(Attempt::Garbled(s)) => last = format!("garbled reply '{s}'"),
            }
            // Did it move? Read the registers back before anything else.
            self.flush_input(&format!("reading back after a lost reply to '{command}'"))?;
            let back = format!("after a lost reply to '{command}'");
            match self.read_expecting(&[before, after], &back) {
                Ok((_, Some(1))) => {
                    self.expected = Some(after);
                    self.in_flight = None;
                    return Ok(());
                }
                Ok(_) => self.in_flight = None,
                Err(LinkError::Disagree { read, .. }) => {
                    return Err(LinkError::Unexpected {
                        command,
                        counts: format!(
                            "{read:?}: neither before ({before:?}) nor after ({after:?}) the step"
                        ),
                    })
                }
                Err(e) => return Err(e),
            }
        }
        Err(self.no_reply(&command, self.config.retries + 1, last))
    }

    /// `@RESET`: zeroes the registers (and turns the motor current off).
    pub fn reset(&mut self) -> Result<(), LinkError> {
        self.send("@RESET")?;
        match self.expect_status("@RESET", self.config.reply_timeout(0)) {
            Ok(()) => {
                self.counts = Some([0; 6]);
                self.expected = Some([0; 6]);
                Ok(())
            }
            Err(Attempt::Fatal(e)) => Err(*e),
            Err(Attempt::Timeout(s) | Attempt::Garbled(s)) => Err(self.no_reply("@RESET", 1, s)),
        }
    }
}

/// The external sensor board on its own serial port. Protocol (one line each way, CR or
/// LF ended): the host sends `S`; the board answers `<signal in volts>,<0|1>` with 1 =
/// fired, e.g. `3.912,1`.
///
/// The driver distrusts the board as [`TeachMover`] does the controller:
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

    /// The flag that stops every wait (Ctrl-C), as [`TeachMover::set_stop`].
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replies_parse_or_are_refused() {
        assert_eq!(status("0"), Some(0));
        assert_eq!(status(" 1 "), Some(1));
        assert_eq!(status("2"), Some(2));
        assert_eq!(status("0,84,0"), None, "two lines merged by a lost CR");
        assert_eq!(status("#?"), None);
        let r = parse_counts("10,-20,30,0,0,5,129").unwrap();
        assert_eq!((r.counts, r.input), ([10, -20, 30, 0, 0, 5], 129));
        assert!(parse_counts("10,-20,30,0,0,5").is_none());
        assert!(parse_counts("10,-2#,30,0,0,5,1").is_none());
        assert!(parse_counts("1,2,3,4,5,6,70000").is_none());
        assert_eq!(parse_board("3.5,1"), Some((3.5, true)));
        assert_eq!(parse_board("0.25, 0"), Some((0.25, false)));
        assert!(parse_board("3.5,2").is_none() && parse_board("NaN,1").is_none());
    }

    #[test]
    fn the_bit_must_agree_with_its_signal_within_the_tolerance_band() {
        let c = LiveConfig {
            board_v_on: Some(2.0),
            board_v_off: Some(1.8),
            board_bit_tolerance_v: 0.05,
            ..LiveConfig::default()
        };
        let ok = |a, last| board_doubt(&c, a, last).is_none();
        // Clear of the band: the bit must match.
        assert!(ok((2.06, true), None) && !ok((2.06, false), None));
        assert!(ok((1.74, false), None) && !ok((1.74, true), None));
        // Within [V_off − t, V_on + t]: either state (hysteresis).
        for v in [1.76, 1.9, 2.04] {
            assert!(ok((v, true), None) && ok((v, false), None), "{v}");
        }
        // The range, and a bit that changes while the signal does not.
        assert!(!ok((-5.0, false), None) && !ok((1e308, true), None));
        assert!(!ok((5.000_001, true), None) && ok((5.0, true), None));
        assert!(!ok((1.9, true), Some((1.9, false))));
        assert!(ok((1.9, true), Some((1.899, false))));
        // Without thresholds only the range and the stuck rule hold.
        let bare = LiveConfig::default();
        assert!(board_doubt(&bare, (4.0, false), None).is_none());
        assert!(board_doubt(&bare, (4.0, false), Some((4.0, true))).is_some());
    }
}
