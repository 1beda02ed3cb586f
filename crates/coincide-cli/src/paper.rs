//! `coincide paper`: the report's table, figures and claims.

use std::io::Write;
use std::path::{Path, PathBuf};

use clap::{Args, Subcommand};
use coincide_arm::{wrap_360_deg, ArmConfig};
use coincide_paper::{claims, figures, table, Table, TableParams, REPORT_TABLE_2_1_UM};

use crate::output::{create_dir, write_atomically, write_figure};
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
    #[arg(
        long,
        value_name = "DEG",
        default_value_t = 290.0,
        allow_negative_numbers = true
    )]
    pub b_initial: f64,
    /// Elbow back rotation B_r (deg).
    #[arg(
        long,
        value_name = "DEG",
        default_value_t = 5.0,
        allow_negative_numbers = true
    )]
    pub back_rotation: f64,
    /// Distance K of line B from the waist axis (mm).
    #[arg(
        long,
        value_name = "MM",
        default_value_t = 140.0,
        allow_negative_numbers = true
    )]
    pub k: f64,
    /// Wrist height D at which the sensor fires (mm).
    #[arg(
        long,
        value_name = "MM",
        default_value_t = 117.0,
        allow_negative_numbers = true
    )]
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
            write_table(&t, a.format, out, err).map_err(CliError::io("standard output"))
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
            let page = report_markdown(&p)?;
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
) -> std::io::Result<()> {
    let p = &t.params;
    let collisions: Vec<_> = t.cycles.iter().filter(|r| r.collides).collect();
    match format {
        Format::Json => {
            let j = serde_json::json!({
                "params": p,
                "y_inf_mm": t.y_inf_mm,
                "tolerance_deg": t.tolerance_deg,
                "cycles": t.cycles,
            });
            writeln!(
                out,
                "{}",
                serde_json::to_string_pretty(&j).unwrap_or_default()
            )?;
        }
        Format::Csv => {
            writeln!(out, "cycle,y_mm,error_um,step2_lowest_sensor_mm,collides")?;
            for r in &t.cycles {
                writeln!(
                    out,
                    "{},{},{},{},{}",
                    r.cycle, r.y_mm, r.error_um, r.step2_lowest_sensor_mm, r.collides
                )?;
            }
        }
        Format::Text => {
            writeln!(
                out,
                "Table 2-1. Vertical initialization error vs. procedure cycles"
            )?;
            writeln!(
                out,
                "(B_1 = {}°, B_r = {}°, K = {} mm, D = {} mm; L1 = {} mm, L2 = {} mm, H = {} mm)",
                wrap_360_deg(p.b_initial_deg),
                p.back_rotation_deg,
                p.k_mm,
                p.d_mm,
                p.l1_mm,
                p.l2_mm,
                p.h_mm
            )?;
            writeln!(out, "Y_Wg^(∞) = {:.6} mm\n", t.y_inf_mm)?;
            writeln!(out, "cycle   Y_Wg (mm)        error (µm)     report (µm)   lowest sensor in step 2 (mm)")?;
            for r in &t.cycles {
                let report = REPORT_TABLE_2_1_UM
                    .iter()
                    .find(|(c, _, _)| *c == r.cycle)
                    .filter(|_| {
                        *p == TableParams {
                            cycles: p.cycles,
                            ..TableParams::default()
                        }
                    })
                    .map(|(_, v, _)| format!("{v:>12}"))
                    .unwrap_or_else(|| format!("{:>12}", "-"));
                writeln!(
                    out,
                    "{:>5}   {:<14.9} {:>14.6e}  {report}   {:>8.3}{}",
                    r.cycle,
                    r.y_mm,
                    r.error_um,
                    r.step2_lowest_sensor_mm,
                    if r.collides { "  COLLIDES" } else { "" }
                )?;
            }
        }
    }
    for r in collisions {
        writeln!(
            err,
            "note: cycle {}'s step 2 would drive the sensor {:.2} mm into the work surface (B_1 = {}° is {:.2}° from vertical; \
             the tolerance B_o is {:.2}°). Computed anyway, as the report's numerical experiment; `coincide init` refuses such a start.",
            r.cycle,
            -r.step2_lowest_sensor_mm,
            wrap_360_deg(p.b_initial_deg),
            coincide_engine::from_vertical_rad(p.b_initial_deg.to_radians()).to_degrees(),
            t.tolerance_deg
        )?;
    }
    Ok(())
}

fn write_figures(p: &TableParams, dir: &Path) -> Result<Vec<PathBuf>, CliError> {
    create_dir(dir)?;
    let mut written = Vec::new();
    for f in figures(p) {
        written.extend(write_figure(&f, dir)?);
    }
    let t = table(p).map_err(CliError::bad_input)?;
    let mut csv = Vec::new();
    write_table(&t, Format::Csv, &mut csv, &mut std::io::sink()).map_err(CliError::io("table"))?;
    let path = dir.join("table-2-1.csv");
    write_atomically(&path, &csv)?;
    written.push(path);
    Ok(written)
}

fn report_markdown(p: &TableParams) -> Result<String, CliError> {
    use std::fmt::Write as _;
    let t = table(p).map_err(CliError::bad_input)?;
    let mut s = String::new();
    let _ = writeln!(s, "# Yang & Siegel (1987) reproduced by coincide\n");
    let _ = writeln!(
        s,
        "Generated by `coincide paper report` ({} {}) from the report's own model \
         (equations 3-1 to 3-4). Parameters: B_1 = {}°, B_r = {}°, K = {} mm, D = {} mm, \
         L1 = {} mm, L2 = {} mm, H = {} mm, L3 = {} mm.\n",
        env!("CARGO_PKG_NAME"),
        env!("CARGO_PKG_VERSION"),
        p.b_initial_deg,
        p.back_rotation_deg,
        p.k_mm,
        p.d_mm,
        p.l1_mm,
        p.l2_mm,
        p.h_mm,
        p.l3_mm
    );
    let _ = writeln!(s, "## Table 2-1\n\nY_Wg^(∞) = {:.6} mm.\n", t.y_inf_mm);
    let _ = writeln!(
        s,
        "| cycle | Y_Wg (mm) | model error (µm) | report (µm) | lowest sensor in step 2 (mm) |"
    );
    let _ = writeln!(s, "|---:|---:|---:|---:|---:|");
    for r in &t.cycles {
        let rep = REPORT_TABLE_2_1_UM
            .iter()
            .find(|(c, _, _)| *c == r.cycle)
            .map(|(_, v, _)| format!("{v}"));
        let _ = writeln!(
            s,
            "| {} | {:.9} | {:.5e} | {} | {:.3}{} |",
            r.cycle,
            r.y_mm,
            r.error_um,
            rep.unwrap_or_else(|| "–".into()),
            r.step2_lowest_sensor_mm,
            if r.collides { " (collides)" } else { "" }
        );
    }
    let _ = writeln!(s, "\n## The report's claims beside the model\n");
    let _ = writeln!(
        s,
        "| section | the report says | the model gives | verdict |"
    );
    let _ = writeln!(s, "|---|---|---|---|");
    // A '|' inside a cell (|δ|) would end the cell: escape it.
    let cell = |t: &str| t.replace('|', "\\|");
    for c in claims() {
        let _ = writeln!(
            s,
            "| {} | {} | {} | **{}** |",
            cell(c.section),
            cell(&c.report),
            cell(&c.model),
            c.verdict.label()
        );
    }
    let _ = writeln!(s, "\n## Figures\n");
    for f in figures(p) {
        let _ = writeln!(
            s,
            "### {}\n\n![{}]({}.png)\n\n{} Data: [{}.csv]({}.csv).\n",
            f.title, f.title, f.id, f.caption, f.id, f.id
        );
    }
    let _ = writeln!(
        s,
        "## Notes\n\n\
         - Table 2-1's B_1 = 290° lies 20° from vertical, beyond the report's own tolerance \
           B_o = {:.2}°: its cycle 0 is a numerical experiment; a real arm would drive the sensor \
           into the surface, and `coincide init` refuses such a start.\n\
         - Sections 4.4 and 4.5 do not follow from the parameters as printed (see the claims \
           above); the model's numbers are given instead.\n\
         - One shoulder half-step moves the TeachMover's hand about 0.16 mm, one elbow \
           half-step about 0.27 mm: three orders of magnitude above the method's own error \
           after three cycles. Repeatability on a real arm is set by the actuators and the \
           sensor, not by the iteration.",
        t.tolerance_deg
    );
    Ok(s)
}
