//! Every WGSL shader in `src/shaders/` parses and validates with naga: no GPU needed,
//! so a broken shader fails here on any machine before it reaches a device.

#![cfg(feature = "gpu")]
#![allow(clippy::unwrap_used, clippy::expect_used)]

use naga::valid::{Capabilities, ValidationFlags, Validator};

#[test]
fn every_wgsl_shader_validates() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("src/shaders");
    let mut checked = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().and_then(|e| e.to_str()) != Some("wgsl") {
            continue;
        }
        let source = std::fs::read_to_string(&path).unwrap();
        let module = naga::front::wgsl::parse_str(&source)
            .unwrap_or_else(|e| panic!("{}: {}", path.display(), e.emit_to_string(&source)));
        Validator::new(ValidationFlags::all(), Capabilities::empty())
            .validate(&module)
            .unwrap_or_else(|e| panic!("{}: {}", path.display(), e.emit_to_string(&source)));
        checked += 1;
    }
    assert!(checked >= 1, "no shaders found in {}", dir.display());
}

#[test]
fn a_broken_shader_is_caught_by_the_validator() {
    // The check above can fail: a shader that parses but reads an undeclared binding.
    let broken =
        coincide_render::FLUX_WGSL.replace("let n = g.grid.x;", "let n = g.grid.x + missing;");
    assert!(naga::front::wgsl::parse_str(&broken).is_err());
}
