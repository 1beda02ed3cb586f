//! The TeachMover's serial protocol: `@STEP`, `@READ`, `@RESET`, each ended by CR, each
//! answered by a status line (`@READ` then by a line of six counts and the input word),
//! with timeouts, retries and resynchronisation.
//!
//! A `@STEP` whose reply is lost is never simply sent again: the registers are read
//! back first, and the step is repeated only if they show it was not made.

use std::io::Read;
use std::time::{Duration, Instant};

use serialport::{ClearBuffer, SerialPort};

use crate::LiveConfig;

/// What went wrong on the link. Every variant says what was sent and what came back.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum LinkError {
    #[error("cannot open {port}: {message}")]
    Open { port: String, message: String },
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
    Fatal(LinkError),
}

/// Parses a status line: one integer alone on its line (a line with more is a garbled
/// merge of two, since the protocol has no checksum).
fn status(line: &str) -> Option<i64> {
    line.trim().parse().ok()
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

/// The TeachMover on a serial port.
pub struct TeachMover {
    port: Box<dyn SerialPort>,
    name: String,
    config: LiveConfig,
    /// The registers as last read or stepped to.
    counts: Option<[i64; 6]>,
    buffer: Vec<u8>,
    /// Round trips so far.
    pub round_trips: u64,
}

impl std::fmt::Debug for TeachMover {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TeachMover")
            .field("port", &self.name)
            .field("counts", &self.counts)
            .finish()
    }
}

/// Opens a serial port at 8N1, no flow control.
pub(crate) fn open_port(path: &str, baud: u32) -> Result<Box<dyn SerialPort>, LinkError> {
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

/// Reads bytes into `buffer` until a CR or LF ends a non-empty line, or `deadline`.
/// `Ok(None)`: the deadline passed.
pub(crate) fn read_line(
    port: &mut dyn SerialPort,
    buffer: &mut Vec<u8>,
    deadline: Instant,
) -> Result<Option<String>, LinkError> {
    loop {
        if let Some(end) = buffer.iter().position(|b| *b == b'\r' || *b == b'\n') {
            let line: Vec<u8> = buffer.drain(..=end).collect();
            let text = String::from_utf8_lossy(&line[..line.len() - 1])
                .trim()
                .to_string();
            if std::env::var_os("COINCIDE_TRACE_SERIAL").is_some() {
                eprintln!("serial< {text}");
            }
            if text.is_empty() {
                continue;
            }
            return Ok(Some(text));
        }
        if Instant::now() >= deadline {
            return Ok(None);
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

pub(crate) fn write_all(port: &mut dyn SerialPort, bytes: &[u8]) -> Result<(), LinkError> {
    port.write_all(bytes)
        .and_then(|()| port.flush())
        .map_err(|e| LinkError::Disconnected {
            message: e.to_string(),
        })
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
            buffer: Vec::new(),
            round_trips: 0,
        }
    }

    /// The registers as last known.
    pub fn counts(&self) -> Option<[i64; 6]> {
        self.counts
    }

    fn send(&mut self, command: &str) -> Result<(), LinkError> {
        self.round_trips += 1;
        if std::env::var_os("COINCIDE_TRACE_SERIAL").is_some() {
            eprintln!("serial> {command}   (expecting {:?})", self.counts);
        }
        write_all(self.port.as_mut(), format!("{command}\r").as_bytes())
    }

    /// Drops whatever is buffered: a late or partial reply.
    fn flush_input(&mut self) {
        self.buffer.clear();
        std::thread::sleep(Duration::from_millis(20));
        let _ = self.port.clear(ClearBuffer::Input);
        let mut sink = [0u8; 256];
        while let Ok(n) = self.port.read(&mut sink) {
            if n == 0 {
                break;
            }
        }
        self.buffer.clear();
    }

    /// Waits for a status line, then checks it.
    fn expect_status(&mut self, command: &str, timeout: Duration) -> Result<(), Attempt> {
        let deadline = Instant::now() + timeout;
        let line = read_line(self.port.as_mut(), &mut self.buffer, deadline)
            .map_err(Attempt::Fatal)?
            .ok_or_else(|| Attempt::Timeout("nothing".into()))?;
        match status(&line) {
            Some(0 | 1) => Ok(()),
            Some(code) => Err(Attempt::Fatal(LinkError::Status {
                command: command.into(),
                code,
            })),
            None => Err(Attempt::Garbled(line)),
        }
    }

    fn read_once(&mut self) -> Result<Reading, Attempt> {
        self.send("@READ").map_err(Attempt::Fatal)?;
        let timeout = self.config.reply_timeout(0);
        self.expect_status("@READ", timeout)?;
        let deadline = Instant::now() + timeout;
        let line = read_line(self.port.as_mut(), &mut self.buffer, deadline)
            .map_err(Attempt::Fatal)?
            .ok_or_else(|| Attempt::Timeout("a status line, then nothing".into()))?;
        parse_counts(&line).ok_or(Attempt::Garbled(line))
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

    /// `@READ`, retried after a resynchronisation when the reply is late or garbled.
    ///
    /// The protocol has no checksum, and a lost byte can leave a line that parses with
    /// other numbers. The registers change only with our own steps, so a reading that
    /// disagrees with the counts we expect is read again, and believed only once the
    /// same registers are read twice.
    pub fn read(&mut self) -> Result<Reading, LinkError> {
        let mut last = String::new();
        let mut doubted: Vec<[i64; 6]> = Vec::new();
        for attempt in 0..=self.config.retries + 1 {
            if attempt > 0 {
                self.flush_input();
            }
            match self.read_once() {
                Ok(r)
                    if self.counts.is_none_or(|c| c == r.counts) || doubted.contains(&r.counts) =>
                {
                    self.counts = Some(r.counts);
                    return Ok(r);
                }
                Ok(r) => {
                    last = format!(
                        "registers {:?}, not the expected {:?}",
                        r.counts,
                        self.counts.unwrap_or_default()
                    );
                    doubted.push(r.counts);
                }
                Err(Attempt::Fatal(e)) => return Err(e),
                Err(Attempt::Timeout(s)) => last = format!("timed out after {s}"),
                Err(Attempt::Garbled(s)) => last = format!("garbled reply '{s}'"),
            }
        }
        Err(self.no_reply("@READ", self.config.retries + 2, last))
    }

    /// `@STEP speed,j1..j6`: moves the motors by these relative counts. A lost or
    /// garbled reply is resolved by reading the registers back: the step is repeated
    /// only if they show it was not made.
    pub fn step(&mut self, counts: [i64; 6]) -> Result<(), LinkError> {
        let before = match self.counts {
            Some(c) => c,
            None => self.read()?.counts,
        };
        let mut after = before;
        for (a, d) in after.iter_mut().zip(counts) {
            *a += d;
        }
        let command = format!(
            "@STEP {},{},{},{},{},{},{}",
            self.config.speed, counts[0], counts[1], counts[2], counts[3], counts[4], counts[5]
        );
        let largest = counts.iter().map(|c| c.unsigned_abs()).max().unwrap_or(0);
        let timeout = self.config.reply_timeout(largest);
        let mut last = String::new();
        for _ in 0..=self.config.retries {
            self.send(&command)?;
            match self.expect_status(&command, timeout) {
                Ok(()) => {
                    self.counts = Some(after);
                    return Ok(());
                }
                Err(Attempt::Fatal(e)) => return Err(e),
                Err(Attempt::Timeout(s)) => last = format!("timed out after {s}"),
                Err(Attempt::Garbled(s)) => last = format!("garbled reply '{s}'"),
            }
            // Did it move? Read the registers back before anything else.
            self.flush_input();
            let found = self.read()?.counts;
            if found == after {
                return Ok(());
            }
            if found != before {
                return Err(LinkError::Unexpected {
                    command,
                    counts: format!(
                        "{found:?}: neither before ({before:?}) nor after ({after:?}) the step"
                    ),
                });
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
                Ok(())
            }
            Err(Attempt::Fatal(e)) => Err(e),
            Err(Attempt::Timeout(s) | Attempt::Garbled(s)) => Err(self.no_reply("@RESET", 1, s)),
        }
    }
}

/// The external sensor board on its own serial port. Protocol (one line each way, CR or
/// LF ended): the host sends `S`; the board answers `<signal in volts>,<0|1>` with 1 =
/// fired, e.g. `3.912,1`.
pub struct SensorBoard {
    port: Box<dyn SerialPort>,
    name: String,
    config: LiveConfig,
    buffer: Vec<u8>,
}

impl std::fmt::Debug for SensorBoard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SensorBoard")
            .field("port", &self.name)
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

impl SensorBoard {
    pub fn open(path: &str, config: LiveConfig) -> Result<Self, LinkError> {
        let port = open_port(path, config.baud)?;
        Ok(Self {
            port,
            name: path.into(),
            config,
            buffer: Vec::new(),
        })
    }

    /// The signal (V) and the trigger state, retried like a `@READ`.
    pub fn query(&mut self) -> Result<(f64, bool), LinkError> {
        let mut last = String::new();
        for attempt in 0..=self.config.retries {
            if attempt > 0 {
                self.buffer.clear();
                let _ = self.port.clear(ClearBuffer::Input);
            }
            write_all(self.port.as_mut(), b"S\r")?;
            let deadline = Instant::now() + self.config.reply_timeout(0);
            match read_line(self.port.as_mut(), &mut self.buffer, deadline)? {
                Some(line) => match parse_board(&line) {
                    Some(r) => return Ok(r),
                    None => last = format!("garbled reply '{line}'"),
                },
                None => last = "timed out".into(),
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
}
