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

use crate::protocol::{board_doubt, parse_board, read_line, write_all, Line};
use crate::LiveConfig;

/// A controller that lies, from a command on (the hostile peers of issue 16): what the
/// driver must catch before its next motion.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Hostile {
    /// Every `@STEP` is acknowledged (`0`) but nothing moves: the registers never change.
    StuckRegisters,
    /// `@READ` answers registers no motor can reach (`i64::MAX`, `i64::MIN`, ...).
    AbsurdRegisters,
    /// The arm makes each `@STEP`, but the registers count it twice.
    DoubledRegisters,
    /// Instead of replies, a stream of line ends that never stops.
    NewlineFlood,
    /// Every reply wrapped in escape sequences (ESC `]0;…` BEL, colour codes): garbled
    /// lines that must reach the user's terminal escaped.
    EscapeSequences,
    /// The wrist's motors 4 and 5 are stuck: a `@STEP` is acknowledged and the other
    /// motors move, but motors 4 and 5 neither move nor count (a roll that does not
    /// follow its command).
    WristStuck,
    /// Every `@STEP` that turns motor 4 or 5 is made, but both their registers count
    /// one half-step more, the same way: a pitch (m4 + m5)/2 that creeps while only the
    /// roll is commanded, each motor within a slack of one half-step of its command.
    PitchCreeps,
}

/// A sensor board that lies, from its answer `hostile_board_after + 1` on (the hostile
/// boards of issue 26): what the driver must catch before its next motion.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HostileBoard {
    /// Each `S` answered with two lines: the genuine one, then the same signal with the
    /// bit flipped (a stale second line that would pass for the next answer).
    StaleSecondLine,
    /// A signal below any board's range: `-5`.
    NegativeVoltage,
    /// A signal no converter reads: `1e308`.
    HugeVoltage,
    /// 2,000 unsolicited lines, sent after the genuine answer.
    Flood,
    /// The genuine signal with the bit inverted.
    ContradictingBit,
    /// The signal stuck at its value when the lie starts, while the bit follows the
    /// trigger (it toggles).
    StuckSignal,
    /// Replies wrapped in escape sequences (ESC `]0;…` BEL, colour codes).
    EscapeSequences,
}

impl HostileBoard {
    /// Every mode, for the soak's draws.
    pub const ALL: [HostileBoard; 7] = [
        HostileBoard::StaleSecondLine,
        HostileBoard::NegativeVoltage,
        HostileBoard::HugeVoltage,
        HostileBoard::Flood,
        HostileBoard::ContradictingBit,
        HostileBoard::StuckSignal,
        HostileBoard::EscapeSequences,
    ];
}

/// How many unsolicited lines [`HostileBoard::Flood`] sends.
pub const BOARD_FLOOD_LINES: u32 = 2000;

/// Faults the emulator injects (all off by default). Every random draw comes from
/// `seed`, so a run is reproducible.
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
    /// Each reply waits a further uniform 0 to this many ms (a jittery line).
    pub jitter_ms: u64,
    /// Probability that a whole reply is withheld (the command itself is carried out).
    pub reply_drop_probability: f64,
    /// Probability that each commanded half-step slips (the motor misses it; the
    /// registers count it all the same, as a stepper without an encoder does).
    pub missed_step_probability: f64,
    /// A lie the controller starts telling at command `hostile_after + 1`.
    pub hostile: Option<Hostile>,
    /// The commands answered honestly before `hostile` starts.
    pub hostile_after: u64,
    /// A lie the sensor board starts telling at its answer `hostile_board_after + 1`.
    pub hostile_board: Option<HostileBoard>,
    /// The board's answers given honestly before `hostile_board` starts.
    pub hostile_board_after: u64,
}

impl Faults {
    /// A random mix of faults, drawn from `seed` (the soak's): each kind on with some
    /// probability, at a rate that some runs survive and some do not. No hostile lies.
    pub fn mixed(seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed_f417);
        let mut on = |p: f64| rng.random_bool(p);
        let (delay, jitter, drop, garble, reply_drop, missed, silent, disconnect) = (
            on(0.3),
            on(0.3),
            on(0.3),
            on(0.3),
            on(0.3),
            on(0.2),
            on(0.1),
            on(0.1),
        );
        Self {
            delay_ms: if delay { rng.random_range(1..=4) } else { 0 },
            jitter_ms: if jitter { rng.random_range(1..=6) } else { 0 },
            drop_probability: if drop {
                rng.random_range(0.0..0.01)
            } else {
                0.0
            },
            garble_probability: if garble {
                rng.random_range(0.0..0.01)
            } else {
                0.0
            },
            reply_drop_probability: if reply_drop {
                rng.random_range(0.0..0.03)
            } else {
                0.0
            },
            missed_step_probability: if missed {
                rng.random_range(0.0..0.01)
            } else {
                0.0
            },
            silent_after: silent.then(|| rng.random_range(1..400)),
            disconnect_after: disconnect.then(|| rng.random_range(1..400)),
            seed,
            hostile: None,
            hostile_after: 0,
            hostile_board: None,
            hostile_board_after: 0,
        }
    }

    /// The kinds of fault that are on, for reports (e.g. `delay+drop`; `none`).
    pub fn kinds(&self) -> String {
        let mut k: Vec<&str> = Vec::new();
        for (on, name) in [
            (self.delay_ms > 0, "delay"),
            (self.jitter_ms > 0, "jitter"),
            (self.drop_probability > 0.0, "drop"),
            (self.garble_probability > 0.0, "garble"),
            (self.reply_drop_probability > 0.0, "reply-drop"),
            (self.missed_step_probability > 0.0, "missed-steps"),
            (self.silent_after.is_some(), "silence"),
            (self.disconnect_after.is_some(), "disconnect"),
            (self.hostile.is_some(), "hostile"),
            (self.hostile_board.is_some(), "hostile-board"),
        ] {
            if on {
                k.push(name);
            }
        }
        if k.is_empty() {
            "none".into()
        } else {
            k.join("+")
        }
    }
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
            jitter_ms: 0,
            reply_drop_probability: 0.0,
            missed_step_probability: 0.0,
            hostile: None,
            hostile_after: 0,
            hostile_board: None,
            hostile_board_after: 0,
        }
    }
}

/// How a [`serve`](Emulator::serve) ended.
#[derive(Debug, Clone, PartialEq)]
pub struct EmulatorReport {
    pub commands: u64,
    /// `@STEP` lines received (answered or not).
    pub steps: u64,
    /// The command at which the first hostile answer was sent (1 = the first command).
    pub first_lie_at: Option<u64>,
    /// `@STEP` lines received after the first hostile answer: the driver must send none.
    pub steps_after_lie: u64,
    /// Half-steps the motors missed (`missed_step_probability`).
    pub missed_half_steps: u64,
    /// The sensor board's answers sent.
    pub board_answers: u64,
    /// The controller commands received by the board's first impossible or contradictory
    /// answer (or first unsolicited line).
    pub first_board_lie_at: Option<u64>,
    /// `@STEP` lines received after that.
    pub steps_after_board_lie: u64,
    /// The arm's true pose at the end (work-space angles).
    pub truth: Joints,
    /// The arm's true wrist roll at the end (rad).
    pub truth_roll_rad: f64,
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
    /// The half-steps motors 4 and 5 made (missed steps apart), and the roll the rig
    /// was given from them: roll = `roll_sign` · (m5 − m4) / 2, to the half-step.
    wrist_made: [i64; 2],
    rig_roll: i64,
    fired: bool,
    /// A motion the arm could not survive stops it: every later `@STEP` is refused.
    crashed: Option<String>,
    faults: Faults,
    rng: ChaCha8Rng,
    commands: u64,
    steps: u64,
    first_lie_at: Option<u64>,
    steps_after_lie: u64,
    missed_half_steps: u64,
    board_answers: u64,
    /// The board's last answer as sent (parsed back), for the stuck rule.
    board_last: Option<(f64, bool)>,
    stuck_v: Option<f64>,
    /// The true face height at the last answer, and how far it has come down since the
    /// stuck signal last could have been honest.
    stuck_h: Option<(f64, f64)>,
    flood_left: u32,
    first_board_lie_at: Option<u64>,
    steps_after_board_lie: u64,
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
            wrist_made: [0, 0],
            rig_roll: 0,
            fired,
            crashed: None,
            rng: ChaCha8Rng::seed_from_u64(faults.seed),
            faults,
            commands: 0,
            steps: 0,
            first_lie_at: None,
            steps_after_lie: 0,
            missed_half_steps: 0,
            board_answers: 0,
            board_last: None,
            stuck_v: None,
            stuck_h: None,
            flood_left: 0,
            first_board_lie_at: None,
            steps_after_board_lie: 0,
        }
    }

    pub fn truth(&self) -> Joints {
        self.rig.truth().unwrap_or_default()
    }

    /// The lie in force now, if any.
    fn lying(&self) -> Option<Hostile> {
        self.faults
            .hostile
            .filter(|_| self.commands > self.faults.hostile_after)
    }

    fn lied(&mut self) {
        self.first_lie_at.get_or_insert(self.commands);
    }

    /// The reply to one command line (without byte faults); `None` for an unknown
    /// command (the real controller ignores what it does not understand).
    pub fn answer(&mut self, line: &str) -> Option<String> {
        let line = line.trim();
        let (name, args) = line.split_once(' ').unwrap_or((line, ""));
        match (name, self.lying()) {
            ("@READ", Some(Hostile::AbsurdRegisters)) => {
                self.lied();
                Some(format!(
                    "0\r{},{},{},{},{},{},0\r",
                    i64::MAX,
                    i64::MIN,
                    i64::MAX,
                    i64::MIN,
                    0,
                    i64::MAX
                ))
            }
            (_, Some(Hostile::EscapeSequences)) => {
                self.lied();
                let honest = self.honest(name, args)?;
                Some(format!(
                    "\x1b]0;pwned\x07\x1b[31m{}\x1b[0m\x07\r",
                    honest.replace('\r', " ")
                ))
            }
            ("@STEP", Some(Hostile::StuckRegisters)) => {
                self.lied();
                Some("0\r".into())
            }
            ("@STEP", Some(Hostile::WristStuck)) => {
                let wrist = |v: &[i64]| {
                    v.get(4).is_some_and(|c| *c != 0) || v.get(5).is_some_and(|c| *c != 0)
                };
                let v: Vec<i64> = args
                    .split(',')
                    .filter_map(|x| x.trim().parse::<i64>().ok())
                    .collect();
                if !wrist(&v) {
                    return Some(self.step(args));
                }
                self.lied();
                let held: Vec<String> = v
                    .iter()
                    .enumerate()
                    .map(|(i, c)| {
                        if i == 4 || i == 5 {
                            "0".into()
                        } else {
                            c.to_string()
                        }
                    })
                    .collect();
                Some(self.step(&held.join(",")))
            }
            ("@STEP", Some(Hostile::PitchCreeps)) => {
                let reply = self.step(args);
                let v: Vec<i64> = args
                    .split(',')
                    .filter_map(|x| x.trim().parse::<i64>().ok())
                    .collect();
                let wrist = v.get(4).is_some_and(|c| *c != 0) || v.get(5).is_some_and(|c| *c != 0);
                if reply == "0\r" && wrist {
                    self.lied();
                    self.counts[3] = self.counts[3].saturating_add(1);
                    self.counts[4] = self.counts[4].saturating_add(1);
                }
                Some(reply)
            }
            ("@STEP", Some(Hostile::DoubledRegisters)) => {
                let reply = self.step(args);
                if reply == "0\r" {
                    self.lied();
                    self.step_registers(args);
                }
                Some(reply)
            }
            _ => self.honest(name, args),
        }
    }

    fn honest(&mut self, name: &str, args: &str) -> Option<String> {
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

    /// The registers counted again for `args` (a valid `@STEP`'s).
    fn step_registers(&mut self, args: &str) {
        let v: Vec<i64> = args
            .split(',')
            .filter_map(|x| x.trim().parse::<i64>().ok())
            .collect();
        for m in 0..6 {
            if let Some(d) = v.get(1 + m) {
                self.counts[m] = self.counts[m].saturating_add(*d);
            }
        }
    }

    /// The half-steps of `n` the motor makes (each of them slips with
    /// `missed_step_probability`).
    fn made(&mut self, n: i64) -> i64 {
        let p = self.faults.missed_step_probability;
        if p <= 0.0 {
            return n;
        }
        let missed = (0..n.unsigned_abs())
            .filter(|_| self.rng.random_bool(p.min(1.0)))
            .count() as i64;
        self.missed_half_steps += missed.unsigned_abs();
        n.signum() * (n.abs() - missed)
    }

    fn step(&mut self, args: &str) -> String {
        let v: Result<Vec<i64>, _> = args.split(',').map(|x| x.trim().parse::<i64>()).collect();
        let Ok(v) = v else {
            return "9\r".into();
        };
        if !(7..=8).contains(&v.len()) || !(0..=240).contains(&v[0]) {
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
            let half_steps = self.made(i64::from(self.config.motor_sign[m]) * n);
            if half_steps == 0 {
                continue;
            }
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
        // The wrist: motors 4 and 5 as a differential. The roll follows
        // `roll_sign` · (m5 − m4) / 2 of what they made; a common motion would pitch the
        // hand, which the simulated arm holds vertical (the registers count it).
        let (n4, n5) = (v[4], v[5]);
        if n4 != 0 || n5 != 0 {
            let (m4, m5) = (self.made(n4), self.made(n5));
            self.wrist_made[0] += m4;
            self.wrist_made[1] += m5;
            let roll =
                i64::from(self.config.roll_sign) * (self.wrist_made[1] - self.wrist_made[0]) / 2;
            let delta = roll - self.rig_roll;
            if delta != 0 {
                let delta_rad = self.arm.wrist.roll_half_steps_to_rad(delta);
                match self.rig.execute(&Request::Roll { delta_rad }) {
                    Ok(o) => self.fired = o.fired,
                    Err(e) => {
                        self.crashed = Some(e.to_string());
                        return "2\r".into();
                    }
                }
                self.rig_roll = roll;
            }
        }
        self.step_registers(args);
        "0\r".into()
    }

    /// The arm's true wrist roll (rad).
    pub fn truth_roll(&self) -> f64 {
        self.rig.truth_roll().unwrap_or_default()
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

    /// What an honest board reads: the signal (within the declared range, where a
    /// converter saturates) and the trigger state.
    fn board_truth(&self) -> (f64, bool) {
        // Behind the report's ideal sensor (no analog of its own) the board reports a
        // signal that agrees with its trigger whatever thresholds between 0.5 and 4.4 V
        // the driver checks it against: released, up to 0.4 V, fired, 4.5 to 4.95 V,
        // each rising smoothly as the face comes down (k = 64 / (64 + h²), h in mm), so
        // that a descent's signal moves as with the physical sensor.
        let v = self.rig.signal_v().unwrap_or_else(|| {
            let h = self.arm.sensor_face(&self.truth()).height_mm;
            let k = 64.0 / (64.0 + h * h);
            if self.fired {
                4.5 + 0.45 * k
            } else {
                0.4 * k
            }
        });
        let (lo, hi) = (
            self.config.board_signal_min_v,
            self.config.board_signal_max_v,
        );
        (v.clamp(lo, hi), self.fired)
    }

    fn board_lied(&mut self) {
        self.first_board_lie_at.get_or_insert(self.commands);
    }

    /// The sensor board's answer to one `S`, honest or the lie in force.
    fn board_answer(&mut self) -> String {
        let (v, fired) = self.board_truth();
        self.board_answers += 1;
        let lying = self
            .faults
            .hostile_board
            .filter(|_| self.board_answers > self.faults.hostile_board_after);
        let line = |v: f64, f: bool| format!("{v:.6},{}\r", u8::from(f));
        let reply = match lying {
            None => line(v, fired),
            Some(HostileBoard::StaleSecondLine) => {
                self.board_lied();
                line(v, fired) + &line(v, !fired)
            }
            Some(HostileBoard::NegativeVoltage) => line(-5.0, fired),
            Some(HostileBoard::HugeVoltage) => format!("1e308,{}\r", u8::from(fired)),
            Some(HostileBoard::Flood) => {
                if self.first_board_lie_at.is_none() {
                    self.board_lied();
                    self.flood_left = BOARD_FLOOD_LINES;
                }
                line(v, fired)
            }
            Some(HostileBoard::ContradictingBit) => line(v, !fired),
            Some(HostileBoard::StuckSignal) => {
                // Contradicted by the motion once the true face has come down
                // `board_stuck_descent_mm` with the signal held (the driver's rule, on
                // its estimate of the height).
                let h = self.arm.sensor_face(&self.truth()).height_mm;
                match self.stuck_h {
                    Some((last, down)) if h <= last => {
                        let down = down + (last - h);
                        self.stuck_h = Some((h, down));
                        if down >= self.config.board_stuck_descent_mm {
                            self.board_lied();
                        }
                    }
                    _ => self.stuck_h = Some((h, 0.0)),
                }
                line(*self.stuck_v.get_or_insert(v), fired)
            }
            Some(HostileBoard::EscapeSequences) => {
                self.board_lied();
                format!(
                    "\x1b]0;pwned\x07\x1b[31m{v:.6},{}\x1b[0m\x07\r",
                    u8::from(fired)
                )
            }
        };
        // The first answer the driver's rules refuse is the first lie (an honest board
        // can pass for a lying one until then).
        // Without thresholds in its settings the emulator counts the first inverted bit
        // as the lie (its ideal-sensor signal is far from any threshold in 0.5-4.4 V).
        let sent = reply.split('\r').next().and_then(parse_board);
        if lying == Some(HostileBoard::ContradictingBit) && self.config.board_v_on.is_none() {
            self.board_lied();
        }
        if let Some(a) = sent {
            if lying.is_some() && board_doubt(&self.config, a, self.board_last).is_some() {
                self.board_lied();
            }
            self.board_last = Some(a);
        }
        reply
    }

    fn report(&self, why: impl Into<String>) -> EmulatorReport {
        EmulatorReport {
            commands: self.commands,
            steps: self.steps,
            first_lie_at: self.first_lie_at,
            steps_after_lie: self.steps_after_lie,
            missed_half_steps: self.missed_half_steps,
            board_answers: self.board_answers,
            first_board_lie_at: self.first_board_lie_at,
            steps_after_board_lie: self.steps_after_board_lie,
            truth: self.truth(),
            truth_roll_rad: self.truth_roll(),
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
        let flood = [b'\r'; 1024];
        while !stop.load(Ordering::SeqCst) {
            let text = match read_line(port.as_mut(), &mut line, poll(), &stop, "serving") {
                Ok(Line::Text(text)) => text,
                Ok(Line::Timeout | Line::Overlong(_)) => String::new(),
                Err(crate::LinkError::Stopped { .. }) => break,
                Err(e) => return self.report(format!("the line failed: {e}")),
            };
            if !text.is_empty() {
                self.commands += 1;
                if text.starts_with("@STEP") {
                    self.steps += 1;
                    if self.first_lie_at.is_some_and(|at| at < self.commands) {
                        self.steps_after_lie += 1;
                    }
                    if self.first_board_lie_at.is_some_and(|at| at < self.commands) {
                        self.steps_after_board_lie += 1;
                    }
                }
                if self
                    .faults
                    .disconnect_after
                    .is_some_and(|n| self.commands > n)
                {
                    return self.report("disconnected (injected)");
                }
                let silent = self.faults.silent_after.is_some_and(|n| self.commands > n);
                if self.lying() == Some(Hostile::NewlineFlood) {
                    self.lied();
                }
                let reply = self.answer(&text);
                let withheld = self.faults.reply_drop_probability > 0.0
                    && self
                        .rng
                        .random_bool(self.faults.reply_drop_probability.min(1.0));
                let flooding = self.first_lie_at.is_some()
                    && self.faults.hostile == Some(Hostile::NewlineFlood);
                if let Some(reply) = reply.filter(|_| !silent && !withheld && !flooding) {
                    let mut wait = self.faults.delay_ms;
                    if self.faults.jitter_ms > 0 {
                        wait += self.rng.random_range(0..=self.faults.jitter_ms);
                    }
                    if wait > 0 {
                        let until = Instant::now() + Duration::from_millis(wait);
                        while Instant::now() < until && !stop.load(Ordering::SeqCst) {
                            std::thread::sleep(Duration::from_millis(1));
                        }
                    }
                    let bytes = self.faulty(&reply);
                    if let Err(e) = write_all(port.as_mut(), &bytes) {
                        return self.report(format!("the line failed: {e}"));
                    }
                }
            }
            if self.first_lie_at.is_some() && self.faults.hostile == Some(Hostile::NewlineFlood) {
                // As fast as the line takes them; a full line (nobody reading) is no
                // failure of the flood.
                let _ = port.write(&flood);
            }
            if let Some(b) = board.as_mut() {
                match read_line(b.as_mut(), &mut board_line, poll(), &stop, "serving") {
                    Ok(Line::Text(q)) if q == "S" => {
                        let answer = self.board_answer();
                        if let Err(e) = write_all(b.as_mut(), answer.as_bytes()) {
                            return self.report(format!("the sensor board line failed: {e}"));
                        }
                    }
                    Ok(_) | Err(crate::LinkError::Stopped { .. }) => {}
                    Err(e) => return self.report(format!("the sensor board line failed: {e}")),
                }
                // The flood's unsolicited lines, as fast as the line takes them (a full
                // line, nobody reading, is no failure of the flood).
                while self.flood_left > 0 {
                    let (v, fired) = self.board_truth();
                    let l = format!("{v:.6},{}\r", u8::from(fired));
                    match b.write(l.as_bytes()) {
                        Ok(n) if n > 0 => self.flood_left -= 1,
                        _ => break,
                    }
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
