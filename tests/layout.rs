//! The source tree's own rules (issue 24's library surface), checked on every test run:
//! no import cycle among the files of any crate, and no library file longer than
//! [`MAX_LINES`]. A file's imports are the `crate::…` and `super::…` paths it names
//! outside its unit tests, each resolved to the file that defines the item, through the
//! crate root's `pub use` re-exports.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The longest library source file.
const MAX_LINES: usize = 800;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Every `.rs` file under `dir`.
fn sources(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            sources(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// A file's module path in its crate: `src/study/mod.rs` is `study`, `src/lib.rs` the root.
fn module_of(src: &Path, file: &Path) -> Vec<String> {
    let rel = file.strip_prefix(src).unwrap_or(file).with_extension("");
    let mut parts: Vec<String> = rel
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect();
    if matches!(
        parts.last().map(String::as_str),
        Some("lib" | "main" | "mod")
    ) {
        parts.pop();
    }
    parts
}

/// The code outside `#[cfg(test)]` modules (they may use anything of their file's
/// parent) and outside comments (a doc link is not an import).
fn without_tests(text: &str) -> String {
    let code = text
        .find("#[cfg(test)]\nmod tests")
        .map_or(text, |i| &text[..i]);
    code.lines()
        .map(|l| l.split_once("//").map_or(l, |(before, _)| before))
        .collect::<Vec<_>>()
        .join("\n")
}

/// `crate::a::b` and `super::a` paths, as their segments (`super` resolved against `module`).
fn paths(text: &str, module: &[String], is_mod_file: bool) -> Vec<Vec<String>> {
    let mut out = Vec::new();
    let bytes = text.as_bytes();
    for start in ["crate::", "super::"] {
        let mut from = 0;
        while let Some(i) = text[from..].find(start).map(|i| i + from) {
            from = i + start.len();
            if i > 0 && (bytes[i - 1].is_ascii_alphanumeric() || bytes[i - 1] == b'_') {
                continue;
            }
            let mut base: Vec<String> = if start == "crate::" {
                Vec::new()
            } else {
                // `super` of a file `a/b.rs` (module a::b) is `a`; of `a/mod.rs` (a) is the root.
                let mut m = module.to_vec();
                m.pop();
                let _ = is_mod_file;
                m
            };
            let rest = &text[from..];
            if let Some(group) = rest.strip_prefix('{') {
                // `crate::{a, b::c}`: each item's first segment.
                let end = group.find('}').unwrap_or(group.len());
                for item in group[..end].split(',') {
                    let seg: Vec<String> = item
                        .trim()
                        .split("::")
                        .map(|s| s.trim().split(' ').next().unwrap_or("").to_string())
                        .filter(|s| !s.is_empty())
                        .collect();
                    let mut p = base.clone();
                    p.extend(seg);
                    out.push(p);
                }
                continue;
            }
            let seg: String = rest
                .chars()
                .take_while(|c| c.is_ascii_alphanumeric() || *c == '_' || *c == ':')
                .collect();
            base.extend(
                seg.split("::")
                    .filter(|s| !s.is_empty())
                    .map(str::to_string),
            );
            out.push(base);
        }
    }
    out
}

/// `pub use module::{A, B}` and `pub use module::A` of the crate root: name → module.
fn reexports(lib: &str) -> BTreeMap<String, String> {
    let mut out = BTreeMap::new();
    for stmt in lib.split(';') {
        let s = stmt.trim();
        let Some(rest) = s.rfind("pub use ").map(|i| &s[i + "pub use ".len()..]) else {
            continue;
        };
        let Some((module, items)) = rest.split_once("::") else {
            continue;
        };
        let items = items.trim().trim_start_matches('{').trim_end_matches('}');
        for item in items.split(',') {
            let name = item.trim().rsplit(' ').next().unwrap_or("").to_string();
            if !name.is_empty() {
                out.insert(name, module.trim().to_string());
            }
        }
    }
    out
}

/// The strongly connected components of more than one file.
fn cycles(edges: &BTreeMap<Vec<String>, BTreeSet<Vec<String>>>) -> Vec<Vec<Vec<String>>> {
    // Reachability by repeated search: the graphs are a few dozen files.
    let reach = |from: &Vec<String>| {
        let mut seen = BTreeSet::new();
        let mut stack = vec![from.clone()];
        while let Some(v) = stack.pop() {
            for w in edges.get(&v).into_iter().flatten() {
                if seen.insert(w.clone()) {
                    stack.push(w.clone());
                }
            }
        }
        seen
    };
    let mut done = BTreeSet::new();
    let mut out = Vec::new();
    for v in edges.keys() {
        if done.contains(v) {
            continue;
        }
        let from_v = reach(v);
        let comp: Vec<Vec<String>> = from_v
            .iter()
            .filter(|w| reach(w).contains(v))
            .cloned()
            .collect();
        done.extend(comp.iter().cloned());
        if comp.len() > 1 {
            out.push(comp);
        }
    }
    out
}

#[test]
fn no_file_of_any_crate_imports_a_file_that_imports_it_back() {
    let mut found = Vec::new();
    let crates = std::fs::read_dir(root().join("crates")).expect("crates/");
    for krate in crates.flatten() {
        let src = krate.path().join("src");
        let mut files = Vec::new();
        sources(&src, &mut files);
        let modules: BTreeMap<Vec<String>, PathBuf> = files
            .iter()
            .map(|f| (module_of(&src, f), f.clone()))
            .collect();
        let lib = std::fs::read_to_string(src.join("lib.rs")).unwrap_or_default();
        let names = reexports(&lib);
        let mut edges: BTreeMap<Vec<String>, BTreeSet<Vec<String>>> = BTreeMap::new();
        for (module, file) in &modules {
            let text = std::fs::read_to_string(file).expect("a source file");
            let is_mod = file.file_name().is_some_and(|n| n == "mod.rs");
            let targets = edges.entry(module.clone()).or_default();
            for mut p in paths(&without_tests(&text), module, is_mod) {
                // A re-exported name of the root stands for its module.
                if p.len() == 1 {
                    if let Some(m) = names.get(&p[0]) {
                        p = m.split("::").map(str::to_string).collect();
                    }
                }
                // The longest prefix that is a file.
                let target = (0..=p.len())
                    .rev()
                    .map(|k| p[..k].to_vec())
                    .find(|c| modules.contains_key(c));
                if let Some(t) = target {
                    if !t.is_empty() && &t != module && !module.starts_with(&t) {
                        targets.insert(t);
                    }
                }
            }
        }
        for comp in cycles(&edges) {
            let name = krate.file_name().to_string_lossy().into_owned();
            let files: Vec<String> = comp.iter().map(|m| m.join("/")).collect();
            // The imports that close it, to say what to move.
            let within: Vec<String> = comp
                .iter()
                .flat_map(|a| {
                    edges[a]
                        .iter()
                        .filter(|b| comp.contains(b))
                        .map(move |b| format!("{} → {}", a.join("/"), b.join("/")))
                })
                .collect();
            found.push(format!(
                "{name}: {} ({})",
                files.join(" ↔ "),
                within.join(", ")
            ));
        }
    }
    assert!(
        found.is_empty(),
        "import cycles among files:\n{}",
        found.join("\n")
    );
}

#[test]
fn the_cycle_check_finds_a_cycle() {
    // The check itself, on a made-up crate: a ↔ b, c alone.
    let m = |s: &str| vec![s.to_string()];
    let mut edges = BTreeMap::new();
    edges.insert(m("a"), BTreeSet::from([m("b")]));
    edges.insert(m("b"), BTreeSet::from([m("a"), m("c")]));
    edges.insert(m("c"), BTreeSet::new());
    assert_eq!(cycles(&edges), vec![vec![m("a"), m("b")]]);
    let text = "use crate::{a::X, b};\nfn f() { super::c::g(); crate::d::h() }";
    let p = paths(text, &["x".into(), "y".into()], false);
    assert_eq!(
        p,
        vec![
            vec!["a".to_string(), "X".into()],
            vec!["b".into()],
            vec!["d".into(), "h".into()],
            vec!["x".into(), "c".into(), "g".into()],
        ]
    );
}

#[test]
fn no_library_file_is_longer_than_800_lines() {
    let mut files = Vec::new();
    for krate in std::fs::read_dir(root().join("crates"))
        .expect("crates/")
        .flatten()
    {
        sources(&krate.path().join("src"), &mut files);
    }
    let long: Vec<String> = files
        .iter()
        .filter_map(|f| {
            let n = std::fs::read_to_string(f).ok()?.lines().count();
            (n > MAX_LINES).then(|| format!("{} ({n} lines)", f.display()))
        })
        .collect();
    assert!(
        long.is_empty(),
        "longer than {MAX_LINES} lines:\n{}",
        long.join("\n")
    );
}
