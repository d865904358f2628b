//! The layers of `app/` as ARCHITECTURE.md's table "What may depend on what" allows them: every
//! `crate::...` path a module names must be one the table lets it use, the modules must not
//! use each other in a circle, and the table must name every module there is. Inside a module,
//! its files must not use each other in a circle either.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The table: module -> the modules it may use; `*` for what every module may use.
fn table() -> BTreeMap<String, BTreeSet<String>> {
    let text = std::fs::read_to_string(root().join("ARCHITECTURE.md")).unwrap();
    let section = text
        .split("## What may depend on what")
        .nth(1)
        .expect("ARCHITECTURE.md has a section 'What may depend on what'");
    let block = section
        .split("```")
        .nth(1)
        .expect("the section starts with a code block");
    let names = |list: &str| -> Vec<String> {
        // `motion (Plan, Robot)` names motion; `media (subtitles)` names media.
        let mut plain = String::new();
        let mut depth = 0;
        for c in list.chars() {
            match c {
                '(' => depth += 1,
                ')' => depth -= 1,
                _ if depth == 0 => plain.push(c),
                _ => {}
            }
        }
        plain
            .split(',')
            .map(|n| n.trim().to_string())
            .filter(|n| !n.is_empty())
            .collect()
    };
    let mut out: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for line in block.lines().filter(|l| !l.trim().is_empty()) {
        let (from, to) = line
            .split_once("->")
            .unwrap_or_else(|| panic!("ARCHITECTURE.md: '{line}' has no '->'"));
        for f in names(from) {
            out.entry(f).or_default().extend(names(to));
        }
    }
    out
}

/// Rust files under `dir`, recursively.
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

/// Each top-level module of `app/` and the other top-level modules its code names, with the
/// files that name them.
fn imports() -> BTreeMap<String, BTreeMap<String, BTreeSet<String>>> {
    let app = root().join("app");
    let mut files = Vec::new();
    rust_files(&app, &mut files);
    let mut out: BTreeMap<String, BTreeMap<String, BTreeSet<String>>> = BTreeMap::new();
    for file in files {
        let rel = file.strip_prefix(&app).unwrap();
        let first = rel
            .components()
            .next()
            .unwrap()
            .as_os_str()
            .to_string_lossy();
        let module = first.trim_end_matches(".rs").to_string();
        if module == "lib" || module == "main" {
            continue;
        }
        let uses = out.entry(module.clone()).or_default();
        let text = std::fs::read_to_string(&file).unwrap();
        for line in text.lines() {
            // Comments may name any module.
            let code = line.split("//").next().unwrap_or_default();
            for (at, _) in code.match_indices("crate::") {
                let name: String = code[at + "crate::".len()..]
                    .chars()
                    .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                    .collect();
                if !name.is_empty() && name != module {
                    uses.entry(name)
                        .or_default()
                        .insert(rel.display().to_string());
                }
            }
        }
    }
    out
}

#[test]
fn every_module_uses_only_what_the_architecture_table_allows_and_none_in_a_circle() {
    let table = table();
    let imports = imports();
    let everyone = table.get("*").cloned().unwrap_or_default();

    let named: BTreeSet<&String> = table
        .iter()
        .flat_map(|(k, v)| std::iter::once(k).chain(v))
        .filter(|n| *n != "*")
        .collect();
    let modules: BTreeSet<&String> = imports.keys().collect();
    let unnamed: Vec<_> = modules.difference(&named).collect();
    assert!(
        unnamed.is_empty(),
        "ARCHITECTURE.md's table does not name {unnamed:?}"
    );
    let gone: Vec<_> = named.difference(&modules).collect();
    assert!(
        gone.is_empty(),
        "ARCHITECTURE.md's table names {gone:?}, which app/ does not have"
    );

    let mut wrong = Vec::new();
    for (module, uses) in &imports {
        let allowed = table.get(module).cloned().unwrap_or_default();
        for (used, files) in uses {
            let may = allowed.contains(used) || (everyone.contains(used) && module != used);
            if !may {
                wrong.push(format!("{module} -> {used} ({files:?})"));
            }
        }
    }
    assert!(
        wrong.is_empty(),
        "imports that ARCHITECTURE.md's table does not allow:\n{}",
        wrong.join("\n")
    );

    // No circle: a depth-first walk never meets a module still on its path.
    fn walk<'a>(
        m: &'a str,
        imports: &'a BTreeMap<String, BTreeMap<String, BTreeSet<String>>>,
        path: &mut Vec<&'a str>,
        done: &mut BTreeSet<&'a str>,
    ) {
        if let Some(at) = path.iter().position(|p| *p == m) {
            panic!("a circle of imports: {} -> {m}", path[at..].join(" -> "));
        }
        if !done.insert(m) {
            return;
        }
        path.push(m);
        for used in imports.get(m).into_iter().flat_map(|u| u.keys()) {
            walk(used, imports, path, done);
        }
        path.pop();
    }
    let mut done = BTreeSet::new();
    for m in imports.keys() {
        walk(m, &imports, &mut Vec::new(), &mut done);
    }
}

#[test]
fn the_table_and_the_import_reader_see_what_is_there() {
    // The check above passes trivially if either reader finds nothing.
    let table = table();
    assert!(table["scene"].contains("steps") && !table["scene"].contains("motion"));
    assert!(table["*"].contains("fsutil"));
    let imports = imports();
    assert!(
        imports["motion"].contains_key("scene"),
        "{:?}",
        imports["motion"]
    );
    assert!(
        !imports["scene"].contains_key("motion"),
        "{:?}",
        imports["scene"]
    );
}

/// Inside each folder module of `app/`, which of its parts (files and sub-folders, the folder's
/// own `mod.rs` left out: it declares them all) each part names through `super::` or
/// `crate::<module>::`.
fn parts_graph() -> BTreeMap<String, BTreeMap<String, BTreeSet<String>>> {
    let app = root().join("app");
    let mut out: BTreeMap<String, BTreeMap<String, BTreeSet<String>>> = BTreeMap::new();
    for entry in std::fs::read_dir(&app).unwrap() {
        let dir = entry.unwrap().path();
        if !dir.is_dir() {
            continue;
        }
        let module = dir.file_name().unwrap().to_string_lossy().into_owned();
        let part_of = |name: &str| -> Option<String> {
            (!name.is_empty()
                && (dir.join(format!("{name}.rs")).is_file() || dir.join(name).is_dir()))
            .then(|| name.to_string())
        };
        let mut files = Vec::new();
        rust_files(&dir, &mut files);
        let graph = out.entry(module.clone()).or_default();
        for file in files {
            let rel = file.strip_prefix(&dir).unwrap();
            let depth = rel.components().count();
            let part = rel
                .components()
                .next()
                .unwrap()
                .as_os_str()
                .to_string_lossy()
                .trim_end_matches(".rs")
                .to_string();
            if part == "mod" {
                continue;
            }
            // `super::` of a file directly in the folder (or `super::super::` one level
            // down, from a part folder's files) names the folder's parts.
            let up = match depth {
                1 => "super::",
                2 if rel.ends_with("mod.rs") => "super::",
                2 => "super::super::",
                _ => "",
            }
            .to_string();
            let absolute = format!("crate::{module}::");
            let text = std::fs::read_to_string(&file).unwrap();
            for line in text.lines() {
                let code = line.split("//").next().unwrap_or_default();
                let mut prefixes = vec![absolute.as_str()];
                if !up.is_empty() {
                    prefixes.push(up.as_str());
                }
                for prefix in prefixes {
                    for (at, _) in code.match_indices(prefix) {
                        // `super::super::x` is not `super::x` one level up.
                        if prefix == "super::" && code[at + prefix.len()..].starts_with("super::") {
                            continue;
                        }
                        if prefix == "super::" && at >= 7 && code[..at].ends_with("super::") {
                            continue;
                        }
                        let name: String = code[at + prefix.len()..]
                            .chars()
                            .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                            .collect();
                        if let Some(used) = part_of(&name).filter(|u| *u != part) {
                            graph.entry(part.clone()).or_default().insert(used);
                        }
                    }
                }
            }
        }
    }
    out
}

/// A circle in `graph`, if there is one.
fn circle(graph: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    fn walk(
        m: &str,
        graph: &BTreeMap<String, BTreeSet<String>>,
        path: &mut Vec<String>,
        done: &mut BTreeSet<String>,
    ) -> Option<Vec<String>> {
        if let Some(at) = path.iter().position(|p| p == m) {
            let mut c = path[at..].to_vec();
            c.push(m.to_string());
            return Some(c);
        }
        if !done.insert(m.to_string()) {
            return None;
        }
        path.push(m.to_string());
        for used in graph.get(m).into_iter().flatten() {
            if let Some(c) = walk(used, graph, path, done) {
                return Some(c);
            }
        }
        path.pop();
        None
    }
    let mut done = BTreeSet::new();
    graph
        .keys()
        .find_map(|m| walk(m, graph, &mut Vec::new(), &mut done))
}

#[test]
fn the_files_of_a_module_do_not_use_each_other_in_a_circle() {
    let graphs = parts_graph();
    assert!(
        graphs["model"]["train"].contains("plot") && graphs["motion"]["planner"].contains("skills"),
        "the reader of super:: paths finds nothing: {:?}",
        graphs["model"]
    );
    for (module, graph) in &graphs {
        if let Some(c) = circle(graph) {
            panic!("a circle of imports in app/{module}: {}", c.join(" -> "));
        }
    }
}

/// The files of app/ui that put the panels together: the frame (`studio.rs`), which uses
/// every panel, and what draws a whole studio offscreen (`headless.rs`, and the long-video
/// benchmark on it, `long_bench.rs`).
const UI_FRAME: &[&str] = &["studio", "headless", "long_bench"];

#[test]
fn no_panel_uses_another_panel_or_the_studio() {
    let graphs = parts_graph();
    let ui = &graphs["ui"];
    assert!(
        ui["studio"].contains("timeline") && ui["timeline"].contains("shared"),
        "the reader of super:: paths finds nothing in app/ui: {ui:?}"
    );
    for (part, used) in ui {
        if UI_FRAME.contains(&part.as_str()) {
            continue;
        }
        let others: Vec<&String> = used.iter().filter(|u| *u != "shared").collect();
        assert!(
            others.is_empty(),
            "app/ui/{part}.rs uses {others:?}: a panel reads the session and pushes commands, \
             and shares only app/ui/shared.rs"
        );
    }
}
