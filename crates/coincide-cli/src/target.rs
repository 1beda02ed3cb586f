//! `coincide target`: target artwork.

use std::io::Write;
use std::path::PathBuf;

use clap::{Args, Subcommand};
use coincide_target::TargetDescriptor;

use crate::CliError;

#[derive(Debug, Subcommand)]
pub enum TargetCommand {
    /// Render a target descriptor as a PNG at a resolution, an SVG at 1:1 scale beside it,
    /// and a placement file (where the image lies on the work surface).
    Render(RenderArgs),
}

#[derive(Debug, Args)]
pub struct RenderArgs {
    /// Target descriptor (TOML) [default: the built-in teachmover-t].
    #[arg(long, value_name = "FILE")]
    pub target: Option<PathBuf>,
    /// Resolution (dots per inch).
    #[arg(long, value_name = "DPI", default_value_t = 600.0)]
    pub dpi: f64,
    /// The PNG to write; the SVG and the placement go beside it (FILE.svg, FILE.placement.toml).
    #[arg(long, value_name = "FILE.png")]
    pub out: PathBuf,
}

pub fn run(cmd: &TargetCommand, out: &mut dyn Write, _err: &mut dyn Write) -> Result<(), CliError> {
    let TargetCommand::Render(a) = cmd;
    let t = match &a.target {
        Some(p) => TargetDescriptor::from_toml_file(p)?,
        None => TargetDescriptor::teachmover_t(),
    };
    let svg = a.out.with_extension("svg");
    let placement = a.out.with_extension("placement.toml");
    for path in [&a.out, &svg, &placement] {
        crate::output::check_output_file(path)?;
    }
    let raster = coincide_artwork::render(&t, a.dpi).map_err(CliError::bad_input)?;
    crate::output::write_png_with(&a.out, |tmp| raster.write_png(tmp))?;
    crate::output::write_atomically(&svg, coincide_artwork::svg(&t).as_bytes())?;
    let text = format!(
        "# Where {png} lies on the work surface (world mm: waist axis at the origin, +y up in the image).\n\
         target = {name}\ntop_left_mm = [{x}, {y}]\ndpi = {dpi}\nwidth_px = {w}\nheight_px = {h}\n",
        // Data in a TOML file: the path in a comment with its line breaks escaped, the name
        // as a TOML string.
        png = coincide_arm::escape_text(&a.out.display().to_string()),
        name = toml_string(&t.name),
        x = raster.top_left_mm[0],
        y = raster.top_left_mm[1],
        dpi = a.dpi,
        w = raster.width,
        h = raster.height
    );
    crate::output::write_atomically(&placement, text.as_bytes())?;
    writeln!(
        out,
        "{} ({} × {} px at {} dpi, {:.1} × {:.1} mm)\n{} (1:1, print at 100 %)\n{}",
        a.out.display(),
        raster.width,
        raster.height,
        a.dpi,
        f64::from(raster.width) * raster.mm_per_px,
        f64::from(raster.height) * raster.mm_per_px,
        svg.display(),
        placement.display()
    )
    .map_err(CliError::io("standard output"))
}

/// `s` as a TOML basic string: quoted, `"` and `\` escaped, control characters as
/// `\uXXXX`.
fn toml_string(s: &str) -> String {
    let mut out = String::with_capacity(s.len() + 2);
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            c if c.is_control() => out.push_str(&format!("\\u{:04X}", u32::from(c))),
            c => out.push(c),
        }
    }
    out.push('"');
    out
}
