//! The layout's invariants (ARCHITECTURE.md), read from the source itself:
//! arrows run one way between the layers, the lower layers import no
//! middleware, modules form no cycle, and the mains stay thin.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// What each layer may import of ours (besides itself).
const MAY_IMPORT: &[(&str, &[&str])] = &[
    ("core", &[]),
    ("io", &["core"]),
    ("sim", &["core", "io"]),
    ("eval", &["core"]),
    ("ros", &["core", "io", "sim", "eval"]),
    ("app", &["core", "io", "sim", "eval", "ros"]),
];

/// Crates the layers below `ros` must not use.
const MIDDLEWARE: &[&str] = &["ros2_client", "rustdds", "tokio", "futures"];

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The module path of a file under src/: `core/fit.rs` → ["core", "fit"].
fn module_of(file: &Path) -> Vec<String> {
    let rel = file.strip_prefix(Path::new(ROOT).join("src")).unwrap();
    let mut parts: Vec<String> = rel
        .with_extension("")
        .iter()
        .map(|s| s.to_string_lossy().into_owned())
        .collect();
    if parts.last().is_some_and(|p| p == "mod" || p == "lib") {
        parts.pop();
    }
    parts
}

/// Every `crate::a::b` (and `super::b`) a file names, as module paths,
/// keeping the longest prefix that is a module of ours.
fn references(file: &Path, modules: &BTreeSet<Vec<String>>) -> BTreeSet<Vec<String>> {
    let text = std::fs::read_to_string(file).unwrap();
    let me = module_of(file);
    let parent: Vec<String> = me[..me.len().saturating_sub(1)].to_vec();
    let mut out = BTreeSet::new();
    for (prefix, base) in [("crate::", vec![]), ("super::", parent)] {
        for (i, _) in text.match_indices(prefix) {
            if text[..i].ends_with(|c: char| c.is_alphanumeric() || c == '_' || c == ':') {
                continue;
            }
            let rest = &text[i + prefix.len()..];
            let mut path = base.clone();
            let mut best = None;
            for seg in rest.split("::") {
                // `a::{b, c::d}`: each item of a group, one level deep.
                if let Some(group) = seg.strip_prefix('{') {
                    let items = group.split('}').next().unwrap_or("");
                    for item in items.split(',') {
                        let name: String = item
                            .trim()
                            .chars()
                            .take_while(|c| c.is_alphanumeric() || *c == '_')
                            .collect();
                        let mut p = path.clone();
                        p.push(name);
                        if modules.contains(&p) && p != me {
                            out.insert(p);
                        }
                    }
                    break;
                }
                let name: String = seg
                    .chars()
                    .take_while(|c| c.is_alphanumeric() || *c == '_')
                    .collect();
                if name.is_empty() {
                    break;
                }
                path.push(name.clone());
                if modules.contains(&path) {
                    best = Some(path.clone());
                }
                if name.len() != seg.len() {
                    break;
                }
            }
            if let Some(b) = best
                && b != me
            {
                out.insert(b);
            }
        }
    }
    out
}

fn sources() -> Vec<PathBuf> {
    let mut files = Vec::new();
    rust_files(&Path::new(ROOT).join("src"), &mut files);
    files.retain(|f| !f.starts_with(Path::new(ROOT).join("src/bin")));
    files.sort();
    files
}

#[test]
fn arrows_run_one_way_and_the_lower_layers_use_no_middleware() {
    let files = sources();
    let modules: BTreeSet<Vec<String>> = files.iter().map(|f| module_of(f)).collect();
    let mut wrong = Vec::new();
    for f in &files {
        let me = module_of(f);
        let Some(layer) = me.first() else { continue };
        let allowed = MAY_IMPORT
            .iter()
            .find(|(l, _)| l == layer)
            .unwrap_or_else(|| panic!("{}: not in a layer", f.display()))
            .1;
        for r in references(f, &modules) {
            if r[0] != *layer && !allowed.contains(&r[0].as_str()) {
                wrong.push(format!("{} imports {}", me.join("::"), r.join("::")));
            }
        }
        if !["ros", "app"].contains(&layer.as_str()) {
            let text = std::fs::read_to_string(f).unwrap();
            for m in MIDDLEWARE {
                if text.contains(&format!("{m}::")) {
                    wrong.push(format!("{} uses {m}", me.join("::")));
                }
            }
        }
    }
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
}

#[test]
fn modules_form_no_cycle() {
    let files = sources();
    let modules: BTreeSet<Vec<String>> = files.iter().map(|f| module_of(f)).collect();
    let graph: BTreeMap<Vec<String>, BTreeSet<Vec<String>>> = files
        .iter()
        .map(|f| (module_of(f), references(f, &modules)))
        .collect();
    // Depth-first search; a module met again on the current path closes a cycle.
    fn visit(
        m: &Vec<String>,
        graph: &BTreeMap<Vec<String>, BTreeSet<Vec<String>>>,
        path: &mut Vec<Vec<String>>,
        done: &mut BTreeSet<Vec<String>>,
    ) -> Option<Vec<String>> {
        if let Some(k) = path.iter().position(|p| p == m) {
            return Some(path[k..].iter().map(|p| p.join("::")).collect());
        }
        if !done.insert(m.clone()) {
            return None;
        }
        path.push(m.clone());
        for next in graph.get(m).into_iter().flatten() {
            // A parent module re-exporting its children is not an import.
            if next.starts_with(m) {
                continue;
            }
            if let Some(c) = visit(next, graph, path, done) {
                return Some(c);
            }
        }
        path.pop();
        None
    }
    let mut done = BTreeSet::new();
    for m in graph.keys() {
        if let Some(cycle) = visit(m, &graph, &mut Vec::new(), &mut done) {
            panic!("import cycle: {}", cycle.join(" → "));
        }
    }
}

#[test]
fn the_mains_stay_thin() {
    for e in std::fs::read_dir(Path::new(ROOT).join("src/bin")).unwrap() {
        let p = e.unwrap().path();
        let lines = std::fs::read_to_string(&p).unwrap().lines().count();
        assert!(lines <= 60, "{}: {lines} lines", p.display());
    }
}

#[test]
fn the_scan_sees_plain_and_grouped_imports() {
    let all: BTreeSet<Vec<String>> = sources().iter().map(|f| module_of(f)).collect();
    let m = |s: &str| s.split("::").map(String::from).collect::<Vec<_>>();
    let from_app = references(&Path::new(ROOT).join("src/app/offline.rs"), &all);
    // `use crate::core::fit::{self, FitOptions}` and `use crate::io::{calfile, csvio, journal}`.
    for want in ["core::fit", "io::csvio", "io::journal", "eval::baseline"] {
        assert!(from_app.contains(&m(want)), "{want} not in {from_app:?}");
    }
    let from_fit = references(&Path::new(ROOT).join("src/core/fit.rs"), &all);
    assert!(from_fit.contains(&m("core::record")) && !from_fit.iter().any(|r| r[0] != "core"));
}
