//! The allocation core's own messages, decisions and protocol events.
//!
//! [`Message`] is a small `Clone` value: the two bodies whose size grows with the graph (a task
//! completion's arcs, an idleness table) hold their data in a shared immutable buffer sized by
//! what they carry, so a copy for every receiver or repeat is a reference count, and a message
//! is allocated once when it is made (an event, never a tick). The agent process maps it to and
//! from the bus's wire types (splitting a body too big for one sample into fragments), the
//! in-process simulation passes it as is. Units: times are
//! [`SimTime`] (microseconds), costs and offers are `f64` seconds unless a field says otherwise,
//! arc lengths are micrometres.

use std::sync::Arc;

use scenario::faults::MessageKind;
use scenario::time::SimTime;

use crate::graph::Cost;
use crate::uncertain::ArcBelief;

/// Agent id (0-based, dense).
pub type AgentId = u32;

/// Who a message is for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Recipient {
    All,
    One(AgentId),
}

/// One message between agents.
#[derive(Clone, Debug, PartialEq)]
pub struct Message {
    pub sender: AgentId,
    pub to: Recipient,
    pub body: Body,
}

/// One arc's updated cost distribution, as carried by a task completion.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct ArcUpdate {
    /// Arc id in the shared CSR numbering (every agent builds the same graph from the same file).
    pub arc: u32,
    pub a: Cost,
    pub b: Cost,
    pub last: Cost,
    pub phi: Cost,
}

impl ArcUpdate {
    pub fn belief(&self) -> ArcBelief {
        ArcBelief { a: self.a, b: self.b, last: self.last, phi: self.phi }
    }
}

/// SAUDE task completion (Fig. 6 B): the target, when it was served, the interval it had waited,
/// and the updated distributions of every arc observed on the way since the task started (empty
/// after an interruption).
#[derive(Clone, Debug, PartialEq)]
pub struct TaskComplete {
    pub task: u32,
    pub visited_at: SimTime,
    /// Waiting time of the target when served, seconds (as far as the sender knew).
    pub waiting_s: f64,
    /// Shared by every copy of the message (receivers, repeats).
    pub arcs: Arc<[ArcUpdate]>,
}

impl TaskComplete {
    pub fn arcs(&self) -> &[ArcUpdate] {
        &self.arcs
    }
}

/// Baselines' idleness broadcast (type 40): the sender's idleness estimate of every vertex, in
/// milliseconds (one entry per vertex of the graph), and the vertex it heads for next.
#[derive(Clone, Debug, PartialEq)]
pub struct Idleness {
    pub next: u32,
    /// Shared by every copy of the message (receivers, repeats).
    pub idleness_ms: Arc<[u32]>,
}

impl Idleness {
    pub fn values(&self) -> &[u32] {
        &self.idleness_ms
    }
}

/// Message payloads.
#[derive(Clone, Debug, PartialEq)]
pub enum Body {
    /// SAUDE announce: the task and the announcer's own offer (Eq. 4, seconds). `round`
    /// identifies this negotiation at the announcer.
    TaskRequest {
        round: u32,
        task: u32,
        offer: f64,
    },
    /// SAUDE reply from an agent better than the announcer.
    Offer {
        round: u32,
        task: u32,
        offer: f64,
    },
    /// SAUDE award to the best agent.
    Ack {
        round: u32,
        task: u32,
    },
    /// SAUDE "not you": the task went to `winner`, whose offer was `winner_offer` seconds.
    NotYou {
        round: u32,
        task: u32,
        winner: AgentId,
        winner_offer: f64,
    },
    TaskComplete(TaskComplete),
    /// Baselines type 40.
    Idleness(Idleness),
    /// Baselines type 41: task request with the requester's bid (path cost in the `.graph`
    /// file's edge-cost units).
    BidRequest {
        task: u32,
        bid: f64,
    },
    /// Baselines type 42.
    Bid {
        task: u32,
        bid: f64,
    },
    /// Baselines type 11.
    TargetReached {
        vertex: u32,
    },
    /// Baselines type 12.
    Interference,
}

impl Body {
    /// The fault model's kind for this payload (shared with the bus).
    pub fn kind(&self) -> MessageKind {
        match self {
            Body::TaskRequest { .. } => MessageKind::TaskRequest,
            Body::Offer { .. } => MessageKind::Offer,
            Body::Ack { .. } => MessageKind::Ack,
            Body::NotYou { .. } => MessageKind::NotYou,
            Body::TaskComplete(_) => MessageKind::TaskComplete,
            Body::Idleness(_) => MessageKind::Idleness,
            Body::BidRequest { .. } => MessageKind::TaskRequest,
            Body::Bid { .. } => MessageKind::Bid,
            Body::TargetReached { .. } => MessageKind::TargetReached,
            Body::Interference => MessageKind::Interference,
        }
    }
}

/// How a negotiation ended, from the announcer's view.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Outcome {
    /// Nobody answered better: the announcer takes the task.
    SelfAllocated,
    /// Another agent was better.
    Awarded { winner: AgentId },
}

/// Protocol events for metrics: the process timestamps them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ProtocolEvent {
    NegotiationStarted {
        task: u32,
    },
    NegotiationDecided {
        task: u32,
        outcome: Outcome,
    },
    /// A task was added to this agent's plan (by its own negotiation, an ack, or a timeout).
    Allocated {
        task: u32,
    },
    /// Found itself better, got no ack in time: assumed it was lost and took the task.
    SelfAllocatedAfterLostAck {
        task: u32,
        announcer: AgentId,
    },
    /// This agent gave up `task` to `by` (interruption by a better, available agent).
    TakenOver {
        task: u32,
        by: AgentId,
    },
    /// A message without an answer was sent again.
    Retransmission {
        kind: MessageKind,
    },
    /// Two agents held the same target; this one dropped it.
    DuplicateDetected {
        task: u32,
        other: AgentId,
    },
    /// The goal was abandoned (unreachable or blocked): Fig. 6 C.
    Interrupted {
        task: u32,
    },
}

/// What the agent wants its body to do.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum GoalUpdate {
    #[default]
    Unchanged,
    Go(u32),
    Stop,
}

/// Everything one strategy call produces. Reused across calls: `clear` keeps the capacity, so
/// steady-state calls allocate nothing.
#[derive(Clone, Debug, Default)]
pub struct Outbox {
    pub messages: Vec<Message>,
    pub goal: GoalUpdate,
    pub events: Vec<ProtocolEvent>,
}

impl Outbox {
    pub fn new() -> Self {
        Outbox {
            messages: Vec::with_capacity(64),
            goal: GoalUpdate::Unchanged,
            events: Vec::with_capacity(16),
        }
    }
    pub fn clear(&mut self) {
        self.messages.clear();
        self.events.clear();
        self.goal = GoalUpdate::Unchanged;
    }
    pub fn send(&mut self, sender: AgentId, to: Recipient, body: Body) {
        self.messages.push(Message { sender, to, body });
    }
    pub fn event(&mut self, e: ProtocolEvent) {
        self.events.push(e);
    }
    pub fn go(&mut self, goal: Option<u32>) {
        self.goal = goal.map_or(GoalUpdate::Stop, GoalUpdate::Go);
    }
}

/// Where the robot is, as navigation tracks it: the last vertex it reached and, while it drives
/// an arc, the arc's far end and the path length left to it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Position {
    /// The last vertex reached (or the start vertex).
    pub last: u32,
    /// The far end of the arc being driven and the length left on it, micrometres.
    pub toward: Option<(u32, Cost)>,
}

impl Position {
    /// Standing at `vertex`.
    pub fn at(vertex: u32) -> Self {
        Position { last: vertex, toward: None }
    }
}

/// The navigation layer measured the length of one arc it drove (or, for a blocked arc, found
/// it impassable: then `to` was not reached).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ArcObservation {
    pub from: u32,
    pub to: u32,
    /// Observed path length, micrometres.
    pub length: Cost,
}
