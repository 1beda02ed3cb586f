//! Files the commands write: folders, whole files only (a temporary name and a rename),
//! figures as CSV and PNG.

use std::path::{Path, PathBuf};

use coincide_plot::{Figure, Histogram};

use crate::CliError;

/// Checks an output folder before any work: it is a folder or can be made one (it and
/// its parents are created), and a file can be written in it. Bad input (exit 2)
/// otherwise, so that a long study does not run only to find it cannot keep its
/// results. The one check every command's `--out` goes through, so the message is the
/// same everywhere.
pub fn check_output_dir(dir: &Path) -> Result<(), CliError> {
    let refuse = |why: String| {
        CliError::bad_input(format!(
            "--out {}: {why}; give a folder that can be created and written",
            dir.display()
        ))
    };
    // The nearest part of the path that exists must be a folder: a file (or a FIFO,
    // a device) there is named, not reported as the system's "File exists".
    let mut existing = Some(dir);
    while let Some(p) = existing.filter(|p| !p.as_os_str().is_empty()) {
        if let Ok(meta) = std::fs::metadata(p) {
            if !meta.is_dir() {
                return Err(refuse(if p == dir {
                    format!(
                        "it exists and is {}, not a folder",
                        coincide_arm::file_kind(&meta)
                    )
                } else {
                    format!(
                        "{} exists and is {}, not a folder",
                        p.display(),
                        coincide_arm::file_kind(&meta)
                    )
                }));
            }
            break;
        }
        existing = p.parent();
    }
    std::fs::create_dir_all(dir)
        .map_err(|e| refuse(format!("cannot create the output folder: {e}")))?;
    let probe = coincide_arm::TempPath::new(temporary_name(&dir.join(".coincide-write-check")));
    std::fs::write(probe.path(), b"")
        .map_err(|e| refuse(format!("cannot write in this folder: {e}")))?;
    Ok(())
}

/// Checks an output file before any work: missing or a regular file (never a device,
/// a FIFO or a folder, which a rename would replace), in a folder it can be written in.
pub fn check_output_file(path: &Path) -> Result<(), CliError> {
    refuse_non_regular(path)?;
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    check_output_dir(dir)
}

/// Refuses an output path that exists and is not a regular file (a rename would
/// replace a device, a FIFO or a folder).
fn refuse_non_regular(path: &Path) -> Result<(), CliError> {
    if let Ok(meta) = std::fs::symlink_metadata(path) {
        let followed = std::fs::metadata(path).unwrap_or(meta);
        if !followed.is_file() {
            return Err(CliError::bad_input(format!(
                "{}: it exists and is not a regular file (a device, FIFO or folder); refusing to replace it; give the path of a file",
                path.display()
            )));
        }
    }
    Ok(())
}

/// A temporary name beside `path`, unique to this process and call: two commands
/// writing the same output never share it.
pub fn temporary_name(path: &Path) -> PathBuf {
    use std::sync::atomic::{AtomicU64, Ordering};
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.{}.{n}.partial", std::process::id()))
}

/// Writes `bytes` to `path` through a temporary file and a rename, so that no
/// half-written file is left under the final name (nor the temporary one, on an error
/// or a signal); refuses a `path` that is not a regular file.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<PathBuf, CliError> {
    refuse_non_regular(path)?;
    let tmp = coincide_arm::TempPath::new(temporary_name(path));
    std::fs::write(tmp.path(), bytes).map_err(CliError::io(tmp.path().display()))?;
    tmp.persist(path).map_err(CliError::io(path.display()))?;
    Ok(path.to_path_buf())
}

/// Draws `figure` as `dir/<id>.png`, through a temporary name.
pub fn write_png(figure: &Figure, dir: &Path) -> Result<PathBuf, CliError> {
    let png = dir.join(format!("{}.png", figure.id));
    write_png_with(&png, |tmp| coincide_plot::write_png(figure, tmp))
}

/// Draws `histogram` as `dir/<id>.png` (bars, whole counts, zero and mean ± σ marked),
/// through a temporary name.
pub fn write_histogram(histogram: &Histogram, dir: &Path) -> Result<PathBuf, CliError> {
    let png = dir.join(format!("{}.png", histogram.id));
    write_png_with(&png, |tmp| {
        coincide_plot::write_histogram_png(histogram, tmp)
    })
}

pub(crate) fn write_png_with<E: std::fmt::Display>(
    png: &Path,
    draw: impl FnOnce(&Path) -> Result<(), E>,
) -> Result<PathBuf, CliError> {
    refuse_non_regular(png)?;
    // The PNG encoder picks the format by the extension.
    let tmp = coincide_arm::TempPath::new(temporary_name(png).with_extension("png"));
    draw(tmp.path()).map_err(CliError::failed)?;
    tmp.persist(png).map_err(CliError::io(png.display()))?;
    Ok(png.to_path_buf())
}

/// Writes `figure` as `dir/<id>.csv` and `dir/<id>.png`.
pub fn write_figure(figure: &Figure, dir: &Path) -> Result<Vec<PathBuf>, CliError> {
    let csv = write_atomically(
        &dir.join(format!("{}.csv", figure.id)),
        figure.to_csv().as_bytes(),
    )?;
    Ok(vec![csv, write_png(figure, dir)?])
}

/// What the global options ask of the output.
#[derive(Debug, Clone, Copy)]
pub struct Ui {
    pub verbose: bool,
    pub quiet: bool,
}

impl Ui {
    /// A progress bar on stderr (rate and ETA) for `what`, hidden with `--quiet` or when
    /// stderr is not a terminal.
    pub fn progress(&self, what: &str) -> Progress {
        use std::io::IsTerminal;
        let bar = (!self.quiet && std::io::stderr().is_terminal()).then(|| {
            let b = indicatif::ProgressBar::new(0);
            b.set_style(
                indicatif::ProgressStyle::with_template(
                    "{msg}: {bar:30} {pos}/{len} runs, {per_sec}, ETA {eta}",
                )
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
            );
            b.set_message(what.to_owned());
            b
        });
        Progress { bar }
    }
}

/// A progress bar, or nothing.
#[derive(Debug)]
pub struct Progress {
    bar: Option<indicatif::ProgressBar>,
}

impl Progress {
    /// `done` of `of`.
    pub fn set(&self, done: u64, of: u64) {
        if let Some(b) = &self.bar {
            b.set_length(of);
            b.set_position(done);
        }
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}

/// One writer shared by several users at once (the notes and the event log of a run).
pub struct Shared<'a>(std::cell::RefCell<&'a mut dyn std::io::Write>);

impl std::fmt::Debug for Shared<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Shared")
    }
}

impl<'a> Shared<'a> {
    pub fn new(w: &'a mut dyn std::io::Write) -> Self {
        Self(std::cell::RefCell::new(w))
    }
}

impl std::io::Write for &Shared<'_> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0.borrow_mut().write(buf)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.0.borrow_mut().flush()
    }
}

/// Writes `value` as pretty JSON and a newline.
pub fn write_json(
    out: &mut dyn std::io::Write,
    value: &impl serde::Serialize,
) -> Result<(), CliError> {
    let text = serde_json::to_string_pretty(value)
        .map_err(|e| CliError::failed(format!("cannot render the result as JSON: {e}")))?;
    writeln!(out, "{text}").map_err(CliError::io("standard output"))
}

/// Writes a study's plot and data into `dir`: `{stem}.csv`, `{stem}.json` and a PNG per figure.
pub fn write_outputs(
    dir: &Path,
    stem: &str,
    figures: &[Figure],
    csv: &str,
    json: &impl serde::Serialize,
) -> Result<Vec<PathBuf>, CliError> {
    check_output_dir(dir)?;
    let text = serde_json::to_string_pretty(json)
        .map_err(|e| CliError::failed(format!("cannot render {stem}.json: {e}")))?;
    let mut written = vec![
        write_atomically(&dir.join(format!("{stem}.csv")), csv.as_bytes())?,
        write_atomically(&dir.join(format!("{stem}.json")), text.as_bytes())?,
    ];
    for f in figures {
        written.push(write_png(f, dir)?);
    }
    Ok(written)
}
