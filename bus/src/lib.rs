//! The bus: everything that crosses a process boundary in patrolbench, over iceoryx2 zero-copy
//! shared memory.
//!
//! - [`wire`]: the fixed-size `#[repr(C)]` message types ([`wire::Envelope`] = header + payload).
//! - [`services`]: service names (`patrolbench/<run_id>/<name>`), the one place that builds
//!   services with explicit limits sized from the run's team, and the overflow policy.
//! - [`agent_set`]: [`wire::AgentSet`], the fixed-width agent set of receiver and team masks.
//! - [`endpoint`]: one [`BusNode`] per process; typed [`Publisher`]s (headers stamped, faults
//!   injected by `send_with_faults`, single-receiver coordination samples on the receiver's
//!   direct lane), [`Subscriber`]s and [`Inbox`]es (hold messages until their delivery time,
//!   release them in a deterministic order); [`Wakers`] with a [`WakeHint`] naming the lanes.
//! - [`fragment`]: a task completion or idleness table too big for one sample travels as
//!   consecutive fragments (`Publisher::send_parts_with_faults`, one fault plan for all of
//!   them) and is joined again per sender by the receiver's [`fragment::Joiner`].
//! - [`waiter`]: block on wake-ups with a timeout; SIGINT/SIGTERM become a clean `Shutdown`.
//! - [`hosts`]: which participants run on which host; each host is its own iceoryx2 domain.
//! - [`cleanup`]: remove what dead processes left behind; list a run's leftovers.
//! - [`raw`]: plain iceoryx2 ping-pong and fan-out, the transport baseline.
//! - The fault model itself is pure and lives in [`scenario::faults`] (re-exported as
//!   [`faults`]), so in-process simulations use the very same code.
//!
//! # How a process uses it
//! ```no_run
//! use bus::{BusNode, WaitOutcome, wire::*, faults::*};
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
//! let mut coord_in = bus.inbox::<Coordination>(peers)?; // their broadcasts to `me`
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
//!         coord_in.drain_ready(now, |msg| { let _ = (msg.header.sender, msg.payload); })?;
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
pub mod endpoint;
pub mod fragment;
pub mod hosts;
pub mod presence;
pub mod raw;
pub mod services;
pub mod waiter;
pub mod wire;

pub use endpoint::{
    Batch, BusCounters, BusNode, Inbox, Loan, Publisher, Received, SendReport, Subscriber, WakeHint, Wakers,
};
pub use scenario::faults;
pub use services::BusError;
pub use waiter::{COARSE_PERIOD, WaitOutcome, Waiter};
