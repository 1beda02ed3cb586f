//! The TeachMover's serial protocol: `@STEP`, `@READ`, `@RESET`, each ended by CR, each
//! answered by a status line (`@READ` then by a line of six counts and the input word),
//! with timeouts, retries and resynchronisation.
//!
//! A `@STEP` whose reply is lost is never simply sent again: the registers are read
//! back first, and the step is repeated only if they show it was not made.

mod board;
mod port;
mod teachmover;

pub use board::SensorBoard;
pub(crate) use board::{board_doubt, parse_board};
pub(crate) use port::{read_line, write_all, Line};
pub use teachmover::TeachMover;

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
/// text that came from a device is escaped ([`escape_text`](coincide_arm::escape_text): control characters as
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::LiveConfig;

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
