//! The bridge's iceoryx2 side: one subscriber (local samples going out) and one publisher
//! (remote samples coming in) per forwarded service, with the payload type erased so the
//! forwarding loops handle every service alike. Services are opened through
//! [`bus::services::open_pubsub`] with each channel's own limits, exactly as world and agents
//! open them.

use bus::BusError;
use bus::services::{Channel, PubSubService, open_pubsub};
use bus::wire::{
    ClockTick, Coordination, Envelope, IdlenessBroadcast, LaserScan, ParticipantId, RobotPoses, TickDone,
    VelocityCommand,
};
use iceoryx2::node::Node;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::ipc;

use crate::frame::Route;

/// The local side of one service: drains what local processes published.
pub trait Outlet {
    fn route(&self) -> Route;
    /// The agent or lane of a per-agent service (`scan/<agent>`, `coordination-to/<agent>`,
    /// `coordination-lane/<lane>`; 0 otherwise).
    fn scan_agent(&self) -> u8;
    /// Hand every waiting sample's envelope bytes to `f`, oldest first.
    fn drain(&mut self, f: &mut dyn FnMut(&[u8])) -> Result<(), BusError>;
}

/// The local side of one service: publishes what came from other hosts.
pub trait Inlet {
    fn route(&self) -> Route;
    fn scan_agent(&self) -> u8;
    /// The size of one whole envelope of this service.
    fn envelope_size(&self) -> usize;
    /// Publish an envelope given as its leading bytes (the rest is zero).
    fn publish(&mut self, bytes: &[u8]) -> Result<(), BusError>;
}

struct TypedOutlet<P: Channel> {
    route: Route,
    scan_agent: u8,
    _service: PubSubService<P>,
    port: Subscriber<ipc::Service, Envelope<P>, ()>,
}

impl<P: Channel> Outlet for TypedOutlet<P> {
    fn route(&self) -> Route {
        self.route
    }
    fn scan_agent(&self) -> u8 {
        self.scan_agent
    }
    fn drain(&mut self, f: &mut dyn FnMut(&[u8])) -> Result<(), BusError> {
        while let Some(sample) = self.port.receive().map_err(|e| BusError::new("bridge receive", e))? {
            let envelope: &Envelope<P> = sample.payload();
            // SAFETY: `used_len` is at most the envelope's size, so the slice lies inside the
            // sample, which `sample` keeps alive while `bytes` is used. An envelope is
            // `#[repr(C)]` plain data in shared memory (`Payload`'s contract); its bytes, padding
            // included, are initialised memory of the segment.
            // Only its used bytes go out: the rest may be an earlier sample's (see `used_len`).
            let bytes = unsafe {
                core::slice::from_raw_parts(
                    (envelope as *const Envelope<P>).cast::<u8>(),
                    envelope.used_len(),
                )
            };
            f(bytes);
        }
        Ok(())
    }
}

struct TypedInlet<P: Channel> {
    route: Route,
    scan_agent: u8,
    _service: PubSubService<P>,
    port: Publisher<ipc::Service, Envelope<P>, ()>,
}

impl<P: Channel> Inlet for TypedInlet<P> {
    fn route(&self) -> Route {
        self.route
    }
    fn scan_agent(&self) -> u8 {
        self.scan_agent
    }
    fn envelope_size(&self) -> usize {
        size_of::<Envelope<P>>()
    }
    fn publish(&mut self, bytes: &[u8]) -> Result<(), BusError> {
        let size = size_of::<Envelope<P>>();
        if bytes.len() > size {
            return Err(BusError::new(
                format!("bridge frame for '{}'", self.route.name()),
                format!("{} bytes, more than an envelope's {size}", bytes.len()),
            ));
        }
        let mut sample = self.port.loan_uninit().map_err(|e| BusError::new("bridge loan", e))?;
        // SAFETY: `bytes` is at most an envelope long (checked above), so both writes stay inside
        // the loaned sample. `Payload` guarantees that any bytes written by the same build's
        // sender, with zeros after them, are a valid envelope (plain `#[repr(C)]` data, all-zero
        // valid), so `assume_init` is sound.
        let sample = unsafe {
            let dst = sample.payload_mut().as_mut_ptr().cast::<u8>();
            core::ptr::copy_nonoverlapping(bytes.as_ptr(), dst, bytes.len());
            dst.add(bytes.len()).write_bytes(0, size - bytes.len());
            sample.assume_init()
        };
        sample.send().map_err(|e| BusError::new("bridge send", e))?;
        Ok(())
    }
}

/// A run's id and team size: what every service of the run is opened with.
#[derive(Clone, Copy)]
pub struct RunBus {
    pub run_id: u64,
    pub team: usize,
}

fn service<P: Channel>(
    node: &Node<ipc::Service>,
    run: RunBus,
    route: Route,
    scan_agent: u8,
) -> Result<PubSubService<P>, BusError> {
    let RunBus { run_id, team } = run;
    match route {
        Route::Scan => open_pubsub::<P>(node, run_id, team, &format!("scan/{scan_agent}"), &P::SPEC),
        Route::CoordinationTo | Route::CoordinationLane => {
            let spec = if route == Route::CoordinationTo {
                bus::services::COORDINATION_TO
            } else {
                bus::services::COORDINATION_LANE
            };
            open_pubsub::<P>(node, run_id, team, &bus::services::lane_name(&spec, scan_agent as u32), &spec)
        }
        _ => open_pubsub::<P>(node, run_id, team, P::SPEC.name, &P::SPEC),
    }
}

fn outlet<P: Channel>(
    node: &Node<ipc::Service>,
    run: RunBus,
    route: Route,
    scan_agent: u8,
) -> Result<Box<dyn Outlet>, BusError> {
    let service = service::<P>(node, run, route, scan_agent)?;
    let port = service
        .subscriber_builder()
        .create()
        .map_err(|e| BusError::new(format!("bridge subscriber on '{}'", route.name()), e))?;
    Ok(Box::new(TypedOutlet { route, scan_agent, _service: service, port }))
}

fn inlet<P: Channel>(
    node: &Node<ipc::Service>,
    run: RunBus,
    route: Route,
    scan_agent: u8,
) -> Result<Box<dyn Inlet>, BusError> {
    let service = service::<P>(node, run, route, scan_agent)?;
    let port = service
        .publisher_builder()
        .max_loaned_samples(2)
        .create()
        .map_err(|e| BusError::new(format!("bridge publisher on '{}'", route.name()), e))?;
    Ok(Box::new(TypedInlet { route, scan_agent, _service: service, port }))
}

/// Open the subscriber (`outgoing`) or publisher of `route`.
fn open(
    node: &Node<ipc::Service>,
    run: RunBus,
    route: Route,
    scan_agent: u8,
    outgoing: bool,
) -> Result<Either, BusError> {
    macro_rules! by_type {
        ($t:ty) => {
            if outgoing {
                Either::Out(outlet::<$t>(node, run, route, scan_agent)?)
            } else {
                Either::In(inlet::<$t>(node, run, route, scan_agent)?)
            }
        };
    }
    Ok(match route {
        Route::Clock => by_type!(ClockTick),
        Route::TickDone => by_type!(TickDone),
        Route::Poses => by_type!(RobotPoses),
        Route::Commands => by_type!(VelocityCommand),
        Route::Coordination | Route::CoordinationTo | Route::CoordinationLane => by_type!(Coordination),
        Route::Idleness => by_type!(IdlenessBroadcast),
        Route::Scan => by_type!(LaserScan),
        Route::Wake => return Err(BusError::new("bridge", "wake-ups are events, not a pub-sub service")),
    })
}

enum Either {
    Out(Box<dyn Outlet>),
    In(Box<dyn Inlet>),
}

/// Subscribers to every service local processes publish on: all shared services, the scans
/// and direct coordination lanes of the agents that live elsewhere (`remote_agents`), and the
/// broadcast lanes of the agents that live here (`local_agents`; a lane with agents of both
/// hosts has an outlet and an inlet, and the outbound loop forwards local senders only).
pub fn outlets(
    node: &Node<ipc::Service>,
    run: RunBus,
    remote_agents: &[ParticipantId],
    local_agents: &[ParticipantId],
) -> Result<Vec<Box<dyn Outlet>>, BusError> {
    let mut out = Vec::new();
    for (route, agent) in routes(remote_agents, broadcast_lanes_of(local_agents)) {
        if let Either::Out(o) = open(node, run, route, agent, true)? {
            out.push(o);
        }
    }
    Ok(out)
}

/// Publishers for every service samples from other hosts arrive on: all shared services, the
/// scans and direct coordination lanes of the agents that live here (`local_agents`), and the
/// broadcast lanes of the agents that live elsewhere (`remote_agents`).
pub fn inlets(
    node: &Node<ipc::Service>,
    run: RunBus,
    local_agents: &[ParticipantId],
    remote_agents: &[ParticipantId],
) -> Result<Vec<Box<dyn Inlet>>, BusError> {
    let mut out = Vec::new();
    for (route, agent) in routes(local_agents, broadcast_lanes_of(remote_agents)) {
        if let Either::In(i) = open(node, run, route, agent, false)? {
            out.push(i);
        }
    }
    Ok(out)
}

/// The shared services, the scans and direct lanes of the agents `to`, and the broadcast lanes
/// `lanes` (bit k = lane k).
fn routes(to: &[ParticipantId], lanes: u64) -> Vec<(Route, u8)> {
    let mut routes: Vec<(Route, u8)> =
        Route::services().filter(|r| !r.is_per_agent()).map(|r| (r, 0)).collect();
    for &a in to {
        routes.extend([(Route::Scan, a as u8), (Route::CoordinationTo, a as u8)]);
    }
    let lanes = (0..bus::services::BROADCAST_LANES).filter(|k| lanes & (1 << k) != 0);
    routes.extend(lanes.map(|k| (Route::CoordinationLane, k as u8)));
    routes
}

/// The broadcast lanes of `agents` (bit k = lane k).
fn broadcast_lanes_of(agents: &[ParticipantId]) -> u64 {
    bus::services::broadcast_lanes_of(agents.iter().copied().collect())
}
