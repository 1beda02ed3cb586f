//! What each fuzz target does with its bytes, as plain functions: the `fuzz_targets`
//! call them under libFuzzer, and `cargo test` here replays the corpora and every
//! kept crash through them on a stable compiler.
//!
//! A target's contract is the project's: any input ends in `Ok` or a typed error,
//! never a panic, an abort, a hang or an allocation beyond the stated bounds.

use coincide_arm::{ArmConfig, Joints};
use coincide_engine::{AnalyticRig, Engine, EngineConfig, IdealSensor, StartRegion};
use coincide_sensor::{Sensor, SensorConfig, SensorPose, Surface};
use coincide_target::TargetDescriptor;

/// The settings files a first byte selects (its value modulo their number).
pub const SETTINGS_KINDS: [&str; 9] = [
    "arm",
    "engine",
    "target",
    "sensor",
    "start_region",
    "inks",
    "engine-run",
    "live",
    "placement",
];

/// The README's default start (deg).
const START_DEG: [f64; 3] = [-8.0, 38.0, 277.0];

/// A recording's bytes: written to a temporary file, opened and replayed by the
/// current engine (`coincide_record::check_bytes`, the reader `coincide replay` uses).
/// Any bytes end in a report or a typed error. The seeds are version-2 recordings: a
/// damaged version-1 file can still crash libhdf5 (README, *Recording and replay*).
pub fn recording(data: &[u8]) {
    let _ = coincide_record::check_bytes(data);
}

/// The lines a serial peer sends, as the driver reads them (bytes, lossily UTF-8):
/// each line through the TeachMover's `@READ` parser and the sensor board's parser. A
/// reading that parses has an input word of 16 bits and prints back to itself; a board
/// line gives a finite signal.
pub fn serial_lines(data: &[u8]) {
    let text = String::from_utf8_lossy(data);
    for line in text.split(['\r', '\n']) {
        if let Some(r) = coincide_live::Reading::parse(line) {
            assert!(r.input <= 0xFFFF, "input word {}", r.input);
            let printed = format!(
                "{},{},{},{},{},{},{}",
                r.counts[0],
                r.counts[1],
                r.counts[2],
                r.counts[3],
                r.counts[4],
                r.counts[5],
                r.input
            );
            assert_eq!(coincide_live::Reading::parse(&printed), Some(r));
        }
        if let Some((v, _)) = coincide_live::SensorBoard::parse_line(line) {
            assert!(v.is_finite(), "board signal {v}");
        }
    }
}

/// One settings file: the first byte picks its kind, the rest is its text. A file that
/// parses and validates must then be usable: an arm, engine or target file runs a
/// whole initialization on the analytic rig; a sensor file builds the sensor and
/// evaluates its flux at one height.
pub fn settings(data: &[u8]) {
    let Some((&kind, text)) = data.split_first() else {
        return;
    };
    let Ok(text) = std::str::from_utf8(text) else {
        return;
    };
    match usize::from(kind) % SETTINGS_KINDS.len() {
        0 => {
            if let Ok(arm) = toml::from_str::<ArmConfig>(text) {
                if arm.validate().is_ok() {
                    initialize(
                        arm,
                        TargetDescriptor::teachmover_t(),
                        EngineConfig::default(),
                    );
                }
            }
        }
        1 => {
            if let Ok(engine) = toml::from_str::<EngineConfig>(text) {
                if engine.validate().is_ok() {
                    initialize(
                        ArmConfig::teachmover(),
                        TargetDescriptor::teachmover_t(),
                        engine,
                    );
                }
            }
        }
        2 => {
            if let Ok(target) = toml::from_str::<TargetDescriptor>(text) {
                if target.validate().is_ok() {
                    initialize(
                        ArmConfig::teachmover(),
                        target.clone(),
                        EngineConfig::default(),
                    );
                    let _ = coincide_artwork::target_bounds(&target);
                }
            }
        }
        3 => {
            if let Ok(config) = toml::from_str::<SensorConfig>(text) {
                if config.validate().is_ok() {
                    if let Ok(sensor) = Sensor::new(config) {
                        let f = sensor.uniform_flux_w(8.0, 0.85);
                        assert!(f.is_finite() && f >= 0.0, "a validated sensor's flux {f}");
                    }
                }
            }
        }
        4 => {
            if let Ok(region) = toml::from_str::<StartRegion>(text) {
                if region.validate().is_ok() {
                    let arm = ArmConfig::teachmover();
                    let target = TargetDescriptor::teachmover_t();
                    let _ = region.joint_box(&arm, &target);
                    let _ = region.pose(&arm, &target, [6.0, 30.0, 20.0]);
                }
            }
        }
        5 => {
            if let Ok(inks) = toml::from_str::<coincide_artwork::Inks>(text) {
                let _ = inks.get("paper");
            }
        }
        7 => {
            if let Ok(live) = toml::from_str::<coincide_live::LiveConfig>(text) {
                let _ = live.validate();
            }
        }
        8 => {
            // An artwork placement; what validates places a small raster, read back.
            if let Ok(p) = toml::from_str::<coincide_artwork::Placement>(text) {
                if p.validate().is_ok() {
                    let png = include_bytes!("../corpus/artwork/grey4.png");
                    if let Ok(r) = coincide_artwork::Raster::decode_png(png, p.top_left_mm, p.dpi) {
                        let [x, y] = p.top_left_mm;
                        let _ = r.grey_at([x + 0.5 * r.mm_per_px, y - 0.5 * r.mm_per_px]);
                    }
                }
            }
        }
        _ => {
            // An engine file with a region, run from the region's centre.
            if let Ok(engine) = toml::from_str::<EngineConfig>(text) {
                if engine.validate().is_ok() {
                    let arm = ArmConfig::teachmover();
                    let target = TargetDescriptor::teachmover_t();
                    if let Some((centre, _)) = engine.start_region.joint_box(&arm, &target) {
                        let start = Joints::from_deg(centre[0], centre[1], centre[2]);
                        run_from(arm, target, engine, start);
                    }
                }
            }
        }
    }
}

/// A whole initialization on the analytic rig from the default start: it must end
/// (an outcome or an error), whatever the validated settings.
fn initialize(arm: ArmConfig, target: TargetDescriptor, engine: EngineConfig) {
    let start = Joints::from_deg(START_DEG[0], START_DEG[1], START_DEG[2]);
    run_from(arm, target, engine, start);
}

fn run_from(arm: ArmConfig, target: TargetDescriptor, config: EngineConfig, start: Joints) {
    let sensor = IdealSensor::new(config.trigger_height_mm);
    let Ok(mut engine) = Engine::new(arm.clone(), &target, config, start) else {
        return;
    };
    let mut rig = AnalyticRig::new(arm, target, sensor, start);
    let mut requests = 0u32;
    let _ = coincide_engine::run(&mut engine, &mut rig, |_| {
        requests += 1;
        assert!(requests < 100_000, "an initialization that does not end");
    });
}

/// An artwork PNG: decoded at 300 dpi, then read as a surface at a few points.
pub fn artwork(data: &[u8]) {
    let Ok(raster) = coincide_artwork::Raster::decode_png(data, [0.0, 0.0], 300.0) else {
        return;
    };
    let (w, h) = (f64::from(raster.width), f64::from(raster.height));
    assert_eq!(raster.grey.len() as f64, w * h, "one grey level per pixel");
    let Ok(surface) = coincide_artwork::ArtworkSurface::new(raster, 0.05, 0.85, 0.85) else {
        return;
    };
    let mm = 25.4 / 300.0;
    for (fx, fy) in [(0.0, 0.0), (0.5, 0.5), (1.0, 1.0), (0.25, 0.9), (-0.1, 1.1)] {
        let r = surface.reflectance([fx * w * mm, -fy * h * mm]);
        assert!((0.0..=1.0).contains(&r), "reflectance {r}");
    }
    let _ = SensorPose::at_height(8.0);
    // What the fast backends make of any artwork: the two-tone test, the ink's outline
    // (closed loops of finite points within the image, its area at most the image's),
    // the summed-area table's box means (reflectances).
    let raster = &surface.raster;
    let _ = raster.is_two_toned();
    let outline = raster.ink_outline();
    let [x0, y1] = raster.top_left_mm;
    let (x1, y0) = (x0 + w * mm, y1 - h * mm);
    for l in &outline.loops {
        assert!(l.len() >= 3, "a loop of {} points", l.len());
        for p in l {
            assert!(
                p[0].is_finite() && p[1].is_finite(),
                "a point {p:?} of the outline"
            );
            assert!(
                p[0] >= x0 - 5.0 * mm
                    && p[0] <= x1 + 5.0 * mm
                    && p[1] >= y0 - 5.0 * mm
                    && p[1] <= y1 + 5.0 * mm,
                "outline point {p:?} beyond the image [{x0}, {x1}] × [{y0}, {y1}]"
            );
        }
    }
    let area = outline.area_mm2();
    assert!(
        area.is_finite() && area.abs() <= (x1 - x0 + 10.0 * mm) * (y1 - y0 + 10.0 * mm),
        "outline area {area}"
    );
    let summed = coincide_artwork::SummedArtwork::new(&surface);
    use coincide_sensor::BoxMean;
    for b in [
        [x0, x1, y0, y1],
        [x0 - 1.0, x0 + 0.3, y0, y0 + 0.7],
        [0.3 * x1, 0.6 * x1, 0.5 * y0, 0.2 * y0],
    ] {
        let r = summed.box_mean(b);
        assert!((0.0..=1.0 + 1e-12).contains(&r), "box mean {r} over {b:?}");
    }
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    /// Every input kept for a target (its seed corpus and its regressions) passes.
    fn replay(target: &str, run: fn(&[u8])) -> usize {
        let mut n = 0;
        for dir in ["corpus", "regressions"] {
            let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join(dir).join(target);
            let Ok(entries) = std::fs::read_dir(&dir) else {
                continue;
            };
            for e in entries.flatten() {
                let bytes = std::fs::read(e.path()).expect("a corpus file");
                run(&bytes);
                n += 1;
            }
        }
        n
    }

    #[test]
    fn the_settings_corpus_passes() {
        assert!(
            replay("settings", super::settings) > 0,
            "a seed corpus is kept"
        );
    }

    #[test]
    fn the_serial_lines_corpus_passes() {
        assert!(
            replay("serial_lines", super::serial_lines) > 0,
            "a seed corpus is kept"
        );
    }

    #[test]
    fn the_recording_corpus_passes() {
        assert!(
            replay("recording", super::recording) > 0,
            "a seed corpus is kept"
        );
    }

    #[test]
    fn the_artwork_corpus_passes() {
        assert!(
            replay("artwork", super::artwork) > 0,
            "a seed corpus is kept"
        );
    }
}
