//! The layers of `app/` as ARCHITECTURE.md's table "What may depend on what" allows them: every
//! `crate::...` path a module names must be one the table lets it use, the modules must not
//! use each other in a circle, and the table must name every module there is.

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
