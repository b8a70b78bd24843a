//! What the baselines (DTAG, and DTAP/DTAS on the auction core) share, written once: the
//! agent's id, the all-pairs shortest paths they route by, where the robot is, and the
//! reference agent's goal resends on an interruption or an interference (docs/baselines.md).

use crate::graph::CsrGraph;
use crate::message::{AgentId, Body, Outbox, Position, Recipient};
use crate::paths::PairTable;

/// The reference's resend count: an aborted goal, and a goal resumed after an interference
/// (the reference resends it too), is sent again up to `limit` times during one goal; the next
/// failure chooses a new vertex. Reaching a goal starts the count again.
#[derive(Clone, Copy, Debug, Default)]
struct Resends {
    used: u32,
}

impl Resends {
    /// True: send the same goal again. False: the resends are used up, choose a new vertex
    /// (the count starts again).
    fn another(&mut self, limit: u32) -> bool {
        if self.used < limit {
            self.used += 1;
            true
        } else {
            self.used = 0;
            false
        }
    }
}

/// The state and the behaviour every baseline has alike.
#[derive(Clone, Debug)]
pub(crate) struct BaselineCore {
    pub(crate) id: AgentId,
    pub(crate) pairs: PairTable,
    /// The last vertex reached (or the start vertex), from `on_position`.
    pub(crate) at: u32,
    goal_resends: u32,
    resends: Resends,
}

impl BaselineCore {
    pub(crate) fn new(id: AgentId, graph: &CsrGraph, start: u32, goal_resends: u32) -> Self {
        BaselineCore {
            id,
            pairs: PairTable::full(graph),
            at: start,
            goal_resends,
            resends: Resends::default(),
        }
    }

    pub(crate) fn on_position(&mut self, pos: Position) {
        self.at = pos.last;
    }

    /// The first hop from `from` towards `goal` by the map's costs, for any pair.
    pub(crate) fn next_hop(&self, from: u32, goal: u32) -> Option<u32> {
        self.pairs.first_hop(from, goal)
    }

    /// A goal was reached: the resend count starts again.
    pub(crate) fn goal_reached(&mut self) {
        self.resends = Resends::default();
    }

    /// The goal `goal` was interrupted: resend it while resends last (true: sent); false: they
    /// are used up and the caller chooses a new vertex.
    pub(crate) fn resend_interrupted(&mut self, goal: Option<u32>, out: &mut Outbox) -> bool {
        let again = self.resends.another(self.goal_resends);
        if again {
            out.go(goal);
        }
        again
    }

    /// The body stopped for an interference: send the type-12 report to all. With
    /// `driving` (a goal that can be resent), the body's resume counts as a resend; true: the
    /// resends are used up and the caller chooses a new vertex.
    pub(crate) fn interfered(&mut self, driving: bool, out: &mut Outbox) -> bool {
        out.send(self.id, Recipient::All, Body::Interference);
        driving && !self.resends.another(self.goal_resends)
    }
}
