//! The layer table of `src/lib.rs` holds: every `crate::` path in `src/`
//! (and every `super::` chain that climbs to the crate root) is an edge
//! from the layer of its file to a layer that the table's "may depend on"
//! column names. And no two sibling modules (a module with every file
//! below it) import each other, directly or through other siblings. A
//! planted back-edge and a planted pair show each check failing.

#![allow(clippy::expect_used, clippy::unwrap_used)] // test code: a failed expect is a failed test

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The table: each layer and the layers it may depend on (`None`: any).
type Table = BTreeMap<String, Option<BTreeSet<String>>>;

fn src() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("src")
}

/// Words inside backticks of `cell`.
fn ticked(cell: &str) -> Vec<String> {
    cell.split('`').skip(1).step_by(2).map(str::to_owned).collect()
}

/// The table in `lib.rs`'s docs: rows `| module | what | may depend on |`.
fn table(lib_rs: &str) -> Table {
    let mut t = Table::new();
    for line in lib_rs.lines().filter_map(|l| l.trim().strip_prefix("//!")) {
        let cells: Vec<&str> = line.trim().trim_matches('|').split('|').map(str::trim).collect();
        let [module, _what, deps] = cells[..] else { continue };
        let Some(name) = ticked(module).into_iter().next() else { continue };
        t.insert(name, None);
        if !deps.contains("everything above") {
            t.insert(ticked(module)[0].clone(), Some(ticked(deps).into_iter().collect()));
        }
    }
    // Names that are not layers (crates, in backticks) are no edges.
    let layers: BTreeSet<String> = t.keys().cloned().collect();
    for deps in t.values_mut().flatten() {
        deps.retain(|d| layers.contains(d));
    }
    t
}

/// Every `.rs` file under `dir`.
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

/// A file's module path below the crate root: `src/train/agent/mod.rs` →
/// `[train, agent]`, `src/config.rs` → `[config]`.
fn module_path(file: &Path) -> Vec<String> {
    let rel = file.strip_prefix(src()).unwrap();
    let mut parts: Vec<String> = rel.iter().map(|s| s.to_string_lossy().into_owned()).collect();
    let last = parts.pop().unwrap();
    let stem = last.trim_end_matches(".rs");
    if stem != "mod" {
        parts.push(stem.to_owned());
    }
    parts
}

/// The code of a file without its comments (whole-line and trailing `//`).
fn code(text: &str) -> String {
    text.lines()
        .map(|l| {
            let t = l.trim_start();
            if t.starts_with("//") {
                return "";
            }
            // A trailing comment; a string holding "//" (a URL) is rare in a
            // path-bearing line and only shortens what is scanned.
            l.split(" //").next().unwrap_or("")
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// The top-level modules that `code` (in the module at `path`) names:
/// after `crate::` (single or in a `{…}` group), or after a chain of
/// `super::` that climbs to the crate root.
fn named_modules(code: &str, path: &[String]) -> BTreeSet<String> {
    let ident = |s: &str| s.chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect::<String>();
    let mut out = BTreeSet::new();
    for (i, _) in code.match_indices("crate::") {
        // `$crate::` and identifiers ending in "crate" are not the crate root.
        if code[..i].chars().next_back().is_some_and(|c| c.is_alphanumeric() || c == '_' || c == '$') {
            continue;
        }
        let rest = &code[i + "crate::".len()..];
        if let Some(group) = rest.strip_prefix('{') {
            let mut depth = 0;
            let mut item = String::new();
            for c in group.chars() {
                match c {
                    '{' => depth += 1,
                    '}' if depth == 0 => break,
                    '}' => depth -= 1,
                    ',' if depth == 0 => {
                        out.insert(ident(item.trim()));
                        item.clear();
                        continue;
                    }
                    _ => {}
                }
                if depth == 0 || c != '{' {
                    item.push(c);
                }
            }
            out.insert(ident(item.trim()));
        } else {
            out.insert(ident(rest));
        }
    }
    for (i, _) in code.match_indices("super::") {
        if code[..i].ends_with("super::") || code[..i].chars().next_back().is_some_and(|c| c.is_alphanumeric() || c == '_') {
            continue;
        }
        let mut rest = &code[i..];
        let mut ups = 0;
        while let Some(r) = rest.strip_prefix("super::") {
            ups += 1;
            rest = r;
        }
        if ups == path.len() {
            out.insert(ident(rest));
        }
    }
    out.remove("");
    out
}

/// Edges `(from layer, to layer, file)` of the sources that the table does
/// not allow.
fn violations(t: &Table, files: &[(Vec<String>, String, String)]) -> Vec<String> {
    let mut bad = Vec::new();
    for (path, name, text) in files {
        let from = &path[0];
        let Some(allowed) = t.get(from) else {
            bad.push(format!("{name}: layer {from} is not in the table"));
            continue;
        };
        for to in named_modules(&code(text), path) {
            if &to == from || !t.contains_key(&to) {
                continue;
            }
            if allowed.as_ref().is_some_and(|a| !a.contains(&to)) {
                bad.push(format!("{name}: {from} → {to}, which the table does not allow"));
            }
        }
    }
    bad
}

fn sources() -> Vec<(Vec<String>, String, String)> {
    let mut files = Vec::new();
    rust_files(&src(), &mut files);
    files.sort();
    files
        .into_iter()
        .filter(|f| !["lib.rs", "main.rs"].contains(&f.strip_prefix(src()).unwrap().to_str().unwrap()))
        .map(|f| (module_path(&f), f.strip_prefix(src()).unwrap().display().to_string(), std::fs::read_to_string(&f).unwrap()))
        .collect()
}

#[test]
fn every_path_between_layers_is_an_edge_the_table_allows() {
    let lib = std::fs::read_to_string(src().join("lib.rs")).unwrap();
    let t = table(&lib);
    for layer in ["sim", "env", "drivers", "dataset", "input", "session", "train", "eval", "render", "app", "config", "cli"] {
        assert!(t.contains_key(layer), "the table has a row for {layer}: {t:?}");
    }
    assert_eq!(t["env"], Some(["sim".to_owned()].into()), "the table is read as written");
    assert_eq!(t["cli"], None, "cli may use everything above");
    // The table itself is a hierarchy: no layer reaches itself.
    fn reaches(t: &Table, from: &str, to: &str, seen: &mut BTreeSet<String>) -> bool {
        let next = t.get(from).cloned().flatten().unwrap_or_default();
        next.iter().any(|n| n == to || (seen.insert(n.clone()) && reaches(t, n, to, seen)))
    }
    for layer in t.keys().filter(|l| t[*l].is_some()) {
        assert!(!reaches(&t, layer, layer, &mut BTreeSet::new()), "the table has a cycle through {layer}");
    }
    let files = sources();
    assert!(files.len() > 100, "the sources were found");
    let bad = violations(&t, &files);
    assert!(bad.is_empty(), "edges the layer table does not allow:\n{}", bad.join("\n"));

    // A planted back-edge fails the check, in each form a path can take.
    for planted in [
        "use crate::train::Agent;",
        "use crate::{sim::Pose, train::{Agent, Method}};",
        "fn f() { let _ = crate::train::device::training_device(); }",
        "use super::super::train::Agent;",
    ] {
        let mut with = files.clone();
        with.push((vec!["sim".into(), "planted".into()], "sim/planted.rs".into(), planted.into()));
        assert_eq!(violations(&t, &with), vec!["sim/planted.rs: sim → train, which the table does not allow".to_owned()], "{planted}");
    }
    // Comments are no edges.
    let mut with = files;
    with.push((
        vec!["sim".into(), "planted".into()],
        "sim/planted.rs".into(),
        "//! see [`crate::train`]\nfn f() {} // crate::train".into(),
    ));
    assert!(violations(&t, &with).is_empty());
}

/// The paths (as segments) that start at `s`: `a::b::C`, or a group
/// `a::{b::C, d}` expanded into `a::b::C` and `a::d`.
fn paths_at(s: &str) -> Vec<Vec<String>> {
    let mut head = Vec::new();
    let mut rest = s;
    loop {
        let id: String = rest.chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect();
        if id.is_empty() {
            break;
        }
        rest = &rest[id.len()..];
        head.push(id);
        match rest.strip_prefix("::") {
            Some(r) => rest = r,
            None => return vec![head],
        }
    }
    let Some(group) = rest.strip_prefix('{') else { return vec![head] };
    // The group's items, split at its own top-level commas.
    let (mut depth, mut items, mut start) = (0, Vec::new(), 0);
    for (i, c) in group.char_indices() {
        match c {
            '{' => depth += 1,
            '}' if depth == 0 => {
                items.push(&group[start..i]);
                break;
            }
            '}' => depth -= 1,
            ',' if depth == 0 => {
                items.push(&group[start..i]);
                start = i + 1;
            }
            _ => {}
        }
    }
    let mut out = Vec::new();
    for item in items {
        for tail in paths_at(item.trim()) {
            out.push([head.clone(), tail].concat());
        }
    }
    out
}

/// The module paths a file at `path` reaches through `crate::` and
/// `super::` paths, each cut to the longest prefix that is a module file.
fn reached_modules(code: &str, path: &[String], is_module: &dyn Fn(&[String]) -> bool) -> BTreeSet<Vec<String>> {
    let mut out = BTreeSet::new();
    let mut starts: Vec<(usize, Vec<String>)> = Vec::new();
    for (i, _) in code.match_indices("crate::") {
        if !code[..i].chars().next_back().is_some_and(|c| c.is_alphanumeric() || c == '_' || c == '$') {
            starts.push((i + "crate::".len(), Vec::new()));
        }
    }
    for (i, _) in code.match_indices("super::") {
        if code[..i].ends_with("super::") || code[..i].chars().next_back().is_some_and(|c| c.is_alphanumeric() || c == '_') {
            continue;
        }
        let mut j = i;
        let mut ups = 0;
        while code[j..].starts_with("super::") {
            ups += 1;
            j += "super::".len();
        }
        if ups <= path.len() {
            starts.push((j, path[..path.len() - ups].to_vec()));
        }
    }
    for (at, base) in starts {
        for tail in paths_at(&code[at..]) {
            let full = [base.clone(), tail].concat();
            if let Some(n) = (1..=full.len()).rev().find(|n| is_module(&full[..*n])) {
                out.insert(full[..n].to_vec());
            }
        }
    }
    out
}

/// Cycles among sibling modules: for each module, the groups of its child
/// modules (a child counts with every file below it) that reach each other.
fn sibling_cycles(files: &[(Vec<String>, String, String)]) -> Vec<Vec<String>> {
    let modules: BTreeSet<Vec<String>> = files.iter().map(|f| f.0.clone()).collect();
    let is_module = |p: &[String]| modules.contains(p);
    // parent → child → children it reaches.
    let mut edges: BTreeMap<Vec<String>, BTreeMap<String, BTreeSet<String>>> = BTreeMap::new();
    for (path, _, text) in files {
        for q in reached_modules(&code(text), path, &is_module) {
            let common = path.iter().zip(&q).take_while(|(a, b)| a == b).count();
            if common < path.len() && common < q.len() {
                let children = edges.entry(path[..common].to_vec()).or_default();
                children.entry(path[common].clone()).or_default().insert(q[common].clone());
            }
        }
    }
    let mut cycles = Vec::new();
    for (parent, g) in &edges {
        // Two children are in one cycle when each reaches the other.
        let reach = |from: &str| {
            let mut seen = BTreeSet::new();
            let mut todo = vec![from.to_owned()];
            while let Some(n) = todo.pop() {
                for m in g.get(&n).into_iter().flatten() {
                    if seen.insert(m.clone()) {
                        todo.push(m.clone());
                    }
                }
            }
            seen
        };
        let mut done = BTreeSet::new();
        for a in g.keys() {
            if done.contains(a) {
                continue;
            }
            let from_a = reach(a);
            let group: Vec<String> = g.keys().filter(|b| from_a.contains(*b) && reach(b).contains(a)).cloned().collect();
            if group.len() > 1 || group.iter().any(|b| b == a) && g[a].contains(a) {
                done.extend(group.iter().cloned());
                cycles.push(group.iter().map(|c| [parent.clone(), vec![c.clone()]].concat().join("::")).collect());
            }
        }
    }
    cycles
}

/// Cycles known and not broken yet (none). A new cycle fails the test
/// below; so does one of these gone (then strike it here).
const REMAINING: [[&str; 2]; 0] = [];

#[test]
fn no_two_sibling_modules_import_each_other() {
    let files = sources();
    let cycles = sibling_cycles(&files);
    let remaining: Vec<Vec<String>> = REMAINING.iter().map(|c| c.iter().map(|m| (*m).to_owned()).collect()).collect();
    assert_eq!(cycles, remaining, "modules that import each other (directly or through siblings), against those known");
    // A planted pair fails the check.
    let mut with = files;
    with.push((vec!["sim".into(), "planted_a".into()], "sim/planted_a.rs".into(), "use super::planted_b::B;".into()));
    with.push((vec!["sim".into(), "planted_b".into()], "sim/planted_b.rs".into(), "use crate::sim::planted_a::A;".into()));
    let found = sibling_cycles(&with);
    assert!(
        found.contains(&vec!["sim::planted_a".to_owned(), "sim::planted_b".to_owned()]) && found.len() == REMAINING.len() + 1,
        "{found:?}"
    );
}

#[test]
fn no_file_in_src_is_over_800_lines() {
    let mut over = Vec::new();
    for (_, name, text) in sources() {
        let lines = text.lines().count();
        if lines > 800 {
            over.push(format!("{name}: {lines} lines"));
        }
    }
    assert!(over.is_empty(), "files to split:\n{}", over.join("\n"));
}

/// The lines of `code` with a `Result<…, String>`: a `Result<` whose text up
/// to the next `;` or `{` has a `,` then `String` (or a path to it) then
/// `>`, across lines — the regex `Result<[^;{]*,\s*(\w+::)*String\s*,?\s*>`.
/// (A `HashMap<String, String>` in an `Ok` type would count too.)
fn string_error_lines(code: &str) -> Vec<usize> {
    let is_string_error = |after_comma: &str| {
        let mut rest = after_comma.trim_start();
        // A path: `std::string::String`.
        while let Some(i) = rest.find("::").filter(|i| rest[..*i].chars().all(|c| c.is_alphanumeric() || c == '_')) {
            rest = &rest[i + 2..];
        }
        rest.strip_prefix("String")
            .map(str::trim_start)
            .map(|r| r.strip_prefix(',').map_or(r, str::trim_start))
            .is_some_and(|r| r.starts_with('>'))
    };
    let mut lines = Vec::new();
    for (i, _) in code.match_indices("Result<") {
        let rest = &code[i + "Result<".len()..];
        let span = &rest[..rest.find([';', '{']).unwrap_or(rest.len())];
        if span.match_indices(',').any(|(j, _)| is_string_error(&span[j + 1..])) {
            lines.push(code[..i].matches('\n').count() + 1);
        }
    }
    lines
}

/// `file:line` of each `Result<…, String>` in the code (comments left out)
/// of a file outside `cli/`.
fn string_errors(files: &[(Vec<String>, String, String)]) -> Vec<String> {
    files
        .iter()
        .filter(|(path, _, _)| path[0] != "cli")
        .flat_map(|(_, name, text)| string_error_lines(&code(text)).into_iter().map(move |l| format!("{name}:{l}")))
        .collect()
}

#[test]
fn no_library_function_returns_a_string_error() {
    let files = sources();
    let bad = string_errors(&files);
    assert!(bad.is_empty(), "library code with a `Result<_, String>` (a thiserror enum instead; anyhow is for cli/):\n{}", bad.join("\n"));

    // A planted one fails the check, in each form it can take.
    for planted in [
        "pub fn f() -> Result<(), String> {\n    Ok(())\n}",
        "pub fn f(\n    x: u8,\n) -> Result<\n    Vec<u8>,\n    String,\n> {\n}",
        "pub type R<T> = Result<T, String>;",
        "struct S {\n    h: JoinHandle<Result<u64, String>>,\n}",
        "fn f() {\n    let (tx, rx) = mpsc::channel::<Result<u8, String>>();\n}",
        "type Make = Box<dyn FnOnce() -> Result<Box<dyn S>, std::string::String> + Send>;",
        "fn f() {\n    let c = |i: usize| -> Result<usize, String> { Ok(i) };\n}",
    ] {
        let mut with = files.clone();
        with.push((vec!["sim".into(), "planted".into()], "sim/planted.rs".into(), planted.into()));
        let line = planted.lines().position(|l| l.contains("Result<")).unwrap() + 1;
        assert_eq!(string_errors(&with), vec![format!("sim/planted.rs:{line}")], "{planted}");
    }
    // Not string errors: a string in the `Ok` type, an error type named
    // otherwise, a comment.
    for fine in [
        "fn f() -> Result<String, ConfigError> {}",
        "fn f() -> Result<(String, Vec<String>), E> {}",
        "fn f() -> Result<(), StringError> {}",
        "fn f() -> Result<Option<String>, E> {}",
        "/// Was `Result<(), String>`.\nfn f() {} // Result<(), String>",
    ] {
        let mut with = files.clone();
        with.push((vec!["sim".into(), "planted".into()], "sim/planted.rs".into(), fine.into()));
        assert!(string_errors(&with).is_empty(), "{fine}");
    }
    // The CLI (anyhow's edge) may; nothing else.
    let planted = "fn f() -> Result<(), String> {}";
    for (name, allowed) in [("cli/planted.rs", true), ("eval/figures/plot.rs", false), ("study/planted.rs", false)] {
        let path: Vec<String> = name.trim_end_matches(".rs").split('/').map(str::to_owned).collect();
        let mut with = files.clone();
        with.push((path, name.into(), planted.into()));
        assert_eq!(string_errors(&with).is_empty(), allowed, "{name}");
    }
}
