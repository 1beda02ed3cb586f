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

/// Parses a command's JSON output, showing the text where it is not JSON.
pub fn json(s: &str) -> serde_json::Value {
    serde_json::from_str(s).unwrap_or_else(|e| panic!("not JSON ({e}):\n{s}"))
}

/// Runs `coincide args...` (which must succeed) and parses its JSON output.
pub fn coincide_json(args: &[&str]) -> serde_json::Value {
    let (code, out, err) = coincide(args);
    assert_eq!(code, 0, "coincide {}: {err}\n{out}", args.join(" "));
    json(&out)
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

/// The project's `fixtures/` folder.
pub fn fixtures_dir() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join("fixtures")
}

/// Debian's Python with h5py (the recordings' interop tests), or `None` with a loud
/// note. Under CI a missing h5py fails the test: `scripts/setup-system.sh` installs it.
pub fn python_with_h5py(test: &str) -> Option<std::path::PathBuf> {
    for python in ["/usr/bin/python3", "python3"] {
        let ok = std::process::Command::new(python)
            .args(["-c", "import h5py"])
            .output()
            .map(|o| o.status.success())
            .unwrap_or(false);
        if ok {
            return Some(python.into());
        }
    }
    if std::env::var_os("CI").is_some() {
        panic!("{test}: CI must run the h5py interop tests, but no python3 imports h5py (scripts/setup-system.sh installs python3-h5py)");
    }
    eprintln!("\n*** SKIPPED {test}: no python3 with h5py (apt-get install python3-h5py) ***\n");
    None
}

/// Opens an HDF5 file for writing as the tests edit recordings, without libhdf5's own
/// `flock`, as `coincide-record` opens them. The tests share one process, and libhdf5
/// opens files without `O_CLOEXEC`: with its lock, a child that another test spawns
/// meanwhile (python3, sh, mkfifo) inherits the descriptor and holds the lock for its whole
/// life, and the next open of the file fails with "unable to lock file, errno = 11".
pub fn h5_open_rw(path: &std::path::Path) -> hdf5::File {
    hdf5::File::with_options()
        .with_fapl(|p| p.file_locking(false))
        .open_rw(path)
        .unwrap_or_else(|e| panic!("cannot open {} for writing: {e}", path.display()))
}

/// Creates an HDF5 file (truncating one there) without libhdf5's lock; see [`h5_open_rw`].
pub fn h5_create(path: &std::path::Path) -> hdf5::File {
    hdf5::File::with_options()
        .with_fapl(|p| p.file_locking(false))
        .create(path)
        .unwrap_or_else(|e| panic!("cannot create {}: {e}", path.display()))
}

/// `fixtures/NAME` copied to `DIR/TO`, for a test to edit.
pub fn copy_fixture(dir: &std::path::Path, name: &str, to: &str) -> std::path::PathBuf {
    let f = dir.join(to);
    std::fs::copy(fixtures_dir().join(name), &f)
        .unwrap_or_else(|e| panic!("cannot copy fixture {name}: {e}"));
    f
}

/// Rewrites row `index` of `/events` of the recording at `path` in place.
pub fn tamper(
    path: &std::path::Path,
    index: usize,
    change: impl FnOnce(&mut coincide_record::EventRow),
) {
    let f = h5_open_rw(path);
    let ds = f
        .dataset("events")
        .unwrap_or_else(|e| panic!("no /events: {e}"));
    let mut rows = ds
        .read_raw::<coincide_record::EventRow>()
        .unwrap_or_else(|e| panic!("cannot read /events: {e}"));
    change(&mut rows[index]);
    ds.write_raw(&rows)
        .unwrap_or_else(|e| panic!("cannot write /events: {e}"));
}

/// Rewrites the text attribute `name` of `group` (the root where empty) in place.
pub fn set_text(path: &std::path::Path, group: &str, name: &str, value: &str) {
    let f = h5_open_rw(path);
    let g;
    let loc: &hdf5::Location = if group.is_empty() {
        &f
    } else {
        g = f
            .group(group)
            .unwrap_or_else(|e| panic!("no group {group}: {e}"));
        &g
    };
    let value: hdf5::types::VarLenUnicode = value
        .parse()
        .unwrap_or_else(|e| panic!("not HDF5 text: {e:?}"));
    loc.attr(name)
        .and_then(|a| a.write_scalar(&value))
        .unwrap_or_else(|e| panic!("cannot write attribute {name}: {e}"));
}
