//! One row of `/events`: a request and the observation that answered it, in plain
//! numeric fields (no nested or array fields, so that `pandas.DataFrame(f["events"][:])`
//! works as it is).

use coincide_arm::{ArmConfig, Joint, Joints};
use coincide_engine::{Event, Observation, Phase, Request, Seek, SeekOutcome, Until};

/// One event. Angles in radians, half-steps as the arm's resolution gives them, time in
/// seconds since the recording started; `NaN` where a rig does not know a value.
#[derive(hdf5::H5Type, Debug, Clone, Copy, PartialEq)]
#[repr(C)]
pub struct EventRow {
    /// The request's number in the run, from 0.
    pub index: u32,
    pub time_s: f64,
    /// The phase, coded as in [`PHASE_CODES`].
    pub phase: u8,
    /// The phase's cycle (`lift`, `step1`, `step2`, `back_*`) or reading (`retreat`,
    /// `reread`); 0 for the others.
    pub cycle: u32,
    /// 0 read, 1 move, 2 seek, 3 roll (version 3).
    pub request: u8,
    /// 0 waist, 1 shoulder, 2 elbow; 255 for a read or a roll.
    pub joint: u8,
    /// The move's rotation, the seek's signed travel bound or the roll (rad); 0 for a
    /// read.
    pub delta_rad: f64,
    /// The seek's wanted state: 1 fired, 2 released; 0 otherwise.
    pub until: u8,
    /// The joint registers after the request (rad, from the rig's register zero).
    pub reg_waist_rad: f64,
    pub reg_shoulder_rad: f64,
    pub reg_elbow_rad: f64,
    /// The same registers in half-steps (rounded).
    pub reg_waist_half_steps: i64,
    pub reg_shoulder_half_steps: i64,
    pub reg_elbow_half_steps: i64,
    /// The trigger output after the request: 1 fired.
    pub fired: u8,
    /// 0 not a seek, 1 found, 2 exhausted (the whole travel passed).
    pub seek_outcome: u8,
    /// A found seek's travel (rad, unsigned); NaN otherwise.
    pub seek_travel_rad: f64,
    /// The sensor's analog signal (V) after the request; NaN where the rig has none.
    pub signal_v: f64,
    /// The rig's true pose after the request (work-space angles, rad); NaN where the rig
    /// does not know it (the live robot).
    pub true_waist_rad: f64,
    pub true_shoulder_rad: f64,
    pub true_elbow_rad: f64,
    /// Version 3: the wrist roll's register after the request (rad, from the rig's
    /// register zero); NaN where the rig has no roll (and in rows of older versions).
    pub reg_roll_rad: f64,
    /// Version 3: the rig's true wrist roll (rad); NaN where unknown.
    pub true_roll_rad: f64,
    /// Version 3: for a found seek, the signal (V) at the half-step before the switch
    /// (`Observation::signal_held_v`, fed back by a replay); NaN otherwise.
    pub signal_held_v: f64,
}

/// A row of a version 1 or 2 recording: the first 21 fields of [`EventRow`].
#[derive(hdf5::H5Type, Debug, Clone, Copy, PartialEq)]
#[repr(C)]
pub(crate) struct EventRowV2 {
    index: u32,
    time_s: f64,
    phase: u8,
    cycle: u32,
    request: u8,
    joint: u8,
    delta_rad: f64,
    until: u8,
    reg_waist_rad: f64,
    reg_shoulder_rad: f64,
    reg_elbow_rad: f64,
    reg_waist_half_steps: i64,
    reg_shoulder_half_steps: i64,
    reg_elbow_half_steps: i64,
    fired: u8,
    seek_outcome: u8,
    seek_travel_rad: f64,
    signal_v: f64,
    true_waist_rad: f64,
    true_shoulder_rad: f64,
    true_elbow_rad: f64,
}

impl From<EventRowV2> for EventRow {
    fn from(r: EventRowV2) -> Self {
        Self {
            index: r.index,
            time_s: r.time_s,
            phase: r.phase,
            cycle: r.cycle,
            request: r.request,
            joint: r.joint,
            delta_rad: r.delta_rad,
            until: r.until,
            reg_waist_rad: r.reg_waist_rad,
            reg_shoulder_rad: r.reg_shoulder_rad,
            reg_elbow_rad: r.reg_elbow_rad,
            reg_waist_half_steps: r.reg_waist_half_steps,
            reg_shoulder_half_steps: r.reg_shoulder_half_steps,
            reg_elbow_half_steps: r.reg_elbow_half_steps,
            fired: r.fired,
            seek_outcome: r.seek_outcome,
            seek_travel_rad: r.seek_travel_rad,
            signal_v: r.signal_v,
            true_waist_rad: r.true_waist_rad,
            true_shoulder_rad: r.true_shoulder_rad,
            true_elbow_rad: r.true_elbow_rad,
            reg_roll_rad: f64::NAN,
            true_roll_rad: f64::NAN,
            signal_held_v: f64::NAN,
        }
    }
}

/// The fields of a version 1 or 2 row: the first 21 of [`FIELDS`].
pub(crate) const V2_FIELDS: usize = 21;

/// The largest cycle or reading number a row may carry.
const MAX_CYCLE: u32 = 1_000_000;
/// The largest rotation a request may carry (rad): two turns.
const MAX_ROTATION_RAD: f64 = 4.0 * std::f64::consts::PI;
/// The largest register or true angle a row may carry (rad).
const MAX_REGISTER_RAD: f64 = 1000.0;
/// The largest analog signal a row may carry (V, either sign): a sensor's output is a few
/// volts; anything beyond a kilovolt is not a measurement but a damaged or made-up file.
pub const MAX_SIGNAL_V: f64 = 1e3;

/// SHA-256 (hex) of rows in the schema's canonical byte form: each row's 24 fields in
/// the schema's order, little-endian, packed (165 bytes a row: the `/events` attribute
/// `sha256` of a version-3 recording). In NumPy:
/// `np.asarray(rows, dtype=np.dtype(FIELDS)).tobytes()` with the fields little-endian
/// and in order.
pub fn events_sha256(rows: &[EventRow]) -> String {
    canonical_sha256(rows, FIELDS.len())
}

/// The same over each row's first 21 fields (141 bytes a row): the `sha256` of a
/// version-2 recording.
pub fn events_sha256_v2(rows: &[EventRow]) -> String {
    canonical_sha256(rows, V2_FIELDS)
}

fn canonical_sha256(rows: &[EventRow], fields: usize) -> String {
    let mut bytes = Vec::with_capacity(rows.len() * 165);
    for r in rows {
        bytes.extend_from_slice(&r.index.to_le_bytes());
        bytes.extend_from_slice(&r.time_s.to_le_bytes());
        bytes.push(r.phase);
        bytes.extend_from_slice(&r.cycle.to_le_bytes());
        bytes.push(r.request);
        bytes.push(r.joint);
        bytes.extend_from_slice(&r.delta_rad.to_le_bytes());
        bytes.push(r.until);
        for x in [r.reg_waist_rad, r.reg_shoulder_rad, r.reg_elbow_rad] {
            bytes.extend_from_slice(&x.to_le_bytes());
        }
        for x in [
            r.reg_waist_half_steps,
            r.reg_shoulder_half_steps,
            r.reg_elbow_half_steps,
        ] {
            bytes.extend_from_slice(&x.to_le_bytes());
        }
        bytes.push(r.fired);
        bytes.push(r.seek_outcome);
        for x in [
            r.seek_travel_rad,
            r.signal_v,
            r.true_waist_rad,
            r.true_shoulder_rad,
            r.true_elbow_rad,
        ] {
            bytes.extend_from_slice(&x.to_le_bytes());
        }
        if fields > V2_FIELDS {
            for x in [r.reg_roll_rad, r.true_roll_rad, r.signal_held_v] {
                bytes.extend_from_slice(&x.to_le_bytes());
            }
        }
    }
    crate::sha256_hex(&bytes)
}

/// The fields of `/events` with their types, in the schema's order.
pub(crate) const FIELDS: [(&str, hdf5::types::TypeDescriptor); 24] = {
    use hdf5::types::{FloatSize::U8 as F8, IntSize, TypeDescriptor as T};
    [
        ("index", T::Unsigned(IntSize::U4)),
        ("time_s", T::Float(F8)),
        ("phase", T::Unsigned(IntSize::U1)),
        ("cycle", T::Unsigned(IntSize::U4)),
        ("request", T::Unsigned(IntSize::U1)),
        ("joint", T::Unsigned(IntSize::U1)),
        ("delta_rad", T::Float(F8)),
        ("until", T::Unsigned(IntSize::U1)),
        ("reg_waist_rad", T::Float(F8)),
        ("reg_shoulder_rad", T::Float(F8)),
        ("reg_elbow_rad", T::Float(F8)),
        ("reg_waist_half_steps", T::Integer(IntSize::U8)),
        ("reg_shoulder_half_steps", T::Integer(IntSize::U8)),
        ("reg_elbow_half_steps", T::Integer(IntSize::U8)),
        ("fired", T::Unsigned(IntSize::U1)),
        ("seek_outcome", T::Unsigned(IntSize::U1)),
        ("seek_travel_rad", T::Float(F8)),
        ("signal_v", T::Float(F8)),
        ("true_waist_rad", T::Float(F8)),
        ("true_shoulder_rad", T::Float(F8)),
        ("true_elbow_rad", T::Float(F8)),
        ("reg_roll_rad", T::Float(F8)),
        ("true_roll_rad", T::Float(F8)),
        ("signal_held_v", T::Float(F8)),
    ]
};

/// The phase codes of the `phase` field, in order; `lift` to `back_elbow`, `retreat`
/// and `reread` carry a number in `cycle`.
pub const PHASE_CODES: [&str; 16] = [
    "read_start",
    "precise_shoulder_down",
    "precise_elbow_to_head",
    "precise_shoulder_back",
    "precise_elbow_back",
    "precise_lift",
    "waist_shoulder_down",
    "waist_find_line_a",
    "waist_offset",
    "lift",
    "step1",
    "step2",
    "back_shoulder",
    "back_elbow",
    "retreat",
    "reread",
];

pub(crate) fn phase_codes_text() -> String {
    PHASE_CODES
        .iter()
        .enumerate()
        .map(|(i, n)| format!("{i} {n}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// A phase's code and number.
pub fn phase_code(phase: Phase) -> (u8, u32) {
    match phase {
        Phase::ReadStart => (0, 0),
        Phase::PreciseShoulderDown => (1, 0),
        Phase::PreciseElbowToHead => (2, 0),
        Phase::PreciseShoulderBack => (3, 0),
        Phase::PreciseElbowBack => (4, 0),
        Phase::PreciseLift => (5, 0),
        Phase::WaistShoulderDown => (6, 0),
        Phase::WaistFindLineA => (7, 0),
        Phase::WaistOffset => (8, 0),
        Phase::Lift(c) => (9, c),
        Phase::Step1(c) => (10, c),
        Phase::Step2(c) => (11, c),
        Phase::BackShoulder(c) => (12, c),
        Phase::BackElbow(c) => (13, c),
        Phase::Retreat(n) => (14, n),
        Phase::Reread(n) => (15, n),
        Phase::ProbeUp => (16, 0),
    }
}

fn phase_from(code: u8, n: u32) -> Option<Phase> {
    Some(match code {
        0 => Phase::ReadStart,
        1 => Phase::PreciseShoulderDown,
        2 => Phase::PreciseElbowToHead,
        3 => Phase::PreciseShoulderBack,
        4 => Phase::PreciseElbowBack,
        5 => Phase::PreciseLift,
        6 => Phase::WaistShoulderDown,
        7 => Phase::WaistFindLineA,
        8 => Phase::WaistOffset,
        9 => Phase::Lift(n),
        10 => Phase::Step1(n),
        11 => Phase::Step2(n),
        12 => Phase::BackShoulder(n),
        13 => Phase::BackElbow(n),
        14 => Phase::Retreat(n),
        15 => Phase::Reread(n),
        16 => Phase::ProbeUp,
        _ => return None,
    })
}

fn joint_code(j: Joint) -> u8 {
    match j {
        Joint::Waist => 0,
        Joint::Shoulder => 1,
        Joint::Elbow => 2,
    }
}

fn joint_from(code: u8) -> Option<Joint> {
    Joint::ALL.get(usize::from(code)).copied()
}

impl EventRow {
    /// The row of one event, `time_s` after the recording started.
    pub fn from_event(ev: &Event, time_s: f64, arm: &ArmConfig) -> Self {
        let (phase, cycle) = phase_code(ev.phase);
        let (request, joint, delta_rad, until) = match ev.request {
            Request::Read => (0, 255, 0.0, 0),
            Request::Move { joint, delta_rad } => (1, joint_code(joint), delta_rad, 0),
            Request::Roll { delta_rad } => (3, 255, delta_rad, 0),
            Request::Seek(s) => (
                2,
                joint_code(s.joint),
                s.delta_rad,
                match s.until {
                    Until::Fired => 1,
                    Until::Released => 2,
                },
            ),
        };
        let o = &ev.observation;
        let steps = arm.to_half_steps(&o.registers);
        let (seek_outcome, seek_travel_rad) = match o.seek {
            None => (0, f64::NAN),
            Some(SeekOutcome::Found { travel_rad }) => (1, travel_rad),
            Some(SeekOutcome::Exhausted) => (2, f64::NAN),
        };
        let truth = ev
            .truth
            .unwrap_or(Joints::new(f64::NAN, f64::NAN, f64::NAN));
        Self {
            index: ev.index,
            time_s,
            phase,
            cycle,
            request,
            joint,
            delta_rad,
            until,
            reg_waist_rad: o.registers.waist_rad,
            reg_shoulder_rad: o.registers.shoulder_rad,
            reg_elbow_rad: o.registers.elbow_rad,
            reg_waist_half_steps: steps.waist,
            reg_shoulder_half_steps: steps.shoulder,
            reg_elbow_half_steps: steps.elbow,
            fired: u8::from(o.fired),
            seek_outcome,
            seek_travel_rad,
            signal_v: ev.signal_v.unwrap_or(f64::NAN),
            true_waist_rad: truth.waist_rad,
            true_shoulder_rad: truth.shoulder_rad,
            true_elbow_rad: truth.elbow_rad,
            reg_roll_rad: o.roll_rad.unwrap_or(f64::NAN),
            true_roll_rad: ev.truth_roll_rad.unwrap_or(f64::NAN),
            signal_held_v: o.signal_held_v.unwrap_or(f64::NAN),
        }
    }

    /// Whether every code is one the schema defines, and the values are consistent
    /// within the row: the codes a request kind allows, finite numbers in range, a
    /// found seek's travel within its bound, NaN only where the schema allows it.
    pub fn check(&self) -> Result<(), String> {
        let phase = self.phase()?;
        let numbered = matches!(
            phase,
            Phase::Lift(_)
                | Phase::Step1(_)
                | Phase::Step2(_)
                | Phase::BackShoulder(_)
                | Phase::BackElbow(_)
                | Phase::Retreat(_)
                | Phase::Reread(_)
        );
        if !numbered && self.cycle != 0 {
            return Err(format!(
                "cycle = {}: phase {} carries no number (0)",
                self.cycle,
                PHASE_CODES[usize::from(self.phase)]
            ));
        }
        if self.cycle > MAX_CYCLE {
            return Err(format!("cycle = {}: more than {MAX_CYCLE}", self.cycle));
        }
        let request = self.request()?;
        match request {
            Request::Read if self.joint != 255 || self.delta_rad != 0.0 || self.until != 0 => {
                return Err(format!(
                    "a read has joint = 255, delta_rad = 0 and until = 0, not {}, {}, {}",
                    self.joint, self.delta_rad, self.until
                ))
            }
            Request::Move { .. } if self.until != 0 => {
                return Err(format!("until = {}: only a seek has one (0)", self.until))
            }
            Request::Roll { .. } if self.joint != 255 || self.until != 0 => {
                return Err(format!(
                    "a roll has joint = 255 and until = 0, not {}, {}",
                    self.joint, self.until
                ))
            }
            _ => {}
        }
        if self.delta_rad.abs() > MAX_ROTATION_RAD {
            return Err(format!(
                "delta_rad = {}: more than a turn ({MAX_ROTATION_RAD} rad)",
                self.delta_rad
            ));
        }
        let o = self.observation()?;
        for (name, r) in [
            ("reg_waist_rad", o.registers.waist_rad),
            ("reg_shoulder_rad", o.registers.shoulder_rad),
            ("reg_elbow_rad", o.registers.elbow_rad),
        ] {
            if r.abs() > MAX_REGISTER_RAD {
                return Err(format!("{name} = {r}: beyond ±{MAX_REGISTER_RAD} rad"));
            }
        }
        match (self.seek_outcome, self.seek_travel_rad) {
            (1, t) if !(t.is_finite() && t >= 0.0 && t <= self.delta_rad.abs() + 1e-9) => {
                return Err(format!(
                    "seek_travel_rad = {t}: a found seek's travel is between 0 and its bound |delta_rad| = {}",
                    self.delta_rad.abs()
                ))
            }
            (0 | 2, t) if !t.is_nan() => {
                return Err(format!(
                    "seek_travel_rad = {t}: NaN unless a seek found its edge"
                ))
            }
            _ => {}
        }
        if !(self.time_s.is_finite() && self.time_s >= 0.0) {
            return Err(format!("time_s = {}: a time from 0 on", self.time_s));
        }
        if self.signal_v.is_infinite() || self.signal_v.abs() > MAX_SIGNAL_V {
            return Err(format!(
                "signal_v = {}: a sensor's voltage within ±{MAX_SIGNAL_V} V, or NaN",
                self.signal_v
            ));
        }
        let truth = [
            self.true_waist_rad,
            self.true_shoulder_rad,
            self.true_elbow_rad,
        ];
        if !(truth.iter().all(|t| t.is_nan())
            || truth
                .iter()
                .all(|t| t.is_finite() && t.abs() <= MAX_REGISTER_RAD))
        {
            return Err(format!(
                "the true pose {truth:?}: three finite angles, or three NaN"
            ));
        }
        for (name, r) in [
            ("reg_roll_rad", self.reg_roll_rad),
            ("true_roll_rad", self.true_roll_rad),
        ] {
            if !(r.is_nan() || (r.is_finite() && r.abs() <= MAX_REGISTER_RAD)) {
                return Err(format!(
                    "{name} = {r}: a finite angle within ±{MAX_REGISTER_RAD} rad, or NaN"
                ));
            }
        }
        if self.request == 3 && self.reg_roll_rad.is_nan() {
            return Err("a roll's row needs the roll register (reg_roll_rad)".into());
        }
        let h = self.signal_held_v;
        if !(h.is_nan() || (h.is_finite() && h.abs() <= MAX_SIGNAL_V && self.seek_outcome == 1)) {
            return Err(format!(
                "signal_held_v = {h}: a voltage within ±{MAX_SIGNAL_V} V on a found seek's row, NaN otherwise"
            ));
        }
        Ok(())
    }

    pub fn phase(&self) -> Result<Phase, String> {
        phase_from(self.phase, self.cycle).ok_or_else(|| {
            format!(
                "phase = {}: not a phase code (0 to {})",
                self.phase,
                PHASE_CODES.len() - 1
            )
        })
    }

    pub fn request(&self) -> Result<Request, String> {
        let joint = || {
            joint_from(self.joint).ok_or_else(|| {
                format!(
                    "joint = {}: not a joint code (0 waist, 1 shoulder, 2 elbow)",
                    self.joint
                )
            })
        };
        if !self.delta_rad.is_finite() {
            return Err(format!(
                "delta_rad = {}: not a finite angle",
                self.delta_rad
            ));
        }
        match self.request {
            0 => Ok(Request::Read),
            1 => Ok(Request::Move {
                joint: joint()?,
                delta_rad: self.delta_rad,
            }),
            2 => Ok(Request::Seek(Seek {
                joint: joint()?,
                delta_rad: self.delta_rad,
                until: match self.until {
                    1 => Until::Fired,
                    2 => Until::Released,
                    u => {
                        return Err(format!(
                            "until = {u}: a seek needs 1 (fired) or 2 (released)"
                        ))
                    }
                },
            })),
            3 => Ok(Request::Roll {
                delta_rad: self.delta_rad,
            }),
            r => Err(format!(
                "request = {r}: not a request code (0 read, 1 move, 2 seek, 3 roll)"
            )),
        }
    }

    pub fn observation(&self) -> Result<Observation, String> {
        let registers = Joints::new(
            self.reg_waist_rad,
            self.reg_shoulder_rad,
            self.reg_elbow_rad,
        );
        if !registers.is_finite() {
            return Err("the registers are not finite".into());
        }
        let seek = match self.seek_outcome {
            0 => None,
            1 => Some(SeekOutcome::Found {
                travel_rad: self.seek_travel_rad,
            }),
            2 => Some(SeekOutcome::Exhausted),
            s => {
                return Err(format!(
                    "seek_outcome = {s}: not an outcome code (0 none, 1 found, 2 exhausted)"
                ))
            }
        };
        if (self.request == 2) != seek.is_some() {
            return Err("a seek needs a seek outcome (1 or 2), and only a seek has one".into());
        }
        let fired = match self.fired {
            0 => false,
            1 => true,
            f => return Err(format!("fired = {f}: 0 or 1")),
        };
        Ok(Observation {
            registers,
            fired,
            seek,
            signal_v: self.signal_v.is_finite().then_some(self.signal_v),
            signal_held_v: self.signal_held_v.is_finite().then_some(self.signal_held_v),
            roll_rad: self.reg_roll_rad.is_finite().then_some(self.reg_roll_rad),
        })
    }

    /// The true wrist roll (rad), where the row has one.
    pub fn truth_roll(&self) -> Option<f64> {
        self.true_roll_rad.is_finite().then_some(self.true_roll_rad)
    }

    /// The true pose, where the row has one.
    pub fn truth(&self) -> Option<Joints> {
        let t = Joints::new(
            self.true_waist_rad,
            self.true_shoulder_rad,
            self.true_elbow_rad,
        );
        t.is_finite().then_some(t)
    }
}
