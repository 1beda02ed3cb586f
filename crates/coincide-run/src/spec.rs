//! What a run is made from: [`RunSpec`], resolved from options and files before anything
//! is built, kept in every recording (`/config` attribute `run_json`) and run again by
//! [`crate::resimulate`].

use coincide_arm::Joints;
use coincide_artwork::Inks;
use coincide_sensor::SensorConfig;
use serde::{Deserialize, Serialize};

use crate::sensor::PhysicalSpec;
use crate::settings::Settings;

/// The version of [`RunSpec`] this library writes. Version 1 is the layout before the
/// field `spec_version` existed (no `artwork`, no `inks`); it reads unchanged. Before
/// version 3, backend `cpu` named the reference integrator (now `reference`; `cpu` is
/// the fast method): [`RunSpec::upgrade`] reads it so. Version 5 added the simulation's
/// true sensor and inks (`true_sensor_config`, `true_inks`; absent before: the
/// configured ones), and what the engine reads of the sensor (`signal`; absent
/// before: the trigger bit alone), and the package's true mount offset off the wrist's
/// roll axis (`true_mount_offset_mm`; absent before: centred on the axis).
pub const RUN_SPEC_VERSION: u32 = 5;

fn version_1() -> u32 {
    1
}

pub use crate::artwork::ArtworkFile;
pub use crate::kinds::{RigKind, SensorKind};
pub use coincide_render::Backend;

/// Everything a run is made from, resolved from the options and files: what `--record`
/// keeps and [`crate::resimulate`] runs again.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSpec {
    /// The layout of this description ([`RUN_SPEC_VERSION`]; 1 where it is missing).
    #[serde(default = "version_1")]
    pub spec_version: u32,
    pub rig: RigKind,
    pub sensor: SensorKind,
    pub backend: Backend,
    /// The operator's start estimate (deg): what the engine is told.
    pub start_deg: [f64; 3],
    /// Where a simulated arm really starts (deg); `None`: at the estimate (a perfect
    /// operator). Only the simulation knows it, and only to score the run.
    #[serde(default)]
    pub true_start_deg: Option<[f64; 3]>,
    /// Where a simulated sensor package's centre really sits off the wrist's roll axis
    /// (mm, the package frame at roll 0: along the arm's plane, across it); `None`: on
    /// the axis. The engine believes the arm settings' `wrist.mount_offset_mm`. Version 5.
    #[serde(default)]
    pub true_mount_offset_mm: Option<[f64; 2]>,
    /// The rig's target has line A this far from the waist axis beyond the descriptor's
    /// e (mm); the engine assumes the descriptor.
    pub misplace_e_mm: f64,
    pub backlash_half_steps: u32,
    /// Probability that a commanded half-step is lost.
    pub missed_steps: f64,
    /// Seed of the missed steps and the sensor noise.
    pub seed: u64,
    /// Resolution the built-in artwork is rendered at (dpi).
    pub dpi: f64,
    /// The ink the target is printed with (a name in `inks`).
    pub ink: String,
    /// Angle from the arm's plane to the sensor's baseline (deg).
    pub baseline_deg: f64,
    /// The physical sensor's settings (`None`: the reference sensor).
    pub sensor_config: Option<SensorConfig>,
    /// Artwork from a file instead of the target rendered at `dpi`.
    #[serde(default)]
    pub artwork: Option<ArtworkFile>,
    /// Infrared reflectances by name, `paper` included (`None`: the defaults).
    #[serde(default)]
    pub inks: Option<Inks>,
    /// The simulated sensor's true settings, where they are not the configured ones
    /// (`--true-sensor`; version 5): the simulation's sensor is built from them, the
    /// engine and its model from `sensor_config`. Only the simulation knows them.
    #[serde(default)]
    pub true_sensor_config: Option<SensorConfig>,
    /// The true reflectances of the simulated print, `paper` included, where they are
    /// not the configured ones (`--true-inks`; version 5). The simulated sensor's
    /// thresholds are set over the true paper, as an operator sets them.
    #[serde(default)]
    pub true_inks: Option<Inks>,
    /// A fault of the simulated physical sensor: it sees no light.
    #[serde(default)]
    pub dead_sensor: bool,
    /// The live link, with `rig = live`.
    pub live: Option<LiveSpec>,
    /// Where the engine's edge model comes from (version 4; before it, the settings'
    /// edge model, which did not exist: none).
    #[serde(default = "crate::kinds::Compensation::absent")]
    pub compensation: crate::kinds::Compensation,
    /// What the engine reads of the sensor (version 5; before it, the trigger bit
    /// alone).
    #[serde(default = "crate::kinds::SignalUse::absent")]
    pub signal: crate::kinds::SignalUse,
    pub settings: Settings,
}

/// The live rig's ports and settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LiveSpec {
    pub port: String,
    pub sensor_port: Option<String>,
    pub config: coincide_live::LiveConfig,
}

/// The default start: sensor 20 mm above white paper beyond line B, 8° off line A, the
/// forearm 7° from vertical (inside the physical sensor's tolerance).
pub const DEFAULT_START_DEG: [f64; 3] = [-8.0, 38.0, 277.0];

/// Play between each motor and its joint on a simulated rig where none is given
/// (half-steps): the TeachMover's cable drive has some.
pub const DEFAULT_BACKLASH_HALF_STEPS: u32 = 2;

impl Default for RunSpec {
    /// The README's main job: the simulated rig with the physical sensor.
    fn default() -> Self {
        Self {
            spec_version: RUN_SPEC_VERSION,
            rig: RigKind::Sim,
            sensor: SensorKind::Physical,
            backend: Backend::Auto,
            start_deg: DEFAULT_START_DEG,
            true_start_deg: None,
            true_mount_offset_mm: None,
            misplace_e_mm: 0.0,
            backlash_half_steps: DEFAULT_BACKLASH_HALF_STEPS,
            missed_steps: 0.0,
            seed: 1,
            dpi: 300.0,
            ink: "carbon-black".into(),
            baseline_deg: 0.0,
            sensor_config: None,
            artwork: None,
            inks: None,
            true_sensor_config: None,
            true_inks: None,
            dead_sensor: false,
            live: None,
            compensation: crate::kinds::Compensation::Model,
            signal: crate::kinds::SignalUse::Edges,
            settings: Settings::default(),
        }
    }
}

impl RunSpec {
    /// A description read from an older version in today's terms: before version 3,
    /// `cpu` was the reference integrator.
    pub fn upgrade(mut self) -> Self {
        if self.spec_version < 3 && self.backend == Backend::Cpu {
            self.backend = Backend::Reference;
        }
        self.spec_version = self.spec_version.max(RUN_SPEC_VERSION);
        self
    }

    /// The start estimate as joints.
    pub fn start(&self) -> Joints {
        let s = self.start_deg;
        Joints::from_deg(s[0], s[1], s[2])
    }

    /// Where a simulated sensor package truly sits off the roll axis (mm).
    pub fn true_mount_offset(&self) -> [f64; 2] {
        self.true_mount_offset_mm.unwrap_or([0.0, 0.0])
    }

    /// Where a simulated rig starts: the true start, or the estimate.
    pub fn true_start(&self) -> Joints {
        let s = self.true_start_deg.unwrap_or(self.start_deg);
        Joints::from_deg(s[0], s[1], s[2])
    }

    /// The run told only that the arm starts somewhere in `region`: the estimate is the
    /// centre of the region's box in joint space, the engine's start uncertainty its
    /// half-widths (where no uncertainty was set). `None` where no pose of the region
    /// is within reach.
    pub fn in_region(mut self, region: &coincide_engine::StartRegion) -> Option<Self> {
        let (centre, half) = region.joint_box(&self.settings.arm, &self.settings.target)?;
        self.start_deg = centre;
        let e = &mut self.settings.engine;
        if e.start_uncertainty_deg == [0.0; 3] {
            e.start_uncertainty_deg = half;
        }
        Some(self)
    }

    /// The simulation's true sensor and print, where `--true-sensor` or `--true-inks`
    /// make them other than the configured ones: the configured physical sensor with
    /// the true settings and reflectances in their place. `None`: the configured ones.
    pub fn truth_physical(&self) -> Option<crate::sensor::PhysicalSpec> {
        if self.true_sensor_config.is_none() && self.true_inks.is_none() {
            return None;
        }
        let mut p = self.physical();
        if let Some(c) = &self.true_sensor_config {
            p.sensor_config = Some(c.clone());
        }
        if let Some(i) = &self.true_inks {
            p.inks = Some(i.clone());
        }
        Some(p)
    }

    /// The physical sensor this run's options describe.
    pub fn physical(&self) -> crate::sensor::PhysicalSpec {
        crate::sensor::PhysicalSpec {
            sensor_config: self.sensor_config.clone(),
            dpi: self.dpi,
            ink: self.ink.clone(),
            inks: self.inks.clone(),
            artwork: self.artwork.clone(),
            compensation: self.compensation,
            signal: self.signal,
            baseline_deg: self.baseline_deg,
            backend: self.backend,
            paper_reflectance: None,
            ink_reflectance: None,
            tilt_deg: None,
        }
    }
}

/// The configured sensor and print beside the simulation's true ones, field by field.
pub fn truth_differences(configured: &PhysicalSpec, truth: &PhysicalSpec) -> Vec<String> {
    let mut d = Vec::new();
    let default = SensorConfig::default();
    let (c, t) = (
        configured.sensor_config.as_ref().unwrap_or(&default),
        truth.sensor_config.as_ref().unwrap_or(&default),
    );
    let pairs = [
        ("emitter exponent", c.emitter.exponent, t.emitter.exponent),
        (
            "receiver exponent",
            c.receiver.exponent,
            t.receiver.exponent,
        ),
        (
            "separation (mm)",
            c.geometry.separation_mm,
            t.geometry.separation_mm,
        ),
        (
            "crossing distance (mm)",
            c.geometry.crossing_distance_mm,
            t.geometry.crossing_distance_mm,
        ),
    ];
    for (name, a, b) in pairs {
        if a != b {
            d.push(format!("{name} {b} (configured {a})"));
        }
    }
    let named = pairs.iter().any(|(_, a, b)| a != b);
    let mut c_rest = c.clone();
    c_rest.emitter.exponent = t.emitter.exponent;
    c_rest.receiver.exponent = t.receiver.exponent;
    c_rest.geometry.separation_mm = t.geometry.separation_mm;
    c_rest.geometry.crossing_distance_mm = t.geometry.crossing_distance_mm;
    // The calibration section is the rig's to set (over the true paper at h).
    c_rest.calibration = t.calibration.clone();
    if c_rest != *t {
        d.push(if named {
            "other optics or electronics settings too".into()
        } else {
            "other optics or electronics settings".into()
        });
    }
    let reflectances = |p: &PhysicalSpec| -> (Option<f64>, Option<f64>) {
        let inks = p.inks.clone().unwrap_or_default();
        (
            p.paper_reflectance.or_else(|| inks.get("paper").ok()),
            p.ink_reflectance.or_else(|| inks.get(&p.ink).ok()),
        )
    };
    let ((cp, ci), (tp, ti)) = (reflectances(configured), reflectances(truth));
    let show = |v: Option<f64>| v.map_or("?".to_string(), |v| v.to_string());
    if cp != tp {
        d.push(format!("paper {} (configured {})", show(tp), show(cp)));
    }
    if ci != ti {
        d.push(format!(
            "ink {} {} (configured {})",
            truth.ink,
            show(ti),
            show(ci)
        ));
    }
    if configured.tilt_deg != truth.tilt_deg {
        d.push(format!(
            "tilt {:?} deg (configured {:?})",
            truth.tilt_deg, configured.tilt_deg
        ));
    }
    d
}

impl crate::sensor::PhysicalSpec {
    /// The defaults of the run options, on `backend`.
    pub fn defaults(backend: Backend) -> Self {
        RunSpec {
            backend,
            ..RunSpec::default()
        }
        .physical()
    }
}
