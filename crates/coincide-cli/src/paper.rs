//! `coincide paper`: the report's table, figures and claims.

use std::io::Write;
use std::path::{Path, PathBuf};

use clap::{Args, Subcommand};
use coincide_arm::ArmConfig;
use coincide_paper::{figures, report_markdown, table, Table, TableParams};

use crate::output::{check_output_dir, write_atomically, write_figure, write_json};
use crate::{CliError, Format};

#[derive(Debug, Subcommand)]
pub enum PaperCommand {
    /// Print Table 2-1: vertical initialization error vs cycles, from the report's model.
    Table(TableArgs),
    /// Write Figures 5, 6, 7, 8, 9, 10 and 12 as CSV and PNG.
    Figures(FiguresArgs),
    /// Write one Markdown page: the table and figures beside the report's own claims.
    Report(FiguresArgs),
}

/// The model's parameters (Table 2-1's by default).
#[derive(Debug, Clone, Args)]
pub struct ModelArgs {
    /// Initial elbow angle B_1 (deg; 270 = forearm straight down).
    #[arg(long, value_name = "DEG", default_value_t = 290.0)]
    #[arg(allow_negative_numbers = true)]
    pub b_initial: f64,
    /// Elbow back rotation B_r (deg).
    #[arg(long, value_name = "DEG", default_value_t = 5.0)]
    #[arg(allow_negative_numbers = true)]
    pub back_rotation: f64,
    /// Distance K of line B from the waist axis (mm).
    #[arg(long, value_name = "MM", default_value_t = 140.0)]
    #[arg(allow_negative_numbers = true)]
    pub k: f64,
    /// Wrist height D at which the sensor fires (mm).
    #[arg(long, value_name = "MM", default_value_t = 117.0)]
    #[arg(allow_negative_numbers = true)]
    pub d: f64,
    /// Arm settings (TOML): L1, L2, H and L3 come from it.
    #[arg(long, value_name = "FILE")]
    pub arm: Option<PathBuf>,
}

#[derive(Debug, Args)]
pub struct TableArgs {
    #[command(flatten)]
    pub model: ModelArgs,
    /// Cycles after the first step 2 (cycle 0).
    #[arg(long, value_name = "N", default_value_t = 6)]
    pub cycles: u32,
    /// Output format.
    #[arg(long, value_enum, default_value = "text")]
    pub format: Format,
}

#[derive(Debug, Args)]
pub struct FiguresArgs {
    #[command(flatten)]
    pub model: ModelArgs,
    /// Folder to write into (created if missing).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
}

impl ModelArgs {
    fn params(&self, cycles: u32) -> Result<TableParams, CliError> {
        let arm = match &self.arm {
            Some(p) => ArmConfig::from_toml_file(p)?,
            None => ArmConfig::teachmover(),
        };
        let p = TableParams {
            b_initial_deg: self.b_initial,
            back_rotation_deg: self.back_rotation,
            k_mm: self.k,
            d_mm: self.d,
            cycles,
            l1_mm: arm.l1_mm,
            l2_mm: arm.l2_mm,
            h_mm: arm.h_mm,
            l3_mm: arm.l3_mm,
        };
        p.validate().map_err(|e| {
            CliError::bad_input(
                format!("--{e}")
                    .replace(" (mm) =", " =")
                    .replace(" (deg) =", " ="),
            )
        })?;
        Ok(p)
    }
}

pub fn run(cmd: &PaperCommand, out: &mut dyn Write, err: &mut dyn Write) -> Result<(), CliError> {
    match cmd {
        PaperCommand::Table(a) => {
            let p = a.model.params(a.cycles)?;
            let t = table(&p).map_err(CliError::bad_input)?;
            write_table(&t, a.format, out, err)
        }
        PaperCommand::Figures(a) => {
            let p = a.model.params(6)?;
            let written = write_figures(&p, &a.out)?;
            for f in written {
                writeln!(out, "{}", f.display()).map_err(CliError::io("standard output"))?;
            }
            Ok(())
        }
        PaperCommand::Report(a) => {
            let p = a.model.params(6)?;
            write_figures(&p, &a.out)?;
            let by = concat!(env!("CARGO_PKG_NAME"), " ", env!("CARGO_PKG_VERSION"));
            let page = report_markdown(&p, by).map_err(CliError::bad_input)?;
            let path = a.out.join("report.md");
            write_atomically(&path, page.as_bytes())?;
            writeln!(out, "{}", path.display()).map_err(CliError::io("standard output"))
        }
    }
}

fn write_table(
    t: &Table,
    format: Format,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> Result<(), CliError> {
    let stdout = CliError::io("standard output");
    match format {
        Format::Json => write_json(out, t)?,
        Format::Csv => out.write_all(t.to_csv().as_bytes()).map_err(stdout)?,
        Format::Text => write!(out, "{t}").map_err(stdout)?,
    }
    for note in t.collision_notes() {
        writeln!(err, "{note}").map_err(CliError::io("standard error"))?;
    }
    Ok(())
}

fn write_figures(p: &TableParams, dir: &Path) -> Result<Vec<PathBuf>, CliError> {
    check_output_dir(dir)?;
    let mut written = Vec::new();
    for f in figures(p) {
        written.extend(write_figure(&f, dir)?);
    }
    let t = table(p).map_err(CliError::bad_input)?;
    written.push(write_atomically(
        &dir.join("table-2-1.csv"),
        t.to_csv().as_bytes(),
    )?);
    Ok(written)
}
