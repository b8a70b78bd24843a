//! Subscribing to streams read directly (clock, poses, scans, tick-done, commands): a
//! [`Subscriber`] hands out the borrowed shared-memory sample of this run, no copy. The
//! `BusNode` methods that open them live here too.

use iceoryx2::port::subscriber::Subscriber as RawSubscriber;
use iceoryx2::prelude::ipc;
use iceoryx2::sample::Sample;

use crate::node::{BusCounters, BusNode};
use crate::services::{self, BusError, Channel, PubSubService, PubSubSpec};
use crate::wire::{ClockTick, Envelope, LaserScan, ParticipantId, Payload, PeoplePoses, RobotPoses};

impl BusNode {
    /// A subscriber on the service of `P`.
    pub fn subscriber<P: Channel>(&self) -> Result<Subscriber<P>, BusError> {
        self.subscriber_on(P::SPEC.name, &P::SPEC)
    }

    /// An agent's subscriber to its own laser scans.
    pub fn scan_subscriber(&self, agent: ParticipantId) -> Result<Subscriber<LaserScan>, BusError> {
        self.subscriber_on(&format!("scan/{agent}"), &LaserScan::SPEC)
    }

    /// An observer's subscriber to every control tick's poses ([`services::OBSERVER_POSES`]).
    pub fn observer_poses_subscriber(&self) -> Result<Subscriber<RobotPoses>, BusError> {
        self.subscriber_on(services::OBSERVER_POSES.name, &services::OBSERVER_POSES)
    }

    /// An observer's subscriber to every control tick's people ([`services::OBSERVER_PEOPLE`]).
    pub fn observer_people_subscriber(&self) -> Result<Subscriber<PeoplePoses>, BusError> {
        self.subscriber_on(services::OBSERVER_PEOPLE.name, &services::OBSERVER_PEOPLE)
    }

    /// The world's subscriber to the recorder's progress ([`services::OBSERVER_ACK`]).
    pub fn observer_ack_subscriber(&self) -> Result<Subscriber<ClockTick>, BusError> {
        self.subscriber_on(services::OBSERVER_ACK.name, &services::OBSERVER_ACK)
    }

    /// A plain subscriber to agent `agent`'s direct lane of `P` (`coordination-to/<agent>`), for
    /// an observer that reads every agent's unicasts (the recorder); `None` for types without
    /// direct lanes.
    pub fn direct_subscriber<P: Channel>(
        &self,
        agent: ParticipantId,
    ) -> Result<Option<Subscriber<P>>, BusError> {
        match P::DIRECT {
            Some(spec) => self.subscriber_on(&services::lane_name(&spec, agent), &spec).map(Some),
            None => Ok(None),
        }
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
