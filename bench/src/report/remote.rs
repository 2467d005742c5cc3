//! A controller on another computer: what the bench's remote-link counted, and the check that
//! its network figure stays within its round trip (two clocks are never subtracted from each
//! other: the round trip is the bench's, the target's turn a duration on its own clock).

use hil_core::messages::LinkRecord;
use serde::Serialize;

/// The remote link's figures in a report.
#[derive(Serialize, Debug, Clone, PartialEq, Default)]
pub struct RemoteSummary {
    /// The endpoint the bench listened on.
    pub endpoint: String,
    /// A target joined.
    pub joined: bool,
    /// The target left before the run's end (its liveliness token went: exited, or the
    /// network failed).
    pub target_left: bool,
    /// States the link put on the network.
    pub states_put: u64,
    /// Forces it took off the network.
    pub forces_taken: u64,
    /// Forces that answered no state the link remembered (late beyond 64 samples, or unknown).
    pub forces_unmatched: u64,
    /// Samples of another type or length, refused.
    pub refused: u64,
    /// Joins refused, whatever the cause: the sum of the three below.
    pub joins_refused: u64,
    /// Joins refused for a wrong token.
    pub wrong_tokens: u64,
    /// Joins with the right token refused because a target had already joined.
    pub joins_already_joined: u64,
    /// Joins with the right token refused because another target was joining.
    pub joins_another_joining: u64,
    /// States the link withheld (`drop:link`) and held back (`delay:link`).
    pub dropped_by_fault: u64,
    pub delayed_by_fault: u64,
    /// Answers whose round trip was timed (the three remote hops' count).
    pub answers_timed: u64,
    /// Answers whose target's turn was not shorter than their round trip (then `network` is not
    /// positive): 0 unless a clock misbehaves.
    pub network_not_positive: u64,
}

/// What the link's records said so far.
#[derive(Default)]
pub struct RemoteStats {
    pub summary: RemoteSummary,
    /// The link's exit record has come.
    pub exited: bool,
}

impl RemoteStats {
    pub fn new(endpoint: &str) -> RemoteStats {
        RemoteStats { summary: RemoteSummary { endpoint: endpoint.into(), ..RemoteSummary::default() }, exited: false }
    }

    /// One record; `network_ok`: for an answer, whether its network time was positive.
    pub fn link(&mut self, l: &LinkRecord, network_ok: Option<bool>) {
        let s = &mut self.summary;
        match l.kind {
            LinkRecord::EVENT_JOINED => s.joined = true,
            LinkRecord::EVENT_TARGET_LEFT => s.target_left = true,
            LinkRecord::EVENT_EXIT => self.exited = true,
            _ => {}
        }
        if let Some(ok) = network_ok {
            s.answers_timed += 1;
            s.network_not_positive += u64::from(!ok);
        }
        s.states_put = s.states_put.max(l.states_put);
        s.forces_taken = s.forces_taken.max(l.forces_taken);
        s.forces_unmatched = s.forces_unmatched.max(l.forces_unmatched);
        s.refused = s.refused.max(l.refused);
        s.wrong_tokens = s.wrong_tokens.max(l.wrong_tokens);
        s.joins_already_joined = s.joins_already_joined.max(l.joins_already_joined);
        s.joins_another_joining = s.joins_another_joining.max(l.joins_another_joining);
        s.joins_refused = s.wrong_tokens + s.joins_already_joined + s.joins_another_joining;
        s.dropped_by_fault = s.dropped_by_fault.max(l.dropped_by_fault);
        s.delayed_by_fault = s.delayed_by_fault.max(l.delayed_by_fault);
    }
}
