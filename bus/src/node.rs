//! The [`BusNode`]: one process's iceoryx2 node on the bus of one run, and what every port
//! opened from it shares (run id, team size, participant id, the services it opens, the
//! shutdown check). The ports are opened by `BusNode` methods that live beside each port type
//! ([`crate::publisher`], [`crate::subscriber`], [`crate::inbox`], [`crate::waiter`],
//! [`crate::wakeup`], [`crate::presence`]): they depend on this module, never the reverse.

use std::time::Duration;

use iceoryx2::node::{Node, NodeBuilder, NodeWaitFailure};
use iceoryx2::prelude::{NodeName, SignalHandlingMode, ipc};
use scenario::faults::MessageKind;

use crate::services::{self, BusError, PubSubService, PubSubSpec, run_config};
use crate::shutdown::{latch_shutdown, shutdown_latched};
use crate::wire::{MAX_AGENTS, MAX_PARTICIPANTS, ParticipantId, Payload, WORLD};

/// Per-kind message counts of one process's endpoints.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct BusCounters {
    /// Messages handed to a publisher (one per call, whatever the receiver count).
    pub sent: [u64; MessageKind::COUNT],
    /// Samples actually published (one per distinct delivery time and copy).
    pub samples: [u64; MessageKind::COUNT],
    /// Messages accepted by this process's inboxes and subscribers.
    pub received: [u64; MessageKind::COUNT],
}

impl BusCounters {
    pub fn sent(&self, kind: MessageKind) -> u64 {
        self.sent[kind.index()]
    }
    pub fn samples(&self, kind: MessageKind) -> u64 {
        self.samples[kind.index()]
    }
    pub fn received(&self, kind: MessageKind) -> u64 {
        self.received[kind.index()]
    }
}

/// One process's presence on the bus of one run.
pub struct BusNode {
    node: Node<ipc::Service>,
    run_id: u64,
    /// The run's team size: it sizes every service this node opens ([`services::Limit`]).
    team: usize,
    me: ParticipantId,
}

impl BusNode {
    /// Create this process's node for run `run_id`, a run of `team` agents, as participant
    /// `me`, and install the SIGINT/SIGTERM handling right away (iceoryx2 installs it lazily;
    /// without this a process killed by SIGTERM before its first wait would leave a dead node
    /// behind). Every process of a run must give the same `team`: it sizes the services, and
    /// a process asking for more than a service was created with cannot open it.
    pub fn open_in_team(run_id: u64, team: usize, me: ParticipantId) -> Result<BusNode, BusError> {
        Self::open_with(run_id, team, me, SignalHandlingMode::HandleTerminationRequests)
    }

    /// [`BusNode::open_in_team`] for a run whose every process uses the largest team
    /// ([`MAX_AGENTS`]): tools and tests that do not know the team, whose services are then
    /// sized for the largest one.
    pub fn open(run_id: u64, me: ParticipantId) -> Result<BusNode, BusError> {
        Self::open_in_team(run_id, MAX_AGENTS, me)
    }

    /// [`BusNode::open_in_team`] for a process that handles SIGINT and SIGTERM itself (the
    /// harness, see [`crate::waiter::take_termination_signals`]): the node never looks at
    /// iceoryx2's signal latch, so its [`BusNode::shutdown_requested`] only reports a latched
    /// shutdown.
    pub fn open_with_own_signals(run_id: u64, team: usize, me: ParticipantId) -> Result<BusNode, BusError> {
        Self::open_with(run_id, team, me, SignalHandlingMode::Disabled)
    }

    fn open_with(
        run_id: u64,
        team: usize,
        me: ParticipantId,
        signals: SignalHandlingMode,
    ) -> Result<BusNode, BusError> {
        if team == 0 || team > MAX_AGENTS {
            return Err(BusError::new(
                format!("a team of {team}"),
                format!("teams have 1 to {MAX_AGENTS} agents"),
            ));
        }
        let agent_outside_team = (me as usize) >= team && (me as usize) < MAX_AGENTS;
        if me as usize >= MAX_PARTICIPANTS || agent_outside_team {
            return Err(BusError::new(
                format!("participant id {me}"),
                format!(
                    "must be an agent of the team (0..{team}), the world ({WORLD}), the harness or the recorder"
                ),
            ));
        }
        let config = run_config(run_id)?;
        let name = services::node_name(run_id, me);
        let node_name = NodeName::new(&name).map_err(|e| BusError::new(format!("node name {name}"), e))?;
        let node = NodeBuilder::new()
            .name(&node_name)
            .config(&config)
            .signal_handling_mode(signals)
            .create::<ipc::Service>()
            .map_err(|e| BusError::new(format!("create node {name}"), e))?;
        let bus = BusNode { node, run_id, team, me };
        let _ = bus.shutdown_requested();
        Ok(bus)
    }

    pub fn run_id(&self) -> u64 {
        self.run_id
    }
    pub fn me(&self) -> ParticipantId {
        self.me
    }
    /// The run's team size (see [`BusNode::open_in_team`]).
    pub fn team(&self) -> usize {
        self.team
    }
    /// The underlying iceoryx2 node (for services the bus does not wrap).
    pub fn node(&self) -> &Node<ipc::Service> {
        &self.node
    }

    /// True once SIGINT or SIGTERM was received by this process (latched).
    pub fn shutdown_requested(&self) -> bool {
        if shutdown_latched() {
            return true;
        }
        match self.node.wait(Duration::ZERO) {
            Ok(()) => false,
            Err(NodeWaitFailure::TerminationRequest | NodeWaitFailure::Interrupt) => {
                latch_shutdown();
                true
            }
        }
    }

    /// Open (or create) the service `name` with `spec`'s limits, sized for this node's team:
    /// what every port constructor of the bus starts from.
    pub(crate) fn open_service<P: Payload>(
        &self,
        name: &str,
        spec: &PubSubSpec,
    ) -> Result<PubSubService<P>, BusError> {
        services::open_pubsub::<P>(&self.node, self.run_id, self.team, name, spec)
    }
}
