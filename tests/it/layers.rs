//! The library's arrows point one way (DESIGN.md §1, docs/architecture.md "Layers"): every
//! `crate::…` path in a module of `src/` names only modules of a lower layer (or itself). The
//! check reads the source text, so it fails the moment an import runs upwards, and it fails for
//! a new top-level module until that module is given its place in the order below.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

/// The layer order, lowest first: a module may use any module listed before it. Keep it equal
/// to the table in docs/architecture.md.
const LAYERS: &[&str] = &[
    "timefmt",
    "pose",
    "sample",
    "camera",
    "config",
    "motion",
    "kinematics",
    "sim_spec",
    "bus",
    "control",
    "measure",
    "rig",
    "operator",
    "store",
    "plan",
    "engine",
    "accuracy",
    "export",
    "fit",
    "chart",
    "tradeoff",
    "daemon",
    "client",
];

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// The top-level module a file of `src/` belongs to (`src/plan/grid.rs` → `plan`).
fn top_module(src: &Path, file: &Path) -> String {
    let rel = file.strip_prefix(src).unwrap();
    let first = rel.components().next().unwrap().as_os_str().to_string_lossy().into_owned();
    first.trim_end_matches(".rs").to_string()
}

/// The top-level modules a source text names through `crate::` (plain paths and `crate::{a,
/// b::c}` groups), ignoring comments and everything from the first `#[cfg(test)]` on.
fn crate_references(text: &str) -> BTreeSet<String> {
    let code: Vec<&str> = text
        .lines()
        .take_while(|l| l.trim() != "#[cfg(test)]")
        .map(|l| match l.find("//") {
            Some(i) => &l[..i],
            None => l,
        })
        .collect();
    let code = code.join("\n");
    let mut out = BTreeSet::new();
    let mut rest = code.as_str();
    while let Some(i) = rest.find("crate::") {
        rest = &rest[i + "crate::".len()..];
        if let Some(group) = rest.strip_prefix('{') {
            let end = group.find('}').unwrap_or(group.len());
            for part in group[..end].split(',') {
                let name: String =
                    part.trim().chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect();
                if !name.is_empty() {
                    out.insert(name);
                }
            }
        } else {
            let name: String =
                rest.chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect();
            if !name.is_empty() {
                out.insert(name);
            }
        }
    }
    out
}

#[test]
fn imports_point_down_the_layer_order() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    files.sort();
    let rank = |m: &str| LAYERS.iter().position(|l| *l == m);
    let mut problems = Vec::new();
    for file in &files {
        let rel = file.strip_prefix(&src).unwrap();
        // The binary crate (main.rs, cli/) sits above the whole library; lib.rs only lists.
        if rel.starts_with("cli") || rel == Path::new("main.rs") || rel == Path::new("lib.rs") {
            continue;
        }
        if file.file_name().is_some_and(|n| n == "tests.rs") {
            continue; // a #[cfg(test)] module file: tests may use anything
        }
        let module = top_module(&src, file);
        let Some(own) = rank(&module) else {
            problems.push(format!(
                "{}: module `{module}` has no place in the layer order",
                rel.display()
            ));
            continue;
        };
        let text = std::fs::read_to_string(file).unwrap();
        for used in crate_references(&text) {
            match rank(&used) {
                Some(r) if r <= own => {}
                Some(_) => problems.push(format!(
                    "{}: `{module}` uses `crate::{used}`, a higher layer",
                    rel.display()
                )),
                None => problems.push(format!(
                    "{}: `crate::{used}` is not a module in the layer order",
                    rel.display()
                )),
            }
        }
    }
    assert!(problems.is_empty(), "imports against the layer order:\n{}", problems.join("\n"));
}

#[test]
fn the_reader_finds_plain_and_grouped_paths_and_skips_comments_and_tests() {
    let text = "use crate::rig::Rig;\nuse crate::{plan::Plan, store};\n// crate::daemon\n\
                let x = crate::fit::run(); // crate::chart\n#[cfg(test)]\nuse crate::client;\n";
    let got: Vec<String> = crate_references(text).into_iter().collect();
    assert_eq!(got, ["fit", "plan", "rig", "store"]);
}

#[test]
fn every_module_of_lib_rs_has_a_layer() {
    let lib =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("src/lib.rs")).unwrap();
    let declared: Vec<&str> = lib
        .lines()
        .filter_map(|l| l.trim().strip_prefix("pub mod "))
        .map(|l| l.trim_end_matches(';'))
        .collect();
    assert!(declared.len() >= 10, "lib.rs lists its modules: {declared:?}");
    for m in declared {
        assert!(LAYERS.contains(&m), "lib.rs declares `{m}`, which has no layer");
    }
}
