//! The simulated TeachMover with the physical sensor: a [`PathSensor`] for the engine's
//! stepped rig that evaluates the sensor of `coincide-sensor` over the target artwork,
//! on the CPU reference or the GPU renderer (`coincide-render`).
//!
//! A seek's path is sampled every [`DEFAULT_STRIDE`] poses and refined between the last
//! sample that held its state and the first that changed (the dense search's answer;
//! with sensor noise every pose is evaluated), a chunk of poses per backend batch:
//! the poses whose whole integration domain (the emitter's footprint box) lies on
//! plain paper take the flux from a table of the uniform-paper flux vs height, made once
//! by the same backend (the same integral, so the same number to the table's
//! interpolation error, < 2e-5 of the peak flux); the rest go to the backend together. The
//! Schmitt trigger then runs over the signals in the path's order, with the seeded
//! noise drawn once per pose it sees.
#![warn(unreachable_pub)]

use std::sync::Arc;

use coincide_artwork::ArtworkSurface;
use coincide_engine::{FacePose, PathSensor, RigError};
use coincide_render::{FluxBackend, Lockstep, PreparedScene, RenderError, Scene};
use coincide_sensor::{footprint_mm, Sensor, SensorPose};

/// Poses evaluated per batch while looking for the state change of a seek.
const CHUNK: usize = 64;
/// A seek is first evaluated every this many half-steps (0.1 to 0.5 mm of sensor
/// travel at the TeachMover's resolution), then refined where the state changes.
pub const DEFAULT_STRIDE: usize = 4;
/// The uniform-paper table: heights (mm) from, to, step.
const TABLE: (f64, f64, f64) = (0.25, 64.0, 0.25);

/// Where the artwork is plain paper: a summed-area table of the texels that are not.
#[derive(Debug, Clone)]
struct PaperMap {
    width: usize,
    height: usize,
    top_left_mm: [f64; 2],
    mm_per_px: f64,
    /// `(width + 1) × (height + 1)` prefix counts of non-paper texels.
    counts: Vec<u32>,
    /// Whether the surface beyond the artwork is paper too.
    outside_is_paper: bool,
}

impl PaperMap {
    fn new(art: &ArtworkSurface) -> Self {
        let r = &art.raster;
        let (w, h) = (r.width as usize, r.height as usize);
        let mut counts = vec![0u32; (w + 1) * (h + 1)];
        for row in 0..h {
            let mut line = 0u32;
            for col in 0..w {
                line += u32::from(r.grey[row * w + col] != 255);
                counts[(row + 1) * (w + 1) + col + 1] = counts[row * (w + 1) + col + 1] + line;
            }
        }
        Self {
            width: w,
            height: h,
            top_left_mm: r.top_left_mm,
            mm_per_px: r.mm_per_px,
            counts,
            outside_is_paper: art.outside == art.paper,
        }
    }

    /// Whether every point of `[x0, x1] × [y0, y1]` (world mm) reads as paper.
    fn all_paper(&self, [x0, x1, y0, y1]: [f64; 4]) -> bool {
        let col = |x: f64| ((x - self.top_left_mm[0]) / self.mm_per_px).floor();
        let row = |y: f64| ((self.top_left_mm[1] - y) / self.mm_per_px).floor();
        let (c0, c1, r0, r1) = (col(x0), col(x1), row(y1), row(y0));
        let inside = c0 >= 0.0 && r0 >= 0.0 && c1 < self.width as f64 && r1 < self.height as f64;
        if !inside && !self.outside_is_paper {
            return false;
        }
        let clamp_c = |c: f64| c.clamp(0.0, self.width as f64 - 1.0) as usize;
        let clamp_r = |r: f64| r.clamp(0.0, self.height as f64 - 1.0) as usize;
        if c1 < 0.0 || r1 < 0.0 || c0 >= self.width as f64 || r0 >= self.height as f64 {
            return true; // wholly beyond the artwork, on paper
        }
        let (c0, c1, r0, r1) = (clamp_c(c0), clamp_c(c1), clamp_r(r0), clamp_r(r1));
        let w = self.width + 1;
        let at = |r: usize, c: usize| i64::from(self.counts[r * w + c]);
        at(r1 + 1, c1 + 1) - at(r0, c1 + 1) - at(r1 + 1, c0) + at(r0, c0) == 0
    }
}

/// The uniform-paper flux vs face height, with cubic (Catmull-Rom) interpolation.
#[derive(Debug, Clone)]
struct UniformTable {
    flux: Vec<f64>,
}

impl UniformTable {
    fn at(&self, h: f64) -> Option<f64> {
        let (lo, hi, step) = TABLE;
        if !(h >= lo + step && h <= hi - 2.0 * step) {
            return None;
        }
        let t = (h - lo) / step;
        let i = t.floor() as usize;
        let f = t - i as f64;
        let (p0, p1, p2, p3) = (
            self.flux[i - 1],
            self.flux[i],
            self.flux[i + 1],
            self.flux[i + 2],
        );
        Some(
            (p1 + 0.5
                * f
                * (p2 - p0
                    + f * (2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3 + f * (3.0 * (p1 - p2) + p3 - p0))))
                .max(0.0),
        )
    }
}

/// What the sensor reports as a [`PathSensor`] error.
fn sensor_error(e: RenderError) -> RigError {
    RigError::Sensor {
        message: e.to_string(),
    }
}

/// The physical sensor over printed artwork, as the stepped rig's sensor.
#[derive(Debug)]
pub struct PhysicalSensor {
    sensor: Sensor,
    backend: FluxBackend,
    scene: PreparedScene,
    paper: Arc<PaperMap>,
    table: UniformTable,
    /// Angle from the arm's plane (radially outward) to the package's baseline (rad).
    baseline_offset_rad: f64,
    evaluations: u64,
    dispatches: u64,
    table_hits: u64,
    /// Seeks are sampled every `stride` poses, then refined (see `first_change`).
    stride: usize,
    /// The signal (V) at the last pose the trigger was run on: where a seek stopped,
    /// or the end of a path that held its state.
    last_signal_v: Option<f64>,
    /// Where the last `first_change` found a change: the signal (V) at the pose before.
    held_signal_v: Option<f64>,
    /// The dead-sensor fault.
    dead: bool,
}

impl PhysicalSensor {
    /// The sensor `sensor` over `artwork` on `backend`; builds the uniform-paper table
    /// with one batch.
    pub fn new(
        sensor: Sensor,
        backend: FluxBackend,
        artwork: Arc<ArtworkSurface>,
        baseline_offset_rad: f64,
    ) -> Result<Self, RenderError> {
        let scene = backend.prepare(Scene::Artwork(artwork.clone()))?;
        Self::with_scene(sensor, backend, artwork, scene, baseline_offset_rad)
    }

    /// [`PhysicalSensor::new`] with `artwork` already prepared for `backend` as `scene`.
    pub fn with_scene(
        sensor: Sensor,
        backend: FluxBackend,
        artwork: Arc<ArtworkSurface>,
        scene: PreparedScene,
        baseline_offset_rad: f64,
    ) -> Result<Self, RenderError> {
        let paper = Arc::new(PaperMap::new(&artwork));
        let rho = artwork.paper;
        let mut backend = backend;
        let uniform = backend.prepare(Scene::Uniform(rho))?;
        let (lo, hi, step) = TABLE;
        let n = ((hi - lo) / step).round() as usize;
        let poses: Vec<SensorPose> = (0..=n)
            .map(|i| SensorPose::at_height(lo + step * i as f64))
            .collect();
        let flux = backend.flux(sensor.config(), &uniform, &poses)?;
        Ok(Self {
            sensor,
            backend,
            scene,
            paper,
            table: UniformTable { flux },
            baseline_offset_rad,
            evaluations: 0,
            dispatches: 1,
            table_hits: 0,
            stride: DEFAULT_STRIDE,
            last_signal_v: None,
            held_signal_v: None,
            dead: false,
        })
    }

    pub fn sensor(&self) -> &Sensor {
        &self.sensor
    }

    pub fn backend(&self) -> &FluxBackend {
        &self.backend
    }

    /// Poses answered from the uniform-paper table so far.
    pub fn table_hits(&self) -> u64 {
        self.table_hits
    }

    /// The flux at each of `path`'s poses: from the table where the footprint is all
    /// paper, the rest in one backend batch.
    pub fn flux(&mut self, path: &[FacePose]) -> Result<Vec<f64>, RenderError> {
        if self.dead {
            // A dead or unplugged sensor: no light reaches the electronics.
            return Ok(vec![0.0; path.len()]);
        }
        let poses: Vec<SensorPose> = path
            .iter()
            .map(|p| SensorPose {
                xy_mm: [p.world_mm[0], p.world_mm[1]],
                height_mm: p.world_mm[2],
                baseline_rad: p.baseline_rad + self.baseline_offset_rad,
            })
            .collect();
        let mut out = vec![0.0; poses.len()];
        let mut rest = Vec::new();
        let mut rest_index = Vec::new();
        for (i, pose) in poses.iter().enumerate() {
            let from_table = match footprint_mm(self.sensor.config(), pose) {
                None => Some(0.0),
                Some(b) if self.paper.all_paper(b) => self.table.at(pose.height_mm),
                Some(_) => None,
            };
            match from_table {
                Some(f) => {
                    out[i] = f;
                    self.table_hits += 1;
                }
                None => {
                    rest.push(*pose);
                    rest_index.push(i);
                }
            }
        }
        if !rest.is_empty() {
            let f = self
                .backend
                .flux(self.sensor.config(), &self.scene, &rest)?;
            self.dispatches += 1;
            self.evaluations += rest.len() as u64;
            for (i, f) in rest_index.into_iter().zip(f) {
                out[i] = f;
            }
        }
        Ok(out)
    }
}

impl PhysicalSensor {
    /// Whether a sensor that was `fired` changes state at flux `f` (noiseless).
    fn changes(&mut self, fired: bool, f: f64) -> bool {
        let mut trigger = self.sensor.trigger();
        trigger.fired = fired;
        let v = self.sensor.signal_v(f);
        self.last_signal_v = Some(v);
        trigger.update(v) != fired
    }

    /// The first change along `path` of a sensor that was `fired`, without noise and
    /// with every pose evaluated (one batch): the mean sensor, for the edge model. It
    /// draws no noise, so the runs after it are those without it.
    pub fn first_change_noiseless(
        &mut self,
        fired: bool,
        path: &[FacePose],
    ) -> Result<Option<usize>, RenderError> {
        // Not the rig's work: its counters and last signal are left as they were.
        let saved = (
            self.last_signal_v,
            self.evaluations,
            self.dispatches,
            self.table_hits,
        );
        let flux = self.flux(path);
        let found = flux.map(|f| f.iter().position(|f| self.changes(fired, *f)));
        (
            self.last_signal_v,
            self.evaluations,
            self.dispatches,
            self.table_hits,
        ) = saved;
        found
    }

    /// A fault: the sensor sees no light (dead, unplugged, its window covered); the
    /// signal stays at the dark level and it never fires.
    pub fn set_dead(&mut self, dead: bool) {
        self.dead = dead;
    }

    /// Evaluates seeks every `stride` half-steps first (1 = every half-step); with
    /// sensor noise every pose is always evaluated.
    pub fn set_stride(&mut self, stride: usize) {
        self.stride = stride.max(1);
    }

    /// The first change along `path` evaluating every pose (noise drawn per pose), as
    /// an index into the whole path (`offset` + index in `path`).
    fn first_change_dense(
        &mut self,
        fired: bool,
        path: &[FacePose],
        offset: usize,
    ) -> Result<Option<usize>, RigError> {
        for (c, chunk) in path.chunks(CHUNK).enumerate() {
            let flux = self.flux(chunk).map_err(sensor_error)?;
            let mut trigger = self.sensor.trigger();
            for (i, f) in flux.iter().enumerate() {
                trigger.fired = fired;
                let v = self.sensor.noisy_signal_v(*f);
                let before = self.last_signal_v.replace(v);
                if trigger.update(v) != fired {
                    self.held_signal_v = before;
                    return Ok(Some(offset + c * CHUNK + i));
                }
            }
        }
        Ok(None)
    }
}

impl PathSensor for PhysicalSensor {
    fn first_change(&mut self, fired: bool, path: &[FacePose]) -> Result<Option<usize>, RigError> {
        let noisy = self.sensor.config().electronics.noise_v_rms > 0.0;
        if noisy || self.stride <= 1 {
            return self.first_change_dense(fired, path, 0);
        }
        // Every stride-th pose (and the last), then the poses between the last sample
        // that held and the first that changed: the same index as the dense search
        // unless the state changes and changes back between two samples, which the
        // sensor's millimetre-wide response does not do in a few half-steps.
        let stride = self.stride;
        let mut held = 0; // every pose before `held` keeps the state
                          // The signal at the pose before `held`: the path's start, then the last sample
                          // that held.
        let mut before = self.last_signal_v;
        for begin in (0..path.len()).step_by(CHUNK * stride) {
            let end = (begin + CHUNK * stride).min(path.len());
            let mut picks: Vec<usize> = (begin + stride - 1..end).step_by(stride).collect();
            if picks.last() != Some(&(end - 1)) {
                picks.push(end - 1);
            }
            let poses: Vec<FacePose> = picks.iter().map(|i| path[*i]).collect();
            let flux = self.flux(&poses).map_err(sensor_error)?;
            for (i, f) in picks.iter().zip(flux) {
                if self.changes(fired, f) {
                    let at_sample = self.last_signal_v;
                    self.last_signal_v = before;
                    let between = self.first_change_dense(fired, &path[held..*i], held)?;
                    if between.is_none() {
                        // The change is at the sample: the pose before it held, and was
                        // the dense search's last (or the last sample, if none between).
                        self.held_signal_v = self.last_signal_v;
                        self.last_signal_v = at_sample;
                    }
                    return Ok(Some(between.unwrap_or(*i)));
                }
                before = self.last_signal_v;
                held = i + 1;
            }
        }
        Ok(None)
    }

    fn evaluations(&self) -> u64 {
        self.evaluations
    }

    fn dispatches(&self) -> u64 {
        self.dispatches
    }

    fn reseed(&mut self, seed: u64) {
        self.sensor.reseed(seed);
        // A new run: nothing of the last one's signal carries over.
        self.last_signal_v = None;
        self.held_signal_v = None;
    }

    fn lockstep(
        self: Box<Self>,
        clients: usize,
    ) -> Result<Vec<Box<dyn PathSensor>>, Box<dyn PathSensor>> {
        if !self.backend.is_gpu() || clients < 2 {
            return Err(self);
        }
        let me = *self;
        let scene = me.scene.scene().clone();
        let (_, handles) = Lockstep::new(me.backend, vec![me.scene], clients);
        Ok(handles
            .into_iter()
            .map(|h| -> Box<dyn PathSensor> {
                Box::new(Self {
                    sensor: me.sensor.clone(),
                    backend: FluxBackend::Lockstep(h),
                    scene: PreparedScene::in_lockstep(0, scene.clone()),
                    paper: me.paper.clone(),
                    table: me.table.clone(),
                    baseline_offset_rad: me.baseline_offset_rad,
                    evaluations: 0,
                    dispatches: 0,
                    table_hits: 0,
                    stride: me.stride,
                    last_signal_v: None,
                    held_signal_v: None,
                    dead: me.dead,
                })
            })
            .collect())
    }

    fn try_clone(&self) -> Option<Box<dyn PathSensor>> {
        Some(Box::new(Self {
            sensor: self.sensor.clone(),
            backend: self.backend.try_clone()?,
            scene: self.scene.try_clone()?,
            paper: self.paper.clone(),
            table: self.table.clone(),
            baseline_offset_rad: self.baseline_offset_rad,
            evaluations: 0,
            dispatches: 0,
            table_hits: 0,
            stride: self.stride,
            last_signal_v: None,
            held_signal_v: None,
            dead: self.dead,
        }))
    }

    fn signal_v(&self) -> Option<f64> {
        self.last_signal_v
    }

    fn held_signal_v(&self) -> Option<f64> {
        self.held_signal_v
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use coincide_sensor::{flux, SensorConfig, Uniform};

    #[test]
    fn the_uniform_table_interpolates_the_reference_within_2e_5_of_the_peak() {
        let config = SensorConfig::default();
        let (lo, hi, step) = TABLE;
        let n = ((hi - lo) / step).round() as usize;
        let table = UniformTable {
            flux: (0..=n)
                .map(|i| {
                    flux(
                        &config,
                        &SensorPose::at_height(lo + step * i as f64),
                        &Uniform(0.85),
                    )
                })
                .collect(),
        };
        let peak = table.flux.iter().copied().fold(0.0, f64::max);
        for h in [0.61, 2.13, 4.4761, 7.99, 8.0, 8.37, 15.05, 33.3, 60.1] {
            let direct = flux(&config, &SensorPose::at_height(h), &Uniform(0.85));
            let t = table
                .at(h)
                .unwrap_or_else(|| panic!("{h} mm is in the table"));
            assert!((t - direct).abs() < 2e-5 * peak, "{h} mm: {t} vs {direct}");
        }
        assert!(table.at(0.1).is_none() && table.at(70.0).is_none());
    }
}
