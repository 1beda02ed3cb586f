//! The electronics and the Schmitt trigger, and the sensor as a whole.

use coincide_arm::ConfigError;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use std::convert::Infallible;

use crate::{flux, flux_many, SensorConfig, SensorPose, Surface, Uniform};

/// Heights a refinement round evaluates on the CPU: one per core.
fn cpu_width() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// A Schmitt trigger: on when the signal rises to `v_on`, off when it falls below
/// `v_off` (< `v_on`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Trigger {
    pub v_on: f64,
    pub v_off: f64,
    pub fired: bool,
}

impl Trigger {
    /// The output after seeing `signal_v`.
    pub fn update(&mut self, signal_v: f64) -> bool {
        if self.fired {
            self.fired = signal_v >= self.v_off;
        } else {
            self.fired = signal_v >= self.v_on;
        }
        self.fired
    }
}

/// A sensor ready to use: its configuration, thresholds and noise generator.
#[derive(Debug, Clone)]
pub struct Sensor {
    config: SensorConfig,
    v_on: f64,
    v_off: f64,
    rng: ChaCha8Rng,
    noise: Option<Normal<f64>>,
}

/// Heights (mm) scanned when looking for the detection window.
const WINDOW_SCAN: (f64, f64, f64) = (0.2, 40.0, 0.4);

impl Sensor {
    /// Validates the configuration and sets the thresholds: explicit ones, or the
    /// calibration's (fire at `trigger_height_mm` over `paper_reflectance`).
    pub fn new(config: SensorConfig) -> Result<Self, ConfigError> {
        config.validate()?;
        let e = &config.electronics;
        let noise = (e.noise_v_rms > 0.0)
            .then(|| Normal::new(0.0, e.noise_v_rms))
            .transpose()
            .map_err(|_| {
                ConfigError::out_of_range(
                    "sensor.electronics.noise_v_rms",
                    e.noise_v_rms,
                    "must be ≥ 0",
                )
            })?;
        let mut s = Self {
            rng: ChaCha8Rng::seed_from_u64(e.seed),
            v_on: 0.0,
            v_off: 0.0,
            noise,
            config,
        };
        let c = s.config.calibration.clone();
        let v_on = match s.config.electronics.v_on {
            Some(v) => v,
            None => s.signal_v(s.uniform_flux_w(c.trigger_height_mm, c.paper_reflectance)),
        };
        s.v_on = v_on;
        s.v_off = s
            .config
            .electronics
            .v_off
            .unwrap_or(v_on * (1.0 - c.hysteresis));
        Ok(s)
    }

    /// Restarts the noise generator from `seed`.
    pub fn reseed(&mut self, seed: u64) {
        self.rng = ChaCha8Rng::seed_from_u64(seed);
    }

    pub fn config(&self) -> &SensorConfig {
        &self.config
    }

    /// A trigger in the off state with this sensor's thresholds.
    pub fn trigger(&self) -> Trigger {
        Trigger {
            v_on: self.v_on,
            v_off: self.v_off,
            fired: false,
        }
    }

    /// The reflected flux (W) for `pose` over `surface` (the reference integrator).
    pub fn flux_w(&self, pose: &SensorPose, surface: &dyn Surface) -> f64 {
        flux(&self.config, pose, surface)
    }

    /// The flux over a uniform surface at face height `height_mm`.
    pub fn uniform_flux_w(&self, height_mm: f64, reflectance: f64) -> f64 {
        self.flux_w(&SensorPose::at_height(height_mm), &Uniform(reflectance))
    }

    /// The noiseless signal (V) for a reflected flux: load × (responsivity × (flux +
    /// ambient + crosstalk) + dark current).
    pub fn signal_v(&self, flux_w: f64) -> f64 {
        let e = &self.config.electronics;
        let light = flux_w + self.config.optics.ambient_w + e.crosstalk_w;
        e.load_ohm * (e.responsivity_a_per_w * light + e.dark_current_a)
    }

    /// The signal with the seeded noise added (the generator advances).
    pub fn noisy_signal_v(&mut self, flux_w: f64) -> f64 {
        let v = self.signal_v(flux_w);
        match &self.noise {
            Some(n) => v + n.sample(&mut self.rng),
            None => v,
        }
    }

    /// The detection window over a uniform surface: the nearest and farthest face
    /// heights (mm) at which the noiseless signal reaches V_on; `None` if it never does
    /// (a surface too dark to fire). The CPU reference on all cores.
    pub fn window_mm(&self, reflectance: f64) -> Option<(f64, f64)> {
        let flux = |poses: &[SensorPose]| {
            Ok::<_, Infallible>(flux_many(&self.config, poses, &Uniform(reflectance)))
        };
        match self.window_over(&SensorPose::at_height(0.0), cpu_width(), flux) {
            Ok(w) => w,
        }
    }

    /// [`Sensor::window_mm`] with the flux from `flux`, a batch of poses at a time (up
    /// to `width` in a refinement round; the first round scans 100 heights from 0.2 to
    /// 40 mm): the GPU renderer answers with one dispatch per round.
    pub fn window_over<E>(
        &self,
        pose: &SensorPose,
        width: usize,
        mut flux: impl FnMut(&[SensorPose]) -> Result<Vec<f64>, E>,
    ) -> Result<Option<(f64, f64)>, E> {
        let (lo, hi, step) = WINDOW_SCAN;
        let n = ((hi - lo) / step).round() as usize;
        let hs: Vec<f64> = (0..=n).map(|i| lo + step * i as f64).collect();
        let above = self.above_at(pose, &hs, &mut flux)?;
        let (Some(first), Some(last)) = (
            above.iter().position(|a| *a),
            above.iter().rposition(|a| *a),
        ) else {
            return Ok(None);
        };
        let near = if first == 0 {
            hs[0]
        } else {
            self.refine(pose, hs[first], hs[first - 1], width, &mut flux)?
        };
        let far = if last == n {
            hs[n]
        } else {
            self.refine(pose, hs[last], hs[last + 1], width, &mut flux)?
        };
        Ok(Some((near, far)))
    }

    /// The height at which the sensor fires coming down from above over a uniform
    /// surface: the far end of the detection window.
    pub fn trigger_height_mm(&self, reflectance: f64) -> Option<f64> {
        self.trigger_height_at(reflectance, &SensorPose::at_height(0.0))
    }

    /// [`Sensor::trigger_height_mm`] for a sensor over `[x, y]` of `pose` with its
    /// baseline azimuth (the height in `pose` is ignored). The CPU reference on all cores.
    pub fn trigger_height_at(&self, reflectance: f64, pose: &SensorPose) -> Option<f64> {
        let flux = |poses: &[SensorPose]| {
            Ok::<_, Infallible>(flux_many(&self.config, poses, &Uniform(reflectance)))
        };
        match self.trigger_height_over(pose, cpu_width(), flux) {
            Ok(h) => h,
        }
    }

    /// [`Sensor::trigger_height_at`] with the flux from `flux`: scans the heights from
    /// 40 mm down to 0.2 mm in 1 mm steps in one batch (beyond the peak the signal only
    /// grows on the way down), takes the highest that reaches V_on, then narrows the
    /// crossing to 1e-8 mm with `width` heights a round.
    pub fn trigger_height_over<E>(
        &self,
        pose: &SensorPose,
        width: usize,
        mut flux: impl FnMut(&[SensorPose]) -> Result<Vec<f64>, E>,
    ) -> Result<Option<f64>, E> {
        let (lo, hi, step) = (WINDOW_SCAN.0, WINDOW_SCAN.1, 1.0);
        let n = ((hi - lo) / step).round() as usize;
        // hs[0] = 40 mm, descending.
        let hs: Vec<f64> = (0..=n).map(|i| hi - step * i as f64).collect();
        let above = self.above_at(pose, &hs, &mut flux)?;
        match above.iter().position(|a| *a) {
            None => Ok(None),
            Some(0) => Ok(Some(hi)),
            Some(i) => self
                .refine(pose, hs[i], hs[i - 1], width, &mut flux)
                .map(Some),
        }
    }

    /// Whether the noiseless signal reaches V_on at each height above `pose`'s `[x, y]`.
    fn above_at<E>(
        &self,
        pose: &SensorPose,
        heights: &[f64],
        flux: &mut impl FnMut(&[SensorPose]) -> Result<Vec<f64>, E>,
    ) -> Result<Vec<bool>, E> {
        let poses: Vec<SensorPose> = heights
            .iter()
            .map(|h| SensorPose {
                height_mm: *h,
                ..*pose
            })
            .collect();
        Ok(flux(&poses)?
            .iter()
            .map(|f| self.signal_v(*f) >= self.v_on)
            .collect())
    }

    /// Narrows a crossing of V_on between `inside` (reaches it) and `outside` (does
    /// not) to 1e-8 mm: each round evaluates `width` evenly spaced heights between them
    /// and keeps the piece where the state changes first, going out from `inside`.
    fn refine<E>(
        &self,
        pose: &SensorPose,
        mut inside: f64,
        mut outside: f64,
        width: usize,
        flux: &mut impl FnMut(&[SensorPose]) -> Result<Vec<f64>, E>,
    ) -> Result<f64, E> {
        let width = width.max(1);
        while (outside - inside).abs() > 1e-8 {
            let d = (outside - inside) / (width + 1) as f64;
            let hs: Vec<f64> = (1..=width).map(|k| inside + d * k as f64).collect();
            let above = self.above_at(pose, &hs, flux)?;
            match above.iter().position(|a| !*a) {
                Some(k) => {
                    outside = hs[k];
                    if k > 0 {
                        inside = hs[k - 1];
                    }
                }
                None => inside = hs[width - 1],
            }
        }
        Ok(inside)
    }

    pub fn v_on(&self) -> f64 {
        self.v_on
    }

    pub fn v_off(&self) -> f64 {
        self.v_off
    }
}
