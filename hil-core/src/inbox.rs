//! Receiving one kind of message with a wait strategy: block on an iceoryx2 event, spin, or
//! sleep until shortly before the message is due and then spin (falling back to blocking).

use crate::config::{RunConfig, WaitStrategy};
use crate::rt::{now_ns, sleep_until_ns};
use anyhow::Result;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2::service::Service;

/// Longest single block, so a waiting process still looks at its commands, ns.
const MAX_BLOCK_NS: u64 = 10_000_000;

/// A message that names its sample: of two buffered, the later sample's wins, and of two for one
/// sample, the first (a controller's second answer to a seq never replaces its first).
pub trait Sequenced {
    fn seq(&self) -> u64;
}

impl Sequenced for crate::messages::StateMsg {
    fn seq(&self) -> u64 {
        self.seq
    }
}

impl Sequenced for crate::messages::ForceMsg {
    fn seq(&self) -> u64 {
        self.seq
    }
}

/// Answers buffered by a force inbox between two looks: enough that a second answer to a seq
/// cannot push out the first before the reader sees it (iceoryx2 drops the oldest of a full
/// buffer), whatever the timing.
pub const FORCE_INBOX_BUFFER: usize = 16;

/// A subscriber (by default a buffer of one: the newest message wins) and the event that
/// announces it. Its ports are `S`'s: `ipc::Service` in a loop's thread,
/// `ipc_threadsafe::Service` where another thread (remote-link's Zenoh callbacks) sends or
/// receives.
pub struct Inbox<T: std::fmt::Debug + ZeroCopySend + Copy + 'static, S: Service = ipc::Service> {
    subscriber: Subscriber<S, T, ()>,
    listener: Listener<S>,
    strategy: WaitStrategy,
    margin_ns: u64,
    spin_ns: u64,
}

impl<T: std::fmt::Debug + ZeroCopySend + Copy + Sequenced + 'static, S: Service> Inbox<T, S> {
    pub fn new(
        channel: &crate::ipc::ChannelOf<S, T>,
        wakeup: &crate::ipc::WakeupOf<S>,
        run: &RunConfig,
    ) -> Result<Inbox<T, S>> {
        Inbox::with_buffer(channel, wakeup, run, 1)
    }

    /// As [`Inbox::new`], buffering up to `buffer` messages between two looks (at most the
    /// channel's limit: the force channel's is ipc::TAP_BUFFER).
    pub fn with_buffer(
        channel: &crate::ipc::ChannelOf<S, T>,
        wakeup: &crate::ipc::WakeupOf<S>,
        run: &RunConfig,
        buffer: usize,
    ) -> Result<Inbox<T, S>> {
        Ok(Inbox {
            subscriber: channel
                .subscriber_builder()
                .buffer_size(buffer)
                .create()
                .map_err(|e| anyhow::anyhow!("creating subscriber: {e:?}"))?,
            listener: wakeup.listener_builder().create().map_err(|e| anyhow::anyhow!("creating listener: {e:?}"))?,
            strategy: run.wait,
            margin_ns: (run.predictive_margin_us * 1e3) as u64,
            spin_ns: (run.predictive_spin_us * 1e3) as u64,
        })
    }

    /// The newest message that `accept`s, waiting until `deadline_ns`; `due_ns` is when it is
    /// expected (the predictive strategy sleeps until `due_ns - margin`). None at the deadline.
    pub fn wait(&self, due_ns: Option<u64>, deadline_ns: u64, accept: impl Fn(&T) -> bool) -> Result<Option<T>> {
        if let (WaitStrategy::Predictive, Some(due)) = (self.strategy, due_ns) {
            let wake = due.saturating_sub(self.margin_ns).min(deadline_ns);
            if now_ns() < wake {
                sleep_until_ns(wake);
            }
        }
        let spin_until = match self.strategy {
            WaitStrategy::Spin => deadline_ns,
            WaitStrategy::Predictive => now_ns() + self.spin_ns,
            WaitStrategy::Block => 0,
        };
        loop {
            if let Some(found) = self.newest(&accept)? {
                return Ok(Some(found));
            }
            let now = now_ns();
            if now >= deadline_ns {
                return Ok(None);
            }
            if now < spin_until {
                std::hint::spin_loop();
                continue;
            }
            match self.listener.timed_wait(|_| {}, block_timeout(deadline_ns - now)) {
                // A stopped and continued process (SIGSTOP, SIGCONT) wakes with EINTR: look again.
                Ok(_) | Err(iceoryx2::port::listener::ListenerWaitError::InterruptSignal) => {}
                Err(e) => anyhow::bail!("waiting for an event: {e:?}"),
            }
        }
    }

    /// Connects to every publisher there is now (iceoryx2 does it on the first receive otherwise:
    /// the first sample then pays for mapping their memory). Once every process is connected,
    /// before sample 0.
    pub fn connect(&self) -> Result<()> {
        self.subscriber.update_connections().map_err(|e| anyhow::anyhow!("connecting the subscriber: {e:?}"))
    }

    /// The newest buffered message that `accept`s, without waiting: the one of the latest
    /// sample, the first that came for it ([`Sequenced`]).
    pub fn newest(&self, accept: &impl Fn(&T) -> bool) -> Result<Option<T>> {
        let mut found: Option<T> = None;
        while let Some(sample) = self.subscriber.receive().map_err(|e| anyhow::anyhow!("receiving: {e:?}"))? {
            if accept(&sample) && found.is_none_or(|f| sample.seq() > f.seq()) {
                found = Some(*sample);
            }
        }
        Ok(found)
    }
}

/// How long a listener may block for `remaining_ns`: at most [`MAX_BLOCK_NS`], in whole
/// microseconds rounded up, at least one. iceoryx2 (0.10) hands the timeout to the socket as a
/// timeval of whole microseconds, truncated, and SO_RCVTIMEO = 0 means no timeout: a wait of less
/// than 1 µs left blocked until the next event, forever when none came (a plant waiting for a
/// silent controller never saw SAFE or STOP).
fn block_timeout(remaining_ns: u64) -> core::time::Duration {
    core::time::Duration::from_micros(remaining_ns.min(MAX_BLOCK_NS).div_ceil(1000).max(1))
}

type Loan<T, S> = iceoryx2::sample_mut_uninit::SampleMutUninit<S, core::mem::MaybeUninit<T>, ()>;

/// A publisher and the event that wakes blocked receivers. A sample can be loaned ahead
/// ([`Outbox::prepare`], while the process is idle) so that sending costs only the write.
pub struct Outbox<T: std::fmt::Debug + ZeroCopySend + Copy + 'static, S: Service = ipc::Service> {
    publisher: Publisher<S, T, ()>,
    notifier: Notifier<S>,
    loaned: Option<Loan<T, S>>,
}

impl Inbox<crate::messages::ForceMsg> {
    /// The controller's answers, as the plant and can-bridge take them: buffered (up to
    /// [`FORCE_INBOX_BUFFER`]), so that a second answer to a seq never replaces the first
    /// (docs/protocol.md, answers).
    pub fn for_answers(services: &crate::ipc::RunServices, run: &RunConfig) -> Result<Self> {
        Inbox::with_buffer(&services.force, &services.force_wakeup, run, FORCE_INBOX_BUFFER)
    }
}

impl<T: std::fmt::Debug + ZeroCopySend + Copy + 'static, S: Service> Outbox<T, S> {
    pub fn new(channel: &crate::ipc::ChannelOf<S, T>, wakeup: &crate::ipc::WakeupOf<S>) -> Result<Outbox<T, S>> {
        Ok(Outbox {
            publisher: channel
                .publisher_builder()
                .create()
                .map_err(|e| anyhow::anyhow!("creating publisher: {e:?}"))?,
            notifier: wakeup.notifier_builder().create().map_err(|e| anyhow::anyhow!("creating notifier: {e:?}"))?,
            loaned: None,
        })
    }

    /// Connects to every subscriber and listener there is now (iceoryx2 does it on the first send
    /// otherwise: the first answer then pays for mapping their memory). Once every process is
    /// connected, before sample 0.
    pub fn connect(&self) -> Result<()> {
        self.publisher.update_connections().map_err(|e| anyhow::anyhow!("connecting the publisher: {e:?}"))?;
        self.notifier.update_connections().map_err(|e| anyhow::anyhow!("connecting the notifier: {e:?}"))
    }

    /// Loans the next sample now, off the time-critical path.
    pub fn prepare(&mut self) -> Result<()> {
        if self.loaned.is_none() {
            self.loaned = Some(self.publisher.loan_uninit().map_err(|e| anyhow::anyhow!("loaning a sample: {e:?}"))?);
        }
        Ok(())
    }

    /// Sends `make()` (called just before the send, so it can stamp the time) in the prepared
    /// sample (or a fresh loan) and wakes receivers.
    pub fn send(&mut self, make: impl FnOnce() -> T) -> Result<()> {
        self.prepare()?;
        let sample = self.loaned.take().expect("prepared above");
        sample.write_payload(make()).send().map_err(|e| anyhow::anyhow!("sending: {e:?}"))?;
        self.notifier.notify().map_err(|e| anyhow::anyhow!("notifying: {e:?}"))?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_block_is_never_shorter_than_a_microsecond_nor_longer_than_the_cap() {
        use super::{MAX_BLOCK_NS, block_timeout};
        assert_eq!(block_timeout(1).as_micros(), 1, "1 ns left: 1 µs, not the socket's forever");
        assert_eq!(block_timeout(999).as_micros(), 1);
        assert_eq!(block_timeout(1001).as_micros(), 2);
        assert_eq!(block_timeout(u64::MAX).as_nanos(), u128::from(MAX_BLOCK_NS));
        assert!(block_timeout(5).subsec_micros() >= 1, "what the timeval gets");
    }
}
