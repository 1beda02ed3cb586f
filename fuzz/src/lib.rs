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

/// A sensor board's end of the line, in memory: the `k`-th query the driver writes
/// releases the `k`-th answer (any bytes: several lines, none, a partial one); a read
/// returns what has been released, and end of file once that is all read (so a query
/// that waits for more ends at once, as a disconnect, and every input runs in bounded
/// time).
struct MemoryBoard {
    answers: std::collections::VecDeque<Vec<u8>>,
    pending: std::collections::VecDeque<u8>,
}

impl std::io::Read for MemoryBoard {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = buf.len().min(self.pending.len());
        for (b, p) in buf.iter_mut().zip(self.pending.drain(..n)) {
            *b = p;
        }
        Ok(n)
    }
}

impl std::io::Write for MemoryBoard {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        if buf.contains(&b'\r') {
            if let Some(a) = self.answers.pop_front() {
                self.pending.extend(a);
            }
        }
        Ok(buf.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl serialport::SerialPort for MemoryBoard {
    fn name(&self) -> Option<String> {
        Some("memory".into())
    }
    fn baud_rate(&self) -> serialport::Result<u32> {
        Ok(9600)
    }
    fn data_bits(&self) -> serialport::Result<serialport::DataBits> {
        Ok(serialport::DataBits::Eight)
    }
    fn flow_control(&self) -> serialport::Result<serialport::FlowControl> {
        Ok(serialport::FlowControl::None)
    }
    fn parity(&self) -> serialport::Result<serialport::Parity> {
        Ok(serialport::Parity::None)
    }
    fn stop_bits(&self) -> serialport::Result<serialport::StopBits> {
        Ok(serialport::StopBits::One)
    }
    fn timeout(&self) -> std::time::Duration {
        std::time::Duration::from_millis(20)
    }
    fn set_baud_rate(&mut self, _: u32) -> serialport::Result<()> {
        Ok(())
    }
    fn set_data_bits(&mut self, _: serialport::DataBits) -> serialport::Result<()> {
        Ok(())
    }
    fn set_flow_control(&mut self, _: serialport::FlowControl) -> serialport::Result<()> {
        Ok(())
    }
    fn set_parity(&mut self, _: serialport::Parity) -> serialport::Result<()> {
        Ok(())
    }
    fn set_stop_bits(&mut self, _: serialport::StopBits) -> serialport::Result<()> {
        Ok(())
    }
    fn set_timeout(&mut self, _: std::time::Duration) -> serialport::Result<()> {
        Ok(())
    }
    fn write_request_to_send(&mut self, _: bool) -> serialport::Result<()> {
        Ok(())
    }
    fn write_data_terminal_ready(&mut self, _: bool) -> serialport::Result<()> {
        Ok(())
    }
    fn read_clear_to_send(&mut self) -> serialport::Result<bool> {
        Ok(true)
    }
    fn read_data_set_ready(&mut self) -> serialport::Result<bool> {
        Ok(true)
    }
    fn read_ring_indicator(&mut self) -> serialport::Result<bool> {
        Ok(false)
    }
    fn read_carrier_detect(&mut self) -> serialport::Result<bool> {
        Ok(true)
    }
    fn bytes_to_read(&self) -> serialport::Result<u32> {
        Ok(self.pending.len() as u32)
    }
    fn bytes_to_write(&self) -> serialport::Result<u32> {
        Ok(0)
    }
    fn clear(&self, _: serialport::ClearBuffer) -> serialport::Result<()> {
        Ok(())
    }
    fn try_clone(&self) -> serialport::Result<Box<dyn serialport::SerialPort>> {
        Err(serialport::Error::new(
            serialport::ErrorKind::Unknown,
            "an in-memory board is not cloned",
        ))
    }
    fn set_break(&self) -> serialport::Result<()> {
        Ok(())
    }
    fn clear_break(&self) -> serialport::Result<()> {
        Ok(())
    }
}

/// The settings the board target checks against: the thresholds 1.0 / 0.9 V, a
/// tolerance of 0.05 V, the default 0–5 V range, no quiet window (the memory board
/// answers at once), one retry.
pub fn board_fuzz_config() -> coincide_live::LiveConfig {
    coincide_live::LiveConfig {
        board_v_on: Some(1.0),
        board_v_off: Some(0.9),
        board_bit_tolerance_v: 0.05,
        board_quiet_ms: 0,
        reply_timeout_ms: 10,
        retries: 1,
        ..coincide_live::LiveConfig::default()
    }
}

/// What a sensor board sends back, answer by answer (each a length byte, then that many
/// bytes), to the real [`coincide_live::SensorBoard`] driver querying it until it
/// refuses (at most 64 queries). Every answer it accepts has a finite signal within
/// the declared range, a bit on the right side of the thresholds beyond the tolerance,
/// and a bit that changed only with its signal; it never panics.
pub fn sensor_board_lines(data: &[u8]) {
    let mut answers = std::collections::VecDeque::new();
    let mut rest = data;
    while let Some((&n, tail)) = rest.split_first() {
        let n = usize::from(n).min(tail.len());
        answers.push_back(tail[..n].to_vec());
        rest = &tail[n..];
    }
    let port = MemoryBoard {
        answers,
        pending: std::collections::VecDeque::new(),
    };
    let c = board_fuzz_config();
    let mut board = coincide_live::SensorBoard::on(Box::new(port), "memory", c.clone());
    let (on, off) = c.board_thresholds().unwrap_or((1.0, 0.9));
    let t = c.board_bit_tolerance_v;
    let mut last: Option<(f64, bool)> = None;
    for _ in 0..64 {
        let Ok((v, fired)) = board.query() else {
            break;
        };
        assert!(v.is_finite(), "signal {v}");
        assert!(
            (c.board_signal_min_v..=c.board_signal_max_v).contains(&v),
            "signal {v} outside the declared range"
        );
        assert!(!(v >= on + t && !fired), "released at {v} V");
        assert!(!(v < off - t && fired), "fired at {v} V");
        if let Some((pv, pf)) = last {
            assert!(
                pf == fired || (v - pv).abs() >= coincide_live::STUCK_EPSILON_V,
                "the bit changed with the signal stuck at {v} V"
            );
        }
        last = Some((v, fired));
    }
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

/// Shard files as `study merge` and `view` read them from a folder: the bytes cut at
/// every `\0\0` into at most four files of one temporary folder, merged
/// (`coincide_run::study::merge`) and, where they merge, summarized. Any bytes end in a
/// study or a typed error, never a panic or a hang; a merged study holds every run of
/// its specification once, in order, each row within what a run can give. Returns
/// whether the bytes merged.
pub fn shard_merge(data: &[u8]) -> bool {
    use std::sync::atomic::{AtomicU64, Ordering};
    static N: AtomicU64 = AtomicU64::new(0);
    let dir = std::env::temp_dir().join(format!(
        "coincide-fuzz-merge-{}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    ));
    if std::fs::create_dir_all(&dir).is_err() {
        return false;
    }
    let mut parts: Vec<&[u8]> = Vec::new();
    let mut rest = data;
    while parts.len() < 3 {
        match rest.windows(2).position(|w| w == [0, 0]) {
            Some(at) => {
                parts.push(&rest[..at]);
                rest = &rest[at + 2..];
            }
            None => break,
        }
    }
    parts.push(rest);
    for (k, p) in parts.iter().enumerate() {
        let _ = std::fs::write(dir.join(format!("part-{k}.jsonl")), p);
    }
    let merged = coincide_run::study::merge(std::slice::from_ref(&dir));
    let ok = merged.is_ok();
    if let Ok(runs) = merged {
        use coincide_run::study::{repeatability, sweep, tolerance, StudySpec};
        assert_eq!(runs.rows.len() as u64, runs.spec.total_runs(), "every run once");
        for (i, r) in runs.rows.iter().enumerate() {
            assert_eq!(r.index, i as u64, "rows in index order");
            assert!(r.check().is_ok(), "a merged row out of range: {:?}", r.check());
        }
        let _ = match &runs.spec {
            StudySpec::Repeatability(_) => repeatability::summarize(&runs).map(|s| s.to_string()),
            StudySpec::Sweep(_) => sweep::summarize(&runs).map(|s| s.to_string()),
            StudySpec::Tolerance(_) => tolerance::summarize(&runs).map(|s| s.to_string()),
        };
        let _ = coincide_run::study::runs_csv(&runs.rows);
    }
    let _ = std::fs::remove_dir_all(&dir);
    ok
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
    fn the_sensor_board_lines_corpus_passes() {
        assert!(
            replay("sensor_board_lines", super::sensor_board_lines) > 0,
            "a seed corpus is kept"
        );
    }

    #[test]
    fn the_board_target_accepts_an_honest_board_and_refuses_a_stale_second_line() {
        // Honest answers pass; the contract holds either way (no panic).
        let honest: Vec<u8> = [b"0.100000,0\r".as_slice(), b"4.600000,1\r"]
            .iter()
            .flat_map(|a| std::iter::once(a.len() as u8).chain(a.iter().copied()))
            .collect();
        super::sensor_board_lines(&honest);
        let stale = b"\x160.100000,0\r0.100000,1\r";
        super::sensor_board_lines(stale);
    }

    #[test]
    fn the_shard_merge_corpus_passes_and_a_whole_study_merges() {
        assert!(
            replay("shard_merge", |d| {
                super::shard_merge(d);
            }) > 0,
            "a seed corpus is kept"
        );
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("corpus/shard_merge");
        let both = std::fs::read(dir.join("repeatability-two-shards")).expect("a seed");
        assert!(super::shard_merge(&both), "two shards of one study merge");
        let one = std::fs::read(dir.join("repeatability-one-of-two")).expect("a seed");
        assert!(!super::shard_merge(&one), "a shard missing: refused");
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
