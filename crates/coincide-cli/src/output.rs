//! Files the commands write: folders, whole files only (a temporary name and a rename),
//! figures as CSV and PNG.

use std::path::{Path, PathBuf};

use coincide_plot::Figure;

use crate::CliError;

/// Creates an output folder (and its parents).
pub fn create_dir(dir: &Path) -> Result<(), CliError> {
    std::fs::create_dir_all(dir).map_err(|e| {
        CliError::failed(format!(
            "cannot create the output folder {}: {e}",
            dir.display()
        ))
    })
}

/// Writes `bytes` to `path` through a temporary file and a rename, so that no
/// half-written file is left under the final name.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<PathBuf, CliError> {
    let tmp = path.with_extension("partial");
    std::fs::write(&tmp, bytes).map_err(CliError::io(tmp.display()))?;
    std::fs::rename(&tmp, path).map_err(CliError::io(path.display()))?;
    Ok(path.to_path_buf())
}

/// Draws `figure` as `dir/<id>.png`, through a temporary name.
pub fn write_png(figure: &Figure, dir: &Path) -> Result<PathBuf, CliError> {
    let png = dir.join(format!("{}.png", figure.id));
    let tmp = dir.join(format!("{}.partial.png", figure.id));
    coincide_plot::write_png(figure, &tmp).map_err(CliError::failed)?;
    std::fs::rename(&tmp, &png).map_err(CliError::io(png.display()))?;
    Ok(png)
}

/// Writes `figure` as `dir/<id>.csv` and `dir/<id>.png`.
pub fn write_figure(figure: &Figure, dir: &Path) -> Result<Vec<PathBuf>, CliError> {
    let csv = write_atomically(
        &dir.join(format!("{}.csv", figure.id)),
        figure.to_csv().as_bytes(),
    )?;
    Ok(vec![csv, write_png(figure, dir)?])
}
