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

use bus::endpoint::WakeHint;
use bus::hosts::HostPlan;
use bus::services::{self, run_config};
use bus::wire::{HARNESS, MAX_AGENTS, ParticipantId, WORLD};
use crossbeam_channel::{Receiver, RecvTimeoutError, Sender};
use iceoryx2::node::{Node, NodeBuilder};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::{CallbackProgression, EventId, NodeName, WaitSetBuilder, ipc};
use iceoryx2::waitset::WaitSetRunResult;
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
    let data_tx = tx.clone();
    let own_key = format!("{prefix}/data/{}", opts.host);
    let _data_sub = session
        .declare_subscriber(format!("{prefix}/data/*"))
        .allowed_origin(Locality::Remote)
        .callback(move |s: Sample| {
            if s.key_expr().as_str() != own_key {
                let _ = data_tx.send(Event::Data(s));
            }
        })
        .wait()
        .map_err(|e| format!("declare the Zenoh subscriber: {e}"))?;
    let live_tx: Sender<Event> = tx;
    let host_key = format!("{prefix}/host/");
    let me = opts.host.clone();
    let own_fingerprint = format!("{:016x}", bus::wire::layout_fingerprint());
    let _live_sub = session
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
        .map_err(|e| format!("declare the Zenoh liveliness subscriber: {e}"))?;

    let stop = Arc::new(AtomicBool::new(false));
    // Set once the run's final clock tick crossed this bridge, either way.
    let run_over = Arc::new(AtomicBool::new(false));
    let inbound = {
        let (opts, stop, run_over) = (opts.clone(), Arc::clone(&stop), Arc::clone(&run_over));
        let (local, local_agents) = (local.clone(), local_agents.clone());
        std::thread::Builder::new()
            .name("bridge-in".into())
            .spawn(move || {
                let r = inbound_loop(&opts, &local, &local_agents, &rx, &stop, &run_over);
                stop.store(true, Ordering::SeqCst);
                r
            })
            .map_err(|e| format!("start the inbound thread: {e}"))?
    };

    let mut sent = RouteCounts::default();
    let outbound =
        outbound_loop(opts, &local, &remote, &remote_agents, &publisher, &stop, &run_over, &mut sent);
    stop.store(true, Ordering::SeqCst);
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

/// Local -> Zenoh. Returns why it stopped.
#[allow(clippy::too_many_arguments)]
fn outbound_loop(
    opts: &BridgeOptions,
    local: &[ParticipantId],
    remote: &[ParticipantId],
    remote_agents: &[ParticipantId],
    publisher: &zenoh::pubsub::Publisher<'_>,
    stop: &AtomicBool,
    run_over: &AtomicBool,
    sent: &mut RouteCounts,
) -> Result<String, String> {
    let node = bridge_node(opts.run_id, &opts.host, "out")?;
    // Install iceoryx2's SIGINT/SIGTERM handling now (it is lazy otherwise).
    let _ = node.wait(Duration::ZERO);
    let local_agents: Vec<ParticipantId> =
        local.iter().copied().filter(|&p| (p as usize) < MAX_AGENTS).collect();
    let mut outlets =
        ports::outlets(&node, run_bus(opts), remote_agents, &local_agents).map_err(|e| e.to_string())?;
    let mut wake_services = Vec::new();
    let mut listeners = Vec::new();
    for &p in remote {
        let service = services::open_wake_service(&node, opts.run_id, opts.plan.agents(), p)
            .map_err(|e| e.to_string())?;
        let listener =
            service.listener_builder().create().map_err(|e| format!("bridge listener on wake/{p}: {e:?}"))?;
        wake_services.push(service);
        listeners.push(listener);
    }
    let waitset =
        WaitSetBuilder::new().create::<ipc::Service>().map_err(|e| format!("create WaitSet: {e:?}"))?;
    let mut guards = Vec::new();
    for l in &listeners {
        guards.push(waitset.attach_notification(l).map_err(|e| format!("attach listener: {e:?}"))?);
    }
    let is_local = |p: ParticipantId| local.contains(&p);
    let mut woken: Vec<Option<WakeHint>> = vec![None; remote.len()];
    // Tick-done and commands are for the world alone: the main host keeps its own.
    let world_is_local = local.contains(&WORLD);
    outlets.retain(|o| !(world_is_local && matches!(o.route(), Route::TickDone | Route::Commands)));
    let mut frame_buf = Vec::with_capacity(8 * 1024);
    // Barrier frames of one pass, in buffers reused from pass to pass.
    let mut barriers: Vec<(Route, Vec<u8>)> = Vec::new();
    let mut barrier_count;
    let mut seen_local = false;
    let mut local_gone_since: Option<Instant> = None;
    let mut last_presence_check = Instant::now();
    loop {
        if stop.load(Ordering::SeqCst) {
            return Ok("the inbound side stopped".into());
        }
        // What local senders told each remote participant (index as in `remote`): the union of
        // their wake hints, None for not woken.
        woken.fill(None);
        let drain = |i: usize, woken: &mut [Option<WakeHint>]| {
            let _ = listeners[i].try_wait(|event| {
                let hint = WakeHint::from_event_id(event.id.as_value());
                woken[i] = Some(woken[i].map_or(hint, |h| h.union(hint)));
            });
        };
        // Drain every listener before blocking, not only those the WaitSet reports: iceoryx2
        // can leave a listener marked "notified" with nothing to read, and then skips every
        // later notify's write (see `bus::waiter`); only a drain clears the mark.
        (0..listeners.len()).for_each(|i| drain(i, &mut woken));
        let timeout =
            if woken.iter().any(Option::is_some) { Duration::ZERO } else { Duration::from_millis(100) };
        let result = waitset
            .wait_and_process_once_with_timeout(
                |id| {
                    for (i, guard) in guards.iter().enumerate() {
                        if id.has_event_from(guard) {
                            drain(i, &mut woken);
                        }
                    }
                    CallbackProgression::Continue
                },
                timeout,
            )
            .map_err(|e| format!("wait on WaitSet: {e:?}"))?;
        if result == WaitSetRunResult::TerminationRequest {
            return Ok("SIGTERM/SIGINT".into());
        }
        // Barriers first: everything their senders published before them is already queued, so
        // forwarding the rest before them keeps each host's causal order.
        barrier_count = 0;
        for outlet in outlets.iter_mut().filter(|o| o.route().is_barrier()) {
            let (route, agent) = (outlet.route(), outlet.scan_agent());
            outlet
                .drain(&mut |bytes| {
                    if is_local(header_sender(bytes)) {
                        if route == Route::Clock && is_final_tick(bytes) {
                            run_over.store(true, Ordering::SeqCst);
                        }
                        if barrier_count == barriers.len() {
                            barriers.push((route, Vec::with_capacity(128)));
                        }
                        let slot = &mut barriers[barrier_count];
                        slot.0 = route;
                        frame::encode(route, agent, bytes, &mut slot.1);
                        barrier_count += 1;
                    }
                })
                .map_err(|e| e.to_string())?;
        }
        let mut put_error = None;
        for outlet in outlets.iter_mut().filter(|o| !o.route().is_barrier()) {
            let (route, agent) = (outlet.route(), outlet.scan_agent());
            outlet
                .drain(&mut |bytes| {
                    if put_error.is_none() && is_local(header_sender(bytes)) {
                        frame::encode(route, agent, bytes, &mut frame_buf);
                        match publisher.put(frame_buf.as_slice()).wait() {
                            Ok(()) => sent.add(route),
                            Err(e) => put_error = Some(format!("Zenoh put: {e}")),
                        }
                    }
                })
                .map_err(|e| e.to_string())?;
        }
        for (route, f) in &barriers[..barrier_count] {
            let route = *route;
            if put_error.is_none() {
                match publisher.put(f.as_slice()).wait() {
                    Ok(()) => sent.add(route),
                    Err(e) => put_error = Some(format!("Zenoh put: {e}")),
                }
            }
        }
        // The wake-ups last: each receiver abroad is woken once everything for it has arrived.
        if woken.iter().any(Option::is_some) && put_error.is_none() {
            let pairs =
                woken.iter().zip(remote).filter_map(|(h, &p)| h.map(|h| (p as u8, h.event_id() as u8)));
            frame::encode_wake(pairs, &mut frame_buf);
            match publisher.put(frame_buf.as_slice()).wait() {
                Ok(()) => sent.add(Route::Wake),
                Err(e) => put_error = Some(format!("Zenoh put: {e}")),
            }
        }
        if let Some(e) = put_error {
            return Err(e);
        }
        if last_presence_check.elapsed() >= Duration::from_millis(500) {
            last_presence_check = Instant::now();
            let any = local.iter().any(|&p| bus::cleanup::participant_alive(opts.run_id, p));
            seen_local |= any;
            match (any, local_gone_since) {
                (true, _) => local_gone_since = None,
                (false, None) if seen_local => local_gone_since = Some(Instant::now()),
                (false, Some(t)) if t.elapsed() >= opts.idle_exit => {
                    return Ok("every participant of this host has exited".into());
                }
                _ => {}
            }
        }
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
    local: &[ParticipantId],
    local_agents: &[ParticipantId],
    rx: &Receiver<Event>,
    stop: &AtomicBool,
    run_over: &AtomicBool,
) -> Result<InboundResult, String> {
    let started = Instant::now();
    let node = bridge_node(opts.run_id, &opts.host, "in")?;
    let remote_agents: Vec<ParticipantId> = all_participants(&opts.plan)
        .into_iter()
        .filter(|&p| (p as usize) < MAX_AGENTS && !local_agents.contains(&p))
        .collect();
    let mut inlets =
        ports::inlets(&node, run_bus(opts), local_agents, &remote_agents).map_err(|e| e.to_string())?;
    let mut inlet_index: BTreeMap<(Route, u8), usize> = BTreeMap::new();
    for (i, inlet) in inlets.iter().enumerate() {
        inlet_index.insert((inlet.route(), inlet.scan_agent()), i);
    }
    let mut notifiers: Vec<(ParticipantId, Notifier<ipc::Service>, _)> = Vec::new();
    for &p in local {
        let service = services::open_wake_service(&node, opts.run_id, opts.plan.agents(), p)
            .map_err(|e| e.to_string())?;
        let notifier =
            service.notifier_builder().create().map_err(|e| format!("bridge notifier on wake/{p}: {e:?}"))?;
        notifiers.push((p, notifier, service));
    }
    let others: Vec<String> = opts.plan.hosts().filter(|h| *h != opts.host).map(str::to_string).collect();
    let mut proxies: BTreeMap<String, Vec<Node<ipc::Service>>> = BTreeMap::new();
    let mut received = RouteCounts::default();
    let mut refused = 0u64;
    let mut partitions = Vec::new();
    let mut ready_written = false;
    let mut batch: Vec<Event> = Vec::with_capacity(256);
    // Wake-ups of the batch per local participant id: the union of the senders' hints.
    let mut wake: Vec<Option<WakeHint>> = vec![None; bus::wire::MAX_PARTICIPANTS];
    while !stop.load(Ordering::SeqCst) {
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
        // Local participants to wake once the whole batch is published (bit p = participant p).
        wake.fill(None);
        for event in batch.drain(..) {
            match event {
                Event::Data(sample) => {
                    let bytes = sample.payload().to_bytes();
                    let Ok(f) = frame::decode(&bytes) else {
                        refused += 1;
                        continue;
                    };
                    if f.route == Route::Wake {
                        for (who, event) in frame::wake_pairs(f.bytes) {
                            let hint = WakeHint::from_event_id(event as usize);
                            if let Some(slot) = wake.get_mut(who as usize) {
                                *slot = Some(slot.map_or(hint, |h| h.union(hint)));
                            }
                        }
                        received.add(f.route);
                        continue;
                    }
                    let header = f.header();
                    let Some(&i) =
                        inlet_index.get(&(f.route, if f.route.is_per_agent() { f.scan_agent } else { 0 }))
                    else {
                        refused += 1;
                        continue;
                    };
                    if header.run_id != opts.run_id || f.bytes.len() > inlets[i].envelope_size() {
                        refused += 1;
                        continue;
                    }
                    if f.route == Route::Clock && is_final_tick(f.bytes) {
                        run_over.store(true, Ordering::SeqCst);
                    }
                    inlets[i].publish(f.bytes).map_err(|e| e.to_string())?;
                    received.add(f.route);
                }
                Event::Alive(host) if others.contains(&host) && !proxies.contains_key(&host) => {
                    let mut nodes = Vec::new();
                    for p in opts.plan.participants_on(&host) {
                        let name = services::node_name(opts.run_id, p);
                        let node_name =
                            NodeName::new(&name).map_err(|e| format!("node name {name}: {e:?}"))?;
                        nodes.push(
                            NodeBuilder::new()
                                .name(&node_name)
                                .config(&run_config(opts.run_id).map_err(|e| e.to_string())?)
                                .create::<ipc::Service>()
                                .map_err(|e| format!("create proxy node {name}: {e:?}"))?,
                        );
                    }
                    eprintln!("bridge {}: host {host} is connected", opts.host);
                    proxies.insert(host, nodes);
                }
                Event::Gone(host) if run_over.load(Ordering::SeqCst) && proxies.remove(&host).is_some() => {
                    eprintln!("bridge {}: host {host} left after the run's final tick", opts.host);
                }
                Event::Gone(host) if proxies.remove(&host).is_some() => {
                    let agents: Vec<ParticipantId> = opts
                        .plan
                        .participants_on(&host)
                        .into_iter()
                        .filter(|&p| (p as usize) < MAX_AGENTS)
                        .collect();
                    eprintln!(
                        "bridge {}: host {host} is gone (its bridge died or the link broke): agents {agents:?} are partitioned",
                        opts.host
                    );
                    partitions.push(Partition {
                        host,
                        agents,
                        after_seconds: started.elapsed().as_secs_f64(),
                    });
                    // Let local processes notice now rather than at their next timeout.
                    wake.fill(Some(WakeHint::EVERYTHING));
                }
                Event::Incompatible(host, theirs) => {
                    return Err(format!(
                        "host {host}'s bridge was built with another wire layout (fingerprint {theirs}, this one {:016x}): \
                         build patrolbench and patrolbench-bridge from the same sources on every host",
                        bus::wire::layout_fingerprint()
                    ));
                }
                Event::Alive(_) | Event::Gone(_) => {}
            }
        }
        for (p, notifier, _) in &notifiers {
            if let Some(hint) = wake[*p as usize] {
                notifier
                    .notify_with_custom_event_id(EventId::new(hint.event_id()))
                    .map_err(|e| format!("notify wake/{p}: {e:?}"))?;
            }
        }
        if !ready_written && others.iter().all(|h| proxies.contains_key(h)) {
            ready_written = true;
            if let Some(dir) = &opts.out {
                let path = dir.join(format!("bridge-{}.ready", opts.host));
                std::fs::write(&path, "connected\n").map_err(|e| format!("{}: {e}", path.display()))?;
            }
        }
    }
    Ok((received, refused, partitions))
}
