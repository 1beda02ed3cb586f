//! What the runs of a simulated study share, what each draws, and running one.

use coincide_arm::{Joint, Joints};
use coincide_engine::{
    run as run_engine, Actuators, Engine, IdealPathSensor, IdealSensor, PathSensor, Request, Rig,
    SteppedRig,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::{RunResult, RunRow};
use crate::error::check_probability;
use crate::sensor::{physical_sensor, PhysicalSpec, SensorReport};
use crate::{Error, Settings};

/// How the simulated runs of a study are made (the options `study` shares with
/// `init --rig sim`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimStudy {
    pub settings: Settings,
    pub sensor: crate::SensorKind,
    /// The physical sensor, with `sensor = physical`.
    pub physical: PhysicalSpec,
    /// The nominal start pose (deg).
    pub start_deg: [f64; 3],
    /// Start poses are drawn uniformly within ± this of the nominal start, per joint (deg).
    pub spread_deg: f64,
    /// Before each run every joint travels a random distance within ± this to reach its
    /// start (deg), so that the backlash is taken up from either side.
    pub travel_deg: f64,
    pub backlash_half_steps: u32,
    pub missed_step_probability: f64,
    /// The study's seed: run i draws from (seed, i) alone.
    pub seed: u64,
    /// The simulation's true sensor and print, where they are not `physical`
    /// (`--true-sensor`, `--true-inks`, or a sweep of a `true-*` parameter): the
    /// simulated sensor is built from it, the engine and its model from `physical`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub true_physical: Option<PhysicalSpec>,
    /// The simulation's true mount offset of the sensor package off the wrist's roll
    /// axis (mm; `--mount-offset`): it moves the footprint at roll 0 too.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub true_mount_offset_mm: Option<[f64; 2]>,
}

impl SimStudy {
    /// Checks the ranges of the shared options.
    pub fn validate(&self) -> Result<(), Error> {
        for (name, v, max) in [
            ("--spread", self.spread_deg, 10.0),
            ("--travel", self.travel_deg, 30.0),
        ] {
            if !(v.is_finite() && (0.0..=max).contains(&v)) {
                return Err(Error::out_of_range(
                    name,
                    v,
                    format!("must lie in [0, {max}] degrees"),
                ));
            }
        }
        check_probability("--missed-steps", self.missed_step_probability)?;
        if self.true_physical.is_some() && self.sensor == crate::SensorKind::Ideal {
            return Err(Error::Conflict(
                "--true-sensor and --true-inks need the physical sensor: the ideal sensor has no optics or print to differ; leave out --sensor ideal".into(),
            ));
        }
        if self.start_deg.iter().any(|v| !v.is_finite()) {
            return Err(Error::out_of_range(
                "--start",
                format!("{:?}", self.start_deg),
                "every angle must be a finite number of degrees",
            ));
        }
        self.settings.validate_engine()
    }

    /// The nominal start as joints.
    pub fn start(&self) -> Joints {
        let s = self.start_deg;
        Joints::from_deg(s[0], s[1], s[2])
    }
}

/// The generator of run `index` of a study seeded `seed`: ChaCha8 seeded with the study
/// seed, on the stream `index`. Nothing else feeds it.
pub fn run_rng(seed: u64, index: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(index);
    rng
}

/// What one run drew: its true start, the travel before it, the seed of its actuators
/// and sensor noise.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Draw {
    /// The run's seed (missed steps, sensor noise).
    pub seed: u64,
    /// The start pose (deg).
    pub start_deg: [f64; 3],
    /// The travel to it, per joint (deg).
    pub travel_deg: [f64; 3],
}

const JOINTS: [Joint; 3] = [Joint::Waist, Joint::Shoulder, Joint::Elbow];

impl Draw {
    /// Run `index`'s draw: offsets within ± `spread_deg` of `nominal`, travels within
    /// ± `travel_deg`, and a seed.
    pub fn new(seed: u64, index: u64, nominal: Joints, spread_deg: f64, travel_deg: f64) -> Self {
        let mut rng = run_rng(seed, index);
        let mut start_deg = [0.0; 3];
        let mut travel = [0.0; 3];
        for (k, joint) in JOINTS.iter().enumerate() {
            let offset: f64 = rng.random_range(-1.0..=1.0) * spread_deg;
            start_deg[k] = nominal.get(*joint).to_degrees() + offset;
            travel[k] = rng.random_range(-1.0..=1.0) * travel_deg;
        }
        Self {
            seed: rng.random(),
            start_deg,
            travel_deg: travel,
        }
    }

    fn start(&self) -> Joints {
        let s = self.start_deg;
        Joints::from_deg(s[0], s[1], s[2])
    }
}

/// A study's sensor and the settings its engines run with; reused run after run (the
/// physical sensor's artwork and tables are made once).
pub(crate) struct Runner {
    sensor: Option<Box<dyn PathSensor>>,
    pub(crate) settings: Settings,
    /// The settings without edge compensation, where the study runs every draw both
    /// ways (side by side).
    plain: Option<Settings>,
    /// The settings with the configured sensor's model (`--compensation model`), where
    /// the study's compensation is a file and every draw is run with the model too.
    model_only: Option<Settings>,
    pub(crate) report: SensorReport,
}

/// One run of a study, as [`run_all`] asks for it: run the draw (with the engine's
/// start estimate, `None`: the true start), or a row that needs no run.
pub(crate) enum Job {
    Run(Draw, Option<Joints>),
    Row(RunRow),
}

/// The runs `indices` of a study on all cores: each thread has its own copy of `runner`
/// and takes the next index when it is free; a run's row depends on its index alone
/// (its draw and seed), not on which thread ran it or in what order, so the rows are
/// those of running them one at a time (tested). Where the sensor cannot be copied (the
/// GPU) it is shared in lockstep by [`LOCKSTEP_SLOTS`] threads instead, one backend call
/// a round for all of them. `progress(done, of)` is called as rows come in.
pub(crate) fn run_all(
    runner: &mut Runner,
    sim: &SimStudy,
    indices: std::ops::Range<u64>,
    job: &(dyn Fn(u64) -> Job + Sync),
    progress: &mut dyn FnMut(u64, u64),
) -> Vec<RunRow> {
    let n = indices.end.saturating_sub(indices.start);
    let threads = std::thread::available_parallelism()
        .map_or(1, |t| t.get())
        .min(n.max(1) as usize);
    let mut copies: Vec<Runner> = (1..threads).map_while(|_| runner.try_clone()).collect();
    let mut lockstep = false;
    if copies.is_empty() && n > 1 {
        // A sensor that cannot be copied (the GPU) may still be shared in lockstep: many
        // runs at once, their pending batches answered together each round.
        copies = runner.lockstep((n as usize).min(LOCKSTEP_SLOTS));
        lockstep = !copies.is_empty();
    }
    let mut rows = Vec::with_capacity(n as usize);
    if copies.is_empty() {
        for (k, i) in indices.enumerate() {
            rows.push(match job(i) {
                Job::Run(draw, estimate) => runner.run(sim, i, draw, estimate),
                Job::Row(row) => row,
            });
            progress(k as u64 + 1, n);
        }
        return rows;
    }
    let next = std::sync::atomic::AtomicU64::new(indices.start);
    let (tx, rx) = std::sync::mpsc::channel::<RunRow>();
    std::thread::scope(|scope| {
        for r in copies.iter_mut().chain(std::iter::once(runner)) {
            let (tx, next) = (tx.clone(), &next);
            scope.spawn(move || {
                loop {
                    let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    if i >= indices.end {
                        break;
                    }
                    let row = match job(i) {
                        Job::Run(draw, estimate) => r.run(sim, i, draw, estimate),
                        Job::Row(row) => row,
                    };
                    if tx.send(row).is_err() {
                        break;
                    }
                }
                // In lockstep a thread whose runs are over leaves the round at once (its share
                // dropped), or the others would wait for it.
                if lockstep {
                    r.sensor = None;
                }
            });
        }
        drop(tx);
        for row in rx {
            rows.push(row);
            progress(rows.len() as u64, n);
        }
    });
    rows.sort_by_key(|r| r.index);
    rows
}

/// Runs a study keeps going at once on a backend shared in lockstep.
const LOCKSTEP_SLOTS: usize = 32;

impl Runner {
    /// `slots − 1` more runners sharing this one's sensor in lockstep (this one takes
    /// the last share); none where the sensor cannot be shared.
    fn lockstep(&mut self, slots: usize) -> Vec<Runner> {
        let Some(sensor) = self.sensor.take() else {
            return Vec::new();
        };
        match sensor.lockstep(slots) {
            Ok(mut shares) => {
                self.sensor = shares.pop();
                shares
                    .into_iter()
                    .map(|s| Runner {
                        sensor: Some(s),
                        settings: self.settings.clone(),
                        plain: self.plain.clone(),
                        model_only: self.model_only.clone(),
                        report: self.report.clone(),
                    })
                    .collect()
            }
            Err(sensor) => {
                self.sensor = Some(sensor);
                Vec::new()
            }
        }
    }

    /// A copy for another thread; `None` where the sensor cannot be copied.
    fn try_clone(&self) -> Option<Runner> {
        let sensor = match &self.sensor {
            Some(s) => Some(s.try_clone()?),
            None => None,
        };
        Some(Runner {
            sensor,
            settings: self.settings.clone(),
            plain: self.plain.clone(),
            model_only: self.model_only.clone(),
            report: self.report.clone(),
        })
    }

    /// The sensor of `sim` for `settings` (a sweep's value changes them) and `physical`,
    /// the engine's edge model as `physical.compensation` says; the simulated sensor
    /// `truth`'s where it is given (the engine's settings stay `physical`'s). With
    /// `compare`, every draw is run without compensation too (where there is one to
    /// compare), and where the compensation is a file, with the configured sensor's
    /// model too.
    pub(crate) fn new(
        sim: &SimStudy,
        settings: Settings,
        physical: &PhysicalSpec,
        truth: Option<&PhysicalSpec>,
        compare: bool,
        verbose: bool,
        notes: &mut dyn std::io::Write,
    ) -> Result<Self, Error> {
        let mut settings = settings;
        let mut plain = None;
        let mut model_only = None;
        let (sensor, report): (Box<dyn PathSensor>, SensorReport) = match sim.sensor {
            crate::SensorKind::Ideal => {
                let printed = settings.target.clone();
                crate::compensation::apply(
                    physical.compensation,
                    None,
                    &mut settings,
                    &printed,
                    1.0,
                )?;
                (
                    Box::new(IdealPathSensor::new(
                        IdealSensor::new(settings.engine.trigger_height_mm),
                        settings.target.clone(),
                    )),
                    SensorReport::ideal(&settings),
                )
            }
            crate::SensorKind::Physical => {
                let mut b = physical_sensor(physical, &settings, &settings.target, verbose, notes)?;
                settings.engine.sensing_floor_mm =
                    settings.engine.sensing_floor_mm.max(b.sensing_floor_mm);
                let printed = settings.target.clone();
                if compare && physical.compensation != crate::Compensation::None {
                    let mut s = settings.clone();
                    s.engine.edge_model = coincide_engine::EdgeModel::none();
                    plain = Some(s);
                }
                if compare && physical.compensation == crate::Compensation::Given {
                    let mut s = settings.clone();
                    crate::compensation::apply_physical(
                        crate::Compensation::Model,
                        physical,
                        &mut b.sensor,
                        &mut s,
                        &printed,
                        1.0,
                    )?;
                    model_only = Some(s);
                }
                crate::compensation::apply_physical(
                    physical.compensation,
                    physical,
                    &mut b.sensor,
                    &mut settings,
                    &printed,
                    1.0,
                )?;
                // The simulated sensor: the true one where there is one (calibrated over
                // its own paper at h), the configured one otherwise.
                let simulated = match truth {
                    Some(t) => crate::execute::true_sensor(t, &settings, &printed)?,
                    None => b,
                };
                // The engine reads the rig's own trigger: the thresholds set on it.
                let t = simulated.sensor.sensor();
                let thresholds = Some((t.v_on(), t.v_off()));
                for s in [Some(&mut settings), model_only.as_mut()]
                    .into_iter()
                    .flatten()
                {
                    crate::compensation::use_signal(s, physical.signal, thresholds);
                }
                (
                    Box::new(simulated.sensor),
                    SensorReport::Physical(Box::new(simulated.report)),
                )
            }
        };
        Ok(Self {
            sensor: Some(sensor),
            settings,
            plain,
            model_only,
            report,
        })
    }

    /// Runs the initialization of `draw` (see [`Runner::run_with`]), and again without
    /// compensation, and with the model's, where this runner compares.
    pub(crate) fn run(
        &mut self,
        sim: &SimStudy,
        index: u64,
        draw: Draw,
        estimate: Option<Joints>,
    ) -> RunRow {
        let settings = self.settings.clone();
        let plain = self.plain.clone();
        let model_only = self.model_only.clone();
        let mut row = self.run_with(&settings, sim, index, draw.clone(), estimate);
        if let Some(p) = plain {
            row.uncompensated = Some(self.run_with(&p, sim, index, draw.clone(), estimate).result);
        }
        if let Some(m) = model_only {
            row.model_only = Some(self.run_with(&m, sim, index, draw, estimate).result);
        }
        row
    }

    /// Runs the initialization of `draw` on the stepped rig: the rig starts `travel`
    /// before the start pose and moves there, then the engine runs from `estimate`
    /// (`None`: the true start, a perfect operator). The row keeps the lowest face height
    /// the arm reached and whether it touched the surface.
    fn run_with(
        &mut self,
        s: &Settings,
        sim: &SimStudy,
        index: u64,
        draw: Draw,
        estimate: Option<Joints>,
    ) -> RunRow {
        let Some(mut sensor) = self.sensor.take() else {
            return row(
                index,
                draw,
                Err(RunResult::failed(
                    "the study's sensor was lost by an earlier run",
                )),
                None,
            );
        };
        sensor.reseed(draw.seed);
        let start = draw.start();
        let mut before = start;
        for (k, joint) in JOINTS.iter().enumerate() {
            before.set(*joint, before.get(*joint) - draw.travel_deg[k].to_radians());
        }
        let b = i64::from(sim.backlash_half_steps);
        let actuators = Actuators {
            backlash_half_steps: [b, b, b],
            roll_backlash_half_steps: b,
            missed_step_probability: sim.missed_step_probability,
            seed: draw.seed,
        };
        let rig =
            SteppedRig::with_sensor(s.arm.clone(), sensor, actuators, before).and_then(
                |r| match sim.true_mount_offset_mm {
                    Some(m) => r.with_mount_offset(m),
                    None => Ok(r),
                },
            );
        let mut rig = match rig {
            Ok(r) => r,
            Err(e) => return row(index, draw, Err(RunResult::failed(e)), None),
        };
        // The positioning before the run (a person's, not the procedure's): its lowest
        // face and any contact are not the run's.
        let mut pre = Ok(());
        for (k, joint) in JOINTS.iter().enumerate() {
            if pre.is_ok() {
                pre = rig
                    .execute(&Request::Move {
                        joint: *joint,
                        delta_rad: draw.travel_deg[k].to_radians(),
                    })
                    .map(|_| ());
            }
        }
        let mut lowest = s.arm.sensor_face(&rig.truth_pose()).height_mm;
        let arm = s.arm.clone();
        let mut previous = rig.truth_pose();
        let mut track = |ev: &coincide_engine::Event| {
            if let Some(t) = ev.truth {
                for joint in JOINTS {
                    let d = t.get(joint) - previous.get(joint);
                    if d != 0.0 {
                        lowest = lowest.min(arm.lowest_face_mm(&previous, joint, d));
                    }
                }
                previous = t;
            }
        };
        let mut contact_mm = None;
        let outcome = match pre {
            Err(e) => {
                // Not the run's: neither its lowest face nor a contact.
                self.sensor = Some(rig.into_sensor());
                return row(
                    index,
                    draw,
                    Err(RunResult::not_started(format!(
                        "positioning the arm before the run (not the procedure): {e}"
                    ))),
                    None,
                );
            }
            Ok(()) => Engine::new(
                s.arm.clone(),
                &s.target,
                s.engine.clone(),
                estimate.unwrap_or(start),
            )
            .map_err(RunResult::failed)
            .and_then(|mut engine| {
                run_engine(&mut engine, &mut rig, &mut track).map_err(|e| match &e {
                    coincide_engine::RunError::Rig { phase, source } => {
                        // A motion stopped at the surface: how far it would have gone.
                        if let coincide_engine::RigError::Collision { height_mm, .. } = source {
                            contact_mm = Some(*height_mm);
                        }
                        RunResult::from_rig(source, &format!("{phase}: "))
                    }
                    _ => RunResult::failed(e),
                })
            }),
        };
        let truth = rig.truth_pose();
        let lowest = contact_mm.map_or(lowest, |h| lowest.min(h));
        let result = outcome.map(|o| {
            let w = s.arm.wrist(&truth);
            let d = s.arm.to_half_steps(&truth) - s.arm.to_half_steps(&o.pose);
            RunResult::Ok {
                error_x_um: 1000.0 * (w.radial_mm - o.wrist.radial_mm),
                error_y_um: 1000.0 * (w.height_mm - o.wrist.height_mm),
                joint_error_half_steps: [d.waist, d.shoulder, d.elbow],
            }
        });
        self.sensor = Some(rig.into_sensor());
        row(index, draw, result, Some(lowest))
    }
}

fn row(
    index: u64,
    draw: Draw,
    result: Result<RunResult, RunResult>,
    lowest_face_mm: Option<f64>,
) -> RunRow {
    RunRow {
        index,
        draw,
        value: None,
        lowest_face_mm,
        result: result.unwrap_or_else(|failed| failed),
        uncompensated: None,
        model_only: None,
    }
}
