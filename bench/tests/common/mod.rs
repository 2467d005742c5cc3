//! What bench's integration tests share: the built binary, run with its command, status and
//! output printed (shown when a test fails).

use std::process::{Command, Output};

pub fn hil_bench(args: &[&str]) -> Output {
    let out = Command::new(env!("CARGO_BIN_EXE_hil-bench")).args(args).output().expect("hil-bench runs");
    eprintln!(
        "$ hil-bench {}\nstatus: {}\nstdout:\n{}\nstderr:\n{}",
        args.join(" "),
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}
