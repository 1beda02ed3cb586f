//! Shards of a study: which run indices a shard computes, its file (JSON Lines), and
//! the merge of shards into the whole study.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::{RunRow, StudySpec};
use crate::sensor::SensorReport;
use crate::Error;

/// Shard `index` of `count` (0-based): the contiguous block of run indices
/// `[total·index/count, total·(index+1)/count)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Shard {
    pub index: u32,
    pub count: u32,
}

impl Shard {
    /// The whole study.
    pub const ALL: Shard = Shard { index: 0, count: 1 };

    /// Checks `index < count`, `count ≥ 1`.
    pub fn check(&self) -> Result<(), Error> {
        if self.count == 0 || self.index >= self.count {
            return Err(Error::out_of_range(
                "--shard",
                format!("{}/{}", self.index, self.count),
                "I/N with N ≥ 1 and 0 ≤ I < N (I counts from 0)",
            ));
        }
        Ok(())
    }

    /// The run indices of this shard in a study of `total` runs.
    pub fn indices(&self, total: u64) -> std::ops::Range<u64> {
        let (i, n) = (u128::from(self.index), u128::from(self.count));
        let t = u128::from(total);
        // Both bounds are ≤ total, so they fit in u64.
        let lo = (t * i / n) as u64;
        let hi = (t * (i + 1) / n) as u64;
        lo..hi
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// Runs of a study: the whole of it, one shard, or merged shards.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StudyRuns {
    pub spec: StudySpec,
    /// The shards these runs come from.
    pub shards: Vec<Shard>,
    /// The sensor the first shard ran with (per sweep value: the first value's).
    pub sensor: Option<SensorReport>,
    /// Compute time, all shards together (s).
    pub wall_time_s: f64,
    /// One row per run, in index order.
    pub rows: Vec<RunRow>,
}

/// The first line of a shard file.
#[derive(Debug, Serialize, Deserialize)]
struct ShardHeader {
    /// `coincide-study-shard`.
    format: String,
    version: u32,
    software: String,
    shard: Shard,
    total_runs: u64,
    wall_time_s: f64,
    sensor: Option<SensorReport>,
    spec: StudySpec,
}

const FORMAT: &str = "coincide-study-shard";
const VERSION: u32 = 1;

/// `STUDY-shard-I-of-N.jsonl`.
pub fn shard_file_name(spec: &StudySpec, shard: Shard) -> String {
    format!(
        "{}-shard-{}-of-{}.jsonl",
        spec.name(),
        shard.index,
        shard.count
    )
}

/// Writes one shard's runs to `dir` (created if missing) as JSON Lines: a header line
/// (format, shard, the study's specification, its sensor, wall time), then one line per
/// run. Written to a temporary name and renamed, so a file under the final name is
/// complete.
pub fn write_shard_file(runs: &StudyRuns, dir: &Path) -> Result<PathBuf, Error> {
    let text = shard_text(runs)?;
    let shard = runs.shards[0];
    std::fs::create_dir_all(dir).map_err(Error::write(dir))?;
    let path = dir.join(shard_file_name(&runs.spec, shard));
    let tmp = coincide_arm::TempPath::new(path.with_extension("jsonl.partial"));
    let mut f = std::fs::File::create(tmp.path()).map_err(Error::write(tmp.path()))?;
    f.write_all(text.as_bytes())
        .map_err(Error::write(tmp.path()))?;
    f.sync_all().map_err(Error::write(tmp.path()))?;
    tmp.persist(&path).map_err(Error::write(&path))?;
    Ok(path)
}

/// One shard's runs as its file holds them (JSON Lines: the header, then a line per run).
pub fn shard_text(runs: &StudyRuns) -> Result<String, Error> {
    let [shard] = runs.shards[..] else {
        return Err(Error::Shards(format!(
            "a shard file holds one shard; these runs come from {} shards",
            runs.shards.len()
        )));
    };
    let header = ShardHeader {
        format: FORMAT.into(),
        version: VERSION,
        software: format!("coincide {}", env!("CARGO_PKG_VERSION")),
        shard,
        total_runs: runs.spec.total_runs(),
        wall_time_s: runs.wall_time_s,
        sensor: runs.sensor.clone(),
        spec: runs.spec.clone(),
    };
    let mut text = json_line(&header)?;
    for r in &runs.rows {
        text.push_str(&json_line(r)?);
    }
    Ok(text)
}

fn json_line(v: &impl Serialize) -> Result<String, Error> {
    let mut line = serde_json::to_string(v)
        .map_err(|e| Error::Shards(format!("cannot render a shard's line: {e}")))?;
    line.push('\n');
    Ok(line)
}

/// The largest shard file read (bytes): a million runs' rows take a few hundred MB.
pub const MAX_SHARD_FILE_BYTES: u64 = 1 << 30;
/// The longest line of a shard file (bytes): a row is a few hundred bytes, the header
/// (the specification and the sensor) a few kB; a longer line is not a shard's.
pub const MAX_SHARD_LINE_BYTES: usize = 1 << 20;

/// Reads a shard file, checking every line: a regular file of at most
/// [`MAX_SHARD_FILE_BYTES`], read a line at a time (at most [`MAX_SHARD_LINE_BYTES`]
/// each), every row's numbers within what a run can give ([`RunRow::check`]).
pub fn read_shard_file(path: &Path) -> Result<StudyRuns, Error> {
    use std::io::{BufRead, Read};
    let bad = |why: String| Error::Shards(format!("{}: {why}", path.display()));
    let file = coincide_arm::open_input_file(path, MAX_SHARD_FILE_BYTES)
        .map_err(|e| bad(format!("cannot read it: {e}")))?;
    let mut reader = std::io::BufReader::new(file.take(MAX_SHARD_FILE_BYTES + 1));
    let mut next_line = |buf: &mut Vec<u8>| -> Result<bool, Error> {
        buf.clear();
        let n = (&mut reader)
            .take(MAX_SHARD_LINE_BYTES as u64 + 1)
            .read_until(b'\n', buf)
            .map_err(|e| bad(format!("cannot read it: {e}")))?;
        if buf.len() > MAX_SHARD_LINE_BYTES {
            return Err(bad(format!(
                "a line longer than {MAX_SHARD_LINE_BYTES} bytes: not a study shard file"
            )));
        }
        Ok(n > 0)
    };
    let mut buf = Vec::new();
    let mut number = 0usize;
    let mut header: Option<ShardHeader> = None;
    let mut rows = Vec::new();
    while next_line(&mut buf)? {
        number += 1;
        let line = std::str::from_utf8(&buf)
            .map_err(|_| bad(format!("line {number} is not UTF-8 text")))?
            .trim();
        if line.is_empty() {
            continue;
        }
        match &header {
            None => {
                let h: ShardHeader = serde_json::from_str(line)
                    .map_err(|e| bad(format!("line {number} is not a study shard header: {e}")))?;
                if h.format != FORMAT || h.version != VERSION {
                    return Err(bad(format!(
                        "format {} version {}; this coincide reads {FORMAT} version {VERSION}",
                        coincide_arm::escape_text(&h.format),
                        h.version
                    )));
                }
                h.shard.check().map_err(|e| bad(e.to_string()))?;
                header = Some(h);
            }
            Some(h) => {
                let row: RunRow = serde_json::from_str(line)
                    .map_err(|e| bad(format!("line {number} is not a run: {e}")))?;
                row.check()
                    .map_err(|why| bad(format!("line {number}: {why}")))?;
                if rows.len() as u64 >= h.total_runs {
                    return Err(bad(format!(
                        "more rows than the study's {} runs (a damaged or edited file?)",
                        h.total_runs
                    )));
                }
                rows.push(row);
            }
        }
    }
    let header = header.ok_or_else(|| bad("the file is empty".into()))?;
    if header.total_runs != header.spec.total_runs() {
        return Err(bad(format!(
            "the header says {} runs, its specification {}",
            header.total_runs,
            header.spec.total_runs()
        )));
    }
    let expected = header.shard.indices(header.total_runs);
    let got: Vec<u64> = rows.iter().map(|r| r.index).collect();
    if !got.iter().copied().eq(expected.clone()) {
        return Err(bad(format!(
            "shard {} of a {}-run study should hold runs {}..{} in order, holds {} rows (a truncated or edited file?)",
            header.shard,
            header.total_runs,
            expected.start,
            expected.end,
            rows.len()
        )));
    }
    Ok(StudyRuns {
        spec: header.spec,
        shards: vec![header.shard],
        sensor: header.sensor,
        wall_time_s: header.wall_time_s,
        rows,
    })
}

/// The shard files among `paths`: files as given, folders' `*.jsonl` files. Each must
/// be a regular file (a link to one is followed): a FIFO, a device or a link to one is
/// refused by name, before anything is opened.
fn shard_files(paths: &[PathBuf]) -> Result<Vec<PathBuf>, Error> {
    let not_regular = |p: &Path, meta: &std::fs::Metadata| {
        Error::Shards(format!(
            "{}: it is {}, not a shard file; a study's folder holds the regular *.jsonl files that `coincide study --out` writes",
            p.display(),
            coincide_arm::file_kind(meta)
        ))
    };
    let mut files = Vec::new();
    for p in paths {
        let meta = match std::fs::metadata(p) {
            Ok(meta) => meta,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                return Err(Error::Shards(format!(
                    "{}: no such file or folder",
                    p.display()
                )))
            }
            Err(e) => {
                return Err(Error::Shards(format!(
                    "{}: cannot read it: {e}",
                    p.display()
                )))
            }
        };
        if meta.is_dir() {
            let entries = std::fs::read_dir(p)
                .map_err(|e| Error::Shards(format!("{}: cannot list it: {e}", p.display())))?;
            let mut found: Vec<PathBuf> = entries
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|f| f.extension().is_some_and(|x| x == "jsonl"))
                .collect();
            found.sort();
            if found.is_empty() {
                return Err(Error::Shards(format!(
                    "{}: no shard files (*.jsonl) in this folder",
                    p.display()
                )));
            }
            for f in &found {
                match std::fs::metadata(f) {
                    Ok(m) if m.is_file() => {}
                    Ok(m) => return Err(not_regular(f, &m)),
                    Err(e) => {
                        return Err(Error::Shards(format!(
                            "{}: cannot read it: {e} (a dangling link?)",
                            f.display()
                        )))
                    }
                }
            }
            files.extend(found);
        } else if meta.is_file() {
            files.push(p.clone());
        } else {
            return Err(not_regular(p, &meta));
        }
    }
    Ok(files)
}

/// Merges the shard files in `paths` (files, or folders of `*.jsonl`) into the whole
/// study: all of one specification and one shard count, every shard once. Names the
/// files that differ, and the shards missing or given twice.
pub fn merge(paths: &[PathBuf]) -> Result<StudyRuns, Error> {
    let files = shard_files(paths)?;
    let mut shards: BTreeMap<u32, (PathBuf, StudyRuns)> = BTreeMap::new();
    let mut first: Option<(PathBuf, StudySpec, u32)> = None;
    for f in files {
        let runs = read_shard_file(&f)?;
        let shard = runs.shards[0];
        match &first {
            None => first = Some((f.clone(), runs.spec.clone(), shard.count)),
            Some((f0, spec, count)) => {
                if runs.spec != *spec {
                    return Err(Error::Shards(format!(
                        "{} and {} are shards of different studies (their specifications differ: {}); merge the shards of one study",
                        f0.display(),
                        f.display(),
                        first_difference(spec, &runs.spec)
                    )));
                }
                if shard.count != *count {
                    return Err(Error::Shards(format!(
                        "{} is one of {} shards, {} one of {count}: merge the shards of one run of the study",
                        f.display(),
                        shard.count,
                        f0.display()
                    )));
                }
            }
        }
        if let Some((other, _)) = shards.get(&shard.index) {
            return Err(Error::Shards(format!(
                "shard {shard} is given twice: {} and {}",
                other.display(),
                f.display()
            )));
        }
        shards.insert(shard.index, (f, runs));
    }
    let Some((_, spec, count)) = first else {
        return Err(Error::Shards("no shard files given".into()));
    };
    let missing: Vec<String> = (0..count)
        .filter(|i| !shards.contains_key(i))
        .map(|i| {
            let r = Shard { index: i, count }.indices(spec.total_runs());
            format!("{i}/{count} (runs {}..{})", r.start, r.end)
        })
        .collect();
    if !missing.is_empty() {
        return Err(Error::Shards(format!(
            "shards missing: {}",
            missing.join(", ")
        )));
    }
    let mut merged = StudyRuns {
        spec,
        shards: Vec::new(),
        sensor: None,
        wall_time_s: 0.0,
        rows: Vec::new(),
    };
    for (_, (_, runs)) in shards {
        merged.shards.extend(runs.shards);
        merged.sensor = merged.sensor.or(runs.sensor);
        merged.wall_time_s += runs.wall_time_s;
        merged.rows.extend(runs.rows);
    }
    Ok(merged)
}

/// The first key path at which two specifications differ, for the message
/// (`sim.seed: 1 vs 2`, or `sim.true_physical only in the first`): their pretty JSON
/// renderings compared line by line, the path read off the keys that open the
/// enclosing objects and arrays.
fn first_difference(a: &StudySpec, b: &StudySpec) -> String {
    let text = |s: &StudySpec| serde_json::to_string_pretty(s).unwrap_or_default();
    let (a, b) = (text(a), text(b));
    lines_difference(&a, &b)
}

/// [`first_difference`] over two pretty JSON texts.
fn lines_difference(a: &str, b: &str) -> String {
    let (a_lines, b_lines): (Vec<&str>, Vec<&str>) = (a.lines().collect(), b.lines().collect());
    // The keys open at each depth of indentation.
    let mut open: Vec<(usize, String)> = Vec::new();
    for k in 0.. {
        let (x, y) = (a_lines.get(k).copied(), b_lines.get(k).copied());
        let Some(line) = x.or(y) else {
            return "in a value that prints alike".into();
        };
        // Where the lines differ, the deeper one's enclosing keys name the path.
        let depth = |l: Option<&str>| l.map_or(0, |l| l.len() - l.trim_start().len());
        let indent = depth(x).max(depth(y));
        open.retain(|(i, _)| *i < indent);
        // A value followed by another prints with a comma: the comma is not the value.
        let bare = |l: &str| l.trim_end().trim_end_matches(',').to_owned();
        if x.map(bare) != y.map(bare) {
            let path = |key: Option<&str>| -> String {
                let keys: Vec<&str> = open.iter().map(|(_, k)| k.as_str()).chain(key).collect();
                keys.join(".")
            };
            let (kx, ky) = (x.and_then(json_key), y.and_then(json_key));
            if kx != ky {
                // A key on one side only: the one the other side's object lacks.
                if let Some(kx) = kx.filter(|kx| !has_key(&b_lines[k..], indent, kx)) {
                    return format!("{} only in the first", path(Some(kx)));
                }
                if let Some(ky) = ky.filter(|ky| !has_key(&a_lines[k..], indent, ky)) {
                    return format!("{} only in the second", path(Some(ky)));
                }
            }
            let (vx, vy) = (
                x.map_or("(nothing)", json_value),
                y.map_or("(nothing)", json_value),
            );
            return format!("{}: {vx} vs {vy}", path(kx.or(ky)));
        }
        if let Some(k) = json_key(line).filter(|_| line.ends_with('{') || line.ends_with('[')) {
            open.push((indent, k.to_owned()));
        }
    }
    "in a value that prints alike".into()
}

/// Whether `key` is a key at `indent` among `lines` before the enclosing object closes.
fn has_key(lines: &[&str], indent: usize, key: &str) -> bool {
    for l in lines {
        let at = l.len() - l.trim_start().len();
        if at < indent {
            return false;
        }
        if at == indent && json_key(l) == Some(key) {
            return true;
        }
    }
    false
}

/// The key of a line of pretty JSON (`"seed": 1,` → `seed`).
fn json_key(line: &str) -> Option<&str> {
    let rest = line.trim_start().strip_prefix('"')?;
    rest.split_once("\": ").map(|(k, _)| k)
}

/// The value of a line of pretty JSON (`"seed": 1,` → `1`).
fn json_value(line: &str) -> &str {
    let v = match json_key(line) {
        Some(k) => &line.trim_start()[k.len() + 4..],
        None => line.trim_start(),
    };
    v.strip_suffix(',').unwrap_or(v)
}

#[cfg(test)]
mod tests {
    use super::Shard;

    #[test]
    fn a_line_of_pretty_json_splits_into_key_and_value() {
        assert_eq!(super::json_key(r#"    "seed": 1,"#), Some("seed"));
        assert_eq!(super::json_value(r#"    "seed": 1,"#), "1");
        assert_eq!(super::json_value(r#"  "name": "a, b""#), r#""a, b""#);
        assert_eq!(super::json_key("      0.5,"), None);
        assert_eq!(super::json_value("      0.5,"), "0.5");
    }

    #[test]
    fn a_difference_is_named_by_its_path_and_a_key_on_one_side_only_says_so() {
        let a = "{\n  \"sim\": {\n    \"seed\": 7,\n    \"spread\": 2.0\n  },\n  \"runs\": 4\n}";
        let b = "{\n  \"sim\": {\n    \"seed\": 8,\n    \"spread\": 2.0\n  },\n  \"runs\": 4\n}";
        assert_eq!(super::lines_difference(a, b), "sim.seed: 7 vs 8");
        // One side has an optional field after `seed`: the comma after `seed` is not a
        // difference, the field is.
        let c = "{\n  \"sim\": {\n    \"seed\": 7,\n    \"spread\": 2.0,\n    \"mount\": [\n      1.0\n    ]\n  },\n  \"runs\": 4\n}";
        assert_eq!(super::lines_difference(c, a), "sim.mount only in the first");
        assert_eq!(
            super::lines_difference(a, c),
            "sim.mount only in the second"
        );
        let d = "{\n  \"sim\": {\n    \"seed\": 7,\n    \"extra\": 1,\n    \"spread\": 2.0\n  },\n  \"runs\": 4\n}";
        assert_eq!(super::lines_difference(d, a), "sim.extra only in the first");
        assert_eq!(
            super::lines_difference(a, a),
            "in a value that prints alike"
        );
    }

    #[test]
    fn shards_cover_every_index_once() {
        for total in [0u64, 1, 7, 40, 1_000_003] {
            for count in [1u32, 2, 3, 7, 64] {
                let mut next = 0;
                for index in 0..count {
                    let r = Shard { index, count }.indices(total);
                    assert_eq!(r.start, next, "total {total}, shard {index}/{count}");
                    next = r.end;
                }
                assert_eq!(next, total);
            }
        }
        assert!(Shard { index: 4, count: 4 }.check().is_err());
        assert!(Shard { index: 0, count: 0 }.check().is_err());
    }
}
