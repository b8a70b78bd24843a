//! Subscribing to streams read directly (clock, poses, scans, tick-done, commands): a
//! [`Subscriber`] hands out the borrowed shared-memory sample of this run, no copy. The
//! `BusNode` methods that open them live here too.

use iceoryx2::port::subscriber::Subscriber as RawSubscriber;
use iceoryx2::prelude::ipc;
use iceoryx2::sample::Sample;

use crate::node::{BusCounters, BusNode};
use crate::services::{BusError, Channel, PubSubService, PubSubSpec};
use crate::wire::{Envelope, LaserScan, ParticipantId, Payload};

impl BusNode {
    /// A subscriber on the service of `P`.
    pub fn subscriber<P: Channel>(&self) -> Result<Subscriber<P>, BusError> {
        self.subscriber_on(P::SPEC.name, &P::SPEC)
    }

    /// An agent's subscriber to its own laser scans.
    pub fn scan_subscriber(&self, agent: ParticipantId) -> Result<Subscriber<LaserScan>, BusError> {
        self.subscriber_on(&format!("scan/{agent}"), &LaserScan::SPEC)
    }

    /// A subscriber on the service `name` with `spec`'s limits.
    pub(crate) fn subscriber_on<P: Payload>(
        &self,
        name: &str,
        spec: &PubSubSpec,
    ) -> Result<Subscriber<P>, BusError> {
        let service = self.open_service::<P>(name, spec)?;
        let port = service
            .subscriber_builder()
            .create()
            .map_err(|e| BusError::new(format!("subscriber on '{name}'"), e))?;
        Ok(Subscriber { _service: service, port, run_id: self.run_id(), counters: BusCounters::default() })
    }
}

/// The iceoryx2 sample a subscriber hands out (borrowed shared memory, no copy).
pub type Received<P> = Sample<ipc::Service, Envelope<P>, ()>;

/// A typed subscriber for streams read directly (poses, scans, clock, tick-done, commands).
pub struct Subscriber<P: Payload> {
    _service: PubSubService<P>,
    pub(crate) port: RawSubscriber<ipc::Service, Envelope<P>, ()>,
    pub(crate) run_id: u64,
    pub(crate) counters: BusCounters,
}

impl<P: Payload> Subscriber<P> {
    /// The next sample of this run, if any.
    pub fn receive(&mut self) -> Result<Option<Received<P>>, BusError> {
        loop {
            match self.port.receive().map_err(|e| BusError::new("receive", e))? {
                None => return Ok(None),
                Some(s) if s.payload().header.run_id != self.run_id => continue,
                Some(s) => {
                    self.counters.received[s.payload().payload.kind().index()] += 1;
                    return Ok(Some(s));
                }
            }
        }
    }

    /// The newest sample, dropping older ones (latest-value streams).
    pub fn latest(&mut self) -> Result<Option<Received<P>>, BusError> {
        let mut newest = None;
        while let Some(s) = self.receive()? {
            newest = Some(s);
        }
        Ok(newest)
    }

    pub fn counters(&self) -> &BusCounters {
        &self.counters
    }
}
