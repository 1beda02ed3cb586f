//! The command line's options for other front ends (the Python package): the run or
//! study an argument list describes, parsed by the same clap definitions and resolved
//! by the same code as `coincide init` and `coincide study`. The same arguments make
//! the same run, with the same defaults, and are refused with the same message.

use std::path::PathBuf;

use clap::Parser;
use coincide_run::study::{Shard, StudyRuns, StudySpec};
use coincide_run::RunSpec;

use crate::{Cli, CliError, Command};

/// What `coincide init ARGS` would run.
#[derive(Debug, Clone)]
pub struct InitCall {
    pub spec: RunSpec,
    /// `--record FILE.h5`, checked to be a new file in a folder that exists.
    pub record: Option<PathBuf>,
}

/// What `coincide study KIND ARGS` would run.
#[derive(Debug, Clone)]
pub struct StudyCall {
    pub spec: StudySpec,
    /// `--shard I/N` (`None`: every run).
    pub shard: Option<Shard>,
}

/// A clap refusal as the command line shows it, less its usage lines (which name the
/// command line, not the caller's keywords).
fn refused(e: clap::Error) -> CliError {
    let text = e.render().to_string();
    let text = text.strip_prefix("error: ").unwrap_or(&text);
    let text = text.split("\n\nUsage:").next().unwrap_or(text);
    CliError::bad_input(text.trim_end())
}

fn parse(words: &[&str], args: &[String]) -> Result<Cli, CliError> {
    let argv = std::iter::once("coincide".to_string())
        .chain(words.iter().map(|w| w.to_string()))
        .chain(args.iter().cloned());
    Cli::try_parse_from(argv).map_err(refused)
}

/// The run `coincide init ARGS` describes (ARGS: its options, as the command line
/// takes them).
pub fn init_call(args: &[String]) -> Result<InitCall, CliError> {
    let cli = parse(&["init"], args)?;
    let Command::Init(a) = &cli.command else {
        return Err(CliError::bad_input("not an init command line"));
    };
    let spec = a.spec()?;
    if let Some(path) = &a.record {
        crate::output::check_output_file(path)?;
    }
    Ok(InitCall {
        spec,
        record: a.record.clone(),
    })
}

/// The study `coincide study KIND ARGS` describes, for KIND `repeatability`, `sweep` or
/// `tolerance`, checked. A shard needs no `--out` here: the caller keeps its runs.
pub fn study_call(kind: &str, args: &[String]) -> Result<StudyCall, CliError> {
    if !matches!(kind, "repeatability" | "sweep" | "tolerance") {
        return Err(CliError::bad_input(format!(
            "study '{}': the studies of runs are repeatability, sweep and tolerance",
            coincide_arm::escape_text(kind)
        )));
    }
    let cli = parse(&["study", kind], args)?;
    let Command::Study(cmd) = &cli.command else {
        return Err(CliError::bad_input("not a study command line"));
    };
    let (spec, a) = crate::study::study_spec(cmd)?;
    let shard = a
        .shard
        .as_deref()
        .map(crate::study::parse_shard)
        .transpose()?;
    spec.validate()?;
    Ok(StudyCall { spec, shard })
}

/// A study's summary as `coincide study ... --format json` prints it, and as text.
pub fn study_summary(runs: &StudyRuns) -> Result<(String, String), CliError> {
    let summary = runs.summary()?;
    let text = summary.to_string();
    let json = serde_json::to_string(&summary)
        .map_err(|e| CliError::failed(format!("cannot render the summary: {e}")))?;
    Ok((text, json))
}
