//! The world's relay of the agents' broadcasts, for a lockstep run with every agent on the
//! world's host.
//!
//! Why: iceoryx2 gives a subscriber one queue per publisher and looks at them from the first on
//! every `receive`, so when every agent reads the shared broadcast service of a team of N, each
//! broadcast sample costs every receiver about N / 2 looks, and the team O(N^2) per control
//! tick (docs/performance.md, "Where a large lockstep run spends its CPU"). Relayed, the agents
//! still publish on the shared service, but only the world (and the trial recorder) read it;
//! once per control tick, when every agent has answered, the world republishes what arrived on
//! a relay service with itself as the one publisher, and each agent reads that one queue.
//!
//! Nothing changes for the messages: the relay copies each envelope as it is (sender, sequence
//! numbers, receivers, delivery time), each sender's samples in their order, and everything
//! sent during a control tick is relayed before the next tick is published, when the agents
//! would have read it anyway (a lockstep message is due one control tick after it was sent).
//! The inbox orders what it holds by (delivery time, sender, sequence), so an agent hands its
//! core the same messages in the same order either way. Unicasts keep their direct lanes (one
//! receiver, polled only when posted).

use crate::node::BusNode;
use crate::publisher::Publisher;
use crate::services::{BusError, Channel};
use crate::subscriber::Subscriber;

/// One type's relay: the world's subscriber on the shared service and its publisher on the
/// relay service ([`Channel::RELAY`]).
pub struct Relay<P: Channel> {
    from: Subscriber<P>,
    to: Publisher<P>,
}

impl BusNode {
    /// The relay of `P`'s broadcasts (the world opens it; see the module doc).
    pub fn relay<P: Channel>(&self) -> Result<Relay<P>, BusError> {
        let spec = P::RELAY.ok_or_else(|| BusError::new("relay", "the type has no relay service"))?;
        Ok(Relay { from: self.subscriber::<P>()?, to: self.publisher_on(spec.name, &spec)? })
    }
}

impl<P: Channel> Relay<P> {
    /// Republish, unchanged, every sample of this run broadcast since the last call; returns
    /// how many.
    pub fn forward(&mut self) -> Result<usize, BusError> {
        let mut forwarded = 0;
        while let Some(sample) = self.from.port.receive().map_err(|e| BusError::new("receive", e))? {
            let envelope = sample.payload();
            if envelope.header.run_id == self.from.run_id {
                self.to.forward(envelope)?;
                forwarded += 1;
            }
        }
        Ok(forwarded)
    }
}
