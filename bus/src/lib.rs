//! The bus: everything that crosses a process boundary in patrolbench, over iceoryx2 zero-copy
//! shared memory.
//!
//! - [`wire`]: the fixed-size `#[repr(C)]` message types ([`wire::Envelope`] = header + payload).
//! - [`services`]: service names (`patrolbench/<run_id>/<name>`), the one place that builds
//!   services with explicit limits sized from the run's team, and the overflow policy.
//! - [`agent_set`]: [`wire::AgentSet`], the fixed-width agent set of receiver and team masks.
//! - The ports, named after iceoryx2's: [`node`] (one [`BusNode`] per process, which opens
//!   everything below), [`publisher`] ([`Publisher`]: headers stamped, faults injected by
//!   `send_with_faults`, single-receiver coordination samples on the receiver's direct lane;
//!   [`Loan`]), [`subscriber`] ([`Subscriber`] for streams read directly), [`inbox`]
//!   ([`Inbox`]: holds messages until their delivery time and releases them in a deterministic
//!   order; [`Batch`]), [`wakeup`] ([`Wakers`], the notify side) and [`waiter`] ([`Waiter`],
//!   the listening side: block on wake-ups with a timeout; SIGINT/SIGTERM become a clean
//!   `Shutdown`, latched once per process). [`hint`]: the [`WakeHint`] a wake-up carries (which
//!   lanes to poll); [`presence`]: the run's table of who is awake (optional, below).
//! - [`fragment`]: a task completion or idleness table too big for one sample travels as
//!   consecutive fragments (`Publisher::send_parts_with_faults`, one fault plan for all of
//!   them) and is joined again per sender by the receiver's [`fragment::Joiner`].
//! - [`hosts`]: which participants run on which host; each host is its own iceoryx2 domain.
//! - [`cleanup`]: remove what dead processes left behind; list a run's leftovers.
//! - [`raw`]: plain iceoryx2 ping-pong and fan-out, the transport baseline.
//! - The fault model itself is pure and lives in [`scenario::faults`] (re-exported as
//!   [`faults`]), so in-process simulations use the very same code.
//!
//! Module dependencies run one way, from the ports down to the node: `node` imports no port,
//! `presence` and `hint` import neither the waiter nor the wake-up side; the `BusNode` method
//! that opens a port lives beside the port. `tests/module_graph.rs` keeps it so.
//!
//! # How to publish, wait and drain (the default path)
//! The world, the simulation agents, the harness and the latency agents all do this:
//! - publish: [`BusNode::publisher`], then [`Publisher::send`] (no faults: clock, tick-done,
//!   commands, poses), [`Publisher::send_with_faults`] / [`Publisher::send_parts_with_faults`]
//!   (coordination and idleness: returns a [`SendReport`]), or [`Publisher::loan`] to fill a
//!   sample in place (scans); open the direct lanes once at start-up
//!   ([`Publisher::open_direct`]);
//! - wake the receivers once per batch: [`Wakers::wake`] (one participant, poll everything) or
//!   [`Wakers::wake_agents`] (the `delivered_to` and `hint` of a [`SendReport`]);
//! - wait: [`Waiter::wait`] with a timeout; it returns [`WaitOutcome`];
//! - drain: [`Subscriber::receive`] / [`Subscriber::latest`] for streams, and
//!   [`Inbox::drain_ready`] for faulted messages (hint [`WakeHint::EVERYTHING`] to poll every
//!   queue, or [`Waiter::hint`] to poll only what the wake-ups named).
//!
//! The lockstep simulation agents poll less: a sender posts what it published to whom in the
//! run's presence table ([`presence::Presence::post_all`]) and a receiver polls only the queues
//! posted to it ([`presence::Presence::take_posted`] as the drain's hint); they wait on the
//! run's clock bell, which the world rings once per control tick for all of them
//! ([`presence::Presence::ring`]), instead of their listener.
//!
//! Three opt-ins exist because docs/latency.md's figures are measured with them, and only the
//! latency agents use them (each one's doc says which figure): broadcast lanes
//! ([`BusNode::lane_publisher`] with [`BusNode::lane_inbox`]), the presence table
//! ([`BusNode::presence`], [`Waiter::take_part`], [`Wakers::use_presence`]) and coarse waits
//! ([`Waiter::wait_coarse`]).
//!
//! ```no_run
//! use bus::{BusNode, WaitOutcome, WakeHint, wire::*, faults::*};
//! use scenario::time::{SimTime, SimDuration};
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let (run_id, team, me, seed) = (42, 4, 3, 7);
//! bus::cleanup::cleanup_dead_nodes(run_id)?;          // harness: before starting a run
//! let bus = BusNode::open_in_team(run_id, team, me)?;  // one node per process, sized for the team
//! let mut clock = bus.subscriber::<ClockTick>()?;      // world -> agents
//! let mut done = bus.publisher::<TickDone>()?;         // agents -> world
//! let mut coord_out = bus.publisher::<Coordination>()?;
//! let peers = AgentSet::first(team);                   // agents 0..4
//! coord_out.open_direct(&bus, peers.without(agent_bit(me)))?; // unicasts to them go direct
//! let mut coord_in = bus.inbox::<Coordination>()?;     // what is sent to `me`
//! let mut waiter = bus.waiter(false)?;                 // blocks; `true` = spin (latency runs)
//! let mut wakers = bus.wakers();
//! let model = FaultConfig::from_options(None, Some(0.3), None)?.validate()?;
//! let mut faults = FaultInjector::new(&model, seed, me);
//! loop {
//!     match waiter.wait(std::time::Duration::from_secs(1))? {
//!         WaitOutcome::Shutdown => break,              // SIGTERM/SIGINT: exit cleanly
//!         WaitOutcome::Timeout => continue,
//!         WaitOutcome::Woken => {}
//!     }
//!     while let Some(tick) = clock.receive()? {
//!         let now = SimTime(tick.payload().payload.sim_time_us);
//!         let next_tick = now + SimDuration::from_millis(100);
//!         coord_in.drain_ready(now, WakeHint::EVERYTHING, |msg| { let _ = (msg.header.sender, msg.payload); })?;
//!         let offer = Coordination::Offer { task: 5, to: 0, round: 1, offer: 12.5 };
//!         // Delivered at the next tick plus injected latency, never in the same tick.
//!         let sent = coord_out.send_with_faults(&mut faults, &offer, agent_bit(0), now, next_tick)?;
//!         let t = tick.payload().payload.tick;
//!         done.send(&TickDone { agent: me, tick: t }, AgentSet::EMPTY, now, now)?;
//!         wakers.wake(&bus, WORLD)?;                    // one wake-up per batch
//!         // Event-driven receivers: wake these, naming the lanes the samples went on.
//!         wakers.wake_agents(&bus, sent.delivered_to, sent.hint)?;
//!     }
//! }
//! println!("{:?}", faults.counters());
//! # Ok(()) }
//! ```
//! The world does the same with the other direction: publish `ClockTick` (then wake every
//! agent once), read `TickDone`/`VelocityCommand` with subscribers, publish `RobotPoses`, and
//! fill laser scans in place: `bus.scan_publisher(agent)?.loan(agent_bit(agent), now, now)?`,
//! write into `loan.payload_mut().ranges`, then `loan.send()`.
//!
//! # Shutdown, crashes and cleanup
//! - `BusNode::open` installs iceoryx2's SIGINT/SIGTERM handler at once, so a signal never
//!   kills a process outright: a [`Waiter`] returns [`WaitOutcome::Shutdown`], and a loop that
//!   does not wait (e.g. a busy world) must poll [`BusNode::shutdown_requested`]. Dropping the
//!   endpoints and the node then removes everything the process created.
//! - A process that handles SIGINT/SIGTERM itself (the harness) installs its handler with
//!   [`waiter::take_termination_signals`] (iceoryx2 would replace one installed earlier, lazily)
//!   and opens its nodes with [`BusNode::open_with_own_signals`].
//! - The harness calls [`cleanup::cleanup_stale_runs`] at start-up, [`cleanup::cleanup_dead_nodes`]
//!   when it notices a child died (before restarting it), and [`cleanup::remove_run`] after a
//!   run; [`cleanup::leftovers`] then lists anything still in `/dev/shm` (the iceoryx2 root included).
//! - Agents call [`Wakers::prepare`] for the world at start-up, so no service is opened in the
//!   steady state (a SIGKILL in the middle of opening one can leave a dead node iceoryx2
//!   cannot fully remove).
//!
//! # Sizing and overflow
//! Services are sized for the run's team + world + harness + spares ([`services::Limit`]),
//! which every process is given before it opens anything; teams have up to
//! [`wire::MAX_AGENTS`] agents (the width of [`wire::AgentSet`]). Queues use safe
//! overflow: a sender never blocks, not even on a dead subscriber; a live receiver that polls
//! at least once per tick never overflows, and [`Inbox::overflowed`] counts any sample that was
//! lost to a full queue anyway.

pub mod agent_set;
pub mod cleanup;
pub mod fragment;
pub mod hint;
pub mod hosts;
pub mod inbox;
pub mod node;
pub mod presence;
pub mod publisher;
pub mod raw;
pub mod relay;
pub mod services;
mod shm;
mod shutdown;
pub mod subscriber;
pub mod waiter;
pub mod wakeup;
pub mod wire;

pub use hint::WakeHint;
pub use inbox::{Batch, Inbox};
pub use node::{BusCounters, BusNode};
pub use publisher::{Loan, Publisher, SendReport};
pub use scenario::faults;
pub use services::BusError;
pub use subscriber::{Received, Subscriber};
pub use waiter::{COARSE_PERIOD, WaitOutcome, Waiter};
pub use wakeup::Wakers;
