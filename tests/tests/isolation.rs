//! A run's shared memory belongs to its user: every file of it (in /dev/shm and in the user's
//! iceoryx2 folder) is readable and writable by the owner only, another user can neither read
//! nor write any of them, and another user's bench runs beside ours in a namespace of its own.

use hil_tests::{bin, namespace_files, scratch};
use std::os::unix::fs::PermissionsExt;
use std::process::{Command, Stdio};

/// Runs `script` with `sh -c` as the user `nobody`; its output.
fn as_nobody(script: &str, args: &[&str]) -> std::process::Output {
    Command::new("setpriv")
        .args(["--reuid=65534", "--regid=65534", "--clear-groups", "--", "sh", "-c", script, "sh"])
        .args(args)
        .output()
        .expect("setpriv (util-linux) runs")
}

#[test]
fn a_runs_shared_memory_is_its_users_alone_and_another_user_runs_beside_it() {
    let dir = scratch("isolation");
    let mut ours = Command::new(bin("hil-bench"))
        .args(["run", "--duration", "4", "--x0", "0,0,0.2,0", "--report", dir.join("ours.json").to_str().unwrap()])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(1500));
    let resources = namespace_files();
    assert!(
        resources.iter().any(|p| p.to_string_lossy().ends_with(".data")),
        "no shared memory of the run found: {resources:?}"
    );
    // Every file is the owner's alone; folders below the namespace's root (mode 0700) cannot be
    // reached by anyone else whatever their own mode.
    let root = &resources.iter().find(|p| p.starts_with("/tmp") && p.components().count() == 3).unwrap().clone();
    for path in resources.iter().filter(|p| p.is_file() || *p == root) {
        let mode = std::fs::metadata(path).map(|m| m.permissions().mode() & 0o777).unwrap_or(0);
        assert_eq!(mode & 0o077, 0, "{} is open to others: mode {mode:o}", path.display());
    }

    // SAFETY: geteuid cannot fail.
    if unsafe { libc::geteuid() } != 0 {
        eprintln!("not root: the second user's part (setpriv to nobody) is skipped");
    } else {
        let paths: Vec<&str> = resources.iter().map(|p| p.to_str().unwrap()).collect();
        // Try to read and to append to every file, and to list every folder.
        let probe = r#"for f in "$@"; do
            if [ -d "$f" ]; then ls "$f" >/dev/null 2>&1 && echo "LISTED $f";
            else cat "$f" >/dev/null 2>&1 && echo "READ $f"; (: >> "$f") 2>/dev/null && echo "WROTE $f"; fi
        done; true"#;
        let out = as_nobody(probe, &paths);
        let leaks = String::from_utf8_lossy(&out.stdout);
        assert!(
            out.status.success() && leaks.trim().is_empty(),
            "another user reached our run's memory ({}):\n{leaks}{}",
            out.status,
            String::from_utf8_lossy(&out.stderr)
        );

        // Another user's bench on the same host, at the same time, in its own namespace.
        let theirs_dir = std::env::temp_dir().join(format!("hil-isolation-nobody-{}", std::process::id()));
        std::fs::create_dir_all(&theirs_dir).unwrap();
        std::fs::set_permissions(&theirs_dir, std::fs::Permissions::from_mode(0o777)).unwrap();
        let report = theirs_dir.join("theirs.json");
        let hil_bench = bin("hil-bench");
        let out = as_nobody(
            r#""$1" run --duration 1 --x0 0,0,0.2,0 --report "$2""#,
            &[hil_bench.to_str().unwrap(), report.to_str().unwrap()],
        );
        eprintln!("nobody's run: {}\n{}", out.status, String::from_utf8_lossy(&out.stderr));
        assert!(out.status.success(), "another user's bench could not run beside ours");
        let theirs: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
        assert_eq!(theirs["outcome"], "completed");
        let _ = std::fs::remove_dir_all(&theirs_dir);
    }
    let status = ours.wait().unwrap();
    let mut stderr = String::new();
    std::io::Read::read_to_string(ours.stderr.as_mut().unwrap(), &mut stderr).unwrap();
    assert!(status.success(), "our run: {stderr}");
}
