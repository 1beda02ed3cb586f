//! Printed artwork from a file, placed on the work surface.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

/// Printed artwork from a file (a PNG from `coincide target render`, or a scan), placed
/// on the work surface.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArtworkFile {
    /// The grey-level PNG (0 = full ink, 255 = bare paper).
    pub png: PathBuf,
    /// World position of the image's top-left corner (mm).
    #[serde(deserialize_with = "coincide_arm::exact::array")]
    pub top_left_mm: [f64; 2],
    /// Its resolution (dots per inch).
    pub dpi: f64,
}

impl ArtworkFile {
    /// `png` placed by `placement`, or by `FILE.placement.toml` beside it. With
    /// `target`, the run's target's name: a placement rendered from another target is
    /// refused.
    pub fn load(
        png: &std::path::Path,
        placement: Option<&std::path::Path>,
        target: Option<&str>,
    ) -> Result<Self, crate::Error> {
        let path = placement.map_or_else(|| png.with_extension("placement.toml"), PathBuf::from);
        let p = coincide_artwork::Placement::from_toml_file(&path)?;
        if let (Some(theirs), Some(ours)) = (p.target.as_deref(), target) {
            if theirs != ours {
                return Err(crate::Error::out_of_range(
                    format!("{}: target", path.display()),
                    coincide_arm::escape_text(theirs),
                    format!(
                        "this placement is for the target '{}', and the run's target is '{}': render the run's target with `coincide target render`, or give its --target",
                        coincide_arm::escape_text(theirs),
                        coincide_arm::escape_text(ours)
                    ),
                ));
            }
        }
        if p.width_px.is_some() || p.height_px.is_some() {
            let (w, h) = coincide_artwork::image_dimensions(png)?;
            if p.width_px.is_some_and(|pw| pw != w) || p.height_px.is_some_and(|ph| ph != h) {
                return Err(crate::Error::out_of_range(
                    format!("{}: width_px, height_px", path.display()),
                    format!(
                        "{} × {} px",
                        p.width_px.map_or("-".into(), |v| v.to_string()),
                        p.height_px.map_or("-".into(), |v| v.to_string())
                    ),
                    format!(
                        "{} is {w} × {h} px: this placement is for another image (render them together with `coincide target render`)",
                        png.display()
                    ),
                ));
            }
        }
        Ok(Self {
            png: png.to_path_buf(),
            top_left_mm: p.top_left_mm,
            dpi: p.dpi,
        })
    }
}
