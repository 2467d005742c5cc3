//! The library's layout holds: the README's table of `bench/src` is its order, top to bottom and
//! left to right, and a module imports only those after it (no circle, nothing reaching up); the
//! command line (`cli.rs` and `cmd/`) sits on top; no source file grows past 500 lines.

use std::path::{Path, PathBuf};

fn sources(dir: &Path, found: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            sources(&path, found);
        } else if path.extension().is_some_and(|e| e == "rs") {
            found.push(path);
        }
    }
}

fn bench_sources() -> (PathBuf, Vec<PathBuf>) {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut found = Vec::new();
    sources(&src, &mut found);
    found.sort();
    assert!(found.len() > 20, "found only {} sources under {}", found.len(), src.display());
    (src, found)
}

#[test]
fn nothing_below_the_command_line_imports_it() {
    let (src, files) = bench_sources();
    let mut offenders = Vec::new();
    for path in &files {
        let relative = path.strip_prefix(&src).unwrap();
        let on_top = relative == Path::new("cli.rs") || relative == Path::new("main.rs") || relative.starts_with("cmd");
        if on_top {
            continue;
        }
        let text = std::fs::read_to_string(path).unwrap();
        for (n, line) in text.lines().enumerate() {
            let code = line.split("//").next().unwrap_or("");
            if ["crate::cli", "crate::cmd", "bench::cli", "bench::cmd"].iter().any(|m| code.contains(m)) {
                offenders.push(format!("{}:{}: {}", relative.display(), n + 1, line.trim()));
            }
        }
    }
    assert!(offenders.is_empty(), "modules below the command line import it:\n{}", offenders.join("\n"));
}

#[test]
fn no_source_file_is_over_500_lines() {
    let (src, files) = bench_sources();
    let long: Vec<String> = files
        .iter()
        .map(|p| (p, std::fs::read_to_string(p).unwrap().lines().count()))
        .filter(|(_, lines)| *lines > 500)
        .map(|(p, lines)| format!("{}: {lines} lines", p.strip_prefix(&src).unwrap().display()))
        .collect();
    assert!(long.is_empty(), "files over 500 lines:\n{}", long.join("\n"));
}

/// The README's table of `bench/src`, its modules in order (`run/` as `run`, `sim.rs` as `sim`).
fn readme_order() -> Vec<String> {
    let readme = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../README.md")).unwrap();
    let at = readme.find("Inside `bench/src`, top to bottom").expect("the README's table of bench/src");
    let mut order = Vec::new();
    for line in readme[at..].lines().skip_while(|l| !l.starts_with('|')).take_while(|l| l.starts_with('|')) {
        let first_cell = line.trim_start_matches('|').split('|').next().unwrap();
        for name in first_cell.split('`').skip(1).step_by(2) {
            order.push(name.trim_end_matches('/').trim_end_matches(".rs").to_string());
        }
    }
    order
}

/// The modules of the crate a file's code names (`crate::x`, `crate::{x, y::z}`), its comments and
/// its tests (from `#[cfg(test)]` on) left out.
fn imports(text: &str) -> std::collections::BTreeSet<String> {
    let code: String = text
        .lines()
        .take_while(|l| l.trim() != "#[cfg(test)]")
        .map(|l| l.split("//").next().unwrap_or(""))
        .collect::<Vec<_>>()
        .join("\n");
    let mut found = std::collections::BTreeSet::new();
    for (at, _) in code.match_indices("crate::") {
        let rest = &code[at + "crate::".len()..];
        let names: Vec<&str> = match rest.strip_prefix('{') {
            // A group: the first name of each of its paths (commas at its own depth).
            Some(group) => {
                let (mut depth, mut from, mut firsts) = (0, 0, Vec::new());
                for (i, c) in group.char_indices() {
                    match c {
                        '{' => depth += 1,
                        '}' if depth == 0 => {
                            firsts.push(group[from..i].trim());
                            break;
                        }
                        '}' => depth -= 1,
                        ',' if depth == 0 => {
                            firsts.push(group[from..i].trim());
                            from = i + 1;
                        }
                        _ => {}
                    }
                }
                firsts
            }
            None => vec![rest],
        };
        for name in names {
            let name: String = name.chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect();
            if !name.is_empty() {
                found.insert(name);
            }
        }
    }
    found
}

#[test]
fn every_module_imports_only_those_after_it_in_the_readmes_table() {
    let order = readme_order();
    let (src, files) = bench_sources();
    let module_of = |path: &Path| -> String {
        let first = path.strip_prefix(&src).unwrap().components().next().unwrap();
        first.as_os_str().to_string_lossy().trim_end_matches(".rs").to_string()
    };
    // Every module is in the table once (lib.rs declares them: it is above the order).
    let mut modules: Vec<String> = files.iter().map(|p| module_of(p)).filter(|m| m != "lib").collect();
    modules.dedup();
    let mut listed = order.clone();
    listed.sort();
    let mut present = modules.clone();
    present.sort();
    present.dedup();
    assert_eq!(listed, present, "the README's table of bench/src lists every module once: {order:?}");
    let rank = |m: &str| order.iter().position(|o| o == m);
    let mut offenders = Vec::new();
    for path in &files {
        let module = module_of(path);
        let Some(own) = rank(&module) else { continue };
        for imported in imports(&std::fs::read_to_string(path).unwrap()) {
            if imported != module
                && let Some(theirs) = rank(&imported)
                && theirs < own
            {
                offenders.push(format!("{} imports {imported}, which comes before {module}", path.display()));
            }
        }
    }
    assert!(offenders.is_empty(), "imports reaching up the README's order {order:?}:\n{}", offenders.join("\n"));
}

#[test]
fn the_import_reader_sees_groups_and_leaves_comments_and_tests_out() {
    let text = "use crate::{report::{self, Hop}, csv};\nlet x = crate::run::peak(); // crate::cmd\n#[cfg(test)]\nuse crate::plan;";
    let found: Vec<String> = imports(text).into_iter().collect();
    assert_eq!(found, ["csv", "report", "run"]);
}
