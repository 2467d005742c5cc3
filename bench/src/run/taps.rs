//! hil-bench's taps: its subscribers on the run's channels (room for every sample between two
//! polls), and how they are drained.

use anyhow::Result;
use hil_core::ipc::{self, RunServices};
use hil_core::messages::{BridgeRecord, ForceMsg, LinkRecord, PlantRecord};
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::ZeroCopySend;
use iceoryx2::service::ipc::Service as Ipc;

/// hil-bench's subscribers on the run's channels, and the Rerun recorder they feed.
pub struct Taps {
    pub records: Subscriber<Ipc, PlantRecord, ()>,
    pub forces: Subscriber<Ipc, ForceMsg, ()>,
    pub bridge: Subscriber<Ipc, BridgeRecord, ()>,
    pub link: Subscriber<Ipc, LinkRecord, ()>,
    /// Fed without waiting.
    pub live: Option<recorder::Recorder>,
}

impl Taps {
    pub fn new(services: &RunServices, live: Option<recorder::Recorder>) -> Result<Taps> {
        Ok(Taps {
            records: tap(&services.record, "record")?,
            forces: tap(&services.force, "force")?,
            bridge: tap(&services.bridge_record, "bridge record")?,
            link: tap(&services.link_record, "link record")?,
            live,
        })
    }
}

impl Taps {
    /// Connects every tap to the publishers there are now. Called before START: a subscriber
    /// connects to a publisher only when it looks (at a receive), and the samples of a publisher
    /// that left before that are lost with it; a starved hil-bench whose first look came after a
    /// short lockstep run had ended saw none of the plant's records.
    pub fn connect(&self) -> Result<()> {
        let failed = |what: &str, e: &dyn std::fmt::Debug| anyhow::anyhow!("connecting the {what} tap: {e:?}");
        self.records.update_connections().map_err(|e| failed("record", &e))?;
        self.forces.update_connections().map_err(|e| failed("force", &e))?;
        self.bridge.update_connections().map_err(|e| failed("bridge record", &e))?;
        self.link.update_connections().map_err(|e| failed("link record", &e))?;
        Ok(())
    }
}

/// A subscriber of hil-bench's on `channel`, with room for every sample between two polls.
fn tap<T: std::fmt::Debug + ZeroCopySend + Copy + 'static>(
    channel: &ipc::Channel<T>,
    what: &str,
) -> Result<Subscriber<Ipc, T, ()>> {
    channel
        .subscriber_builder()
        .buffer_size(ipc::TAP_BUFFER)
        .create()
        .map_err(|e| anyhow::anyhow!("creating the {what} tap: {e:?}"))
}

/// Takes every sample waiting on `tap`; an error names the tap.
pub fn drain<T: std::fmt::Debug + ZeroCopySend>(
    tap: &Subscriber<Ipc, T, ()>,
    what: &str,
    take: impl FnMut(&T),
) -> Result<(), String> {
    drain_up_to(tap, what, usize::MAX, take).map(|_| ())
}

/// Takes up to `most` samples waiting on `tap`; returns how many.
pub fn drain_up_to<T: std::fmt::Debug + ZeroCopySend>(
    tap: &Subscriber<Ipc, T, ()>,
    what: &str,
    most: usize,
    mut take: impl FnMut(&T),
) -> Result<usize, String> {
    let mut taken = 0;
    while taken < most {
        match tap.receive() {
            Ok(Some(sample)) => take(&sample),
            Ok(None) => break,
            Err(e) => return Err(format!("receiving from the {what} service failed: {e:?}")),
        }
        taken += 1;
    }
    Ok(taken)
}

#[cfg(test)]
mod tests {
    use super::*;
    use hil_core::ipc::Access;

    /// `n` plant records published and the publisher gone, then what the taps take.
    fn taken_after_the_publisher_left(n: u64, connect_first: bool) -> usize {
        let run_id = format!("taps-test-{}-{connect_first}", std::process::id());
        let node = ipc::node(&format!("bench-{run_id}")).unwrap();
        let services = RunServices::new(&node, &run_id, Access::Create).unwrap();
        let taps = Taps::new(&services, None).unwrap();
        let publisher = services.record.publisher_builder().create().unwrap();
        if connect_first {
            taps.connect().unwrap();
        }
        for seq in 0..n {
            publisher.send_copy(PlantRecord { seq, ..PlantRecord::default() }).unwrap();
        }
        drop(publisher);
        let mut seqs = Vec::new();
        drain(&taps.records, "record", |r| seqs.push(r.seq)).unwrap();
        assert!(seqs.iter().copied().eq(0..seqs.len() as u64), "in order, none skipped: {seqs:?}");
        seqs.len()
    }

    #[test]
    fn records_of_a_plant_that_left_before_hil_bench_looked_are_kept_once_connected() {
        assert_eq!(taken_after_the_publisher_left(100, true), 100);
    }

    #[test]
    fn without_connecting_first_iceoryx2_loses_them_all() {
        // Why Taps::connect is called before START (the CAN lockstep runs of issue 35: "0 of
        // 100 samples" from a plant that had ended normally); if iceoryx2 ever keeps them, this
        // test says so and the guard may go.
        assert_eq!(taken_after_the_publisher_left(100, false), 0);
    }
}
