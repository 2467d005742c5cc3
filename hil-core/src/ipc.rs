//! The iceoryx2 services of one run, under `hil/<run-id>/...`, each created by hil-bench and
//! opened by the processes with the same fixed limits: no history, newest sample wins.

use crate::messages::{BridgeRecord, Command, ForceMsg, LinkRecord, PlantRecord, StateMsg};
use anyhow::{Context, Result};
use iceoryx2::prelude::*;
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenError;
use iceoryx2::service::port_factory::{event, publish_subscribe};

/// Publish-subscribe service of payload `T`.
pub type Channel<T> = publish_subscribe::PortFactory<ipc::Service, T, ()>;
/// A publisher of payload `T` on one of the run's channels.
pub type Publisher<T> = iceoryx2::port::publisher::Publisher<ipc::Service, T, ()>;
/// Event service (wake-ups for the `block` and `predictive` wait strategies).
pub type Wakeup = event::PortFactory<ipc::Service>;
/// The same, with the ports of service type `S` (`ipc_threadsafe::Service`: ports other threads
/// may use; the services in shared memory are the same).
pub type ChannelOf<S, T> = publish_subscribe::PortFactory<S, T, ()>;
pub type WakeupOf<S> = event::PortFactory<S>;

/// Largest buffer a subscriber may ask for; the loop's own subscribers ask for 1 (newest
/// wins), hil-bench's taps for more so that they see every sample between two polls.
pub const TAP_BUFFER: usize = 4096;

/// Every service of one run.
pub struct RunServices {
    pub state: Channel<StateMsg>,
    pub force: Channel<ForceMsg>,
    pub record: Channel<PlantRecord>,
    /// can-bridge's records (CAN loop only).
    pub bridge_record: Channel<BridgeRecord>,
    /// remote-link's records (a controller on another computer only).
    pub link_record: Channel<LinkRecord>,
    pub command: Channel<Command>,
    pub state_wakeup: Wakeup,
    pub force_wakeup: Wakeup,
}

impl RunServices {
    /// The ports of the loop not open yet, in words; none when its processes are all connected:
    /// `command_subscribers` of them read the commands, the controller reads the state, the plant
    /// (or can-bridge) the force (beside `force_taps` other subscribers), and each channel has its
    /// publisher: the plant's records with `plant`, can-bridge's with `bridge`. iceoryx2 drops
    /// what is sent before a subscriber exists.
    pub fn missing_ports(
        &self,
        command_subscribers: usize,
        force_taps: usize,
        plant: bool,
        bridge: bool,
    ) -> Vec<&'static str> {
        let (state, force) = (self.state.dynamic_config(), self.force.dynamic_config());
        let checks = [
            (state.number_of_subscribers() >= 1, "the controller's state subscriber"),
            (force.number_of_publishers() >= 1, "the controller's force publisher"),
            (state.number_of_publishers() >= 1, "the state publisher (plant or bridge)"),
            (force.number_of_subscribers() > force_taps, "the force subscriber (plant or bridge)"),
            (self.command.dynamic_config().number_of_subscribers() >= command_subscribers, "a command subscriber"),
            (!plant || self.record.dynamic_config().number_of_publishers() >= 1, "the plant's record publisher"),
            (
                !bridge || self.bridge_record.dynamic_config().number_of_publishers() >= 1,
                "the bridge's record publisher",
            ),
        ];
        checks.iter().filter(|(ok, _)| !ok).map(|(_, what)| *what).collect()
    }

    /// The drive emulator's ports not open yet, when it is the run's only process of ours (the
    /// controller on the bus itself): its commands, its records, its counters.
    pub fn missing_drive_ports(&self) -> Vec<&'static str> {
        let checks = [
            (self.command.dynamic_config().number_of_subscribers() >= 1, "the drive emulator's command subscriber"),
            (self.record.dynamic_config().number_of_publishers() >= 1, "the plant's record publisher"),
            (self.bridge_record.dynamic_config().number_of_publishers() >= 1, "the drive's counter publisher"),
        ];
        checks.iter().filter(|(ok, _)| !ok).map(|(_, what)| *what).collect()
    }
}

/// `hil/<run-id>/<part>/<channel>`.
pub fn service_name(run_id: &str, part: &str, channel: &str) -> String {
    format!("hil/{run_id}/{part}/{channel}")
}

/// How a process gets at the services: hil-bench creates them, the processes open them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Access {
    Create,
    Open,
}

impl RunServices {
    pub fn new(node: &Node<ipc::Service>, run_id: &str, access: Access) -> Result<RunServices> {
        Ok(RunServices {
            // Only the loop subscribes to the state: one slot is all it needs.
            state: channel(node, &service_name(run_id, "plant", "state"), access, 1)?,
            force: channel(node, &service_name(run_id, "controller", "force"), access, TAP_BUFFER)?,
            record: channel(node, &service_name(run_id, "plant", "record"), access, TAP_BUFFER)?,
            bridge_record: channel(node, &service_name(run_id, "bridge", "record"), access, TAP_BUFFER)?,
            link_record: channel(node, &service_name(run_id, "link", "record"), access, TAP_BUFFER)?,
            command: channel(node, &service_name(run_id, "bench", "command"), access, 8)?,
            state_wakeup: wakeup(node, &service_name(run_id, "plant", "state-wakeup"), access)?,
            force_wakeup: wakeup(node, &service_name(run_id, "controller", "force-wakeup"), access)?,
        })
    }
}

/// Creates or opens one publish-subscribe service of a run with the run's fixed limits. Opening
/// one whose message type (name, size or alignment) differs from `T` is refused, naming both.
pub fn channel<S: iceoryx2::service::Service, T: std::fmt::Debug + ZeroCopySend + Copy + 'static>(
    node: &Node<S>,
    name: &str,
    access: Access,
    max_buffer: usize,
) -> Result<ChannelOf<S, T>> {
    let service_name: ServiceName = name.try_into().with_context(|| format!("service name {name:?}"))?;
    let builder = node
        .service_builder(&service_name)
        .publish_subscribe::<T>()
        .history_size(0)
        .subscriber_max_buffer_size(max_buffer)
        .enable_safe_overflow(true)
        .max_publishers(2)
        .max_subscribers(4)
        .max_nodes(8);
    match access {
        Access::Create => builder.create().map_err(|e| anyhow::anyhow!("creating service {name}: {e:?}")),
        Access::Open => builder.open().map_err(|e| match e {
            // Another build's message layout: refused by iceoryx2 (type name, size, alignment).
            PublishSubscribeOpenError::IncompatibleTypes => anyhow::anyhow!(
                "opening service {name}: it carries another message type than this process's {} ({} bytes): \
                 the processes of a run come from different builds of pendulum-hil; rebuild them together \
                 (cargo build --release --workspace)",
                // SAFETY: reads the name the message type declares; nothing else.
                unsafe { <T as ZeroCopySend>::type_name() },
                std::mem::size_of::<T>()
            ),
            PublishSubscribeOpenError::InsufficientPermissions => {
                anyhow::anyhow!("opening service {name}: permission denied (it belongs to another user's run)")
            }
            e => anyhow::anyhow!("opening service {name}: {e:?}"),
        }),
    }
}

pub fn wakeup<S: iceoryx2::service::Service>(node: &Node<S>, name: &str, access: Access) -> Result<WakeupOf<S>> {
    let service_name: ServiceName = name.try_into().with_context(|| format!("service name {name:?}"))?;
    let builder = node.service_builder(&service_name).event().max_notifiers(2).max_listeners(4).max_nodes(8);
    match access {
        Access::Create => builder.create().map_err(|e| anyhow::anyhow!("creating event {name}: {e:?}")),
        Access::Open => builder.open().map_err(|e| anyhow::anyhow!("opening event {name}: {e:?}")),
    }
}

/// A node named `name` (quiet unless IOX2_LOG_LEVEL says otherwise) for hil-bench: SIGINT and
/// SIGTERM are caught, so that `Node::wait` reports them and the run stops in order.
pub fn node(name: &str) -> Result<Node<ipc::Service>> {
    node_with(name, SignalHandlingMode::HandleTerminationRequests)
}

/// A node for a process of the run: signals keep their default actions (hil-bench stops the
/// processes with STOP; a SIGTERM sent by hand ends one, and the next run cleans up after it).
pub fn process_node(name: &str) -> Result<Node<ipc::Service>> {
    node_with(name, SignalHandlingMode::Disabled)
}

fn node_with(name: &str, signals: SignalHandlingMode) -> Result<Node<ipc::Service>> {
    node_of::<ipc::Service>(name, signals)
}

/// A node of service type `S` (`ipc_threadsafe::Service` for ports shared between threads).
pub fn node_of<S: iceoryx2::service::Service>(name: &str, signals: SignalHandlingMode) -> Result<Node<S>> {
    // iceoryx2 warns that it runs on its default configuration; only errors matter here.
    set_log_level_from_env_or(LogLevel::Error);
    let node_name: NodeName = name.try_into().with_context(|| format!("node name {name:?}"))?;
    let node = NodeBuilder::new()
        .name(&node_name)
        .config(&user_config()?)
        .signal_handling_mode(signals)
        .create::<S>()
        .map_err(|e| anyhow::anyhow!("creating iceoryx2 node {name}: {e:?}"))?;
    restrict_shared_files();
    Ok(node)
}

/// This user's iceoryx2 namespace: its own root folder and shared-memory prefix, so that two
/// users' benches on one host neither meet nor block each other. iceoryx2 makes every file in
/// it readable and writable by the owner only.
fn user_config() -> Result<iceoryx2::config::Config> {
    let (root, prefix) = namespace();
    let mut config = iceoryx2::config::Config::global_config().clone();
    config
        .global
        .set_root_path(&Path::new(root.as_bytes()).map_err(|e| anyhow::anyhow!("iceoryx2 root {root}: {e:?}"))?);
    config.global.prefix = FileName::new(prefix.as_bytes()).map_err(|e| anyhow::anyhow!("iceoryx2 prefix: {e:?}"))?;
    Ok(config)
}

/// Writes this user's iceoryx2 configuration (every setting, its root folder and prefix among
/// them) as TOML to `path`: a program built against stock iceoryx2 that loads it
/// (`Config::from_file`, Python's `iceoryx2.config.from_file`) opens the run's services.
pub fn write_iceoryx2_config(path: &std::path::Path) -> Result<()> {
    let text = toml::to_string(&user_config()?).context("the iceoryx2 configuration as TOML")?;
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))
}

/// This user's iceoryx2 root folder and shared-memory prefix.
pub fn namespace() -> (String, String) {
    // SAFETY: getuid cannot fail.
    let uid = unsafe { libc::getuid() };
    (format!("/tmp/iceoryx2-uid{uid}/"), prefix(uid))
}

fn prefix(uid: u32) -> String {
    format!("iox2u{uid}_")
}

/// iceoryx2 creates its node-id counter (`<prefix>…global_mgmt` in /dev/shm) writable by
/// everyone and its folders listable by the group; in this user's namespace neither need be.
fn restrict_shared_files() {
    use std::os::unix::fs::PermissionsExt;
    // SAFETY: getuid cannot fail.
    let uid = unsafe { libc::getuid() };
    let _ = std::fs::set_permissions(format!("/tmp/iceoryx2-uid{uid}"), std::fs::Permissions::from_mode(0o700));
    let prefix = prefix(uid);
    let Ok(entries) = std::fs::read_dir("/dev/shm") else { return };
    for entry in entries.flatten() {
        let name = entry.file_name();
        let name = name.to_string_lossy();
        if name.starts_with(&prefix) && name.ends_with(".global_mgmt") {
            let _ = std::fs::set_permissions(entry.path(), std::fs::Permissions::from_mode(0o600));
        }
    }
}

/// Commands from hil-bench, polled without waiting.
pub struct Commands {
    subscriber: iceoryx2::port::subscriber::Subscriber<ipc::Service, Command, ()>,
}

impl Commands {
    pub fn new(services: &RunServices) -> Result<Commands> {
        let subscriber = services
            .command
            .subscriber_builder()
            .buffer_size(8)
            .create()
            .map_err(|e| anyhow::anyhow!("creating command subscriber: {e:?}"))?;
        Ok(Commands { subscriber })
    }

    /// The next command, if one is waiting.
    pub fn poll(&self) -> Result<Option<Command>> {
        Ok(self.subscriber.receive().map_err(|e| anyhow::anyhow!("receiving a command: {e:?}"))?.map(|s| *s))
    }

    /// Waits for START (Some(start_ns)) or STOP (None); gone if hil-bench is.
    pub fn wait_for_start(&self) -> Result<Option<u64>> {
        self.wait_for_start_rehearsing(|| Ok(()))
    }

    /// As [`Commands::wait_for_start`], calling `meanwhile` between polls (every 200 µs).
    pub fn wait_for_start_while(&self, mut meanwhile: impl FnMut() -> Result<()>) -> Result<Option<u64>> {
        loop {
            match self.poll()? {
                Some(c) if c.kind == Command::START => return Ok(Some(c.start_ns)),
                Some(c) if c.kind == Command::STOP => return Ok(None),
                _ => {}
            }
            if parent_is_gone() {
                anyhow::bail!("hil-bench went away before the start");
            }
            meanwhile()?;
            std::thread::sleep(std::time::Duration::from_micros(200));
        }
    }

    /// After a loop's last sample: waits for STOP (true), or until hil-bench is gone (false), so
    /// that what the process published outlives it until hil-bench has taken it (iceoryx2 drops
    /// the samples of a publisher that left before a subscriber connected to it).
    pub fn wait_for_stop(&self) -> Result<bool> {
        loop {
            while let Some(c) = self.poll()? {
                if c.kind == Command::STOP {
                    return Ok(true);
                }
            }
            if parent_is_gone() {
                return Ok(false);
            }
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
    }

    /// As [`Commands::wait_for_start`], calling `rehearse` at each REHEARSE that comes first.
    pub fn wait_for_start_rehearsing(&self, mut rehearse: impl FnMut() -> Result<()>) -> Result<Option<u64>> {
        loop {
            match self.poll()? {
                Some(c) if c.kind == Command::START => return Ok(Some(c.start_ns)),
                Some(c) if c.kind == Command::STOP => return Ok(None),
                Some(c) if c.kind == Command::REHEARSE => rehearse()?,
                _ => {}
            }
            if parent_is_gone() {
                anyhow::bail!("hil-bench went away before the start");
            }
            std::thread::sleep(std::time::Duration::from_micros(200));
        }
    }
}

/// True when the process that spawned us has exited (we were re-parented).
pub fn parent_is_gone() -> bool {
    static PARENT: std::sync::OnceLock<i32> = std::sync::OnceLock::new();
    // SAFETY: getppid cannot fail.
    let now = unsafe { libc::getppid() };
    *PARENT.get_or_init(|| now) != now
}
