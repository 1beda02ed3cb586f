//! Printed target artwork.
//!
//! - [`Inks`]: infrared reflectance (850–950 nm) of paper and inks; grey level g of an
//!   artwork pixel maps to ρ = ρ_ink + (ρ_paper − ρ_ink) · g / 255.
//! - [`render`]: a target descriptor drawn at a resolution (dpi), antialiased, on its
//!   standard background patch (the sheet of paper around the target), as a [`Raster`]
//!   placed in world coordinates; [`Raster::write_png`] and [`svg`] for printing at 1:1.
//! - [`ArtworkSurface`]: a raster read back (from a PNG through `image`) at its physical
//!   scale and place, as a [`coincide_sensor::Surface`] for the sensor.
#![warn(unreachable_pub)]

mod outline;
mod summed;
pub use outline::{INK_THRESHOLD, SIMPLIFY_TOLERANCE_MM};
pub use summed::SummedArtwork;

use std::collections::BTreeMap;
use std::path::Path;

use coincide_arm::ConfigError;
use coincide_sensor::Surface;
use coincide_target::TargetDescriptor;
use serde::{Deserialize, Serialize};

/// An artwork problem: a file that cannot be read or written, an unknown ink.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ArtworkError {
    #[error("cannot read the artwork {path}: {message}")]
    Read { path: String, message: String },
    #[error("cannot write {path}: {message}")]
    Write { path: String, message: String },
    #[error("unknown ink '{name}'; known inks: {known}")]
    UnknownInk { name: String, known: String },
    #[error("{0}")]
    Config(#[from] ConfigError),
}

/// Infrared reflectances by name. The defaults are the notes' (no measured numbers were
/// found; replace them with your own measurement).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Inks(pub BTreeMap<String, f64>);

impl Default for Inks {
    fn default() -> Self {
        let mut m = BTreeMap::new();
        m.insert("paper".into(), 0.85);
        m.insert("carbon-black".into(), 0.05);
        m.insert("dye-black".into(), 0.5);
        m.insert("cmy-black".into(), 0.8);
        Self(m)
    }
}

impl Inks {
    /// The defaults, with the entries of a TOML file (`name = reflectance`) added or replaced.
    pub fn with_file(path: &Path) -> Result<Self, ArtworkError> {
        let extra: BTreeMap<String, f64> = ConfigError::load_toml(path, "inks")?;
        let mut inks = Self::default();
        for (name, rho) in extra {
            coincide_arm::check_text("an ink's name", &name, 256, false)?;
            check_reflectance(&format!("inks.{name}"), rho)?;
            inks.0.insert(name, rho);
        }
        Ok(inks)
    }

    pub fn get(&self, name: &str) -> Result<f64, ArtworkError> {
        self.0
            .get(name)
            .copied()
            .ok_or_else(|| ArtworkError::UnknownInk {
                name: name.to_string(),
                known: self.0.keys().cloned().collect::<Vec<_>>().join(", "),
            })
    }
}

/// Checks that a reflectance lies in [0, 1].
pub fn check_reflectance(name: &str, rho: f64) -> Result<(), ConfigError> {
    if rho.is_finite() && (0.0..=1.0).contains(&rho) {
        Ok(())
    } else {
        Err(ConfigError::out_of_range(
            name,
            rho,
            "a reflectance must lie in [0, 1]",
        ))
    }
}

/// A grey-level image placed on the work surface: pixel (col, row) covers world
/// x ∈ [x0 + col·p, x0 + (col+1)·p), y ∈ (y0 − (row+1)·p, y0 − row·p] with p the pixel
/// pitch (rows run toward −y, as an image is viewed from above with +y up).
#[derive(Debug, Clone, PartialEq)]
pub struct Raster {
    pub width: u32,
    pub height: u32,
    /// World position of the image's top-left corner (mm).
    pub top_left_mm: [f64; 2],
    pub mm_per_px: f64,
    /// Row-major grey levels, 0 = full ink, 255 = bare paper.
    pub grey: Vec<u8>,
}

impl Raster {
    /// The grey level under world point `[x, y]`, or `None` outside the image.
    pub fn grey_at(&self, xy: [f64; 2]) -> Option<u8> {
        let col = ((xy[0] - self.top_left_mm[0]) / self.mm_per_px).floor();
        let row = ((self.top_left_mm[1] - xy[1]) / self.mm_per_px).floor();
        if col < 0.0 || row < 0.0 || col >= f64::from(self.width) || row >= f64::from(self.height) {
            return None;
        }
        self.grey
            .get(row as usize * self.width as usize + col as usize)
            .copied()
    }

    pub fn dpi(&self) -> f64 {
        25.4 / self.mm_per_px
    }

    /// Writes the raster as an 8-bit grey PNG.
    pub fn write_png(&self, path: &Path) -> Result<(), ArtworkError> {
        let img = image::GrayImage::from_raw(self.width, self.height, self.grey.clone())
            .ok_or_else(|| ArtworkError::Write {
                path: path.display().to_string(),
                message: "raster size mismatch".into(),
            })?;
        img.save_with_format(path, image::ImageFormat::Png)
            .map_err(|e| ArtworkError::Write {
                path: path.display().to_string(),
                message: e.to_string(),
            })
    }

    /// Reads a PNG (any colour type; converted to luma) placed at `top_left_mm` with
    /// `dpi` pixels per inch.
    pub fn read_png(path: &Path, top_left_mm: [f64; 2], dpi: f64) -> Result<Self, ArtworkError> {
        // A FIFO would block the decoder for ever; a device or directory is no artwork.
        let bytes = coincide_arm::read_input_file(path, MAX_ARTWORK_FILE_BYTES).map_err(|e| {
            ArtworkError::Read {
                path: path.display().to_string(),
                message: e.to_string(),
            }
        })?;
        Self::decode_png(&bytes, top_left_mm, dpi).map_err(|e| match e {
            ArtworkError::Read { message, .. } => ArtworkError::Read {
                path: path.display().to_string(),
                message,
            },
            other => other,
        })
    }

    /// [`Raster::read_png`] from the file's bytes (the decoder's memory limits apply:
    /// a PNG that claims more pixels than fit is refused, not allocated).
    pub fn decode_png(bytes: &[u8], top_left_mm: [f64; 2], dpi: f64) -> Result<Self, ArtworkError> {
        if !(dpi.is_finite() && dpi > 0.0) {
            return Err(ConfigError::out_of_range(
                "artwork dpi",
                dpi,
                "must be a finite value > 0",
            )
            .into());
        }
        if top_left_mm.iter().any(|v| !v.is_finite()) {
            return Err(ConfigError::out_of_range(
                "artwork top_left_mm",
                top_left_mm[0] + top_left_mm[1],
                "must be a finite position in mm",
            )
            .into());
        }
        let img = image::load_from_memory_with_format(bytes, image::ImageFormat::Png)
            .map_err(|e| ArtworkError::Read {
                path: "(PNG bytes)".into(),
                message: e.to_string(),
            })?
            .to_luma8();
        Ok(Self {
            width: img.width(),
            height: img.height(),
            top_left_mm,
            mm_per_px: 25.4 / dpi,
            grey: img.into_raw(),
        })
    }
}

/// Where an artwork PNG lies on the work surface: the keys of its placement file. Any
/// other key (a typo, a `rotation_deg` it cannot honour) is refused, and so is a
/// position of other than two values.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Placement {
    /// The target the image was rendered from (`coincide target render` writes it): a
    /// run on another target refuses the placement.
    #[serde(default)]
    pub target: Option<String>,
    /// World position of the image's top-left corner (mm).
    #[serde(deserialize_with = "coincide_arm::exact::array")]
    pub top_left_mm: [f64; 2],
    /// Pixels per inch.
    pub dpi: f64,
    /// The PNG's size as `coincide target render` wrote it, to check against the PNG.
    #[serde(default)]
    pub width_px: Option<u32>,
    #[serde(default)]
    pub height_px: Option<u32>,
}

impl Placement {
    /// Reads and checks a placement file.
    pub fn from_toml_file(path: &Path) -> Result<Self, ConfigError> {
        coincide_arm::load_validated(path, "artwork placement", Self::validate)
    }

    /// A resolution > 0 dpi and a finite position.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(self.dpi.is_finite() && self.dpi > 0.0) {
            return Err(ConfigError::out_of_range(
                "placement dpi",
                self.dpi,
                "must be a finite resolution > 0 dpi",
            ));
        }
        if self.top_left_mm.iter().any(|v| !v.is_finite()) {
            return Err(ConfigError::OutOfRange {
                parameter: "placement top_left_mm".into(),
                value: format!("{:?}", self.top_left_mm),
                valid: "must be a finite position in mm".into(),
            });
        }
        Ok(())
    }
}

/// The pixel size (width, height) of an image file, from its header alone.
pub fn image_dimensions(path: &Path) -> Result<(u32, u32), ArtworkError> {
    let read = |message: String| ArtworkError::Read {
        path: path.display().to_string(),
        message,
    };
    coincide_arm::check_input_file(path, MAX_ARTWORK_FILE_BYTES)
        .map_err(|e| read(e.to_string()))?;
    image::image_dimensions(path).map_err(|e| read(e.to_string()))
}

/// The largest artwork file read (bytes).
pub const MAX_ARTWORK_FILE_BYTES: u64 = 256 << 20;

/// How the sheet sits around the target: the margin of paper beyond its outline.
pub const BACKGROUND_MARGIN_MM: f64 = 15.0;

/// The world bounding box `[x0, x1, y0, y1]` of the target's outline.
pub fn target_bounds(t: &TargetDescriptor) -> [f64; 4] {
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    // Sample the outline densely: the union of the head rectangle and the body sector.
    let n = 400;
    let k = t.line_b.k_mm;
    let w = t.body.width_deg.to_radians();
    let a = t.line_a.azimuth_deg.to_radians();
    let side = t.line_a.body_side.sign();
    let centre_v = t.line_a.e_mm + k * (0.5 * w).tan();
    let mut push = |u: f64, v: f64| {
        let v = side * v;
        let (x, y) = (u * a.cos() - v * a.sin(), u * a.sin() + v * a.cos());
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    };
    for (u, v) in [
        (k - t.head.depth_mm, -0.5),
        (k - t.head.depth_mm, 0.5),
        (k, -0.5),
        (k, 0.5),
    ] {
        push(u, centre_v + v * t.head.length_mm);
    }
    for i in 0..=n {
        let phi = w * i as f64 / n as f64;
        for r in [k - t.head.depth_mm, t.body.outer_radius_mm] {
            push(r * phi.cos(), t.line_a.e_mm + r * phi.sin());
        }
    }
    [x0, x1, y0, y1]
}

/// Draws the target at `dpi` on its background sheet (the outline plus
/// [`BACKGROUND_MARGIN_MM`]), antialiased with 4 × 4 samples per pixel.
pub fn render(t: &TargetDescriptor, dpi: f64) -> Result<Raster, ArtworkError> {
    if !(dpi.is_finite() && (10.0..=2400.0).contains(&dpi)) {
        return Err(ConfigError::out_of_range("--dpi", dpi, "must lie in [10, 2400]").into());
    }
    let [x0, x1, y0, y1] = target_bounds(t);
    let m = BACKGROUND_MARGIN_MM;
    let p = 25.4 / dpi;
    let width = ((x1 - x0 + 2.0 * m) / p).ceil() as u32;
    let height = ((y1 - y0 + 2.0 * m) / p).ceil() as u32;
    let top_left = [x0 - m, y1 + m];
    const MAX_PIXELS: u64 = 400_000_000;
    if u64::from(width) * u64::from(height) > MAX_PIXELS {
        return Err(ConfigError::out_of_range(
            "--dpi",
            dpi,
            format!(
                "the sheet ({:.0} × {:.0} mm) would be {width} × {height} px, more than {MAX_PIXELS} pixels; lower the resolution",
                x1 - x0 + 2.0 * m,
                y1 - y0 + 2.0 * m
            ),
        )
        .into());
    }
    // 4 × 4 samples per texel, rows spread over the cores.
    const S: usize = 4;
    let printed = t.printed();
    let mut grey = vec![0u8; width as usize * height as usize];
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let rows_per = (height as usize).div_ceil(threads).max(1);
    std::thread::scope(|scope| {
        for (part, chunk) in grey.chunks_mut(rows_per * width as usize).enumerate() {
            scope.spawn(move || {
                for (i, g) in chunk.iter_mut().enumerate() {
                    let row = (part * rows_per + i / width as usize) as f64;
                    let col = (i % width as usize) as f64;
                    let mut dark = 0;
                    for sy in 0..S {
                        for sx in 0..S {
                            let x = top_left[0] + (col + (sx as f64 + 0.5) / S as f64) * p;
                            let y = top_left[1] - (row + (sy as f64 + 0.5) / S as f64) * p;
                            dark += usize::from(printed.is_dark([x, y]));
                        }
                    }
                    *g = (255 * (S * S - dark) / (S * S)) as u8;
                }
            });
        }
    });
    Ok(Raster {
        width,
        height,
        top_left_mm: top_left,
        mm_per_px: p,
        grey,
    })
}

/// The target as an SVG at 1:1 scale (millimetre units), on its background sheet.
pub fn svg(t: &TargetDescriptor) -> String {
    let [x0, x1, y0, y1] = target_bounds(t);
    let m = BACKGROUND_MARGIN_MM;
    let (w, h) = (x1 - x0 + 2.0 * m, y1 - y0 + 2.0 * m);
    // SVG y runs down: map world (x, y) to (x − x0 + m, y1 + m − y).
    let map = |x: f64, y: f64| (x - x0 + m, y1 + m - y);
    let k = t.line_b.k_mm;
    let wd = t.body.width_deg.to_radians();
    let a = t.line_a.azimuth_deg.to_radians();
    let side = t.line_a.body_side.sign();
    let e = t.line_a.e_mm;
    let world = |u: f64, v: f64| {
        let v = side * v;
        (u * a.cos() - v * a.sin(), u * a.sin() + v * a.cos())
    };
    let pt = |u: f64, v: f64| {
        let (x, y) = world(u, v);
        let (sx, sy) = map(x, y);
        format!("{sx:.4},{sy:.4}")
    };
    let centre_v = e + k * (0.5 * wd).tan();
    let (hu0, hu1) = (k - t.head.depth_mm, k);
    let (hv0, hv1) = (
        centre_v - 0.5 * t.head.length_mm,
        centre_v + 0.5 * t.head.length_mm,
    );
    let head = format!(
        "M {} L {} L {} L {} Z",
        pt(hu0, hv0),
        pt(hu1, hv0),
        pt(hu1, hv1),
        pt(hu0, hv1)
    );
    let mut body = String::new();
    let n = 200;
    let r_in = k - t.head.depth_mm;
    let r_out = t.body.outer_radius_mm;
    for i in 0..=n {
        let phi = wd * i as f64 / n as f64;
        let c = if i == 0 { "M" } else { "L" };
        body.push_str(&format!(
            "{c} {} ",
            pt(r_out * phi.cos(), e + r_out * phi.sin())
        ));
    }
    for i in (0..=n).rev() {
        let phi = wd * i as f64 / n as f64;
        body.push_str(&format!(
            "L {} ",
            pt(r_in * phi.cos(), e + r_in * phi.sin())
        ));
    }
    body.push('Z');
    // The descriptor's texts are data: they go into elements' text, escaped, never into
    // a comment (where `--` is not allowed and `-->` would end it).
    format!(
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n\
         <svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w:.3}mm\" height=\"{h:.3}mm\" viewBox=\"0 0 {w:.3} {h:.3}\">\n\
         <title>{name}</title>\n\
         <desc>Print at 100 % (no scaling); the sheet is the standard background patch. \
         Line B is the head's outer edge at K = {k} mm from the waist axis.</desc>\n\
         <rect x=\"0\" y=\"0\" width=\"{w:.3}\" height=\"{h:.3}\" fill=\"#ffffff\"/>\n\
         <path d=\"{head}\" fill=\"#000000\"/>\n\
         <path d=\"{body}\" fill=\"#000000\"/>\n\
         </svg>\n",
        name = escape_xml(&t.name)
    )
}

/// Text for XML element content or an attribute value: `&`, `<`, `>`, `"` and `'` as
/// entities, and the characters XML 1.0 does not allow at all (most C0 controls) as
/// U+FFFD, so that the document stays well-formed whatever the text holds.
pub fn escape_xml(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            '\t' | '\n' | '\r' => out.push(c),
            c if (c as u32) < 0x20 || c == '\u{fffe}' || c == '\u{ffff}' => out.push('\u{fffd}'),
            c => out.push(c),
        }
    }
    out
}

/// Artwork on the work surface as the sensor sees it: each pixel's grey level mapped
/// between the ink's and the paper's reflectance; `outside` beyond the sheet.
#[derive(Debug, Clone, PartialEq)]
pub struct ArtworkSurface {
    pub raster: Raster,
    pub ink: f64,
    pub paper: f64,
    pub outside: f64,
}

impl ArtworkSurface {
    pub fn new(raster: Raster, ink: f64, paper: f64, outside: f64) -> Result<Self, ArtworkError> {
        check_reflectance("ink reflectance", ink)?;
        check_reflectance("paper reflectance", paper)?;
        check_reflectance("work-surface reflectance", outside)?;
        Ok(Self {
            raster,
            ink,
            paper,
            outside,
        })
    }
}

impl Surface for ArtworkSurface {
    fn reflectance(&self, xy: [f64; 2]) -> f64 {
        match self.raster.grey_at(xy) {
            Some(g) => self.ink + (self.paper - self.ink) * f64::from(g) / 255.0,
            None => self.outside,
        }
    }
}
