//! One host's bridge process: forwards the run's iceoryx2 services between this host's domain and
//! Zenoh, both directions, for every message kind.
//!
//! - **Out** (main thread): waits on the wake-up services of every participant that lives on
//!   another host (a local sender wakes its receiver, so the bridge hears what is for abroad the
//!   moment it is published), drains every local service, and puts each sample whose sender lives
//!   here on this host's Zenoh key, in order. Samples the bridge itself republished carry a
//!   remote sender and are never sent back (no echo). Barrier streams (clock, tick-done) drained
//!   in the same pass go last, so a receiver never sees a tick before the messages of that tick.
//!   The wake-ups it heard go last, as a wake frame naming their participants.
//! - **In** (second thread): takes the other hosts' frames from Zenoh in their order, publishes
//!   the samples into the local services, then carries out the wake-ups of the batch: each local
//!   receiver is woken exactly when its sender abroad woke it.
//! - **Presence**: each bridge holds a Zenoh liveliness token. While a host's token is alive, this
//!   bridge keeps a *proxy node* for each of that host's participants (an iceoryx2 node with the
//!   participant's own name), so local processes see remote peers as alive exactly as local ones.
//!   When a host's token goes (its bridge died, or the link broke), the proxies go: the world
//!   drops the agents behind it as it drops a crashed agent, and that host's agents see the world
//!   gone. That is the partition, reported in `bridge-<host>.json` and by the harness. A host
//!   whose token goes after the run's final clock tick crossed this bridge is the run ending
//!   (the harness stops every bridge at once, and the first to exit would otherwise look like
//!   a partition to the others): it is logged, not reported.
//!
//! Fault injection happens at the sender ([`bus::Publisher::send_with_faults`]): a sample's fate
//! and delivery time are decided before it reaches the bridge, so bridged traffic is lost,
//! delayed and duplicated exactly like local traffic; the bridge itself never drops a sample
//! (reliable Zenoh, blocking congestion control).

use std::collections::BTreeMap;

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use bus::WakeHint;
use bus::hosts::HostPlan;
use bus::presence::Presence;
use bus::services::{self, run_config};
use bus::wire::{AgentSet, HARNESS, MAX_AGENTS, ParticipantId, WORLD};
use crossbeam_channel::{Receiver, RecvTimeoutError, Sender};
use iceoryx2::node::{Node, NodeBuilder};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::{CallbackProgression, EventId, NodeName, WaitSetBuilder, ipc};
use iceoryx2::waitset::{WaitSet, WaitSetGuard, WaitSetRunResult};
use zenoh::Wait;
use zenoh::qos::CongestionControl;
use zenoh::sample::{Locality, Sample, SampleKind};

use crate::frame::{self, Route, RouteCounts};
use crate::ports;

/// What a bridge needs to know.
#[derive(Clone, Debug)]
pub struct BridgeOptions {
    pub run_id: u64,
    /// This bridge's host (one of the plan's).
    pub host: String,
    pub plan: HostPlan,
    /// Zenoh endpoints to listen on (e.g. `tcp/0.0.0.0:7447`).
    pub listen: Vec<String>,
    /// Zenoh endpoints of other hosts' bridges to connect to.
    pub connect: Vec<String>,
    /// Where `bridge-<host>.json` (and the ready file) go.
    pub out: Option<PathBuf>,
    /// Exit by itself once the host's own participants were all gone this long.
    pub idle_exit: Duration,
}

/// What the bridge saw, written to `bridge-<host>.json`.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct BridgeReport {
    pub host: String,
    /// Samples put on Zenoh, per service.
    pub sent: BTreeMap<String, u64>,
    /// Samples taken from Zenoh and published here, per service.
    pub received: BTreeMap<String, u64>,
    /// Frames from Zenoh that were refused (unknown service, too long, wrong run).
    pub refused: u64,
    /// Other hosts that went away while this bridge ran (a partition), in order.
    pub partitions: Vec<Partition>,
    /// Why the bridge stopped.
    pub exit: String,
}

#[derive(Clone, Debug, serde::Serialize)]
pub struct Partition {
    pub host: String,
    pub agents: Vec<ParticipantId>,
    /// Wall-clock seconds since the bridge started.
    pub after_seconds: f64,
}

enum Event {
    Data(Sample),
    Alive(String),
    Gone(String),
    /// A host's bridge announced another wire layout (its fingerprint).
    Incompatible(String, String),
}

fn key_prefix(run_id: u64) -> String {
    format!("patrolbench/{run_id}")
}

fn zenoh_config(opts: &BridgeOptions) -> Result<zenoh::Config, String> {
    let mut config = zenoh::Config::default();
    let json = |v: &[String]| serde_json::to_string(v).unwrap_or_else(|_| "[]".into());
    let set = |c: &mut zenoh::Config, k: &str, v: &str| {
        c.insert_json5(k, v).map_err(|e| format!("zenoh config {k} = {v}: {e}"))
    };
    set(&mut config, "mode", "\"peer\"")?;
    // Only the endpoints given: no multicast discovery on a shared machine or lab network.
    set(&mut config, "scouting/multicast/enabled", "false")?;
    set(&mut config, "listen/endpoints", &json(&opts.listen))?;
    set(&mut config, "connect/endpoints", &json(&opts.connect))?;
    // Keep retrying a peer that is not up yet instead of failing the open.
    set(&mut config, "connect/exit_on_failure", "false")?;
    set(&mut config, "listen/exit_on_failure", "true")?;
    // The low-latency transport: no batching queue between put and socket. It needs QoS off
    // (one priority lane; the bridge uses one anyway) and frames under the batch size (64 KiB;
    // the largest, a laser scan, is about 4 KiB).
    set(&mut config, "transport/unicast/lowlatency", "true")?;
    set(&mut config, "transport/unicast/qos/enabled", "false")?;
    Ok(config)
}

/// Run the bridge until SIGTERM/SIGINT, a fatal error, or (after they were seen) the host's own
/// participants have all been gone for `idle_exit`.
pub fn run(opts: &BridgeOptions) -> Result<BridgeReport, String> {
    if !opts.plan.has_host(&opts.host) {
        return Err(format!("--host {}: not a host of the plan ({})", opts.host, opts.plan.to_spec()));
    }
    let local: Vec<ParticipantId> = opts.plan.participants_on(&opts.host);
    let local_agents: Vec<ParticipantId> =
        local.iter().copied().filter(|&p| (p as usize) < MAX_AGENTS).collect();
    let remote: Vec<ParticipantId> =
        all_participants(&opts.plan).into_iter().filter(|p| !local.contains(p)).collect();
    let remote_agents: Vec<ParticipantId> =
        remote.iter().copied().filter(|&p| (p as usize) < MAX_AGENTS).collect();

    let session =
        zenoh::open(zenoh_config(opts)?).wait().map_err(|e| format!("open the Zenoh session: {e}"))?;
    let prefix = key_prefix(opts.run_id);
    let _token = session
        .liveliness()
        // The wire layout's fingerprint rides in the key: a bridge of another build is refused.
        .declare_token(format!("{prefix}/host/{}/{:016x}", opts.host, bus::wire::layout_fingerprint()))
        .wait()
        .map_err(|e| format!("declare the Zenoh liveliness token: {e}"))?;
    let publisher = session
        .declare_publisher(format!("{prefix}/data/{}", opts.host))
        .congestion_control(CongestionControl::Block)
        .express(true)
        .allowed_destination(Locality::Remote)
        .wait()
        .map_err(|e| format!("declare the Zenoh publisher: {e}"))?;

    let (tx, rx) = crossbeam_channel::unbounded::<Event>();
    let _data_sub = subscribe_data(&session, opts, tx.clone())?;
    let _live_sub = subscribe_hosts(&session, opts, tx)?;

    let flags = Arc::new(Flags::default());
    let sides = Sides { local, local_agents, remote, remote_agents };
    let inbound = {
        let (opts, sides, flags) = (opts.clone(), sides.clone(), Arc::clone(&flags));
        std::thread::Builder::new()
            .name("bridge-in".into())
            .spawn(move || {
                let r = inbound_loop(&opts, &sides, &rx, &flags);
                flags.stop.store(true, Ordering::SeqCst);
                r
            })
            .map_err(|e| format!("start the inbound thread: {e}"))?
    };

    let mut sent = RouteCounts::default();
    let outbound = outbound_loop(opts, &sides, &publisher, &flags, &mut sent);
    flags.stop.store(true, Ordering::SeqCst);
    let inbound = inbound.join().map_err(|_| "the inbound thread panicked".to_string())?;
    let _ = session.close().wait();
    let (received, refused, partitions) = inbound?;
    let report = BridgeReport {
        host: opts.host.clone(),
        sent: sent.to_map(),
        received: received.to_map(),
        refused,
        partitions,
        exit: outbound?,
    };
    if let Some(dir) = &opts.out {
        let text = serde_json::to_string_pretty(&report).map_err(|e| e.to_string())? + "\n";
        let path = dir.join(format!("bridge-{}.json", opts.host));
        std::fs::write(&path, text).map_err(|e| format!("{}: {e}", path.display()))?;
    }
    Ok(report)
}

/// Other hosts' frames, as `Event::Data` on `tx` (this host's own key is skipped).
fn subscribe_data(
    session: &zenoh::Session,
    opts: &BridgeOptions,
    data_tx: Sender<Event>,
) -> Result<zenoh::pubsub::Subscriber<()>, String> {
    let prefix = key_prefix(opts.run_id);
    let own_key = format!("{prefix}/data/{}", opts.host);
    session
        .declare_subscriber(format!("{prefix}/data/*"))
        .allowed_origin(Locality::Remote)
        .callback(move |s: Sample| {
            if s.key_expr().as_str() != own_key {
                let _ = data_tx.send(Event::Data(s));
            }
        })
        .wait()
        .map_err(|e| format!("declare the Zenoh subscriber: {e}"))
}

/// Other hosts' liveliness tokens, as `Event::Alive`, `Gone` or `Incompatible` on `tx`.
fn subscribe_hosts(
    session: &zenoh::Session,
    opts: &BridgeOptions,
    live_tx: Sender<Event>,
) -> Result<zenoh::pubsub::Subscriber<()>, String> {
    let prefix = key_prefix(opts.run_id);
    let host_key = format!("{prefix}/host/");
    let me = opts.host.clone();
    let own_fingerprint = format!("{:016x}", bus::wire::layout_fingerprint());
    session
        .liveliness()
        .declare_subscriber(format!("{prefix}/host/*/*"))
        .history(true)
        .callback(move |s: Sample| {
            let Some((host, fingerprint)) =
                s.key_expr().as_str().strip_prefix(&host_key).and_then(|k| k.split_once('/'))
            else {
                return;
            };
            if host == me {
                return;
            }
            let host = host.to_string();
            let _ = live_tx.send(match s.kind() {
                SampleKind::Put if fingerprint != own_fingerprint => {
                    Event::Incompatible(host, fingerprint.to_string())
                }
                SampleKind::Put => Event::Alive(host),
                SampleKind::Delete => Event::Gone(host),
            });
        })
        .wait()
        .map_err(|e| format!("declare the Zenoh liveliness subscriber: {e}"))
}

fn all_participants(plan: &HostPlan) -> Vec<ParticipantId> {
    let mut all: Vec<ParticipantId> = (0..plan.agents() as ParticipantId).collect();
    all.extend([WORLD, HARNESS]);
    all
}

/// The run's id and team, which size its services.
fn run_bus(opts: &BridgeOptions) -> ports::RunBus {
    ports::RunBus { run_id: opts.run_id, team: opts.plan.agents() }
}

fn bridge_node(run_id: u64, host: &str, role: &str) -> Result<Node<ipc::Service>, String> {
    let name = format!("patrolbench-{run_id}-bridge-{host}-{role}");
    let node_name = NodeName::new(&name).map_err(|e| format!("node name {name}: {e:?}"))?;
    NodeBuilder::new()
        .name(&node_name)
        .config(&run_config(run_id).map_err(|e| e.to_string())?)
        .create::<ipc::Service>()
        .map_err(|e| format!("create node {name}: {e:?}"))
}

/// Who lives where, as this bridge sees it: participants on its own host and elsewhere, and
/// the agents among them (in the order of [`all_participants`]).
#[derive(Clone, Debug)]
struct Sides {
    local: Vec<ParticipantId>,
    local_agents: Vec<ParticipantId>,
    remote: Vec<ParticipantId>,
    remote_agents: Vec<ParticipantId>,
}

/// What the two directions tell each other.
#[derive(Default)]
struct Flags {
    /// Either side stopped: the other stops too.
    stop: AtomicBool,
    /// The run's final clock tick crossed this bridge, either way.
    run_over: AtomicBool,
}

/// Local -> Zenoh. Returns why it stopped.
fn outbound_loop(
    opts: &BridgeOptions,
    sides: &Sides,
    publisher: &zenoh::pubsub::Publisher<'_>,
    flags: &Flags,
    sent: &mut RouteCounts,
) -> Result<String, String> {
    let node = bridge_node(opts.run_id, &opts.host, "out")?;
    // Install iceoryx2's SIGINT/SIGTERM handling now (it is lazy otherwise).
    let _ = node.wait(Duration::ZERO);
    let mut out = Outbound::open(&node, opts, sides)?;
    let taps = WakeTaps::open(&node, opts, &sides.remote)?;
    let waitset =
        WaitSetBuilder::new().create::<ipc::Service>().map_err(|e| format!("create WaitSet: {e:?}"))?;
    let mut guards = Vec::new();
    for l in &taps.listeners {
        guards.push(waitset.attach_notification(l).map_err(|e| format!("attach listener: {e:?}"))?);
    }
    let mut presence = LocalPresence::new();
    loop {
        if flags.stop.load(Ordering::SeqCst) {
            return Ok("the inbound side stopped".into());
        }
        if !taps.wait(&waitset, &guards, &mut out.woken)? {
            return Ok("SIGTERM/SIGINT".into());
        }
        out.forward(sides, publisher, &flags.run_over, sent)?;
        if presence.all_gone(opts, &sides.local) {
            return Ok("every participant of this host has exited".into());
        }
    }
}

/// The wake-up listeners of the remote participants (index as in `Sides::remote`): a local
/// sender wakes its receiver abroad through them.
struct WakeTaps {
    listeners: Vec<Listener<ipc::Service>>,
    _services: Vec<services::EventService>,
}

impl WakeTaps {
    fn open(
        node: &Node<ipc::Service>,
        opts: &BridgeOptions,
        remote: &[ParticipantId],
    ) -> Result<WakeTaps, String> {
        let mut taps = WakeTaps { listeners: Vec::new(), _services: Vec::new() };
        for &p in remote {
            let service = services::open_wake_service(node, opts.run_id, opts.plan.agents(), p)
                .map_err(|e| e.to_string())?;
            let listener = service
                .listener_builder()
                .create()
                .map_err(|e| format!("bridge listener on wake/{p}: {e:?}"))?;
            taps._services.push(service);
            taps.listeners.push(listener);
        }
        Ok(taps)
    }

    /// Add what local senders told remote participant `i` to `woken[i]` (the union of their
    /// wake hints).
    fn drain(&self, i: usize, woken: &mut [Option<WakeHint>]) {
        let _ = self.listeners[i].try_wait(|event| {
            let hint = WakeHint::from_event_id(event.id.as_value());
            woken[i] = Some(woken[i].map_or(hint, |h| h.union(hint)));
        });
    }

    /// Fill `woken` with this pass's wake-ups, blocking up to 100 ms when there is none yet.
    /// False on SIGTERM/SIGINT.
    fn wait(
        &self,
        waitset: &WaitSet<ipc::Service>,
        guards: &[WaitSetGuard<'_, '_, ipc::Service>],
        woken: &mut [Option<WakeHint>],
    ) -> Result<bool, String> {
        woken.fill(None);
        // Drain every listener before blocking, not only those the WaitSet reports: iceoryx2
        // can leave a listener marked "notified" with nothing to read, and then skips every
        // later notify's write (see `bus::waiter`); only a drain clears the mark.
        (0..self.listeners.len()).for_each(|i| self.drain(i, woken));
        let timeout =
            if woken.iter().any(Option::is_some) { Duration::ZERO } else { Duration::from_millis(100) };
        let result = waitset
            .wait_and_process_once_with_timeout(
                |id| {
                    for (i, guard) in guards.iter().enumerate() {
                        if id.has_event_from(guard) {
                            self.drain(i, woken);
                        }
                    }
                    CallbackProgression::Continue
                },
                timeout,
            )
            .map_err(|e| format!("wait on WaitSet: {e:?}"))?;
        Ok(result != WaitSetRunResult::TerminationRequest)
    }
}

/// The outbound side's ports and buffers, reused from pass to pass.
struct Outbound {
    outlets: Vec<Box<dyn ports::Outlet>>,
    /// What local senders told each remote participant this pass (index as in `Sides::remote`):
    /// the union of their wake hints, None for not woken.
    woken: Vec<Option<WakeHint>>,
    frame_buf: Vec<u8>,
    /// Barrier frames of one pass; the first `barrier_count` are this pass's.
    barriers: Vec<(Route, Vec<u8>)>,
    barrier_count: usize,
}

impl Outbound {
    fn open(node: &Node<ipc::Service>, opts: &BridgeOptions, sides: &Sides) -> Result<Outbound, String> {
        let mut outlets = ports::outlets(node, run_bus(opts), &sides.remote_agents, &sides.local_agents)
            .map_err(|e| e.to_string())?;
        // Tick-done and commands are for the world alone: the main host keeps its own.
        let world_is_local = sides.local.contains(&WORLD);
        outlets.retain(|o| !(world_is_local && matches!(o.route(), Route::TickDone | Route::Commands)));
        Ok(Outbound {
            outlets,
            woken: vec![None; sides.remote.len()],
            frame_buf: Vec::with_capacity(8 * 1024),
            barriers: Vec::new(),
            barrier_count: 0,
        })
    }

    /// One pass: every local sample whose sender lives here goes to Zenoh, barriers after the
    /// rest, then the wake frame naming the remote participants woken.
    fn forward(
        &mut self,
        sides: &Sides,
        publisher: &zenoh::pubsub::Publisher<'_>,
        run_over: &AtomicBool,
        sent: &mut RouteCounts,
    ) -> Result<(), String> {
        let is_local = |p: ParticipantId| sides.local.contains(&p);
        self.take_barriers(&is_local, run_over)?;
        let mut put_error = None;
        let frame_buf = &mut self.frame_buf;
        for outlet in self.outlets.iter_mut().filter(|o| !o.route().is_barrier()) {
            let (route, agent) = (outlet.route(), outlet.scan_agent());
            outlet
                .drain(&mut |bytes| {
                    if put_error.is_none() && is_local(header_sender(bytes)) {
                        frame::encode(route, agent, bytes, frame_buf);
                        match publisher.put(frame_buf.as_slice()).wait() {
                            Ok(()) => sent.add(route),
                            Err(e) => put_error = Some(format!("Zenoh put: {e}")),
                        }
                    }
                })
                .map_err(|e| e.to_string())?;
        }
        for (route, f) in &self.barriers[..self.barrier_count] {
            let route = *route;
            if put_error.is_none() {
                match publisher.put(f.as_slice()).wait() {
                    Ok(()) => sent.add(route),
                    Err(e) => put_error = Some(format!("Zenoh put: {e}")),
                }
            }
        }
        // The wake-ups last: each receiver abroad is woken once everything for it has arrived.
        if self.woken.iter().any(Option::is_some) && put_error.is_none() {
            let pairs = self
                .woken
                .iter()
                .zip(&sides.remote)
                .filter_map(|(h, &p)| h.map(|h| (p as u8, h.event_id() as u8)));
            frame::encode_wake(pairs, &mut self.frame_buf);
            match publisher.put(self.frame_buf.as_slice()).wait() {
                Ok(()) => sent.add(Route::Wake),
                Err(e) => put_error = Some(format!("Zenoh put: {e}")),
            }
        }
        match put_error {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }

    /// Encode the barrier streams' local samples (clock, tick-done) into `barriers`, to be put
    /// after the rest: everything their senders published before them is already queued, so
    /// forwarding the rest before them keeps each host's causal order.
    fn take_barriers(
        &mut self,
        is_local: &dyn Fn(ParticipantId) -> bool,
        run_over: &AtomicBool,
    ) -> Result<(), String> {
        self.barrier_count = 0;
        let (barriers, barrier_count) = (&mut self.barriers, &mut self.barrier_count);
        for outlet in self.outlets.iter_mut().filter(|o| o.route().is_barrier()) {
            let (route, agent) = (outlet.route(), outlet.scan_agent());
            outlet
                .drain(&mut |bytes| {
                    if is_local(header_sender(bytes)) {
                        if route == Route::Clock && is_final_tick(bytes) {
                            run_over.store(true, Ordering::SeqCst);
                        }
                        if *barrier_count == barriers.len() {
                            barriers.push((route, Vec::with_capacity(128)));
                        }
                        let slot = &mut barriers[*barrier_count];
                        slot.0 = route;
                        frame::encode(route, agent, bytes, &mut slot.1);
                        *barrier_count += 1;
                    }
                })
                .map_err(|e| e.to_string())?;
        }
        Ok(())
    }
}

/// Whether this host's own participants are still there, looked at every 500 ms.
struct LocalPresence {
    seen_local: bool,
    local_gone_since: Option<Instant>,
    last_check: Instant,
}

impl LocalPresence {
    fn new() -> LocalPresence {
        LocalPresence { seen_local: false, local_gone_since: None, last_check: Instant::now() }
    }

    /// True once the host's participants, after they were seen, have all been gone for
    /// `opts.idle_exit`.
    fn all_gone(&mut self, opts: &BridgeOptions, local: &[ParticipantId]) -> bool {
        if self.last_check.elapsed() < Duration::from_millis(500) {
            return false;
        }
        self.last_check = Instant::now();
        let any = local.iter().any(|&p| bus::cleanup::participant_alive(opts.run_id, p));
        self.seen_local |= any;
        match (any, self.local_gone_since) {
            (true, _) => self.local_gone_since = None,
            (false, None) if self.seen_local => self.local_gone_since = Some(Instant::now()),
            (false, Some(t)) if t.elapsed() >= opts.idle_exit => return true,
            _ => {}
        }
        false
    }
}

/// What a republished sample of `route` is posted as, and to whom (coordination and idleness
/// only: the other routes are read every tick). Every subscriber of a broadcast queue gets the
/// sample, addressed to it or not; a direct lane has its owner only.
fn posted(route: Route, header: &bus::wire::Header, team: usize) -> Option<(WakeHint, AgentSet)> {
    let everyone = AgentSet::first(team);
    match route {
        Route::Coordination => Some((WakeHint::BROADCAST, everyone)),
        Route::Idleness => Some((WakeHint::IDLENESS, everyone)),
        Route::CoordinationTo => Some((WakeHint::DIRECT, header.receivers)),
        Route::CoordinationLane => Some((WakeHint::from_agent(header.sender), everyone)),
        _ => None,
    }
}

/// Whether a clock sample's bytes are the run's final tick (its `is_final` byte, read as a
/// byte: no unsafe view of foreign bytes as a `bool`).
fn is_final_tick(bytes: &[u8]) -> bool {
    use bus::wire::{ClockTick, Envelope};
    let at = core::mem::offset_of!(Envelope<ClockTick>, payload) + core::mem::offset_of!(ClockTick, is_final);
    bytes.get(at).is_some_and(|&b| b != 0)
}

fn header_sender(bytes: &[u8]) -> ParticipantId {
    // SAFETY: callers pass a decoded frame, at least a whole `Header` long; the header is plain
    // integers, so any bytes are a valid value, and `read_unaligned` needs no alignment.
    unsafe { core::ptr::read_unaligned(bytes.as_ptr().cast::<bus::wire::Header>()) }.sender
}

type InboundResult = (RouteCounts, u64, Vec<Partition>);

/// Zenoh -> local, and the proxy nodes of the other hosts' participants.
fn inbound_loop(
    opts: &BridgeOptions,
    sides: &Sides,
    rx: &Receiver<Event>,
    flags: &Flags,
) -> Result<InboundResult, String> {
    let started = Instant::now();
    let node = bridge_node(opts.run_id, &opts.host, "in")?;
    let mut inbound = Inbound::open(&node, opts, sides, started)?;
    let mut batch: Vec<Event> = Vec::with_capacity(256);
    while !flags.stop.load(Ordering::SeqCst) {
        match rx.recv_timeout(Duration::from_millis(200)) {
            Ok(e) => batch.push(e),
            Err(RecvTimeoutError::Timeout) => continue,
            Err(RecvTimeoutError::Disconnected) => break,
        }
        while batch.len() < 256 {
            match rx.try_recv() {
                Ok(e) => batch.push(e),
                Err(_) => break,
            }
        }
        inbound.wake.fill(None);
        for event in batch.drain(..) {
            inbound.on_event(event, &flags.run_over)?;
        }
        inbound.notify()?;
        inbound.write_ready_once()?;
    }
    Ok((inbound.received, inbound.refused, inbound.partitions))
}

/// The inbound side's ports, the proxy nodes and what it counted.
/// (Fields drop in order: the proxy nodes go first, the ports last.)
struct Inbound<'a> {
    opts: &'a BridgeOptions,
    started: Instant,
    proxies: BTreeMap<String, Vec<Node<ipc::Service>>>,
    /// The other hosts of the plan.
    others: Vec<String>,
    /// The local participants' wake-up notifiers (with the service each belongs to).
    notifiers: Vec<(ParticipantId, Notifier<ipc::Service>, services::EventService)>,
    inlet_index: BTreeMap<(Route, u8), usize>,
    inlets: Vec<Box<dyn ports::Inlet>>,
    received: RouteCounts,
    refused: u64,
    partitions: Vec<Partition>,
    ready_written: bool,
    /// Wake-ups of the batch per local participant id: the union of the senders' hints.
    wake: Vec<Option<WakeHint>>,
    /// This host's presence table (the domain of its nodes): coordination republished here is
    /// posted to its receivers as a local sender would (simulation agents poll only that).
    presence: Presence,
}

impl<'a> Inbound<'a> {
    fn open(
        node: &Node<ipc::Service>,
        opts: &'a BridgeOptions,
        sides: &Sides,
        started: Instant,
    ) -> Result<Inbound<'a>, String> {
        let inlets = ports::inlets(node, run_bus(opts), &sides.local_agents, &sides.remote_agents)
            .map_err(|e| e.to_string())?;
        let mut inlet_index: BTreeMap<(Route, u8), usize> = BTreeMap::new();
        for (i, inlet) in inlets.iter().enumerate() {
            inlet_index.insert((inlet.route(), inlet.scan_agent()), i);
        }
        let mut notifiers = Vec::new();
        for &p in &sides.local {
            let service = services::open_wake_service(node, opts.run_id, opts.plan.agents(), p)
                .map_err(|e| e.to_string())?;
            let notifier = service
                .notifier_builder()
                .create()
                .map_err(|e| format!("bridge notifier on wake/{p}: {e:?}"))?;
            notifiers.push((p, notifier, service));
        }
        Ok(Inbound {
            opts,
            started,
            proxies: BTreeMap::new(),
            others: opts.plan.hosts().filter(|h| *h != opts.host).map(str::to_string).collect(),
            notifiers,
            inlet_index,
            inlets,
            received: RouteCounts::default(),
            refused: 0,
            partitions: Vec::new(),
            ready_written: false,
            wake: vec![None; bus::wire::MAX_PARTICIPANTS],
            presence: Presence::open(opts.run_id).map_err(|e| e.to_string())?,
        })
    }

    fn on_event(&mut self, event: Event, run_over: &AtomicBool) -> Result<(), String> {
        match event {
            Event::Data(sample) => self.on_data(&sample, run_over)?,
            Event::Alive(host) if self.others.contains(&host) && !self.proxies.contains_key(&host) => {
                self.connect(host)?;
            }
            Event::Gone(host) if run_over.load(Ordering::SeqCst) && self.proxies.remove(&host).is_some() => {
                eprintln!("bridge {}: host {host} left after the run's final tick", self.opts.host);
            }
            Event::Gone(host) if self.proxies.remove(&host).is_some() => self.partitioned(host),
            Event::Incompatible(host, theirs) => {
                return Err(format!(
                    "host {host}'s bridge was built with another wire layout (fingerprint {theirs}, this one {:016x}): \
                     build patrolbench and patrolbench-bridge from the same sources on every host",
                    bus::wire::layout_fingerprint()
                ));
            }
            Event::Alive(_) | Event::Gone(_) => {}
        }
        Ok(())
    }

    /// A frame from another host: a wake frame's wake-ups are noted for the end of the batch;
    /// a sample is published into its local service.
    fn on_data(&mut self, sample: &Sample, run_over: &AtomicBool) -> Result<(), String> {
        let bytes = sample.payload().to_bytes();
        let Ok(f) = frame::decode(&bytes) else {
            self.refused += 1;
            return Ok(());
        };
        if f.route == Route::Wake {
            for (who, event) in frame::wake_pairs(f.bytes) {
                let hint = WakeHint::from_event_id(event as usize);
                if let Some(slot) = self.wake.get_mut(who as usize) {
                    *slot = Some(slot.map_or(hint, |h| h.union(hint)));
                }
            }
            self.received.add(f.route);
            return Ok(());
        }
        let header = f.header();
        let Some(&i) =
            self.inlet_index.get(&(f.route, if f.route.is_per_agent() { f.scan_agent } else { 0 }))
        else {
            self.refused += 1;
            return Ok(());
        };
        if header.run_id != self.opts.run_id || f.bytes.len() > self.inlets[i].envelope_size() {
            self.refused += 1;
            return Ok(());
        }
        if f.route == Route::Clock && is_final_tick(f.bytes) {
            run_over.store(true, Ordering::SeqCst);
        }
        self.inlets[i].publish(f.bytes).map_err(|e| e.to_string())?;
        if let Some((hint, subscribers)) = posted(f.route, &header, self.opts.plan.agents()) {
            self.presence.post_all(subscribers, hint);
        }
        self.received.add(f.route);
        Ok(())
    }

    /// Host `host`'s bridge is alive: a proxy node for each of its participants.
    fn connect(&mut self, host: String) -> Result<(), String> {
        let opts = self.opts;
        let mut nodes = Vec::new();
        for p in opts.plan.participants_on(&host) {
            let name = services::node_name(opts.run_id, p);
            let node_name = NodeName::new(&name).map_err(|e| format!("node name {name}: {e:?}"))?;
            nodes.push(
                NodeBuilder::new()
                    .name(&node_name)
                    .config(&run_config(opts.run_id).map_err(|e| e.to_string())?)
                    .create::<ipc::Service>()
                    .map_err(|e| format!("create proxy node {name}: {e:?}"))?,
            );
        }
        eprintln!("bridge {}: host {host} is connected", opts.host);
        self.proxies.insert(host, nodes);
        Ok(())
    }

    /// Host `host` went away during the run (its proxies are gone already): a partition.
    fn partitioned(&mut self, host: String) {
        let agents: Vec<ParticipantId> = self
            .opts
            .plan
            .participants_on(&host)
            .into_iter()
            .filter(|&p| (p as usize) < MAX_AGENTS)
            .collect();
        eprintln!(
            "bridge {}: host {host} is gone (its bridge died or the link broke): agents {agents:?} are partitioned",
            self.opts.host
        );
        self.partitions.push(Partition { host, agents, after_seconds: self.started.elapsed().as_secs_f64() });
        // Let local processes notice now rather than at their next timeout.
        self.wake.fill(Some(WakeHint::EVERYTHING));
    }

    /// The batch's wake-ups, each local receiver once, after every sample was published.
    fn notify(&self) -> Result<(), String> {
        for (p, notifier, _) in &self.notifiers {
            if let Some(hint) = self.wake[*p as usize] {
                notifier
                    .notify_with_custom_event_id(EventId::new(hint.event_id()))
                    .map_err(|e| format!("notify wake/{p}: {e:?}"))?;
            }
        }
        Ok(())
    }

    /// `bridge-<host>.ready` once every other host is connected.
    fn write_ready_once(&mut self) -> Result<(), String> {
        if !self.ready_written && self.others.iter().all(|h| self.proxies.contains_key(h)) {
            self.ready_written = true;
            if let Some(dir) = &self.opts.out {
                let path = dir.join(format!("bridge-{}.ready", self.opts.host));
                std::fs::write(&path, "connected\n").map_err(|e| format!("{}: {e}", path.display()))?;
            }
        }
        Ok(())
    }
}
