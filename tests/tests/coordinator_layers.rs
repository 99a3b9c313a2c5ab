//! The coordinator library's layering, checked from its source: every module refers only to
//! modules of its own or a lower layer, the module graph has no cycle, and no library module
//! names a command-line type (clap lives in the binary, `src/bin/vfaug`).
//!
//! The graph is read from paths in the source (`crate::a::b`, `super::x`, `use crate::{..}`, and a
//! parent module's `child::` paths), at the granularity of files. Unit-test modules at the end of
//! a file (`#[cfg(test)] mod tests`) are not part of the graph.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The layers, lowest first. A module may use its own layer and the layers below it.
const LAYERS: &[&[&str]] = &[
    &["error", "util"],
    &["exec"],
    &["dataset"],
    &["train"],
    &["generate"],
    &["shard"],
    &["serve"],
    &["studies", "faults"],
    &["commands"],
];

fn src() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../coordinator/src")
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).expect("reading src") {
        let p = e.expect("dir entry").path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// `generate/plan.rs` → `generate::plan`, `shard/mod.rs` → `shard`, `lib.rs` → `` (the root).
fn module_of(rel: &Path) -> String {
    let mut parts: Vec<String> = rel
        .iter()
        .map(|c| c.to_string_lossy().into_owned())
        .collect();
    let last = parts.pop().expect("a file name");
    let stem = last.trim_end_matches(".rs");
    if stem != "mod" && stem != "lib" {
        parts.push(stem.to_string());
    }
    parts.join("::")
}

/// The library's files (the binary under `src/bin/` and `src/main.rs` are not part of it) with
/// their module paths and their text, test modules cut off.
fn library() -> BTreeMap<String, String> {
    let mut files = Vec::new();
    rust_files(&src(), &mut files);
    let mut out = BTreeMap::new();
    for f in files {
        let rel = f.strip_prefix(src()).expect("under src").to_path_buf();
        if rel.starts_with("bin") || rel == Path::new("main.rs") {
            continue;
        }
        let text = std::fs::read_to_string(&f).expect("reading a source file");
        let text = match text.find("#[cfg(test)]\nmod tests") {
            Some(i) => &text[..i],
            None => &text[..],
        };
        // Comments (doc links included) name modules without using them.
        let text: String = text
            .lines()
            .map(|l| l.split("//").next().unwrap_or(""))
            .collect::<Vec<_>>()
            .join("\n");
        out.insert(module_of(&rel), text);
    }
    out
}

/// Identifiers paths in `text` start from after each occurrence of `prefix`, with `use
/// prefix{a, b::c}` groups expanded to their first segments.
fn paths_after(text: &str, prefix: &str) -> Vec<Vec<String>> {
    let mut out = Vec::new();
    let mut rest = text;
    while let Some(i) = rest.find(prefix) {
        let before = rest[..i].chars().last();
        rest = &rest[i + prefix.len()..];
        if before.is_some_and(|c| c.is_alphanumeric() || c == '_') {
            continue;
        }
        if let Some(group) = rest.strip_prefix('{') {
            let mut depth = 1;
            let mut end = 0;
            for (j, c) in group.char_indices() {
                match c {
                    '{' => depth += 1,
                    '}' => depth -= 1,
                    _ => {}
                }
                if depth == 0 {
                    end = j;
                    break;
                }
            }
            let mut depth = 0;
            let mut item = String::new();
            for c in group[..end].chars().chain([',']) {
                match c {
                    '{' => depth += 1,
                    '}' => depth -= 1,
                    ',' if depth == 0 => {
                        out.push(segments(item.trim()));
                        item.clear();
                        continue;
                    }
                    _ => {}
                }
                item.push(c);
            }
        } else {
            out.push(segments(rest));
        }
    }
    out
}

/// Whether `text` has a path that starts with `name::` (not `x::name::`, not `my_name::`).
fn names_child(text: &str, name: &str) -> bool {
    let prefix = format!("{name}::");
    text.match_indices(&prefix).any(|(i, _)| {
        !text[..i]
            .chars()
            .last()
            .is_some_and(|c| c.is_alphanumeric() || c == '_' || c == ':')
    })
}

fn segments(s: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = s;
    loop {
        let end = rest
            .find(|c: char| !(c.is_alphanumeric() || c == '_'))
            .unwrap_or(rest.len());
        if end == 0 {
            break;
        }
        out.push(rest[..end].to_string());
        match rest[end..].strip_prefix("::") {
            Some(r) => rest = r,
            None => break,
        }
    }
    out
}

/// The longest module among `modules` that `path` (from the crate root) starts with.
fn resolve(path: &[String], modules: &BTreeSet<String>) -> Option<String> {
    (1..=path.len())
        .rev()
        .map(|n| path[..n].join("::"))
        .find(|m| modules.contains(m))
}

fn parent(m: &str) -> String {
    m.rsplit_once("::")
        .map(|(p, _)| p.to_string())
        .unwrap_or_default()
}

/// Edges `from → to` between the library's file modules.
fn graph() -> BTreeMap<String, BTreeSet<String>> {
    let lib = library();
    let modules: BTreeSet<String> = lib.keys().cloned().collect();
    let mut g: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for (m, text) in &lib {
        let mut targets = BTreeSet::new();
        for p in paths_after(text, "crate::") {
            targets.extend(resolve(&p, &modules));
        }
        let up = parent(m);
        for p in paths_after(text, "super::") {
            let mut full: Vec<String> = up
                .split("::")
                .filter(|s| !s.is_empty())
                .map(String::from)
                .collect();
            full.extend(p);
            targets.extend(resolve(&full, &modules));
        }
        // A parent module's use of its children (`lerobot::write` in `export`); not a longer
        // path that passes through a name alike (`crate::generate::plan` in `commands::bench`,
        // whose child `generate` it is not).
        for child in modules.iter().filter(|c| parent(c) == *m && !c.is_empty()) {
            let name = child.rsplit("::").next().unwrap_or(child);
            if names_child(text, name) {
                targets.insert(child.clone());
            }
        }
        targets.remove(m);
        // The root only declares the layers and re-exports the error type.
        if !m.is_empty() {
            targets.remove("");
            g.insert(m.clone(), targets);
        }
    }
    g
}

fn layer(m: &str) -> usize {
    let top = m.split("::").next().unwrap_or(m);
    LAYERS
        .iter()
        .position(|l| l.contains(&top))
        .unwrap_or_else(|| panic!("module `{m}` is in no layer: add `{top}` to LAYERS"))
}

#[test]
fn modules_use_only_their_own_or_lower_layers() {
    let mut bad = Vec::new();
    for (m, targets) in graph() {
        for t in targets {
            if layer(&t) > layer(&m) {
                bad.push(format!("{m} -> {t}"));
            }
        }
    }
    assert!(bad.is_empty(), "upward references:\n{}", bad.join("\n"));
}

#[test]
fn the_module_graph_has_no_cycle() {
    let g = graph();
    // Depth-first search; a module met again while still on the stack closes a cycle.
    fn visit(
        m: &str,
        g: &BTreeMap<String, BTreeSet<String>>,
        state: &mut BTreeMap<String, u8>,
        stack: &mut Vec<String>,
        cycles: &mut Vec<String>,
    ) {
        match state.get(m) {
            Some(2) => return,
            Some(1) => {
                let from = stack.iter().position(|s| s == m).unwrap_or(0);
                cycles.push(format!("{} -> {m}", stack[from..].join(" -> ")));
                return;
            }
            _ => {}
        }
        state.insert(m.to_string(), 1);
        stack.push(m.to_string());
        for t in g.get(m).into_iter().flatten() {
            visit(t, g, state, stack, cycles);
        }
        stack.pop();
        state.insert(m.to_string(), 2);
    }
    let (mut state, mut cycles) = (BTreeMap::new(), Vec::new());
    for m in g.keys() {
        visit(m, &g, &mut state, &mut Vec::new(), &mut cycles);
    }
    assert!(cycles.is_empty(), "import cycles:\n{}", cycles.join("\n"));
}

#[test]
fn no_library_module_names_a_command_line_type() {
    let mut bad = Vec::new();
    for (m, text) in library() {
        for (n, line) in text.lines().enumerate() {
            let code = line.split("//").next().unwrap_or("");
            if code.contains("clap") || code.contains("Args") {
                bad.push(format!("{m}:{}: {}", n + 1, line.trim()));
            }
        }
    }
    assert!(
        bad.is_empty(),
        "command-line types in the library:\n{}",
        bad.join("\n")
    );
}

#[test]
fn the_graph_reader_sees_use_groups_and_parents() {
    let p = paths_after(
        "use crate::{exec::Target, util::{output, stats}};",
        "crate::",
    );
    assert_eq!(
        p,
        vec![
            vec!["exec".to_string(), "Target".to_string()],
            vec!["util".to_string()]
        ]
    );
    assert_eq!(module_of(Path::new("shard/mod.rs")), "shard");
    assert_eq!(module_of(Path::new("generate/plan.rs")), "generate::plan");
    assert_eq!(parent("dataset::export::zarr"), "dataset::export");
    assert!(names_child("lerobot::write(x)", "lerobot"));
    assert!(!names_child("crate::generate::plan::Variant", "generate"));
    assert!(!names_child("regenerate::x", "generate"));
}
