//! The TeachMover's `@STEP`, `@READ` and `@RESET`, with retries and resynchronisation.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use coincide_arm::escape_text;
use serialport::SerialPort;

use super::port::{drain, open_port, read_line, write_all, Line};
use super::{parse_counts, status, within, Attempt, LinkError, Reading, CONFIRMATIONS};
use crate::LiveConfig;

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
