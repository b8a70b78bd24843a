//! The raw transport baseline: plain iceoryx2 with no fault layer and no project types beyond
//! one `u64`, so later latency figures can be compared with what the transport alone costs on
//! the same machine in the same run.
//!
//! - Ping-pong: [`run_ping`] (measures) and [`run_pong`] (echoes) run in two processes; the
//!   caller spawns the peer (e.g. its own binary with a peer-role flag) and calls the other.
//! - Fan-out: [`run_fanout_root`] publishes one sample to N [`run_fanout_leaf`] processes that
//!   each reply; the figure is the time until all N replies arrived.
//!
//! Event-driven mode: the sender notifies after each send and the receiver blocks on a listener
//! (fan-out: one `notify()` reaches every leaf listener of the one event service). Spin mode:
//! both sides poll `receive()` without sleeping.

use std::time::{Duration, Instant};

use hdrhistogram::Histogram;
use iceoryx2::node::{Node, NodeBuilder};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::ipc;

use crate::services::{BusError, run_config, service_name};

const STOP: u64 = u64::MAX;
/// A waiting side gives up after this long without traffic (the peer died).
const PEER_TIMEOUT: Duration = Duration::from_secs(10);

/// Options shared by both roles; both processes must use the same `run_id`.
#[derive(Clone, Copy, Debug)]
pub struct RawOptions {
    pub run_id: u64,
    pub iterations: u64,
    /// Round trips done before measuring.
    pub warmup: u64,
    pub spin: bool,
}

/// Round-trip percentiles in microseconds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Percentiles {
    pub count: u64,
    pub p50_us: f64,
    pub p90_us: f64,
    pub p99_us: f64,
    pub p999_us: f64,
    pub max_us: f64,
}

impl Percentiles {
    /// From a histogram recorded in nanoseconds.
    pub fn from_nanos(h: &Histogram<u64>) -> Self {
        let us = |q: f64| h.value_at_quantile(q) as f64 / 1000.0;
        Percentiles {
            count: h.len(),
            p50_us: us(0.5),
            p90_us: us(0.9),
            p99_us: us(0.99),
            p999_us: us(0.999),
            max_us: h.max() as f64 / 1000.0,
        }
    }

    /// The percentile table the pingpong example prints.
    pub fn table(&self) -> String {
        format!(
            "round trips: {}\n  p50   {:>10.2} us\n  p90   {:>10.2} us\n  p99   {:>10.2} us\n  p99.9 {:>10.2} us\n  max   {:>10.2} us",
            self.count, self.p50_us, self.p90_us, self.p99_us, self.p999_us, self.max_us
        )
    }
}

fn new_histogram() -> Result<Histogram<u64>, BusError> {
    Histogram::new_with_bounds(1, 60_000_000_000, 3).map_err(|e| BusError::new("histogram", e))
}

type RawPub = Publisher<ipc::Service, u64, ()>;
type RawSub = Subscriber<ipc::Service, u64, ()>;

struct Ends {
    _node: Node<ipc::Service>,
    publisher: RawPub,
    subscriber: RawSub,
    notifier: Notifier<ipc::Service>,
    listener: Listener<ipc::Service>,
}

fn node(run_id: u64) -> Result<Node<ipc::Service>, BusError> {
    NodeBuilder::new()
        .config(&run_config(run_id)?)
        .create::<ipc::Service>()
        .map_err(|e| BusError::new("create raw node", e))
}

/// Open `out` for sending and `inp` for receiving, with an event service beside each.
fn ends(
    run_id: u64,
    out: &str,
    inp: &str,
    max_subscribers: usize,
    max_publishers: usize,
) -> Result<Ends, BusError> {
    let node = node(run_id)?;
    let pubsub = |name: &str| {
        node.service_builder(&service_name(run_id, &format!("raw/{name}"))?)
            .publish_subscribe::<u64>()
            .enable_safe_overflow(true)
            .max_publishers(max_publishers.max(2))
            .max_subscribers(max_subscribers.max(2))
            .max_nodes(max_subscribers.max(max_publishers) + 4)
            .subscriber_max_buffer_size(max_publishers.max(2) * 2)
            .history_size(0)
            .open_or_create()
            .map_err(|e| BusError::new(format!("raw service {name}"), e))
    };
    let event = |name: &str| {
        node.service_builder(&service_name(run_id, &format!("raw/{name}-event"))?)
            .event()
            // As small as the bus's own wake-up services (a listener drains one counter per id).
            .event_id_max_value(crate::services::WAKE_EVENT_ID_MAX)
            .max_listeners(max_subscribers.max(2))
            .max_notifiers(max_publishers.max(2))
            .max_nodes(max_subscribers.max(max_publishers) + 4)
            .open_or_create()
            .map_err(|e| BusError::new(format!("raw event {name}"), e))
    };
    let out_service = pubsub(out)?;
    let in_service = pubsub(inp)?;
    let out_event = event(out)?;
    let in_event = event(inp)?;
    let publisher =
        out_service.publisher_builder().create().map_err(|e| BusError::new("raw publisher", e))?;
    let subscriber =
        in_service.subscriber_builder().create().map_err(|e| BusError::new("raw subscriber", e))?;
    let notifier = out_event.notifier_builder().create().map_err(|e| BusError::new("raw notifier", e))?;
    let listener = in_event.listener_builder().create().map_err(|e| BusError::new("raw listener", e))?;
    Ok(Ends { _node: node, publisher, subscriber, notifier, listener })
}

impl Ends {
    fn send(&self, value: u64, spin: bool) -> Result<(), BusError> {
        self.publisher.send_copy(value).map_err(|e| BusError::new("raw send", e))?;
        if !spin {
            self.notifier.notify().map_err(|e| BusError::new("raw notify", e))?;
        }
        Ok(())
    }

    /// The next value, waiting at most `timeout` (None on timeout).
    fn receive(&self, spin: bool, timeout: Duration) -> Result<Option<u64>, BusError> {
        let start = Instant::now();
        loop {
            if let Some(s) = self.subscriber.receive().map_err(|e| BusError::new("raw receive", e))? {
                return Ok(Some(*s));
            }
            let elapsed = start.elapsed();
            if elapsed >= timeout {
                return Ok(None);
            }
            if spin {
                core::hint::spin_loop();
            } else {
                self.listener
                    .timed_wait(|_| {}, (timeout - elapsed).min(Duration::from_millis(100)))
                    .map_err(|e| BusError::new("raw wait", e))?;
            }
        }
    }
}

/// The measuring side of the ping-pong: waits for the peer, does `warmup` round trips, then
/// measures `iterations` of them. Returns the histogram in nanoseconds.
pub fn run_ping(options: &RawOptions) -> Result<Histogram<u64>, BusError> {
    let ends = ends(options.run_id, "ping", "pong", 2, 2)?;
    // Handshake: repeat until the peer answers (it may still be starting).
    let deadline = Instant::now() + PEER_TIMEOUT;
    loop {
        ends.send(0, false)?;
        if ends.receive(false, Duration::from_millis(20))?.is_some() {
            break;
        }
        if Instant::now() > deadline {
            return Err(BusError::new("ping", "the pong peer never answered"));
        }
    }
    while ends.subscriber.receive().map_err(|e| BusError::new("raw receive", e))?.is_some() {}
    let mut histogram = new_histogram()?;
    for i in 1..=options.warmup + options.iterations {
        let start = Instant::now();
        ends.send(i, options.spin)?;
        loop {
            match ends.receive(options.spin, PEER_TIMEOUT)? {
                Some(v) if v == i => break,
                Some(_) => continue, // a late handshake echo
                None => return Err(BusError::new("ping", "the pong peer stopped answering")),
            }
        }
        if i > options.warmup {
            histogram.saturating_record(start.elapsed().as_nanos() as u64);
        }
    }
    ends.send(STOP, false)?;
    Ok(histogram)
}

/// The echoing side of the ping-pong; returns when the pinger says stop (or goes silent).
pub fn run_pong(options: &RawOptions) -> Result<(), BusError> {
    let ends = ends(options.run_id, "pong", "ping", 2, 2)?;
    let mut spin = false;
    loop {
        match ends.receive(spin, PEER_TIMEOUT)? {
            None | Some(STOP) => return Ok(()),
            Some(v) => {
                // Handshake messages (0) are echoed in event mode; measured ones in the chosen mode.
                if v > 0 {
                    spin = options.spin;
                }
                ends.send(v, spin)?;
            }
        }
    }
}

/// The root of a fan-out: publishes one sample per round to `leaves` leaf processes (one
/// notification wakes them all) and measures the time until every leaf replied.
pub fn run_fanout_root(options: &RawOptions, leaves: usize) -> Result<Histogram<u64>, BusError> {
    let ends = ends(options.run_id, "fan-out", "fan-in", leaves, leaves)?;
    let count_replies = |round: u64, timeout: Duration| -> Result<usize, BusError> {
        let mut got = 0;
        let start = Instant::now();
        while got < leaves {
            match ends.receive(options.spin && round > 0, timeout.saturating_sub(start.elapsed()))? {
                Some(v) if v == round => got += 1,
                Some(_) => {}
                None => break,
            }
        }
        Ok(got)
    };
    // Handshake: every leaf must answer round 0.
    let deadline = Instant::now() + PEER_TIMEOUT;
    loop {
        while ends.subscriber.receive().map_err(|e| BusError::new("raw receive", e))?.is_some() {}
        ends.send(0, false)?;
        if count_replies(0, Duration::from_millis(200))? == leaves {
            break;
        }
        if Instant::now() > deadline {
            return Err(BusError::new("fan-out", "not every leaf answered"));
        }
    }
    let mut histogram = new_histogram()?;
    for round in 1..=options.warmup + options.iterations {
        let start = Instant::now();
        ends.send(round, options.spin)?;
        if count_replies(round, PEER_TIMEOUT)? < leaves {
            return Err(BusError::new("fan-out", "a leaf stopped answering"));
        }
        if round > options.warmup {
            histogram.saturating_record(start.elapsed().as_nanos() as u64);
        }
    }
    ends.send(STOP, false)?;
    Ok(histogram)
}

/// One leaf of the fan-out: echoes every round to the root until told to stop.
pub fn run_fanout_leaf(options: &RawOptions, leaves: usize) -> Result<(), BusError> {
    let ends = ends(options.run_id, "fan-in", "fan-out", leaves, leaves)?;
    let mut spin = false;
    loop {
        match ends.receive(spin, PEER_TIMEOUT)? {
            None | Some(STOP) => return Ok(()),
            Some(v) => {
                if v > 0 {
                    spin = options.spin;
                }
                ends.send(v, spin)?;
            }
        }
    }
}
