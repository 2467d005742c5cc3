//! The library's layout holds: the command line (`cli.rs` and `cmd/`) sits on top, nothing below
//! it imports it, and no source file grows past 500 lines.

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
