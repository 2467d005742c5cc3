//! The Zenoh session of either side: a peer with one explicit endpoint (the bench listens on
//! it, the target connects to it), multicast scouting off, and the publishers of the link.

use anyhow::{Context, Result};
use zenoh::Wait;
use zenoh::bytes::Encoding;
use zenoh::pubsub::Publisher;
use zenoh::qos::{CongestionControl, Priority};

/// Which end of the link this session is.
#[derive(Clone, Copy, Debug)]
pub enum End<'a> {
    /// The bench: listen on this endpoint only.
    Listen(&'a str),
    /// The target: connect to this endpoint, listen on none.
    Connect(&'a str),
}

/// The files of a `tls/` endpoint (Zenoh's TLS transport, in a build with the `tls` feature).
#[derive(Clone, Copy, Debug, Default)]
pub struct Tls<'a> {
    /// The bench: the PEM certificate it presents ("" on the target).
    pub certificate: &'a str,
    /// The bench: that certificate's PEM private key ("" on the target).
    pub private_key: &'a str,
    /// The target: the PEM certificate of the authority that signed the bench's ("": the
    /// public authorities' roots, Mozilla's, as Zenoh has them).
    pub root_ca: &'a str,
}

/// Whether this build speaks Zenoh's TLS transport (`cargo build -p remote-link --features tls`).
pub const TLS_BUILT: bool = cfg!(feature = "tls");

/// Why `end` with `tls` cannot open here: a tls/ endpoint in a build without TLS, a missing
/// file, or TLS files given for an endpoint that would not use them.
pub fn tls_problem(end: End, tls: &Tls) -> Option<String> {
    let endpoint = match end {
        End::Listen(endpoint) | End::Connect(endpoint) => endpoint,
    };
    let files = [
        ("remote.tls_certificate", tls.certificate),
        ("remote.tls_private_key", tls.private_key),
        ("--tls-root-ca", tls.root_ca),
    ];
    if !endpoint.starts_with("tls/") {
        return files.iter().find(|(_, path)| !path.is_empty()).map(|(name, _)| {
            format!("{name} is set but {endpoint} is not a tls/ endpoint: the link would not be encrypted")
        });
    }
    if !TLS_BUILT {
        return Some(format!(
            "{endpoint}: this remote-link is built without Zenoh's TLS transport \
             (cargo build --release -p remote-link --features tls)"
        ));
    }
    if matches!(end, End::Listen(_)) && (tls.certificate.is_empty() || tls.private_key.is_empty()) {
        return Some(format!(
            "{endpoint}: a bench listening on TLS needs remote.tls_certificate and remote.tls_private_key (PEM files)"
        ));
    }
    files
        .iter()
        .filter(|(_, path)| !path.is_empty())
        .find_map(|(name, path)| std::fs::File::open(path).err().map(|e| format!("{name} {path:?}: {e}")))
}

/// Zenoh's runtime for the link, unless ZENOH_RUNTIME says otherwise: one thread reads the
/// network and runs every task (by default two read it and four other pools take turns: each
/// sample then costs a wake-up or two more, measured at 1 kHz in docs/remote.md). Zenoh reads
/// the variable when it starts its first task, so this is set before any session is opened.
pub const RUNTIME: &str =
    "(rx: (worker_threads: 1), tx: (handover: rx), net: (handover: rx), acc: (handover: rx), app: (handover: rx))";

/// Sets ZENOH_RUNTIME to [`RUNTIME`] when it is unset; call it first thing in `main`, while the
/// process has one thread (the environment is not safe to change beside other threads).
pub fn set_runtime_default() {
    if std::env::var_os("ZENOH_RUNTIME").is_none() {
        // SAFETY: called at the start of main, before any other thread exists.
        unsafe { std::env::set_var("ZENOH_RUNTIME", RUNTIME) };
    }
}

/// A peer session on `end`'s endpoint alone (`tls`: its files, for a tls/ endpoint).
pub fn open(end: End, tls: &Tls) -> Result<zenoh::Session> {
    if let Some(problem) = tls_problem(end, tls) {
        anyhow::bail!("{problem}");
    }
    let mut config = zenoh::Config::default();
    let (listen, connect) = match end {
        End::Listen(endpoint) => (format!("[{endpoint:?}]"), "[]".to_string()),
        End::Connect(endpoint) => ("[]".to_string(), format!("[{endpoint:?}]")),
    };
    let mut settings = vec![
        ("mode", "\"peer\"".to_string()),
        ("listen/endpoints", listen),
        ("connect/endpoints", connect),
        // A listener that cannot bind is an error now, not a silent retry.
        ("listen/exit_on_failure", "true".to_string()),
        // Found by its endpoint only: nothing is announced on, or taken from, the LAN.
        ("scouting/multicast/enabled", "false".to_string()),
        ("scouting/gossip/enabled", "false".to_string()),
        // Each put written to the socket by the thread that puts it, not handed to Zenoh's TX
        // task (a wake-up less each way: the network hop 110 -> 91 µs p50 at 1 kHz here, see
        // docs/remote.md); it needs QoS off, and both ends alike (the Python package's too).
        ("transport/unicast/lowlatency", "true".to_string()),
        ("transport/unicast/qos/enabled", "false".to_string()),
    ];
    for (key, path) in [
        ("transport/link/tls/listen_certificate", tls.certificate),
        ("transport/link/tls/listen_private_key", tls.private_key),
        ("transport/link/tls/root_ca_certificate", tls.root_ca),
    ] {
        if !path.is_empty() {
            settings.push((key, format!("{path:?}")));
        }
    }
    for (key, value) in &settings {
        config.insert_json5(key, value).map_err(|e| anyhow::anyhow!("zenoh configuration {key} = {value}: {e}"))?;
    }
    let described = match end {
        End::Listen(endpoint) => format!("listening on {endpoint}"),
        End::Connect(endpoint) => format!("connecting to {endpoint}"),
    };
    zenoh::open(config).wait().map_err(|e| anyhow::anyhow!("opening the Zenoh session ({described}): {e}"))
}

/// The encoding of a key's samples: raw bytes, the type name as the schema.
pub fn encoding(type_name: &str) -> Encoding {
    Encoding::APPLICATION_OCTET_STREAM.with_schema(type_name.to_string())
}

/// A publisher of the loop: declared up front, not batched (express), dropping rather than
/// queueing when the network is congested (the newest sample matters), at real-time priority.
pub fn loop_publisher(session: &zenoh::Session, key: &str, type_name: &str) -> Result<Publisher<'static>> {
    session
        .declare_publisher(key.to_string())
        .encoding(encoding(type_name))
        .congestion_control(CongestionControl::Drop)
        .priority(Priority::RealTime)
        .express(true)
        .wait()
        .map_err(|e| anyhow::anyhow!("declaring the publisher on {key}: {e}"))
        .context("the link's publishers")
}

/// The run's Zenoh keys: `hil/<run-id>/<part>/<channel>`, as its iceoryx2 services are named.
pub fn key(run_id: &str, part: &str, channel: &str) -> String {
    format!("hil/{run_id}/{part}/{channel}")
}

/// The key a target asks to join on (one bench per endpoint: the endpoint says which).
pub const JOIN_KEY: &str = "hil/join";

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tls_files_are_refused_where_they_would_not_encrypt_and_tls_where_it_is_not_built() {
        let ca = Tls { root_ca: "/etc/hostname", ..Tls::default() };
        let plain = tls_problem(End::Connect("tcp/10.0.0.1:7447"), &ca).unwrap();
        assert!(plain.contains("--tls-root-ca") && plain.contains("not a tls/ endpoint"), "{plain}");
        assert_eq!(tls_problem(End::Listen("tcp/10.0.0.1:7447"), &Tls::default()), None);
        let tls = tls_problem(End::Listen("tls/10.0.0.1:7447"), &Tls::default());
        if TLS_BUILT {
            assert!(tls.unwrap().contains("remote.tls_certificate"));
            let missing = Tls { root_ca: "/nonexistent/ca.pem", ..Tls::default() };
            assert!(tls_problem(End::Connect("tls/10.0.0.1:7447"), &missing).unwrap().contains("/nonexistent/ca.pem"));
            assert_eq!(tls_problem(End::Connect("tls/10.0.0.1:7447"), &ca), None);
        } else {
            assert!(tls.unwrap().contains("--features tls"));
        }
    }
}
