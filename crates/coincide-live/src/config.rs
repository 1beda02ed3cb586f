//! The live link's settings: every constant of the TeachMover that the sources do not
//! agree on (`shared/notes/teachmover.md`) is one of these, with the common value as
//! its default.

use coincide_arm::ConfigError;
use serde::{Deserialize, Serialize};

/// Settings of the TeachMover link, the sensor readout and the seeks (TOML keys).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LiveConfig {
    /// Serial speed (baud), 8N1, no flow control: the TeachMover's DIP switches, 110 to
    /// 9600. The sensor board's port runs at the same speed.
    pub baud: u32,
    /// How long a reply may take beyond the motion's own time (ms).
    pub reply_timeout_ms: u64,
    /// Retries of a command whose reply timed out or came garbled, each after a
    /// resynchronisation (input flushed, `@READ`, a well-formed answer expected).
    pub retries: u32,
    /// `@STEP`'s speed field, 0 to 240.
    pub speed: u32,
    /// Half-steps per second at that speed, for the time a motion may take before its
    /// reply (unconfirmed: the mapping of the speed field is not known).
    pub half_steps_per_s: f64,
    /// The sign of each motor's count against its joint angle (waist, shoulder, elbow):
    /// the decode of the surviving driver is waist +, shoulder − (a positive count lowers
    /// the upper arm), elbow − (a positive count turns the forearm clockwise).
    pub motor_sign: [i8; 3],
    /// The wrist roll's sign on the differential (1 or −1): the driver reads the roll as
    /// `roll_sign · (m5 − m4) / 2` half-steps of motors 4 and 5 and rolls by r
    /// half-steps by sending `−roll_sign · r` to motor 4 and `roll_sign · r` to motor 5,
    /// so the pitch `(m4 + m5) / 2` is held. Unconfirmed: the surviving drivers disagree
    /// (one writes m4 = pitch − roll, m5 = pitch + roll, the default; another the
    /// opposite).
    pub roll_sign: i8,
    /// Roll half-steps per degree of wrist roll (4.27: 1536 half-steps a turn of each
    /// wrist motor; unconfirmed: one source gives 241 per radian, 4.21 per degree).
    pub roll_half_steps_per_deg: f64,
    /// The `@READ` input bit the sensor's trigger is wired to (0 = the lowest).
    pub sensor_bit: u8,
    /// Whether the bit reads 1 when the sensor is fired.
    pub sensor_active_high: bool,
    /// Half-steps per `@STEP` in a seek; each is followed by a read. 1 gives the
    /// simulator's answer to the half-step.
    pub seek_step_half_steps: u32,
    /// Send the elbow's count to the gripper motor too (the gripper cable runs through
    /// the elbow: without it the grip opens as the elbow turns).
    pub gripper_follows_elbow: bool,
    /// The rig's own floor (mm): it never sends a motion that, by its estimate from the
    /// operator's start pose and the registers, takes the sensor face below this, whatever
    /// the engine asks (the engine keeps `min_clearance_mm`, which is higher).
    pub hard_floor_mm: f64,
    /// How far (half-steps, per motor) the registers may differ from the sum of the
    /// steps commanded since the first reading. The registers count the controller's own
    /// steps (there is no encoder), so 0, the default, asks for an exact match: any
    /// difference means the controller did not make what it acknowledged (or a reply was
    /// misread three times alike), and the run stops before the next motion. The slack is on
    /// the running total, so a register that lags by one half-step a step is caught after
    /// `register_slack_half_steps + 1` half-steps.
    pub register_slack_half_steps: u32,
    /// The largest register magnitude the driver believes (half-steps). The registers
    /// count from power-on or `@RESET`, and no motor's whole travel passes about 3,600
    /// half-steps (the shoulder's 179° at 19.64 half-steps per degree; the gripper motor
    /// also carries the elbow's counts), so a reading beyond this is an impossible answer:
    /// the run stops there, and no motion is ever sent that would take a register past it.
    pub register_limit_half_steps: u32,
    /// The sensor board's declared signal range (V): a signal outside
    /// [`board_signal_min_v`, `board_signal_max_v`] (or not finite) is an impossible
    /// answer, and the run stops before the next motion. 0 to 5 V by default (the
    /// board's converter; unconfirmed).
    ///
    /// [`board_signal_min_v`]: Self::board_signal_min_v
    /// [`board_signal_max_v`]: Self::board_signal_max_v
    pub board_signal_min_v: f64,
    pub board_signal_max_v: f64,
    /// The thresholds the board's bit is checked against (V): its trigger fires as the
    /// signal rises to `board_v_on` and releases as it falls below `board_v_off`
    /// (≤ `board_v_on`). Absent, the configured sensor's (`coincide init` fills them in
    /// from the sensor settings' calibration, as the simulation's trigger has them); a
    /// [`SensorBoard`](crate::SensorBoard) given none checks only the range and a stuck
    /// signal.
    pub board_v_on: Option<f64>,
    pub board_v_off: Option<f64>,
    /// How far (V) the signal may lie past a threshold with the bit still on the other
    /// side: above `board_v_on` + this the bit must read fired, below `board_v_off` −
    /// this released; in between either state is believed (the trigger's hysteresis, and
    /// the path between two readings). A bit on the wrong side is a contradictory answer.
    pub board_bit_tolerance_v: f64,
    /// After the board's answer, how long (ms) the line must stay quiet before the answer
    /// is believed: a further line within it (or any byte waiting before the next query
    /// or motion) is a protocol violation. Each query costs this much more.
    pub board_quiet_ms: u64,
    /// A board signal that does not move (by less than 1 µV) while the sensor face comes
    /// down this far (mm, by the rig's estimate) is a dead or stuck sensor, and the run
    /// stops before the next motion (except at the ends of the declared range, where a
    /// converter saturates).
    pub board_stuck_descent_mm: f64,
}

impl Default for LiveConfig {
    fn default() -> Self {
        Self {
            baud: 9600,
            reply_timeout_ms: 1000,
            retries: 3,
            speed: 200,
            half_steps_per_s: 150.0,
            motor_sign: [1, -1, -1],
            roll_sign: 1,
            roll_half_steps_per_deg: 4.27,
            sensor_bit: 0,
            sensor_active_high: true,
            seek_step_half_steps: 1,
            gripper_follows_elbow: true,
            hard_floor_mm: 0.0,
            register_slack_half_steps: 0,
            register_limit_half_steps: 10_000,
            board_signal_min_v: 0.0,
            board_signal_max_v: 5.0,
            board_v_on: None,
            board_v_off: None,
            board_bit_tolerance_v: 0.05,
            board_quiet_ms: 2,
            board_stuck_descent_mm: 2.0,
        }
    }
}

impl LiveConfig {
    /// Loads a TOML file; keys left out keep their defaults.
    pub fn from_toml_file(path: &std::path::Path) -> Result<Self, ConfigError> {
        coincide_arm::load_validated(path, "live settings", Self::validate)
    }

    /// Checks every value, naming the one out of range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let ranges: [(&str, f64, f64, f64); 16] = [
            ("live.baud", f64::from(self.baud), 110.0, 115_200.0),
            (
                "live.reply_timeout_ms",
                self.reply_timeout_ms as f64,
                10.0,
                60_000.0,
            ),
            ("live.retries", f64::from(self.retries), 0.0, 20.0),
            ("live.speed", f64::from(self.speed), 0.0, 240.0),
            (
                "live.half_steps_per_s",
                self.half_steps_per_s,
                1.0,
                100_000.0,
            ),
            ("live.sensor_bit", f64::from(self.sensor_bit), 0.0, 7.0),
            (
                "live.roll_half_steps_per_deg",
                self.roll_half_steps_per_deg,
                0.5,
                1000.0,
            ),
            (
                "live.seek_step_half_steps",
                f64::from(self.seek_step_half_steps),
                1.0,
                100.0,
            ),
            (
                "live.register_slack_half_steps",
                f64::from(self.register_slack_half_steps),
                0.0,
                100.0,
            ),
            (
                "live.register_limit_half_steps",
                f64::from(self.register_limit_half_steps),
                100.0,
                1_000_000.0,
            ),
            (
                "live.board_signal_min_v",
                self.board_signal_min_v,
                -1000.0,
                1000.0,
            ),
            (
                "live.board_signal_max_v",
                self.board_signal_max_v,
                self.board_signal_min_v + 1e-3,
                1000.0,
            ),
            (
                "live.board_bit_tolerance_v",
                self.board_bit_tolerance_v,
                0.0,
                100.0,
            ),
            (
                "live.board_quiet_ms",
                self.board_quiet_ms as f64,
                0.0,
                1000.0,
            ),
            (
                "live.board_stuck_descent_mm",
                self.board_stuck_descent_mm,
                0.1,
                1000.0,
            ),
            (
                "live.board_v_on",
                self.board_v_on.unwrap_or(self.board_signal_min_v),
                self.board_signal_min_v,
                self.board_signal_max_v,
            ),
        ];
        for (name, value, lo, hi) in ranges {
            if !(value.is_finite() && (lo..=hi).contains(&value)) {
                return Err(ConfigError::out_of_range(
                    name,
                    value,
                    format!("must lie in [{lo}, {hi}]"),
                ));
            }
        }
        for (i, s) in self.motor_sign.iter().enumerate() {
            if s.abs() != 1 {
                return Err(ConfigError::out_of_range(
                    format!("live.motor_sign[{i}]"),
                    f64::from(*s),
                    "must be 1 or -1",
                ));
            }
        }
        if self.roll_sign.abs() != 1 {
            return Err(ConfigError::out_of_range(
                "live.roll_sign",
                f64::from(self.roll_sign),
                "must be 1 or -1",
            ));
        }
        if let Some(off) = self.board_v_off {
            let on = self.board_v_on.unwrap_or(self.board_signal_max_v);
            if !(off.is_finite() && off >= self.board_signal_min_v && off <= on) {
                return Err(ConfigError::out_of_range(
                    "live.board_v_off",
                    off,
                    format!(
                        "must lie in [{}, {on}] (board_signal_min_v to board_v_on)",
                        self.board_signal_min_v
                    ),
                ));
            }
        }
        if !self.hard_floor_mm.is_finite() || self.hard_floor_mm < -50.0 {
            return Err(ConfigError::out_of_range(
                "live.hard_floor_mm",
                self.hard_floor_mm,
                "must be a finite height of at least -50 mm",
            ));
        }
        Ok(())
    }

    /// The board's thresholds (on, off), where both are known: `board_v_off` defaults
    /// to `board_v_on`.
    pub fn board_thresholds(&self) -> Option<(f64, f64)> {
        self.board_v_on
            .map(|on| (on, self.board_v_off.unwrap_or(on)))
    }

    /// Roll half-steps per radian.
    pub fn roll_half_steps_per_rad(&self) -> f64 {
        self.roll_half_steps_per_deg.to_degrees()
    }

    /// The time a reply may take after a motion of `half_steps` (the largest count).
    pub fn reply_timeout(&self, half_steps: u64) -> std::time::Duration {
        std::time::Duration::from_millis(self.reply_timeout_ms)
            + std::time::Duration::from_secs_f64(half_steps as f64 / self.half_steps_per_s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_register_slack_and_limit_are_validated_by_name() {
        assert!(LiveConfig::default().validate().is_ok());
        for (config, name) in [
            (
                LiveConfig {
                    register_slack_half_steps: 101,
                    ..LiveConfig::default()
                },
                "live.register_slack_half_steps",
            ),
            (
                LiveConfig {
                    register_limit_half_steps: 99,
                    ..LiveConfig::default()
                },
                "live.register_limit_half_steps",
            ),
            (
                LiveConfig {
                    register_limit_half_steps: 1_000_001,
                    ..LiveConfig::default()
                },
                "live.register_limit_half_steps",
            ),
        ] {
            let e = config.validate().unwrap_err().to_string();
            assert!(e.contains(name), "{e}");
        }
    }

    #[test]
    fn the_roll_sign_and_scale_are_validated_by_name() {
        let d = LiveConfig::default();
        assert_eq!((d.roll_sign, d.roll_half_steps_per_deg), (1, 4.27));
        for (config, name) in [
            (
                LiveConfig {
                    roll_sign: 0,
                    ..d.clone()
                },
                "live.roll_sign",
            ),
            (
                LiveConfig {
                    roll_half_steps_per_deg: f64::NAN,
                    ..d.clone()
                },
                "live.roll_half_steps_per_deg",
            ),
            (
                LiveConfig {
                    roll_half_steps_per_deg: 0.0,
                    ..d.clone()
                },
                "live.roll_half_steps_per_deg",
            ),
        ] {
            let e = config.validate().unwrap_err().to_string();
            assert!(e.contains(name), "{e}");
        }
        let other = LiveConfig { roll_sign: -1, ..d };
        assert!(other.validate().is_ok());
    }

    #[test]
    fn the_board_range_thresholds_and_tolerance_are_validated_by_name() {
        let d = LiveConfig::default();
        assert_eq!((d.board_signal_min_v, d.board_signal_max_v), (0.0, 5.0));
        for (config, name) in [
            (
                LiveConfig {
                    board_signal_max_v: -1.0,
                    ..d.clone()
                },
                "live.board_signal_max_v",
            ),
            (
                LiveConfig {
                    board_signal_min_v: f64::NAN,
                    ..d.clone()
                },
                "live.board_signal_min_v",
            ),
            (
                LiveConfig {
                    board_bit_tolerance_v: -0.1,
                    ..d.clone()
                },
                "live.board_bit_tolerance_v",
            ),
            (
                LiveConfig {
                    board_v_on: Some(6.0),
                    ..d.clone()
                },
                "live.board_v_on",
            ),
            (
                LiveConfig {
                    board_v_on: Some(2.0),
                    board_v_off: Some(2.5),
                    ..d.clone()
                },
                "live.board_v_off",
            ),
            (
                LiveConfig {
                    board_quiet_ms: 5000,
                    ..d.clone()
                },
                "live.board_quiet_ms",
            ),
        ] {
            let e = config.validate().unwrap_err().to_string();
            assert!(e.contains(name), "{e}");
        }
        let ok = LiveConfig {
            board_v_on: Some(2.0),
            board_v_off: Some(1.8),
            ..d
        };
        assert!(ok.validate().is_ok());
        assert_eq!(ok.board_thresholds(), Some((2.0, 1.8)));
    }
}
