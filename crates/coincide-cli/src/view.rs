//! `coincide view`: a page that shows a recorded run (or its replay) or a study.

use std::io::Write;
use std::path::{Path, PathBuf};

use clap::Args;
use coincide_record::{Recording, MAX_FILE_BYTES};
use coincide_view::{run_page, study_page, FileInfo, RunView, StudyView};

use crate::output::{check_output_dir, write_atomically};
use crate::CliError;

/// What `coincide view --help` says.
pub(crate) const LONG_ABOUT: &str =
    "Write a page (DIR/index.html) that shows a recorded run, a replay's \
                  divergence or a study. One self-contained HTML file: its script, style and \
                  data are inline, so it opens from file:// with no network and no server.\n\n\
                  For a recording (FILE.h5, from `coincide init --record`): the target from \
                  above at its physical scale (mm) with the sensor face's path, every \
                  request's end point and the fixes (line A, each step 1, each step 2), the \
                  true path beside the engine's estimate where the rig knew the truth; the arm \
                  in its plane (L1, L2, L3, the sensor face, the work surface), animated over \
                  the run with a slider; the registers (deg), face height (mm), analog signal \
                  (V) with the trigger's thresholds, trigger state and each cycle's residual \
                  (µm) against the request index (or time); the configuration, the result and the \
                  hashes.\n\n\
                  With --replay: the current engine fed the recorded observations, its \
                  requests beside the recorded ones up to and at the first difference.\n\n\
                  For a study's folder (from `coincide study ... --out DIR`; a sharded \
                  study: its shards' folders, as `study merge` takes them): histograms of the final wrist error (µm) and joint error \
                  (half-steps) with whole run counts, zero and the mean ± σ marked; the \
                  failures, each with a `coincide init` command line to run it again; a \
                  sweep's curves; a tolerance grid's map.\n\n\
                  Exit status: 0 page written, 1 the page could not be written, 2 bad \
                  input (not a recording or a study folder, an output folder that cannot be \
                  written).";

#[derive(Debug, Args)]
pub struct ViewArgs {
    /// A recording (FILE.h5), or a study's output folder (with its *.jsonl runs'
    /// files); a sharded study's folders or shard files, as `study merge` takes them.
    #[arg(value_name = "FILE.h5|STUDY_DIR", required = true)]
    pub input: Vec<PathBuf>,
    /// The folder to write index.html to (created if missing).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// For a recording: also replay it against the current engine and show where its
    /// requests part from the recorded ones.
    #[arg(long)]
    pub replay: bool,
    /// With --replay: the largest difference accepted between a recorded and a new
    /// rotation (deg).
    #[arg(
        long,
        value_name = "DEG",
        default_value_t = 1e-9,
        requires = "replay",
        allow_negative_numbers = true
    )]
    pub tolerance: f64,
}

fn sha256_of(path: &Path) -> Result<(u64, String), CliError> {
    let bytes = coincide_arm::read_input_file(path, MAX_FILE_BYTES)
        .map_err(|e| CliError::bad_input(format!("{}: cannot read it: {e}", path.display())))?;
    Ok((bytes.len() as u64, coincide_record::sha256_hex(&bytes)))
}

/// The files of a study folder a page may link to: its plots and data.
fn study_files(dir: &Path) -> Vec<String> {
    let mut files: Vec<String> = std::fs::read_dir(dir)
        .map(|entries| {
            entries
                .filter_map(Result::ok)
                .filter(|e| e.file_type().is_ok_and(|t| t.is_file()))
                .filter_map(|e| e.file_name().into_string().ok())
                .filter(|n| {
                    !n.starts_with('.')
                        && [".png", ".csv", ".json", ".jsonl"]
                            .iter()
                            .any(|x| n.ends_with(x))
                })
                .collect()
        })
        .unwrap_or_default();
    files.sort();
    files
}

pub fn run(args: &ViewArgs, out: &mut dyn Write, err: &mut dyn Write) -> Result<(), CliError> {
    if !(args.tolerance.is_finite() && args.tolerance >= 0.0) {
        return Err(CliError::bad_input(format!(
            "--tolerance = {}: a non-negative angle in degrees",
            args.tolerance
        )));
    }
    let input = &args.input[0];
    let meta = std::fs::metadata(input).map_err(|e| {
        CliError::bad_input(format!(
            "{}: {e}; give a recording (FILE.h5 from `coincide init --record`) or a study's folder (from `coincide study ... --out DIR`)",
            input.display()
        ))
    })?;
    check_output_dir(&args.out)?;
    let study = meta.is_dir() || input.extension().is_some_and(|x| x == "jsonl");
    if !study && args.input.len() > 1 {
        return Err(CliError::bad_input(format!(
            "{} is a recording: give one recording, or study folders and shard files only",
            input.display()
        )));
    }
    let html = if study {
        if args.replay {
            return Err(CliError::bad_input(format!(
                "--replay is for a recording; {} is a folder (a study's): leave --replay out",
                input.display()
            )));
        }
        for dir in args.input.iter().filter(|p| p.is_dir()) {
            let has_runs = std::fs::read_dir(dir)
                .map(|d| {
                    d.filter_map(Result::ok)
                        .any(|e| e.path().extension().is_some_and(|x| x == "jsonl"))
                })
                .unwrap_or(false);
            if !has_runs {
                return Err(CliError::bad_input(format!(
                    "{}: no study runs' file (*.jsonl) in this folder; give the --out folder of `coincide study repeatability|sweep|tolerance` (a `study merge` folder holds no runs: give the shards' folders)",
                    dir.display()
                )));
            }
        }
        let runs = coincide_run::study::merge(&args.input)?;
        let dir = if meta.is_dir() {
            input.clone()
        } else {
            input.parent().map(Path::to_path_buf).unwrap_or_default()
        };
        let name = args
            .input
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(" ");
        // Links are relative to the page: only where it is written into the study's folder.
        let same_folder = std::fs::canonicalize(&dir).ok() == std::fs::canonicalize(&args.out).ok();
        let files = if same_folder {
            study_files(&dir)
        } else {
            Vec::new()
        };
        let view = StudyView::new(&runs, &name, files).map_err(CliError::bad_input)?;
        study_page(&view).map_err(CliError::failed)?
    } else {
        if crate::isolated_reads() {
            crate::replay::isolated_check(input)?;
        }
        let (bytes, sha256) = sha256_of(input)?;
        let rec = Recording::open(input).map_err(CliError::bad_input)?;
        let file = FileInfo {
            path: input.display().to_string(),
            bytes: Some(bytes),
            sha256: Some(sha256),
        };
        let mut view = RunView::new(&rec, file).map_err(CliError::bad_input)?;
        if args.replay {
            let replay = coincide_run::replay_recorded(&rec, args.tolerance)?;
            view = view.with_replay(&rec, &replay);
        }
        run_page(&view).map_err(CliError::failed)?
    };
    let page = write_atomically(&args.out.join("index.html"), html.as_bytes())?;
    writeln!(err, "wrote {}", page.display()).map_err(CliError::io("standard error"))?;
    writeln!(
        out,
        "open file://{} in a browser",
        std::fs::canonicalize(&page).unwrap_or(page).display()
    )
    .map_err(CliError::io("standard output"))
}
