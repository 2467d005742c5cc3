//! Every `hil-bench ...` command line in a fenced `sh` block of the README and of `docs/*.md` is
//! parsed by the real command line and checked by its command's own checks (`cli::check`, as a
//! test plan checks its cases), without running it: a renamed flag, key or path breaks this test
//! instead of a reader's first try.
//!
//! The lines of a block run in order, as a reader would type them: the output of `hil-bench config
//! ... > FILE` (and the file `host-check --write-config FILE` writes, with the base knobs) lands in
//! a scratch folder where a later `--config FILE` finds it. A line whose own comment starts with
//! `refused` must be refused. A block after the HTML comment `<!-- docs-test: parse-only -->`
//! is only parsed by clap (for lines that need a file the reader makes by hand).

use std::path::{Path, PathBuf};

/// One command of a line: its words (quotes removed), and the file its stdout goes to.
type ShellCommand = (Vec<String>, Option<String>);

/// One command line of the docs, as the shell would split it.
#[derive(Debug)]
struct Line {
    /// `docs/can.md:42`.
    place: String,
    text: String,
    /// The commands of the line (split at `&&`, `||`, `;`, `|`, `&`), each its words and the
    /// file its stdout is redirected to.
    commands: Vec<ShellCommand>,
    /// The line's own comment says the command is refused.
    refused: bool,
    parse_only: bool,
}

/// The logical lines (backslash continuations joined) of every ```sh block of `text`.
fn sh_lines(file: &str, text: &str) -> Vec<Line> {
    let mut lines = Vec::new();
    let (mut in_block, mut parse_only, mut marked) = (false, false, false);
    let mut pending: Option<(usize, String)> = None;
    for (n, raw) in text.lines().enumerate() {
        let trimmed = raw.trim();
        if !in_block {
            if trimmed == "<!-- docs-test: parse-only -->" {
                marked = true;
            } else if trimmed == "```sh" {
                (in_block, parse_only, marked) = (true, marked, false);
            } else if !trimmed.is_empty() {
                marked = false;
            }
            continue;
        }
        if trimmed == "```" {
            in_block = false;
            continue;
        }
        let (start, mut joined) = pending.take().unwrap_or((n + 1, String::new()));
        match raw.strip_suffix('\\') {
            Some(head) => {
                joined.push_str(head);
                joined.push(' ');
                pending = Some((start, joined));
            }
            None => {
                joined.push_str(raw);
                let (commands, comment) = split(&joined);
                lines.push(Line {
                    place: format!("{file}:{start}"),
                    text: joined.trim().to_string(),
                    commands,
                    refused: comment.trim_start().starts_with("refused"),
                    parse_only,
                });
            }
        }
    }
    lines
}

/// Splits a shell line into commands of words (quotes removed), with their stdout redirection,
/// and the line's comment.
fn split(line: &str) -> (Vec<ShellCommand>, String) {
    let mut commands = Vec::new();
    let (mut words, mut redirect, mut word, mut in_word) = (Vec::new(), None, String::new(), false);
    let mut expect_redirect = false;
    let mut chars = line.chars().peekable();
    let mut comment = String::new();
    let finish_word = |words: &mut Vec<String>, redirect: &mut Option<String>, word: &mut String, expect: &mut bool| {
        if *expect {
            *redirect = Some(std::mem::take(word));
            *expect = false;
        } else {
            words.push(std::mem::take(word));
        }
    };
    while let Some(c) = chars.next() {
        match c {
            '\'' => {
                in_word = true;
                for q in chars.by_ref() {
                    if q == '\'' {
                        break;
                    }
                    word.push(q);
                }
            }
            '"' => {
                in_word = true;
                while let Some(q) = chars.next() {
                    match q {
                        '"' => break,
                        '\\' => word.extend(chars.next()),
                        q => word.push(q),
                    }
                }
            }
            '#' if !in_word => {
                comment = chars.by_ref().collect();
                break;
            }
            c if c.is_whitespace() || "&|;>".contains(c) => {
                if in_word {
                    finish_word(&mut words, &mut redirect, &mut word, &mut expect_redirect);
                    in_word = false;
                }
                if c == '>' {
                    expect_redirect = true;
                    if chars.peek() == Some(&'>') {
                        chars.next();
                    }
                } else if "&|;".contains(c) {
                    while chars.peek().is_some_and(|&n| "&|".contains(n)) {
                        chars.next();
                    }
                    commands.push((std::mem::take(&mut words), redirect.take()));
                }
            }
            c => {
                in_word = true;
                word.push(c);
            }
        }
    }
    if in_word {
        finish_word(&mut words, &mut redirect, &mut word, &mut expect_redirect);
    }
    commands.push((words, redirect));
    commands.retain(|(words, _)| !words.is_empty());
    (commands, comment)
}

/// The hil-bench arguments of a command: the words after `hil-bench` (any path to it), or after
/// the `--` of `cargo run ... -p bench --`.
fn hil_bench_args(words: &[String]) -> Option<Vec<String>> {
    if let Some(at) = words.iter().position(|w| Path::new(w).file_name().is_some_and(|f| f == "hil-bench")) {
        return Some(words[at + 1..].to_vec());
    }
    let cargo_run = words.first().is_some_and(|w| w == "cargo") && words.get(1).is_some_and(|w| w == "run");
    let of_bench = words.windows(2).any(|w| w[0] == "-p" && w[1] == "bench");
    if cargo_run && of_bench {
        let dashes = words.iter().position(|w| w == "--")?;
        return Some(words[dashes + 1..].to_vec());
    }
    None
}

/// `--config FILE` (and `--config=FILE`) pointed at the scratch folder when FILE is not in the
/// workspace, as the reader's own file from an earlier line would be.
fn with_scratch_configs(args: &[String], scratch: &Path) -> Vec<String> {
    let mut out = Vec::new();
    let mut next_is_config = false;
    for a in args {
        let (flag, file) = match a.strip_prefix("--config=") {
            Some(file) => ("--config=", file),
            None if next_is_config => ("", a.as_str()),
            None => ("", ""),
        };
        next_is_config = a == "--config";
        if !file.is_empty() && !Path::new(file).exists() {
            out.push(format!("{flag}{}", scratch.join(file).display()));
        } else {
            out.push(a.clone());
        }
    }
    out
}

/// The value of `--write-config` in `args`, if any.
fn write_config(args: &[String]) -> Option<&str> {
    let at = args.iter().position(|a| a == "--write-config")?;
    args.get(at + 1).map(String::as_str)
}

fn docs() -> Vec<(String, String)> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf();
    let mut files: Vec<PathBuf> = vec![root.join("README.md")];
    let mut chapters: Vec<PathBuf> = std::fs::read_dir(root.join("docs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "md"))
        .collect();
    chapters.sort();
    files.extend(chapters);
    files
        .iter()
        .map(|p| (p.strip_prefix(&root).unwrap().display().to_string(), std::fs::read_to_string(p).unwrap()))
        .collect()
}

#[test]
fn every_command_line_of_the_docs_is_accepted_by_the_command_line() {
    // Paths in the docs are relative to the workspace, where a reader runs them.
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
    std::env::set_current_dir(root).unwrap();
    let scratch = std::env::temp_dir().join(format!("hil-docs-test-{}", std::process::id()));
    std::fs::create_dir_all(&scratch).unwrap();
    let (mut checked, mut failures) = (0, Vec::new());
    for (file, text) in docs() {
        for line in sh_lines(&file, &text) {
            for (words, redirect) in &line.commands {
                let Some(args) = hil_bench_args(words) else { continue };
                let args = with_scratch_configs(&args, &scratch);
                let verdict = if line.parse_only {
                    use clap::Parser;
                    bench::cli::Cli::try_parse_from(std::iter::once("hil-bench".to_string()).chain(args.clone()))
                        .map(|_| None)
                        .map_err(|e| e.to_string())
                } else {
                    bench::cli::check(&args)
                };
                checked += 1;
                match (&verdict, line.refused) {
                    (Ok(config), false) => {
                        // What a later line of the block reads: the configuration `config` prints
                        // (or host-check writes, here with the base knobs).
                        let written = redirect.as_deref().filter(|_| args.first().is_some_and(|c| c == "config"));
                        if let (Some(file), Some(config)) = (written.or_else(|| write_config(&args)), config) {
                            std::fs::write(scratch.join(file), config.to_toml_string()).unwrap();
                        }
                    }
                    (Err(_), true) => {}
                    (Ok(_), true) => {
                        failures.push(format!("{}: `{}`: accepted, but the doc says refused", line.place, line.text))
                    }
                    (Err(e), false) => failures.push(format!("{}: `{}`: {e}", line.place, line.text)),
                }
            }
        }
    }
    let _ = std::fs::remove_dir_all(&scratch);
    eprintln!("checked {checked} hil-bench command lines of the docs");
    assert!(
        failures.is_empty(),
        "{} of {checked} command lines of the docs fail:\n{}",
        failures.len(),
        failures.join("\n")
    );
    // The README and the chapters show dozens; finding few means the extraction broke.
    assert!(checked >= 40, "only {checked} hil-bench command lines found in the docs");
}

#[test]
fn the_shell_splitting_is_the_shells() {
    let (commands, comment) =
        split("git checkout main && hil-bench test plans/a.toml --out 'my dir' > log.txt   # a \"comment\"");
    assert_eq!(commands.len(), 2);
    assert_eq!(commands[1].0, ["hil-bench", "test", "plans/a.toml", "--out", "my dir"]);
    assert_eq!(commands[1].1.as_deref(), Some("log.txt"));
    assert_eq!(comment.trim(), "a \"comment\"");
    let (commands, _) = split(r#"hil-bench run --expect "outcome == \"completed\"" --set 'plant.x0=[0, 0]'"#);
    assert_eq!(commands[0].0[3], "outcome == \"completed\"");
    assert_eq!(commands[0].0[5], "plant.x0=[0, 0]");
    assert_eq!(
        hil_bench_args(&["cargo", "run", "--release", "-p", "bench", "--", "sim"].map(String::from)),
        Some(vec!["sim".to_string()])
    );
    let lines = sh_lines("x.md", "```sh\nhil-bench run \\\n  --lockstep   # refused, or not\n```\n");
    assert_eq!(lines.len(), 1);
    assert!(lines[0].refused);
    assert_eq!(lines[0].commands[0].0, ["hil-bench", "run", "--lockstep"]);
}
