//! Two hosts on one machine for the remote tests: a bench's and a target's network namespace
//! joined by a veth pair (10.77.0.1 and 10.77.0.2), the target's programs in a private mount
//! namespace with their own /dev/shm and iceoryx2 folder, so that no shared memory crosses and
//! only the network joins them. Needs root (as on the project's machines and in CI).

use std::process::Command;

/// Whether this test must be skipped here: the remote tests need root (network namespaces, a
/// veth pair, mounts in a private mount namespace) and iproute2's `ip`. When skipped, says so by
/// the test's name and how to run it, on stderr (`cargo test -- --nocapture` shows it).
pub fn skip_without_root() -> bool {
    // SAFETY: geteuid cannot fail.
    let root = unsafe { libc::geteuid() } == 0;
    let ip = Command::new("ip").arg("-V").output().is_ok_and(|o| o.status.success());
    if root && ip {
        return false;
    }
    let test = std::thread::current().name().unwrap_or("a remote test").to_string();
    let why = if root { "iproute2's ip is not installed" } else { "not root" };
    eprintln!(
        "SKIPPED {test}: {why}; it needs root and ip(8) for two network namespaces and a veth pair \
         (as root: cargo test -p hil-tests --test remote; docs/development.md)"
    );
    true
}

/// The bench's address on the pair.
pub const BENCH_IP: &str = "10.77.0.1";

/// A bench namespace and a target namespace, removed (with their veth pair) when dropped.
pub struct Hosts {
    pub bench: String,
    pub target: String,
}

fn ip(args: &[&str]) {
    let out = Command::new("ip").args(args).output().expect("ip (iproute2) runs");
    assert!(
        out.status.success(),
        "$ ip {}\nstatus: {}\n{}(the remote tests need root and iproute2: two network namespaces and a veth pair)",
        args.join(" "),
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
}

impl Hosts {
    /// Two fresh namespaces for the test `tag` (a few letters: interface names have 15 at most).
    pub fn new(tag: &str) -> Hosts {
        let id = format!("{tag}{}", std::process::id() % 100_000);
        let hosts = Hosts { bench: format!("hilb-{id}"), target: format!("hilt-{id}") };
        let (vb, vt) = (format!("vb{id}"), format!("vt{id}"));
        // Leftovers of an earlier run of the same pid and tag are replaced.
        for ns in [&hosts.bench, &hosts.target] {
            let _ = Command::new("ip").args(["netns", "del", ns]).output();
        }
        ip(&["netns", "add", &hosts.bench]);
        ip(&["netns", "add", &hosts.target]);
        ip(&["link", "add", &vb, "type", "veth", "peer", "name", &vt]);
        ip(&["link", "set", &vb, "netns", &hosts.bench]);
        ip(&["link", "set", &vt, "netns", &hosts.target]);
        ip(&["-n", &hosts.bench, "addr", "add", &format!("{BENCH_IP}/30"), "dev", &vb]);
        ip(&["-n", &hosts.target, "addr", "add", "10.77.0.2/30", "dev", &vt]);
        for (ns, dev) in [(&hosts.bench, &vb), (&hosts.target, &vt)] {
            ip(&["-n", ns, "link", "set", dev, "up"]);
            ip(&["-n", ns, "link", "set", "lo", "up"]);
        }
        hosts
    }

    /// `program args` on the bench's host.
    pub fn on_bench(&self, program: &std::path::Path, args: &[&str]) -> Command {
        let mut c = Command::new("ip");
        c.args(["netns", "exec", &self.bench]).arg(program).args(args);
        c
    }

    /// `program args` on the target's host: its own network, /dev/shm and iceoryx2 folder.
    pub fn on_target(&self, program: &std::path::Path, args: &[&str]) -> Command {
        let (root, _) = hil_core::ipc::namespace();
        let _ = std::fs::create_dir_all(&root);
        let mut c = Command::new("ip");
        c.args(["netns", "exec", &self.target, "unshare", "--mount", "--propagation", "private", "sh", "-c"])
            .arg(format!("mount -t tmpfs hil-shm /dev/shm && mount -t tmpfs hil-iox2 {root} && exec \"$0\" \"$@\""))
            .arg(program)
            .args(args);
        c
    }

    /// The bench's endpoint on port `port`.
    pub fn endpoint(&self, port: u16) -> String {
        self.endpoint_over("tcp", port)
    }

    /// The bench's endpoint over `protocol` (tcp or udp).
    pub fn endpoint_over(&self, protocol: &str, port: u16) -> String {
        format!("{protocol}/{BENCH_IP}:{port}")
    }
}

impl Drop for Hosts {
    fn drop(&mut self) {
        for ns in [&self.bench, &self.target] {
            let _ = Command::new("ip").args(["netns", "del", ns]).output();
        }
    }
}
