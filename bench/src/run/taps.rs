//! hil-bench's taps: its subscribers on the run's channels (room for every sample between two
//! polls), and how they are drained.

use anyhow::Result;
use hil_core::ipc::{self, RunServices};
use hil_core::messages::{BridgeRecord, ForceMsg, LinkRecord, PlantRecord};
use iceoryx2::port::subscriber::Subscriber;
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
