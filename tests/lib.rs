//! Helpers for the cross-crate tests in `root.rs`.

/// Runs the `coincide` command line in-process; returns (exit status, stdout, stderr).
pub fn coincide(args: &[&str]) -> (u8, String, String) {
    let mut out = Vec::new();
    let mut err = Vec::new();
    let argv = std::iter::once("coincide").chain(args.iter().copied());
    let code = coincide_cli::main_with(argv, &mut out, &mut err);
    (
        code,
        String::from_utf8_lossy(&out).into_owned(),
        String::from_utf8_lossy(&err).into_owned(),
    )
}

/// A fresh, empty folder under the target directory's temp area for one test.
pub fn scratch_dir(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("coincide-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir)
        .unwrap_or_else(|e| panic!("cannot create {}: {e}", dir.display()));
    dir
}

/// A GPU renderer for a test, or `None` with a loud note where there is no adapter.
/// Under CI (`CI` set) a missing adapter fails the test: the GPU tests must run there.
pub fn gpu_renderer(test: &str) -> Option<coincide_render::FluxRenderer> {
    let made = coincide_render::GpuContext::new().and_then(coincide_render::FluxRenderer::new);
    match made {
        Ok(r) => Some(r),
        Err(e) if std::env::var_os("CI").is_some() => {
            panic!("{test}: CI must run the GPU tests, but: {e}")
        }
        Err(e) => {
            eprintln!("\n*** SKIPPED {test}: no GPU adapter ({e}) ***\n");
            None
        }
    }
}
