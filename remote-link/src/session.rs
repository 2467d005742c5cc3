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

/// A peer session on `end`'s endpoint alone.
pub fn open(end: End) -> Result<zenoh::Session> {
    let mut config = zenoh::Config::default();
    let (listen, connect) = match end {
        End::Listen(endpoint) => (format!("[{endpoint:?}]"), "[]".to_string()),
        End::Connect(endpoint) => ("[]".to_string(), format!("[{endpoint:?}]")),
    };
    let settings = [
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
